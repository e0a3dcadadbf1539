// markov_region — the exact mean-square stability region of a loop with Markov losses in
// the (p, q) square, and the paper's line p/q = ratio drawn over it.
//
// Losses: a two-state chain over (ON, OFF) with T = [[1-p, p], [q, 1-q]], p = P(ON -> OFF),
// q = P(OFF -> ON). Modes F_ON = A - BL (closed loop), F_OFF = A (open loop).
//   exact  the Markov jump linear system is mean-square stable iff rho(A_markov) < 1 with
//          A_markov = (T^T (x) I) blockdiag(F_i (x) F_i) (Costa, Fragoso & Marques 2005,
//          Thm 3.9). lyapunov::markov_region evaluates rho on the grid p, q in {1/N, ..., 1}
//          (warm-started, certified Perron iterations) and traces the boundary rho = 1 as a
//          contour: bisection in p along every grid row and in q along every grid column
//          (to 1e-12), each point certified to |rho - 1| <= 1e-9, ordered along the curve.
//   paper  Theorems 13/16: p/q < (1 - ||A - BL||_2^2)/(||A||_2^2 - 1), one straight line through
//          the origin. It uses only the marginal pi_k of the chain and ignores the correlation of
//          gamma_k with x_k, so even for a scalar loop it is exact only on p + q = 1 (i.i.d.
//          losses) and elsewhere neither necessary nor sufficient; for vector plants its spectral
//          norms make it conservative on p + q = 1 too (there it is Theorem 7's bound).
//
// Plants: the paper's scalar example (alpha = 3.3, alpha - b l = 0.4) and the 3x3 two-input
// plant of examples/two-input-3x3-markov.json with its LQR gain (Q = I, R = I).
//
// What the reader should see: for the scalar loop the exact region is a thin wedge at the top
// (q > 1 - 1/alpha^2 = 0.908: OFF bursts must end fast), crossing the paper's line once on
// p + q = 1; below that crossing the paper calls unstable loops stable (e.g. (0.05, 0.9),
// rho = 1.166), above it stable loops unstable (e.g. (0.5, 1), rho = 0.974). The areas
// quantify how much of the square each verdict gets wrong.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <covop/core/spec.hpp>
#include <covop/design/gain.hpp>
#include <covop/lyapunov/markov.hpp>
#include <covop/lyapunov/region.hpp>
#include <covop/lyapunov/stability.hpp>

#include "notebook.hpp"

