// paper_variance — the paper's figures "state variance simulation and the theoretical
// asymptotic bound" (Bernoulli and Markov), with the exact second moments beside them.
//
// The loop is the paper's scalar example: alpha = 3.3, b = 1, l = 2.9 (closed loop
// c = alpha - b l = 0.4), sigma_w^2 = 1, C = 6 bits; sigma_0^2 = 4 (Bernoulli) or 1 (Markov).
// For each loss model three answers for E x_k^2, and two Monte Carlo estimates:
//
//   exact (C = inf)  the second-moment recursion of the jump linear system. Bernoulli:
//                    P_{k+1} = T_p(P_k) + W, T_p(P) = p A P A^T + (1-p) G P G^T (Lemma 6, exact);
//                    Markov: the mode-conditioned moments Q_j(k) = E[x_k^2 1{gamma_k = j}],
//                    Q_j(k+1) = sum_i T_ij F_i^2 Q_i(k) + pi_j(k+1) W (lyapunov::markov_transient).
//   paper (C = 6)    the paper's recursion sigma^2_{k+1} = [omega_k^2 + eta G (1 - pi_k)] sigma^2_k
//                    + sigma_w^2 + G (1 - pi_k) eps with the marginal pi_k = P(gamma_k = OFF)
//                    (Lemmas 2-3 for Bernoulli, 10-12 for Markov; lyapunov::paper::
//                    markov_variance_transient_paper, Bernoulli as the chain with equal rows),
//                    and its asymptote (Theorem 4 part 2 / Theorem 13 part 2).
//                    For Bernoulli losses it is the exact mean of the paper's quantizer model;
//                    for Markov losses it drops the correlation of gamma_k with x_k and is
//                    exact only when p + q = 1.
//   Monte Carlo      (a) importance sampling over switch sequences of the exact C = inf model
//                    (core::importance_estimate with the exponential tilt of lyapunov/tilt.hpp):
//                    unbiased for the exact curve, it resolves the rare long OFF bursts that
//                    carry the second moment; (b) plain sample paths through the real loop at
//                    C = 6 with the paper's Algorithm 1 and its (ideal, unbounded-cell) quantizer,
//                    the sample mean of x_k^2 — what the paper's own simulation measures. Under
//                    intermittence x_k is heavy-tailed (Kesten), so (b) underestimates and
//                    fluctuates: its standard error is meaningless when E x^4 is infinite.
//
// What the reader should see: below the bound (Bernoulli p = 0.05; Markov (0.05, 0.95))
// all curves settle near the paper's asymptote; above it (Bernoulli p = 0.1 > p* = 0.0783)
// the exact moment grows like rho^k — while plain sample means stay low. For Markov
// losses the paper's recursion can be wrong both ways: at (0.25, 0.95) it explodes like
// 2.4^k while the exact moment grows like 1.0097^k; at (0.05, 0.9) (bursty) it settles
// at 3.67 while the exact moment diverges like 1.166^k.
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <covop/core/simulator.hpp>
#include <covop/core/spec.hpp>
#include <covop/core/statistics.hpp>
#include <covop/core/switch_estimators.hpp>
#include <covop/design/gain.hpp>
#include <covop/lyapunov/markov.hpp>
#include <covop/lyapunov/operator.hpp>
#include <covop/lyapunov/paper.hpp>
#include <covop/lyapunov/tilt.hpp>

#include "notebook.hpp"

