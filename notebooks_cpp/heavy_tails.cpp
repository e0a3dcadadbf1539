// heavy_tails: why a plain Monte Carlo mean of x_k^2 is the wrong tool for these loops,
// and what to use instead.
//
// The paper's scalar example: x+ = alpha x - b l x_hat + w with alpha = 3.3, b = 1, l = 2.9
// (closed loop c = alpha - b l = 0.4), sigma_w^2 = 1, sigma_0^2 = 4, Bernoulli losses p = 0.05.
// Given the switch sequence gamma, the conditional variance follows the Kesten recursion
//     s_{k+1} = a_{gamma_k} s_k + b_{gamma_k},   a_ON = c^2 (+ eta G),  a_OFF = alpha^2,
// and E x_k^2 = E s_k. The stationary law of s is heavy-tailed (Kesten 1973):
//     P(s > t) ~ t^{-kappa/2},    p |alpha|^kappa + (1-p) |c|^kappa = 1,
// so x = sqrt(s) z has tail index kappa = 2.417 < 4: E x^2 is finite but E x^4 is not, and
// the sample mean of x^2 has infinite variance. Its "standard error" means nothing, and it is
// usually biased low (the mass sits in rare long OFF runs that a finite sample misses), with
// upward spikes when one such run is hit.
//
// Three estimators of E x_K^2, K = 500, on the same budget (N paths of K steps, the same N):
//  * plain        sample paths through the real loop (core run_plain_ensemble): Gaussian
//                 noise, switches, the quantizer when C is finite;
//  * conditional  sample the switch sequences only and average s_K (conditional_estimate):
//                 the noise is integrated out, but s_K is itself heavy-tailed (index kappa/2);
//  * importance   the per-term estimator under the exponentially tilted chain
//                 T~_ij = a_i T_ij v_j / (rho v_i) (lyapunov::exponential_tilt,
//                 importance_estimate): the weighted products telescope to nearly constant
//                 values, so the estimate has a finite, small variance.
// Repeated over seeds, against the target:
//  * C = infinity: the exact E x_500^2 (lyapunov::scalar_model_second_moment at infinite
//    capacity: the exact second-moment recursion);
//  * C = 6 bits, ideal quantizer (the paper's example): the paper's quantization-noise model
//    (Lemmas 2-3, Theorem 4 part 2; a_ON = c^2 + eta G, b_ON = sigma_w^2 + G eps), which the
//    switch estimators sample exactly; the plain paths go through the real (ideal, unbounded)
//    quantizer, for which the model is an approximation.
// What the reader should see: importance on the target line for every seed; conditional and
// plain mostly below it with a few seeds far above; Hill estimates scattered around kappa.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "covop/core/simulator.hpp"
#include "covop/core/statistics.hpp"
#include "covop/core/switch_estimators.hpp"
#include "covop/core/switching.hpp"
#include "covop/lyapunov/paper.hpp"
#include "covop/lyapunov/tilt.hpp"
#include "notebook.hpp"

