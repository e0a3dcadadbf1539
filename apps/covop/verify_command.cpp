// `covop verify BATCH.json [--threads T] [--out DIR] [--json]`: theory against Monte Carlo
// over many systems and loss parameters (verify.hpp says what each verdict
// means). Under `mpirun -np N` (MPI build) the points are dealt to ranks round-robin and
// rank 0 writes the outputs; results are identical for any rank or thread count.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "cli_common.hpp"
#include "commands.hpp"
#include "covop/core/errors.hpp"
#include "covop/core/version.hpp"
#include "parallel.hpp"
#include "plot.hpp"
#include "verify.hpp"

namespace covop::app {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

struct VerifyOptions {
  std::string batch;
  int threads = 1;
  std::string out = "out/verify";
  bool auto_steps = false;
};

/// Points drawn as curves in the report (the first ones, in batch order).
constexpr std::size_t kCurvePoints = 12;

std::string cell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number()) return format_number(v.get<double>(), 15);
  return v.dump();
}

/// A network point's loss parameters, "network.actuator.loss.p = 0.1<sep>...", or "".
std::string parameters_text(const json& pt, const std::string& separator) {
  if (!pt.contains("parameters")) return "";
  std::string out;
  for (const auto& [path, value] : pt["parameters"].items())
    out += (out.empty() ? "" : separator) + path + " = " + cell(value);
  return out;
}

/// "p = 0.1, q = 0.5" for the paper's loops, the parameters for network points.
std::string point_label(const json& pt) {
  if (pt["p"].is_null()) {
    const std::string swept = parameters_text(pt, ", ");
    return swept.empty() ? "(the spec's network)" : swept;
  }
  return "p = " + cell(pt["p"]) + (pt["q"].is_null() ? "" : ", q = " + cell(pt["q"]));
}

/// The report tables' p column: p, or a network point's parameters.
std::string p_cell(const json& pt) { return pt["p"].is_null() ? parameters_text(pt, ", ") : cell(pt["p"]); }

std::string csv_text(const json& points) {
  std::ostringstream csv;
  csv << "system,p,q,capacity_bits,exact_verdict,paper_verdict,mc_verdict,rho_exact,rho_fitted,rho_fitted_se,"
         "classification,reason,mc_vs_exact,worst_z,reduced_chi_square,steps,parameters\n";
  for (const auto& pt : points) {
    std::string reason = pt["reason"].get<std::string>();
    std::replace(reason.begin(), reason.end(), ',', ';');
    csv << cell(pt["system"]) << "," << cell(pt["p"]) << "," << cell(pt["q"]) << "," << cell(pt["capacity_bits"]) << ","
        << cell(pt["exact_verdict"]) << "," << cell(pt["paper_verdict"]) << "," << cell(pt["mc_verdict"]) << ","
        << cell(pt["rho_exact"]) << "," << cell(pt["rho_fitted"]) << "," << cell(pt["rho_fitted_se"]) << ","
        << cell(pt["classification"]) << "," << reason << "," << cell(pt["mc_vs_exact"]["status"]) << ","
        << cell(pt["mc_vs_exact"]["worst_z"]) << ","
        << (pt["fit_summary"].is_null() ? std::string() : cell(pt["fit_summary"]["reduced_chi_square"])) << ","
        << cell(pt["steps"]) << "," << parameters_text(pt, ";") << "\n";
  }
  return csv.str();
}

std::string base64(const std::string& bytes) {
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8 | (unsigned char)bytes[i + 2];
    out += {table[v >> 18], table[(v >> 12) & 63], table[(v >> 6) & 63], table[v & 63]};
  }
  if (i + 1 == bytes.size()) {
    const unsigned v = (unsigned char)bytes[i] << 16;
    out += {table[v >> 18], table[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == bytes.size()) {
    const unsigned v = (unsigned char)bytes[i] << 16 | (unsigned char)bytes[i + 1] << 8;
    out += {table[v >> 18], table[(v >> 12) & 63], table[(v >> 6) & 63], '='};
  }
  return out;
}

std::string html_escape(const std::string& s) {
  std::string out;
  for (const char c : s) {
    if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '&') out += "&amp;";
    else if (c == '"') out += "&quot;";
    else if (c == '\'') out += "&#39;";
    else out += c;
  }
  return out;
}

