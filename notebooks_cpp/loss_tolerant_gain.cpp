// loss_tolerant_gain: the gain that tolerates the most packet loss, against LQR.
//
// With Bernoulli losses (probability p the observation is lost and u = 0), the loop with
// gain L is mean-square stable iff rho(T_p) < 1, T_p(P) = p A P A^T + (1-p) G P G^T,
// G = A - BL, and its exact critical loss probability is p*(L) = sup{p : rho(T_s) < 1, s <= p}.
// Two facts frame the design:
//  * no gain does better than the open loop allows: for one input
//        sup_L p*(L) = 1 / prod |lambda_u(A)|^2      (Elia 2005; product over |lambda| >= 1),
//    and 1/rho(A)^2 bounds it for any number of inputs (the OFF mode alone must not blow up
//    faster than 1/p);
//  * the supremum is the critical probability p_c of the modified Riccati equation
//        S = Q + A^T S A - (1-p) A^T S B (R + B^T S B)^{-1} B^T S A
//    (Schenato et al. 2007), whose gains approach it.
// design::design_gain with DesignObjective::kMaxLossTolerance maximises the exact p*(L)
// (NLopt Subplex from several starts - the spec gain, LQR, the modified Riccati gain near
// p_c, deadbeat, min-norm - then a gradient polish using dp*/dL from the Perron pair).
// LQR (the p = 0 DARE gain, design::dlqr) is optimal without losses and does not aim at p*.
//
// Plants: the pendulum (examples/pendulum-2x2.json: LQR p* = 0.4132 vs the limit
// 1/(1.2 * 1.1)^2 = 0.5739), the paper's scalar plant alpha = 3.3, b = 1 (limit 1/3.3^2,
// reached by deadbeat l = alpha; the paper's l = 2.9 gives 0.0783), and in full mode a
// seeded random 6x6 single-input plant. For each: rho(T_p) against p for the gains with the
// limit marked, and the exact average LQ cost J(L) = lim E[x^T Q x + 1{ON} u^T R u]
// (design::evaluate_lq) against p, beside the best cost any gain achieves at that p (the
// modified Riccati gain, design::modified_riccati).
// What the reader should see: the designed gain's rho crosses 1 at the limit, LQR's well
// before it; the designed gain pays in LQ cost at small p, and LQR's cost blows up at its p*.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "covop/core/linalg.hpp"
#include "covop/core/random.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/gain.hpp"
#include "covop/design/gain_design.hpp"
#include "covop/design/riccati.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/stability.hpp"
#include "notebook.hpp"

