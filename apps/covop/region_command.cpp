// `covop region SPEC [--model bernoulli|markov] [--grid N] [--capacity C] [--threads T]
//                    [--out DIR] [--title TEXT] [--quiet] [--json]`: admissible loss
// regions, exact and paper.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <atomic>
#include <sstream>
#include <thread>
#include <utility>
#include <vector>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/loop.hpp"
#include "covop/design/lqg.hpp"
#include "covop/lyapunov/jump.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/region.hpp"
#include "covop/lyapunov/stability.hpp"
#include "plot.hpp"
#include "progress.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

struct RegionOptions {
  std::string spec;
  std::optional<std::string> model;
  int grid = 100;
  std::optional<double> capacity;
  int threads = 1;
  std::string out = "out";
  std::optional<std::string> title;
  bool quiet = false;
  std::optional<std::string> x, y;  ///< network specs: the parameter paths on the axes
};

std::string csv_number(double v) { return format_number(v, 15); }

json intervals_to_json(const std::vector<lyapunov::LossInterval>& intervals) {
  json out = json::array();
  for (const auto& i : intervals)
    out.push_back({{"lower", i.lower}, {"upper", i.upper}, {"lower_closed", i.lower_closed},
                   {"upper_closed", i.upper_closed}});
  return out;
}

std::string plot_note(const plot::Rendered& r) { return r.rendered ? "" : r.message + "\n"; }

/// Where to print a region's name on the figure: the grid point of the class (stable when
/// `stable`) farthest from every point of the other class, on a subsampled grid (at most
/// 40 x 40, so the search stays cheap for large grids). nullopt when the class is empty.
std::optional<std::pair<double, double>> label_position(const lyapunov::MarkovRegion& region, bool stable) {
  const int N = static_cast<int>(region.p_grid.size());
  const int step = std::max(1, N / 40);
  std::vector<std::pair<int, int>> mine, other;
  for (int i = 0; i < N; i += step)
    for (int j = 0; j < N; j += step) ((region.rho(i, j) < 1.0) == stable ? mine : other).push_back({i, j});
  if (mine.empty()) return std::nullopt;
  std::pair<int, int> best = mine.front();
  double best_distance = -1;
  for (const auto& [i, j] : mine) {
    // Distance to the other class and to the square's edges (a label needs room).
    double d = std::min({region.p_grid[j], 1.0 - region.p_grid[j] + 1.0 / N, region.q_grid[i],
                         1.0 - region.q_grid[i] + 1.0 / N});
    for (const auto& [k, l] : other)
      d = std::min(d, std::hypot(region.p_grid[j] - region.p_grid[l], region.q_grid[i] - region.q_grid[k]));
    if (d > best_distance) best_distance = d, best = {i, j};
  }
  return std::make_pair(region.p_grid[best.second], region.q_grid[best.first]);
}

/// The spec's loss as a point of the (p, q) square: Markov (p, q), or Bernoulli p as the
/// i.i.d. chain (p, 1 - p); with the label it gets on the figure.
std::optional<std::pair<std::pair<double, double>, std::string>> operating_point(const Spec& spec) {
  if (!spec.loss) return std::nullopt;
  const LossSpec& loss = *spec.loss;
  if (loss.model == LossModel::kMarkov)
    return std::make_pair(std::make_pair(loss.p, loss.q),
                          "spec: (p, q) = (" + format_number(loss.p, 4) + ", " + format_number(loss.q, 4) + ")");
  const double p = loss.p;
  return std::make_pair(std::make_pair(p, 1.0 - p),
                        "spec: Bernoulli p = " + format_number(p, 4) + " (the chain with q = 1 - p)");
}

