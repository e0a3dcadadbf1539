// paper_trajectories — the paper's "stable / unstable loop state trajectory" figures
// (Bernoulli p = 0.1 and 0.3; Markov (p, q) = (0.05, 0.95) and (0.25, 0.95)), simulated
// through the real loop, with the exact verdicts written beside each path.
//
// The loop: alpha = 3.3, b = 1, l = 2.9 (alpha - b l = 0.4), sigma_w^2 = 1, C = 6 bits, the
// paper's Algorithm 1: both ends run the step recursion
//   Delta_0^2 = eta sigma_0^2 + eps,
//   Delta_{k+1}^2 = Delta_k^2 [alpha^2 gamma_k + ((alpha - bl)^2 + eta G)(1 - gamma_k)] + eta sigma_w^2 + eps [...],
// and when the switch is ON the state is sent as the midpoint of its Delta_k cell (covop's
// "ideal" quantizer: unbounded cells, the paper's assumption; the steps where |x_k| lies
// beyond the 2^C cells' range 2^(C-1) Delta_k are counted as hidden overflow).
// One path per case from covop::simulate_trajectory, fixed seeds from the spec files.
//
// Two stability notions, both exact for this scalar loop at C = inf:
//   mean square (L2)  E x_k^2 bounded: Bernoulli p < p* = (1 - c^2)/(alpha^2 - c^2) = 0.0783;
//                     Markov rho([[(1-p) c^2, q alpha^2], [p c^2, (1-q) alpha^2]]) < 1;
//   almost sure       x_k -> a stationary law pathwise: the top Lyapunov exponent of the
//                     random product prod xi_j, lambda = pi_OFF log|alpha| + pi_ON log|c|
//                     (ergodic theorem; pi the stationary law of the chain), is < 0.
//                     Bernoulli: p < 0.4342.
// MSS implies a.s. stability, not conversely. Between the two the path does not diverge:
// it has rare huge excursions (Kesten tail index kappa < 2, so E x^2 = inf) and returns.
//
// What the reader should see: the paper's "stable" p = 0.1 path is outside the L2 region
// (its second moment grows like 1.233^k) yet looks tame; its "unstable" p = 0.3 path and
// the Markov (0.25, 0.95) path, both mean-square unstable, do not diverge through this
// quantizer either — they spike by orders of magnitude during OFF bursts and come back,
// because both settings are almost surely stable.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <covop/core/simulator.hpp>
#include <covop/core/spec.hpp>
#include <covop/design/gain.hpp>
#include <covop/lyapunov/markov.hpp>
#include <covop/lyapunov/paper.hpp>
#include <covop/lyapunov/region.hpp>
#include <covop/lyapunov/tilt.hpp>

#include "notebook.hpp"

