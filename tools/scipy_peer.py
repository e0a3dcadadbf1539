#!/usr/bin/env python3
"""What a scipy user writes for the exact Bernoulli analysis, on covop's seeded problem.

Reads the JSON that `covop bench analyze --n N --export-problem FILE` writes (A, the
closed loop G = A - B L, p) and computes, the obvious scipy way:
  * rho(T_p), T_p(X) = p A X A^T + (1 - p) G X G^T, with ARPACK (scipy.sparse.linalg.eigs,
    k = 1, largest magnitude) on a matrix-free LinearOperator over vec(X) (n^2 unknowns);
  * p* by brentq on f(s) = rho(T_s) - 1 over [0, 1] (rho(T_0) = rho(G)^2 < 1 and
    rho(T_1) = rho(A)^2 > 1 for the benchmark's problem; brentq finds one crossing, which
    is p* when the admissible set is one interval, as covop reports for these seeds).
Prints the times and values beside covop's (from the same file): best and median of
--repeat runs (covop's bench reports medians).
Needs Debian's python3-scipy (run with /usr/bin/python3 if another python3 is first on
PATH); single-threaded BLAS keeps the comparison fair on a shared machine:
  OPENBLAS_NUM_THREADS=1 /usr/bin/python3 tools/scipy_peer.py FILE [--repeat R] [--json]
"""
import argparse
import json
import time

import numpy as np
import scipy.optimize
import scipy.sparse.linalg as sla


def rho(A: np.ndarray, G: np.ndarray, s: float) -> float:
    n = A.shape[0]

    def matvec(v):
        X = v.reshape(n, n)
        return (s * A @ X @ A.T + (1.0 - s) * G @ X @ G.T).ravel()

    op = sla.LinearOperator((n * n, n * n), matvec=matvec, dtype=float)
    value = sla.eigs(op, k=1, which="LM", tol=1e-12, return_eigenvectors=False)
    return float(np.abs(value[0]))


def timed(repeat: int, f):
    """(best, median) seconds over `repeat` runs, and the value. covop's bench reports
    medians: compare median with median on a shared machine."""
    times, value = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        value = f()
        times.append(time.perf_counter() - start)
    times.sort()
    return times[0], times[len(times) // 2], value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problem", help="JSON written by covop bench analyze --export-problem")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with open(args.problem) as f:
        problem = json.load(f)
    A = np.array(problem["A"], dtype=float)
    G = np.array(problem["G"], dtype=float)
    p = float(problem["p"])
    rho_seconds, rho_median, rho_value = timed(args.repeat, lambda: rho(A, G, p))
    crit_seconds, crit_median, crit_value = timed(
        args.repeat, lambda: scipy.optimize.brentq(lambda s: rho(A, G, s) - 1.0, 0.0, 1.0, xtol=1e-14))
    out = {
        "n": problem["n"],
        "scipy": {"spectral_radius": rho_value, "spectral_radius_seconds": rho_seconds,
                  "spectral_radius_median_seconds": rho_median,
                  "critical_p": crit_value, "critical_p_seconds": crit_seconds,
                  "critical_p_median_seconds": crit_median},
        "covop": problem.get("covop", {}),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"scipy peer, n = {problem['n']}, p = {p}")
        print(f"  ARPACK rho(T_p)   {rho_seconds:10.4f} s (median {rho_median:.4f} s)   rho = {rho_value:.12g}")
        print(f"  brentq p*         {crit_seconds:10.4f} s (median {crit_median:.4f} s)   p*  = {crit_value:.12g}")
        c = problem.get("covop", {})
        if c:
            print(f"  covop             rho = {c.get('spectral_radius')!r:>20}, p* = {c.get('critical_p')!r}")


if __name__ == "__main__":
    main()
