"""covop from Python: exact mean-square stability, gain design and Monte Carlo checks for
control loops over lossy, rate-limited links.

The package is a thin layer on covop's C++ libraries (the compiled module ``covop._covop``):
a :class:`Loop` is a spec (the JSON document the command-line program reads, docs/spec.md)
held as a dict, and every function returns what ``covop <command> --json`` prints, as a
result object whose ``to_dict()`` has the same keys and the same numbers. Arrays go in as
anything numpy accepts (float64 after conversion; a wrong dtype or shape is an
:class:`InputError`) and come out as new numpy arrays. The computations release the GIL.

Example (the pendulum of examples/pendulum-2x2.json)::

    import covop
    loop = covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], sensor=covop.Bernoulli(0.1))
    result = covop.analyze(loop)
    result.critical_p          # 0.413218139362, the exact critical loss probability
"""
from __future__ import annotations

import copy
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence, Union

import numpy as np

from . import _covop
from ._covop import InputError


def __getattr__(name: str):
    """covop.plot is imported on first use, so matplotlib is needed only for plotting."""
    if name == "plot":
        import importlib
        return importlib.import_module(".plot", __name__)
    raise AttributeError(f"module 'covop' has no attribute {name!r}")

__version__ = _covop.__version__

__all__ = [
    "InputError", "Bernoulli", "Markov", "GilbertElliott", "Chain", "Link", "FixedGain", "Loop",
    "Result", "analyze", "critical_loss_probability", "spectral_radius", "steady_state_covariance",
    "region", "design", "simulate", "verify", "dlqr", "dare",
]


def _error(field_name: str, rule: str) -> InputError:
    """An InputError as the C++ side raises it: message "field: rule", .field, .rule."""
    error = InputError(f"{field_name}: {rule}")
    error.field = field_name
    error.rule = rule
    return error


def _matrix(value: Any, field_name: str, *, rows: Optional[int] = None, cols: Optional[int] = None) -> np.ndarray:
    """A real finite matrix (a scalar is 1 x 1, a flat vector a column); InputError otherwise."""
    if isinstance(value, (str, bytes)):
        raise _error(field_name, f"expected a real matrix, got a string")
    try:
        array = np.asarray(value)
    except Exception as exc:  # ragged nested lists, objects numpy cannot read
        raise _error(field_name, f"expected a real matrix ({exc})") from None
    if array.dtype.kind == "c":
        raise _error(field_name, "expected real numbers, got a complex array")
    if array.dtype.kind not in "biuf":
        raise _error(field_name, f"expected real numbers, got an array of dtype {array.dtype}")
    array = array.astype(np.float64, copy=False)
    if array.ndim == 0:
        array = array.reshape(1, 1)
    elif array.ndim == 1:
        array = array.reshape(-1, 1)
    elif array.ndim != 2:
        raise _error(field_name, f"expected a matrix (2 dimensions), got {array.ndim} dimensions")
    if array.size == 0:
        raise _error(field_name, "expected a non-empty matrix")
    if not np.all(np.isfinite(array)):
        raise _error(field_name, "expected finite numbers (no nan or inf)")
    if rows is not None and array.shape[0] != rows:
        raise _error(field_name, f"expected {rows} rows, got {array.shape[0]} (shape {array.shape})")
    if cols is not None and array.shape[1] != cols:
        raise _error(field_name, f"expected {cols} columns, got {array.shape[1]} (shape {array.shape})")
    return array


def _rows(array: np.ndarray) -> list:
    return array.tolist()


