// finite_quantizer: the paper's quantizer with a finite number of cells.
//
// The paper's scalar example: x+ = alpha x - b l x_hat + w, alpha = 3.3, b = 1, l = 2.9,
// sigma_w^2 = 1, sigma_0^2 = 4, Bernoulli losses p = 0.05, C = 6 bits per channel use.
// When the observation arrives, x_hat = Q(x_k, Delta_k) is a uniform quantizer whose step
// follows Algorithm 1 (eta = 2 pi e / 2^(2C), G = b^2 l^2 / 12):
//     Delta_0^2 = eta sigma_0^2 + eps,
//     Delta_{k+1}^2 = Delta_k^2 [alpha^2 gamma_k + ((alpha - bl)^2 + eta G)(1 - gamma_k)] + eta sigma_w^2 + ...
// i.e. Delta_k^2 = eta sigma_k^2 + eps tracks the paper's model variance sigma_k^2, and the
// 2^C cells cover +-2^(C-1) Delta_k = +-sqrt(pi e / 2) sigma_k ~ +-2.07 sigma_k.
//
// Three quantizers (core simulator, QuantizerKind):
//  * ideal   unbounded cells (the paper's assumption); the overflow it hides, |x| beyond the
//            2^C cells' range, is counted but harmless;
//  * finite  2^C cells, saturating at the outer cells. Why it diverges: the range R_k =
//            2^(C-1) Delta_k ~ 2.07 sigma_k follows the *model* variance, not the path. A
//            transmitted state beyond it, r = |x_k| / R_k > 1, gets at most the input l R_k,
//            so |x_{k+1}| >= alpha |x_k| - l R_k, while the range shrinks to
//            R_{k+1} ~ |alpha - bl| R_k = 0.4 R_k: r_{k+1} >~ (3.3 r - 2.9) / 0.4, which is
//            > r exactly when r > 1. OFF steps scale x and R alike. So r = 1 is a repelling
//            fixed point (noise aside): a saturation that is not undone by the noise at once
//            runs away, and under the model ~3.9% of transmitted steps land beyond R.
//            The paper's own example is not stable with a real 6-bit quantizer;
//  * zoom    2^C - 1 cells and an overflow symbol (still C bits); on overflow u = 0 and Delta
//            is doubled (Brockett & Liberzon 2000) until the state is captured again.
// What the reader should see: ideal and zoom settle near the paper model's E x^2 = 3.3253;
// finite runs away on almost every path (median |x_k| exploding), and sample paths show it.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include "covop/core/simulator.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/tilt.hpp"
#include "notebook.hpp"

namespace {

using covop::Matrix;
using covop::QuantizerKind;
namespace lyap = covop::lyapunov;

constexpr double kAlpha = 3.3, kB = 1.0, kL = 2.9, kNoise = 1.0, kInitial = 4.0, kP = 0.05;
constexpr double kCapacity = 6.0, kEpsilon = 1e-6;
const QuantizerKind kKinds[] = {QuantizerKind::kIdeal, QuantizerKind::kFinite, QuantizerKind::kZoom};

covop::SimulationConfig paper_loop(QuantizerKind kind, std::int64_t paths, std::int64_t steps) {
  covop::SimulationConfig config;
  config.plant.A = Matrix::Constant(1, 1, kAlpha);
  config.plant.B = Matrix::Constant(1, 1, kB);
  config.plant.W = Matrix::Constant(1, 1, kNoise);
  config.plant.P0 = Matrix::Constant(1, 1, kInitial);
  config.L = Matrix::Constant(1, 1, kL);
  config.chain = covop::SwitchChain::bernoulli(kP);
  config.channel.capacity_bits = kCapacity;
  config.channel.epsilon = kEpsilon;
  config.quantizer = kind;
  config.trajectories = paths;
  config.steps = steps;
  config.seed = 1;
  return config;
}

/// Finite numbers for gnuplot (a frozen path can leave E x^2 at 1e300 or beyond).
double clip(double v) { return std::isfinite(v) ? std::min(v, 1e300) : 1e300; }

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("finite_quantizer", argc, argv);
  const auto start = std::chrono::steady_clock::now();
  const std::int64_t paths = nb.small() ? 10000 : 100000;
  const std::int64_t steps = 500;
  std::vector<std::int64_t> record;
  for (std::int64_t k = 5; k <= steps; k += 5) record.push_back(k);

