// lqg_cost: the LQ cost of output feedback against the sensor link's loss probability —
// fixed-gain pairs (exact) against the separated LQG design (bounds).
//
// The plant x+ = A x + B u + w, y = C x + v with A = [[1.2, 1], [0, 1.1]] (two unstable
// modes), B = [0; 1], C = [1, 0], W = I, V = 0.1, Q = I, R = 1; the actuator link loses 10%
// of the commands (zero input), the sensor link a fraction p of the measurements.
//   - separated LQG with acknowledgements (TCP-like): the modified Riccati controller on the
//     time-varying Kalman filter; its cost is bounded, not computed (design/lqg.hpp): the
//     band [J_min, J_max]. J_min bounds the cost of every causal controller, with or without
//     acknowledgements (without them the controller knows less).
//   - the separated fixed pair: the same controller on the steady-state Kalman gain, its
//     exact cost on the loop's jump system, with and without acknowledgements;
//   - the designed fixed pair (design/output_feedback_design.hpp): (L, K) minimising that
//     exact cost, with and without acknowledgements.
// What the reader should see: the designed pairs never above the separated ones, the gap
// growing with p (the steady-state Kalman gain ignores the losses; without acknowledgements
// the separated pair loses stability near p = 0.21, the designed one holds to 0.45); every
// curve above J_min; with acknowledgements the designed pair exactly on J_max: the MARE's
// fixed point is the error covariance of the best time-invariant filter gain, so J_max is the
// cost of the best fixed pair (a check of the jump-system cost and of the optimiser at once).
#include <cmath>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include "covop/design/lqg.hpp"
#include "covop/design/output_feedback_design.hpp"
#include "notebook.hpp"

int main(int argc, char** argv) {
  notebook::Notebook nb("lqg_cost", argc, argv);
  using covop::Matrix;
  covop::design::OutputFeedbackDesignProblem p;
  p.A = Matrix{{1.2, 1.0}, {0.0, 1.1}};
  p.B = Matrix{{0.0}, {1.0}};
  p.C = Matrix{{1.0, 0.0}};
  p.W = Matrix::Identity(2, 2);
  p.V = Matrix::Constant(1, 1, 0.1);
  p.Q = Matrix::Identity(2, 2);
  p.R = Matrix::Identity(1, 1);
  p.network.actuator.loss = covop::LossSpec::bernoulli(0.1);
  p.max_evaluations = nb.small() ? 600 : 3000;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto value = [nan](const std::optional<double>& v) { return v ? *v : nan; };
  std::vector<std::vector<double>> rows;
  int checked = 0, failures = 0;
  const double step = nb.small() ? 0.1 : 0.025, last = 0.5;
  for (double loss = 0; loss <= last + 1e-12; loss += step) {
    p.network.sensor.loss = covop::LossSpec::bernoulli(loss);
    std::vector<double> row = {loss};
    const covop::design::SeparatedLqg lqg = covop::design::separated_lqg(
        covop::design::SeparatedLqgProblem{p.A, p.B, p.C, p.W, p.V, p.Q, p.R, loss, 0.1});
    row.push_back(value(lqg.cost_lower));
    row.push_back(value(lqg.cost_upper));
    for (const bool acknowledged : {true, false}) {
      p.network.acknowledged = acknowledged;
      const covop::design::OutputFeedbackDesign d = covop::design::design_output_feedback(p);
      row.push_back(value(d.separated.cost));
      row.push_back(d.found ? value(d.designed.cost) : nan);
      // The checks the figure stands for: a designed pair no worse than the separated one,
      // and no causal controller below J_min.
      if (d.found) {
        ++checked;
        if (d.separated.cost && *d.designed.cost > *d.separated.cost * (1 + 1e-9)) ++failures;
        if (lqg.cost_lower && *d.designed.cost < *lqg.cost_lower * (1 - 1e-9)) ++failures;
        if (acknowledged && lqg.cost_upper && std::abs(*d.designed.cost - *lqg.cost_upper) > 1e-6 * *lqg.cost_upper)
          ++failures;
      }
    }
    rows.push_back(row);
  }
  nb.csv("lqg_cost.csv",
         "sensor_loss,lqg_cost_lower,lqg_cost_upper,tcp_separated_pair,tcp_designed_pair,udp_separated_pair,"
         "udp_designed_pair",
         rows);
  const std::string script = R"(set datafile separator ','
set datafile missing 'nan'
set title 'Output feedback over lossy links: LQ cost against the sensor loss (actuator loss 0.1)'
set xlabel 'sensor loss probability p'
set ylabel 'average LQ cost lim E[x''Qx + u''Ru]'
set logscale y
set grid
set key top left box opaque font ',9'
plot 'lqg_cost.csv' skip 1 using 1:2:3 with filledcurves lc rgb '#deebf7' title 'separated LQG (TCP, time-varying Kalman): bounds', \
     '' skip 1 using 1:4 with linespoints pt 6 lc rgb '#2166ac' title 'separated fixed pair, TCP (exact)', \
     '' skip 1 using 1:5 with linespoints pt 7 lc rgb '#2166ac' title 'designed fixed pair, TCP (exact)', \
     '' skip 1 using 1:6 with linespoints pt 4 lc rgb '#b2182b' title 'separated fixed pair, UDP (exact)', \
     '' skip 1 using 1:7 with linespoints pt 5 lc rgb '#b2182b' title 'designed fixed pair, UDP (exact)')";
  nb.figure("lqg_cost", script);
  nb.markdown("# LQ cost of output feedback against the sensor loss\n\n"
              "A = [[1.2, 1], [0, 1.1]], B = [0; 1], C = [1, 0], W = I, V = 0.1, Q = I, R = 1, actuator loss 0.1. "
              "Designed fixed pairs against the separated ones, with and without acknowledgements, and the separated "
              "LQG design's cost bounds; " + std::to_string(checked) + " designed pairs checked, " +
              std::to_string(failures) + " above their separated pair, below J_min, or (acknowledged) off J_max by more than "
              "1e-6 relative.\n");
  std::cout << "lqg_cost: " << checked << " designed pairs, " << failures << " failed checks; files in " << nb.out()
            << "\n";
  return failures == 0 && checked > 0 ? 0 : 1;
}