void run_markov(const RegionOptions& o, const SpecFile& file, const Matrix& G, const fs::path& dir,
                const GlobalOptions& global) {
  const Spec& spec = file.spec;
  lyapunov::MarkovRegionOptions options;
  options.grid = o.grid;
  options.threads = o.threads;
  const lyapunov::MarkovRegion region = [&] {
    ProgressBar bar(o.quiet || global.json);  // erased when the grid is done, before any output
    options.progress = [&bar](double fraction) { bar.update(fraction); };
    lyapunov::MarkovRegion r = lyapunov::markov_region(spec.plant.A, G, options);
    options.progress = nullptr;
    return r;
  }();
  const int N = o.grid;
  const double closed_loop_norm = spectral_norm(G);

  std::ostringstream csv, boundary_csv, image;
  csv << "p,q,rho,exact_stable,paper_stable\n";
  for (int i = 0; i < N; ++i) {
    for (int j = 0; j < N; ++j) {
      const double p = region.p_grid[j], q = region.q_grid[i], rho = region.rho(i, j);
      const std::optional<bool> paper = lyapunov::paper_markov_verdict(region.paper_ratio, p, q);
      csv << csv_number(p) << "," << csv_number(q) << "," << csv_number(rho) << "," << (rho < 1.0 ? 1 : 0) << ","
          << (paper ? (*paper ? "1" : "0") : "") << "\n";
      image << csv_number(p) << "," << csv_number(q) << "," << csv_number(std::log10(std::max(rho, 1e-300))) << "\n";
    }
    image << "\n";
  }
  boundary_csv << "p,q,rho,curve,traced\n";
  json boundary = json::array(), curves = json::array();
  for (const auto& b : region.boundary) {
    boundary_csv << csv_number(b.p) << "," << csv_number(b.q) << "," << csv_number(b.rho) << "," << b.curve << ","
                 << lyapunov::to_string(b.traced) << "\n";
    boundary.push_back({{"p", b.p}, {"q", b.q}, {"rho", b.rho}, {"curve", b.curve},
                        {"traced", lyapunov::to_string(b.traced)}});
  }
  for (const auto& c : region.curves) curves.push_back({{"points", c.count}, {"closed", c.closed}});
  json rho_rows = json::array();
  for (int i = 0; i < N; ++i) {
    json row = json::array();
    for (int j = 0; j < N; ++j) row.push_back(finite_number(region.rho(i, j), "rho"));
    rho_rows.push_back(row);
  }
  json doc = provenance(file, "region");
  doc["model"] = "markov";
  doc["grid"] = {{"p", region.p_grid}, {"q", region.q_grid}};
  doc["rho"] = rho_rows;
  doc["boundary"] = boundary;
  doc["boundary_curves"] = curves;
  doc["boundary_dropped"] = region.boundary_dropped;
  doc["paper_line"] = region.paper_ratio
                          ? json{{"ratio", std::isinf(*region.paper_ratio) ? json("inf") : json(*region.paper_ratio)}}
                          : json(nullptr);
  doc["closed_loop_spectral_norm"] = closed_loop_norm;
  doc["areas"] = {{"both_stable", region.areas.both_stable},
                  {"both_unstable", region.areas.both_unstable},
                  {"paper_stable_exact_unstable", region.areas.paper_stable_exact_unstable},
                  {"paper_unstable_exact_stable", region.areas.paper_unstable_exact_stable},
                  {"paper_no_verdict", region.areas.paper_no_verdict},
                  {"exact_stable", region.areas.exact_stable}};
  doc["boundary_max_abs_rho_minus_one"] = region.summary.relative_residual;
  doc["dense_fallbacks"] = region.dense_fallbacks;
  doc["seconds"] = region.summary.seconds;
  doc["provenance"] = {{"rho", "exact: Markov-jump second-moment operator"},
                       {"boundary", "exact: contour rho = 1, bisection in p along rows and in q along columns, "
                                    "each point certified by the dense eigensolve (|rho - 1| <= 1e-9) or dropped"},
                       {"paper_line", "paper: Theorems 13/16, p/q < (1-||A-BL||^2)/(||A||^2-1)"}};

  // The figure: the exact region shaded (blue stable, red unstable, with a jump at rho = 1),
  // the boundary as lines, the paper's line or why it is absent, the spec's loss.
  double extreme = 0.1;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) extreme = std::max(extreme, std::abs(std::log10(std::max(region.rho(i, j), 1e-300))));
  extreme = std::min(extreme, 3.0);
  std::ostringstream gp;
  const std::string title = o.title ? *o.title : spec.name + ": mean-square stability under Markov losses";
  gp << "set title " << plot::quoted(title) << " noenhanced\n"
     << "set xlabel 'p = P(ON → OFF)'\nset ylabel 'q = P(OFF → ON)'\n"
     << "set cblabel 'log_{10} ρ  (exact; below 0: mean-square stable)'\n"
     << "set xrange [0:1]\nset yrange [0:1]\nset size ratio -1\n"
     << "set cbrange [" << -extreme << ":" << extreme << "]\n"
     << "set palette defined (-1 '#08306b', -0.001 '#c6dbef', 0.001 '#fcbba1', 1 '#67000d')\n"
     << "set key outside below center vertical box opaque maxrows 3 height 0.5\nset bmargin 9\n"
     << "set style textbox opaque noborder\n"
     << "set datafile separator ','\n";
  // Labels start at their point near the left edge and end there near the right one, so
  // that they stay inside the square.
  const auto align = [](double p) { return p < 0.3 ? " left" : (p > 0.7 ? " right" : " center"); };
  if (const auto at = label_position(region, true))
    gp << "set label 1 'mean-square stable (ρ < 1)' at " << format_number(at->first, 6) << ","
       << format_number(at->second, 6) << align(at->first) << " front boxed tc rgb '#08306b'\n";
  if (const auto at = label_position(region, false))
    gp << "set label 2 'unstable (ρ ≥ 1)' at " << format_number(at->first, 6) << "," << format_number(at->second, 6)
       << align(at->first) << " front boxed tc rgb '#67000d'\n";
  // Curves as gnuplot data blocks: one block per curve, loops closed by repeating the first point.
  gp << "$boundary << EOD\n";
  for (const auto& c : region.curves) {
    for (std::size_t k = 0; k < c.count; ++k) {
      const auto& b = region.boundary[c.first + k];
      gp << csv_number(b.p) << "," << csv_number(b.q) << "\n";
    }
    if (c.closed) gp << csv_number(region.boundary[c.first].p) << "," << csv_number(region.boundary[c.first].q) << "\n";
    gp << "\n";
  }
  gp << "EOD\n";
  std::string plots = "plot 'region_image.csv' using 1:2:3 with image notitle";
  if (!region.boundary.empty())
    plots += ", $boundary using 1:2 with lines lw 2.5 lc rgb 'black' title 'exact boundary ρ = 1'";
  else
    plots += ", NaN with lines lw 2.5 lc rgb 'black' title 'exact boundary: none in the square'";
  if (region.boundary_dropped > 0)
    plots += ", NaN with lines lc rgb 'white' title '" + std::to_string(region.boundary_dropped) +
             " boundary points dropped (ρ not certified within 1e-9)'";
  if (region.paper_ratio && std::isfinite(*region.paper_ratio) && *region.paper_ratio > 0)
    plots += ", x / " + format_number(*region.paper_ratio, 15) +
             " with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper (Thm 13/16): p/q = " +
             format_number(*region.paper_ratio, 4) + ", stable to its left'";
  else if (region.paper_ratio)
    plots += ", NaN with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper (Thm 13/16): every (p, q) stable (||A||_2 ≤ 1)'";
  else
    plots += ", NaN with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper line absent: ||A - BL||_2 = " +
             format_number(closed_loop_norm, 4) + " ≥ 1, Thm 13/16 give no verdict'";
  if (const auto op = operating_point(spec)) {
    gp << "$spec << EOD\n" << csv_number(op->first.first) << "," << csv_number(op->first.second) << "\nEOD\n";
    plots += ", $spec using 1:2 with points pt 9 ps 2.5 lc rgb '#e7298a' title " + plot::quoted(op->second);
  }
  gp << plots << "\n";

  write_output((dir / "region.csv").string(), csv.str());
  write_output((dir / "boundary.csv").string(), boundary_csv.str());
  write_output((dir / "region_image.csv").string(), image.str());
  write_output((dir / "region.json").string(), doc.dump(1) + "\n");
  const plot::Rendered rendered = plot::render(dir, {"region", gp.str()});

  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
  } else {
    std::ostringstream text;
    text << "covop region (markov): " << spec.name << ", " << N << " x " << N << " grid in "
         << format_number(region.summary.seconds, 3) << " s (" << region.dense_fallbacks
         << " dense fallbacks)\n"
         << "  exact boundary: " << region.boundary.size() << " points on " << region.curves.size()
         << " curves (traced in p and in q), max |rho - 1| = " << format_number(region.summary.relative_residual, 3)
         << "\n"
         << "  boundary points dropped (not certified to |rho - 1| <= 1e-9): " << region.boundary_dropped << "\n"
         << "  paper line p/q = "
         << (region.paper_ratio ? format_number(*region.paper_ratio)
                                : "none (||A-BL||_2 = " + format_number(closed_loop_norm, 6) + " >= 1: no verdict)")
         << "\n"
         << "  fractions of the grid: exact stable " << format_number(region.areas.exact_stable, 4)
         << "; paper vs exact: both stable " << format_number(region.areas.both_stable, 4)
         << ", both unstable " << format_number(region.areas.both_unstable, 4)
         << ", paper-stable-but-unstable " << format_number(region.areas.paper_stable_exact_unstable, 4)
         << ", paper-unstable-but-stable " << format_number(region.areas.paper_unstable_exact_stable, 4)
         << ", no paper verdict " << format_number(region.areas.paper_no_verdict, 4) << "\n"
         << "  files: " << (dir / "region.{csv,json,png,svg,pdf}").string() << ", " << (dir / "boundary.csv").string()
         << "\n"
         << plot_note(rendered);
    write_output(std::nullopt, text.str());
  }
}

