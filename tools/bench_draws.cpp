// Benchmark of the simulator's draw kernel (core/src/draws.cpp) on one thread:
//  1. step-draws per second: one N(0,1) normal + one switch uniform per trajectory-step
//     (normals_per_step = 1, the scalar plant), lanes = 64, on every instruction-set path
//     the CPU offers;
//  2. normals per second with normals_per_step = 2 (both Box-Muller outputs used), and
//     step-draws per second of the pair layout (draw_pair_block: 2 steps per call);
//  3. the paper's scalar loop x_{k+1} = (off ? alpha : alpha - b l) x_k + w_k (Bernoulli
//     p = 0.05, alpha = 3.3, alpha - b l = 0.4; no quantizer) over 10^5 trajectories x 100
//     steps in lane blocks of 64 — the same loop as tools/numpy_loop.py.
// Build and run: see tools/README.md.
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "covop/core/draws.hpp"

namespace {

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Best of `repeats` timings of `work()`, in seconds.
template <class Work>
double best_time(int repeats, Work work) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    work();
    best = std::min(best, seconds_since(start));
  }
  return best;
}

}  // namespace

int main() {
  using covop::internal::DrawKernelPath;
  constexpr int kLanes = 64;
  constexpr std::uint64_t kSeed = 20240611;
  std::vector<double> normals(2 * kLanes), uniforms(kLanes);
  double sink = 0;

  std::printf("selected path: %s\n", to_string(covop::internal::draw_kernel_path_selected()));
  for (auto path : {DrawKernelPath::baseline, DrawKernelPath::avx2, DrawKernelPath::avx512}) {
    if (!covop::internal::draw_kernel_path_supported(path)) continue;
    for (int normals_per_step : {1, 2}) {
      constexpr int kCalls = 200000;  // 1.28e7 lane-steps
      const double t = best_time(5, [&] {
        for (int c = 0; c < kCalls; ++c) {
          covop::internal::draw_step_block_on(path, kSeed, static_cast<std::uint64_t>(c) * kLanes,
                                              kLanes, 7, normals_per_step, normals.data(),
                                              uniforms.data());
          sink += normals[3] + uniforms[5];
        }
      });
      const double lane_steps = double(kCalls) * kLanes;
      std::printf("%-8s normals_per_step=%d: %.3g step-draws/s (%.3g normals/s, %.2f ns per lane-step)\n",
                  to_string(path), normals_per_step, lane_steps / t,
                  lane_steps * normals_per_step / t, 1e9 * t / lane_steps);
    }
    // Pair layout (draw_pair_block): one call covers two steps of each lane.
    std::vector<double> pair_normals(2 * kLanes), pair_uniforms(2 * kLanes);
    constexpr int kPairCalls = 100000;  // 1.28e7 lane-steps
    const double t = best_time(5, [&] {
      for (int c = 0; c < kPairCalls; ++c) {
        covop::internal::draw_pair_block_on(path, kSeed, static_cast<std::uint64_t>(c) * kLanes,
                                            kLanes, 7, pair_normals.data(), pair_uniforms.data());
        sink += pair_normals[3] + pair_uniforms[5];
      }
    });
    const double lane_steps = 2.0 * kPairCalls * kLanes;
    std::printf("%-8s pair layout:          %.3g step-draws/s (%.2f ns per lane-step)\n",
                to_string(path), lane_steps / t, 1e9 * t / lane_steps);
  }

  // The paper's scalar loop through the public entry (selected path).
  constexpr int kTrajectories = 100000;
  constexpr int kSteps = 100;
  constexpr double kP = 0.05, kAlpha = 3.3, kAlphaClosed = 0.4;
  std::vector<double> x(kLanes);
  const double t = best_time(5, [&] {
    for (int first = 0; first < kTrajectories; first += kLanes) {
      const int lanes = std::min(kLanes, kTrajectories - first);
      std::fill(x.begin(), x.end(), 0.0);
      for (int k = 0; k < kSteps; ++k) {
        covop::draw_step_block(kSeed, static_cast<std::uint64_t>(first), lanes,
                               static_cast<std::uint64_t>(k), 1, normals.data(), uniforms.data());
        for (int lane = 0; lane < lanes; ++lane)
          x[lane] = (uniforms[lane] < kP ? kAlpha : kAlphaClosed) * x[lane] + normals[lane];
      }
      for (int lane = 0; lane < lanes; ++lane) sink += x[lane] * x[lane];
    }
  });
  const double trajectory_steps = double(kTrajectories) * kSteps;
  std::printf("scalar loop (1e5 x 100, no quantizer): %.3g trajectory-steps/s\n",
              trajectory_steps / t);
  return sink == 42.0;  // keep `sink` alive
}
