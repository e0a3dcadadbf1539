// `covop region SPEC [--model bernoulli|markov] [--grid N] [--capacity C] [--threads T]
//                    [--out DIR] [--json]`: admissible loss regions, exact and paper.
#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/core/linalg.hpp"
#include "covop/design/gain.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/region.hpp"
#include "covop/lyapunov/stability.hpp"
#include "plot.hpp"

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

void run_markov(const RegionOptions& o, const SpecFile& file, const Matrix& G, const fs::path& dir,
                const GlobalOptions& global) {
  const Spec& spec = file.spec;
  lyapunov::MarkovRegionOptions options;
  options.grid = o.grid;
  options.threads = o.threads;
  const lyapunov::MarkovRegion region = lyapunov::markov_region(spec.plant.A, G, options);
  const int N = o.grid;

  std::ostringstream csv, boundary_csv, image;
  csv << "p,q,rho,exact_stable,paper_stable\n";
  for (int i = 0; i < N; ++i) {
    for (int j = 0; j < N; ++j) {
      const double p = region.p_grid[j], q = region.q_grid[i], rho = region.rho(i, j);
      csv << csv_number(p) << "," << csv_number(q) << "," << csv_number(rho) << ","
          << (rho < 1.0 ? 1 : 0) << "," << (lyapunov::paper_markov_stable(region.paper_ratio, p, q) ? 1 : 0)
          << "\n";
      image << csv_number(p) << "," << csv_number(q) << "," << csv_number(std::log10(std::max(rho, 1e-300))) << "\n";
    }
    image << "\n";
  }
  boundary_csv << "q,p\n";
  json boundary = json::array();
  for (const auto& b : region.boundary) {
    boundary_csv << csv_number(b.q) << "," << csv_number(b.p) << "\n";
    boundary.push_back({{"q", b.q}, {"p", b.p}, {"rho", b.rho}});
  }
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
  doc["paper_line"] = region.paper_ratio
                          ? json{{"ratio", std::isinf(*region.paper_ratio) ? json("inf") : json(*region.paper_ratio)}}
                          : json(nullptr);
  doc["areas"] = {{"both_stable", region.areas.both_stable},
                  {"both_unstable", region.areas.both_unstable},
                  {"paper_stable_exact_unstable", region.areas.paper_stable_exact_unstable},
                  {"paper_unstable_exact_stable", region.areas.paper_unstable_exact_stable}};
  doc["boundary_max_abs_rho_minus_one"] = region.summary.relative_residual;
  doc["dense_fallbacks"] = region.dense_fallbacks;
  doc["seconds"] = region.summary.seconds;
  doc["provenance"] = {{"rho", "exact: Markov-jump second-moment operator"},
                       {"paper_line", "paper: Theorems 13/16, p/q < (1-||A-BL||^2)/(||A||^2-1)"}};

  write_output((dir / "region.csv").string(), csv.str());
  write_output((dir / "boundary.csv").string(), boundary_csv.str());
  write_output((dir / "region_image.csv").string(), image.str());
  write_output((dir / "region.json").string(), doc.dump(1) + "\n");

  double extreme = 0.1;
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) extreme = std::max(extreme, std::abs(std::log10(std::max(region.rho(i, j), 1e-300))));
  extreme = std::min(extreme, 3.0);
  std::string plots = "plot 'region_image.csv' using 1:2:3 with image notitle";
  if (!region.boundary.empty())
    plots += ", 'boundary.csv' using 2:1 skip 1 with points pt 7 ps 0.6 lc rgb 'black' title "
             "'exact boundary {/Symbol r} = 1'";
  if (region.paper_ratio && std::isfinite(*region.paper_ratio) && *region.paper_ratio > 0)
    plots += ", x / " + format_number(*region.paper_ratio, 15) +
             " with lines lw 2 dt 2 lc rgb '#1b7837' title 'paper: p/q = " +
             format_number(*region.paper_ratio, 4) + "'";
  std::ostringstream gp;
  gp << "set title " << plot::quoted(spec.name + ": mean-square stability under Markov losses") << "\n"
     << "set xlabel 'p = P(ON -> OFF)'\nset ylabel 'q = P(OFF -> ON)'\n"
     << "set cblabel 'log_{10} {/Symbol r}  (exact; below 0: mean-square stable)'\n"
     << "set xrange [0:1]\nset yrange [0:1]\nset size ratio -1\n"
     << "set cbrange [" << -extreme << ":" << extreme << "]\n"
     << "set palette defined (-1 '#2166ac', 0 '#f7f7f7', 1 '#b2182b')\n"
     << "set key bottom right box opaque\n"
     << "set datafile separator ','\n"
     << plots << "\n";
  const plot::Rendered rendered = plot::render(dir, {"region", gp.str()});

  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
  } else {
    std::ostringstream text;
    text << "covop region (markov): " << spec.name << ", " << N << " x " << N << " grid in "
         << format_number(region.summary.seconds, 3) << " s (" << region.dense_fallbacks
         << " dense fallbacks)\n"
         << "  exact boundary: " << region.boundary.size() << " crossings, max |rho - 1| = "
         << format_number(region.summary.relative_residual, 3) << "\n"
         << "  paper line p/q = " << (region.paper_ratio ? format_number(*region.paper_ratio) : "none (||A-BL||_2 >= 1)")
         << "\n"
         << "  fractions of the unit square: both stable " << format_number(region.areas.both_stable, 4)
         << ", both unstable " << format_number(region.areas.both_unstable, 4)
         << ", paper-stable-but-unstable " << format_number(region.areas.paper_stable_exact_unstable, 4)
         << ", paper-unstable-but-stable " << format_number(region.areas.paper_unstable_exact_stable, 4) << "\n"
         << "  files: " << (dir / "region.{csv,json,png,svg}").string() << ", " << (dir / "boundary.csv").string() << "\n"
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
  std::ostringstream csv;
  csv << "p,rho,exact_stable,paper_stable\n";
  json ps = json::array(), rhos = json::array();
  for (int k = 0; k <= N; ++k) {
    const double p = double(k) / N;
    const lyapunov::SpectralRadius r = lyapunov::spectral_radius(lyapunov::BernoulliOperator(plant.A, G, p));
    if (!r.summary.converged()) throw std::runtime_error("spectral radius failed at p = " + format_number(p));
    const bool paper = t7.applies && p < *t7.bound;
    csv << csv_number(p) << "," << csv_number(r.value) << "," << (r.value < 1.0 ? 1 : 0) << ","
        << (paper ? 1 : 0) << "\n";
    ps.push_back(p);
    rhos.push_back(finite_number(r.value, "rho"));
  }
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
  write_output((dir / "region.csv").string(), csv.str());
  write_output((dir / "region.json").string(), doc.dump(1) + "\n");

  std::ostringstream gp;
  gp << "set title " << plot::quoted(spec.name + ": spectral radius of the covariance operator (Bernoulli)") << "\n"
     << "set xlabel 'loss probability p'\nset ylabel '{/Symbol r}(T_p)  (exact)'\n"
     << "set logscale y\nset xrange [0:1]\nset grid\nset key top left box opaque\n"
     << "set datafile separator ','\n"
     << "set arrow from graph 0, first 1 to graph 1, first 1 nohead dt 3 lc rgb 'gray40'\n";
  std::string plots = "plot 'region.csv' using 1:2 skip 1 with lines lw 2 lc rgb '#2166ac' title 'exact {/Symbol r}(T_p)'";
  auto vline = [&](double p, const std::string& color, const std::string& title) {
    gp << "set arrow from " << format_number(p, 15) << ", graph 0 to " << format_number(p, 15)
       << ", graph 1 nohead lw 2 dt 2 lc rgb '" << color << "'\n";
    gp << "set label " << plot::quoted(title) << " at " << format_number(p, 15) << ", graph 0.95 left offset 0.5,0 tc rgb '" << color << "'\n";
  };
  vline(crit.critical_p, "#2166ac", "exact p*");
  if (t7.applies) vline(*t7.bound, "#1b7837", "paper (Thm 7)");
  if (paper_capacity_p) vline(*paper_capacity_p, "#b2182b", "paper Thm 4 at C");
  if (data_rate_p) vline(*data_rate_p, "#762a83", "data-rate at C");
  gp << plots << "\n";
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
    text << "  files: " << (dir / "region.{csv,json,png,svg}").string() << "\n" << plot_note(rendered);
    write_output(std::nullopt, text.str());
  }
}