void run_bernoulli(const RegionOptions& o, const SpecFile& file, const Matrix& L, const Matrix& G,
                   const fs::path& dir, const GlobalOptions& global) {
  const Spec& spec = file.spec;
  const Plant& plant = spec.plant;
  const int N = o.grid;
  const lyapunov::CriticalProbability crit = lyapunov::critical_loss_probability(plant.A, G);
  const lyapunov::paper::Theorem7 t7 = lyapunov::paper::theorem7(plant.A, G);
  const double capacity = o.capacity ? *o.capacity : spec.channel.capacity_bits;
  std::optional<double> paper_capacity_p, data_rate_p;
  if (plant.scalar() && std::isfinite(capacity)) {
    paper_capacity_p = lyapunov::paper::theorem4_critical_p(plant.A(0, 0), plant.B(0, 0), L(0, 0), capacity);
    data_rate_p = lyapunov::scalar_exact::erasure_critical_p(plant.A(0, 0), capacity);
  }
  auto bar = std::make_unique<ProgressBar>(o.quiet || global.json);
  std::ostringstream csv;
  csv << "p,rho,exact_stable,paper_stable\n";
  json ps = json::array(), rhos = json::array();
  double rho_min_positive = std::numeric_limits<double>::infinity(), rho_max = 0;
  for (int k = 0; k <= N; ++k) {
    const double p = double(k) / N;
    const lyapunov::SpectralRadius r = lyapunov::spectral_radius(lyapunov::BernoulliOperator(plant.A, G, p));
    if (!r.summary.converged()) throw std::runtime_error("spectral radius failed at p = " + format_number(p));
    const bool paper = t7.applies && p < *t7.bound;
    csv << csv_number(p) << "," << csv_number(r.value) << "," << (r.value < 1.0 ? 1 : 0) << ","
        << (t7.applies ? (paper ? "1" : "0") : "") << "\n";
    ps.push_back(p);
    rhos.push_back(finite_number(r.value, "rho"));
    if (r.value > 0) rho_min_positive = std::min(rho_min_positive, r.value);
    rho_max = std::max(rho_max, r.value);
    bar->update(double(k + 1) / (N + 1));
  }
  bar.reset();  // erased before any output
  json doc = provenance(file, "region");
  doc["model"] = "bernoulli";
  doc["grid"] = {{"p", ps}};
  doc["rho"] = rhos;
  doc["exact"] = {{"critical_p", crit.critical_p}, {"admissible", intervals_to_json(crit.admissible)}};
  doc["paper"] = {{"theorem7_applies", t7.applies},
                  {"theorem7_bound", t7.bound ? json(*t7.bound) : json(nullptr)}};
  doc["capacity"] = {{"bits", std::isfinite(capacity) ? json(capacity) : json(nullptr)},
                     {"paper_theorem4_critical_p", number_or_null(paper_capacity_p, "theorem4")},
                     {"data_rate_critical_p", number_or_null(data_rate_p, "data rate")}};

  // The y-range fitted to the data (and to the reference line rho = 1): logarithmic when
  // rho spans more than a decade, linear otherwise; a zero rho (a deadbeat loop at p = 0)
  // is below any logarithmic range and sits on its floor.
  const double top = std::max(rho_max, 1.0), bottom = std::min(std::isfinite(rho_min_positive) ? rho_min_positive : 1.0, 1.0);
  const bool logarithmic = top / bottom > 10.0;
  std::ostringstream gp;
  const std::string title = o.title ? *o.title : spec.name + ": spectral radius of the covariance operator (Bernoulli)";
  gp << "set title " << plot::quoted(title) << " noenhanced\n"
     << "set xlabel 'loss probability p'\nset ylabel 'ρ(T_p)  (exact)'\n"
     << "set xrange [0:1]\nset grid\nset key top left box opaque\n"
     << "set style textbox opaque noborder\n"
     << "set datafile separator ','\n";
  if (logarithmic)
    gp << "set logscale y\nset yrange [" << format_number(bottom / 1.5, 6) << ":" << format_number(top * 1.5, 6) << "]\n";
  else
    gp << "set yrange [" << format_number(std::max(0.0, bottom - 0.05 * (top - bottom)), 6) << ":"
       << format_number(top + 0.05 * (top - bottom), 6) << "]\n";
  // Shading: the exact admissible intervals (rho < 1) light blue, the rest light red.
  gp << "set object 1 rect from graph 0, graph 0 to graph 1, graph 1 behind fc rgb '#fde0dd' fs solid 0.6 noborder\n";
  int object = 2;
  for (const auto& i : crit.admissible) {
    gp << "set object " << object++ << " rect from " << format_number(i.lower, 15) << ", graph 0 to "
       << format_number(i.upper, 15) << ", graph 1 behind fc rgb '#deebf7' fs solid 1 noborder\n";
    gp << "set label 'stable (ρ < 1)' at " << format_number(0.5 * (i.lower + i.upper), 15)
       << ", graph 0.06 center front boxed tc rgb '#08306b'\n";
  }
  {
    // The widest unstable interval gets the "unstable" label.
    double from = 0, widest = -1, at = 0;
    for (const auto& i : crit.admissible) {
      if (i.lower - from > widest) widest = i.lower - from, at = 0.5 * (from + i.lower);
      from = i.upper;
    }
    if (1.0 - from > widest) widest = 1.0 - from, at = 0.5 * (from + 1.0);
    if (widest > 0)
      gp << "set label 'unstable (ρ ≥ 1)' at " << format_number(at, 15) << ", graph 0.06 center front boxed tc rgb '#67000d'\n";
  }
  gp << "set arrow from graph 0, first 1 to graph 1, first 1 nohead dt 3 lw 1.5 lc rgb 'gray30' front\n";
  std::string plots = "plot 'region.csv' using 1:2 skip 1 with lines lw 2 lc rgb '#2166ac' title 'exact ρ(T_p)'";
  auto vline = [&](double p, const std::string& color, const std::string& title) {
    gp << "set arrow from " << format_number(p, 15) << ", graph 0 to " << format_number(p, 15)
       << ", graph 1 nohead lw 2 dt 2 lc rgb '" << color << "' front\n";
    gp << "set label " << plot::quoted(title) << " at " << format_number(p, 15) << ", graph 0.95 left offset 0.5,0 front tc rgb '" << color << "'\n";
  };
  vline(crit.critical_p, "#2166ac", "exact p*");
  if (t7.applies) vline(*t7.bound, "#1b7837", "paper (Thm 7)");
  else plots += ", NaN with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper (Thm 7) absent: ||A - BL||_2 ≥ 1, no verdict'";
  if (paper_capacity_p) vline(*paper_capacity_p, "#b2182b", "paper Thm 4 at C");
  if (data_rate_p) vline(*data_rate_p, "#762a83", "data-rate at C");
  if (spec.loss && spec.loss->model == LossModel::kBernoulli) {
    const double p = spec.loss->p;
    const double rho = lyapunov::spectral_radius(lyapunov::BernoulliOperator(plant.A, G, p)).value;
    gp << "$spec << EOD\n" << csv_number(p) << "," << csv_number(std::max(rho, logarithmic ? bottom : 0.0)) << "\nEOD\n";
    plots += ", $spec using 1:2 with points pt 9 ps 2.5 lc rgb '#e7298a' title 'spec: p = " + format_number(p, 4) + "'";
  }
  gp << plots << "\n";
  write_output((dir / "region.csv").string(), csv.str());
  write_output((dir / "region.json").string(), doc.dump(1) + "\n");
  const plot::Rendered rendered = plot::render(dir, {"region", gp.str()});

  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
  } else {
    std::ostringstream text;
    text << "covop region (bernoulli): " << spec.name << "\n"
         << "  exact admissible p: ";
    for (const auto& i : crit.admissible)
      text << (i.lower_closed ? "[" : "(") << format_number(i.lower) << ", " << format_number(i.upper)
           << (i.upper_closed ? "]" : ")") << " ";
    text << "\n  paper (Theorem 7): "
         << (t7.applies ? "[0, " + format_number(*t7.bound) + ")" : std::string("no verdict (||A-BL||_2 >= 1)")) << "\n";
    if (paper_capacity_p)
      text << "  at C = " << format_number(capacity) << " bits: paper (Theorem 4) p < " << format_number(*paper_capacity_p)
           << ", data-rate theorem (exact, any coder) p < " << format_number(*data_rate_p) << "\n";
    text << "  files: " << (dir / "region.{csv,json,png,svg,pdf}").string() << "\n" << plot_note(rendered);
    write_output(std::nullopt, text.str());
  }
}

