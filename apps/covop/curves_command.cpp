// `covop curves [SPEC] [--alphas 1.5,2,3.3,5] [--closed-loop C] [--b B]
//               [--capacity 0:12:0.1] [--out DIR] [--json]`
// The paper's figures "upper bounds of p" (Bernoulli) and "of p/q" (Markov) against the
// capacity, with the exact data-rate theorem and the best scalar gain beside them.
#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/json_io.hpp"
#include "covop/design/gain.hpp"
#include "covop/lyapunov/markov.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/core/version.hpp"
#include "plot.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
namespace paper = lyapunov::paper;

struct CurvesOptions {
  std::optional<std::string> spec;
  std::string alphas = "1.5,2,3.3,5";
  std::optional<double> closed_loop;
  std::optional<double> b;
  std::string capacity = "0:12:0.1";
  std::string out = "out";
};

std::vector<double> parse_list(const std::string& text, const std::string& flag) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    try {
      std::size_t used = 0;
      const double v = std::stod(item, &used);
      if (used != item.size() || !std::isfinite(v)) throw std::invalid_argument("");
      values.push_back(v);
    } catch (const std::exception&) {
      throw InputError(flag, "expected comma-separated numbers, got '" + item + "'");
    }
  }
  if (values.empty()) throw InputError(flag, "expected at least one number");
  return values;
}

std::vector<double> parse_range(const std::string& text, const std::string& flag) {
  const std::vector<double> parts = [&] {
    std::string copy = text;
    for (char& c : copy)
      if (c == ':') c = ',';
    return parse_list(copy, flag);
  }();
  if (parts.size() != 3) throw InputError(flag, "expected start:stop:step, got '" + text + "'");
  const double start = parts[0], stop = parts[1], step = parts[2];
  if (start < 0 || stop < start || !(step > 0))
    throw InputError(flag, "need 0 <= start <= stop and step > 0, got '" + text + "'");
  const long count = std::lround(std::floor((stop - start) / step + 1e-9)) + 1;
  if (count > 100000) throw InputError(flag, "more than 100000 capacities");
  std::vector<double> values;
  for (long k = 0; k < count; ++k) values.push_back(start + k * step);
  return values;
}

std::optional<double> positive(const std::optional<double>& v) {
  if (v && *v > 0) return v;
  return std::nullopt;
}

std::string cell(const std::optional<double>& v) { return v ? format_number(*v, 15) : ""; }