namespace {

namespace fs = std::filesystem;
namespace lyap = covop::lyapunov;
using covop::Matrix;
using notebook::number;

struct Case {
  std::string label;
  bool markov = false;
  double p = 0, q = 0;
};

struct Path {
  covop::TrajectoryRecord record;
  double rho = 0;                       ///< exact growth rate of E x_k^2 (C = inf)
  double lyapunov_exponent = 0;         ///< exact a.s. exponent (natural log, per step)
  std::optional<double> kappa;          ///< exact Kesten tail index (C = inf)
  std::optional<double> paper_ratio;    ///< Markov: Theorem 13's p/q bound at C
  double paper_p = 0;                   ///< Bernoulli: Theorem 4's p bound at C
  double max_abs = 0;
  std::int64_t max_step = 0;
  std::int64_t longest_off_run = 0, longest_off_run_end = 0;
  std::int64_t overflow_steps = 0, transmitted_steps = 0;
};

Path run(const Case& c, const covop::SpecFile& file, double l, std::int64_t steps) {
  const covop::Spec& spec = file.spec;
  const double alpha = spec.plant.A(0, 0), b = spec.plant.B(0, 0), closed = alpha - b * l;
  const double C = spec.channel.capacity_bits;
  covop::SimulationConfig config;
  config.plant = spec.plant;
  config.L = Matrix::Constant(1, 1, l);
  config.chain = c.markov ? covop::SwitchChain::markov(c.p, c.q, spec.loss->initial_loss_probability())
                          : covop::SwitchChain::bernoulli(c.p);
  config.channel = spec.channel;
  config.quantizer = covop::QuantizerKind::kIdeal;  // the paper's Algorithm 1 quantizer
  config.trajectories = 1;
  config.steps = steps;
  config.seed = spec.simulation.seed;
  Path out;
  out.record = covop::simulate_trajectory(config, 0);

  const double pi_off = c.markov ? c.p / (c.p + c.q) : c.p;
  out.lyapunov_exponent = pi_off * std::log(std::abs(alpha)) + (1 - pi_off) * std::log(std::abs(closed));
  const std::array<double, 2> a = {closed * closed, alpha * alpha};  // one-step factors (ON, OFF)
  out.kappa = lyap::markov_tail_index(config.chain, a);
  if (c.markov) {
    out.rho = lyap::markov_scalar_spectral_radius(alpha, closed, c.p, c.q);
    out.paper_ratio = lyap::paper::theorem13_ratio_bound(alpha, b, l, C);
  } else {
    out.rho = c.p * alpha * alpha + (1 - c.p) * closed * closed;
    out.paper_p = lyap::paper::theorem4_critical_p(alpha, b, l, C);
  }
  std::int64_t run = 0;
  for (std::int64_t k = 0; k <= steps; ++k) {
    const double v = std::abs(out.record.x(0, k));
    if (v > out.max_abs) out.max_abs = v, out.max_step = k;
    if (k < steps) {
      run = out.record.gamma[k] ? run + 1 : 0;
      if (run > out.longest_off_run) out.longest_off_run = run, out.longest_off_run_end = k;
      if (!out.record.gamma[k]) ++out.transmitted_steps;
      out.overflow_steps += out.record.overflow[k];
    }
  }
  return out;
}

void write_and_plot(notebook::Notebook& nb, const std::string& stem, const std::string& title,
                    const std::vector<Case>& cases, const std::vector<Path>& paths, std::int64_t steps, double C) {
  std::string header = "k";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string t = "_case" + std::to_string(i + 1);
    header += ",x" + t + ",abs_x" + t + ",gamma_off" + t + ",quantizer_range" + t + ",overflow" + t;
  }
  std::vector<std::vector<double>> rows;
  const double half_cells = std::pow(2.0, C - 1);
  for (std::int64_t k = 0; k <= steps; ++k) {
    std::vector<double> row = {static_cast<double>(k)};
    for (const Path& p : paths) {
      const double x = p.record.x(0, k);
      row.push_back(x);
      row.push_back(std::abs(x));
      row.push_back(k < steps ? p.record.gamma[k] : 0);
      row.push_back(k < steps ? half_cells * p.record.delta[k] : NAN);  // 2^(C-1) Delta_k
      row.push_back(k < steps ? p.record.overflow[k] : 0);
    }
    rows.push_back(row);
  }
  nb.csv(stem + ".csv", header, rows);

