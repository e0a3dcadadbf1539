"""Plotting helpers on matplotlib (Debian python3-matplotlib), imported only when used:
`covop.plot.region(r)`, `covop.plot.simulation(result)`, `covop.plot.critical_curve(...)`.
Each draws on `ax` (a new figure's axes when None) and returns the axes."""
from __future__ import annotations

from typing import Optional

import numpy as np

try:
    import matplotlib.pyplot as plt
except ImportError as exc:  # pragma: no cover - depends on the machine
    raise ImportError("covop.plot needs matplotlib (Debian: apt-get install python3-matplotlib)") from exc


def _axes(ax):
    if ax is None:
        _, ax = plt.subplots()
    return ax


def region(r, ax=None, title: Optional[str] = None):
    """A covop.Region: log10 rho as an image (blue stable, red unstable) with the rho = 1
    contour for two parameters; rho against the parameter for one."""
    ax = _axes(ax)
    if r.y is None:
        ax.semilogy(r.grid, r.rho[:, 0], color="#2166ac")
        ax.axhline(1.0, color="#b2182b", linestyle="--", linewidth=1)
        ax.set_xlabel(r.x)
        ax.set_ylabel("rho (exact second-moment operator)")
    else:
        values = np.log10(np.clip(r.rho.T, 1e-300, None))
        extreme = max(0.1, min(3.0, float(np.nanmax(np.abs(values)))))
        image = ax.imshow(values, origin="lower", extent=(0, 1, 0, 1), cmap="RdBu_r", vmin=-extreme, vmax=extreme,
                          aspect="equal")
        ax.contour(r.grid, r.grid, r.rho.T, levels=[1.0], colors="black", linewidths=1)
        ax.figure.colorbar(image, ax=ax, label="log10 rho (below 0: mean-square stable)")
        ax.set_xlabel(r.x)
        ax.set_ylabel(r.y)
    ax.set_title(title or "exact mean-square stability")
    return ax


def simulation(result, ax=None, title: Optional[str] = None):
    """A covop.simulate result: the Monte Carlo estimate of E||x_k||^2 with its 95% interval
    against the theory (exact, or the paper's model), on a log scale."""
    ax = _axes(ax)
    rows = result["moments"]
    k = np.array([row["k"] for row in rows], dtype=float)

    def column(key):
        return np.array([np.nan if row[key] is None else row[key] for row in rows], dtype=float)

    ax.fill_between(k, column("ci_low"), column("ci_high"), color="#c6dbef", label="95% interval")
    ax.plot(k, column("estimate"), "o-", color="#2166ac", label=f"Monte Carlo ({result['estimator']})")
    if result["theory"] is not None:
        ax.plot(k, column("theory"), "--", color="#b2182b", label=f"theory ({result['theory']})")
    ax.set_yscale("log")
    ax.set_xlabel("step k")
    ax.set_ylabel("E ||x_k||^2")
    ax.legend()
    ax.set_title(title or "Monte Carlo against the theory")
    return ax


def critical_curve(parameters, critical, ax=None, xlabel: str = "parameter", title: Optional[str] = None):
    """Critical loss probabilities against a design parameter (e.g. the capacity in bits, or
    a gain scale): `parameters` and `critical` as sequences of the same length."""
    ax = _axes(ax)
    ax.plot(np.asarray(parameters, dtype=float), np.asarray(critical, dtype=float), "o-", color="#2166ac")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("critical loss probability (exact)")
    ax.set_ylim(0, 1)
    ax.set_title(title or "critical loss probability")
    return ax
