#include "covop/core/spec.hpp"

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <memory>
#include <optional>

#include <unsupported/Eigen/MatrixFunctions>

#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/text.hpp"

namespace covop {

// ---- model.hpp: enums and the Markov chain's probabilities ----------------------------

std::string_view to_string(GainSpec::Source source) {
  switch (source) {
    case GainSpec::Source::kGiven: return "given";
    case GainSpec::Source::kLqr: return "lqr";
  }
  return "unknown";
}

std::string_view to_string(QuantizerKind kind) {
  switch (kind) {
    case QuantizerKind::kIdeal: return "ideal";
    case QuantizerKind::kFinite: return "finite";
    case QuantizerKind::kZoom: return "zoom";
  }
  return "unknown";
}

QuantizerKind quantizer_from_string(std::string_view name, const std::string& field) {
  for (const auto kind : {QuantizerKind::kIdeal, QuantizerKind::kFinite, QuantizerKind::kZoom}) {
    if (name == to_string(kind)) return kind;
  }
  throw InputError(field,
                   "unknown quantizer '" + std::string(name) + "' (allowed: ideal, finite, zoom)");
}

std::string_view to_string(LossModel model) {
  switch (model) {
    case LossModel::kBernoulli: return "bernoulli";
    case LossModel::kMarkov: return "markov";
    case LossModel::kGilbertElliott: return "gilbert-elliott";
    case LossModel::kChain: return "chain";
  }
  return "unknown";
}

LossModel loss_model_from_string(std::string_view name, const std::string& field,
                                 std::initializer_list<LossModel> allowed) {
  std::string names;
  for (const LossModel model : allowed) {
    if (name == to_string(model)) return model;
    names += (names.empty() ? "" : ", ") + std::string(to_string(model));
  }
  throw InputError(field, "unknown model '" + std::string(name) + "' (allowed: " + names + ")");
}

// ---- spec parsing ------------------------------------------------------------------------

namespace {

using nlohmann::json;
using Keys = std::initializer_list<std::string_view>;

std::string child(const std::string& parent, std::string_view key) {
  return parent.empty() ? std::string(key) : parent + "." + std::string(key);
}

template <class Names>
std::string list(const Names& keys) {
  std::string text;
  for (const auto key : keys) text += (text.empty() ? "" : ", ") + std::string(key);
  return text;
}
std::string list(Keys keys) { return list<Keys>(keys); }

std::string shape(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + "x" + std::to_string(cols);
}
std::string shape(const Matrix& M) { return shape(M.rows(), M.cols()); }

void require_object(const json& value, const std::string& field) {
  if (!value.is_object()) {
    throw InputError(field, "expected an object, got " + internal::describe_json(value));
  }
}

/// Typo protection: every key must be one we read; a near miss is named.
void check_keys(const json& object, const std::string& field, Keys allowed) {
  for (const auto& [key, value] : object.items()) {
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      const std::string guess = closest_match(key, allowed.begin(), allowed.size());
      throw InputError(child(field, key), "unknown key (allowed: " + list(allowed) + ")" +
                                              (guess.empty() ? "" : "; did you mean '" + guess + "'?"));
    }
  }
}

const json* find(const json& object, std::string_view key) {
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

std::string read_string(const json& value, const std::string& field) {
  if (!value.is_string()) {
    throw InputError(field, "expected a string, got " + internal::describe_json(value));
  }
  return value.get<std::string>();
}

double read_probability(const json& value, const std::string& field) {
  const double probability = number_from_json(value, field);
  if (probability < 0 || probability > 1) {
    throw InputError(field, "must be in [0, 1], got " + internal::shortest_number(probability));
  }
  return probability;
}

std::uint64_t read_integer(const json& value, const std::string& field, std::uint64_t minimum,
                           std::uint64_t maximum) {
  return integer_from_json(value, field, minimum, maximum);
}

Matrix read_shaped(const json& value, const std::string& field, Eigen::Index rows,
                   Eigen::Index cols, std::string_view meaning) {
  Matrix M = matrix_from_json(value, field);
  if (M.rows() != rows || M.cols() != cols) {
    throw InputError(field, "expected " + shape(rows, cols) + " (" + std::string(meaning) +
                                "), got " + shape(M));
  }
  return M;
}

/// A computed quantity in a message: 6 significant digits hide round-off (-1, not
/// -0.9999999999999998); values echoed from the input use internal::shortest_number instead.
std::string computed(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.6g", value);
  return buffer;
}

/// W and P0: n x n covariances.
Matrix read_covariance(const json* value, std::string_view name, Eigen::Index n) {
  const std::string field = child("plant", name);
  if (!value) return Matrix::Identity(n, n);
  Matrix M = read_shaped(*value, field, n, n, "n x n, to match A");
  const std::string rule = "must be symmetric positive semidefinite";
  if (!is_symmetric(M)) {
    const double asymmetry = (M - M.transpose()).cwiseAbs().maxCoeff();
    const std::string symbol(name);
    throw InputError(field, rule + " (not symmetric: max |" + symbol + " - " + symbol +
                                "^T| = " + computed(asymmetry) + ")");
  }
  if (!is_positive_semidefinite(M)) {
    throw InputError(field,
                     rule + " (smallest eigenvalue " + computed(min_symmetric_eigenvalue(M)) + ")");
  }
  return M;
}

/// A flat array of numbers ([1, 2, 3]) as a vector; nullopt for anything else.
std::optional<Vector> flat_array(const json& value, const std::string& field) {
  if (!value.is_array() || value.empty() ||
      !std::all_of(value.begin(), value.end(), [](const json& e) { return e.is_number(); }))
    return std::nullopt;
  Vector v(static_cast<Eigen::Index>(value.size()));
  for (std::size_t i = 0; i < value.size(); ++i)
    v(static_cast<Eigen::Index>(i)) = number_from_json(value[i], field + "[" + std::to_string(i) + "]");
  return v;
}

/// A vector of k numbers: a flat array, or one row or one column.
Vector read_vector(const json& value, const std::string& field) {
  if (auto v = flat_array(value, field)) return *v;
  const Matrix M = matrix_from_json(value, field);
  if (M.rows() != 1 && M.cols() != 1) throw InputError(field, "expected a vector, got " + shape(M));
  return M.rows() == 1 ? Vector(M.row(0).transpose()) : Vector(M.col(0));
}

/// A matrix whose shape the plant implies: a flat array of `length` numbers is read as a
/// column (`column`) or a row (what MATLAB's jsonencode writes for vectors).
Matrix read_implied(const json& value, const std::string& field, Eigen::Index length, bool column) {
  if (const auto v = flat_array(value, field)) {
    if (v->size() != length)
      throw InputError(field, "a flat array must have " + std::to_string(length) + " numbers here, got " +
                                  std::to_string(v->size()));
    return column ? Matrix(*v) : Matrix(v->transpose());
  }
  return matrix_from_json(value, field);
}

/// Zero-order hold at Ts of x' = Ac x + Bc u + w, E w w' = Wc dt (Van Loan, IEEE TAC 1978):
/// exp([[Ac, Bc], [0, 0]] Ts) = [[A, B], [0, I]]; exp([[-Ac, Wc], [0, Ac^T]] Ts) =
/// [[., F12], [0, F22]] with A = F22^T and W = F22^T F12 = int_0^Ts e^{Ac s} Wc e^{Ac^T s} ds.
void discretise_zoh(Plant& plant) {
  const Eigen::Index n = plant.A.rows(), m = plant.B.cols();
  const double Ts = plant.dt;
  Matrix M = Matrix::Zero(n + m, n + m);
  M.topLeftCorner(n, n) = plant.A * Ts;
  M.topRightCorner(n, m) = plant.B * Ts;
  const Matrix E = M.exp();
  Matrix H = Matrix::Zero(2 * n, 2 * n);
  H.topLeftCorner(n, n) = -plant.A * Ts;
  H.topRightCorner(n, n) = plant.W * Ts;
  H.bottomRightCorner(n, n) = plant.A.transpose() * Ts;
  const Matrix F = H.exp();
  plant.A_continuous = plant.A;
  plant.B_continuous = plant.B;
  plant.W_continuous = plant.W;
  plant.A = E.topLeftCorner(n, n);
  plant.B = E.topRightCorner(n, m);
  const Matrix F22t = F.bottomRightCorner(n, n).transpose();
  plant.W = F22t * F.topRightCorner(n, n);
  plant.W = 0.5 * (plant.W + plant.W.transpose()).eval();
  if (!plant.A.allFinite() || !plant.B.allFinite() || !plant.W.allFinite())
    throw InputError("plant.continuous", "the zero-order-hold discretisation overflowed (A Ts too large)");
}

Plant parse_plant(const json& value) {
  require_object(value, "plant");
  check_keys(value, "plant", {"A", "B", "W", "P0", "dt", "Ts", "C", "D", "V", "continuous"});
  const json* A = find(value, "A");
  const json* B = find(value, "B");
  if (!A) throw InputError("plant.A", "required (the n x n state matrix)");
  if (!B) throw InputError("plant.B", "required (the n x m input matrix)");

  Plant plant;
  plant.A = matrix_from_json(*A, "plant.A");
  if (plant.A.rows() != plant.A.cols()) {
    throw InputError("plant.A", "must be square, got " + shape(plant.A));
  }
  const Eigen::Index n = plant.A.rows();
  plant.B = read_implied(*B, "plant.B", n, /*column=*/true);
  if (plant.B.rows() != n) {
    throw InputError("plant.B", "expected " + std::to_string(n) + " rows to match A (" +
                                    shape(plant.A) + "), got " + std::to_string(plant.B.rows()));
  }
  plant.W = read_covariance(find(value, "W"), "W", n);
  plant.P0 = read_covariance(find(value, "P0"), "P0", n);
  const json* dt = find(value, "dt");
  const json* Ts = find(value, "Ts");
  if (dt && Ts) throw InputError("plant.dt", "give the sample time once: Ts (dt is its older name)");
  if (const json* sample = Ts ? Ts : dt) {
    const std::string field = Ts ? "plant.Ts" : "plant.dt";
    plant.dt = number_from_json(*sample, field);
    if (!(plant.dt > 0)) {
      throw InputError(field, "must be > 0 (the sample time in seconds), got " +
                                  internal::shortest_number(plant.dt));
    }
  }
  const Eigen::Index m = plant.B.cols();
  if (const json* C = find(value, "C")) {
    plant.C = read_implied(*C, "plant.C", n, /*column=*/false);
    if (plant.C.cols() != n)
      throw InputError("plant.C", "expected " + std::to_string(n) + " columns to match A, got " + shape(plant.C));
  }
  if (const json* V = find(value, "V")) {
    if (plant.C.size() == 0) throw InputError("plant.V", "needs plant.C (V is the covariance of v in y = C x + v)");
    const Eigen::Index p = plant.C.rows();
    plant.V = read_shaped(*V, "plant.V", p, p, "p x p, to match C");
    if (!is_symmetric(plant.V))
      throw InputError("plant.V", "must be symmetric positive definite (not symmetric: max |V - V^T| = " +
                                      computed((plant.V - plant.V.transpose()).cwiseAbs().maxCoeff()) + ")");
    if (!(min_symmetric_eigenvalue(plant.V) > 0))
      throw InputError("plant.V", "must be symmetric positive definite (smallest eigenvalue " +
                                      computed(min_symmetric_eigenvalue(plant.V)) + ")");
  } else if (plant.C.size() > 0) {
    plant.V = Matrix::Identity(plant.C.rows(), plant.C.rows());
  }
  if (const json* D = find(value, "D")) {
    if (plant.C.size() == 0) throw InputError("plant.D", "needs plant.C (y = C x + D u)");
    plant.D = matrix_from_json(*D, "plant.D");
    if (plant.D.rows() != plant.C.rows() || plant.D.cols() != m)
      throw InputError("plant.D", "expected " + shape(plant.C.rows(), m) + " (p x m), got " + shape(plant.D));
  }
  if (const json* continuous = find(value, "continuous")) {
    if (!continuous->is_boolean())
      throw InputError("plant.continuous", "expected true or false, got " + internal::describe_json(*continuous));
    if (continuous->get<bool>()) {
      if (!(plant.dt > 0)) throw InputError("plant.continuous", "needs plant.Ts (the hold's sample time)");
      discretise_zoh(plant);
    }
  }
  return plant;
}

GainSpec parse_gain(const json* value, Eigen::Index n, Eigen::Index m) {
  GainSpec gain;
  if (!value) {
    gain.source = GainSpec::Source::kLqr;
    gain.Q = Matrix::Identity(n, n);
    gain.R = Matrix::Identity(m, m);
    gain.defaulted = true;
    return gain;
  }
  require_object(*value, "gain");
  if (find(*value, "K")) throw InputError("gain.K", "covop calls the gain L, u = -L x: write gain.L");
  check_keys(*value, "gain", {"L", "lqr"});
  const json* L = find(*value, "L");
  const json* lqr = find(*value, "lqr");
  if (L && lqr) throw InputError("gain", "give exactly one of L or lqr, got both");
  if (!L && !lqr) throw InputError("gain", "give exactly one of L or lqr, got neither");

  if (L) {
    gain.source = GainSpec::Source::kGiven;
    gain.L = m == 1 ? read_implied(*L, "gain.L", n, /*column=*/false) : matrix_from_json(*L, "gain.L");
    if (gain.L.rows() != m || gain.L.cols() != n)
      throw InputError("gain.L", "expected " + shape(m, n) + " (m x n), got " + shape(gain.L));
    return gain;
  }
  // Only shapes here: Q PSD, R PD and detectability are design/'s checks (spec.hpp).
  require_object(*lqr, "gain.lqr");
  check_keys(*lqr, "gain.lqr", {"Q", "R"});
  gain.source = GainSpec::Source::kLqr;
  const json* Q = find(*lqr, "Q");
  const json* R = find(*lqr, "R");
  gain.Q = Q ? read_shaped(*Q, "gain.lqr.Q", n, n, "n x n") : Matrix::Identity(n, n);
  gain.R = R ? read_shaped(*R, "gain.lqr.R", m, m, "m x m") : Matrix::Identity(m, m);
  return gain;
}

/// A loss model (the top-level `loss`, field "loss", allows bernoulli and markov; a link's
/// `loss` allows every model). Keys of another model are refused with the model's own
/// keys listed; keys of no model with every allowed key listed.
LossSpec parse_loss(const json& value, const std::string& field, std::initializer_list<LossModel> allowed) {
  require_object(value, field);
  const auto keys_of = [](LossModel model) -> std::vector<std::string_view> {
    switch (model) {
      case LossModel::kBernoulli: return {"model", "p"};
      case LossModel::kMarkov: return {"model", "p", "q", "pi0"};
      case LossModel::kGilbertElliott: return {"model", "p", "q", "loss_good", "loss_bad", "pi0"};
      case LossModel::kChain: return {"model", "transition", "loss", "initial"};
    }
    return {};
  };
  std::vector<std::string_view> every;
  for (const LossModel model : allowed)
    for (const std::string_view key : keys_of(model))
      if (std::find(every.begin(), every.end(), key) == every.end()) every.push_back(key);
  for (const auto& [key, entry] : value.items()) {
    if (std::find(every.begin(), every.end(), key) == every.end()) {
      const std::string guess = closest_match(key, every.data(), every.size());
      throw InputError(child(field, key), "unknown key (allowed: " + list(every) + ")" +
                                              (guess.empty() ? "" : "; did you mean '" + guess + "'?"));
    }
  }
  const json* model = find(value, "model");
  std::string names;
  for (const LossModel m : allowed) names += (names.empty() ? "" : ", ") + std::string(to_string(m));
  if (!model) throw InputError(child(field, "model"), "required (one of " + names + ")");
  LossSpec loss;
  const std::string name = read_string(*model, child(field, "model"));
  loss.model = loss_model_from_string(name, child(field, "model"), allowed);
  const std::vector<std::string_view> used = keys_of(loss.model);
  for (const auto& [key, entry] : value.items()) {
    if (std::find(used.begin(), used.end(), key) == used.end())
      throw InputError(child(field, key), "not used by model " + name + " (allowed: " + list(used) + ")");
  }
  const auto probability = [&](std::string_view key) {
    const json* entry = find(value, key);
    const std::string where = child(field, key);
    if (!entry) throw InputError(where, "required for model " + name);
    return read_probability(*entry, where);
  };
  switch (loss.model) {
    case LossModel::kBernoulli:
      loss.p = probability("p");
      break;
    case LossModel::kMarkov:
    case LossModel::kGilbertElliott:
      loss.p = probability("p");
      loss.q = probability("q");
      if (loss.model == LossModel::kGilbertElliott) {
        loss.loss_good = probability("loss_good");
        loss.loss_bad = probability("loss_bad");
      }
      if (const json* pi0 = find(value, "pi0")) loss.pi0 = read_probability(*pi0, child(field, "pi0"));
      // T = I: every distribution is stationary, so the start must be given.
      if (loss.p + loss.q == 0 && !loss.pi0)
        throw InputError(field, "no stationary distribution (p = q = 0), give pi0");
      break;
    case LossModel::kChain:
      for (const auto key : {"transition", "loss", "initial"})
        if (!find(value, key)) throw InputError(child(field, key), "required for model chain");
      loss.transition = matrix_from_json(*find(value, "transition"), child(field, "transition"));
      loss.loss = read_vector(*find(value, "loss"), child(field, "loss"));
      loss.initial = read_vector(*find(value, "initial"), child(field, "initial"));
      break;
  }
  loss.process().validate(field);
  return loss;
}

LinkSpec parse_link(const json* value, const std::string& field, bool sensor) {
  LinkSpec link;  // absent: a lossless link
  if (!value) return link;
  require_object(*value, field);
  check_keys(*value, field, {"loss", "on_loss"});
  if (const json* loss = find(*value, "loss")) link.loss = parse_loss(*loss, child(field, "loss"), {LossModel::kBernoulli, LossModel::kMarkov, LossModel::kGilbertElliott, LossModel::kChain});
  if (const json* policy = find(*value, "on_loss")) {
    const std::string name = read_string(*policy, child(field, "on_loss"));
    if (name == "zero") {
      link.on_loss = OnLoss::kZero;
    } else if (name == "hold") {
      link.on_loss = OnLoss::kHold;
    } else if (sensor && name == "predict") {
      link.on_loss = OnLoss::kPredict;
    } else if (!sensor && name == "predict") {
      throw InputError(child(field, "on_loss"), "'predict' is a sensor policy (allowed here: zero, hold)");
    } else {
      throw InputError(child(field, "on_loss"), std::string("unknown policy '") + name + "' (allowed: zero, hold" +
                                                    (sensor ? ", predict)" : ")"));
    }
  }
  return link;
}

NetworkSpec parse_network(const json& value) {
  require_object(value, "network");
  check_keys(value, "network", {"sensor", "actuator", "acknowledged"});
  NetworkSpec network;
  network.sensor = parse_link(find(value, "sensor"), "network.sensor", true);
  network.actuator = parse_link(find(value, "actuator"), "network.actuator", false);
  if (const json* ack = find(value, "acknowledged")) {
    if (!ack->is_boolean())
      throw InputError("network.acknowledged", "expected true or false, got " + internal::describe_json(*ack));
    network.acknowledged = ack->get<bool>();
  }
  return network;
}

Channel parse_channel(const json& value) {
  require_object(value, "channel");
  check_keys(value, "channel", {"capacity_bits", "epsilon"});
  Channel channel;
  if (const json* capacity = find(value, "capacity_bits")) {
    const bool infinite = capacity->is_null() || (capacity->is_string() && *capacity == "inf");
    if (!infinite) {
      if (!capacity->is_number()) {
        throw InputError("channel.capacity_bits", "expected a number, \"inf\" or null, got " +
                                                      internal::describe_json(*capacity));
      }
      channel.capacity_bits = capacity->get<double>();
      if (!std::isfinite(channel.capacity_bits)) {
        throw InputError("channel.capacity_bits",
                         "must be finite (infinite capacity is written \"inf\" or null), got " +
                             internal::shortest_number(channel.capacity_bits));
      }
      if (channel.capacity_bits < 0) {
        throw InputError("channel.capacity_bits",
                         "must be >= 0, got " + internal::shortest_number(channel.capacity_bits));
      }
    }
  }
  if (const json* epsilon = find(value, "epsilon")) {
    channel.epsilon = number_from_json(*epsilon, "channel.epsilon");
    if (channel.epsilon <= 0) {
      throw InputError("channel.epsilon",
                       "must be > 0, got " + internal::shortest_number(channel.epsilon));
    }
  }
  return channel;
}

SimulationOptions parse_simulation(const json& value) {
  require_object(value, "simulation");
  check_keys(value, "simulation", {"steps", "trajectories", "seed", "quantizer"});
  constexpr auto kMaxCount = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
  constexpr auto kMaxSeed = std::numeric_limits<std::uint64_t>::max();
  SimulationOptions options;
  if (const json* steps = find(value, "steps")) {
    options.steps =
        static_cast<std::int64_t>(read_integer(*steps, "simulation.steps", 1, kMaxCount));
  }
  if (const json* trajectories = find(value, "trajectories")) {
    options.trajectories = static_cast<std::int64_t>(
        read_integer(*trajectories, "simulation.trajectories", 1, kMaxCount));
  }
  if (const json* seed = find(value, "seed")) {
    options.seed = read_integer(*seed, "simulation.seed", 0, kMaxSeed);
  }
  if (const json* quantizer = find(value, "quantizer")) {
    options.quantizer = quantizer_from_string(read_string(*quantizer, "simulation.quantizer"),
                                              "simulation.quantizer");
  }
  return options;
}

}  // namespace

void check_magnitudes(const Plant& plant, const Matrix& L) {
  // Norms computed from scaled entries so they do not overflow themselves.
  const auto norm = [](const Matrix& M) {
    const double scale = M.size() ? M.cwiseAbs().maxCoeff() : 0.0;
    if (!(scale > 0) || !std::isfinite(scale)) return scale;
    return scale * (M / scale).norm();
  };
  const auto refuse = [](const std::string& field, const std::string& what, double value,
                         double limit) {
    throw InputError(field, what + " = " + computed(value) + " exceeds the limit " +
                                computed(limit) +
                                " (the analysis forms products of these entries; rescale the "
                                "state or the input units)");
  };
  const double a = norm(plant.A);
  if (!(a <= kMaxMatrixNorm)) refuse("plant.A", "||A||_F", a, kMaxMatrixNorm);
  if (plant.B.size() && L.size() && L.rows() == plant.B.cols() && L.cols() == plant.A.rows()) {
    const double b = norm(plant.B), l = norm(L);
    // ||B L||_F <= ||B||_F ||L||_F; test the bound in logarithms (the product may overflow).
    if (b > 0 && l > 0 && std::log10(b) + std::log10(l) > std::log10(kMaxMatrixNorm)) {
      const double bl = norm(plant.B * (L / l)) * l;  // exact norm, scaled
      if (!(bl <= kMaxMatrixNorm)) {
        refuse("gain.L", "||B L||_F", bl, kMaxMatrixNorm);
      }
    }
    const double g = norm(plant.A - plant.B * L);
    if (!(g <= kMaxMatrixNorm)) refuse("gain.L", "||A - B L||_F", g, kMaxMatrixNorm);
  }
  const double w = norm(plant.W);
  if (!(w <= kMaxCovarianceNorm)) refuse("plant.W", "||W||_F", w, kMaxCovarianceNorm);
  const double p0 = norm(plant.P0);
  if (!(p0 <= kMaxCovarianceNorm)) refuse("plant.P0", "||P0||_F", p0, kMaxCovarianceNorm);
}

Spec parse_spec(const json& document) {
  if (!document.is_object()) {
    throw InputError("spec", "expected a JSON object at the top level, got " +
                                 internal::describe_json(document));
  }
  check_keys(document, "",
             {"name", "description", "plant", "gain", "loss", "network", "estimator", "cost", "channel", "simulation"});

  Spec spec;
  spec.name = "unnamed";
  if (const json* name = find(document, "name")) {
    spec.name = read_string(*name, "name");
    for (std::size_t i = 0; i < spec.name.size(); ++i) {
      const auto byte = static_cast<unsigned char>(spec.name[i]);
      if (byte < 0x20 || byte == 0x7F) {
        throw InputError("name", "must be one line of printable text (control character U+00" +
                                     std::string(1, "0123456789ABCDEF"[byte >> 4]) +
                                     std::string(1, "0123456789ABCDEF"[byte & 15]) + " at byte " +
                                     std::to_string(i) + ")");
      }
    }
    if (spec.name.size() > kMaxNameBytes) {
      throw InputError("name", "must be at most " + std::to_string(kMaxNameBytes) +
                                   " bytes (it titles reports and figures), got " +
                                   std::to_string(spec.name.size()));
    }
  }
  if (const json* description = find(document, "description")) {
    spec.description = read_string(*description, "description");
  }

  const json* plant = find(document, "plant");
  if (!plant) throw InputError("plant", "required (an object with A and B)");
  spec.plant = parse_plant(*plant);
  spec.gain = parse_gain(find(document, "gain"), spec.plant.n(), spec.plant.m());
  check_magnitudes(spec.plant, spec.gain.source == GainSpec::Source::kGiven ? spec.gain.L : Matrix());
  if (const json* loss = find(document, "loss")) spec.loss = parse_loss(*loss, "loss", {LossModel::kBernoulli, LossModel::kMarkov});
  if (const json* network = find(document, "network")) {
    if (spec.loss)
      throw InputError("network", "give either loss (the sensor link's shorthand, on_loss zero) or network, not both");
    spec.network = parse_network(*network);
  }
  if (const json* estimator = find(document, "estimator")) {
    require_object(*estimator, "estimator");
    check_keys(*estimator, "estimator", {"type", "K"});
    const json* type = find(*estimator, "type");
    if (!type) throw InputError("estimator.type", "required (allowed: kalman, fixed-gain)");
    const std::string name = read_string(*type, "estimator.type");
    if (name != "kalman" && name != "fixed-gain")
      throw InputError("estimator.type", "unknown estimator '" + name + "' (allowed: kalman, fixed-gain)");
    if (spec.plant.C.size() == 0) throw InputError("estimator", "needs plant.C (the estimator filters y = C x + v)");
    if (spec.plant.D.size() > 0 && spec.plant.D.cwiseAbs().maxCoeff() > 0)
      throw InputError("plant.D", "must be zero with an estimator in this version (y = C x + v)");
    EstimatorSpec e;
    const json* K = find(*estimator, "K");
    if (name == "kalman") {
      if (K) throw InputError("estimator.K", "not used by the kalman estimator (its gain varies with the arrivals)");
    } else {
      e.type = EstimatorSpec::Type::kFixedGain;
      if (!K) throw InputError("estimator.K", "required for fixed-gain (an n x p matrix, or \"kalman\")");
      if (K->is_string()) {
        if (read_string(*K, "estimator.K") != "kalman")
          throw InputError("estimator.K", "expected an n x p matrix or \"kalman\" (the steady-state Kalman gain)");
        e.kalman_gain = true;
      } else {
        e.K = read_shaped(*K, "estimator.K", spec.plant.n(), spec.plant.C.rows(), "n x p, to match A and C");
      }
    }
    spec.estimator = e;
    // The fixed-gain loop is a jump system like any network: the shorthand `loss` becomes
    // its sensor link (on a loss the filter predicts), so every command takes that path.
    if (e.type == EstimatorSpec::Type::kFixedGain && !spec.network) {
      NetworkSpec network;
      if (spec.loss) network.sensor.loss = *spec.loss;
      spec.network = network;
      spec.loss.reset();
    }
  }
  if (const json* cost = find(document, "cost")) {
    require_object(*cost, "cost");
    check_keys(*cost, "cost", {"Q", "R"});
    const Eigen::Index n = spec.plant.n(), m = spec.plant.m();
    CostWeights weights{Matrix::Identity(n, n), Matrix::Identity(m, m)};
    if (const json* Q = find(*cost, "Q")) weights.Q = read_shaped(*Q, "cost.Q", n, n, "n x n");
    if (const json* R = find(*cost, "R")) weights.R = read_shaped(*R, "cost.R", m, m, "m x m");
    if (!is_positive_semidefinite(weights.Q)) throw InputError("cost.Q", "must be symmetric positive semidefinite");
    if (!is_positive_semidefinite(weights.R)) throw InputError("cost.R", "must be symmetric positive semidefinite");
    spec.cost = weights;
  }
  if (const json* channel = find(document, "channel")) spec.channel = parse_channel(*channel);
  if (const json* simulation = find(document, "simulation")) {
    spec.simulation = parse_simulation(*simulation);
  }
  return spec;
}

Spec parse_spec_text(const std::string& bytes) {
  return parse_spec(parse_json_document(bytes, "spec"));
}

SpecFile load_spec_file(const std::string& path) {
  const std::string bytes = read_document_file(path, "spec");
  const json document = parse_json_document(bytes, "spec");
  SpecFile file{parse_spec(document), path, content_hash(bytes)};
  if (!document.contains("name")) {
    // A file name is any bytes: keep the default name printable and within the limit.
    file.spec.name = printable_text(std::filesystem::path(path).stem().string(), kMaxNameBytes);
  }
  return file;
}

nlohmann::json loss_to_json(const LossSpec& loss) {
  nlohmann::json out = {{"model", std::string(to_string(loss.model))}};
  switch (loss.model) {
    case LossModel::kBernoulli:
      out["p"] = loss.p;
      break;
    case LossModel::kGilbertElliott:
      out["loss_good"] = loss.loss_good;
      out["loss_bad"] = loss.loss_bad;
      [[fallthrough]];
    case LossModel::kMarkov:
      out["p"] = loss.p;
      out["q"] = loss.q;
      if (loss.pi0) out["pi0"] = *loss.pi0;
      break;
    case LossModel::kChain:
      out["transition"] = matrix_to_json(loss.transition);
      out["loss"] = matrix_to_json(Matrix(loss.loss.transpose()))[0];
      out["initial"] = matrix_to_json(Matrix(loss.initial.transpose()))[0];
      break;
  }
  return out;
}

std::string content_hash(const std::string& bytes) {
  // 64-bit FNV-1a (Fowler, Noll, Vo): offset basis and prime from the reference definition.
  constexpr std::uint64_t kOffsetBasis = 14695981039346656037ULL;
  constexpr std::uint64_t kPrime = 1099511628211ULL;
  std::uint64_t hash = kOffsetBasis;
  for (const unsigned char byte : bytes) {
    hash ^= byte;
    hash *= kPrime;
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016" PRIx64, hash);
  return std::string("fnv1a64:") + hex;
}

}  // namespace covop
