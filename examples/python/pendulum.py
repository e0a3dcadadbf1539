"""The pendulum of examples/pendulum-2x2.json from Python: its exact critical loss
probability, the stability region over both links, a loss-tolerant gain, and a Monte Carlo
check of the exact second moment. Run: PYTHONPATH=build/python python3 examples/python/pendulum.py"""
import os
import pathlib

import numpy as np

import covop

examples = pathlib.Path(os.environ.get("COVOP_EXAMPLES", pathlib.Path(__file__).resolve().parents[1]))
loop = covop.Loop.from_spec(examples / "pendulum-2x2.json")

# 1. The exact critical loss probability of the LQR gain (and the paper's sufficient bound).
result = covop.analyze(loop)
print(f"p* = {result.critical_p:.12f} (exact); the paper's Theorem 7: {result['bernoulli']['critical_p_paper']}")

# 2. The region over the sensor's and the actuator's loss probability (the actuator holds).
network = covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], sensor=covop.Bernoulli(0.1),
                     actuator=covop.Link(covop.Bernoulli(0.1), on_loss="hold"))
region = covop.region(network, "network.sensor.loss.p", "network.actuator.loss.p", grid=10)
print(f"region: mean-square stable at {int(region.stable.sum())} of {region.rho.size} grid points")

# 3. A gain that tolerates more loss (at most 10 times the optimal LQ cost).
tolerant = covop.design(loop, "max-loss-tolerance")
L = tolerant.matrix("gain", "L")
print(f"loss-tolerant gain L = {np.array2string(L, precision=6)}: p* = {tolerant['critical_p_exact']:.6f}")

# 4. Monte Carlo against the exact E||x_k||^2 at p = 0.3 with that gain.
check = covop.simulate(covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], L=L, sensor=covop.Bernoulli(0.3)),
                       estimator="importance", trajectories=20000, steps=100, seed=1)
final = check["final"]
print(f"k = {final['k']}: Monte Carlo {final['mean']:.4f} [{final['ci_low']:.4f}, {final['ci_high']:.4f}], "
      f"exact {check['theory_final']:.4f}")