void run_region(const RegionOptions& o, const GlobalOptions& global) {
  if (o.grid < 2 || o.grid > 2000) throw InputError("--grid", "must be in [2, 2000], got " + std::to_string(o.grid));
  if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
  if (o.capacity && !(*o.capacity >= 0)) throw InputError("--capacity", "must be >= 0");
  if (o.model && *o.model != "bernoulli" && *o.model != "markov")
    throw InputError("--model", "unknown model '" + *o.model + "' (allowed: bernoulli, markov)");
  const SpecFile file = load_spec_with_overrides(o.spec, {});
  const Spec& spec = file.spec;
  const std::string model = o.model ? *o.model
                            : (spec.loss && std::holds_alternative<MarkovLoss>(*spec.loss)) ? "markov"
                                                                                             : "bernoulli";
  const design::ResolvedGain gain = design::resolve_gain(spec.plant, spec.gain);
  const Matrix G = spec.plant.A - spec.plant.B * gain.L;
  check_output_folder(o.out, "--out");
  const fs::path dir(o.out);
  OutputFolder staged(o.out);  // the whole set appears at once, or none of it
  if (model == "markov")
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
  cmd->add_flag("--json", global.json, "print region.json to stdout");
  cmd->callback([o, &global] { run_region(*o, global); });
}

}  // namespace covop::app