void run_curves(const CurvesOptions& o, const GlobalOptions& global) {
  const std::vector<double> alphas = parse_list(o.alphas, "--alphas");
  for (double a : alphas)
    if (std::abs(a) <= 1.0) throw InputError("--alphas", "each |alpha| must exceed 1 (an unstable plant), got " + format_number(a));
  const std::vector<double> capacities = parse_range(o.capacity, "--capacity");
  double closed = 0.4, b = 1.0;
  std::optional<SpecFile> file;
  if (o.spec) {
    if (o.closed_loop || o.b) throw InputError("--closed-loop", "give either a spec or --closed-loop/--b, not both");
    file = load_spec_with_overrides(*o.spec, {}, "curves");
    const Plant& plant = file->spec.plant;
    if (!plant.scalar()) throw InputError("plant", "curves need a scalar plant (n = m = 1)");
    const design::ResolvedGain gain = design::resolve_gain(plant, file->spec.gain);
    closed = plant.A(0, 0) - plant.B(0, 0) * gain.L(0, 0);
    b = plant.B(0, 0);
  } else {
    if (o.closed_loop) closed = *o.closed_loop;
    if (o.b) b = *o.b;
  }
  if (!std::isfinite(closed) || std::abs(closed) >= 1.0)
    throw InputError(o.spec ? "gain" : "--closed-loop", "the closed loop alpha - b l must satisfy |.| < 1, got " + format_number(closed));
  if (!std::isfinite(b) || b == 0.0) throw InputError("--b", "must be finite and non-zero");
  check_output_folder(o.out, "--out");
  const fs::path dir(o.out);
  OutputFolder staged(o.out);  // the whole set appears at once, or none of it

  std::ostringstream csv;
  csv << "alpha,capacity_bits,p_paper,p_paper_best_gain,p_data_rate,pq_ratio_paper_markov\n";
  json series = json::array();
  for (double alpha : alphas) {
    const double l = (alpha - closed) / b;
    json s = {{"alpha", alpha}, {"gain_l", l}};
    json p_paper = json::array(), p_best = json::array(), p_rate = json::array(), pq = json::array();
    json impossible = json::array();  // capacities where the paper's model beats every coder
    for (double C : capacities) {
      const auto a = positive(paper::theorem4_critical_p(alpha, b, l, C));
      const auto best = positive(paper::theorem4_best_gain_critical_p(alpha, C));
      const auto rate = positive(lyapunov::scalar_exact::erasure_critical_p(alpha, C));
      const auto ratio = positive(paper::theorem13_ratio_bound(alpha, b, l, C));
      csv << format_number(alpha, 15) << "," << format_number(C, 15) << "," << cell(a) << "," << cell(best)
          << "," << cell(rate) << "," << cell(ratio) << "\n";
      if (best && (!rate || *best > *rate)) impossible.push_back(C);
      p_paper.push_back(number_or_null(a, "p_paper"));
      p_best.push_back(number_or_null(best, "p_paper_best_gain"));
      p_rate.push_back(number_or_null(rate, "p_data_rate"));
      pq.push_back(number_or_null(ratio, "pq_ratio_paper_markov"));
    }
    s["p_paper"] = p_paper;
    s["p_paper_best_gain"] = p_best;
    s["p_data_rate"] = p_rate;
    s["pq_ratio_paper_markov"] = pq;
    // The data-rate theorem bounds every coder; where the paper's model (with the best
    // gain) claims more, the model itself is wrong (|alpha| below ~1.83).
    s["paper_model_exceeds_data_rate_limit_at"] = impossible;
    s["floors_bits"] = {{"paper", paper::theorem4_floor_bits(alpha)},
                        {"paper_best_gain", 0.5 * std::log2(M_PI * M_E * (alpha * alpha - 1.0) / 6.0)},
                        {"data_rate", std::log2(std::abs(alpha))}};
    s["infinite_capacity"] = {{"p_paper", paper::theorem4_critical_p(alpha, b, l, INFINITY)},
                              {"p_best_gain", 1.0 / (alpha * alpha)},
                              {"p_data_rate", 1.0 / (alpha * alpha)},
                              {"pq_ratio_paper_markov", *paper::theorem13_ratio_bound(alpha, b, l, INFINITY)}};
    series.push_back(s);
  }
  json doc = file ? provenance(*file, "curves") : json{{"covop_version", kVersion}, {"command", "curves"}, {"name", nullptr}, {"spec_hash", nullptr}, {"spec_path", nullptr}};
  doc["closed_loop"] = closed;
  doc["b"] = b;
  doc["capacity_bits"] = capacities;
  doc["series"] = series;
  doc["provenance"] = {
      {"p_paper", "paper: Theorem 4 with alpha - b l held fixed (parts 2-3)"},
      {"p_paper_best_gain", "paper's model, Theorem 4's condition with the best scalar gain (no part-3 cutoff)"},
      {"p_data_rate", "exact: data-rate theorem for erasure channels (Minero et al. 2009), any coder"},
      {"pq_ratio_paper_markov", "paper: Theorem 13 part 2 with the proof's floor; an approximation"}};
  write_output((dir / "curves.csv").string(), csv.str());
  write_output((dir / "curves.json").string(), doc.dump(1) + "\n");

  static const char* colors[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666"};
  std::ostringstream gp, gpm;
  const std::string common = "set xlabel 'channel capacity C [bits per use]'\nset grid\nset key outside right top box\n"
                             "set datafile separator ','\nset datafile missing ''\n";
  gp << "set title " << plot::quoted("Upper bounds of p for L2 stability (Bernoulli), alpha - b l = " + format_number(closed, 4)) << "\n"
     << common << "set ylabel 'largest admissible loss probability p'\nset yrange [0:*]\n";
  gpm << "set title " << plot::quoted("Upper bounds of p/q (Markov, the paper's Theorem 13), alpha - b l = " + format_number(closed, 4)) << "\n"
      << common << "set ylabel 'p/q bound (paper)'\nset yrange [0:*]\n";
  std::string plots = "plot ", plots_markov = "plot ";
  for (std::size_t k = 0; k < alphas.size(); ++k) {
    const std::string a = format_number(alphas[k], 15), label = "|{/Symbol a}| = " + format_number(std::abs(alphas[k]), 4);
    const std::string color = colors[k % 8];
    const std::string filter = "($1 == " + a + " ? $";
    if (k) {
      plots += ", ";
      plots_markov += ", ";
    }
    plots += "'curves.csv' skip 1 using 2:" + filter + "5 : NaN) with lines lw 2 lc rgb '" + color + "' title '" + label + ", data-rate theorem (exact)', " +
             "'curves.csv' skip 1 using 2:" + filter + "3 : NaN) with lines lw 2 dt 2 lc rgb '" + color + "' title '" + label + ", paper Thm 4', " +
             "'curves.csv' skip 1 using 2:" + filter + "4 : NaN) with lines lw 1 dt 3 lc rgb '" + color + "' title '" + label + ", paper model, best gain'";
    plots_markov += "'curves.csv' skip 1 using 2:" + filter + "6 : NaN) with lines lw 2 lc rgb '" + color + "' title '" + label + "'";
  }
  gp << plots << "\n";
  gpm << plots_markov << "\n";
  const plot::Rendered r1 = plot::render(dir, {"curves", gp.str()});
  const plot::Rendered r2 = plot::render(dir, {"curves_markov", gpm.str()});
  staged.commit();

  if (global.json) {
    write_output(std::nullopt, doc.dump(2) + "\n");
  } else {
    std::ostringstream text;
    text << "covop curves: alpha - b l = " << format_number(closed) << ", b = " << format_number(b) << ", "
         << capacities.size() << " capacities from " << format_number(capacities.front()) << " to "
         << format_number(capacities.back()) << " bits\n";
    for (const json& s : series)
      text << "  |alpha| = " << format_number(std::abs(s["alpha"].get<double>()), 4) << ": floors paper "
           << format_number(s["floors_bits"]["paper"].get<double>(), 6) << ", paper best gain "
           << format_number(s["floors_bits"]["paper_best_gain"].get<double>(), 6) << ", data-rate (exact) "
           << format_number(s["floors_bits"]["data_rate"].get<double>(), 6) << " bits\n";
    for (const json& s : series)
      if (!s["paper_model_exceeds_data_rate_limit_at"].empty())
        text << "  note: at |alpha| = " << format_number(std::abs(s["alpha"].get<double>()), 4)
             << " the paper's model with the best gain claims more than the data-rate theorem allows any coder, at "
             << s["paper_model_exceeds_data_rate_limit_at"].size() << " capacities (from "
             << format_number(s["paper_model_exceeds_data_rate_limit_at"].front().get<double>(), 4)
             << " bits): the model is optimistic there\n";
    text << "  files: " << (dir / "curves.{csv,json,png,svg}").string() << ", "
         << (dir / "curves_markov.{png,svg}").string() << "\n";
    if (!r1.rendered) text << r1.message << "\n";
    if (!r2.rendered) text << r2.message << "\n";
    write_output(std::nullopt, text.str());
  }
}

}  // namespace

void register_curves(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<CurvesOptions>();
  CLI::App* cmd = app.add_subcommand("curves", "p-vs-capacity bounds: the paper's figures with the exact data-rate curves beside them");
  cmd->add_option("spec", o->spec, "scalar spec file (optional; its alpha - b l and b are used)");
  cmd->add_option("--alphas", o->alphas, "comma-separated |alpha| values (default 1.5,2,3.3,5)");
  cmd->add_option("--closed-loop", o->closed_loop, "alpha - b l without a spec (default 0.4)");
  cmd->add_option("--b", o->b, "input gain b without a spec (default 1)");
  cmd->add_option("--capacity", o->capacity, "capacities start:stop:step in bits (default 0:12:0.1)");
  cmd->add_option("--out", o->out, "output folder (default out; created if missing)");
  cmd->add_flag("--json", global.json, "print curves.json to stdout");
  cmd->callback([o, &global] { run_curves(*o, global); });
}

}  // namespace covop::app
