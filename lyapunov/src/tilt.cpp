#include "covop/lyapunov/tilt.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>
#include <stdexcept>
#include <string>

#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/tolerances.hpp"
#include "roots.hpp"

namespace covop::lyapunov {

std::string_view to_string(FourthMomentVerdict verdict) {
  switch (verdict) {
    case FourthMomentVerdict::kFinite: return "finite";
    case FourthMomentVerdict::kInfinite: return "infinite";
    case FourthMomentVerdict::kUndetermined: return "undetermined";
  }
  return "undetermined";
}

TiltedChain exponential_tilt(const SwitchChain& chain, const std::array<double, 2>& a) {
  if (!(a[0] >= 0) || !(a[1] >= 0) || !std::isfinite(a[0]) || !std::isfinite(a[1]))
    throw std::invalid_argument("exponential_tilt: mode factors must be finite and >= 0");
  // M = diag(a) T, a nonnegative 2x2 matrix; its Perron root and right vector in closed form.
  const double m00 = a[0] * chain.transition(0, 0), m01 = a[0] * chain.transition(0, 1);
  const double m10 = a[1] * chain.transition(1, 0), m11 = a[1] * chain.transition(1, 1);
  const double half_trace = 0.5 * (m00 + m11);
  const double rho = half_trace + std::sqrt(0.25 * (m00 - m11) * (m00 - m11) + m01 * m10);
  // (M - rho I) v = 0: v = (m01, rho - m00), or (rho - m11, m10) when the first row vanishes.
  std::array<double, 2> v = {m01, rho - m00};
  if (std::abs(v[0]) + std::abs(v[1]) <= kTinyScale || v[0] <= 0 || v[1] <= 0) v = {rho - m11, m10};
  if (!(v[0] > 0) || !(v[1] > 0)) v = {1.0, 1.0};  // reducible chain: no positive Perron vector
  TiltedChain t;
  t.rho = rho;
  t.v = v;
  if (a[0] > 0 && a[1] > 0) {
    auto tilted = [&](int i, int j) { return a[i] * chain.transition(i, j) * v[j] / (rho * v[i]); };
    t.chain.off_after_on = tilted(0, 1) / (tilted(0, 0) + tilted(0, 1));
    t.chain.off_after_off = tilted(1, 1) / (tilted(1, 0) + tilted(1, 1));
  } else {
    // A mode with a_i = 0 (a deadbeat closed loop at infinite capacity) ends every
    // product through it, so the Perron vector is nonnegative with v_i = 0 and the tilted
    // rows T_ij v_j / sum_l T_il v_l (the a_i / (rho v_i) factor cancels in the
    // normalisation) never enter that mode. Transitions the proposal cannot make then only
    // lead to zero-weight terms, so the estimator stays unbiased. Where no mode grows
    // (rho = 0) or a row cannot reach the surviving mode, the loss chain's row is kept.
    const int alive = a[0] > 0 ? 0 : 1;
    t.v = {0.0, 0.0};
    t.v[alive] = 1.0;
    const bool grows = rho > 0 && a[alive] > 0;
    const auto tilted_off = [&](int i) {
      if (!grows || !(chain.transition(i, alive) > 0)) return chain.transition(i, 1);
      return alive == 1 ? 1.0 : 0.0;
    };
    t.chain.off_after_on = tilted_off(0);
    t.chain.off_after_off = tilted_off(1);
  }
  t.chain.initial_off = 0.5;
  return t;
}

double product_growth(const SwitchChain& chain, const std::array<double, 2>& a) {
  return exponential_tilt(chain, a).rho;
}

double fourth_moment_growth(const SwitchChain& chain, const std::array<double, 2>& a) {
  return product_growth(chain, {a[0] * a[0], a[1] * a[1]});
}

ValueTilt value_tilt(const SwitchChain& chain, const VectorModeModel& model) {
  const int n = static_cast<int>(model.F[0].rows());
  const auto adjoint = [&](const std::array<Matrix, 2>& Z) {
    std::array<Matrix, 2> image;
    const std::array<Matrix, 2> pulled = {model.F[0].transpose() * Z[0] * model.F[0],
                                          model.F[1].transpose() * Z[1] * model.F[1]};
    for (int i = 0; i < 2; ++i) image[i] = chain.transition(i, 0) * pulled[0] + chain.transition(i, 1) * pulled[1];
    return image;
  };
  std::array<Matrix, 2> Z = {Matrix::Identity(n, n), Matrix::Identity(n, n)};
  double rho = 0;
  for (int sweep = 0; sweep < 20000; ++sweep) {
    const std::array<Matrix, 2> image = adjoint(Z);
    const double size = Z[0].trace() + Z[1].trace();
    const double estimate = (image[0].trace() + image[1].trace()) / size;
    std::array<Matrix, 2> next = {image[0] + estimate * Z[0], image[1] + estimate * Z[1]};
    const double next_size = next[0].trace() + next[1].trace();
    if (!(next_size > 0) || !std::isfinite(next_size)) break;  // nilpotent: keep the last Z
    for (auto& z : next) z *= 2.0 * n / next_size;
    const double change = ((next[0] - Z[0]).norm() + (next[1] - Z[1]).norm()) / (2.0 * n);
    Z = std::move(next);
    rho = estimate;
    if (change < internal::kTiltPowerTolerance) break;
  }
  ValueTilt tilt;
  const double floor = internal::kTiltValueFloor * (Z[0].trace() + Z[1].trace()) / (2.0 * n);
  for (int j = 0; j < 2; ++j) {
    Matrix z = 0.5 * (Z[j] + Z[j].transpose());
    z.diagonal().array() += std::max(floor, kTinyScale);
    tilt.value[j] = z;
  }
  tilt.rho = rho;
  // The first mode: pi(s) <Z_s, W>, half and half with the uniform law.
  const double moves = chain.off_after_on + 1.0 - chain.off_after_off;  // p + q
  const double pi_off = moves > 0 ? chain.off_after_on / moves : chain.initial_off;
  const std::array<double, 2> mass = {(1 - pi_off) * std::max(0.0, tilt.value[0].cwiseProduct(model.W).sum()),
                                      pi_off * std::max(0.0, tilt.value[1].cwiseProduct(model.W).sum())};
  const double total = mass[0] + mass[1];
  for (int s = 0; s < 2; ++s) tilt.initial[s] = 0.25 + (total > 0 && std::isfinite(total) ? 0.5 * mass[s] / total : 0.25);
  return tilt;
}

namespace {

/// X <- (F (x) F (x) F (x) F) X for a 4-tensor stored as n^4 values, index ((a n + b) n + c) n + d:
/// F applied along each index in turn (O(4 n^5)).
void apply_fourth(const Matrix& F, const std::vector<double>& X, std::vector<double>& out, std::vector<double>& work) {
  const int n = static_cast<int>(F.rows());
  const std::size_t N = static_cast<std::size_t>(n) * n * n * n;
  std::vector<double>* src = &work;
  std::vector<double>* dst = &out;
  *src = X;
  // Along axis `axis` with stride s: y[.. a ..] = sum_b F(a, b) x[.. b ..].
  std::size_t stride = static_cast<std::size_t>(n) * n * n;
  for (int axis = 0; axis < 4; ++axis, stride /= n) {
    dst->assign(N, 0.0);
    const std::size_t block = stride * n;
    for (std::size_t base = 0; base < N; base += block)
      for (std::size_t inner = 0; inner < stride; ++inner)
        for (int a = 0; a < n; ++a) {
          double sum = 0;
          for (int b = 0; b < n; ++b) sum += F(a, b) * (*src)[base + b * stride + inner];
          (*dst)[base + a * stride + inner] = sum;
        }
    std::swap(src, dst);
  }
  if (src != &out) out = *src;
}

}  // namespace

FourthMomentGrowth fourth_moment_growth_exact(const SwitchChain& chain, const std::array<Matrix, 2>& F) {
  FourthMomentGrowth g;
  const int n = static_cast<int>(F[0].rows());
  // Symmetric 4-tensors are coordinated by their entries at sorted indices a <= b <= c <= d
  // (the basis tensor E_m has ones at every permutation of the multiset m).
  std::vector<std::array<int, 4>> multisets;
  for (int a = 0; a < n; ++a)
    for (int b = a; b < n; ++b)
      for (int c = b; c < n; ++c)
        for (int d = c; d < n; ++d) multisets.push_back({a, b, c, d});
  const int D = static_cast<int>(multisets.size());  // C(n + 3, 4)
  g.method = "spectral radius of the mode-coupled fourth-moment operator sum_i T_ij F_i^(x4) on symmetric 4-tensors "
             "(dimension C(n+3,4) = " + std::to_string(D) + " per mode; columns applied matrix-free, dense eigenvalues)";
  if (n > kMaxFourthMomentDimension) {
    g.method += "; not run: n = " + std::to_string(n) + " > " + std::to_string(kMaxFourthMomentDimension);
    return g;
  }
  const std::size_t N = static_cast<std::size_t>(n) * n * n * n;
  const auto at = [n](const std::array<int, 4>& i) {
    return ((static_cast<std::size_t>(i[0]) * n + i[1]) * n + i[2]) * n + i[3];
  };
  Matrix M = Matrix::Zero(2 * D, 2 * D);
  std::vector<double> basis(N), image, work;
  for (int m = 0; m < D; ++m) {
    std::fill(basis.begin(), basis.end(), 0.0);
    std::array<int, 4> perm = multisets[m];  // sorted: next_permutation visits every distinct order
    do basis[at(perm)] = 1.0;
    while (std::next_permutation(perm.begin(), perm.end()));
    for (int i = 0; i < 2; ++i) {
      apply_fourth(F[i], basis, image, work);
      for (int j = 0; j < 2; ++j) {
        const double t = chain.transition(i, j);
        if (t == 0) continue;
        for (int r = 0; r < D; ++r) M(j * D + r, i * D + m) = t * image[at(multisets[r])];
      }
    }
  }
  if (!M.allFinite()) {
    g.method += "; the operator overflows the double range";
    return g;
  }
  const Eigen::EigenSolver<Matrix> solver(M, false);
  if (solver.info() != Eigen::Success) {
    g.method += "; the dense eigensolve failed";
    return g;
  }
  g.rho = solver.eigenvalues().cwiseAbs().maxCoeff();
  g.converged = true;
  // Within rounding of 1 the sign of rho - 1 is not decided by a dense eigensolve.
  if (std::abs(g.rho - 1) <= internal::kFourthMomentUndecided) g.verdict = FourthMomentVerdict::kUndetermined;
  else g.verdict = g.rho < 1 ? FourthMomentVerdict::kFinite : FourthMomentVerdict::kInfinite;
  return g;
}

std::optional<double> markov_tail_index(const SwitchChain& chain, const std::array<double, 2>& a) {
  if (std::max(a[0], a[1]) <= 1.0 || std::min(a[0], a[1]) <= 0.0) return std::nullopt;
  // f(kappa) = log rho(diag(a^(kappa/2)) T) is convex with f(0) = 0; a root kappa > 0 exists
  // iff f decreases at 0 (almost-sure stability) and some mode expands.
  // a_i^(kappa/2) overflows for large kappa: f is then undefined (nullopt), not a crash.
  auto f = [&](double kappa) -> std::optional<double> {
    const std::array<double, 2> powers = {std::pow(a[0], 0.5 * kappa), std::pow(a[1], 0.5 * kappa)};
    if (!std::isfinite(powers[0]) || !std::isfinite(powers[1])) return std::nullopt;
    return std::log(exponential_tilt(chain, powers).rho);
  };
  const std::optional<double> at_small = f(internal::kMarkovTailIndexKappa);
  if (!at_small || *at_small >= 0.0) return std::nullopt;
  // Still negative where a_i^(kappa/2) overflows (e.g. p = 0: the expanding mode is never
  // visited), or past kappa = 1e4: no finite tail index.
  return internal::kesten_exponent(f, internal::kMarkovTailIndexKappa, 1e4, internal::kMarkovTailIndexWidth);
}

ScalarModeModel scalar_mode_model(double alpha, double b, double l, double noise_variance,
                                  double initial_variance, double capacity_bits, double epsilon) {
  const double c = alpha - b * l;
  const bool finite = !std::isinf(capacity_bits);
  const double G = finite ? paper::quant_weight(b, l) : 0.0;
  const double eta_g = finite ? paper::eta(capacity_bits) * G : 0.0;
  ScalarModeModel m;
  m.a = {c * c + eta_g, alpha * alpha};
  m.b = {noise_variance + G * epsilon, noise_variance};
  m.s0 = initial_variance;
  return m;
}

VectorModeModel vector_mode_model(const Matrix& A, const Matrix& B, const Matrix& L,
                                  const Matrix& W, const Matrix& P0, double capacity_bits,
                                  double epsilon) {
  VectorModeModel m;
  const Matrix closed_loop = A - B * L;
  m.F = {closed_loop, A};
  m.W = W;
  m.P0 = P0;
  if (!std::isinf(capacity_bits)) {
    const double n = static_cast<double>(A.rows());
    const Matrix BL = B * L;
    m.noise_direction = BL * BL.transpose() / 12.0;
    m.step_factor = {std::pow(std::abs(closed_loop.determinant()), 2.0 / n),
                     std::pow(std::abs(A.determinant()), 2.0 / n)};
    m.step_forcing = 2.0 * M_PI * M_E * std::exp2(-2.0 * capacity_bits / n) *
                         std::pow(std::abs(W.determinant()), 1.0 / n) + epsilon;
    m.d0 = paper::eta(capacity_bits) * std::pow(std::abs(P0.determinant()), 1.0 / n) + epsilon;
  }
  return m;
}

std::vector<double> scalar_model_second_moment(const ScalarModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps) {
  // q_j(k) = E[s_k 1{gamma_k = j}], pi_j(k) = P(gamma_k = j):
  // E s_{k+1} 1{gamma_{k+1} = j} = sum_i T_ij (a_i q_i(k) + b_i pi_i(k)); s_0 is independent of gamma_0.
  std::vector<double> out;
  out.reserve(steps + 1);
  std::array<double, 2> pi = {chain.initial(0), chain.initial(1)};
  std::array<double, 2> q = {pi[0] * model.s0, pi[1] * model.s0};
  out.push_back(model.s0);
  for (std::int64_t k = 0; k < steps; ++k) {
    std::array<double, 2> q_next{}, pi_next{};
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i) {
        q_next[j] += chain.transition(i, j) * (model.a[i] * q[i] + model.b[i] * pi[i]);
        pi_next[j] += chain.transition(i, j) * pi[i];
      }
    q = q_next;
    pi = pi_next;
    out.push_back(q[0] + q[1]);
  }
  return out;
}