  // |x_k| on a log axis (the excursions span many decades), the range the 2^C cells
  // would cover, and the OFF steps as ticks in a strip below the paths.
  static const char* colors[] = {"#2166ac", "#b2182b"};
  std::ostringstream gp;
  gp << "set title '" << title << "'\nset xlabel 'step k' offset 0,0.8\nset ylabel '|x_k|'\nset logscale y\n"
     << "set format y '1e%L'\nset grid\nset key outside below center horizontal maxcols 2 box\n"
     << "set datafile separator ','\nset xrange [0:" << steps << "]\nset yrange [1e-4:*]\nplot ";
  // Drawn last case first, so that the quieter (stable) path lies on top.
  for (std::size_t n = 0; n < cases.size(); ++n) {
    const std::size_t i = cases.size() - 1 - n;
    const int base = 2 + 5 * static_cast<int>(i);
    const std::string col = colors[i % 2], lab = cases[i].label;
    const double strip = i == 0 ? 2e-4 : 5e-4;  // where this case's OFF ticks are drawn
    if (n) gp << ", ";
    gp << "'" << stem << ".csv' skip 1 using 1:" << base + 1 << " with lines lw 1 lc rgb '" << col << "' title '" << lab
       << ": |x_k|', "
       << "'' skip 1 using 1:" << base + 3 << " with lines lw 1 dt 3 lc rgb '" << col << "' title '" << lab
       << ": range of the 2^C cells, 2^(C-1) Delta_k', "
       << "'' skip 1 using 1:($" << base + 2 << " > 0 ? " << strip << " : 1/0) with points pt 5 ps 0.25 lc rgb '" << col
       << "' title '" << lab << ": OFF steps (switch open)'";
  }
  gp << "\n";
  nb.figure(stem, gp.str(), "1250,800");
}