namespace {

namespace fs = std::filesystem;
namespace lyap = covop::lyapunov;
using covop::Matrix;
using notebook::number;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr std::uint64_t kSeed = 1;  // every Monte Carlo run below uses this seed

/// One loss setting of the figure.
struct Case {
  std::string label;  ///< for the legend
  bool markov = false;
  double p = 0, q = 0;  ///< Markov p = P(ON -> OFF), q = P(OFF -> ON); Bernoulli: p only
  double pi0 = 0;       ///< P(gamma_0 = OFF)
};

struct Series {
  std::vector<double> exact;          ///< E x_k^2, k = 0..K, C = inf
  std::vector<double> paper;          ///< the paper's recursion, C = 6
  std::vector<double> model_coupled;  ///< the paper's quantizer model, mode-coupled mean (C = 6)
  std::optional<double> paper_asymptote;
  std::optional<double> exact_steady;  ///< C = inf, when stable
  double rho = 0;                     ///< exact spectral radius (growth rate of E x_k^2)
  std::vector<std::int64_t> record;
  std::vector<double> importance_mean, importance_se, importance_ess;
  std::vector<double> plain_mean, plain_median;
  double plain_overflow = 0;          ///< hidden overflow of the ideal quantizer
  std::optional<double> plain_tail_index;
  std::optional<double> kappa;        ///< exact Kesten tail index of the stationary |x| (C = inf)
  double seconds_importance = 0, seconds_plain = 0;
};

/// Finite values only go to the CSV (an overflowing recursion is a gap, never inf).
double finite_or_gap(double v) { return std::isfinite(v) && v > 0 ? v : kNaN; }

Series run_case(const Case& c, const covop::Plant& plant, double l, const covop::Channel& channel, int steps,
                std::int64_t paths, int record_every) {
  Series s;
  const double alpha = plant.A(0, 0), b = plant.B(0, 0), w = plant.W(0, 0), s0 = plant.P0(0, 0);
  const Matrix G = plant.A - plant.B * Matrix::Constant(1, 1, l);
  const double closed = G(0, 0);
  const double q = c.markov ? c.q : 1.0 - c.p;  // Bernoulli = the chain whose rows are equal
  const covop::SwitchChain chain =
      c.markov ? covop::SwitchChain::markov(c.p, c.q, c.pi0) : covop::SwitchChain::bernoulli(c.p);

  // exact, C = inf
  if (c.markov) {
    const lyap::MarkovOperator op(plant.A, G, c.p, c.q);
    for (const Matrix& P : lyap::markov_transient(op, plant.W, plant.P0, c.pi0, steps)) s.exact.push_back(P(0, 0));
    s.rho = lyap::markov_scalar_spectral_radius(alpha, closed, c.p, c.q);
    if (s.rho < 1) s.exact_steady = lyap::markov_steady_state(op, plant.W).total(0, 0);
  } else {
    const lyap::BernoulliOperator op(plant.A, G, c.p);
    Matrix P = plant.P0;
    s.exact.push_back(P(0, 0));
    for (int k = 0; k < steps; ++k) {
      P = op.apply(P) + plant.W;
      s.exact.push_back(P(0, 0));
    }
    s.rho = c.p * alpha * alpha + (1 - c.p) * closed * closed;  // rho(T_p), scalar
    if (s.rho < 1) s.exact_steady = w / (1 - s.rho);
  }
  // paper, C = 6: the marginal recursion and its asymptote
  s.paper = lyap::paper::markov_variance_transient_paper(alpha, b, l, c.p, q, c.pi0, s0, w, channel.capacity_bits,
                                                         channel.epsilon, steps);
  s.paper_asymptote = c.markov ? lyap::paper::theorem13_variance(alpha, b, l, c.p, c.q, channel.capacity_bits,
                                                                 channel.epsilon, w)
                               : lyap::paper::theorem4_variance(alpha, b, l, c.p, channel.capacity_bits,
                                                                channel.epsilon, w);
  // the same quantizer model with the modes coupled (the exact mean of that model)
  const covop::ScalarModeModel model_c6 =
      lyap::scalar_mode_model(alpha, b, l, w, s0, channel.capacity_bits, channel.epsilon);
  s.model_coupled = lyap::scalar_model_second_moment(model_c6, chain, steps);

  for (int k = record_every; k <= steps; k += record_every) s.record.push_back(k);

  // Monte Carlo (a): importance sampling of the exact (C = inf) switch-sequence model
  const covop::ScalarModeModel model_inf = lyap::scalar_mode_model(alpha, b, l, w, s0, kInf, channel.epsilon);
  const lyap::TiltedChain tilt = lyap::exponential_tilt(chain, model_inf.a);
  s.kappa = lyap::markov_tail_index(chain, model_inf.a);
  covop::SwitchSampling sampling;
  sampling.paths = paths;
  sampling.seed = kSeed;
  sampling.record_steps = s.record;
  const covop::SwitchEstimate est =
      covop::importance_estimate(model_inf, chain, tilt.chain, sampling, "exponential tilt, a = (c^2, alpha^2)");
  for (std::size_t r = 0; r < est.steps.size(); ++r) {
    s.importance_mean.push_back(covop::sample_mean(est.samples[r]));
    s.importance_se.push_back(covop::standard_error(est.samples[r]));
    s.importance_ess.push_back(est.effective_sample_size[r]);
  }
  s.seconds_importance = est.seconds;

  // Monte Carlo (b): plain sample paths through the real loop, C = 6, Algorithm 1
  covop::SimulationConfig config;
  config.plant = plant;
  config.L = Matrix::Constant(1, 1, l);
  config.chain = chain;
  config.channel = channel;
  config.quantizer = covop::QuantizerKind::kIdeal;
  config.trajectories = paths;
  config.steps = steps;
  config.seed = kSeed;
  config.record_steps = s.record;
  const covop::PlainEnsembleResult plain = covop::run_plain_ensemble(config);
  for (const covop::MomentEstimate& m : plain.moments) {
    s.plain_mean.push_back(m.mean);
    s.plain_median.push_back(m.median);
  }
  s.plain_overflow = plain.overflow_fraction;
  s.plain_tail_index = plain.tail_index;
  s.seconds_plain = plain.seconds;
  return s;
}

/// Writes the per-step CSV (theory) and the per-record CSV (Monte Carlo) of a group of cases.
void write_group(notebook::Notebook& nb, const std::string& stem, const std::vector<Case>& cases,
                 const std::vector<Series>& series, int steps) {
  std::string header = "k";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string t = "_case" + std::to_string(i + 1);
    header += ",exact_cinf" + t + ",paper_c6" + t + ",paper_model_coupled_c6" + t;
  }
  std::vector<std::vector<double>> rows;
  for (int k = 0; k <= steps; ++k) {
    std::vector<double> row = {static_cast<double>(k)};
    for (const Series& s : series) {
      row.push_back(finite_or_gap(s.exact[k]));
      row.push_back(finite_or_gap(s.paper[k]));
      row.push_back(finite_or_gap(s.model_coupled[k]));
    }
    rows.push_back(row);
  }
  nb.csv(stem + "_theory.csv", header, rows);