/// The figures: rho_fitted against rho_exact, and E||x_k||^2 curves of the first points.
std::vector<std::string> draw(const fs::path& dir, const json& points, std::vector<std::string>& warnings) {
  std::ostringstream rho, curves;
  rho << "rho_exact,rho_fitted,rho_fitted_se,index\n";
  curves << "index,k,mc_mean,mc_se,theory\n";
  for (const auto& pt : points) {
    if (!pt["rho_fitted"].is_null())
      rho << cell(pt["rho_exact"]) << "," << cell(pt["rho_fitted"]) << ","
          << (pt["rho_fitted_se"].is_null() ? "0" : cell(pt["rho_fitted_se"])) << "," << pt["index"] << "\n";
    const json& c = pt["curve"];
    for (std::size_t i = 0; i < c["k"].size(); ++i)
      curves << pt["index"] << "," << c["k"][i] << "," << cell(c["mc_mean"][i]) << "," << cell(c["mc_se"][i]) << ","
             << cell(c["theory"][i]) << "\n";
  }
  write_output((dir / "rho.csv").string(), rho.str());
  write_output((dir / "curves.csv").string(), curves.str());
  std::vector<std::string> figures;
  // One range for both axes (the data, the error bars and rho = 1), square, so that the
  // diagonal y = x is the 45-degree line; dotted reference lines at rho = 1 on both axes.
  double lo = 1.0, hi = 1.0;
  for (const auto& pt : points) {
    if (pt["rho_fitted"].is_null() || !pt["rho_exact"].is_number()) continue;
    const double exact = pt["rho_exact"].get<double>(), fitted = pt["rho_fitted"].get<double>();
    const double se = pt["rho_fitted_se"].is_number() ? pt["rho_fitted_se"].get<double>() : 0.0;
    lo = std::min({lo, exact, fitted - 3 * se});
    hi = std::max({hi, exact, fitted + 3 * se});
  }
  const double pad = 0.05 * std::max(hi - lo, 1e-3);
  std::ostringstream rho_gp;
  rho_gp << "set datafile separator ','\nset key top left box opaque\nset grid\nset size ratio -1\n"
         << "set xrange [" << format_number(lo - pad, 8) << ":" << format_number(hi + pad, 8) << "]\n"
         << "set yrange [" << format_number(lo - pad, 8) << ":" << format_number(hi + pad, 8) << "]\n"
         << "set xlabel 'exact ρ'\nset ylabel 'fitted ρ (Monte Carlo, ± 3 se)'\n"
         << "set arrow from 1, graph 0 to 1, graph 1 nohead dt 3 lc rgb 'gray30'\n"
         << "set arrow from graph 0, first 1 to graph 1, first 1 nohead dt 3 lc rgb 'gray30'\n"
         << "plot 'rho.csv' skip 1 using 1:2:(3*$3) with yerrorbars pt 7 title 'points', "
            "x with lines dt 2 lc rgb 'black' title 'fitted = exact (y = x)', "
            "NaN with lines dt 3 lc rgb 'gray30' title 'ρ = 1'";
  const plot::Rendered r1 = plot::render(dir, {"rho", rho_gp.str()});
  if (r1.rendered) figures.push_back("rho");
  else warnings.push_back(r1.message);
  for (std::size_t i = 0; i < std::min(points.size(), kCurvePoints); ++i) {
    const int index = points[i]["index"].get<int>();
    const std::string name = "curve-" + std::to_string(index);
    std::ostringstream title;
    title << points[i]["system"].get<std::string>() << "  " << point_label(points[i]) << "  C = " << cell(points[i]["capacity_bits"])
          << "  (" << points[i]["classification"].get<std::string>() << ")";
    std::ostringstream gp;
    gp << "set datafile separator ','\nset logscale y\nset grid\nset key top left\nset xlabel 'step k'\n"
       << "set ylabel 'E ||x_k||^2'\nset title " << plot::quoted(title.str()) << " noenhanced\n"
       << "plot 'curves.csv' skip 1 using ($1==" << index << " ? $2 : 1/0):3:(3*$4) with yerrorbars pt 7 ps 0.6 title "
       << plot::quoted("Monte Carlo (" + points[i]["estimator"].get<std::string>() + ")")
       << ", '' skip 1 using ($1==" << index << " ? $2 : 1/0):5 with lines lw 2 title 'exact (the model the estimator samples)'";
    const plot::Rendered r = plot::render(dir, {name, gp.str()});
    if (r.rendered) figures.push_back(name);
    else warnings.push_back(r.message);
  }
  return figures;
}

