// paper_bounds — the paper's figures "upper bounds of p" (Bernoulli) and "of p/q" (Markov)
// against the channel capacity C, with covop's exact answers drawn beside them.
//
// The loop is the paper's scalar example x+ = alpha x - b l x_hat + w with the closed loop
// c = alpha - b l held at 0.4 (b = 1, so l = alpha - 0.4; l = 2.9 at alpha = 3.3). When the
// switch is ON the state crosses a C-bit channel through the paper's uniform quantizer.
//
// Bernoulli losses, P(OFF) = p i.i.d.:
//   * paper, Theorem 4 (parts 2-3): with eta = 2 pi e / 2^(2C) and G = b^2 l^2 / 12,
//       p < (1 - c^2 - eta G) / (alpha^2 - c^2 - eta G)   above the floor (1/2) log2(pi e alpha^2 / 6);
//     a statement about the paper's quantization-noise model with this gain.
//   * exact, data-rate theorem for the erasure channel (Minero, Franceschetti, Dey & Nair 2009):
//     some coder and controller stabilise the loop in mean square iff
//       (p + (1 - p) 2^(-2C)) alpha^2 < 1,   i.e.  p < (1 - alpha^2 2^(-2C)) / (alpha^2 (1 - 2^(-2C))),
//     which no scheme can beat; its floor is log2|alpha| bits and it tends to 1/alpha^2.
//   * exact, infinite capacity, this gain: p* = (1 - c^2) / (alpha^2 - c^2) — in the scalar
//     case Theorem 4 part 1 is exact, and the finite-C paper curve tends to it.
//
// Markov losses, p = P(ON -> OFF), q = P(OFF -> ON):
//   * paper, Theorem 13 part 2: p/q < (1 - c^2 - eta G) / (alpha^2 - 1) (floor as its proof
//     derives it, (1/2) log2(pi e alpha^2 / 6)). One number p/q for the whole (p, q) square.
//   * exact: the loop is a Markov jump linear system, mean-square stable iff the spectral
//     radius of [[(1-p) a_on, q a_off], [p a_on, (1-q) a_off]] is below 1 (Costa, Fragoso &
//     Marques 2005, Thm 3.9), a_off = alpha^2 and a_on the ON mode's one-step second-moment
//     factor. Depending on q, not only on p/q. We trace its boundary p at a few fixed q:
//       - the paper's own quantization-noise model, mode-coupled: a_on = c^2 + eta G (exact for
//         that model; at C = inf it is the exact loop);
//       - the data-rate limit of the Markov erasure channel, a_on = alpha^2 2^(-2C) (any coder;
//         Coviello, Minero & Franceschetti: the scalar loop is stabilisable iff alpha^2 times the
//         spectral radius of the rate process's second-moment matrix is < 1).
//     Both use covop's closed-form markov_scalar_spectral_radius(alpha, sqrt(a_on), p, q).
//     For q <= 1 - 1/alpha^2 (0.908 at alpha = 3.3) no p > 0 is stable at any capacity:
//     the OFF bursts alone blow up, which no p/q bound can express.
//
// What the reader should see: the paper's Bernoulli curves lie below the data-rate curves
// (its quantizer costs ~0.25 bits and its gain costs the gap between p* and 1/alpha^2) —
// except just above the floor for |alpha| = 1.5, where the paper's model claims more than
// any coder can achieve — and its
// Markov ratio is one line where the exact boundary depends strongly on q — conservative at
// q = 0.95 and q = 1, optimistic below q ~ 0.92.
#include <cmath>
#include <iostream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <covop/lyapunov/markov.hpp>
#include <covop/lyapunov/paper.hpp>

#include "notebook.hpp"