  // The paper's model of E x_k^2 at C = 6 (Lemmas 2-3, exact for the model) and the exact
  // infinite-capacity E x_k^2, for reference.
  const auto model = lyap::scalar_mode_model(kAlpha, kB, kL, kNoise, kInitial, kCapacity, kEpsilon);
  const std::vector<double> paper_model =
      lyap::scalar_model_second_moment(model, covop::SwitchChain::bernoulli(kP), steps);
  const auto model_inf = lyap::scalar_mode_model(kAlpha, kB, kL, kNoise, kInitial,
                                                 std::numeric_limits<double>::infinity(), kEpsilon);
  const std::vector<double> exact_inf =
      lyap::scalar_model_second_moment(model_inf, covop::SwitchChain::bernoulli(kP), steps);

  // --- Ensembles, one per quantizer, the same paths (seed 1) for all three.
  std::vector<covop::PlainEnsembleResult> results;
  for (QuantizerKind kind : kKinds) {
    covop::SimulationConfig config = paper_loop(kind, paths, steps);
    config.record_steps = record;
    results.push_back(covop::run_plain_ensemble(config));
  }
  std::vector<std::vector<double>> moment_rows;
  for (std::size_t r = 0; r < record.size(); ++r) {
    std::vector<double> row = {static_cast<double>(record[r]), paper_model[record[r]], exact_inf[record[r]]};
    for (const auto& result : results) {
      row.push_back(clip(result.moments[r].mean));
      row.push_back(clip(result.moments[r].median));
      row.push_back(clip(result.moments[r].q95));
    }
    moment_rows.push_back(row);
  }
  nb.csv("moments.csv",
         "k,paper_model,exact_infinite_capacity,ideal_mean,ideal_median,ideal_q95,finite_mean,finite_median,finite_q95,"
         "zoom_mean,zoom_median,zoom_q95",
         moment_rows);

  // --- Divergence against the horizon: paths are prefixes of each other (draws depend on
  // (seed, t, k) only), so an ensemble of K steps is the first K steps of the 500-step one.
  std::vector<std::vector<double>> divergence_rows;
  for (std::int64_t horizon : {10, 25, 50, 100, 200, 350, 500}) {
    std::vector<double> row = {static_cast<double>(horizon)};
    for (QuantizerKind kind : kKinds) {
      covop::SimulationConfig config = paper_loop(kind, paths, horizon);
      config.record_steps = {horizon};
      const covop::PlainEnsembleResult r = covop::run_plain_ensemble(config);
      row.push_back(r.diverged_fraction);
      row.push_back(r.overflow_fraction);
    }
    divergence_rows.push_back(row);
  }
  nb.csv("divergence.csv",
         "K,ideal_diverged,ideal_overflow,finite_diverged,finite_overflow,zoom_diverged,zoom_overflow", divergence_rows);