std::string report_markdown(const json& result, const std::vector<std::string>& figures) {
  std::ostringstream md;
  md << "# covop verify: " << result["batch_path"].get<std::string>() << "\n\n";
  md << "Estimator `" << result["estimator"].get<std::string>() << "`, " << result["trajectories"] << " paths, "
     << result["steps"] << " steps, seed " << result["seed"] << ". Exact verdicts: rho < 1 of the second-moment "
     << "recursion the estimator samples (the loop at infinite capacity, the paper's quantization-noise model at finite "
        "capacity). Paper verdicts: Theorem 4/7 (Bernoulli), Theorem 13/16 (Markov).\n\n";
  md << "| classification | points |\n|---|---|\n";
  for (const auto& [k, v] : result["counts"].items()) md << "| " << k << " | " << v << " |\n";
  md << "\n| # | system | p | q | C | exact | paper | Monte Carlo | rho exact | rho fitted (se) | classification | reason |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& pt : result["points"]) {
    md << "| " << pt["index"] << " | " << cell(pt["system"]) << " | " << p_cell(pt) << " | " << cell(pt["q"]) << " | "
       << cell(pt["capacity_bits"]) << " | " << cell(pt["exact_verdict"]) << " | " << cell(pt["paper_verdict"]) << " | "
       << cell(pt["mc_verdict"]) << " | " << (pt["rho_exact"].is_number() ? format_number(pt["rho_exact"].get<double>(), 6) : std::string("-")) << " | "
       << (pt["rho_fitted"].is_null() ? std::string("-") : format_number(pt["rho_fitted"].get<double>(), 6)) << " ("
       << (pt["rho_fitted_se"].is_null() ? std::string("-") : format_number(pt["rho_fitted_se"].get<double>(), 2)) << ") | **"
       << cell(pt["classification"]) << "** | " << cell(pt["reason"]) << " |\n";
  }
  md << "\n";
  for (const auto& f : figures) md << "![" << f << "](" << f << ".png)\n\n";
  return md.str();
}

