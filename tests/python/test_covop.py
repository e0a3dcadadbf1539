"""The Python package against the command-line program it shares its code with, against
public values, and on its own contracts (errors, interop, the GIL, overhead).

Run by ctest (python.pytest) with PYTHONPATH at the staged package and COVOP_CLI at the
covop binary of the same build."""
import json
import math
import os
import pathlib
import statistics
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import covop

CLI = os.environ.get("COVOP_CLI", "covop")
REPO = pathlib.Path(os.environ.get("COVOP_REPO", pathlib.Path(__file__).resolve().parents[2]))
EXAMPLES = pathlib.Path(os.environ.get("COVOP_EXAMPLES", REPO / "examples"))
EXAMPLE_SPECS = sorted(EXAMPLES.glob("*.json"))

# Keys whose values are wall-clock times or depend on the spec's bytes (a file's hash, its
# path): the only ones allowed to differ between the CLI and the binding.
TIMING_KEYS = {"seconds", "steps_per_second"}


def cli_json(*args):
    run = subprocess.run([CLI, *map(str, args), "--json"], capture_output=True, text=True, check=True)
    return json.loads(run.stdout)


def numeric_leaves(value, path=""):
    """(path, number) for every number in a JSON document, timing keys left out."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key in TIMING_KEYS:
                continue
            yield from numeric_leaves(item, f"{path}.{key}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from numeric_leaves(item, f"{path}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, value


def test_examples_are_found():
    assert len(EXAMPLE_SPECS) >= 7, EXAMPLES


@pytest.mark.parametrize("path", EXAMPLE_SPECS, ids=lambda p: p.stem)
def test_analyze_parity_with_the_cli(path):
    # The same code path (run_analysis + analysis_to_json): every numeric key to 1e-14
    # relative, and the same set of numeric keys.
    mine = covop.analyze(covop.Loop.from_spec(path)).to_dict()
    theirs = cli_json("analyze", path)
    a, b = dict(numeric_leaves(mine)), dict(numeric_leaves(theirs))
    assert a.keys() == b.keys()
    for key, value in b.items():
        assert a[key] == pytest.approx(value, rel=1e-14, abs=1e-300), key


@pytest.mark.parametrize("estimator", ["plain", "importance"])
def test_simulate_is_bit_identical_to_the_cli(tmp_path, estimator):
    path = EXAMPLES / "pendulum-2x2.json"
    mine = covop.simulate(covop.Loop.from_spec(path), estimator=estimator, trajectories=3000, steps=60, seed=9,
                          threads=2).to_dict()
    theirs = cli_json("simulate", path, "--estimator", estimator, "--trajectories", 3000, "--steps", 60, "--seed", 9,
                      "--threads", 2, "--out", tmp_path / "out", "--quiet")
    assert [row["estimate"] for row in mine["moments"]] == [row["estimate"] for row in theirs["moments"]]
    assert mine["final"] == theirs["final"]


def test_public_values():
    # The pendulum (examples/pendulum-2x2.json): LQR with Q = I, R = I, p* from the
    # Bernoulli operator's spectral radius; the paper's scalar example's p*.
    pendulum = covop.analyze(covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json"))
    assert pendulum.critical_p == pytest.approx(0.413218139362, abs=1e-12)
    np.testing.assert_allclose(pendulum.gain, [[0.669990468761, 1.497029855453]], atol=1e-12)
    built = covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], sensor=covop.Bernoulli(0.1))
    assert covop.critical_loss_probability(built) == pytest.approx(0.413218139362, abs=1e-12)
    scalar = covop.Loop.from_spec(EXAMPLES / "paper-bernoulli-scalar.json")
    assert covop.critical_loss_probability(scalar) == pytest.approx(0.078285181733458, abs=1e-15)
    # python-control's orientation: dlqr returns (K, S, E), dare (X, L, G).
    K, S, E = covop.dlqr([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    np.testing.assert_allclose(K, [[0.669990468761, 1.497029855453]], atol=1e-12)
    X, L, G = covop.dare([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    np.testing.assert_allclose(G, K)
    np.testing.assert_allclose(X, S)
    A_cl = np.array([[1.2, 1.0], [0.0, 1.1]]) - np.array([[0.0], [1.0]]) @ K
    np.testing.assert_allclose(sorted(np.linalg.eigvals(A_cl), key=lambda z: z.imag), sorted(L, key=lambda z: z.imag),
                               atol=1e-12)


def test_network_region_design_and_covariance():
    # A network loop (actuator hold): the spectral radius, the region over both links and a
    # designed gain, against the CLI on the same spec.
    loop = covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], sensor=covop.Bernoulli(0.1),
                      actuator=covop.Link(covop.Bernoulli(0.1), on_loss="hold"))
    spec = loop.to_spec()
    assert "network" in spec
    doc = covop.analyze(loop).to_dict()
    assert covop.spectral_radius(loop) == doc["network"]["operator_spectral_radius"]
    P = covop.steady_state_covariance(loop)
    np.testing.assert_allclose(P, doc["network"]["steady_state_covariance"])
    r = covop.region(loop, "network.sensor.loss.p", "network.actuator.loss.p", grid=4)
    assert r.rho.shape == (5, 5)
    # The grid point at the spec's own losses (0.1 is not on the grid: compare at 0, 0).
    lossless = covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]])
    assert r.rho[0, 0] == pytest.approx(covop.spectral_radius(lossless), rel=1e-12)
    d = covop.design(loop, "lqr")
    assert d["found"] is True
    assert d.matrix("gain", "L").shape == (1, 2)


def test_errors_name_the_field():
    cases = [
        (lambda: covop.Loop([[1, 2], [3, 4]], [[1], [2], [3]]), "plant.B"),
        (lambda: covop.Loop([[1, 2, 3], [3, 4, 5]], [[1], [2]]), "plant.A"),
        (lambda: covop.Loop([[1, 2], [3, 4]], np.array([[1j], [2]])), "plant.B"),
        (lambda: covop.Loop([["a", "b"], ["c", "d"]], [[1], [2]]), "plant.A"),
        (lambda: covop.Loop([[1, np.nan], [3, 4]], [[1], [2]]), "plant.A"),
        (lambda: covop.Loop(np.zeros((2, 2, 2)), [[1], [2]]), "plant.A"),
        (lambda: covop.Loop([[1.2]], [[1]], L=[[1, 2]]), "gain.L"),
        (lambda: covop.Loop([[1.2]], [[1]], sensor=covop.Bernoulli(1.5)), "loss.p"),
        (lambda: covop.Loop.from_spec({"plant": {"A": 2, "B": 1}, "bogus": 1}), "bogus"),
        (lambda: covop.Loop.from_spec("/nonexistent/spec.json"), "spec"),  # the CLI's field for an unreadable spec
        (lambda: covop.Loop([[1.2]], [[1]], estimator="kalman"), "estimator"),
        (lambda: covop.simulate(covop.Loop([[0.5]], [[1]], sensor=covop.Bernoulli(0.1)), estimator="magic"), "--estimator"),
        (lambda: covop.design(covop.Loop([[0.5]], [[1]]), "fastest"), "--objective"),
        # A library option set by a keyword is named as the CLI's flag.
        (lambda: covop.design(covop.Loop([[1.2, 1], [0, 1.1]], [[0], [1]]), "max-loss-tolerance", margin=2), "--margin"),
        (lambda: covop.region(covop.Loop([[0.5]], [[1]]), "network.bogus.p"), "x"),
        (lambda: covop.dlqr([[1, 2]], [[1]], [[1]], [[1]]), "A"),
    ]
    for make, field in cases:
        with pytest.raises(covop.InputError) as info:
            make()
        assert info.value.field == field, (field, str(info.value))
        assert str(info.value).startswith(field + ": ")
        assert isinstance(info.value, ValueError)


class StandIn:
    """The attributes python-control's StateSpace has (A, B, C, D, dt)."""

    def __init__(self, A, B, C, D, dt):
        self.A, self.B, self.C, self.D, self.dt = A, B, C, D, dt