  // --- Sample paths. The draws of trajectory t (noise and losses) depend on (seed, t) only,
  // so the same t under the three quantizers sees the same noise and the same losses: the
  // difference is the quantizer alone. Shown: the first trajectory the finite quantizer
  // loses, and the step at which it first passes the divergence threshold.
  const double threshold = results[0].divergence_threshold;
  std::uint64_t shown = 0;
  std::int64_t escape_step = steps;
  {
    const covop::SimulationConfig config = paper_loop(QuantizerKind::kFinite, 1, steps);
    for (std::uint64_t t = 0; t < 1000; ++t) {
      const covop::TrajectoryRecord rec = covop::simulate_trajectory(config, t);
      std::int64_t k = 0;
      while (k <= steps && std::abs(rec.x(0, k)) <= threshold) ++k;
      if (k <= steps) {
        shown = t;
        escape_step = k;
        break;
      }
    }
  }
  std::vector<std::vector<double>> path_rows;
  std::vector<std::int64_t> zoom_events;
  for (int q = 0; q < 3; ++q) {
    const covop::SimulationConfig config = paper_loop(kKinds[q], 1, steps);
    const covop::QuantizerLayout layout = covop::quantizer_layout(config);
    const covop::TrajectoryRecord rec = covop::simulate_trajectory(config, shown);
    zoom_events.push_back(rec.zoom_events);
    for (std::int64_t k = 0; k < steps; ++k)
      path_rows.push_back({static_cast<double>(q), static_cast<double>(k), rec.x(0, k),
                           std::max(std::abs(rec.x(0, k)), 1e-3), 0.5 * layout.cells_per_dimension * rec.delta[k],
                           static_cast<double>(rec.overflow[k]), static_cast<double>(rec.gamma[k])});
  }
  nb.csv("paths.csv", "quantizer,k,x,abs_x,covered_half_range,overflow,gamma_off", path_rows);