def _probability(value: Any, field_name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise _error(field_name, f"expected a probability, got {value!r}") from None
    if not (0.0 <= v <= 1.0):
        raise _error(field_name, f"must be in [0, 1], got {v}")
    return v


# ---- loss models ----------------------------------------------------------------------

@dataclass(frozen=True)
class Bernoulli:
    """i.i.d. losses: each packet is lost with probability p."""
    p: float

    def to_spec(self) -> dict:
        return {"model": "bernoulli", "p": _probability(self.p, "loss.p")}


@dataclass(frozen=True)
class Markov:
    """The two-state chain over (ON, OFF): p = P(ON -> OFF), q = P(OFF -> ON); pi0 = P(the
    first packet is lost), default the stationary p / (p + q)."""
    p: float
    q: float
    pi0: Optional[float] = None

    def to_spec(self) -> dict:
        out = {"model": "markov", "p": _probability(self.p, "loss.p"), "q": _probability(self.q, "loss.q")}
        if self.pi0 is not None:
            out["pi0"] = _probability(self.pi0, "loss.pi0")
        return out


@dataclass(frozen=True)
class GilbertElliott:
    """Two channel states (good, bad): p = P(good -> bad), q = P(bad -> good), packets lost
    with probability loss_good / loss_bad in the current state."""
    p: float
    q: float
    loss_good: float = 0.0
    loss_bad: float = 1.0
    pi0: Optional[float] = None

    def to_spec(self) -> dict:
        out = {"model": "gilbert-elliott", "p": _probability(self.p, "loss.p"), "q": _probability(self.q, "loss.q"),
               "loss_good": _probability(self.loss_good, "loss.loss_good"),
               "loss_bad": _probability(self.loss_bad, "loss.loss_bad")}
        if self.pi0 is not None:
            out["pi0"] = _probability(self.pi0, "loss.pi0")
        return out


@dataclass(frozen=True)
class Chain:
    """Any finite chain: a row-stochastic transition matrix, a loss probability per state and
    (optionally) the distribution of the first state (default: stationary)."""
    transition: Any
    loss: Any
    initial: Any = None

    def to_spec(self) -> dict:
        T = _matrix(self.transition, "loss.transition")
        loss = _matrix(self.loss, "loss.loss", rows=T.shape[0], cols=1)
        out = {"model": "chain", "transition": _rows(T), "loss": loss[:, 0].tolist()}
        if self.initial is not None:
            out["initial"] = _matrix(self.initial, "loss.initial", rows=T.shape[0], cols=1)[:, 0].tolist()
        else:  # the stationary distribution: the left eigenvector of T for eigenvalue 1
            values, vectors = np.linalg.eig(T.T)
            pi = np.abs(np.real(vectors[:, int(np.argmin(np.abs(values - 1)))]))
            out["initial"] = (pi / pi.sum()).tolist()
        return out


LossModel = Union[Bernoulli, Markov, GilbertElliott, Chain]


@dataclass(frozen=True)
class Link:
    """A link of the network: its loss model and what the receiver does with a lost packet
    ("zero", "hold", or for the sensor link "predict")."""
    loss: LossModel
    on_loss: str = "zero"

    def to_spec(self) -> dict:
        return {"loss": _loss_spec(self.loss, "loss"), "on_loss": self.on_loss}


@dataclass(frozen=True)
class FixedGain:
    """A fixed-gain estimator: the corrector gain K (n x p), or "kalman" for the steady-state
    Kalman gain of (A, C, W, V) without losses."""
    K: Any = "kalman"

    def to_spec(self) -> dict:
        if isinstance(self.K, str):
            return {"type": "fixed-gain", "K": self.K}
        return {"type": "fixed-gain", "K": _rows(_matrix(self.K, "estimator.K"))}


def _loss_spec(loss: Any, field_name: str) -> dict:
    if isinstance(loss, (Bernoulli, Markov, GilbertElliott, Chain)):
        return loss.to_spec()
    if isinstance(loss, dict):
        return copy.deepcopy(loss)
    if isinstance(loss, (int, float)) and not isinstance(loss, bool):
        return Bernoulli(float(loss)).to_spec()
    raise _error(field_name, f"expected covop.Bernoulli, Markov, GilbertElliott, Chain or a dict, got {type(loss).__name__}")


def _link_spec(link: Any, field_name: str) -> dict:
    if isinstance(link, Link):
        return link.to_spec()
    if isinstance(link, dict) and "loss" in link:
        return copy.deepcopy(link)
    return {"loss": _loss_spec(link, field_name + ".loss"), "on_loss": "zero"}


# ---- the loop -------------------------------------------------------------------------

class Loop:
    """A control loop: the plant x+ = A x + B u + w (y = C x + v), its gain, the links and
    the channel — one covop spec (docs/spec.md), held as a dict.

    Loop(A, B, L=None, *, Q=None, R=None, W=None, P0=None, C=None, V=None, Ts=None,
         sensor=None, actuator=None, acknowledged=True, channel=None, estimator=None,
         name=None)

    - L: the gain u = -L x (m x n); without it the LQR gain of (Q, R) (identities by default).
      Q and R also weigh the loop's LQ cost.
    - sensor, actuator: a loss model (covop.Bernoulli(p), Markov(p, q), GilbertElliott(...),
      Chain(...)) or a covop.Link(loss, on_loss). A sensor link alone with zero input and
      Bernoulli or Markov losses is the paper's loop (the spec's `loss` shorthand, with the
      paper's results beside the exact ones); anything else is a `network` section.
    - channel: capacity in bits per use (float, inf for none) or a dict {capacity_bits, epsilon}.
    - estimator: "kalman" (the intermittent Kalman filter) or covop.FixedGain(K); needs C.
    - Ts: the sample time in seconds (reports give time constants in seconds).
    """

    def __init__(self, A, B, L=None, *, Q=None, R=None, W=None, P0=None, C=None, V=None, Ts=None,
                 sensor=None, actuator=None, acknowledged: bool = True, channel=None, estimator=None,
                 name: Optional[str] = None, continuous: bool = False):
        A = _matrix(A, "plant.A")
        if A.shape[0] != A.shape[1]:
            raise _error("plant.A", f"must be square, got shape {A.shape}")
        n = A.shape[0]
        B = _matrix(B, "plant.B", rows=n)
        m = B.shape[1]
        plant: dict = {"A": _rows(A), "B": _rows(B)}
        if W is not None:
            plant["W"] = _rows(_matrix(W, "plant.W", rows=n, cols=n))
        if P0 is not None:
            plant["P0"] = _rows(_matrix(P0, "plant.P0", rows=n, cols=n))
        if C is not None:
            Cm = _matrix(C, "plant.C", cols=n)
            plant["C"] = _rows(Cm)
            if V is not None:
                plant["V"] = _rows(_matrix(V, "plant.V", rows=Cm.shape[0], cols=Cm.shape[0]))
        elif V is not None:
            raise _error("plant.V", "needs plant.C (the measurement y = C x + v)")
        if Ts is not None:
            plant["Ts"] = float(Ts)
        if continuous:
            plant["continuous"] = True
        spec: dict = {"plant": plant}
        if name is not None:
            spec["name"] = str(name)
        Qm = _matrix(Q, "gain.lqr.Q", rows=n, cols=n) if Q is not None else None
        Rm = _matrix(R, "gain.lqr.R", rows=m, cols=m) if R is not None else None
        if L is not None:
            spec["gain"] = {"L": _rows(_matrix(L, "gain.L", rows=m, cols=n))}
            if Qm is not None or Rm is not None:
                spec["cost"] = {"Q": _rows(Qm if Qm is not None else np.eye(n)),
                                "R": _rows(Rm if Rm is not None else np.eye(m))}
        else:
            lqr = {}
            if Qm is not None:
                lqr["Q"] = _rows(Qm)
            if Rm is not None:
                lqr["R"] = _rows(Rm)
            spec["gain"] = {"lqr": lqr}
        paper_loop = (actuator is None and acknowledged
                      and (sensor is None or isinstance(sensor, (Bernoulli, Markov))))
        if paper_loop:
            if sensor is not None:
                spec["loss"] = sensor.to_spec()
        else:
            network: dict = {"acknowledged": bool(acknowledged)}
            if sensor is not None:
                network["sensor"] = _link_spec(sensor, "network.sensor")
            if actuator is not None:
                network["actuator"] = _link_spec(actuator, "network.actuator")
            spec["network"] = network
        if channel is not None:
            if isinstance(channel, dict):
                spec["channel"] = copy.deepcopy(channel)
            else:
                bits = float(channel)
                spec["channel"] = {"capacity_bits": "inf" if math.isinf(bits) else bits}
        if estimator is not None:
            if C is None:
                raise _error("estimator", "needs plant.C (the estimator filters y = C x + v)")
            if isinstance(estimator, str):
                if estimator != "kalman":
                    raise _error("estimator", f"expected 'kalman' or covop.FixedGain(K), got {estimator!r}")
                spec["estimator"] = {"type": "kalman"}
            elif isinstance(estimator, FixedGain):
                spec["estimator"] = estimator.to_spec()
            elif isinstance(estimator, dict):
                spec["estimator"] = copy.deepcopy(estimator)
            else:
                raise _error("estimator", f"expected 'kalman' or covop.FixedGain(K), got {type(estimator).__name__}")
        _covop.check_spec(spec)  # the CLI's parser and rules: InputError naming the field
        self._spec = spec

    @classmethod
    def from_spec(cls, spec: Union[str, pathlib.Path, dict]) -> "Loop":
        """A loop from a spec file (comments allowed, as for the CLI) or a spec dict."""
        if isinstance(spec, dict):
            document = copy.deepcopy(spec)
        else:  # the CLI's reader: comments allowed, the same errors (field "spec")
            document = _covop.read_spec(str(pathlib.Path(spec)))
            if not isinstance(document, dict):
                raise _error("spec", "expected a JSON object")
        _covop.check_spec(document)
        loop = cls.__new__(cls)
        loop._spec = document
        return loop

    @classmethod
    def from_statespace(cls, sys, L=None, *, Ts: Optional[float] = None, **kwargs) -> "Loop":
        """A loop from any object with A, B, C, D and dt attributes (python-control's
        StateSpace, scipy's dlti). dt > 0: discrete, Ts = dt. dt = 0 or None (continuous):
        discretised by zero-order hold at Ts (covop's own ZOH, W by Van Loan), or refused
        without Ts. D must be zero. Other keywords as for Loop()."""
        for attribute in ("A", "B"):
            if not hasattr(sys, attribute):
                raise _error("sys", f"has no attribute {attribute} (expected a state-space object)")
        dt = getattr(sys, "dt", None)
        if dt is True:  # python-control's "discrete, unspecified sample time"
            dt = None if Ts is None else Ts
        continuous = dt is None or dt == 0
        if continuous and Ts is None:
            raise _error("Ts", "the system is continuous-time (dt = 0 or None): give Ts, the sample time to "
                               "discretise it at (zero-order hold)")
        if not continuous:
            if Ts is not None and abs(float(Ts) - float(dt)) > 1e-12 * max(1.0, abs(float(dt))):
                raise _error("Ts", f"the system is discrete with dt = {dt}; Ts = {Ts} disagrees")
            Ts = float(dt)
        C = getattr(sys, "C", None)
        D = getattr(sys, "D", None)
        if D is not None and np.size(D) and np.any(np.asarray(D, dtype=float) != 0):
            raise _error("plant.D", "must be zero (covop's loops have no direct feedthrough yet)")
        if C is not None and np.size(C) == 0:
            C = None
        return cls(sys.A, sys.B, L, C=C, Ts=Ts, continuous=continuous, **kwargs)

    def to_spec(self) -> dict:
        """The spec, as a new dict (json.dump writes a file every covop command reads)."""
        return copy.deepcopy(self._spec)

    def __repr__(self) -> str:
        n = len(self._spec["plant"]["A"]) if isinstance(self._spec["plant"]["A"], list) else 1
        return f"covop.Loop(n={n}, spec keys={sorted(self._spec)})"


# ---- results --------------------------------------------------------------------------

class Result:
    """A command's result: to_dict() is the document `covop <command> --json` prints (the
    same keys, the same numbers); item access reads it (result["network"]["lq_cost"]);
    .summary is a short text."""

    def __init__(self, document: dict, command: str):
        self._document = document
        self.command = command

    def to_dict(self) -> dict:
        return copy.deepcopy(self._document)

    def __getitem__(self, key: str) -> Any:
        return self._document[key]

    def __contains__(self, key: str) -> bool:
        return key in self._document

    def matrix(self, *path: str) -> Optional[np.ndarray]:
        """The matrix at a key path as a new float64 array (None where the result is null)."""
        value: Any = self._document
        for key in path:
            value = value[key]
        return None if value is None else np.array(value, dtype=np.float64)

    @property
    def summary(self) -> str:
        return _summary(self._document, self.command)

    def __repr__(self) -> str:
        return f"covop.Result({self.command}: {self.summary})"


class Analysis(Result):
    """covop.analyze's result."""

    @property
    def critical_p(self) -> Optional[float]:
        """The exact critical loss probability: the paper loop's p* (bernoulli.critical_p_exact),
        else the first network parameter's critical value."""
        bernoulli = self._document.get("bernoulli") or {}
        if bernoulli.get("critical_p_exact") is not None:
            return bernoulli["critical_p_exact"]
        network = self._document.get("network") or {}
        critical = network.get("critical") or {}
        for value in critical.values():
            return value.get("value")
        return None

    @property
    def spectral_radius(self) -> Optional[float]:
        network = self._document.get("network") or {}
        return network.get("operator_spectral_radius")

    @property
    def gain(self) -> np.ndarray:
        return self.matrix("gain", "L")


def _summary(doc: dict, command: str) -> str:
    if command == "analyze":
        network = doc.get("network") or {}
        rho = network.get("operator_spectral_radius")
        stable = network.get("mean_square_stable")
        text = f"rho = {rho:.12g} ({'mean-square stable' if stable else 'NOT mean-square stable'})" if rho is not None else ""
        bern = doc.get("bernoulli") or {}
        if bern.get("critical_p_exact") is not None:
            text += f", p* = {bern['critical_p_exact']:.12g} (exact)"
        return text
    if command == "design":
        if doc.get("objective") == "output-feedback":
            d = doc.get("designed") or {}
            return f"output-feedback: found = {doc.get('found')}, LQ cost {d.get('lq_cost')}, improvement {doc.get('improvement')}"
        return f"{doc.get('objective')}: found = {doc.get('found')}, L = {doc.get('gain', {}).get('L')}, p* = {doc.get('critical_p_exact')}"
    if command == "verify":
        counts = doc.get("counts") or {}
        return ", ".join(f"{v} {k}" for k, v in counts.items()) + f" ({len(doc.get('points') or [])} points)"
    if command == "simulate":
        final = doc.get("final") or {}
        return (f"{doc.get('estimator')}: E||x_k||^2 at k = {final.get('k')}: {final.get('mean')} "
                f"[{final.get('ci_low')}, {final.get('ci_high')}], theory {doc.get('theory_final')}")
    return command


# ---- functions ------------------------------------------------------------------------

def _spec_of(loop: Union[Loop, dict, str, pathlib.Path]) -> dict:
    if isinstance(loop, Loop):
        return loop._spec
    return Loop.from_spec(loop)._spec


def analyze(loop: Union[Loop, dict, str], *, along: Optional[str] = None) -> Analysis:
    """Everything `covop analyze SPEC --json` reports, exact and the paper's, labelled
    (provenance); `along` computes network.critical along that one path only."""
    return Analysis(_covop.analyze(_spec_of(loop), along), "analyze")


def critical_loss_probability(loop: Union[Loop, dict, str], along: Optional[str] = None) -> Optional[float]:
    """The exact critical value of a loss parameter: sup{t : the loop is mean-square stable
    on [0, t)}. Default: the paper loop's p (bernoulli.critical_p_exact) or the network's
    first parameter; `along` names a path (network.sensor.loss.p, network.actuator.loss.q, ...)."""
    if along is None:
        return analyze(loop).critical_p
    doc = _covop.analyze(_spec_of(loop), along)
    return doc["network"]["critical"][along]["value"]


def spectral_radius(loop: Union[Loop, dict, str]) -> float:
    """rho of the loop's exact second-moment operator (mean-square stable iff < 1)."""
    return analyze(loop).spectral_radius


def steady_state_covariance(loop: Union[Loop, dict, str], method: str = "auto") -> Optional[np.ndarray]:
    """lim E[x x^T] (None when the loop is not mean-square stable). method "auto": the
    solver covop analyze picks, for any loop; "kronecker" | "splitting" | "krylov": that
    solver of the paper loop's Bernoulli equation P = p A P A^T + (1 - p) G P G^T + W
    (as `covop lyapunov --method`), an InputError for other loops."""
    if method == "auto":
        return analyze(loop).matrix("network", "steady_state_covariance")
    out = _covop.steady_state(_spec_of(loop), method)
    return None if out["P"] is None else np.array(out["P"], dtype=np.float64)


@dataclass
class Region:
    """rho of the loop on a grid of one or two loss parameters: rho[i, j] at x = grid[i],
    y = grid[j] (one column for a single parameter)."""
    x: str
    y: Optional[str]
    grid: np.ndarray
    rho: np.ndarray

    @property
    def stable(self) -> np.ndarray:
        return self.rho < 1.0


def region(loop: Union[Loop, dict, str], x: Optional[str] = None, y: Optional[str] = None, grid: int = 50,
           progress=None) -> Region:
    """The exact rho on the (grid + 1) points {0, 1/grid, ..., 1} of x (and of y): arrays,
    not files. Default x: the sensor link's p. progress(fraction) after each row; an
    exception it raises, or Ctrl-C, stops the map there and is raised here."""
    x = x or "network.sensor.loss.p"
    doc = _covop.region(_spec_of(loop), x, y, int(grid), progress)
    rho = np.array(doc["rho"], dtype=np.float64).reshape(doc["shape"])
    return Region(doc["x"], doc["y"], np.array(doc["grid"], dtype=np.float64), rho)


def design(loop: Union[Loop, dict, str], objective: str = "lqr", *, delta: float = 0.01,
           p_required: Optional[float] = None, max_evaluations: int = 4000, margin: Optional[float] = None,
           cost_factor: float = 10.0, along: Optional[str] = None, progress=None) -> Result:
    """`covop design --objective OBJECTIVE --json`: lqr | min-norm | norm-constrained-lqr |
    max-loss-tolerance | min-cost-at-loss | output-feedback. result.matrix("gain", "L") is
    the designed gain; Loop(A, B, L=...) analyses it. progress(fraction) is called between
    the optimiser's starts and stages (not by output-feedback); an exception it raises, or
    Ctrl-C, stops the design there and is raised here."""
    return Result(_covop.design(_spec_of(loop), objective, float(delta), p_required, int(max_evaluations), margin,
                                float(cost_factor), along, progress), "design")


def simulate(loop: Union[Loop, dict, str], *, estimator: str = "plain", trajectories: Optional[int] = None,
             steps: Optional[int] = None, seed: Optional[int] = None, threads: int = 1,
             quantizer: Optional[str] = None, record: Optional[Sequence[int]] = None, on_loss: str = "zero",
             progress=None) -> Result:
    """Monte Carlo of E||x_k||^2 (`covop simulate --json`, without its files): the same
    estimates, bit for bit, for the same seed and any thread count. estimator plain |
    conditional | importance | enumerate.

    progress: called with the fraction done (a float in [0, 1]) as the run goes (the paper
    loop's paths and the switch estimators; a network's plain paths report none). An
    exception it raises stops the run and is raised here; Ctrl-C (KeyboardInterrupt) stops
    it the same way, at the next report."""
    record_text = None if record is None else ",".join(str(int(k)) for k in record)
    return Result(_covop.simulate(_spec_of(loop), estimator, trajectories, steps, seed, int(threads), quantizer,
                                  record_text, on_loss, progress), "simulate")


def verify(batch: Union[dict, str, pathlib.Path], *, threads: int = 1, auto_steps: bool = False,
           progress=None) -> Result:
    """`covop verify BATCH --json` without its files: a batch file's path, or a batch dict
    (docs/cli.md; `systems` may hold Loop objects as well as spec paths and dicts). Each
    point's classification (agrees, paper_wrong, inconclusive, contradiction) is under
    result["points"], the tally under result["counts"]. progress(fraction) after the points
    the calling thread evaluates; an exception it raises, or Ctrl-C, stops the batch (the
    points in flight finish first) and is raised here."""
    if isinstance(batch, (str, pathlib.Path)):
        return Result(_covop.verify(str(batch), int(threads), bool(auto_steps), progress), "verify")
    if not isinstance(batch, dict):
        raise _error("batch", f"expected a dict or a path, got {type(batch).__name__}")
    document = dict(batch)
    if isinstance(document.get("systems"), (list, tuple)):
        document["systems"] = [s._spec if isinstance(s, Loop) else s for s in document["systems"]]
    return Result(_covop.verify(document, int(threads), bool(auto_steps), progress), "verify")


def dare(A, B, Q, R):
    """The discrete algebraic Riccati equation, python-control's names and orientation:
    returns (X, L, G) with X the stabilizing solution, L the closed-loop eigenvalues and G
    the gain (u = -G x)."""
    A = _matrix(A, "A")
    n = A.shape[0]
    if A.shape[1] != n:
        raise _error("A", f"must be square, got shape {A.shape}")
    B = _matrix(B, "B", rows=n)
    Q = _matrix(Q, "Q", rows=n, cols=n)
    R = _matrix(R, "R", rows=B.shape[1], cols=B.shape[1])
    X, G, eigenvalues = _covop.dare(A, B, Q, R)
    return np.array(X), np.array(eigenvalues, dtype=np.complex128), np.array(G)


def dlqr(A, B, Q, R):
    """Discrete LQR, python-control's orientation: returns (K, S, E), u = -K x, S the DARE's
    solution, E the closed-loop eigenvalues."""
    X, E, G = dare(A, B, Q, R)
    return G, X, E