namespace {

using covop::Matrix;
namespace lyap = covop::lyapunov;

constexpr double kAlpha = 3.3, kB = 1.0, kL = 2.9, kNoise = 1.0, kInitial = 4.0, kP = 0.05;
constexpr double kEpsilon = 1e-6;
constexpr std::int64_t kSteps = 500;
const char* const kEstimators[] = {"plain", "conditional", "importance"};

struct Case {
  std::string label;
  double capacity_bits;
  std::string target_label;  // "exact" or "paper model"
};

/// Summary of one estimator over the seeds.
struct Spread {
  double min = 0, median = 0, max = 0, mean = 0;
};
Spread spread(std::vector<double> values) {
  Spread s;
  std::sort(values.begin(), values.end());
  s.min = values.front();
  s.max = values.back();
  s.median = covop::median(values);
  s.mean = covop::sample_mean(values);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  notebook::Notebook nb("heavy_tails", argc, argv);
  const auto start = std::chrono::steady_clock::now();
  const std::int64_t paths = nb.small() ? 10000 : 100000;
  const int seeds = nb.small() ? 6 : 16;
  // Results are bit-identical for any thread count (counter-based streams), so full mode
  // may use every core.
  const int threads = nb.small() ? 1 : std::max(1u, std::thread::hardware_concurrency());

  const covop::SwitchChain chain = covop::SwitchChain::bernoulli(kP);
  const std::vector<Case> cases = {{"C = infinity", std::numeric_limits<double>::infinity(), "exact"},
                                   {"C = 6 bits, ideal quantizer", 6.0, "paper model"}};
  const double kappa_exact = *lyap::scalar_exact::tail_index(kAlpha, kAlpha - kB * kL, kP);

  std::vector<std::vector<double>> estimate_rows, hill_rows, survival_rows;
  std::string md = "# Heavy tails: plain vs conditional vs importance estimators of E x_K^2\n\n";
  md += "The paper's scalar example (alpha = 3.3, b = 1, l = 2.9, closed loop c = 0.4, sigma_w^2 = 1, "
        "sigma_0^2 = 4), Bernoulli losses p = 0.05, K = " + std::to_string(kSteps) + " steps, N = " +
        std::to_string(paths) + " paths per estimator and seed (the same budget: N paths of K steps), " +
        std::to_string(seeds) + " seeds (1.." + std::to_string(seeds) + ").\n\n";
  md += "Kesten tail index (exact, lyapunov::scalar_exact::tail_index, p|alpha|^kappa + (1-p)|c|^kappa = 1): "
        "kappa = " + notebook::number(kappa_exact, 6) + " — E x^2 is finite, E x^4 is not.\n\n";

  for (std::size_t c = 0; c < cases.size(); ++c) {
    const Case& kase = cases[c];
    // The per-mode model of the switch estimators and its exact mean (exact at infinite
    // capacity; the paper's model at finite capacity).
    const covop::ScalarModeModel model =
        lyap::scalar_mode_model(kAlpha, kB, kL, kNoise, kInitial, kase.capacity_bits, kEpsilon);
    const double target = lyap::scalar_model_second_moment(model, chain, kSteps)[kSteps];
    const double fourth = lyap::fourth_moment_growth(chain, model.a);
    const double kappa = *lyap::markov_tail_index(chain, model.a);
    const lyap::TiltedChain tilt = lyap::exponential_tilt(chain, model.a);

    covop::SimulationConfig config;
    config.plant.A = Matrix::Constant(1, 1, kAlpha);
    config.plant.B = Matrix::Constant(1, 1, kB);
    config.plant.W = Matrix::Constant(1, 1, kNoise);
    config.plant.P0 = Matrix::Constant(1, 1, kInitial);
    config.L = Matrix::Constant(1, 1, kL);
    config.chain = chain;
    config.channel.capacity_bits = kase.capacity_bits;
    config.channel.epsilon = kEpsilon;
    config.quantizer = covop::QuantizerKind::kIdeal;
    config.trajectories = paths;
    config.steps = kSteps;
    config.threads = threads;
    config.record_steps = {kSteps};

    std::vector<std::vector<double>> estimates(3);
    std::vector<double> seconds(3, 0.0), ess, overflow;
    for (int seed = 1; seed <= seeds; ++seed) {
      // plain: sample paths through the real loop.
      config.seed = static_cast<std::uint64_t>(seed);
      const covop::PlainEnsembleResult plain = covop::run_plain_ensemble(config);
      // conditional and importance: switch sequences only, the same N and K.
      covop::SwitchSampling sampling;
      sampling.paths = paths;
      sampling.seed = static_cast<std::uint64_t>(seed);
      sampling.threads = threads;
      sampling.record_steps = {kSteps};
      const covop::SwitchEstimate conditional = covop::conditional_estimate(model, chain, sampling);
      const covop::SwitchEstimate importance =
          covop::importance_estimate(model, chain, tilt.chain, sampling, "exponential tilt, a = (a_ON, a_OFF)");

      const double values[3] = {plain.moments.back().mean, covop::sample_mean(conditional.samples.back()),
                                covop::sample_mean(importance.samples.back())};
      seconds[0] += plain.seconds;
      seconds[1] += conditional.seconds;
      seconds[2] += importance.seconds;
      ess.push_back(importance.effective_sample_size.back());
      overflow.push_back(plain.overflow_fraction);
      for (int e = 0; e < 3; ++e) {
        estimates[e].push_back(values[e]);
        // x position: estimator e, seeds spread over +-0.25 so that they do not overlap.
        const double x = e + 0.5 * ((seed - 1.0) / std::max(1, seeds - 1) - 0.5);
        estimate_rows.push_back({static_cast<double>(c), static_cast<double>(e), static_cast<double>(seed), x,
                                 values[e], target, values[e] / target});
      }
      // Tail indices: Hill of |x_K| from the plain paths (index kappa), Hill of s_K from the
      // conditional samples (index kappa/2, doubled to compare).
      const std::int64_t top = covop::default_hill_top(paths);
      const auto hill_s = covop::hill_tail_index(conditional.samples.back(), top);
      hill_rows.push_back({static_cast<double>(c), static_cast<double>(seed), plain.tail_index.value_or(0.0),
                           hill_s ? 2 * *hill_s : 0.0, kappa});
      // The empirical survival function of s_K (conditional samples), seed 1, C infinite.
      if (c == 0 && seed == 1) {
        std::vector<double> s = conditional.samples.back();
        std::sort(s.begin(), s.end(), std::greater<>());
        for (double rank = 1; rank <= static_cast<double>(s.size()); rank = std::max(rank + 1, std::floor(rank * 1.08)))
          survival_rows.push_back({s[static_cast<std::size_t>(rank) - 1], rank / static_cast<double>(s.size())});
      }
    }

    md += "## " + kase.label + " — target " + notebook::number(target, 6) + " (" + kase.target_label + ")\n\n";
    if (kase.target_label == "exact")
      md += "Target: the exact E x_500^2 from the second-moment recursion (lyapunov::scalar_model_second_moment, "
            "infinite capacity; the stationary value sigma_w^2/(1 - omega^2) = " +
            notebook::number(kNoise / (1 - (kP * kAlpha * kAlpha + (1 - kP) * 0.16)), 6) + ", exact).\n\n";
    else
      md += "Target: the paper's quantization-noise model (Lemmas 2-3 / Theorem 4 part 2, eta G = " +
            notebook::number(lyap::paper::eta(6) * lyap::paper::quant_weight(kB, kL), 4) +
            "), exact for the model that the conditional and importance estimators sample. The plain paths go "
            "through the real ideal (unbounded) quantizer, for which the model is an approximation; its hidden "
            "overflow beyond the 2^C cells (ignored by the paper) is " +
            notebook::number(100 * spread(overflow).mean, 3) + "% of transmitted steps (mean over seeds).\n\n";
    md += "| estimator | median / target | min / target | max / target | mean of seeds / target | wall s (all seeds) |\n"
          "|---|---|---|---|---|---|\n";
    for (int e = 0; e < 3; ++e) {
      const Spread s = spread(estimates[e]);
      md += std::string("| ") + kEstimators[e] + " | " + notebook::number(s.median / target, 5) + " | " +
            notebook::number(s.min / target, 5) + " | " + notebook::number(s.max / target, 5) + " | " +
            notebook::number(s.mean / target, 5) + " | " + notebook::number(seconds[e], 3) + " |\n";
    }
    const Spread imp = spread(estimates[2]);
    const double worst = std::max(std::abs(imp.min / target - 1), std::abs(imp.max / target - 1));
    md += "\nImportance: every seed within " + notebook::number(100 * worst, 3) + "% of the target (median estimate " +
          notebook::number(imp.median, 6) + "); effective sample size " + notebook::number(spread(ess).median, 5) +
          " of " + std::to_string(paths) + " (median over seeds); tilted P(OFF) = " +
          notebook::number(tilt.chain.off_after_on, 4) + " instead of " + notebook::number(kP, 3) + ". ";
    md += "rho(diag(a^2) T) = " + notebook::number(fourth, 5) + (fourth >= 1 ? " >= 1" : " < 1") +
          " (lyapunov::fourth_moment_growth): E s^2 = E x^4 / 3 is " + (fourth >= 1 ? "infinite" : "finite") +
          ", so the plain and conditional means have " + (fourth >= 1 ? "no finite variance" : "finite variance") +
          ". Kesten index of this model (" + kase.target_label + ", lyapunov::markov_tail_index): " + notebook::number(kappa, 6) + ".\n\n";
  }
  nb.csv("estimates.csv", "case,estimator,seed,x,estimate,target,estimate_over_target", estimate_rows);
  nb.csv("hill.csv", "case,seed,hill_plain_abs_x,hill_conditional_s_times_2,kappa_kesten", hill_rows);
  nb.csv("survival.csv", "s_K,empirical_survival", survival_rows);

  // Hill summary.
  for (std::size_t c = 0; c < cases.size(); ++c) {
    std::vector<double> plain_hill, cond_hill;
    double kappa_of_case = 0;
    for (const auto& row : hill_rows)
      if (row[0] == static_cast<double>(c)) {
        plain_hill.push_back(row[2]);
        cond_hill.push_back(row[3]);
        kappa_of_case = row[4];
      }
    const Spread ph = spread(plain_hill), ch = spread(cond_hill);
    md += "Hill tail index (" + cases[c].label + ", top " + std::to_string(covop::default_hill_top(paths)) +
          " order statistics): plain |x_K| median " + notebook::number(ph.median, 4) + " (range " +
          notebook::number(ph.min, 4) + " – " + notebook::number(ph.max, 4) + "), conditional 2 x Hill(s_K) median " +
          notebook::number(ch.median, 4) + " (range " + notebook::number(ch.min, 4) + " – " +
          notebook::number(ch.max, 4) + "), against Kesten's kappa = " + notebook::number(kappa_of_case, 5) +
          (c == 0 ? " (exact)" : " (paper model)") + ".\n\n";
  }

  // The reference slope -kappa/2 of the survival panel, drawn through the empirical point
  // where P(s_K > t) first reaches 1e-2.
  double anchor_t = 1, anchor_p = 1e-2;
  for (const auto& row : survival_rows)
    if (row[1] >= 1e-2) {
      anchor_t = row[0];
      anchor_p = row[1];
      break;
    }
  const std::string reference = "(x > " + notebook::number(anchor_t / 3, 6) + " ? " + notebook::number(anchor_p, 6) +
                                " * (x / " + notebook::number(anchor_t, 8) + ")**(-" +
                                notebook::number(kappa_exact / 2, 8) + ") : NaN) with lines lw 2 dt 2 lc rgb '#b2182b' "
                                "title 't^(-kappa/2), kappa/2 = " + notebook::number(kappa_exact / 2, 4) + " (exact)'";
  md += "The Hill estimate of s_K itself is biased here: with a_OFF = alpha^2 = 10.89 and a_ON tiny, s_K clusters near "
        "the values reached after j consecutive OFF steps (about 10.89^j), so its survival function is a staircase "
        "(lower right panel) whose slope is -kappa/2 only on average, and the top order statistics sit on a few stairs. "
        "The Gaussian factor in x = sqrt(s) z smooths the stairs, so Hill(|x_K|) scatters around kappa.\n\n";
  const std::string kappa_text = notebook::number(kappa_exact, 5);
  const std::string script =
      "set datafile separator ','\n"
      "set multiplot layout 2,2 title 'Heavy tails (paper example, p = 0.05, K = 500, N = " + std::to_string(paths) +
      " paths per estimator and seed)'\n"
      "set xtics ('plain' 0, 'conditional' 1, 'importance' 2)\n"
      "set xrange [-0.5:2.5]\nset grid ytics\nset ylabel 'estimate / target (log scale)'\nset key top right box opaque font ',9'\n"
      "set logscale y\nset yrange [0.6:8]\nset ytics (0.6, 0.7, 0.8, 0.9, 1, 1.1, 1.25, 1.5, 2, 3, 5, 8)\n"
      "set title 'C = infinity: target = exact E x_500^2 = " + notebook::number(estimate_rows.front()[5], 6) + "'\n"
      "plot 1 with lines lw 2 lc rgb '#b2182b' title 'exact', \\\n"
      "     'estimates.csv' skip 1 using ($1==0 ? $4 : NaN):7 with points pt 7 ps 0.9 lc rgb '#2166ac' title 'one seed'\n"
      "set title 'C = 6, ideal quantizer: target = paper model " +
      notebook::number(estimate_rows.back()[5], 6) + "'\n"
      "plot 1 with lines lw 2 lc rgb '#b2182b' title 'paper model (Theorem 4 part 2)', \\\n"
      "     'estimates.csv' skip 1 using ($1==1 ? $4 : NaN):7 with points pt 7 ps 0.9 lc rgb '#2166ac' title 'one seed'\n"
      "set title 'Hill tail index per seed vs Kesten kappa'\n"
      "unset logscale y\nset xtics auto\nset ytics auto\nset xrange [0.5:" + std::to_string(seeds) + ".5]\nset yrange [1.2:3.3]\nset xlabel 'seed'\n"
      "set ylabel 'tail index of |x|'\nset key top left horizontal maxcols 2 box opaque font ',9'\n"
      "plot " + kappa_text + " with lines lw 2 lc rgb '#b2182b' title 'Kesten kappa = " + kappa_text + " (exact)', \\\n"
      "     'hill.csv' skip 1 using ($1==0 ? $2 : NaN):3 with points pt 7 lc rgb '#2166ac' title 'plain, Hill(|x_K|), C = inf', \\\n"
      "     'hill.csv' skip 1 using ($1==1 ? $2+0.2 : NaN):3 with points pt 6 lc rgb '#2166ac' title 'plain, Hill(|x_K|), C = 6', \\\n"
      "     'hill.csv' skip 1 using ($1==0 ? $2 : NaN):4 with points pt 5 lc rgb '#1b7837' title 'conditional, 2 Hill(s_K), C = inf'\n"
      "set title 'The tail of s_K = sigma^2_{K|gamma} (conditional samples, seed 1, C = inf)'\n"
      "set logscale xy\nset xrange [*:*]\nset yrange [*:*]\nset format y '%g'\nset xlabel 's_K'\nset ylabel 'P(s_K > t), empirical'\n"
      "set key top right box opaque font ',9'\n"
      "plot 'survival.csv' skip 1 using 1:2 with points pt 7 ps 0.5 lc rgb '#1b7837' title 'empirical survival', \\\n"
      "     " + reference + "\n"
      "unset multiplot\n";
  nb.figure("heavy_tails", script, "1300,900");

  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  md += "Files: estimates.csv (case 0: C = infinity, 1: C = 6; estimator 0 plain, 1 conditional, 2 importance), "
        "hill.csv, survival.csv, heavy_tails.png/.svg.\n\n";
  md += "Run time: " + notebook::number(seconds, 3) + " s (" + (nb.small() ? "small" : "full") + " mode, " +
        std::to_string(threads) + " thread" + (threads > 1 ? "s" : "") + ").\n";
  nb.markdown(md);
  std::cout << md;
  return 0;
}