  // --- The figure.
  const std::string script = R"(set datafile separator ','
set multiplot layout 2,2 title 'The paper example (alpha = 3.3, l = 2.9, p = 0.05, C = 6 bits): ideal vs finite (saturating) vs zooming quantizer'
set logscale y
set format y '%.0e'
set grid
set xlabel 'step k'
set ylabel 'E x_k^2 (mean over paths)'
set yrange [0.1:1e12]
set key top right box opaque font ',9'
set title 'Second moment over time (finite leaves the chart)'
plot 'moments.csv' skip 1 using 1:2 with lines lw 3 lc rgb '#999999' title 'paper model (C = 6)', \
     'moments.csv' skip 1 using 1:4 with lines lw 2 lc rgb '#2166ac' title 'ideal (unbounded cells)', \
     'moments.csv' skip 1 using 1:7 with lines lw 2 lc rgb '#b2182b' title 'finite (2^C saturating cells)', \
     'moments.csv' skip 1 using 1:10 with lines lw 2 lc rgb '#1b7837' title 'zoom (2^C - 1 cells + overflow symbol)', \
     'moments.csv' skip 1 using 1:8 with lines lw 1 dt 2 lc rgb '#b2182b' title 'finite, median x_k^2', \
     'moments.csv' skip 1 using 1:5 with lines lw 1 dt 2 lc rgb '#2166ac' title 'ideal, median x_k^2', \
     'moments.csv' skip 1 using 1:11 with lines lw 1 dt 2 lc rgb '#1b7837' title 'zoom, median x_k^2'
set title 'Fraction of paths diverged (|x_K| > 2000 or frozen) at horizon K'
unset logscale y
set format y '%g'
set yrange [0:1.05]
set xlabel 'horizon K'
set ylabel 'fraction of paths'
set key center right box opaque font ',9'
plot 'divergence.csv' skip 1 using 1:2 with linespoints lw 2 pt 7 lc rgb '#2166ac' title 'ideal: diverged', \
     'divergence.csv' skip 1 using 1:4 with linespoints lw 2 pt 7 lc rgb '#b2182b' title 'finite: diverged', \
     'divergence.csv' skip 1 using 1:6 with linespoints lw 2 pt 7 lc rgb '#1b7837' title 'zoom: diverged', \
     'divergence.csv' skip 1 using 1:5 with linespoints lw 1 dt 2 pt 6 lc rgb '#b2182b' title 'finite: overflow / transmitted steps', \
     'divergence.csv' skip 1 using 1:3 with linespoints lw 1 dt 2 pt 6 lc rgb '#2166ac' title 'ideal: hidden overflow / transmitted'
set autoscale y
set logscale y
set format y '%.0e'
set xrange [0:XMAX]
set xlabel 'step k'
set ylabel '|x_k|'
set key top left box opaque font ',9'
set title 'Sample path TRAJ (the same noise and losses for every quantizer), until finite escapes'
plot 'paths.csv' skip 1 using ($1==1 ? $2 : NaN):4 with lines lw 2 lc rgb '#b2182b' title '|x_k|, finite', \
     'paths.csv' skip 1 using ($1==1 ? $2 : NaN):5 with lines lw 1 dt 2 lc rgb '#b2182b' title 'finite: covered range 2^(C-1) Delta_k', \
     'paths.csv' skip 1 using ($1==1 && $6==1 ? $2 : NaN):4 with points pt 7 ps 0.6 lc rgb '#b2182b' title 'finite: overflow (saturated)', \
     'paths.csv' skip 1 using ($1==0 ? $2 : NaN):4 with lines lw 1.5 lc rgb '#2166ac' title '|x_k|, ideal', \
     'paths.csv' skip 1 using ($1==2 ? $2 : NaN):4 with lines lw 1.5 lc rgb '#1b7837' title '|x_k|, zoom', \
     'paths.csv' skip 1 using ($1==0 && $7==1 ? $2 : NaN):(1.5e-3) with points pt 6 ps 0.6 lc rgb '#555555' title 'observation lost'
set xrange [0:500]
set title 'Sample path TRAJ over 500 steps: ideal and zoom stay bounded'
set yrange [1e-3:1e3]
plot 'paths.csv' skip 1 using ($1==0 ? $2 : NaN):4 with lines lw 1 lc rgb '#2166ac' title '|x_k|, ideal', \
     'paths.csv' skip 1 using ($1==2 ? $2 : NaN):4 with lines lw 1 lc rgb '#1b7837' title '|x_k|, zoom', \
     'paths.csv' skip 1 using ($1==2 && $6==1 ? $2 : NaN):4 with points pt 7 ps 0.5 lc rgb '#1b7837' title 'zoom: overflow symbol sent'
unset multiplot)";
  std::string figure = script;
  for (std::size_t at; (at = figure.find("XMAX")) != std::string::npos;)
    figure.replace(at, 4, std::to_string(std::min<std::int64_t>(steps, escape_step + 20)));
  for (std::size_t at; (at = figure.find("TRAJ")) != std::string::npos;) figure.replace(at, 4, std::to_string(shown));
  nb.figure("finite_quantizer", figure, "1300,900");

  // --- The report.
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::string md = "# Finite quantizers on the paper's example\n\n";
  md += "alpha = 3.3, b = 1, l = 2.9 (closed loop 0.4), sigma_w^2 = 1, sigma_0^2 = 4, Bernoulli p = 0.05, C = 6 bits, "
        "epsilon = 1e-6, Algorithm 1's step recursion; " + std::to_string(paths) + " paths x " + std::to_string(steps) +
        " steps, seed 1 (the same paths for every quantizer). All numbers below are measured by the core simulator "
        "(run_plain_ensemble) unless labelled otherwise.\n\n";
  md += "Theory beside them: the **paper model**'s E x_500^2 = " + notebook::number(paper_model[steps], 6) +
        " (Lemmas 2-3 / Theorem 4 part 2; the uniform-noise model of the ideal quantizer, lyapunov::scalar_model_second_moment), "
        "and the **exact** E x_500^2 = " + notebook::number(exact_inf[steps], 6) + " at infinite capacity. "
        "Theorem 4 (paper) says p < " + notebook::number(lyap::paper::theorem4_critical_p(kAlpha, kB, kL, kCapacity), 6) +
        " is stable at C = 6; it assumes the ideal quantizer.\n\n";
  md += "| quantizer | bits used | diverged paths (K = 500) | frozen paths | overflow / transmitted steps | mean x_500^2 | median x_500^2 | model check E[x^2/sigma^2] at 500 | Hill tail index of abs(x_500) |\n"
        "|---|---|---|---|---|---|---|---|---|\n";
  const char* names[] = {"ideal (unbounded, paper)", "finite (2^C saturating cells)", "zoom (2^C - 1 cells + overflow symbol)"};
  for (int q = 0; q < 3; ++q) {
    const covop::PlainEnsembleResult& r = results[q];
    // A diverged ensemble's moments are those of frozen paths (|x| ~ 1e150): not numbers to quote.
    const bool lost = r.diverged_fraction > 0.5;
    const std::string check = lost || r.model_check.empty() ? "-" : notebook::number(r.model_check.back().mean, 4);
    md += std::string("| ") + names[q] + " | " + notebook::number(r.bits_used, 4) + " | " +
          notebook::number(100 * r.diverged_fraction, 4) + "% | " + std::to_string(r.frozen_paths) + " | " +
          notebook::number(100 * r.overflow_fraction, 4) + "% | " +
          (lost ? std::string("diverged") : notebook::number(r.moments.back().mean, 5)) + " | " +
          (lost ? std::string("diverged") : notebook::number(r.moments.back().median, 5)) + " | " + check + " | " +
          (r.tail_index && r.diverged_fraction < 0.5 ? notebook::number(*r.tail_index, 4) : std::string("-")) + " |\n";
  }
  md += "\nOverflow for the ideal quantizer is the hidden overflow (a state beyond the 2^C cells that the unbounded "
        "quantizer still encodes); for finite it saturates; for zoom it sends the overflow symbol, applies u = 0 and "
        "doubles Delta. Diverged: |x_K| > " + notebook::number(results[0].divergence_threshold, 4) +
        " or frozen (|x| > 1e150). The means are heavy-tailed (see the heavy_tails notebook): read the medians too. "
        "Sample path " + std::to_string(shown) + " (the first the finite quantizer loses) passes |x| = " +
        notebook::number(threshold, 4) + " at step " + std::to_string(escape_step) + " with the finite quantizer; "
        "with the same noise and losses the zoom quantizer sends the overflow symbol " + std::to_string(zoom_events[2]) +
        " times in 500 steps and stays bounded.\n\n";
  md += "Zoom keeps every path (0% diverged) at the same 6 bits, but an overflow is a lost step at the worst moment "
        "(the state is already large): its measured mean x_500^2 is " + notebook::number(results[2].moments.back().mean, 4) +
        " against the ideal quantizer's " + notebook::number(results[0].moments.back().mean, 4) +
        " (both heavy-tailed sample means; medians " + notebook::number(results[2].moments.back().median, 4) + " and " +
        notebook::number(results[0].moments.back().median, 4) + "). The finite quantizer's overflow fraction counts live "
        "paths only (a frozen path stops counting; counting every step of every path gives the 82-84% of docs/theory.md §2.3).\n\n";
  for (const std::string& w : results[1].warnings) md += "Simulator warning (finite): " + w + "\n\n";
  md += "Diverged fraction against the horizon K (measured): ";
  for (const auto& row : divergence_rows)
    md += "K = " + notebook::number(row[0], 4) + ": ideal " + notebook::number(100 * row[1], 3) + "%, finite " +
          notebook::number(100 * row[3], 3) + "%, zoom " + notebook::number(100 * row[5], 3) + "%; ";
  md += "\n\nFiles: moments.csv, divergence.csv, paths.csv, finite_quantizer.png/.svg.\n\n";
  md += "Run time: " + notebook::number(seconds, 3) + " s (" + (nb.small() ? "small" : "full") + " mode).\n";
  nb.markdown(md);
  std::cout << md;
  return 0;
}