namespace {

namespace paper = covop::lyapunov::paper;
namespace exact = covop::lyapunov::scalar_exact;
using notebook::number;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kClosedLoop = 0.4;  // alpha - b l, the paper's example
constexpr double kB = 1.0;

/// NaN (a gap in the plot) where no p is admissible.
double positive_or_gap(double p) { return p > 0 ? p : kNaN; }

/// The exact Markov boundary at fixed q: sup{p in [0, 1] : rho(p, q) < 1}, with the ON
/// mode's second-moment factor a_on (alpha^2 is the OFF factor). The closed form's stable
/// set in p is an interval starting at 0 (see the header), so bisection on the verdict is
/// exact to 1e-15. Returns 0 when even p -> 0 is unstable.
double markov_boundary_p(double alpha, double a_on, double q) {
  const double c = std::sqrt(a_on);
  auto stable = [&](double p) { return covop::lyapunov::markov_scalar_spectral_radius(alpha, c, p, q) < 1.0; };
  if (!stable(1e-15)) return 0.0;
  if (stable(1.0)) return 1.0;
  double lo = 1e-15, hi = 1.0;
  while (hi - lo > 1e-15) {
    const double mid = 0.5 * (lo + hi);
    (stable(mid) ? lo : hi) = mid;
  }
  return lo;
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("paper_bounds", argc, argv);
  const std::vector<double> alphas = {1.5, 2.0, 3.3, 5.0};  // the paper plots several |alpha|
  const double step = nb.small() ? 0.05 : 0.005;             // capacity grid in bits
  const double max_capacity = 12.0;
  std::vector<double> capacities;
  for (int k = 0; k * step <= max_capacity + 1e-12; ++k) capacities.push_back(k * step);

  // ---- Bernoulli: one row per capacity, three columns per alpha ------------------------
  std::vector<std::vector<double>> bernoulli;
  std::string header = "capacity_bits";
  for (double a : alphas) {
    const std::string s = number(a, 3);
    header += ",p_paper_thm4_a" + s + ",p_exact_data_rate_a" + s + ",p_exact_inf_capacity_a" + s;
  }
  // Where (if anywhere) the paper's curve claims more than any coder can do.
  std::vector<std::optional<double>> paper_beats_data_rate(alphas.size());
  // Below the paper's floor Theorem 4 part 2's formula can still give p > 0 (part 3 says
  // "always unstable"): its numerator 1 - c^2 - eta G is positive from
  // C = (1/2) log2(2 pi e G / (1 - c^2)).
  std::vector<std::optional<double>> formula_positive_from(alphas.size());
  for (std::size_t i = 0; i < alphas.size(); ++i) {
    const double G = paper::quant_weight(kB, (alphas[i] - kClosedLoop) / kB);
    formula_positive_from[i] = 0.5 * std::log2(2.0 * M_PI * M_E * G / (1.0 - kClosedLoop * kClosedLoop));
  }
  // ... and the capacities where the paper's curve lies above the data-rate limit.
  std::vector<std::optional<double>> paper_beats_data_rate_until(alphas.size());
  for (double C : capacities) {
    std::vector<double> row = {C};
    for (std::size_t i = 0; i < alphas.size(); ++i) {
      const double alpha = alphas[i], l = (alpha - kClosedLoop) / kB;
      const double p_paper = paper::theorem4_critical_p(alpha, kB, l, C);
      const double p_rate = exact::erasure_critical_p(alpha, C);
      row.push_back(positive_or_gap(p_paper));
      row.push_back(positive_or_gap(p_rate));
      row.push_back(exact::critical_p(alpha, kClosedLoop));
      if (p_paper > p_rate + 1e-12) {
        if (!paper_beats_data_rate[i]) paper_beats_data_rate[i] = C;
        paper_beats_data_rate_until[i] = C;
      }
    }
    bernoulli.push_back(row);
  }
  nb.csv("bounds_bernoulli.csv", header, bernoulli);

  static const char* colors[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a"};
  std::ostringstream gp;
  gp << "set title 'Upper bounds of p for L2 stability, Bernoulli losses (alpha - b l = 0.4)'\n"
     << "set xlabel 'channel capacity C [bits per use]' offset 0,0.8\nset ylabel 'largest admissible loss probability p'\n"
     << "set grid\nset key outside below center horizontal maxcols 3 box\n"
     << "set datafile separator ','\nset datafile missing 'nan'\n"
     << "set xrange [0:" << max_capacity << "]\nset yrange [0:0.5]\nplot ";
  for (std::size_t i = 0; i < alphas.size(); ++i) {
    const std::string lab = "|alpha| = " + number(alphas[i], 3), col = colors[i];
    const int base = 2 + 3 * static_cast<int>(i);
    if (i) gp << ", ";
    gp << "'bounds_bernoulli.csv' skip 1 using 1:" << base + 1 << " with lines lw 2 lc rgb '" << col
       << "' title 'exact data-rate limit (any coder), " << lab << "', "
       << "'' skip 1 using 1:" << base << " with lines lw 2 dt 2 lc rgb '" << col << "' title 'paper Thm 4, " << lab << "', "
       << "'' skip 1 using 1:" << base + 2 << " with lines lw 1 dt 3 lc rgb '" << col
       << "' title 'exact p* at C = inf (this gain), " << lab << "'";
  }
  gp << "\n";
  nb.figure("bounds_bernoulli", gp.str(), "1250,750");

  // ---- Markov: the paper's ratio for every alpha, the exact boundary at fixed q --------
  const double alpha0 = 3.3, l0 = (alpha0 - kClosedLoop) / kB, G0 = paper::quant_weight(kB, l0);
  const std::vector<double> fixed_q = {1.0, 0.95, 0.915};
  std::string mheader = "capacity_bits";
  for (double a : alphas) mheader += ",pq_paper_thm13_a" + number(a, 3);
  for (double q : fixed_q) mheader += ",pq_exact_model_q" + number(q, 3) + ",pq_exact_data_rate_q" + number(q, 3);
  std::vector<std::vector<double>> markov;
  for (double C : capacities) {
    std::vector<double> row = {C};
    for (double alpha : alphas) {
      const auto ratio = paper::theorem13_ratio_bound(alpha, kB, (alpha - kClosedLoop) / kB, C);
      row.push_back(ratio ? positive_or_gap(*ratio) : kNaN);
    }
    const double a_model = kClosedLoop * kClosedLoop + paper::eta(C) * G0;  // paper's model, ON factor
    const double a_rate = alpha0 * alpha0 * std::pow(2.0, -2.0 * C);          // data-rate, ON factor
    for (double q : fixed_q) {
      row.push_back(positive_or_gap(markov_boundary_p(alpha0, a_model, q)) / q);
      row.push_back(positive_or_gap(markov_boundary_p(alpha0, a_rate, q)) / q);
    }
    markov.push_back(row);
  }
  nb.csv("bounds_markov.csv", mheader, markov);

  std::ostringstream gm;
  gm << "set title 'Upper bounds of p/q, Markov losses (alpha - b l = 0.4); exact boundaries at fixed q for |alpha| = 3.3'\n"
     << "set xlabel 'channel capacity C [bits per use]' offset 0,0.8\nset ylabel 'largest admissible p/q'\n"
     << "set grid\nset key outside below center horizontal maxcols 2 box\n"
     << "set datafile separator ','\nset datafile missing 'nan'\n"
     << "set xrange [0:" << max_capacity << "]\nset logscale y\nset yrange [0.01:2]\nplot ";
  for (std::size_t i = 0; i < alphas.size(); ++i) {
    if (i) gm << ", ";
    gm << "'bounds_markov.csv' skip 1 using 1:" << 2 + i << " with lines lw 2 dt 2 lc rgb '" << colors[i]
       << "' title 'paper Thm 13, |alpha| = " << number(alphas[i], 3) << "'";
  }
  // The exact curves for |alpha| = 3.3 in shades of its colour. The data-rate limit is drawn
  // for the paper's q = 0.95 only: above ~4 bits it admits every p (p/q = 1/q), which says
  // that with a good enough coder only the OFF bursts matter.
  static const char* qcolors[] = {"#3f007d", "#6a51a3", "#9e9ac8"};
  for (std::size_t j = 0; j < fixed_q.size(); ++j) {
    const int base = 2 + static_cast<int>(alphas.size()) + 2 * static_cast<int>(j);
    const std::string q = number(fixed_q[j], 4);
    gm << ", '' skip 1 using 1:" << base << " with lines lw 2 lc rgb '" << qcolors[j]
       << "' title 'exact, q = " << q << " (|alpha| = 3.3, quantizer model)'";
    if (fixed_q[j] == 0.95)
      gm << ", '' skip 1 using 1:" << base + 1 << " with lines lw 1 dt 4 lc rgb '#000000'"
         << " title 'exact data-rate limit, q = 0.95 (|alpha| = 3.3, any coder)'";
  }
  gm << "\n";
  nb.figure("bounds_markov", gm.str(), "1250,750");

  // ---- The report ----------------------------------------------------------------------
  std::ostringstream md;
  md << "# paper_bounds — upper bounds of p and p/q against the capacity\n\n"
     << "Closed loop alpha - b l = 0.4, b = 1 (the paper's example; l = alpha - 0.4). Capacity grid 0 to "
     << max_capacity << " bits in steps of " << step << ". Files: `bounds_bernoulli.csv`, `bounds_markov.csv`, "
     << "`bounds_bernoulli.{png,svg}`, `bounds_markov.{png,svg}`.\n\n"
     << "## Bernoulli losses\n\n"
     << "| abs(alpha) | paper floor (Thm 4 part 3) [bits] | exact floor log2 abs(alpha) [bits] | paper p bound at C = 6 (Thm 4) | "
        "exact data-rate p at C = 6 | exact p* at C = inf, this gain (= Thm 4 part 1) | exact data-rate p at C = inf (1/alpha^2) |\n"
     << "|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < alphas.size(); ++i) {
    const double alpha = alphas[i], l = (alpha - kClosedLoop) / kB;
    md << "| " << number(alpha, 3) << " | " << number(paper::theorem4_floor_bits(alpha), 6) << " | "
       << number(std::log2(alpha), 6) << " | " << number(paper::theorem4_critical_p(alpha, kB, l, 6.0), 6) << " | "
       << number(exact::erasure_critical_p(alpha, 6.0), 6) << " | " << number(exact::critical_p(alpha, kClosedLoop), 6)
       << " | " << number(exact::erasure_critical_p(alpha, kInf), 6) << " |\n";
  }
  md << "\nSources: paper = `lyapunov::paper::theorem4_critical_p`, `theorem4_floor_bits`; exact = "
        "`lyapunov::scalar_exact::erasure_critical_p` (data-rate theorem, any coder and controller) and "
        "`scalar_exact::critical_p` (infinite capacity, this gain).\n\n";
  for (std::size_t i = 0; i < alphas.size(); ++i) {
    if (paper_beats_data_rate[i])
      md << "- abs(alpha) = " << number(alphas[i], 3) << ": the paper's Theorem 4 curve lies *above* the exact data-rate "
         << "limit for C from " << number(*paper_beats_data_rate[i], 4) << " to " << number(*paper_beats_data_rate_until[i], 4)
         << " bits (grid) — there its model claims more than any coder can do.\n";
    if (formula_positive_from[i] && *formula_positive_from[i] < paper::theorem4_floor_bits(alphas[i]))
      md << "- abs(alpha) = " << number(alphas[i], 3) << ": Theorem 4 part 2's formula is already positive from C = "
         << number(*formula_positive_from[i], 5) << " bits, below the part-3 floor "
         << number(paper::theorem4_floor_bits(alphas[i]), 5) << " (part 3 is evaluated at b l = alpha); the curve shows part 3 as stated.\n";
  }
  {
    const double gap = paper::theorem4_floor_bits(3.3) - std::log2(3.3);
    md << "- The paper's floor exceeds the exact one by (1/2) log2(pi e / 6) = " << number(gap, 6)
       << " bits for every alpha: the price of its uniform quantizer model.\n\n";
  }

  md << "## Markov losses (abs(alpha) = 3.3 for the exact curves)\n\n"
     << "| q | paper p/q bound, C = 6 (Thm 13) | exact p/q, paper model mode-coupled, C = 6 | exact p/q, data-rate limit, C = 6 | "
        "paper p/q, C = inf | exact p/q, C = inf |\n|---|---|---|---|---|---|\n";
  const double ratio6 = *paper::theorem13_ratio_bound(alpha0, kB, l0, 6.0);
  const double ratio_inf = *paper::theorem13_ratio_bound(alpha0, kB, l0, kInf);
  for (double q : {1.0, 0.95, 0.93, 0.9217, 0.915, 0.91, 0.9}) {
    const double a6 = kClosedLoop * kClosedLoop + paper::eta(6.0) * G0;
    md << "| " << number(q, 4) << " | " << number(ratio6, 6) << " | " << number(markov_boundary_p(alpha0, a6, q) / q, 6)
       << " | " << number(markov_boundary_p(alpha0, alpha0 * alpha0 * std::pow(2.0, -12.0), q) / q, 6) << " | "
       << number(ratio_inf, 6) << " | " << number(markov_boundary_p(alpha0, kClosedLoop * kClosedLoop, q) / q, 6) << " |\n";
  }
  const double q_cross = (alpha0 * alpha0 - 1.0) / (alpha0 * alpha0 - kClosedLoop * kClosedLoop);
  md << "\nSources: paper = `lyapunov::paper::theorem13_ratio_bound` (Theorem 13 part 2 with the proof's floor "
     << number(paper::theorem13_floor_bits(alpha0), 6) << " bits; as printed the theorem says "
     << number(paper::theorem13_floor_bits_as_printed(alpha0), 6) << "); exact = bisection on "
        "`lyapunov::markov_scalar_spectral_radius` (the Markov jump system's closed-form spectral radius) with the "
        "ON factor c^2 + eta G (the paper's model, mode-coupled; exact loop at C = inf) or alpha^2 2^(-2C) (data-rate "
        "limit of the Markov erasure channel).\n\n"
     << "- A data-rate entry equal to 1/q means every p <= 1 is admissible at that q (with C = 6 bits an ON step "
        "nearly resets the state for the best coder, so only the length of the OFF bursts matters).\n"
     << "- No p > 0 is stable for q <= 1 - 1/alpha^2 = " << number(1.0 - 1.0 / (alpha0 * alpha0), 6)
     << " at any capacity (exact; the OFF bursts alone diverge), while the paper's ratio admits p < "
     << number(ratio_inf, 4) << " q there.\n"
     << "- At C = inf the exact boundary meets the paper's line only at q = (alpha^2 - 1)/(alpha^2 - c^2) = "
     << number(q_cross, 6) << ", p = " << number(q_cross * ratio_inf, 6)
     << " (on p + q = 1, i.i.d. losses, where Lemma 15 is exact): above that q the paper is conservative, below it optimistic.\n";
  nb.markdown(md.str());
  std::cout << "paper_bounds: wrote " << nb.out().string() << "\n";
  return 0;
}