def test_from_statespace():
    discrete = StandIn(np.array([[1.2, 1.0], [0.0, 1.1]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]),
                       np.zeros((1, 1)), 0.01)
    loop = covop.Loop.from_statespace(discrete, sensor=covop.Bernoulli(0.1))
    assert loop.to_spec()["plant"]["Ts"] == 0.01
    assert covop.critical_loss_probability(loop) == pytest.approx(0.413218139362, abs=1e-12)
    # Continuous (dt = 0): zero-order hold at Ts. Scalar a = -2, b = 1: A_d = e^{aT},
    # B_d = (e^{aT} - 1) / a (the closed form of the ZOH integral).
    continuous = StandIn(np.array([[-2.0]]), np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 1)), 0)
    doc = covop.analyze(covop.Loop.from_statespace(continuous, Ts=0.1)).to_dict()
    discrete_plant = doc["plant"]["discrete"]
    assert discrete_plant["A"][0][0] == pytest.approx(math.exp(-0.2), rel=1e-14)
    assert discrete_plant["B"][0][0] == pytest.approx((math.exp(-0.2) - 1) / -2, rel=1e-13)
    with pytest.raises(covop.InputError) as info:
        covop.Loop.from_statespace(StandIn([[-2.0]], [[1.0]], [[1.0]], [[0.0]], None))
    assert info.value.field == "Ts"
    with pytest.raises(covop.InputError) as info:
        covop.Loop.from_statespace(StandIn([[0.5]], [[1.0]], [[1.0]], [[1.0]], 0.1))
    assert info.value.field == "plant.D"