void report(std::ostringstream& md, const std::vector<Case>& cases, const std::vector<Path>& paths) {
  md << "| case | exact L2 (C = inf) | exact almost sure (C = inf) | Kesten kappa (exact) | paper's verdict (C = 6) | "
        "max abs(x_k) (step) | longest OFF run (ending at step) | hidden overflow / transmitted steps | simulator: diverged |\n"
     << "|---|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const Path& p = paths[i];
    const Case& c = cases[i];
    std::string paper_verdict;
    if (c.markov)
      paper_verdict = std::string(lyap::paper_markov_stable(p.paper_ratio, c.p, c.q) ? "stable" : "unstable") +
                      " (p/q = " + number(c.p / c.q, 4) + " vs Thm 13 bound " + (p.paper_ratio ? number(*p.paper_ratio, 4) : "none") + ")";
    else
      paper_verdict = std::string(c.p < p.paper_p ? "stable" : "unstable") + " (Thm 4 bound p < " + number(p.paper_p, 4) + ")";
    md << "| " << c.label << " | " << (p.rho < 1 ? "stable" : "unstable") << " (rho = " << number(p.rho, 5) << ") | "
       << (p.lyapunov_exponent < 0 ? "stable" : "unstable") << " (exponent " << number(p.lyapunov_exponent, 4) << " per step) | "
       << (p.kappa ? number(*p.kappa, 4) : "none") << " | " << paper_verdict << " | " << number(p.max_abs, 4) << " ("
       << p.max_step << ") | " << p.longest_off_run << " (" << p.longest_off_run_end << ") | " << p.overflow_steps << " / "
       << p.transmitted_steps << " | " << (p.record.diverged ? "yes" : "no") << " |\n";
  }
  md << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("paper_trajectories", argc, argv);
  const covop::SpecFile bern = covop::load_spec_file((notebook::examples_folder() / "paper-bernoulli-scalar-trajectory.json").string());
  const covop::SpecFile mark = covop::load_spec_file((notebook::examples_folder() / "paper-markov-scalar.json").string());
  const double l = covop::design::resolve_gain(bern.spec.plant, bern.spec.gain).L(0, 0);
  const double alpha = bern.spec.plant.A(0, 0), closed = alpha - bern.spec.plant.B(0, 0) * l;
  const double C = bern.spec.channel.capacity_bits;
  const std::int64_t steps = nb.small() ? 300 : bern.spec.simulation.steps;  // the paper: 1000 steps
  const double p_star = lyap::scalar_exact::critical_p(alpha, closed);
  const double p_as = lyap::scalar_exact::almost_sure_critical_p(alpha, closed);

  const std::vector<Case> bern_cases = {{"Bernoulli p = 0.1", false, 0.1, 0}, {"Bernoulli p = 0.3", false, 0.3, 0}};
  const std::vector<Case> markov_cases = {{"Markov (0.05, 0.95)", true, 0.05, 0.95}, {"Markov (0.25, 0.95)", true, 0.25, 0.95}};
  std::vector<Path> bern_paths, markov_paths;
  for (const Case& c : bern_cases) bern_paths.push_back(run(c, bern, l, steps));
  for (const Case& c : markov_cases) markov_paths.push_back(run(c, mark, l, steps));
  write_and_plot(nb, "trajectories_bernoulli",
                 "Sample paths through the real loop, Bernoulli losses (alpha = 3.3, alpha - b l = 0.4, C = 6, seed " +
                     std::to_string(bern.spec.simulation.seed) + ")",
                 bern_cases, bern_paths, steps, C);
  write_and_plot(nb, "trajectories_markov",
                 "Sample paths through the real loop, Markov losses (alpha = 3.3, alpha - b l = 0.4, C = 6, seed " +
                     std::to_string(mark.spec.simulation.seed) + ")",
                 markov_cases, markov_paths, steps, C);

  std::ostringstream md;
  md << "# paper_trajectories — sample paths through the real loop\n\n"
     << "One path per case from `covop::simulate_trajectory` (Algorithm 1, ideal quantizer, C = " << number(C) << " bits, "
     << steps << " steps; specs `examples/" << fs::path(bern.path).filename().string() << "` (seed "
     << bern.spec.simulation.seed << ", sigma_0^2 = " << number(bern.spec.plant.P0(0, 0)) << ") and `examples/"
     << fs::path(mark.path).filename().string() << "` (seed " << mark.spec.simulation.seed << ", sigma_0^2 = "
     << number(mark.spec.plant.P0(0, 0)) << ", starts ON)). Files: `trajectories_{bernoulli,markov}.csv` "
     << "(x_k, abs(x_k), gamma_k, 2^(C-1) Delta_k, overflow flag), `trajectories_{bernoulli,markov}.{png,svg}`.\n\n"
     << "Exact thresholds for Bernoulli losses (C = inf, `lyapunov::scalar_exact`): mean square p < p* = " << number(p_star, 6)
     << " (`critical_p`), almost sure p < " << number(p_as, 6) << " (`almost_sure_critical_p`). "
     << "Markov: exact L2 iff rho < 1 (`markov_scalar_spectral_radius`); the a.s. exponent is "
        "pi_OFF log abs(alpha) + pi_ON log abs(alpha - b l) with the stationary pi (ergodic theorem); kappa from "
        "`lyapunov::markov_tail_index` (E x^2 finite iff kappa > 2).\n\n";
  report(md, bern_cases, bern_paths);
  report(md, markov_cases, markov_paths);
  md << "**The paper's p = 0.1 example is outside the exact L2 region** (p* = " << number(p_star, 4)
     << "; E x_k^2 grows like " << number(bern_paths[0].rho, 4) << "^k) **but inside the almost-sure region** (p < "
     << number(p_as, 4) << "): the path looks stable because almost every path is, while the second moment diverges. "
     << "The \"unstable\" p = 0.3 and Markov (0.25, 0.95) paths are mean-square unstable but almost surely stable as well, "
     << "so through the ideal quantizer they show bursts of growth during OFF runs (x grows like 3.3^k while the switch is "
     << "open) and recover, rather than a divergence at one time point as the paper describes. The hidden overflow "
     << "column counts the transmitted steps whose state lay outside the range 2^C real cells would cover: a "
     << "2^C-cell saturating quantizer would have lost the state there.\n\n"
     << "Both paths of a figure use the same seed and trajectory index, so they share the noise w_k and the switch "
        "uniforms u_k (OFF iff u_k < P(OFF | previous state)): for Bernoulli losses every OFF step at p = 0.1 is also OFF at "
        "p = 0.3, and the large excursions line up with the OFF bursts they share.\n";
  nb.markdown(md.str());
  std::cout << "paper_trajectories: wrote " << nb.out().string() << "\n";
  return 0;
}
