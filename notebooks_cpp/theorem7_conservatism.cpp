// theorem7_conservatism: how much loss Theorem 7 certifies, against the exact answer.
//
// The loop x+ = A x + B u + w, u = -L x when the observation arrives (probability 1 - p)
// and u = 0 when it is lost (probability p), has the covariance recursion
//     P_{k+1} = T_p(P_k) + W,     T_p(P) = p A P A^T + (1 - p) G P G^T,   G = A - B L,
// so it is mean-square stable exactly when rho(T_p) < 1 (T_p maps the PSD cone into itself;
// Krein-Rutman). The exact critical loss probability
//     p* = sup{p : rho(T_s) < 1 for every s <= p}
// is a root of the pencil (I - G(x)G) v = p (A(x)A - G(x)G) v; covop computes it with
// lyapunov::critical_loss_probability (the roots are verified by evaluating rho between them).
//
// The paper's Theorem 7 replaces rho(T_p) by the upper bound p ||A||^2 + (1 - p) ||G||^2
// (submultiplicativity of the spectral norm) and reads off
//     p < (1 - ||G||_2^2) / (||A||_2^2 - ||G||_2^2).
// Because rho(T_p) <= ||T_p|| <= p ||A||^2 + (1 - p) ||G||^2, this is only sufficient (the
// paper calls it necessary and sufficient), and it says nothing when ||G||_2 >= 1 - which
// happens for Schur closed loops, LQR gains included. In the scalar case both sides are
// equal (Theorem 4 part 1 is exact).
//
// What the reader should see: every point on or below the diagonal (exact >= paper), the
// scalar plants on it, and a column of points at "paper = nothing" with p* well above 0.
//
// Systems: the examples (paper's scalar loop, the pendulum, the 3x3 two-input plant at
// Bernoulli losses) and seeded random plants: A = randn(n, n) scaled to a spectral radius
// in [1.05, 1.65] (unstable, so that losses matter), B = randn(n, m), n = 1..5, m = 1..n,
// each with two gains - LQR (Q = I, R = I; design::dlqr) and the smallest-norm gain
// L = B^+ A (design::min_norm_gain: min_L ||A - BL||_2, the gain that gives Theorem 7 its
// best chance). Randomness: covop::standard_normal_matrix / PhiloxStream, seed 7.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "covop/core/linalg.hpp"
#include "covop/core/random.hpp"
#include "covop/core/spec.hpp"
#include "covop/design/dare.hpp"
#include "covop/design/gain.hpp"
#include "covop/design/gain_design.hpp"
#include "covop/lyapunov/operator.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/stability.hpp"
#include "notebook.hpp"