/// A spec with a network section: rho of its jump system on the (N + 1) x (N + 1) grid of two
/// loss parameters x, y in {0, 1/N, ..., 1} (exact; the paper has no region for this loop).
/// Rows of the grid are split over threads; every point is computed alone, so the result
/// does not depend on the thread count.
void run_network(const RegionOptions& o, const SpecFile& file, const design::Loop& loop, const fs::path& dir,
                 const GlobalOptions& global) {
  const Spec& spec = file.spec;
  const NetworkSpec& network = loop.network;
  const std::vector<std::string> paths = network.parameter_paths();
  std::string allowed;
  for (const std::string& path : paths) allowed += (allowed.empty() ? "" : ", ") + path;
  const auto check = [&](const std::optional<std::string>& given, const char* flag) {
    if (given && std::find(paths.begin(), paths.end(), *given) == paths.end())
      throw InputError(flag, "unknown parameter path '" + *given + "' (allowed: " +
                                 (allowed.empty() ? std::string("none") : allowed) + ")");
  };
  check(o.x, "--x");
  check(o.y, "--y");
  // Defaults: the first two paths of the spec (sensor before actuator), skipping the other axis.
  std::vector<std::string> rest;
  for (const std::string& path : paths)
    if (path != o.x.value_or("") && path != o.y.value_or("")) rest.push_back(path);
  std::size_t next = 0;
  const std::string x = o.x ? *o.x : next < rest.size() ? rest[next++] : "";
  const std::string y = o.y ? *o.y : next < rest.size() ? rest[next++] : "";
  if (x.empty() || y.empty())
    throw InputError(o.x ? "--y" : "--x", "a network region needs two loss parameters; this spec has " +
                                              std::to_string(paths.size()) + (allowed.empty() ? "" : " (" + allowed + ")"));
  if (x == y) throw InputError("--y", "must differ from --x (" + x + ")");
  const int N = o.grid;
  const int points = (N + 1) * (N + 1);
  std::vector<double> rho(static_cast<std::size_t>(points), 0.0);
  std::vector<std::string> failures(static_cast<std::size_t>(N + 1));
  auto bar = std::make_unique<ProgressBar>(o.quiet || global.json);
  std::atomic<int> next_row{0}, done{0};
  // Rows are taken in turn by every thread; only the calling thread (report) draws the bar.
  const auto work = [&](bool report) {
    for (int i = next_row++; i <= N; i = next_row++) {
      for (int j = 0; j <= N && failures[i].empty(); ++j) {
        try {
          const NetworkSpec at = network.with(x, double(i) / N).with(y, double(j) / N);
          const JumpSystem system = loop.jump_system(at);
          const lyapunov::SpectralRadius r = lyapunov::jump_spectral_radius(system);
          if (!r.summary.converged() || !std::isfinite(r.value))
            failures[i] = "spectral radius failed at " + x + " = " + format_number(double(i) / N) + ", " + y + " = " +
                          format_number(double(j) / N) + ": " + r.summary.brief();
          rho[static_cast<std::size_t>(i) * (N + 1) + j] = r.value;
        } catch (const InputError& e) {
          // A chain the parameters make invalid (a Markov p = q = 0 without pi0 has no
          // stationary start): the point has no loop to analyse.
          failures[i] = e.what();
        }
      }
      ++done;
      if (report) bar->update(double(done) / (N + 1));
    }
  };
  {
    std::vector<std::thread> pool;
    for (int t = 1; t < std::min(o.threads, N + 1); ++t) pool.emplace_back(work, false);
    work(true);
    for (std::thread& worker : pool) worker.join();
    bar->update(1.0);
  }
  bar.reset();
  for (const std::string& failure : failures)
    if (!failure.empty()) throw std::runtime_error("network region: " + failure);

  std::ostringstream csv;
  csv << "x,y,rho,exact_stable\n";
  json xs = json::array(), ys = json::array(), rows = json::array();
  int stable = 0;
  for (int i = 0; i <= N; ++i) {
    xs.push_back(double(i) / N);
    ys.push_back(double(i) / N);
    json row = json::array();
    for (int j = 0; j <= N; ++j) {
      const double r = rho[static_cast<std::size_t>(i) * (N + 1) + j];
      csv << csv_number(double(i) / N) << "," << csv_number(double(j) / N) << "," << csv_number(r) << ","
          << (r < 1.0 ? 1 : 0) << "\n";
      row.push_back(finite_number(r, "rho"));
      stable += r < 1.0;
    }
    rows.push_back(row);
  }
  json doc = provenance(file, "region");
  doc["model"] = "network";
  doc["x"] = x;
  doc["y"] = y;
  doc["operating_point"] = {{"x", network.value(x)}, {"y", network.value(y)}};
  doc["grid"] = {{"x", xs}, {"y", ys}};
  doc["rho"] = rows;
  doc["rho_layout"] = "rho[i][j] at x = grid.x[i], y = grid.y[j]";
  doc["exact"] = {{"stable_fraction", double(stable) / points},
                  {"method", "rho of the jump system's mode-coupled operator at every grid point"}};
  doc["paper"] = {{"applies", false}, {"note", "n/a: the paper covers only the sensor link with zero input"}};
  write_output((dir / "region.csv").string(), csv.str());

  std::ostringstream gp;
  gp << "set datafile separator ','\nset xlabel " << plot::quoted(x) << " noenhanced\nset ylabel " << plot::quoted(y)
     << " noenhanced\nset xrange [0:1]\nset yrange [0:1]\nset size ratio -1\nset title "
     << plot::quoted(o.title ? *o.title : (spec.name.empty() ? std::string("network") : spec.name) +
                                               ": exact mean-square stable region (rho < 1)")
     << " noenhanced\nset palette defined (0 '#9fd89f', 1 '#f4b0b0')\nset cbrange [0:1]\nunset colorbox\n"
     << "set label 'green: stable (rho < 1), red: unstable' at graph 0.5, graph 0.95 center front\n"
     << "set label 2 'the spec' at " << csv_number(network.value(x)) << "," << csv_number(network.value(y))
     << " point pt 7 ps 1.5 lc rgb 'black' offset 1,1 front\n"
     << "plot 'region.csv' skip 1 using 1:2:($4 == 1 ? 0 : 1) with image notitle\n";
  const plot::Rendered r = plot::render(dir, {"region", gp.str()});
  doc["figures"] = r.rendered ? json::array({"region"}) : json::array();
  write_output((dir / "region.json").string(), doc.dump(1) + "\n");
  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
    return;
  }
  std::ostringstream text;
  text << "network region over " << x << " x " << y << " (" << (N + 1) << " x " << (N + 1)
       << " grid, exact): stable at " << stable << " of " << points << " points\n"
       << plot_note(r) << "  files: " << (dir / "region.csv").string() << ", " << (dir / "region.json").string()
       << (r.rendered ? ", " + (dir / "region.{png,svg}").string() : std::string()) << "\n";
  write_output(std::nullopt, text.str());
}