  std::string mheader = "k";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string t = "_case" + std::to_string(i + 1);
    mheader += ",importance_mean" + t + ",importance_se" + t + ",importance_ess" + t + ",plain_mean_c6" + t +
               ",plain_median_c6" + t;
  }
  std::vector<std::vector<double>> mrows;
  for (std::size_t r = 0; r < series.front().record.size(); ++r) {
    std::vector<double> row = {static_cast<double>(series.front().record[r])};
    for (const Series& s : series) {
      row.push_back(finite_or_gap(s.importance_mean[r]));
      row.push_back(std::isfinite(s.importance_se[r]) ? s.importance_se[r] : kNaN);
      row.push_back(s.importance_ess[r]);
      row.push_back(finite_or_gap(s.plain_mean[r]));
      row.push_back(finite_or_gap(s.plain_median[r]));
    }
    mrows.push_back(row);
  }
  nb.csv(stem + "_monte_carlo.csv", mheader, mrows);
}

void plot_group(notebook::Notebook& nb, const std::string& stem, const std::string& title,
                const std::vector<Case>& cases, const std::vector<Series>& series, int steps, double ymax,
                const std::string& extra = "") {
  static const char* colors[] = {"#2166ac", "#b2182b", "#1b7837"};
  std::ostringstream gp;
  gp << "set title '" << title << "'\nset xlabel 'step k' offset 0,0.8\nset ylabel 'E x_k^2'\nset logscale y\n"
     << "set format y '1e%L'\nset grid\nset key outside below center horizontal maxcols 2 box\n"
     << "set datafile separator ','\nset datafile missing 'nan'\nset xrange [0:" << steps << "]\n"
     << "set yrange [0.5:" << ymax << "]\n" << extra << "plot ";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string col = colors[i % 3], lab = cases[i].label;
    const int t = 2 + 3 * static_cast<int>(i), m = 2 + 5 * static_cast<int>(i);
    if (i) gp << ", ";
    gp << "'" << stem << "_theory.csv' skip 1 using 1:" << t << " with lines lw 2 lc rgb '" << col << "' title '"
       << lab << ": exact (C = inf)', "
       << "'' skip 1 using 1:" << t + 1 << " with lines lw 2 dt 2 lc rgb '" << col << "' title '" << lab
       << ": paper recursion (C = 6)', "
       << "'" << stem << "_monte_carlo.csv' skip 1 using 1:" << m << " with points pt 7 ps 0.7 lc rgb '" << col
       << "' title '" << lab << ": importance-sampling MC (exact model)', "
       << "'' skip 1 using 1:" << m + 3 << " with points pt 4 ps 0.8 lc rgb '" << col << "' title '" << lab
       << ": plain MC mean, real loop (C = 6)'";
    if (series[i].paper_asymptote)
      gp << ", " << number(*series[i].paper_asymptote, 15) << " with lines lw 1 dt 3 lc rgb '" << col << "' title '"
         << lab << ": paper asymptote (Thm " << (cases[i].markov ? "13" : "4") << ")'";
  }
  gp << "\n";
  nb.figure(stem, gp.str(), "1250,850");
}