std::string report_html(const json& result, const std::vector<std::string>& figures, const fs::path& dir) {
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>covop verify</title><style>"
       "body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse}"
       "td,th{border:1px solid #ccc;padding:0.3em 0.6em;text-align:left}"
       ".contradiction{background:#f8c0c0}.paper_wrong{background:#fde6b0}.inconclusive{background:#e8e8e8}"
       ".agrees{background:#d7f0d7}</style></head><body>\n";
  h << "<h1>covop verify: " << html_escape(result["batch_path"].get<std::string>()) << "</h1>\n";
  h << "<p>Estimator <code>" << html_escape(result["estimator"].get<std::string>()) << "</code>, " << result["trajectories"]
    << " paths, " << result["steps"] << " steps, seed " << result["seed"]
    << ". Exact: rho &lt; 1 of the recursion the estimator samples; paper: Theorems 4/7 (Bernoulli), 13/16 (Markov).</p>\n";
  h << "<table><tr><th>classification</th><th>points</th></tr>\n";
  for (const auto& [k, v] : result["counts"].items()) h << "<tr class='" << k << "'><td>" << k << "</td><td>" << v << "</td></tr>\n";
  h << "</table>\n<h2>Points</h2>\n<table><tr><th>#</th><th>system</th><th>p</th><th>q</th><th>C</th><th>exact</th>"
       "<th>paper</th><th>Monte Carlo</th><th>rho exact</th><th>rho fitted</th><th>se</th><th>classification</th><th>reason</th></tr>\n";
  for (const auto& pt : result["points"]) {
    h << "<tr class='" << cell(pt["classification"]) << "'><td>" << pt["index"] << "</td><td>" << html_escape(cell(pt["system"]))
      << "</td><td>" << html_escape(p_cell(pt)) << "</td><td>" << cell(pt["q"]) << "</td><td>" << cell(pt["capacity_bits"])
      << "</td><td>" << cell(pt["exact_verdict"]) << "</td><td>" << cell(pt["paper_verdict"]) << "</td><td>"
      << cell(pt["mc_verdict"]) << "</td><td>" << cell(pt["rho_exact"]) << "</td><td>" << cell(pt["rho_fitted"])
      << "</td><td>" << cell(pt["rho_fitted_se"]) << "</td><td><b>" << cell(pt["classification"]) << "</b></td><td>"
      << html_escape(cell(pt["reason"])) << "</td></tr>\n";
  }
  h << "</table>\n";
  for (const auto& f : figures) {
    std::ifstream png(staged_path((dir / (f + ".png")).string()), std::ios::binary);
    std::stringstream bytes;
    bytes << png.rdbuf();
    h << "<h3>" << f << "</h3>\n<img alt='" << f << "' src='data:image/png;base64," << base64(bytes.str()) << "'>\n";
  }
  h << "</body></html>\n";
  return h.str();
}