/// The separated LQG loop of a `kalman` estimator spec over (sensor loss, actuator loss):
/// its cost is bounded iff the sensor's arrival is above lambda_c and the actuator's above
/// nu_c (design/lqg.hpp), neither of which depends on the other link, so the region is a
/// rectangle whose edges are known as brackets: each grid point is bounded, unbounded, or
/// undetermined (between the bounds of a critical value).
void run_lqg(const RegionOptions& o, const SpecFile& file, const design::Loop& loop, const fs::path& dir,
             const GlobalOptions& global) {
  const Spec& spec = file.spec;
  const std::string x = "network.sensor.loss.p", y = "network.actuator.loss.p";
  if ((o.x && *o.x != x) || (o.y && *o.y != y))
    throw InputError(o.x && *o.x != x ? "--x" : "--y", "the LQG region of a kalman estimator is over " + x + " (--x) and " +
                                                        y + " (--y)");
  const design::LoopLqg lqg = design::separated_lqg(loop);
  if (!lqg.result)
    throw InputError("estimator", "the region of the Kalman filter's loop needs separation: " + lqg.reason);
  const design::SeparatedLqg& r = *lqg.result;
  // Loss thresholds: bounded below the first, unbounded above the second.
  const double sensor_bounded = r.estimator.exact ? 1 - *r.estimator.exact : 1 - r.estimator.upper;
  const double sensor_unbounded = r.estimator.exact ? 1 - *r.estimator.exact : 1 - r.estimator.lower;
  const double actuator_bounded = r.controller.lower, actuator_unbounded = r.controller.upper;
  const auto classify = [&](double ps, double pa) {
    if (ps >= sensor_unbounded || pa >= actuator_unbounded) return 2;
    if (ps < sensor_bounded && pa < actuator_bounded) return 0;
    return 1;
  };
  static const char* kNames[] = {"bounded", "undetermined", "unbounded"};
  const int N = o.grid;
  std::ostringstream csv;
  csv << "x,y,class,verdict\n";
  int counts[3] = {0, 0, 0};
  json xs = json::array(), classes = json::array();
  for (int i = 0; i <= N; ++i) {
    xs.push_back(double(i) / N);
    json row = json::array();
    for (int j = 0; j <= N; ++j) {
      const int c = classify(double(i) / N, double(j) / N);
      ++counts[c];
      row.push_back(kNames[c]);
      csv << csv_number(double(i) / N) << "," << csv_number(double(j) / N) << "," << c << "," << kNames[c] << "\n";
    }
    classes.push_back(row);
  }
  const int points = (N + 1) * (N + 1);
  json doc = provenance(file, "region");
  doc["model"] = "lqg";
  doc["x"] = x;
  doc["y"] = y;
  doc["operating_point"] = {{"x", loop.network.value(x)}, {"y", loop.network.value(y)}};
  doc["grid"] = {{"x", xs}, {"y", xs}};
  doc["verdict"] = classes;
  doc["verdict_layout"] = "verdict[i][j] at x = grid.x[i], y = grid.y[j]";
  doc["thresholds"] = {{"sensor_loss_bounded_below", sensor_bounded},
                       {"sensor_loss_unbounded_above", sensor_unbounded},
                       {"sensor_exact", r.estimator.exact ? json(1 - *r.estimator.exact) : json(nullptr)},
                       {"sensor_theorem", r.estimator.exact ? json(r.estimator.theorem) : json(nullptr)},
                       {"actuator_loss_bounded_below", actuator_bounded},
                       {"actuator_loss_unbounded_above", actuator_unbounded}};
  doc["fractions"] = {{"bounded", double(counts[0]) / points},
                      {"undetermined", double(counts[1]) / points},
                      {"unbounded", double(counts[2]) / points}};
  doc["provenance"] = {
      {"verdict", "exact where outside the brackets: separation (acknowledged links), bounded iff lambda > lambda_c and nu > nu_c; lambda_c between "
                  "1 - 1/rho(A)^2 and the MARE bound (exact where a theorem gives it), nu_c the modified Riccati "
                  "equation's (bracketed); undetermined between the bounds"}};
  doc["paper"] = {{"applies", false}, {"note", "n/a: the paper has no estimator"}};
  write_output((dir / "region.csv").string(), csv.str());
  std::ostringstream gp;
  gp << "set datafile separator ','\nset xlabel " << plot::quoted(x) << " noenhanced\nset ylabel " << plot::quoted(y)
     << " noenhanced\nset xrange [0:1]\nset yrange [0:1]\nset size ratio -1\nset title "
     << plot::quoted(o.title ? *o.title : (spec.name.empty() ? std::string("LQG") : spec.name) +
                                               ": LQG cost over lossy links (separation)")
     << " noenhanced\nset palette defined (0 '#9fd89f', 1 '#f3e6a0', 2 '#f4b0b0')\nset cbrange [0:2]\nunset colorbox\n"
     << "set label 'green: bounded, yellow: undetermined (between the bounds), red: unbounded' at graph 0.5, graph 0.95 "
        "center front\n"
     << "set label 2 'the spec' at " << csv_number(loop.network.value(x)) << "," << csv_number(loop.network.value(y))
     << " point pt 7 ps 1.5 lc rgb 'black' offset 1,1 front\n"
     << "plot 'region.csv' skip 1 using 1:2:3 with image notitle\n";
  const plot::Rendered rendered = plot::render(dir, {"region", gp.str()});
  doc["figures"] = rendered.rendered ? json::array({"region"}) : json::array();
  write_output((dir / "region.json").string(), doc.dump(1) + "\n");
  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
    return;
  }
  std::ostringstream text;
  text << "LQG region over " << x << " x " << y << " (" << (N + 1) << " x " << (N + 1) << " grid): bounded at "
       << counts[0] << ", undetermined at " << counts[1] << ", unbounded at " << counts[2] << " points\n"
       << "  sensor loss: bounded below " << format_number(sensor_bounded) << ", unbounded above "
       << format_number(sensor_unbounded) << "; actuator loss: bounded below " << format_number(actuator_bounded)
       << ", unbounded above " << format_number(actuator_unbounded) << "\n"
       << plot_note(rendered) << "  files: " << (dir / "region.csv").string() << ", " << (dir / "region.json").string()
       << (rendered.rendered ? ", " + (dir / "region.{png,svg}").string() : std::string()) << "\n";
  write_output(std::nullopt, text.str());
}

