// kalman_bounds: the Kalman filter with intermittent observations, its bounds and its
// Monte Carlo.
//
// The plant x+ = a x + w, y = c x + v (a = 1.5, c = 1, W = V = 1) sends y over a link that
// delivers it with probability lambda. The filter's error covariance follows the random
// Riccati recursion P+ = a^2 P + W - gamma a^2 P^2 c^2 / (c^2 P + V), gamma ~
// Bernoulli(lambda), whose mean obeys no linear equation (Sinopoli et al., IEEE TAC 2004).
// covop bounds it (design/estimation.hpp):
//   - below lambda_min = 1 - 1/a^2 (= 5/9 here) E[P_k] diverges; above the MARE's critical
//     value it stays bounded (for a scalar plant both are 5/9: lambda_c is exact);
//   - for lambda above them, S <= lim E[P_k] <= X with S = W / (1 - (1 - lambda) a^2) and X
//     the positive root of the MARE's quadratic.
// The figure puts the Monte Carlo mean of P_k at a large k, with its interval and its
// median, between the two bounds over lambda; where (1 - lambda) a^4 >= 1 the second moment
// of P_k is infinite, so the mean's interval is not to be trusted there (drawn dashed).
//
// What the reader should see: the Monte Carlo mean inside the band, near its top for
// lambda close to lambda_c, and the median far below the mean where the tail is heavy.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include "covop/core/network.hpp"
#include "covop/design/estimation.hpp"
#include "notebook.hpp"

int main(int argc, char** argv) {
  notebook::Notebook nb("kalman_bounds", argc, argv);
  using covop::Matrix;
  const Matrix A = Matrix::Constant(1, 1, 1.5), C = Matrix::Constant(1, 1, 1.0), I = Matrix::Identity(1, 1);
  const covop::design::CriticalArrival critical = covop::design::critical_arrival_probability(A, C);
  const int paths = nb.small() ? 4000 : 40000, steps = nb.small() ? 200 : 400;
  std::vector<std::vector<double>> rows;
  int inside = 0, points = 0;
  for (double lambda = 0.58; lambda <= 0.99 + 1e-12; lambda += 0.01) {
    const covop::design::ExpectedCovarianceBounds b = covop::design::expected_covariance_bounds(A, C, I, I, lambda);
    if (!b.lower || !b.upper) continue;
    const double lower = (*b.lower)(0, 0), upper = (*b.upper)(0, 0);
    const covop::SwitchProcess arrivals = covop::SwitchProcess::bernoulli(1 - lambda);
    const covop::design::RiccatiMonteCarlo mc =
        covop::design::random_riccati_monte_carlo(A, C, I, I, I, arrivals, steps, paths, 7, 2, {steps}, upper);
    const bool heavy = covop::design::riccati_second_moment_infinite(A, arrivals);
    const double mean = mc.mean.back(), se = mc.standard_error.back();
    rows.push_back({lambda, lower, upper, mean, mean - 1.96 * se, mean + 1.96 * se, mc.median.back(),
                    mc.exceedance.back(), heavy ? 1.0 : 0.0});
    // Where E[P_k^2] is infinite the mean converges slowly (and from below near lambda_c):
    // only the other points are held to the band.
    if (!heavy) {
      ++points;
      if (mean >= lower && mean <= upper) ++inside;
    }
  }
  nb.csv("kalman_bounds.csv", "lambda,lower_bound,upper_bound,mc_mean,mc_ci_low,mc_ci_high,mc_median,exceedance,heavy_tail",
         rows);
  const std::string script = R"(set datafile separator ','
set title 'Kalman filter with intermittent observations (a = 1.5, c = 1, W = V = 1): lim E[P_k] and its bounds'
set xlabel 'arrival probability lambda'
set ylabel 'P_k (error covariance)'
set logscale y
set grid
set key top right box opaque font ',9'
set arrow 1 from )" + notebook::number(critical.lower) + R"(, graph 0 to )" + notebook::number(critical.lower) +
                             R"(, graph 1 nohead dt 3 lc rgb '#b2182b'
set label 1 'lambda_c = 1 - 1/a^2' at )" + notebook::number(critical.lower + 0.005) + R"(, graph 0.9 font ',9' tc rgb '#b2182b'
plot 'kalman_bounds.csv' skip 1 using 1:2:3 with filledcurves lc rgb '#deebf7' title 'bounds: S <= lim E[P_k] <= X (MARE)', \
     '' skip 1 using 1:($9 == 1 ? $4 : NaN):5:6 with yerrorbars pt 6 lc rgb '#999999' title 'Monte Carlo mean, E[P^2] infinite (interval untrusted)', \
     '' skip 1 using 1:($9 == 0 ? $4 : NaN):5:6 with yerrorbars pt 7 lc rgb '#2166ac' title 'Monte Carlo mean, 95% interval', \
     '' skip 1 using 1:7 with linespoints pt 4 ps 0.6 lc rgb '#1b7837' title 'Monte Carlo median')";
  nb.figure("kalman_bounds", script);
  nb.markdown("# Kalman filtering with intermittent observations\n\n"
              "a = 1.5, c = 1, W = V = 1. lambda_c: lower bound " + notebook::number(critical.lower) +
              ", MARE bound " + notebook::number(critical.upper) + " (bracket [" +
              notebook::number(critical.upper_bracket.first) + ", " + notebook::number(critical.upper_bracket.second) +
              "]), exact " + (critical.exact ? notebook::number(*critical.exact) + " (" + critical.theorem + ")" : "unknown") +
              ".\n\nThe Monte Carlo mean of P_" + std::to_string(steps) + " (" + std::to_string(paths) +
              " paths) lies between the bounds at " + std::to_string(inside) + " of the " + std::to_string(points) +
              " arrival probabilities where E[P_k^2] is finite ((1 - lambda) a^4 < 1).\n");
  std::cout << "kalman_bounds: mean inside the bounds at " << inside << " of " << points
            << " lambdas with a finite second moment; files in "
            << nb.out() << "\n";
  return inside == points ? 0 : 1;
}