std::vector<double> vector_model_second_moment(const VectorModeModel& model,
                                               const SwitchChain& chain, std::int64_t steps) {
  // Q_j(k) = E[P_{k|gamma} 1{gamma_k = j}], D_j(k) = E[Delta_k^2 1{gamma_k = j}]:
  //   Q_j(k+1) = sum_i T_ij (F_i Q_i F_i^T + pi_i W + [i = ON] N D_i),
  //   D_j(k+1) = sum_i T_ij (m_i D_i + pi_i c).
  const bool quantized = model.quantized();
  std::array<double, 2> pi = {chain.initial(0), chain.initial(1)};
  std::array<Matrix, 2> Q = {pi[0] * model.P0, pi[1] * model.P0};
  std::array<double, 2> D = {pi[0] * model.d0, pi[1] * model.d0};
  std::vector<double> out;
  out.reserve(steps + 1);
  out.push_back(model.P0.trace());
  for (std::int64_t k = 0; k < steps; ++k) {
    std::array<Matrix, 2> image;
    for (int i = 0; i < 2; ++i) {
      image[i] = model.F[i] * Q[i] * model.F[i].transpose() + pi[i] * model.W;
      if (quantized && i == 0) image[i] += D[i] * model.noise_direction;
    }
    std::array<Matrix, 2> Q_next;
    std::array<double, 2> D_next{}, pi_next{};
    for (int j = 0; j < 2; ++j) {
      Q_next[j] = chain.transition(0, j) * image[0] + chain.transition(1, j) * image[1];
      for (int i = 0; i < 2; ++i) {
        if (quantized) D_next[j] += chain.transition(i, j) * (model.step_factor[i] * D[i] + pi[i] * model.step_forcing);
        pi_next[j] += chain.transition(i, j) * pi[i];
      }
    }
    Q = std::move(Q_next);
    D = D_next;
    pi = pi_next;
    out.push_back(Q[0].trace() + Q[1].trace());
  }
  return out;
}

}  // namespace covop::lyapunov