def test_simulate_releases_the_gil():
    # While simulate runs in a thread, the main thread keeps running Python code: with the
    # GIL held for the whole call it could not (the counter would stay near zero).
    loop = covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json")
    done = threading.Event()

    def work():
        covop.simulate(loop, trajectories=40000, steps=100, seed=1)
        done.set()

    worker = threading.Thread(target=work)
    start = time.perf_counter()
    worker.start()
    count = 0
    while not done.is_set():
        count += 1
    worker.join()
    elapsed = time.perf_counter() - start
    assert elapsed > 0.05
    assert count > 10000, (count, elapsed)
    # Two simulations in two threads give the bits of two sequential ones.
    results = [None, None]

    def run(i):
        results[i] = covop.simulate(loop, trajectories=5000, steps=50, seed=i + 1).to_dict()["moments"]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(2):
        assert results[i] == covop.simulate(loop, trajectories=5000, steps=50, seed=i + 1).to_dict()["moments"]


def test_analyze_overhead_within_twice_the_in_process_time():
    # The binding's analyze (dict in, dict out) against the C++ analyze of the same spec in
    # the same process (parse, analysis, JSON document): medians of 30 runs each, the two
    # interleaved so that load from other processes (ctest -j) falls on both alike; a ratio
    # measured under a load spike is measured again (at most three rounds).
    loop = covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json")
    spec = loop.to_spec()
    ratios = []
    for _ in range(3):
        inner, outer = [], []
        for _ in range(30):
            inner.append(covop._covop.analyze_seconds(spec, 1))
            t = time.perf_counter()
            covop.analyze(loop)
            outer.append(time.perf_counter() - t)
        ratios.append(statistics.median(outer) / statistics.median(inner))
        if ratios[-1] < 2:
            break
    assert ratios[-1] < 2, ratios


def test_example_script_runs():
    script = REPO / "examples" / "python" / "pendulum.py"
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True,
                         env={**os.environ, "COVOP_EXAMPLES": str(EXAMPLES)})
    assert "p* = 0.413218139362" in run.stdout, run.stdout


def test_loss_models_and_specs_round_trip():
    models = [covop.Bernoulli(0.1), covop.Markov(0.1, 0.5), covop.Markov(0.1, 0.5, pi0=0.2),
              covop.GilbertElliott(0.1, 0.6, 0.05, 0.5), covop.Chain([[0.9, 0.1], [0.5, 0.5]], [0.0, 1.0])]
    for model in models:
        loop = covop.Loop([[1.2, 1.0], [0.0, 1.1]], [[0.0], [1.0]], actuator=model)
        again = covop.Loop.from_spec(loop.to_spec())
        assert again.to_spec() == loop.to_spec()
        assert covop.analyze(again)["network"]["operator_spectral_radius"] > 0