namespace {

using covop::Matrix;
namespace fs = std::filesystem;
namespace lyap = covop::lyapunov;

constexpr std::uint64_t kSeed = 7;

/// One (plant, gain) pair, analysed both ways.
struct System {
  std::string name;
  int family = 0;  // 0 example, 1 random + LQR, 2 random + min-norm gain
  int n = 0, m = 0;
  double rho_A = 0, norm_A = 0, norm_G = 0, rho_G = 0;
  bool applies = false;       // Theorem 7's premise ||G||_2 < 1
  double paper_bound = 0;     // Theorem 7 (0 in the CSV where it does not apply)
  double exact_p = 0;         // exact p*
  int exact_intervals = 0;    // pieces of the exact admissible set {p : rho(T_p) < 1}
};

System analyse(std::string name, int family, const Matrix& A, const Matrix& B, const Matrix& L) {
  System s;
  s.name = std::move(name);
  s.family = family;
  s.n = static_cast<int>(A.rows());
  s.m = static_cast<int>(B.cols());
  const Matrix G = A - B * L;
  s.rho_A = covop::spectral_radius(A);
  s.rho_G = covop::spectral_radius(G);
  const lyap::paper::Theorem7 t7 = lyap::paper::theorem7(A, G);  // the paper's bound
  s.norm_A = t7.A_spectral_norm;
  s.norm_G = t7.closed_loop_spectral_norm;
  s.applies = t7.applies && t7.bound.has_value();
  s.paper_bound = s.applies ? *t7.bound : 0.0;
  const lyap::CriticalProbability exact = lyap::critical_loss_probability(A, G);  // exact
  s.exact_p = exact.critical_p;
  s.exact_intervals = static_cast<int>(exact.admissible.size());
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("theorem7_conservatism", argc, argv);
  const auto start = std::chrono::steady_clock::now();
  std::vector<System> systems;

  // --- The examples, read the way `covop analyze` reads them (gain resolved by design/).
  for (const char* file : {"paper-bernoulli-scalar.json", "pendulum-2x2.json", "two-input-3x3-markov.json"}) {
    const covop::SpecFile spec = covop::load_spec_file((notebook::examples_folder() / file).string());
    const covop::design::ResolvedGain gain = covop::design::resolve_gain(spec.spec.plant, spec.spec.gain);
    systems.push_back(analyse(spec.spec.name, 0, spec.spec.plant.A, spec.spec.plant.B, gain.L));
  }

  // --- Seeded random plants. Streams 3i, 3i + 1, 3i + 2 give A, B and the radius of plant i.
  const int plants = nb.small() ? 60 : 400;
  int skipped = 0;
  for (int i = 0; i < plants; ++i) {
    const int n = 1 + i % 5;
    const int m = 1 + (i / 5) % n;
    const auto stream = static_cast<std::uint64_t>(3 * i);
    Matrix A = covop::standard_normal_matrix(n, n, kSeed, stream);
    const Matrix B = covop::standard_normal_matrix(n, m, kSeed, stream + 1);
    const double radius = 1.05 + 0.6 * covop::PhiloxStream(kSeed, stream + 2).uniform(0);
    A *= radius / covop::spectral_radius(A);
    if (!covop::is_stabilizable(A, B)) {
      ++skipped;
      continue;
    }
    const std::string tag = "random " + std::to_string(i) + " (n=" + std::to_string(n) + ", m=" + std::to_string(m) + ")";
    const Matrix I_n = Matrix::Identity(n, n), I_m = Matrix::Identity(m, m);
    const covop::design::DareResult lqr = covop::design::dlqr(A, B, I_n, I_m);
    if (lqr.summary.converged()) systems.push_back(analyse(tag + " LQR", 1, A, B, lqr.L));
    // The min-norm gain is kept only when it stabilizes the loop without losses (a
    // non-Schur G has p* = 0 and Theorem 7 does not apply: nothing to compare).
    const covop::design::MinNormGain min_norm = covop::design::min_norm_gain(A, B);
    if (covop::spectral_radius(A - B * min_norm.L) < 1)
      systems.push_back(analyse(tag + " min-norm", 2, A, B, min_norm.L));
    else
      ++skipped;
  }

  // --- The data: one row per system.
  std::vector<std::vector<double>> rows;
  for (std::size_t i = 0; i < systems.size(); ++i) {
    const System& s = systems[i];
    rows.push_back({static_cast<double>(i), static_cast<double>(s.family), static_cast<double>(s.n),
                    static_cast<double>(s.m), s.rho_A, s.norm_A, s.rho_G, s.norm_G, s.applies ? 1.0 : 0.0,
                    s.paper_bound, s.exact_p, s.exact_p > 0 ? s.paper_bound / s.exact_p : 0.0,
                    static_cast<double>(s.exact_intervals)});
  }
  nb.csv("systems.csv",
         "id,family,n,m,rho_A,norm_A,rho_G,norm_G,paper_applies,paper_theorem7_bound,exact_critical_p,"
         "paper_over_exact,exact_intervals",
         rows);

  // --- Summary numbers.
  int applies = 0, silent_but_stable = 0, violations = 0, vector_applies = 0, schur_but_norm_ge1 = 0;
  double worst_ratio = 1, sum_ratio = 0, max_silent_p = 0, max_scalar_gap = 0;
  for (const System& s : systems) {
    if (s.applies) {
      ++applies;
      if (s.paper_bound > s.exact_p + 1e-12) ++violations;  // would mean the bound is not sufficient
      if (s.n > 1 && s.exact_p > 0) {
        ++vector_applies;
        worst_ratio = std::min(worst_ratio, s.paper_bound / s.exact_p);
        sum_ratio += s.paper_bound / s.exact_p;
      }
      if (s.n == 1) max_scalar_gap = std::max(max_scalar_gap, std::abs(s.paper_bound - s.exact_p));
    } else if (s.exact_p > 0) {
      ++silent_but_stable;
      max_silent_p = std::max(max_silent_p, s.exact_p);
    }
    if (s.rho_G < 1 && s.norm_G >= 1) ++schur_but_norm_ge1;
  }

  // --- The figure: left, exact p* against Theorem 7's bound (systems where it says
  // nothing drawn at the bottom edge); right, the fraction of p* that Theorem 7 certifies
  // against ||A - BL||_2.
  const std::string script = R"(set datafile separator ','
set multiplot layout 1,2 title 'Theorem 7 (paper) against the exact critical loss probability p* (covop)'
set xlabel 'exact p* = sup{p : rho(T_s) < 1, s <= p}'
set ylabel 'paper: Theorem 7 bound (1-|G|^2)/(|A|^2-|G|^2)'
set xrange [0:1]
set yrange [-0.08:1]
set grid
set key top left box opaque font ',9'
plot x with lines lc rgb '#444444' dt 2 title 'paper = exact', \
     NaN with points pt 2 ps 0.8 lc rgb '#555555' title 'x at -0.04: Theorem 7 says nothing (||A-BL||_2 >= 1)', \
     'systems.csv' skip 1 using ($2==1 && $9==1 ? $11 : NaN):10 with points pt 7 ps 0.6 lc rgb '#2166ac' title 'random, LQR gain', \
     'systems.csv' skip 1 using ($2==1 && $9==0 ? $11 : NaN):(-0.04) with points pt 2 ps 0.6 lc rgb '#2166ac' notitle, \
     'systems.csv' skip 1 using ($2==2 && $9==1 ? $11 : NaN):10 with points pt 5 ps 0.5 lc rgb '#1b7837' title 'random, min-norm gain B^+A', \
     'systems.csv' skip 1 using ($2==2 && $9==0 ? $11 : NaN):(-0.04) with points pt 2 ps 0.6 lc rgb '#1b7837' notitle, \
     'systems.csv' skip 1 using ($2!=0 && $3==1 ? $11 : NaN):10 with points pt 6 ps 0.8 lc rgb '#e08214' title 'scalar plants (exact = paper)', \
     'systems.csv' skip 1 using ($2==0 ? $11 : NaN):($9==1 ? $10 : -0.04) with points pt 9 ps 1.8 lc rgb '#b2182b' title 'examples'
set xlabel '||A - BL||_2'
set ylabel 'paper / exact (fraction of p* Theorem 7 certifies)'
set title 'systems with ||A-BL||_2 > 3 not drawn (ratio 0 there)' font ',9'
set xrange [0:3]
set yrange [-0.05:1.12]
set label 2 'Theorem 7 applies' at 0.05,1.08 font ',9' tc rgb '#b2182b'
set label 3 'Theorem 7 says nothing' at 1.05,1.08 font ',9' tc rgb '#b2182b'
set arrow 1 from 1,-0.05 to 1,1.12 nohead dt 3 lc rgb '#b2182b'
set key center right box opaque font ',9'
plot 'systems.csv' skip 1 using ($2==1 && $3>1 ? $8 : NaN):12 with points pt 7 ps 0.6 lc rgb '#2166ac' title 'random, LQR (n > 1)', \
     'systems.csv' skip 1 using ($2==2 && $3>1 ? $8 : NaN):12 with points pt 5 ps 0.5 lc rgb '#1b7837' title 'random, min-norm (n > 1)', \
     'systems.csv' skip 1 using ($3==1 ? $8 : NaN):12 with points pt 6 ps 0.8 lc rgb '#e08214' title 'scalar plants (exact = paper)', \
     'systems.csv' skip 1 using ($2==0 ? $8 : NaN):12 with points pt 9 ps 1.8 lc rgb '#b2182b' title 'examples'
unset multiplot)";
  nb.figure("theorem7_conservatism", script, "1300,600");