void run(const VerifyOptions& o, const GlobalOptions& global) {
  const auto start = std::chrono::steady_clock::now();
  const Parallel parallel = parallel_start();
  try {
    if (o.threads < 1 || o.threads > 256) throw InputError("--threads", "must be in [1, 256]");
    Batch batch = load_batch(o.batch);
    batch.auto_steps = o.auto_steps;
    const std::vector<PointSpec> points = expand_points(batch);
    check_output_folder(o.out, "--out");

    // This rank's points (round-robin), over threads by an atomic counter; results by index.
    std::vector<int> mine;
    for (const auto& pt : points)
      if (pt.index % parallel.size == parallel.rank) mine.push_back(pt.index);
    std::vector<std::string> results(mine.size());
    std::atomic<std::size_t> next{0};
    std::exception_ptr failure;
    std::mutex failure_mutex;
    const auto worker = [&] {
      for (std::size_t i = next++; i < mine.size(); i = next++) {
        try {
          results[i] = evaluate_point(batch, points[mine[i]], 1).dump();
        } catch (...) {
          std::lock_guard lock(failure_mutex);
          if (!failure) failure = std::current_exception();
        }
      }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < o.threads; ++t) pool.emplace_back(worker);
    worker();
    for (auto& t : pool) t.join();
    if (failure) std::rethrow_exception(failure);

    json mine_json = json::array();
    for (const auto& r : results) mine_json.push_back(json::parse(r));
    const std::vector<std::string> gathered = gather_to_root(parallel, mine_json.dump());
    if (parallel.rank != 0) {
      parallel_stop(parallel);
      return;
    }
    // Every point through the same JSON round trip, whichever rank computed it.
    std::vector<json> all;
    for (const auto& text : gathered)
      for (auto& pt : json::parse(text)) all.push_back(std::move(pt));
    std::sort(all.begin(), all.end(), [](const json& a, const json& b) { return a["index"] < b["index"]; });
    json timing_points = json::array(), ordered = json::array();
    std::map<std::string, int> counts;
    for (const Classification c : kClassifications) counts[std::string(to_string(c))] = 0;
    for (auto& pt : all) {
      timing_points.push_back({{"index", pt["index"]}, {"seconds", pt["seconds"]}});
      pt.erase("seconds");
      ++counts[pt["classification"].get<std::string>()];
      ordered.push_back(pt);
    }
    const fs::path dir(o.out);
    OutputFolder staged(o.out);  // the whole set appears at once, or none of it
    std::vector<std::string> warnings;
    write_output((dir / "verify.csv").string(), csv_text(ordered));
    const std::vector<std::string> figures = draw(dir, ordered, warnings);
    json result = {{"covop_version", kVersion},
                   {"command", "verify"},
                   {"batch_path", batch.path},
                   {"batch_hash", batch.hash},
                   {"estimator", std::string(to_string(batch.estimator))},
                   {"trajectories", batch.trajectories},
                   {"steps", batch.steps},
                   {"seed", batch.seed},
                   {"points", ordered},
                   {"counts", counts},
                   {"figures", figures},
                   {"warnings", warnings}};
    result["timing"] = {{"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()},
                        {"threads", o.threads},
                        {"ranks", parallel.size},
                        {"mpi", parallel_backend()},
                        {"points", timing_points}};
    write_output((dir / "verify.json").string(), result.dump(2) + "\n");
    write_output((dir / "report.md").string(), report_markdown(result, figures));
    write_output((dir / "report.html").string(), report_html(result, figures, dir));
    staged.commit();
    if (global.json) {
      std::cout << result.dump(2) << "\n";
    } else {
      std::cout << "covop verify: " << ordered.size() << " points";
      for (const auto& [k, v] : counts) std::cout << ", " << v << " " << k;
      std::cout << " (" << format_number(result["timing"]["seconds"].get<double>(), 3) << " s, " << parallel.size
                << " rank(s) x " << o.threads << " thread(s))\n";
      for (const auto& pt : ordered)
        std::cout << "  " << pt["index"] << "  " << cell(pt["system"]) << "  " << point_label(pt) << ": exact " << cell(pt["exact_verdict"])
                  << ", paper " << cell(pt["paper_verdict"]) << ", Monte Carlo " << cell(pt["mc_verdict"]) << " -> "
                  << cell(pt["classification"]) << "\n";
      std::cout << "wrote " << (dir / "verify.csv").string() << ", verify.json, report.md, report.html\n";
      for (const auto& w : warnings) std::cerr << "covop verify: warning: " << w << "\n";
    }
  } catch (...) {
    if (parallel.size > 1) {
      // One rank failing would leave the others waiting in the gather: end them all.
      try {
        throw;
      } catch (const InputError& e) {
        std::cerr << "covop: " << e.field() << ": " << e.rule() << "\n";
        parallel_abort(parallel, 2);
      } catch (const std::exception& e) {
        std::cerr << "covop: internal error: " << e.what() << "\n";
        parallel_abort(parallel, 1);
      }
    }
    parallel_stop(parallel);
    throw;
  }
  parallel_stop(parallel);
}

}  // namespace

void register_verify(CLI::App& app, GlobalOptions& global) {
  auto o = std::make_shared<VerifyOptions>();
  auto* cmd = app.add_subcommand("verify", "check the exact and the paper's verdicts against Monte Carlo over a batch "
                                           "of systems and loss parameters (threads; MPI under mpirun)");
  cmd->add_option("batch", o->batch, "batch file (JSON): systems, sweeps, estimator, trajectories, steps, seed")->required();
  cmd->add_option("--threads", o->threads, "threads on this machine (default 1); results do not depend on it");
  cmd->add_option("--out", o->out, "output folder (default out/verify)");
  cmd->add_flag("--auto-steps", o->auto_steps,
                "extend each point's horizon to 3/|1 - rho_exact| steps (at most 20000) when the batch's is shorter");
  cmd->add_flag("--json", global.json, "JSON output (verify.json's content)");
  cmd->callback([o, &global] { run(*o, global); });
}

}  // namespace covop::app