void run_region(const RegionOptions& o, const GlobalOptions& global) {
  if (o.grid < 2 || o.grid > 2000) throw InputError("--grid", "must be in [2, 2000], got " + std::to_string(o.grid));
  if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
  if (o.capacity && !(*o.capacity >= 0)) throw InputError("--capacity", "must be >= 0");
  if (o.model) loss_model_from_string(*o.model, "--model", {LossModel::kBernoulli, LossModel::kMarkov});
  const SpecFile file = load_spec_with_overrides(o.spec, {});
  const Spec& spec = file.spec;
  const bool kalman = spec.estimator && spec.estimator->type == EstimatorSpec::Type::kKalman;
  if (kalman && o.model) throw InputError("--model", "applies to the paper's loop; this spec has a Kalman estimator");
  if (!spec.network && !kalman && (o.x || o.y))
    throw InputError(o.x ? "--x" : "--y", "applies to specs with a network section (a loss parameter path)");
  if (spec.network && o.model) throw InputError("--model", "applies to the paper's loop; this spec has a network section");
  const std::string model = o.model ? *o.model
                            : (spec.loss && spec.loss->model == LossModel::kMarkov) ? "markov"
                                                                                     : "bernoulli";
  const design::Loop loop = design::resolve_loop(spec);
  const design::ResolvedGain& gain = loop.gain;
  const Matrix G = spec.plant.A - spec.plant.B * gain.L;
  check_output_folder(o.out, "--out");
  const fs::path dir(o.out);
  OutputFolder staged(o.out);  // the whole set appears at once, or none of it
  if (kalman)
    run_lqg(o, file, loop, dir, global);
  else if (spec.network)
    run_network(o, file, loop, dir, global);
  else if (model == "markov")
    run_markov(o, file, G, dir, global);
  else
    run_bernoulli(o, file, gain.L, G, dir, global);
  staged.commit();
}

}  // namespace