namespace {

using covop::Matrix;
namespace fs = std::filesystem;
namespace design = covop::design;
namespace lyap = covop::lyapunov;

struct NamedGain {
  std::string name;
  Matrix L;
  double critical_p = 0;   // exact p*(L)
  double norm_G = 0;       // ||A - BL||_2
  double rho_G = 0;        // rho(A - BL): rho(T_0) = rho(A - BL)^2
  std::optional<double> theorem7;  // paper's bound (only when ||A - BL||_2 < 1)
};

struct PlantStudy {
  std::string name, stem;
  Matrix A, B, Q, R, W;
  double design_p = 0;             // the loss probability the design problem carries
  std::optional<Matrix> spec_gain;
  double p_max_plot = 1;           // right end of the p axis
  std::vector<double> cost_ps;     // p values of the cost table
  // Filled by study():
  std::vector<NamedGain> gains;
  design::DesignResult designed;
  double seconds = 0;
};

NamedGain named(const std::string& name, const PlantStudy& s, const Matrix& L) {
  NamedGain g;
  g.name = name;
  g.L = L;
  const Matrix G = s.A - s.B * L;
  g.critical_p = lyap::critical_loss_probability(s.A, G).critical_p;  // exact
  g.norm_G = covop::spectral_norm(G);
  g.rho_G = covop::spectral_radius(G);
  const lyap::paper::Theorem7 t7 = lyap::paper::theorem7(s.A, G);     // paper
  if (t7.applies) g.theorem7 = t7.bound;
  return g;
}

std::optional<double> lq_cost(const PlantStudy& s, const Matrix& L, double p) {
  return design::evaluate_lq(s.A, s.B, s.Q, s.R, s.W, covop::LossSpec::bernoulli(p), L).cost;
}

/// Designs the max-loss-tolerance gain, collects the gains to compare and writes the CSVs
/// STEM_rho.csv (p, rho per gain) and STEM_cost.csv (p, J per gain, best J; 0 = infinite).
void study(PlantStudy& s, const notebook::Notebook& nb, const std::vector<std::pair<std::string, Matrix>>& extra) {
  const auto start = std::chrono::steady_clock::now();
  design::DesignProblem problem;
  problem.A = s.A;
  problem.B = s.B;
  problem.W = s.W;
  problem.Q = s.Q;
  problem.R = s.R;
  problem.loss = covop::LossSpec::bernoulli(s.design_p);
  problem.spec_gain = s.spec_gain;
  design::DesignOptions options;
  options.objective = design::DesignObjective::kMaxLossTolerance;
  s.designed = design::design_gain(problem, options);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  s.gains.push_back(named("LQR (DARE, no losses)", s, design::dlqr(s.A, s.B, s.Q, s.R).L));
  s.gains.push_back(named("max-loss-tolerance (designed)", s, s.designed.L));
  for (const auto& [name, L] : extra) s.gains.push_back(named(name, s, L));

  const int points = 400;
  std::vector<std::vector<double>> rho_rows, cost_rows;
  for (int i = 0; i <= points; ++i) {
    const double p = s.p_max_plot * i / points;
    std::vector<double> rho_row = {p}, cost_row = {p};
    for (const NamedGain& g : s.gains) {
      const lyap::BernoulliOperator op(s.A, s.A - s.B * g.L, p);
      rho_row.push_back(lyap::spectral_radius(op).value);
      cost_row.push_back(lq_cost(s, g.L, p).value_or(0.0));
    }
    // The best LQ cost of any gain at this p (the modified Riccati equation), up to p_c.
    const double limit = s.designed.limits.critical_p_single_input.value_or(s.designed.limits.critical_p_upper_bound);
    double best = 0;
    if (p < 0.995 * limit) {
      const design::IntermittentLqResult opt = design::modified_riccati(s.A, s.B, s.Q, s.R, s.W, p);
      best = opt.cost.value_or(0.0);
    }
    cost_row.push_back(best);
    rho_rows.push_back(rho_row);
    cost_rows.push_back(cost_row);
  }
  std::string header = "p";
  for (std::size_t j = 0; j < s.gains.size(); ++j) header += ",gain" + std::to_string(j);
  nb.csv(s.stem + "_rho.csv", header, rho_rows);
  nb.csv(s.stem + "_cost.csv", header + ",best_modified_riccati", cost_rows);
}

std::string matrix_text(const Matrix& L) {
  std::string t = "[";
  for (Eigen::Index j = 0; j < L.size(); ++j) t += (j ? ", " : "") + notebook::number(L.data()[j], 5);
  return t + "]";
}

std::string report(const PlantStudy& s) {
  const design::DesignLimits& lim = s.designed.limits;
  std::string md = "## " + s.name + "\n\n";
  md += "Limits (exact): 1/rho(A)^2 = " + notebook::number(lim.critical_p_upper_bound, 6) + " (any number of inputs)";
  if (lim.critical_p_single_input)
    md += "; single input, Elia's sup_L p* = 1/prod|lambda_u(A)|^2 = " + notebook::number(*lim.critical_p_single_input, 9);
  if (lim.critical_p_riccati)
    md += "; modified Riccati p_c bracketed in [" + notebook::number(lim.critical_p_riccati->lower, 6) + ", " +
          notebook::number(lim.critical_p_riccati->upper, 6) + "]";
  md += ". Smallest ‖A − BL‖₂ over all gains (exact, design::min_norm_gain): " +
        notebook::number(lim.min_norm.spectral_norm, 6) +
        (lim.min_norm.feasible ? " < 1, so Theorem 7 can apply" : " >= 1, so Theorem 7 (paper) applies to no gain") + ".\n\n";
  md += "Design (design::design_gain, max-loss-tolerance): winner start '" + s.designed.summary.winner + "', " +
        std::to_string(s.designed.summary.evaluations) + " evaluations, " + notebook::number(s.seconds, 3) +
        " s; " + s.designed.summary.algorithm + " (" + s.designed.summary.result + ").\n\n";
  md += "| gain | L (column-major) | ρ(A − BL) | ‖A − BL‖₂ | exact p* | paper (Theorem 7) |";
  for (double p : s.cost_ps) md += " J at p = " + notebook::number(p, 3) + " |";
  md += "\n|---|---|---|---|---|---|";
  for (std::size_t i = 0; i < s.cost_ps.size(); ++i) md += "---|";
  md += "\n";
  for (const NamedGain& g : s.gains) {
    md += "| " + g.name + " | " + matrix_text(g.L) + " | " + notebook::number(g.rho_G, 5) + " | " +
          notebook::number(g.norm_G, 5) + " | " +
          notebook::number(g.critical_p, 9) + " | " + (g.theorem7 ? notebook::number(*g.theorem7, 6) : std::string("does not apply")) + " |";
    for (double p : s.cost_ps) {
      const auto J = lq_cost(s, g.L, p);
      md += " " + (J ? notebook::number(*J, 6) : std::string("∞ (unstable)")) + " |";
    }
    md += "\n";
  }
  md += "| best gain at each p (modified Riccati) | - | - | - | - | - |";
  for (double p : s.cost_ps) {
    const design::IntermittentLqResult opt = design::modified_riccati(s.A, s.B, s.Q, s.R, s.W, p);
    md += " " + (opt.cost ? notebook::number(*opt.cost, 6) : std::string("none")) + " |";
  }
  const NamedGain& lqr = s.gains[0];
  const NamedGain& best = s.gains[1];
  md += "\n\nThe designed gain reaches p* = " + notebook::number(best.critical_p, 9) + " against LQR's " +
        notebook::number(lqr.critical_p, 9) + " (both exact); its closed loop without losses is " +
        (best.rho_G > lqr.rho_G ? "slower" : "faster") + " (ρ(A − BL) = " + notebook::number(best.rho_G, 4) + " vs " +
        notebook::number(lqr.rho_G, 4) + ").";
  md += "\n\nJ: the exact average LQ cost per step, lim E[xᵀQx + 1{ON} uᵀRu] (design::evaluate_lq, Q = I, R = I, W = I), "
        "at Bernoulli loss probability p.\n\n";
  return md;
}

/// gnuplot commands for one plant's two panels (rho and cost).
std::string panels(const PlantStudy& s) {
  const char* colors[] = {"#2166ac", "#b2182b", "#1b7837", "#e08214"};
  const double limit = s.designed.limits.critical_p_single_input.value_or(s.designed.limits.critical_p_upper_bound);
  std::string g = "unset arrow\nunset label\nunset logscale y\nset xrange [0:" + notebook::number(s.p_max_plot, 6) +
                  "]\nset yrange [0:2]\nset format y '%g'\nset xlabel 'loss probability p'\nset ylabel 'rho(T_p)'\n"
                  "set key top left box opaque font ',9'\n";
  g += "set title '" + s.name + ": exact rho(T_p); limit sup p* = " + notebook::number(limit, 5) + "'\n";
  g += "set arrow 1 from " + notebook::number(limit, 9) + ",0 to " + notebook::number(limit, 9) +
       ",2 nohead lw 2 dt 2 lc rgb '#555555'\n";
  g += "set label 1 'limit' at " + notebook::number(limit, 9) + ",0.1 right offset -0.5,0 font ',9'\n";
  g += "plot 1 with lines lc rgb '#999999' notitle";
  for (std::size_t j = 0; j < s.gains.size(); ++j)
    g += ", '" + s.stem + "_rho.csv' skip 1 using 1:" + std::to_string(j + 2) + " with lines lw 2 lc rgb '" +
         colors[j % 4] + "' title '" + s.gains[j].name + ", p* = " + notebook::number(s.gains[j].critical_p, 4) + "'";
  g += "\n";
  g += "unset arrow\nunset label\nset logscale y\nset yrange [*:*]\nset format y '%g'\nset ylabel 'exact LQ cost J (log)'\n";
  g += "set title '" + s.name + ": average LQ cost (Q = I, R = I, W = I)'\n";
  g += "set arrow 1 from " + notebook::number(limit, 9) + ",graph 0 to " + notebook::number(limit, 9) +
       ",graph 1 nohead lw 2 dt 2 lc rgb '#555555'\n";
  g += "plot '" + s.stem + "_cost.csv' skip 1 using 1:($" + std::to_string(s.gains.size() + 2) +
       " > 0 ? $" + std::to_string(s.gains.size() + 2) +
       " : NaN) with lines lw 4 lc rgb '#cccccc' title 'best gain at each p (modified Riccati)'";
  for (std::size_t j = 0; j < s.gains.size(); ++j)
    g += ", '" + s.stem + "_cost.csv' skip 1 using 1:($" + std::to_string(j + 2) + " > 0 ? $" + std::to_string(j + 2) +
         " : NaN) with lines lw 2 lc rgb '" + colors[j % 4] + "' title '" + s.gains[j].name + "'";
  g += "\n";
  return g;
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("loss_tolerant_gain", argc, argv);
  const auto start = std::chrono::steady_clock::now();
  std::vector<PlantStudy> studies;

  // --- The pendulum, read from its spec (LQR with Q = I, R = 1; Bernoulli p = 0.1).
  {
    const covop::SpecFile file = covop::load_spec_file((notebook::examples_folder() / "pendulum-2x2.json").string());
    const covop::Spec& spec = file.spec;
    PlantStudy s;
    s.name = "pendulum-2x2";
    s.stem = "pendulum";
    s.A = spec.plant.A;
    s.B = spec.plant.B;
    s.W = spec.plant.W;
    s.Q = spec.gain.Q;
    s.R = spec.gain.R;
    s.design_p = spec.loss->p;
    s.spec_gain = design::resolve_gain(spec.plant, spec.gain).L;
    s.p_max_plot = 0.7;
    s.cost_ps = {0.0, 0.1, 0.2, 0.3, 0.4, 0.5};
    // The LQ-optimal gain at the spec's p (modified Riccati): the cost-optimal trade-off.
    const Matrix intermittent = design::modified_riccati(s.A, s.B, s.Q, s.R, s.W, s.design_p).L;
    // A compromise: the cheapest gain (LQ cost at p = 0.1) that still tolerates p = 0.55
    // (design::design_gain, DesignObjective::kMinCostAtLoss).
    design::DesignProblem problem;
    problem.A = s.A;
    problem.B = s.B;
    problem.W = s.W;
    problem.Q = s.Q;
    problem.R = s.R;
    problem.loss = covop::LossSpec::bernoulli(s.design_p);
    problem.spec_gain = s.spec_gain;
    design::DesignOptions options;
    options.objective = design::DesignObjective::kMinCostAtLoss;
    options.p_required = 0.55;
    const design::DesignResult compromise = design::design_gain(problem, options);
    std::vector<std::pair<std::string, Matrix>> extra = {{"LQ-optimal at p = 0.1 (modified Riccati)", intermittent}};
    if (compromise.found) extra.push_back({"min cost at p = 0.1 s.t. p* >= 0.55", compromise.L});
    study(s, nb, extra);
    studies.push_back(std::move(s));
  }

  // --- The paper's scalar plant, alpha = 3.3, b = 1 (Q = R = W = 1).
  {
    PlantStudy s;
    s.name = "scalar alpha = 3.3, b = 1";
    s.stem = "scalar";
    s.A = Matrix::Constant(1, 1, 3.3);
    s.B = Matrix::Constant(1, 1, 1.0);
    s.Q = s.R = s.W = Matrix::Identity(1, 1);
    s.design_p = 0.05;
    s.spec_gain = Matrix::Constant(1, 1, 2.9);
    s.p_max_plot = 0.15;
    s.cost_ps = {0.0, 0.02, 0.05, 0.07, 0.09};
    study(s, nb, {{"paper l = 2.9", Matrix::Constant(1, 1, 2.9)}});
    studies.push_back(std::move(s));
  }

  // --- Seeded random 6x6 single-input plants (full mode: about a second of design each).
  // A = randn(6, 6) scaled to spectral radius 1.3, B = randn(6, 1), streams 0 and 1 of seed s.
  // Seeds 1..6 are designed and tabulated; seed 2 is the one drawn in the figure.
  std::string random_table;
  if (!nb.small()) {
    constexpr std::uint64_t kShownSeed = 2;
    random_table = "## Random 6x6 single-input plants (A = randn scaled to rho(A) = 1.3, B = randn; seeds 1-6)\n\n"
                   "| seed | unstable eigenvalues | LQR p* (exact) | designed p* (exact) | Elia limit (exact) | design s |\n"
                   "|---|---|---|---|---|---|\n";
    for (std::uint64_t seed = 1; seed <= 6; ++seed) {
      PlantStudy s;
      s.name = "random 6x6, one input (seed " + std::to_string(seed) + ")";
      s.stem = "random6_seed" + std::to_string(seed);
      s.A = covop::standard_normal_matrix(6, 6, seed, 0);
      s.A *= 1.3 / covop::spectral_radius(s.A);
      s.B = covop::standard_normal_matrix(6, 1, seed, 1);
      s.Q = s.W = Matrix::Identity(6, 6);
      s.R = Matrix::Identity(1, 1);
      s.design_p = 0.1;
      s.p_max_plot = 0.7;
      s.cost_ps = {0.0, 0.1, 0.2, 0.3};
      if (seed == kShownSeed) {
        s.stem = "random6";
        study(s, nb, {});
      } else {
        // Table only: the design and the two p* values, no curves.
        design::DesignProblem problem;
        problem.A = s.A;
        problem.B = s.B;
        problem.W = s.W;
        problem.Q = s.Q;
        problem.R = s.R;
        problem.loss = covop::LossSpec::bernoulli(s.design_p);
        design::DesignOptions options;
        options.objective = design::DesignObjective::kMaxLossTolerance;
        const auto t0 = std::chrono::steady_clock::now();
        s.designed = design::design_gain(problem, options);
        s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        s.gains.push_back(named("LQR (DARE, no losses)", s, design::dlqr(s.A, s.B, s.Q, s.R).L));
        s.gains.push_back(named("max-loss-tolerance (designed)", s, s.designed.L));
      }
      int unstable = 0;
      for (const auto& lambda : covop::eigenvalues(s.A)) unstable += std::abs(lambda) >= 1 ? 1 : 0;
      random_table += "| " + std::to_string(seed) + (seed == kShownSeed ? " (figure)" : "") + " | " +
                      std::to_string(unstable) + " | " + notebook::number(s.gains[0].critical_p, 6) + " | " +
                      notebook::number(s.gains[1].critical_p, 6) + " | " +
                      notebook::number(s.designed.limits.critical_p_single_input.value_or(0.0), 6) + " | " +
                      notebook::number(s.seconds, 3) + " |\n";
      if (seed == kShownSeed) studies.push_back(std::move(s));
    }
    random_table += "\n";
  }

  // --- The figure: one row per plant, rho(T_p) on the left, the LQ cost on the right.
  std::string script = "set datafile separator ','\nset grid\nset multiplot layout " + std::to_string(studies.size()) +
                       ",2 title 'Loss-tolerant gain (design::design_gain, max-loss-tolerance) vs LQR: exact results'\n";
  for (const PlantStudy& s : studies) script += panels(s);
  script += "unset multiplot\n";
  nb.figure("loss_tolerant_gain", script, studies.size() == 3 ? "1300,1350" : "1300,900");

  // --- The report.
  std::string md = "# The most loss-tolerant gain vs LQR\n\n";
  md += "Bernoulli losses, infinite capacity. Everything here is **exact** (covop) except the Theorem 7 column "
        "(**paper**). p*: lyapunov::critical_loss_probability of A and A − BL. The designed gain maximises p* "
        "(design::design_gain with DesignObjective::kMaxLossTolerance).\n\n";
  for (const PlantStudy& s : studies) md += report(s);
  md += random_table;
  if (nb.small()) md += "(The random 6x6 plant is designed in full mode only.)\n\n";
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  md += "Files: pendulum_rho.csv, pendulum_cost.csv, scalar_rho.csv, scalar_cost.csv" +
        std::string(nb.small() ? "" : ", random6_rho.csv, random6_cost.csv") +
        " (columns gain0.. in the order of the tables; cost 0 = infinite, the loop is not mean-square stable), "
        "loss_tolerant_gain.png/.svg.\n\n";
  md += "Run time: " + notebook::number(seconds, 3) + " s (" + (nb.small() ? "small" : "full") + " mode).\n";
  nb.markdown(md);
  std::cout << md;
  return 0;
}