def test_progress_callback_and_its_exception_stop_the_run():
    loop = covop.Loop.from_spec(EXAMPLES / "paper-bernoulli-scalar.json")
    seen = []
    covop.simulate(loop, trajectories=200000, steps=100, seed=1, progress=seen.append)
    assert seen and all(0 <= f <= 1 for f in seen) and seen == sorted(seen)
    assert seen[-1] == pytest.approx(1.0)

    class Stop(Exception):
        pass

    def stop(fraction):
        if fraction > 0.01:
            raise Stop(fraction)

    start = time.perf_counter()
    with pytest.raises(Stop):
        covop.simulate(loop, trajectories=1000000, steps=5000, seed=1, progress=stop)
    assert time.perf_counter() - start < 10  # the whole run takes far longer
    # The same for the switch estimators (importance sampling), on two threads.
    with pytest.raises(Stop):
        covop.simulate(loop, estimator="importance", trajectories=1000000, steps=5000, seed=1, threads=2,
                       progress=stop)


def test_keyboard_interrupt_stops_a_long_simulation():
    import signal
    loop = covop.Loop.from_spec(EXAMPLES / "paper-bernoulli-scalar.json")
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            covop.simulate(loop, trajectories=1000000, steps=5000, seed=1)
    finally:
        timer.cancel()
    assert time.perf_counter() - start < 10


def test_verify_a_batch_from_python():
    pendulum = covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json")
    result = covop.verify({"systems": [pendulum, str(EXAMPLES / "paper-bernoulli-scalar.json")],
                           "estimator": "importance", "trajectories": 4000, "steps": 60, "seed": 2}, threads=2)
    assert len(result["points"]) == 2
    assert sum(result["counts"].values()) == 2
    assert result["counts"]["contradiction"] == 0
    assert {pt["exact_verdict"] for pt in result["points"]} == {"stable"}
    with pytest.raises(covop.InputError) as info:
        covop.verify({"systems": []})
    assert info.value.field == "systems"


def test_plot_is_imported_lazily():
    assert "covop.plot" not in sys.modules
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        pytest.skip("matplotlib is not installed (covop.plot needs it; nothing else does)")
    import matplotlib
    matplotlib.use("Agg")
    loop = covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json")
    ax = covop.plot.region(covop.region(loop, grid=10))
    assert ax.get_xlabel() == "network.sensor.loss.p"


def test_steady_state_by_method_and_design_progress():
    # The paper loop's Bernoulli equation by each solver: the same P (the pendulum at its p).
    loop = covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json")
    auto = covop.steady_state_covariance(loop)
    for method in ("kronecker", "splitting", "krylov"):
        np.testing.assert_allclose(covop.steady_state_covariance(loop, method), auto, rtol=1e-9)
    with pytest.raises(covop.InputError) as info:
        covop.steady_state_covariance(loop, "magic")
    assert info.value.field == "method"
    # design reports progress between its starts; an exception there stops it.
    seen = []
    covop.design(loop, "max-loss-tolerance", max_evaluations=200, progress=seen.append)
    assert seen and seen == sorted(seen) and seen[-1] <= 1

    class Stop(Exception):
        pass

    def stop(fraction):
        raise Stop(fraction)

    with pytest.raises(Stop):
        covop.design(loop, "max-loss-tolerance", max_evaluations=200, progress=stop)


def test_the_readme_python_lines_run():
    # The README's three lines, as written there.
    text = (REPO / "README.md").read_text()
    block = text.split("```python\n", 1)[1].split("```", 1)[0]
    namespace = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["covop"].analyze(namespace["loop"]).critical_p == pytest.approx(0.413218139362, abs=1e-12)


def test_region_and_verify_report_progress_and_stop():
    loop = covop.Loop.from_spec(EXAMPLES / "pendulum-2x2.json")
    seen = []
    covop.region(loop, grid=20, progress=seen.append)
    assert len(seen) == 21 and seen == sorted(seen)

    class Stop(Exception):
        pass

    def stop(fraction):
        if fraction > 0.2:
            raise Stop(fraction)

    with pytest.raises(Stop):
        covop.region(loop, grid=20, progress=stop)
    batch = {"systems": [str(EXAMPLES / "pendulum-2x2.json")], "sweeps": {"p": [0.05, 0.1, 0.2, 0.3]},
             "estimator": "importance", "trajectories": 2000, "steps": 40}
    fractions = []
    covop.verify(batch, progress=fractions.append)
    assert fractions == [0.25, 0.5, 0.75, 1.0]
    with pytest.raises(Stop):
        covop.verify(batch, progress=stop)
