// `covop bench lyapunov --n N [--seed S] [--repeat R] [--json]`: speed of the
// generalized Lyapunov solvers against one one-term Stein solve, in one run.
// Problem: A = randn(n, n) scaled to rho(A) = 1.2, B = randn(n, 1) (Philox
// streams 0 and 1 under the seed), LQR gain with Q = I, R = 1, p = p*/2, W = I.
#include <algorithm>
#include <chrono>
#include <memory>
#include <sstream>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/core/random.hpp"
#include "covop/core/version.hpp"
#include "covop/design/dare.hpp"
#include "covop/lyapunov/generalized.hpp"
#include "covop/lyapunov/stability.hpp"
#include "covop/core/draws.hpp"
#include "covop/core/simulator.hpp"
#include "covop/lyapunov/region.hpp"
#include "covop/lyapunov/stein.hpp"
#include "analyze.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include <Eigen/Eigenvalues>

namespace covop::app {
namespace {

struct BenchOptions {
  int n = 40;
  std::uint64_t seed = 1;
  int repeat = 7;
  /// The dense n(n+1)/2 solve costs O(n^6): skipped above this n.
  int dense_max_n = 80;
};

struct Timing {
  std::string name;
  double median_seconds = 0;
  double relative_residual = 0;
  int iterations = 0;
  int repeats = 0;
};

template <class Solve>
Timing time_median(const std::string& name, int repeat, Solve solve) {
  Timing t;
  t.name = name;
  t.repeats = repeat;
  std::vector<double> seconds;
  for (int r = 0; r < repeat; ++r) {
    const auto start = std::chrono::steady_clock::now();
    const Summary s = solve();
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    if (!s.converged()) throw std::runtime_error(name + " did not converge: " + s.brief());
    t.relative_residual = s.relative_residual;
    t.iterations = s.iterations;
  }
  std::sort(seconds.begin(), seconds.end());
  t.median_seconds = seconds[seconds.size() / 2];
  return t;
}

void run_bench_lyapunov(const BenchOptions& o, const GlobalOptions& global) {
  if (o.n < 2 || o.n > 400) throw InputError("--n", "must be in [2, 400], got " + std::to_string(o.n));
  if (o.repeat < 1) throw InputError("--repeat", "must be >= 1");
  const int n = o.n;
  Matrix A = standard_normal_matrix(n, n, o.seed, 0);
  A *= 1.2 / spectral_radius(A);
  const Matrix B = standard_normal_matrix(n, 1, o.seed, 1);
  const design::DareResult lqr =
      design::dlqr(A, B, Matrix::Identity(n, n), Matrix::Identity(1, 1));
  if (!lqr.summary.converged()) throw std::runtime_error("LQR failed: " + lqr.summary.brief());
  const Matrix G = A - B * lqr.L;
  const lyapunov::CriticalProbability crit = lyapunov::critical_loss_probability(A, G);
  const double p = 0.5 * crit.critical_p;
  const lyapunov::BernoulliOperator op(A, G, p);
  const Matrix W = Matrix::Identity(n, n);

  std::vector<Timing> timings;
  timings.push_back(time_median("stein", o.repeat, [&] {
    return lyapunov::solve_stein(G, W, 1.0 - p).summary;
  }));
  auto generalized = [&](lyapunov::GeneralizedMethod method) {
    lyapunov::GeneralizedOptions options;
    options.method = method;
    return [&op, &W, options] { return lyapunov::solve_generalized_lyapunov(op, W, options).summary; };
  };
  timings.push_back(time_median("krylov", o.repeat, generalized(lyapunov::GeneralizedMethod::kKrylov)));
  timings.push_back(time_median("splitting", o.repeat, generalized(lyapunov::GeneralizedMethod::kSplitting)));
  const bool dense = n <= o.dense_max_n;
  if (dense)  // O(n^6): a single solve above n = 40 keeps the run short
    timings.push_back(time_median("kronecker", n > 40 ? 1 : o.repeat,
                                  generalized(lyapunov::GeneralizedMethod::kKronecker)));
  auto find = [&](const std::string& name) -> const Timing* {
    for (const auto& t : timings)
      if (t.name == name) return &t;
    return nullptr;
  };
  const double krylov_over_stein = find("krylov")->median_seconds / find("stein")->median_seconds;
  const double splitting_over_stein = find("splitting")->median_seconds / find("stein")->median_seconds;
  std::optional<double> kronecker_over_krylov;
  if (dense) kronecker_over_krylov = find("kronecker")->median_seconds / find("krylov")->median_seconds;

  std::string text;
  if (global.json) {
    nlohmann::json out = {{"covop_version", kVersion}, {"command", "bench lyapunov"},
                          {"n", n}, {"seed", o.seed}, {"repeat", o.repeat},
                          {"p", finite_number(p, "p")},
                          {"critical_p", finite_number(crit.critical_p, "critical_p")}};
    nlohmann::json methods = nlohmann::json::object();
    for (const auto& t : timings)
      methods[t.name] = {{"median_seconds", finite_number(t.median_seconds, "median_seconds")},
                         {"relative_residual", finite_number(t.relative_residual, "relative_residual")},
                         {"iterations", t.iterations},
                         {"repeats", t.repeats}};
    out["methods"] = methods;
    out["ratios"] = {{"krylov_over_stein", finite_number(krylov_over_stein, "ratio")},
                     {"splitting_over_stein", finite_number(splitting_over_stein, "ratio")},
                     {"kronecker_over_krylov", number_or_null(kronecker_over_krylov, "ratio")}};
    if (!dense) out["skipped"] = {"kronecker"};
    text = out.dump(2) + "\n";
  } else {
    std::ostringstream out;
    out << "covop bench lyapunov: n = " << n << ", seed = " << o.seed << ", p = p*/2 = "
        << format_number(p, 6) << " (p* = " << format_number(crit.critical_p, 8) << ")\n\n";
    char line[160];
    std::snprintf(line, sizeof line, "  %-10s %14s %12s %18s\n", "method", "median [ms]", "iterations",
                  "relative residual");
    out << line;
    for (const auto& t : timings) {
      std::snprintf(line, sizeof line, "  %-10s %14.4f %12d %18.3e\n", t.name.c_str(),
                    1e3 * t.median_seconds, t.iterations, t.relative_residual);
      out << line;
    }
    if (!dense) out << "  kronecker  skipped (n > " << o.dense_max_n << ")\n";
    out << "\n  krylov / stein      " << format_number(krylov_over_stein, 4) << "\n"
        << "  splitting / stein   " << format_number(splitting_over_stein, 4) << "\n";
    if (kronecker_over_krylov)
      out << "  kronecker / krylov  " << format_number(*kronecker_over_krylov, 4) << "\n";
    text = out.str();
  }
  write_output(std::nullopt, text);
}

/// A file removed when this goes out of scope.
struct TemporaryFile {
  std::string path;
  ~TemporaryFile() { std::remove(path.c_str()); }
};

/// Writes a benchmark's spec to `path` (removed with the returned handle).
TemporaryFile write_temporary_spec(const nlohmann::json& spec, const std::string& path) {
  std::ofstream file(path);
  file << spec.dump();
  if (!file) throw std::runtime_error("cannot write the benchmark's spec to " + path);
  return TemporaryFile{path};
}

struct BenchAnalyzeOptions {
  int n = 40;
  std::string model = "bernoulli";
  std::uint64_t seed = 1;
  int repeat = 0;  ///< 0: 3 up to n = 80, 1 above
  std::optional<std::string> export_problem;
  bool network = false;  ///< also the two-link loop with actuator hold (see run_bench_analyze)
};

/// One timed part of `analyze`: median wall time, the solver's residual and its work.
/// The dense reference's Perron root, polished: the two-sided Rayleigh quotient
/// u^T M v / u^T v of the dense right and left Perron vectors (of M and M^T). Its error is
/// second order in the eigenvector errors, where the eigenvalue the dense QR returns is
/// first order (eps ||M|| kappa: 1e-10 relative and worse at n = 20 for the seeded
/// plants, whose operators are strongly non-normal).
double polished_dense_rho(const Matrix& M) {
  const auto perron = [](const Matrix& X) {
    Eigen::EigenSolver<Matrix> eig(X, /*computeEigenvectors=*/true);
    Eigen::Index top = 0;
    eig.eigenvalues().cwiseAbs().maxCoeff(&top);
    Vector v = eig.eigenvectors().col(top).real();
    if (v.norm() < 1e-300) v = eig.eigenvectors().col(top).imag();
    return std::make_pair(std::abs(eig.eigenvalues()(top)), Vector(v / v.norm()));
  };
  const auto [lambda, v] = perron(M);
  const Vector u = perron(M.transpose()).second;
  const double overlap = u.dot(v);
  if (!(std::abs(overlap) > 1e-12)) return lambda;  // no usable left vector: unpolished
  return u.dot(M * v) / overlap;
}

struct PartTiming {
  double median_seconds = 0;
  Summary summary;
};

template <class Run>
PartTiming time_part(int repeat, Run run) {
  PartTiming t;
  std::vector<double> seconds;
  for (int r = 0; r < repeat; ++r) {
    const auto start = std::chrono::steady_clock::now();
    t.summary = run();
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  std::sort(seconds.begin(), seconds.end());
  t.median_seconds = seconds[seconds.size() / 2];
  return t;
}

/// `covop bench analyze`: the seeded problem of `bench lyapunov` (A = randn scaled to
/// rho(A) = 1.2, B = randn(n, 1), LQR gain Q = I, R = I) with Bernoulli losses p = 0.05 or
/// Markov losses (p, q) = (0.05, 0.5): `analyze` end to end on a spec of it, then each
/// part alone on the same matrices, and for n <= 40 the dense n(n+1)/2 references.
void run_bench_analyze(const BenchAnalyzeOptions& o, const GlobalOptions& global) {
  if (o.n < 2 || o.n > 400) throw InputError("--n", "must be in [2, 400], got " + std::to_string(o.n));
  if (o.model != "bernoulli" && o.model != "markov")
    throw InputError("--model", "must be bernoulli or markov, got '" + o.model + "'");
  if (o.repeat < 0) throw InputError("--repeat", "must be >= 1 (or 0 for the default: 3 runs up to n = 80, 1 above), got " + std::to_string(o.repeat));
  const int n = o.n;
  const int repeat = o.repeat > 0 ? o.repeat : (n <= 80 ? 3 : 1);
  const bool markov = o.model == "markov";
  const double p = 0.05, q = 0.5;
  Matrix A = standard_normal_matrix(n, n, o.seed, 0);
  A *= 1.2 / spectral_radius(A);
  const Matrix B = standard_normal_matrix(n, 1, o.seed, 1);
  const Matrix W = Matrix::Identity(n, n);

  // The spec a user would write: the plant, W = I, the losses; the default gain is the
  // LQR gain with Q = I, R = I.
  nlohmann::json spec = {{"name", "bench-analyze"},
                         {"plant", {{"A", matrix_to_json(A)}, {"B", matrix_to_json(B)}, {"W", matrix_to_json(W)}}}};
  spec["loss"] = markov ? nlohmann::json{{"model", "markov"}, {"p", p}, {"q", q}}
                        : nlohmann::json{{"model", "bernoulli"}, {"p", p}};
  std::string spec_path = (std::filesystem::temp_directory_path() /
                           ("covop-bench-analyze-" + std::to_string(::getpid()) + ".json")).string();
  const TemporaryFile remove = write_temporary_spec(spec, spec_path);

  Analysis analysis;
  std::vector<double> total;
  for (int r = 0; r < repeat; ++r) {
    const auto start = std::chrono::steady_clock::now();
    analysis = run_analysis(spec_path, LossOverrides{});
    total.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  std::sort(total.begin(), total.end());
  const double total_seconds = total[total.size() / 2];
  const Matrix& G = analysis.closed_loop;

  // --network: the same plant and gain with both links Bernoulli and the actuator holding
  // its last input (4 modes, z = [x; u_{k-1}]), each link at a quarter of the single-link
  // p* (so that the loop is stable and its critical values are inner roots), analyzed end
  // to end in the same run, alternating with the single-link spec so that the ratio sees
  // the same machine.
  std::optional<Analysis> network_analysis;
  std::optional<double> network_seconds, network_ratio;
  double link_p = 0;
  if (o.network) {
    nlohmann::json two = spec;
    two.erase("loss");
    two["name"] = "bench-analyze-network";
    link_p = 0.25 * analysis.critical.critical_p;
    two["network"] = {{"sensor", {{"loss", {{"model", "bernoulli"}, {"p", link_p}}}}},
                      {"actuator", {{"loss", {{"model", "bernoulli"}, {"p", link_p}}}, {"on_loss", "hold"}}}};
    const std::string two_path = spec_path + ".network.json";
    const TemporaryFile remove_two = write_temporary_spec(two, two_path);
    std::vector<double> seconds, ratios;
    for (int r = 0; r < repeat; ++r) {
      const auto start = std::chrono::steady_clock::now();
      network_analysis = run_analysis(two_path, LossOverrides{});
      const double t_two = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const auto mid = std::chrono::steady_clock::now();
      (void)run_analysis(spec_path, LossOverrides{});
      const double t_one = std::chrono::duration<double>(std::chrono::steady_clock::now() - mid).count();
      seconds.push_back(t_two);
      ratios.push_back(t_two / t_one);
    }
    std::sort(seconds.begin(), seconds.end());
    std::sort(ratios.begin(), ratios.end());
    network_seconds = seconds[seconds.size() / 2];
    network_ratio = ratios[ratios.size() / 2];
  }

  std::vector<std::pair<std::string, PartTiming>> parts;
  double rho = 0;
  // The same three parts for either operator; `steady` solves its steady state.
  auto time_parts = [&](const auto& op, auto steady) {
    parts.emplace_back("spectral_radius", time_part(repeat, [&] {
      const auto r = lyapunov::spectral_radius(op);
      rho = r.value;
      return r.summary;
    }));
    parts.emplace_back("critical_p", time_part(repeat, [&] {
      return lyapunov::critical_loss_probability(A, G).summary;
    }));
    if (rho < 1) parts.emplace_back("steady_state", time_part(repeat, [&] { return steady(op); }));
  };
  if (markov)
    time_parts(lyapunov::MarkovOperator(A, G, p, q),
               [&](const lyapunov::MarkovOperator& op) { return lyapunov::markov_steady_state(op, W).summary; });
  else
    time_parts(lyapunov::BernoulliOperator(A, G, p), [&](const lyapunov::BernoulliOperator& op) {
      return lyapunov::solve_generalized_lyapunov(op, W).summary;
    });
  const double critical_p = analysis.critical.critical_p;

  // Dense references (O(n^6)): the QZ pencil and the dense eigensolve of the n(n+1)/2 form.
  std::optional<bool> agrees;
  std::optional<double> dense_critical_p, dense_rho, critical_difference, rho_difference, dense_rho_at_critical;
  if (n <= 40) {
    lyapunov::CriticalProbabilityOptions options;
    options.method = lyapunov::CriticalMethod::kPencil;
    options.spectral.dense_max_n = 40;
    dense_critical_p = lyapunov::critical_loss_probability(A, G, options).critical_p;
    dense_rho = markov ? polished_dense_rho(lyapunov::MarkovOperator(A, G, p, q).to_dense_svec())
                       : polished_dense_rho(lyapunov::BernoulliOperator(A, G, p).to_dense_svec());
    // Agreement: the same rho to 1e-9 relative, and covop's p* a root by the dense
    // reference: |rho_dense(T_{p*}) - 1| <= 1e-9 (the polished dense rho at covop's p*),
    // with the QZ root within 1e-6 relative of it (the same root, not another one).
    // Roots are not compared to 1e-9 directly: where the Perron root is ill-conditioned
    // (n = 20, seed 1: the dense rho near p* moves by 4e-10 between p values 5e-17
    // apart) the QZ root carries that noise divided by the slope of rho.
    const Matrix at_critical = lyapunov::BernoulliOperator(A, G, critical_p).to_dense_svec();
    dense_rho_at_critical = polished_dense_rho(at_critical);
    auto difference = [](double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-300); };
    critical_difference = difference(critical_p, *dense_critical_p);
    rho_difference = difference(rho, *dense_rho);
    agrees = *critical_difference <= 1e-6 && *rho_difference <= 1e-9 &&
             std::abs(*dense_rho_at_critical - 1.0) <= 1e-9;
  }

  if (o.export_problem) {
    nlohmann::json problem = {{"n", n}, {"seed", o.seed}, {"model", o.model}, {"p", p},
                              {"A", matrix_to_json(A)}, {"B", matrix_to_json(B)},
                              {"L", matrix_to_json(analysis.gain.L)}, {"G", matrix_to_json(G)},
                              {"covop", {{"critical_p", finite_number(critical_p, "critical_p")},
                                         {"spectral_radius", finite_number(rho, "spectral_radius")}}}};
    if (markov) problem["q"] = q;
    write_output(*o.export_problem, problem.dump() + "\n");
  }

  std::string text;
  if (global.json) {
    nlohmann::json out = {{"covop_version", kVersion}, {"command", "bench analyze"}, {"n", n},
                          {"model", o.model}, {"seed", o.seed}, {"repeat", repeat}, {"p", p},
                          {"critical_p", finite_number(critical_p, "critical_p")},
                          {"spectral_radius", finite_number(rho, "spectral_radius")},
                          {"total_seconds", finite_number(total_seconds, "total_seconds")}};
    if (markov) out["q"] = q;
    nlohmann::json jparts = nlohmann::json::object();
    for (const auto& [name, t] : parts) {
      const Summary& s = t.summary;
      jparts[name] = {{"median_seconds", finite_number(t.median_seconds, "median_seconds")},
                      {"method", s.method_used},
                      {"termination", std::string(to_string(s.termination))},
                      {"relative_residual", s.relative_residual >= 0 ? nlohmann::json(s.relative_residual) : nlohmann::json(nullptr)},
                      {"iterations", s.iterations >= 0 ? nlohmann::json(s.iterations) : nlohmann::json(nullptr)},
                      {"operator_applications", s.operator_applications >= 0 ? nlohmann::json(s.operator_applications) : nlohmann::json(nullptr)},
                      {"stein_solves", s.stein_solves >= 0 ? nlohmann::json(s.stein_solves) : nlohmann::json(nullptr)}};
    }
    out["parts"] = jparts;
    if (network_analysis) {
      const auto& nw = *network_analysis->network;
      nlohmann::json critical = nlohmann::json::object();
      for (const auto& [path, c] : nw.critical)
        critical[path] = {{"value", finite_number(c.critical, "critical")}, {"certified", c.certified},
                          {"method", c.summary.method_used}, {"seconds", c.summary.seconds},
                          {"rho_evaluations", c.summary.iterations},
                          {"pencil_products", c.summary.operator_applications},
                          {"message", c.summary.message}};
      out["network"] = {{"link_p", link_p},
                        {"total_seconds", finite_number(*network_seconds, "network seconds")},
                        {"ratio_to_single_link", finite_number(*network_ratio, "ratio")},
                        {"modes", nw.system.modes()},
                        {"augmented_states", nw.system.N()},
                        {"spectral_radius", finite_number(nw.operator_spectral_radius.value, "rho")},
                        {"steady_state_method", nw.steady_state ? nlohmann::json(nw.steady_state->summary.method_used)
                                                                : nlohmann::json(nullptr)},
                        {"spectral_radius_seconds", nw.operator_spectral_radius.summary.seconds},
                        {"spectral_radius_products", nw.operator_spectral_radius.summary.operator_applications},
                        {"critical", critical}};
    }
    out["dense_reference_agrees"] = agrees ? nlohmann::json(*agrees) : nlohmann::json(nullptr);
    out["dense_reference"] = {{"critical_p", number_or_null(dense_critical_p, "critical_p")},
                              {"spectral_radius", number_or_null(dense_rho, "spectral_radius")},
                              {"critical_p_relative_difference", number_or_null(critical_difference, "difference")},
                              {"spectral_radius_relative_difference", number_or_null(rho_difference, "difference")},
                              {"spectral_radius_at_critical_p", number_or_null(dense_rho_at_critical, "spectral_radius")}};
    text = out.dump(2) + "\n";
  } else {
    std::ostringstream out;
    out << "covop bench analyze: n = " << n << ", " << o.model << " losses (p = " << p
        << (markov ? ", q = " + format_number(q, 3) : std::string()) << "), seed " << o.seed
        << ", median of " << repeat << "\n\n"
        << "  analyze end to end   " << format_number(total_seconds, 4) << " s\n";
    char line[200];
    for (const auto& [name, t] : parts) {
      std::snprintf(line, sizeof line, "  %-20s %10.4f s  %-14s residual %9.2e  %ld products, %ld Stein solves\n",
                    name.c_str(), t.median_seconds, t.summary.method_used.c_str(),
                    t.summary.relative_residual, std::max(0L, t.summary.operator_applications),
                    std::max(0L, t.summary.stein_solves));
      out << line;
    }
    out << "\n  p* = " << format_number(critical_p, 12) << ", rho(T) = " << format_number(rho, 12) << "\n";
    if (agrees)
      out << "  dense reference: p* = " << format_number(*dense_critical_p, 12) << ", rho = "
          << format_number(*dense_rho, 12) << " (relative differences " << format_number(*critical_difference, 2)
          << ", " << format_number(*rho_difference, 2) << "; dense rho at covop's p* - 1 = "
          << format_number(*dense_rho_at_critical - 1.0, 2) << (*agrees ? ": agrees)" : ": DISAGREES)") << "\n";
    else
      out << "  dense reference skipped (n > 40: O(n^6))\n";
    out << "  compare: tools/scipy_peer.py (ARPACK + brentq on --export-problem's matrices)\n";
    if (network_analysis) {
      const auto& nw = *network_analysis->network;
      out << "\n  two links (Bernoulli p = " << format_number(link_p, 4) << " each = p*/4, actuator hold; " << nw.system.modes()
          << " modes, " << nw.system.N() << " augmented states): analyze " << format_number(*network_seconds, 4)
          << " s, " << format_number(*network_ratio, 3) << "x the single-link analyze (median ratio of alternating runs)\n";
      for (const auto& [path, c] : nw.critical)
        out << "    critical " << path << " = " << format_number(c.critical, 12) << " (" << c.summary.method_used
            << (c.certified ? ", certified" : ", not certified") << ", " << format_number(c.summary.seconds, 3) << " s)\n";
    }
    text = out.str();
  }
  write_output(std::nullopt, text);
}

struct BenchRegionOptions {
  int grid = 200;
  int n = 4;
  std::uint64_t seed = 1;
  int threads = 2;
};

/// A 200 x 200 Markov region of a seeded n-state system (the bar for a 200 x 200 region: under a second
/// on two cores). A = randn scaled to rho(A) = 1.2, B = randn(n, 1), LQR with Q = I, R = 1.
void run_bench_region(const BenchRegionOptions& o, const GlobalOptions& global) {
  if (o.n < 1 || o.n > 30) throw InputError("--n", "must be in [1, 30], got " + std::to_string(o.n));
  if (o.grid < 2 || o.grid > 2000) throw InputError("--grid", "must be in [2, 2000]");
  if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
  Matrix A = standard_normal_matrix(o.n, o.n, o.seed, 0);
  A *= 1.2 / spectral_radius(A);
  const Matrix B = standard_normal_matrix(o.n, 1, o.seed, 1);
  const design::DareResult lqr = design::dlqr(A, B, Matrix::Identity(o.n, o.n), Matrix::Identity(1, 1));
  if (!lqr.summary.converged()) throw std::runtime_error("LQR failed: " + lqr.summary.brief());
  const Matrix G = A - B * lqr.L;
  lyapunov::MarkovRegionOptions options;
  options.grid = o.grid;
  auto run = [&](int threads) {
    options.threads = threads;
    return lyapunov::markov_region(A, G, options);
  };
  const lyapunov::MarkovRegion single = run(1);
  const lyapunov::MarkovRegion parallel = run(o.threads);
  const bool identical = single.rho == parallel.rho && single.boundary.size() == parallel.boundary.size();
  std::string text;
  if (global.json) {
    nlohmann::json out = {{"covop_version", kVersion}, {"command", "bench region"}, {"n", o.n},
                          {"grid", o.grid}, {"seed", o.seed}, {"threads", o.threads},
                          {"seconds_one_thread", single.summary.seconds},
                          {"seconds", parallel.summary.seconds},
                          {"points", o.grid * o.grid},
                          {"dense_fallbacks", parallel.dense_fallbacks},
                          {"boundary_points", parallel.boundary.size()},
                          {"boundary_max_abs_rho_minus_one", parallel.summary.relative_residual},
                          {"identical_across_thread_counts", identical}};
    text = out.dump(2) + "\n";
  } else {
    std::ostringstream out;
    out << "covop bench region: n = " << o.n << ", " << o.grid << " x " << o.grid << " Markov grid, seed " << o.seed << "\n"
        << "  1 thread:  " << format_number(single.summary.seconds, 4) << " s\n"
        << "  " << o.threads << " threads: " << format_number(parallel.summary.seconds, 4) << " s  ("
        << format_number(1e6 * parallel.summary.seconds / (double(o.grid) * o.grid), 3) << " us per point, "
        << parallel.dense_fallbacks << " dense fallbacks, " << parallel.boundary.size() << " boundary points, max |rho - 1| "
        << format_number(parallel.summary.relative_residual, 3) << ")\n"
        << "  results identical across thread counts: " << (identical ? "yes" : "NO") << "\n";
    text = out.str();
  }
  write_output(std::nullopt, text);
}

struct BenchSimulateOptions {
  std::int64_t trajectories = 100000;
  std::int64_t steps = 100;
  std::uint64_t seed = 1;
};

/// The plain scalar loop of the paper's example (alpha = 3.3, l = 2.9, C = 6, ideal
/// quantizer, Bernoulli p = 0.05) on 1 and 2 threads, and the raw draw rate.
void run_bench_simulate(const BenchSimulateOptions& o, const GlobalOptions& global) {
  if (o.trajectories < 1 || o.trajectories > 100000000) throw InputError("--trajectories", "must be in [1, 1e8]");
  if (o.steps < 1 || o.steps > 100000) throw InputError("--steps", "must be in [1, 1e5]");
  SimulationConfig config;
  config.plant.A = Matrix::Constant(1, 1, 3.3);
  config.plant.B = Matrix::Constant(1, 1, 1.0);
  config.plant.W = Matrix::Constant(1, 1, 1.0);
  config.plant.P0 = Matrix::Constant(1, 1, 4.0);
  config.L = Matrix::Constant(1, 1, 2.9);
  config.chain = SwitchChain::bernoulli(0.05);
  config.channel.capacity_bits = 6;
  config.trajectories = o.trajectories;
  config.steps = o.steps;
  config.seed = o.seed;
  config.record_steps = {o.steps};
  auto rate = [&](int threads) {
    config.threads = threads;
    const PlainEnsembleResult r = run_plain_ensemble(config);
    return r.trajectory_steps / r.seconds;
  };
  const double one = rate(1), two = rate(2);
  // Raw draws as the scalar simulator takes them: one Philox call per two steps of a
  // trajectory (draw_pair_block), 64-lane blocks; a step-draw is one normal + one uniform.
  constexpr int kLanes = 64;
  std::vector<double> normals(2 * kLanes), uniforms(2 * kLanes);
  const std::int64_t blocks = std::max<std::int64_t>(1, o.trajectories * o.steps / (2 * kLanes) / 2);
  const auto start = std::chrono::steady_clock::now();
  double sink = 0;
  for (std::int64_t b = 0; b < blocks; ++b) {
    draw_pair_block(o.seed, static_cast<std::uint64_t>(b % 4096) * kLanes, kLanes, static_cast<std::uint64_t>(b / 4096),
                    normals.data(), uniforms.data());
    sink += normals[0];
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double normals_per_second = 2.0 * blocks * kLanes / seconds;
  std::string text;
  if (global.json) {
    nlohmann::json out = {{"covop_version", kVersion}, {"command", "bench simulate"},
                          {"trajectories", o.trajectories}, {"steps", o.steps}, {"seed", o.seed},
                          {"steps_per_second_1thread", one}, {"steps_per_second_2threads", two},
                          {"normals_per_second", normals_per_second},
                          {"speedup_2threads", two / one}, {"checksum", finite_number(sink, "checksum")}};
    text = out.dump(2) + "\n";
  } else {
    std::ostringstream out;
    out << "covop bench simulate: the paper's scalar loop (ideal quantizer, C = 6, p = 0.05), " << o.trajectories
        << " x " << o.steps << " steps\n"
        << "  1 thread:   " << format_number(one, 4) << " trajectory-steps/s\n"
        << "  2 threads:  " << format_number(two, 4) << " trajectory-steps/s  (x" << format_number(two / one, 3) << ")\n"
        << "  draws:      " << format_number(normals_per_second, 4) << " (normal + uniform)/s on one thread\n"
        << "  compare: tools/numpy_loop.py (the same loop in numpy)\n";
    text = out.str();
  }
  write_output(std::nullopt, text);
}

}  // namespace

void register_bench(CLI::App& app, GlobalOptions& global) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks (ratios measured in one run)");
  bench->require_subcommand(1);
  auto options = std::make_shared<BenchOptions>();
  CLI::App* lyap = bench->add_subcommand(
      "lyapunov", "Generalized Lyapunov solvers vs one one-term Stein solve on a seeded problem");
  lyap->add_option("--n", options->n, "state dimension")->required();
  lyap->add_option("--seed", options->seed, "seed of the Philox streams (default 1)");
  lyap->add_option("--repeat", options->repeat, "solves per method; medians are reported (default 7)");
  lyap->add_flag("--json", global.json, "JSON output");
  lyap->callback([options, &global] { run_bench_lyapunov(*options, global); });

  auto analyze = std::make_shared<BenchAnalyzeOptions>();
  CLI::App* an = bench->add_subcommand(
      "analyze", "analyze end to end and each exact part on a seeded n-state problem");
  an->add_option("--n", analyze->n, "state dimension")->required();
  an->add_option("--model", analyze->model, "bernoulli (p = 0.05) or markov (p = 0.05, q = 0.5)");
  an->add_option("--seed", analyze->seed, "seed of the Philox streams (default 1)");
  an->add_option("--repeat", analyze->repeat, "runs per part; medians are reported (default 3 up to n = 80, 1 above)");
  an->add_option("--export-problem", analyze->export_problem,
                 "write A, B, L, G and covop's results to this JSON file (for tools/scipy_peer.py)");
  an->add_flag("--network", analyze->network,
               "also the two-link loop (both links Bernoulli at p*/4, actuator hold) and its time ratio");
  an->add_flag("--json", global.json, "JSON output");
  an->callback([analyze, &global] { run_bench_analyze(*analyze, global); });

  auto region = std::make_shared<BenchRegionOptions>();
  CLI::App* reg = bench->add_subcommand("region", "Markov admissible region of a seeded n-state system");
  reg->add_option("--grid", region->grid, "grid size N (default 200)");
  reg->add_option("--n", region->n, "state dimension (default 4)");
  reg->add_option("--seed", region->seed, "seed of the Philox streams (default 1)");
  reg->add_option("--threads", region->threads, "threads (default 2)");
  reg->add_flag("--json", global.json, "JSON output");
  reg->callback([region, &global] { run_bench_region(*region, global); });

  auto sim = std::make_shared<BenchSimulateOptions>();
  CLI::App* simulate = bench->add_subcommand("simulate", "The plain scalar Monte Carlo loop on 1 and 2 threads, and the draw rate");
  simulate->add_option("--trajectories", sim->trajectories, "paths (default 1e5)");
  simulate->add_option("--steps", sim->steps, "steps (default 100)");
  simulate->add_option("--seed", sim->seed, "seed (default 1)");
  simulate->add_flag("--json", global.json, "JSON output");
  simulate->callback([sim, &global] { run_bench_simulate(*sim, global); });
}

}  // namespace covop::app