void register_region(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<RegionOptions>();
  CLI::App* cmd = app.add_subcommand("region", "Admissible loss regions: exact boundary and the paper's, with plots");
  cmd->add_option("spec", o->spec, "spec file (JSON)")->required();
  cmd->add_option("--model", o->model, "bernoulli|markov (default: the spec's loss model)");
  cmd->add_option("--grid", o->grid, "grid size N (Markov: N x N points p, q in {1/N..1}; default 100)");
  cmd->add_option("--capacity", o->capacity, "channel capacity in bits for the scalar Bernoulli bounds");
  cmd->add_option("--threads", o->threads, "threads for the Markov grid (results identical for any count)");
  cmd->add_option("--out", o->out, "output folder (default out; created if missing)");
  cmd->add_option("--title", o->title, "title of the figure (default: the spec's name and the model)");
  cmd->add_option("--x", o->x, "network specs: the loss parameter path on the x axis (default: the spec's first)");
  cmd->add_option("--y", o->y, "network specs: the loss parameter path on the y axis (default: the next one)");
  cmd->add_flag("--quiet", o->quiet, "no progress bar");
  cmd->add_flag("--json", global.json, "print region.json to stdout");
  cmd->callback([o, &global] { run_region(*o, global); });
}

}  // namespace covop::app