  // --- The report.
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::string md = "# Theorem 7 (paper) against the exact critical loss probability (covop)\n\n";
  md += "Bernoulli losses, infinite capacity. **exact**: p* = sup{p : rho(T_s) < 1 for all s <= p}, "
        "T_p(P) = p A P A^T + (1-p) G P G^T, G = A - BL (lyapunov::critical_loss_probability: roots of the "
        "symmetric-reduced pencil, verified). **paper**: Theorem 7, p < (1 − ‖G‖₂²)/(‖A‖₂² − ‖G‖₂²), "
        "applicable only when ‖G‖₂ < 1 (lyapunov::paper::theorem7).\n\n";
  md += "## Examples\n\n| system | n | m | ‖A‖₂ | ‖A−BL‖₂ | ρ(A−BL) | paper (Theorem 7) | exact p* |\n"
        "|---|---|---|---|---|---|---|---|\n";
  for (const System& s : systems) {
    if (s.family != 0) continue;
    md += "| " + s.name + " | " + std::to_string(s.n) + " | " + std::to_string(s.m) + " | " +
          notebook::number(s.norm_A, 6) + " | " + notebook::number(s.norm_G, 6) + " | " + notebook::number(s.rho_G, 6) +
          " | " + (s.applies ? notebook::number(s.paper_bound, 6) : std::string("does not apply")) + " | " +
          notebook::number(s.exact_p, 6) + " |\n";
  }
  md += "\nThe scalar example's two numbers agree (Theorem 4 part 1 / Theorem 7 are exact for n = 1). "
        "The gains: the spec's (paper's scalar example L = 2.9; LQR for the other two).\n\n";
  md += "## Seeded random plants (seed " + std::to_string(kSeed) + ", " + std::to_string(plants) +
        " plants, n = 1..5, m = 1..n, rho(A) in [1.05, 1.65])\n\n";
  md += "- systems analysed (plant x gain): " + std::to_string(systems.size() - 3) + " random + 3 examples; " +
        std::to_string(skipped) + " skipped (not stabilizable, or a min-norm gain that is not Schur)\n";
  md += "- Theorem 7 applies (‖A−BL‖₂ < 1) to " + std::to_string(applies) + " of " + std::to_string(systems.size()) +
        " systems; where it applies it never exceeds the exact p* (violations: " + std::to_string(violations) +
        ", tolerance 1e-12) — it is sufficient, as proved by the triangle inequality\n";
  md += "- vector systems (n > 1) where it applies: paper/exact averages " +
        notebook::number(vector_applies ? sum_ratio / vector_applies : 0.0, 4) + ", worst " +
        notebook::number(worst_ratio, 4) + " (exact, from the two numbers above)\n";
  for (int family : {1, 2}) {
    int count = 0, family_applies = 0;
    for (const System& s : systems)
      if (s.family == family && s.n > 1) {
        ++count;
        family_applies += s.applies ? 1 : 0;
      }
    md += std::string("- ") + (family == 1 ? "LQR gains" : "min-norm gains B^+A") + " on vector plants: Theorem 7 applies to " +
          std::to_string(family_applies) + " of " + std::to_string(count) + "\n";
  }
  md += "- scalar systems: largest |paper - exact| = " + notebook::number(max_scalar_gap, 3) + " (round-off)\n";
  md += "- " + std::to_string(schur_but_norm_ge1) + " systems have a Schur closed loop (rho(A-BL) < 1) but ‖A−BL‖₂ ≥ 1, and " +
        std::to_string(silent_but_stable) + " systems with exact p* > 0 get no certificate at all from Theorem 7 "
        "(largest such exact p*: " + notebook::number(max_silent_p, 6) + ")\n\n";
  md += "Files: systems.csv (one row per system; family 0 example, 1 random + LQR, 2 random + min-norm gain B^+A; "
        "paper_theorem7_bound is 0 where paper_applies = 0), theorem7_conservatism.png/.svg.\n\n";
  md += "Run time: " + notebook::number(seconds, 3) + " s (" + (nb.small() ? "small" : "full") + " mode).\n";
  nb.markdown(md);
  std::cout << md;
  return 0;
}