std::string maybe(const std::optional<double>& v, int digits = 6) { return v ? number(*v, digits) : "none"; }

void report_group(std::ostringstream& md, const std::vector<Case>& cases, const std::vector<Series>& series,
                  int steps, std::int64_t paths) {
  md << "| case | exact rho (growth of E x_k^2) | exact E x^2 at k = " << steps << " (C = inf) | exact steady state (C = inf) | "
     << "paper recursion at k = " << steps << " (C = 6) | paper asymptote (C = 6) | paper quantizer model, mode-coupled, at k = " << steps
     << " (C = 6) | importance MC at k = " << steps << " (+- 1 s.e., ESS) | plain MC mean / median at k = " << steps
     << ", real loop C = 6 |\n|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const Series& s = series[i];
    const std::size_t r = s.record.size() - 1;
    md << "| " << cases[i].label << " | " << number(s.rho, 6) << " | " << number(s.exact[steps], 6) << " | "
       << maybe(s.exact_steady) << " | " << (std::isfinite(s.paper[steps]) ? number(s.paper[steps], 6) : "overflows a double")
       << " | " << maybe(s.paper_asymptote) << " | "
       << number(s.model_coupled[steps], 6) << " | " << number(s.importance_mean[r], 6) << " +- "
       << number(s.importance_se[r], 2) << ", ESS " << number(s.importance_ess[r], 3) << " | "
       << number(s.plain_mean[r], 4) << " / " << number(s.plain_median[r], 4) << " |\n";
  }
  md << "\nMonte Carlo: " << paths << " paths each, seed " << kSeed << ". ";
  for (std::size_t i = 0; i < cases.size(); ++i)
    md << cases[i].label << ": hidden overflow of the ideal quantizer " << number(100 * series[i].plain_overflow, 3)
       << "% of transmitted steps; tail index of |x|: Hill estimate at K " << maybe(series[i].plain_tail_index, 3)
       << ", exact Kesten kappa " << maybe(series[i].kappa, 4) << " (`lyapunov::markov_tail_index`; E x^2 is finite only if kappa > 2). ";
  md << "\n\n";
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("paper_variance", argc, argv);
  const auto start = std::chrono::steady_clock::now();
  const std::int64_t paths = nb.small() ? 2000 : 100000;

  // The paper's examples, read the way `covop analyze` reads them.
  const covop::SpecFile bern = covop::load_spec_file((notebook::examples_folder() / "paper-bernoulli-scalar.json").string());
  const covop::SpecFile mark = covop::load_spec_file((notebook::examples_folder() / "paper-markov-scalar.json").string());
  const double l = covop::design::resolve_gain(bern.spec.plant, bern.spec.gain).L(0, 0);  // 2.9
  const double alpha = bern.spec.plant.A(0, 0), closed = alpha - bern.spec.plant.B(0, 0) * l;
  const double p_star = lyap::scalar_exact::critical_p(alpha, closed);

  // ---- Bernoulli: sigma_0^2 = 4 ----------------------------------------------------------
  const int bern_steps = 120;
  const std::vector<Case> bern_cases = {{"p = 0.05", false, 0.05, 0, 0.05},
                                        {"p = 0.1", false, 0.1, 0, 0.1}};
  std::vector<Series> bern_series;
  for (const Case& c : bern_cases)
    bern_series.push_back(run_case(c, bern.spec.plant, l, bern.spec.channel, bern_steps, paths, 3));
  write_group(nb, "variance_bernoulli", bern_cases, bern_series, bern_steps);
  plot_group(nb, "variance_bernoulli",
             "E x_k^2, Bernoulli losses (alpha = 3.3, alpha - b l = 0.4, sigma_0^2 = 4); exact p* = " + number(p_star, 4),
             bern_cases, bern_series, bern_steps, 1e12);

  // ---- Markov: sigma_0^2 = 1, the chain starts ON ----------------------------------------
  const int markov_steps = 1000;
  const double pi0 = mark.spec.loss ? mark.spec.loss->initial_loss_probability() : 0.0;
  const std::vector<Case> markov_cases = {{"(p, q) = (0.05, 0.95)", true, 0.05, 0.95, pi0},
                                          {"(p, q) = (0.25, 0.95)", true, 0.25, 0.95, pi0},
                                          {"(p, q) = (0.05, 0.9)", true, 0.05, 0.9, pi0}};
  std::vector<Series> markov_series;
  for (const Case& c : markov_cases)
    markov_series.push_back(run_case(c, mark.spec.plant, l, mark.spec.channel, markov_steps, paths, 20));
  write_group(nb, "variance_markov", markov_cases, markov_series, markov_steps);
  plot_group(nb, "variance_markov", "E x_k^2, Markov losses (alpha = 3.3, alpha - b l = 0.4, sigma_0^2 = 1, starts ON)",
             markov_cases, markov_series, markov_steps, 1e10,
             // the bursty case is where the paper and the exact answer part ways most: say so on the plot
             "set label 1 \"bursty (0.05, 0.9): the paper recursion settles at " +
                 number(markov_series[2].paper[markov_steps], 3) + " (green dashed, bottom),\\nwhile the exact E x_k^2 grows like " +
                 number(markov_series[2].rho, 4) + "^k (green solid)\" at " + number(0.2 * markov_steps) +
                 ",3e8 left front tc rgb '#1b7837'\n");

  // ---- The report ---------------------------------------------------------------------------
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::ostringstream md;
  md << "# paper_variance — E x_k^2 over time, below and above the bound\n\n"
     << "The paper's scalar loop from `examples/" << fs::path(bern.path).filename().string() << "` and `examples/"
     << fs::path(mark.path).filename().string() << "`: alpha = " << number(alpha) << ", l = " << number(l)
     << " (alpha - b l = " << number(closed) << "), sigma_w^2 = 1, C = " << number(bern.spec.channel.capacity_bits)
     << " bits, eps = " << number(bern.spec.channel.epsilon) << ". Files: `variance_{bernoulli,markov}_theory.csv` (every k), "
     << "`variance_{bernoulli,markov}_monte_carlo.csv` (recorded k), `variance_{bernoulli,markov}.{png,svg}`.\n\n"
     << "Columns: **exact** = the jump system's second-moment recursion at C = inf (`lyapunov::BernoulliOperator`, "
        "`lyapunov::markov_transient`; rho = its growth rate, `markov_scalar_spectral_radius`); **paper** = the paper's "
        "recursion with the marginal pi_k at C = 6 (`lyapunov::paper::markov_variance_transient_paper`) and its asymptote "
        "(`paper::theorem4_variance`, `paper::theorem13_variance`); **paper quantizer model, mode-coupled** = the exact mean "
        "of the paper's quantization-noise model at C = 6 (`lyapunov::scalar_model_second_moment`; equal to the paper's "
        "recursion for Bernoulli losses); **importance MC** = `importance_estimate` of the exact C = inf model (tilted "
        "chain from `lyapunov::exponential_tilt`); **plain MC** = `run_plain_ensemble` through the real loop (Algorithm 1, "
        "ideal quantizer, C = 6).\n\n"
     << "## Bernoulli losses (sigma_0^2 = 4)\n\nExact p* = " << number(p_star, 6)
     << " (`scalar_exact::critical_p`; Theorem 4 part 1 is exact in the scalar case). Almost-sure bound p < "
     << number(lyap::scalar_exact::almost_sure_critical_p(alpha, closed), 6) << " (`scalar_exact::almost_sure_critical_p`).\n\n";
  report_group(md, bern_cases, bern_series, bern_steps, paths);
  md << "## Markov losses (sigma_0^2 = 1, pi_0 = " << number(pi0) << ")\n\n"
     << "The paper's ratio test (Theorem 13, C = 6) says stable iff p/q < "
     << number(*lyap::paper::theorem13_ratio_bound(alpha, 1.0, l, 6.0), 6) << ": (0.05, 0.95) stable, (0.25, 0.95) unstable, "
     << "(0.05, 0.9) stable. Exact (C = inf): stable iff rho < 1.\n\n";
  report_group(md, markov_cases, markov_series, markov_steps, paths);
  md << "Reading the figures: for p + q = 1 ((0.05, 0.95) and every Bernoulli case) the paper's recursion and the exact "
        "one agree up to the small quantization term eta G; elsewhere the paper's marginal recursion ignores that a long "
        "OFF run keeps the state large while it lasts. Plain sample means of the real loop sit far below the exact moment "
        "whenever it is dominated by rare bursts (heavy tails; the importance sampler resolves them).\n\n"
     << "Run time: " << number(seconds, 3) << " s (" << (nb.small() ? "small" : "full") << " mode).\n";
  nb.markdown(md.str());
  std::cout << "paper_variance: wrote " << nb.out().string() << " in " << number(seconds, 3) << " s\n";
  return 0;
}