namespace {

namespace fs = std::filesystem;
namespace lyap = covop::lyapunov;
using covop::Matrix;
using notebook::number;

struct Marked {
  double p, q;
  std::string why;
};

struct PlantRegion {
  std::string tag, title;
  Matrix A, G;
  lyap::MarkovRegion region;
  double seconds = 0;
  std::vector<Marked> marks;
};

/// Exact rho at one (p, q): the Markov operator's spectral radius (dense svec eigensolve).
double exact_rho(const Matrix& A, const Matrix& G, double p, double q) {
  return lyap::spectral_radius(lyap::MarkovOperator(A, G, p, q)).value;
}

void write_and_plot(notebook::Notebook& nb, const PlantRegion& r) {
  const lyap::MarkovRegion& m = r.region;
  const int N = static_cast<int>(m.p_grid.size());
  // The image: one scan line per q (a blank line between them, gnuplot's grid format).
  std::vector<std::vector<double>> image;
  double lo = 0, hi = 0;
  for (int i = 0; i < N; ++i) {
    for (int j = 0; j < N; ++j) {
      const double v = std::log10(std::max(m.rho(i, j), 1e-300));
      lo = std::min(lo, v), hi = std::max(hi, v);
      image.push_back({m.p_grid[j], m.q_grid[i], m.rho(i, j), v,
                       m.rho(i, j) < 1 ? 1.0 : 0.0, lyap::paper_markov_stable(m.paper_ratio, m.p_grid[j], m.q_grid[i]) ? 1.0 : 0.0});
    }
    image.push_back({});
  }
  nb.csv("region_" + r.tag + ".csv", "p,q,rho_exact,log10_rho_exact,exact_stable,paper_stable", image);
  // Ordered along each curve; a blank line between curves (gnuplot then draws each as a
  // line of its own), a closed curve repeats its first point.
  std::vector<std::vector<double>> boundary;
  for (const lyap::BoundaryCurve& c : m.curves) {
    for (std::size_t k = 0; k < c.count; ++k) {
      const lyap::BoundaryPoint& b = m.boundary[c.first + k];
      boundary.push_back({b.p, b.q, b.rho});
    }
    if (c.closed) boundary.push_back({m.boundary[c.first].p, m.boundary[c.first].q, m.boundary[c.first].rho});
    boundary.push_back({});
  }
  nb.csv("boundary_" + r.tag + ".csv", "p_exact_boundary,q_exact_boundary,rho_at_point", boundary);
  std::vector<std::vector<double>> marks;
  for (const Marked& k : r.marks) marks.push_back({k.p, k.q});
  nb.csv("marked_" + r.tag + ".csv", "p,q", marks);

  const double range = std::max({-lo, hi, 0.1});
  std::ostringstream gp;
  gp << "set title '" << r.title << "'\nset xlabel 'p = P(ON -> OFF)'\nset ylabel 'q = P(OFF -> ON)'\n"
     << "set xrange [0:1]\nset yrange [0:1]\nset size ratio -1\nset datafile separator ','\n"
     // blue: stable (rho < 1), red: unstable, with a jump in colour at rho = 1
     << "set palette defined (-1 '#08306b', -0.001 '#c6dbef', 0.001 '#fcbba1', 1 '#67000d')\nset cbrange [" << -range << ":" << range << "]\n"
     << "set cblabel 'log10 rho (exact); rho < 1: mean-square stable'\nset key outside below center horizontal box\n"
     << "plot 'region_" << r.tag << ".csv' skip 1 using 1:2:4 with image notitle, "
     << "'boundary_" << r.tag << ".csv' skip 1 using 1:2 with lines lw 2 lc rgb '#000000' title 'exact boundary rho = 1 (traced in p and in q)'";
  if (m.paper_ratio && std::isfinite(*m.paper_ratio) && *m.paper_ratio > 0)
    gp << ", x / " << number(*m.paper_ratio, 15) << " with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper: p/q = "
       << number(*m.paper_ratio, 4) << " (Thm 13/16; stable to its left)'";
  gp << ", 1 - x with lines lw 1.5 dt 3 lc rgb '#000000' title 'p + q = 1 (i.i.d. losses)'";
  if (!r.marks.empty())
    gp << ", 'marked_" << r.tag << ".csv' skip 1 using 1:2 with points pt 6 ps 1.5 lw 2 lc rgb '#e7298a' title 'examples (see the report)'";
  gp << "\n";
  nb.figure("region_" + r.tag, gp.str(), "900,950");
}

void report(std::ostringstream& md, const PlantRegion& r) {
  const lyap::MarkovRegion& m = r.region;
  md << "## " << r.title << "\n\n"
     << "- grid N = " << m.p_grid.size() << " (p, q in {1/N, ..., 1}), " << m.boundary.size()
     << " boundary points on " << m.curves.size() << " curve(s), traced in p and in q (max abs(rho - 1): "
     << number(m.summary.relative_residual, 3) << "; " << m.boundary_dropped << " dropped as not certified), "
     << m.dense_fallbacks << " dense fallbacks, " << number(r.seconds, 3) << " s (`lyapunov::markov_region`).\n"
     << "- ||A||_2 = " << number(r.A.operatorNorm(), 6) << ", ||A - BL||_2 = " << number(r.G.operatorNorm(), 6)
     << "; paper's line (Theorems 13/16, `lyapunov::paper::markov_ratio_test`): "
     << (m.paper_ratio ? "p/q < " + number(*m.paper_ratio, 6) : std::string("does not apply (||A - BL||_2 >= 1): the paper certifies nothing"))
     << ".\n\n"
     << "| fraction of grid points | value |\n|---|---|\n"
     << "| stable by both (exact and paper) | " << number(m.areas.both_stable, 4) << " |\n"
     << "| unstable by both | " << number(m.areas.both_unstable, 4) << " |\n"
     << "| paper stable, exact unstable (paper wrong, optimistic) | " << number(m.areas.paper_stable_exact_unstable, 4) << " |\n"
     << "| paper unstable, exact stable (paper wrong, conservative) | " << number(m.areas.paper_unstable_exact_stable, 4) << " |\n\n";
  if (!r.marks.empty()) {
    md << "| (p, q) | exact rho | exact verdict | paper verdict | note |\n|---|---|---|---|---|\n";
    for (const Marked& k : r.marks) {
      const double rho = exact_rho(r.A, r.G, k.p, k.q);
      md << "| (" << number(k.p) << ", " << number(k.q) << ") | " << number(rho, 6) << " | "
         << (rho < 1 ? "stable" : "unstable") << " | "
         << (lyap::paper_markov_stable(m.paper_ratio, k.p, k.q) ? "stable" : "unstable") << " | " << k.why << " |\n";
    }
    md << "\n(exact rho: `lyapunov::spectral_radius` of `lyapunov::MarkovOperator`.)\n\n";
  }
  // On p + q = 1 the chain is i.i.d. (Bernoulli with P(OFF) = p): the exact boundary there is
  // the Bernoulli p*, the paper's line gives p = ratio / (1 + ratio) (= Theorem 7's bound).
  const lyap::CriticalProbability iid = lyap::critical_loss_probability(r.A, r.G);
  md << "- On p + q = 1 (i.i.d. losses): exact p* = " << number(iid.critical_p, 6)
     << " (`lyapunov::critical_loss_probability`), paper line at p = "
     << (m.paper_ratio ? number(*m.paper_ratio / (1 + *m.paper_ratio), 6) : std::string("none")) << ".\n\n";
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("markov_region", argc, argv);
  lyap::MarkovRegionOptions options;
  options.grid = nb.small() ? 40 : 200;
  options.threads = nb.small() ? 1 : std::max(1u, std::thread::hardware_concurrency());

  std::vector<PlantRegion> plants;
  {
    const covop::SpecFile f = covop::load_spec_file((notebook::examples_folder() / "paper-markov-scalar.json").string());
    const Matrix L = covop::design::resolve_gain(f.spec.plant, f.spec.gain).L;
    PlantRegion r{"scalar", "Paper scalar loop (alpha = 3.3, alpha - b l = 0.4), Markov losses", f.spec.plant.A,
                  f.spec.plant.A - f.spec.plant.B * L, {}, 0, {}};
    r.marks = {{0.05, 0.95, "the paper's stable example (p + q = 1)"},
               {0.25, 0.95, "the paper's unstable example"},
               {0.05, 0.9, "`paper-markov-scalar-bursty.json`: paper says stable"},
               {0.5, 1.0, "paper says unstable"}};
    plants.push_back(r);
  }
  {
    const covop::SpecFile f = covop::load_spec_file((notebook::examples_folder() / "two-input-3x3-markov.json").string());
    const Matrix L = covop::design::resolve_gain(f.spec.plant, f.spec.gain).L;  // LQR, Q = I, R = I
    const covop::LossSpec& loss = *f.spec.loss;
    PlantRegion r{"3x3", "two-input-3x3-markov.json (LQR gain), Markov losses", f.spec.plant.A,
                  f.spec.plant.A - f.spec.plant.B * L, {}, 0, {}};
    r.marks = {{loss.p, loss.q, "the spec's losses"}};
    plants.push_back(r);
  }

  std::ostringstream md;
  md << "# markov_region — exact vs paper stability region in the (p, q) square\n\n"
     << "Exact: rho of the Markov jump system's second-moment operator (Costa, Fragoso & Marques 2005, Thm 3.9) on the grid, "
        "the boundary rho = 1 traced as a contour, in p along every grid row and in q along every grid column (`markov_region`). Paper: Theorems 13/16, p/q < (1 - ||A - BL||_2^2)/(||A||_2^2 - 1). "
        "Infinite capacity. Files per plant TAG in {scalar, 3x3}: `region_TAG.csv` (p, q, rho, log10 rho, verdicts), "
        "`boundary_TAG.csv` (p, q, rho along each curve), `marked_TAG.csv`, `region_TAG.{png,svg}`.\n\n";
  for (PlantRegion& r : plants) {
    const auto t0 = std::chrono::steady_clock::now();
    r.region = lyap::markov_region(r.A, r.G, options);
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    write_and_plot(nb, r);
    report(md, r);
  }

  // The scalar boundary has a closed form (docs/theory.md §2.2): with c = alpha - b l, stable iff
  // (1-p) c^2 < 1, (1-q) alpha^2 < 1 and (1 - (1-p) c^2)(1 - (1-q) alpha^2) > p q c^2 alpha^2,
  // i.e. p < (1 - c^2)(1 - (1-q) alpha^2) / (c^2 (alpha^2 - 1)) for q > 1 - 1/alpha^2.
  // An independent check of the traced boundary.
  {
    const PlantRegion& s = plants.front();
    const double alpha = s.A(0, 0), c = s.G(0, 0);
    double worst = 0;
    int checked = 0;
    for (const lyap::BoundaryPoint& b : s.region.boundary) {
      if (b.p <= 0) continue;
      const double closed_form = (1 - c * c) * (1 - (1 - b.q) * alpha * alpha) / (c * c * (alpha * alpha - 1));
      if (closed_form >= 1) continue;  // the whole row is stable; the trace reports no crossing there
      worst = std::max(worst, std::abs(b.p - closed_form));
      ++checked;
    }
    md << "Check (scalar): the traced boundary agrees with the closed form p = (1 - c^2)(1 - (1-q) alpha^2)/(c^2 (alpha^2 - 1)) "
       << "to " << number(worst, 3) << " in p over " << checked << " points. No q <= 1 - 1/alpha^2 = "
       << number(1 - 1 / (alpha * alpha), 6) << " is stable for any p > 0; the exact boundary meets the paper's line only at q = "
       << number((alpha * alpha - 1) / (alpha * alpha - c * c), 6) << " (on p + q = 1).\n";
  }
  // A closer look at the scalar loop's thin stable wedge: rho from the closed form
  // (lyapunov::markov_scalar_spectral_radius) on a fine grid over p in [0, 0.6], q in [0.85, 1],
  // with the same boundary points, the paper's line and the examples.
  {
    const PlantRegion& s = plants.front();
    const double alpha = s.A(0, 0), c = s.G(0, 0);
    const int Z = nb.small() ? 60 : 300;
    std::vector<std::vector<double>> zoom;
    for (int i = 0; i <= Z; ++i) {
      const double q = 0.85 + 0.15 * i / Z;
      for (int j = 0; j <= Z; ++j) {
        const double p = 0.6 * j / Z;
        zoom.push_back({p, q, std::log10(lyap::markov_scalar_spectral_radius(alpha, c, p, q))});
      }
      zoom.push_back({});
    }
    nb.csv("region_scalar_zoom.csv", "p,q,log10_rho_exact", zoom);
    const double ratio = *s.region.paper_ratio;
    std::ostringstream gp;
    gp << "set title 'Paper scalar loop, Markov losses: the stable wedge (exact) and the paper line'\n"
       << "set xlabel 'p = P(ON -> OFF)'\nset ylabel 'q = P(OFF -> ON)'\nset xrange [0:0.6]\nset yrange [0.85:1]\n"
       << "set datafile separator ','\nset palette defined (-1 '#08306b', -0.001 '#c6dbef', 0.001 '#fcbba1', 1 '#67000d')\n"
       << "set cbrange [-0.8:0.8]\nset cblabel 'log10 rho (exact, closed form)'\nset key outside below center horizontal box\n"
       << "set label 1 'exact stable' at 0.16,0.985 front tc rgb '#08306b'\n"
       << "set label 2 'no p > 0 stable below q = 1 - 1/alpha^2 = " << number(1 - 1 / (alpha * alpha), 4)
       << "' at 0.2,0.897 front tc rgb '#ffffff'\n"
       << "plot 'region_scalar_zoom.csv' skip 1 using 1:2:3 with image notitle, "
       << "'boundary_scalar.csv' skip 1 using 1:2 with lines lw 2 lc rgb '#000000' title 'exact boundary rho = 1 (traced in p and in q)', "
       << "x / " << number(ratio, 15) << " with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper: p/q = " << number(ratio, 4)
       << " (stable to its left)', 1 - x with lines lw 1 dt 3 lc rgb '#000000' title 'p + q = 1 (i.i.d. losses)', "
       << "'marked_scalar.csv' skip 1 using 1:2 with points pt 6 ps 2 lw 2 lc rgb '#e7298a' title 'examples (see the table)'\n";
    nb.figure("region_scalar_zoom", gp.str(), "1000,750");
  }
  nb.markdown(md.str());
  std::cout << "markov_region: wrote " << nb.out().string() << "\n";
  return 0;
}
