// The networked loop as a Markov jump system (see network.hpp).
#include "covop/core/network.hpp"

#include <algorithm>
#include <cmath>
#include <utility>
#include <stdexcept>
#include <string>

#include <Eigen/QR>

#include "covop/core/errors.hpp"
#include "covop/core/tolerances.hpp"

namespace covop {

namespace {

bool probability(double x) { return x >= 0.0 && x <= 1.0; }

/// The stationary distribution of a row-stochastic matrix: pi^T (P - I) = 0 with
/// sum pi = 1, by least squares (exact for a chain with one recurrent class; for a
/// reducible chain, one of its stationary distributions).
Vector stationary_of(const Matrix& P) {
  const Eigen::Index k = P.rows();
  if (k == 1) return Vector::Ones(1);
  Matrix M(k + 1, k);
  M.topRows(k) = (P - Matrix::Identity(k, k)).transpose();
  M.row(k).setOnes();
  Vector rhs = Vector::Zero(k + 1);
  rhs(k) = 1.0;
  Vector pi = M.colPivHouseholderQr().solve(rhs);
  pi = pi.cwiseMax(0.0);
  return pi / pi.sum();
}

}  // namespace

SwitchProcess SwitchProcess::bernoulli(double p) {
  SwitchProcess s;
  s.transition = Matrix::Ones(1, 1);
  s.loss = Vector::Constant(1, p);
  s.initial = Vector::Ones(1);
  return s;
}

SwitchProcess SwitchProcess::gilbert_elliott(double p, double q, double loss_good, double loss_bad,
                                             std::optional<double> pi0) {
  SwitchProcess s;
  s.transition.resize(2, 2);
  s.transition << 1 - p, p, q, 1 - q;
  s.loss.resize(2);
  s.loss << loss_good, loss_bad;
  const double bad = pi0 ? *pi0 : (p + q > 0 ? p / (p + q) : 0.0);
  s.initial.resize(2);
  s.initial << 1 - bad, bad;
  return s;
}

SwitchProcess SwitchProcess::markov(double p, double q, std::optional<double> pi0) {
  return gilbert_elliott(p, q, 0.0, 1.0, pi0);
}

Vector SwitchProcess::stationary() const { return stationary_of(transition); }

void SwitchProcess::validate(const std::string& field) const {
  const Eigen::Index k = loss.size();
  if (k < 1) throw InputError(field, "needs at least one state");
  if (transition.rows() != k || transition.cols() != k)
    throw InputError(field + ".transition", "must be " + std::to_string(k) + " x " + std::to_string(k) +
                                                " (one row and column per state)");
  if (initial.size() != k) throw InputError(field + ".initial", "must have " + std::to_string(k) + " entries");
  for (Eigen::Index i = 0; i < k; ++i) {
    if (!probability(loss(i))) throw InputError(field + ".loss", "entries must be probabilities in [0, 1]");
    if (!probability(initial(i))) throw InputError(field + ".initial", "entries must be probabilities in [0, 1]");
    for (Eigen::Index j = 0; j < k; ++j)
      if (!probability(transition(i, j)))
        throw InputError(field + ".transition", "entries must be probabilities in [0, 1]");
    if (std::abs(transition.row(i).sum() - 1.0) > internal::kProbabilitySumTolerance)
      throw InputError(field + ".transition", "row " + std::to_string(i) + " must sum to 1");
  }
  if (std::abs(initial.sum() - 1.0) > internal::kProbabilitySumTolerance)
    throw InputError(field + ".initial", "must sum to 1");
}

LossSpec LossSpec::bernoulli(double p) {
  LossSpec s;
  s.p = p;
  return s;
}

LossSpec LossSpec::markov(double p, double q, std::optional<double> pi0) {
  LossSpec s;
  s.model = LossModel::kMarkov;
  s.p = p;
  s.q = q;
  s.pi0 = pi0;
  return s;
}

double LossSpec::initial_loss_probability() const {
  const SwitchProcess s = process();
  return s.initial.dot(s.loss);
}

double LossSpec::stationary_loss_probability() const {
  const SwitchProcess s = process();
  // A two-state chain that never moves (p = q = 0) stays where it starts.
  if ((model == LossModel::kMarkov || model == LossModel::kGilbertElliott) && p + q == 0) return s.initial.dot(s.loss);
  return s.stationary().dot(s.loss);
}

SwitchProcess LossSpec::process() const {
  switch (model) {
    case LossModel::kBernoulli: return SwitchProcess::bernoulli(p);
    case LossModel::kMarkov: return SwitchProcess::markov(p, q, pi0);
    case LossModel::kGilbertElliott: return SwitchProcess::gilbert_elliott(p, q, loss_good, loss_bad, pi0);
    case LossModel::kChain: break;
  }
  SwitchProcess s;
  s.transition = transition;
  s.loss = loss;
  s.initial = initial;
  return s;
}

std::vector<std::string> LossSpec::parameters() const {
  switch (model) {
    case LossModel::kBernoulli: return {"p"};
    case LossModel::kMarkov: return {"p", "q"};
    case LossModel::kGilbertElliott: return {"p", "q", "loss_good", "loss_bad"};
    case LossModel::kChain: break;
  }
  return {};
}

LossSpec LossSpec::with(const std::string& parameter, double value) const {
  const std::vector<std::string> names = parameters();
  if (std::find(names.begin(), names.end(), parameter) == names.end())
    throw std::invalid_argument("LossSpec::with: model " + std::string(to_string(model)) + " has no parameter " + parameter);
  LossSpec out = *this;
  (parameter == "p" ? out.p : parameter == "q" ? out.q : parameter == "loss_good" ? out.loss_good : out.loss_bad) = value;
  return out;
}

double LossSpec::value(const std::string& parameter) const {
  const std::vector<std::string> names = parameters();
  if (std::find(names.begin(), names.end(), parameter) == names.end())
    throw std::invalid_argument("LossSpec::value: model " + std::string(to_string(model)) + " has no parameter " + parameter);
  return parameter == "p" ? p : parameter == "q" ? q : parameter == "loss_good" ? loss_good : loss_bad;
}

Network NetworkSpec::network() const {
  Network net;
  net.sensor = {sensor.loss.process(), sensor.on_loss};
  net.actuator = {actuator.loss.process(), actuator.on_loss};
  net.acknowledged = acknowledged;
  return net;
}

NetworkSpec NetworkSpec::with(const std::string& path, double value) const {
  NetworkSpec out = *this;
  for (const auto& [name, link] : {std::pair{"sensor", &out.sensor}, std::pair{"actuator", &out.actuator}}) {
    const std::string prefix = std::string("network.") + name + ".loss.";
    if (path.rfind(prefix, 0) == 0) {
      link->loss = link->loss.with(path.substr(prefix.size()), value);
      return out;
    }
  }
  throw std::invalid_argument("NetworkSpec::with: unknown parameter path " + path);
}

double NetworkSpec::value(const std::string& path) const {
  for (const auto& [name, link] : {std::pair{"sensor", &sensor}, std::pair{"actuator", &actuator}}) {
    const std::string prefix = std::string("network.") + name + ".loss.";
    if (path.rfind(prefix, 0) == 0) return link->loss.value(path.substr(prefix.size()));
  }
  throw std::invalid_argument("NetworkSpec::value: unknown parameter path " + path);
}

ModeSampler::ModeSampler(const JumpSystem& system) : ModeSampler(system.transition, system.initial) {}

ModeSampler::ModeSampler(const Matrix& transition, const Vector& initial)
    : cumulative(transition), initial_cumulative(initial) {
  const Eigen::Index k = cumulative.rows();
  for (Eigen::Index i = 0; i < k; ++i)
    for (Eigen::Index j = 1; j < k; ++j) cumulative(i, j) += cumulative(i, j - 1);
  for (Eigen::Index j = 1; j < initial_cumulative.size(); ++j) initial_cumulative(j) += initial_cumulative(j - 1);
}

bool NetworkSpec::is_paper_loop() const {
  return sensor.on_loss == OnLoss::kZero && (actuator.loss.process().loss.array() == 0.0).all() &&
         sensor.loss.paper_model();
}

std::vector<std::string> NetworkSpec::parameter_paths() const {
  std::vector<std::string> out;
  for (const auto& [name, link] : {std::pair{"sensor", &sensor}, std::pair{"actuator", &actuator}})
    for (const std::string& parameter : link->loss.parameters())
      out.push_back(std::string("network.") + name + ".loss." + parameter);
  return out;
}

Vector JumpSystem::stationary() const { return stationary_of(transition); }

Matrix JumpSystem::forcing(int j, const Vector& pi) const {
  if (mode_noise.empty()) return (transition.col(j).dot(pi)) * noise;
  Matrix out = Matrix::Zero(N(), N());
  for (int i = 0; i < modes(); ++i)
    if (pi(i) != 0.0 && transition(i, j) != 0.0) out += (pi(i) * transition(i, j)) * mode_noise[static_cast<std::size_t>(i)];
  return out;
}

namespace {

JumpSystem build(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W, const Network& network,
                 const OutputFeedback* feedback, bool keep_all_deliveries) {
  const Eigen::Index n = A.rows(), m = B.cols();
  if (A.cols() != n || B.rows() != n || L.rows() != m || L.cols() != n || W.rows() != n || W.cols() != n)
    throw std::invalid_argument("build_jump_system: A n x n, B n x m, L m x n and W n x n are required");
  const Eigen::Index p = feedback ? feedback->C.rows() : 0;
  if (feedback && (feedback->C.cols() != n || feedback->K.rows() != n || feedback->K.cols() != p ||
                   feedback->V.rows() != p || feedback->V.cols() != p))
    throw std::invalid_argument("build_jump_system: C p x n, K n x p and V p x p are required");
  network.sensor.loss.validate("network.sensor.loss");
  network.actuator.loss.validate("network.actuator.loss");
  if (network.actuator.on_loss == OnLoss::kPredict)
    throw InputError("network.actuator.on_loss", "'predict' is a sensor policy (allowed here: zero, hold)");
  if (feedback && network.sensor.on_loss == OnLoss::kHold)
    throw InputError("network.sensor.on_loss", "with an estimator the filter predicts on a loss (allowed: zero, predict)");
  const bool predict = feedback || network.sensor.on_loss == OnLoss::kPredict;
  const bool hold_c = !feedback && network.sensor.on_loss == OnLoss::kHold;
  const bool hold_u = network.actuator.on_loss == OnLoss::kHold;
  // z = [x; xb (predict); c_prev (hold_c); u_prev (hold_u)].
  const Eigen::Index xb_at = n, c_at = n + (predict ? n : 0), u_at = c_at + (hold_c ? m : 0);
  const Eigen::Index N = u_at + (hold_u ? m : 0);

  struct Outcome {
    int state;
    bool delivered;
    double probability;  ///< P(delivered or not | state)
  };
  const auto outcomes = [&](const SwitchProcess& s) {
    std::vector<Outcome> out;
    for (int i = 0; i < s.states(); ++i)
      for (const bool delivered : {true, false}) {
        const double pr = delivered ? 1.0 - s.loss(i) : s.loss(i);
        if (pr > 0.0 || keep_all_deliveries) out.push_back({i, delivered, pr});
      }
    return out;
  };
  const SwitchProcess& S = network.sensor.loss;
  const SwitchProcess& Aq = network.actuator.loss;
  const std::vector<Outcome> sensor = outcomes(S), actuator = outcomes(Aq);

  JumpSystem out;
  out.n = static_cast<int>(n);
  out.m = static_cast<int>(m);
  out.noise = Matrix::Zero(N, N);
  out.noise.topLeftCorner(n, n) = W;
  const Eigen::Index modes = static_cast<Eigen::Index>(sensor.size() * actuator.size());
  out.transition.resize(modes, modes);
  out.initial.resize(modes);
  for (const Outcome& s : sensor)
    for (const Outcome& a : actuator) {
      // The controller's state estimate, c_k and u_k as rows acting on z (and, with an
      // estimator, the terms in v_k: xhat_v, c_v, u_v).
      Matrix xhat = Matrix::Zero(n, N), c = Matrix::Zero(m, N), u = Matrix::Zero(m, N);
      Matrix xhat_v = Matrix::Zero(n, p), c_v = Matrix::Zero(m, p), u_v = Matrix::Zero(m, p);
      if (feedback) {
        xhat.middleCols(xb_at, n).setIdentity();
        if (s.delivered) {  // xb + K (C x + v - C xb)
          const Matrix KC = feedback->K * feedback->C;
          xhat.leftCols(n) += KC;
          xhat.middleCols(xb_at, n) -= KC;
          xhat_v = feedback->K;
        }
        c_v = -L * xhat_v;
        if (a.delivered) u_v = c_v;
      } else if (s.delivered) {
        xhat.leftCols(n).setIdentity();
      } else if (predict) {
        xhat.middleCols(xb_at, n).setIdentity();
      }
      if (s.delivered || predict)
        c = -L * xhat;
      else if (hold_c)
        c.middleCols(c_at, m).setIdentity();
      if (a.delivered)
        u = c;
      else if (hold_u)
        u.middleCols(u_at, m).setIdentity();
      Matrix F = Matrix::Zero(N, N);
      F.topLeftCorner(n, n) = A;
      F.topRows(n) += B * u;
      if (predict) F.middleRows(xb_at, n) = A * xhat + B * (network.acknowledged ? u : c);
      if (hold_c) F.middleRows(c_at, m) = c;
      if (hold_u) F.middleRows(u_at, m) = u;
      if (feedback) {
        // z+ = F z + G [w; v]: w enters x, v enters through the estimate and the input.
        Matrix G = Matrix::Zero(N, n + p);
        G.topLeftCorner(n, n).setIdentity();
        G.block(0, n, n, p) = B * u_v;
        G.block(xb_at, n, n, p) = A * xhat_v + B * (network.acknowledged ? u_v : c_v);
        if (hold_u) G.block(u_at, n, m, p) = u_v;
        Matrix noise = Matrix::Zero(n + p, n + p);
        noise.topLeftCorner(n, n) = W;
        noise.bottomRightCorner(p, p) = feedback->V;
        const Matrix Wi = G * noise * G.transpose();
        out.mode_noise.push_back(0.5 * (Wi + Wi.transpose()));
        const Matrix Ui = u_v * feedback->V * u_v.transpose();
        out.input_noise.push_back(0.5 * (Ui + Ui.transpose()));
      }
      out.F.push_back(std::move(F));
      out.K.push_back(std::move(u));
      out.labels.push_back("sensor s" + std::to_string(s.state) + (s.delivered ? " delivered" : " lost") +
                           ", actuator s" + std::to_string(a.state) + (a.delivered ? " delivered" : " lost"));
    }
  Eigen::Index i = 0;
  for (const Outcome& s : sensor)
    for (const Outcome& a : actuator) {
      out.initial(i) = S.initial(s.state) * s.probability * Aq.initial(a.state) * a.probability;
      Eigen::Index j = 0;
      for (const Outcome& s2 : sensor)
        for (const Outcome& a2 : actuator) {
          out.transition(i, j) = S.transition(s.state, s2.state) * s2.probability *
                                 Aq.transition(a.state, a2.state) * a2.probability;
          ++j;
        }
      ++i;
    }
  return out;
}

}  // namespace

JumpSystem build_jump_system(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W,
                             const Network& network, bool keep_all_deliveries) {
  return build(A, B, L, W, network, nullptr, keep_all_deliveries);
}

JumpSystem build_jump_system(const Matrix& A, const Matrix& B, const Matrix& L, const Matrix& W,
                             const Network& network, const OutputFeedback& feedback, bool keep_all_deliveries) {
  return build(A, B, L, W, network, &feedback, keep_all_deliveries);
}

}  // namespace covop
