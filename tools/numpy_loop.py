#!/usr/bin/env python3
"""The paper's scalar loop written the obvious vectorised numpy way (the simulator benchmark's baseline).

x_{k+1} = (alpha if off else alpha - b l) x_k + w_k, switch off with probability p = 0.05
(Bernoulli), alpha = 3.3, alpha - b l = 0.4, w_k ~ N(0, 1); no quantizer (the same loop as
the last line of tools/bench_draws). 10^5 trajectories x 100 steps, vectorised over
trajectories, one numpy call chain per step. Prints trajectory-steps per second of the loop
alone (best of 5). Run: python3 tools/numpy_loop.py [--trajectories N] [--steps K]
"""
import argparse
import time

import numpy as np


def run(trajectories: int, steps: int, seed: int) -> float:
    p, alpha, alpha_closed = 0.05, 3.3, 0.4
    rng = np.random.default_rng(seed)
    x = np.zeros(trajectories)
    start = time.perf_counter()
    for _ in range(steps):
        w = rng.standard_normal(trajectories)
        off = rng.random(trajectories) < p
        x = np.where(off, alpha, alpha_closed) * x + w
    seconds = time.perf_counter() - start
    assert np.isfinite(x).all()
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectories", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=20240611)
    args = parser.parse_args()
    best = min(run(args.trajectories, args.steps, args.seed + r) for r in range(5))
    rate = args.trajectories * args.steps / best
    print(f"numpy {np.__version__}: {args.trajectories} x {args.steps} in {best:.4f} s: "
          f"{rate:.3g} trajectory-steps/s (one thread)")


if __name__ == "__main__":
    main()
