#!/usr/bin/env python3
"""Validates covop's JSON against the schemas in schemas/.

    check_schemas.py --covop BIN --examples DIR --schemas DIR --scratch DIR

1. every schema is a valid JSON Schema;
2. examples/*.json and some built-in specs validate against spec.schema.json, built-in bad
   specs are rejected -- and covop agrees (`covop analyze` accepts or refuses the same file);
3. each command in COMMANDS runs with small budgets and --json; its stdout must be strict
   JSON (no NaN/Infinity, no duplicate keys) valid against its schema;
4. the schemas are strict: real outputs spoiled as in MUTATIONS (a NaN printed as null, a
   documented key removed, a wrong provenance...) are rejected;
5. deliberately bad invocations (ERRORS) exit 2 and print an error object on stderr that
   validates against error.schema.json;
6. batch documents validate (or not) against batch.schema.json.

One line per check, then `N passed, M failed`; the exit status is non-zero on any failure.
Needs only the standard library and the `jsonschema` module (Debian: python3-jsonschema).
"""
import argparse
import json
import math
import pathlib
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from typing import NamedTuple

import jsonschema


class Command(NamedTuple):
    """One covop invocation. `args` may use {examples} and {scratch}; stdout is validated
    against `schema`. `also`: (file, schema) pairs the command wrote, validated as well."""
    name: str
    args: list
    schema: str
    also: tuple = ()


# ---- the table: add a command's checks here ---------------------------------------------
# Entries run in order (identify reads the log the simulate entry before it writes). An entry
# whose schema file does not exist yet is skipped with a note (verify: being written).
COMMANDS = [
    Command("analyze paper-bernoulli-scalar", ["analyze", "{examples}/paper-bernoulli-scalar.json", "--json"], "analyze.schema.json"),
    Command("analyze paper-bernoulli-scalar-trajectory", ["analyze", "{examples}/paper-bernoulli-scalar-trajectory.json", "--json"], "analyze.schema.json"),
    Command("analyze paper-markov-scalar", ["analyze", "{examples}/paper-markov-scalar.json", "--json"], "analyze.schema.json"),
    Command("analyze paper-markov-scalar-bursty", ["analyze", "{examples}/paper-markov-scalar-bursty.json", "--json"], "analyze.schema.json"),
    Command("analyze pendulum-2x2", ["analyze", "{examples}/pendulum-2x2.json", "--json"], "analyze.schema.json"),
    Command("analyze pendulum-2x2 --p 0.9 (unstable)", ["analyze", "{examples}/pendulum-2x2.json", "--p", "0.9", "--json"], "analyze.schema.json"),
    Command("analyze two-input-3x3-markov", ["analyze", "{examples}/two-input-3x3-markov.json", "--json"], "analyze.schema.json"),
    Command("analyze two-input-3x3-markov --p 0.5 --q 1", ["analyze", "{examples}/two-input-3x3-markov.json", "--p", "0.5", "--q", "1", "--json"], "analyze.schema.json"),
    Command("analyze minimal spec (no loss, LQR defaults)", ["analyze", "{scratch}/specs/minimal.json", "--json"], "analyze.schema.json"),
    Command("analyze frozen Markov chain (p = q = 0, ratio bound inf)", ["analyze", "{scratch}/specs/frozen-markov.json", "--json"], "analyze.schema.json"),
    Command("analyze network (actuator hold, Gilbert-Elliott sensor)", ["analyze", "{scratch}/specs/network.json", "--json"], "analyze.schema.json"),
    Command("analyze kalman estimator (scalar, bounds)", ["analyze", "{scratch}/specs/kalman.json", "--json"], "analyze.schema.json"),
    Command("analyze fixed-gain estimator (output-feedback jump system)", ["analyze", "{scratch}/specs/fixed-gain.json", "--json"], "analyze.schema.json"),
    Command("design fixed-gain estimator output-feedback", ["design", "{scratch}/specs/fixed-gain.json", "--objective", "output-feedback", "--max-evaluations", "60", "--json"], "design.schema.json"),
    Command("region kalman estimator (LQG rectangle) --grid 6", ["region", "{scratch}/specs/kalman.json", "--grid", "6", "--out", "{scratch}/region-kalman", "--json"], "region.schema.json",
            (("{scratch}/region-kalman/region.json", "region.schema.json"),)),
    Command("simulate kalman estimator (random Riccati recursion)", ["simulate", "{scratch}/specs/kalman.json", "--trajectories", "500", "--steps", "50", "--out", "{scratch}/sim-kalman", "--json"], "simulate.schema.json"),
    Command("lyapunov paper-bernoulli-scalar", ["lyapunov", "{examples}/paper-bernoulli-scalar.json", "--json"], "lyapunov.schema.json"),
    Command("lyapunov pendulum-2x2 --method krylov --repeat 3", ["lyapunov", "{examples}/pendulum-2x2.json", "--method", "krylov", "--repeat", "3", "--json"], "lyapunov.schema.json"),
    Command("lyapunov pendulum-2x2 --p 0.9 (no steady state)", ["lyapunov", "{examples}/pendulum-2x2.json", "--p", "0.9", "--json"], "lyapunov.schema.json"),
    Command("region paper-markov-scalar --grid 20", ["region", "{examples}/paper-markov-scalar.json", "--grid", "20", "--out", "{scratch}/region-markov", "--json"], "region.schema.json",
            (("{scratch}/region-markov/region.json", "region.schema.json"),)),
    Command("region two-input-3x3-markov --grid 20 --threads 2", ["region", "{examples}/two-input-3x3-markov.json", "--grid", "20", "--threads", "2", "--out", "{scratch}/region-3x3", "--json"], "region.schema.json"),
    Command("region paper-bernoulli-scalar --grid 20", ["region", "{examples}/paper-bernoulli-scalar.json", "--grid", "20", "--out", "{scratch}/region-bernoulli", "--json"], "region.schema.json",
            (("{scratch}/region-bernoulli/region.json", "region.schema.json"),)),
    Command("region pendulum-2x2 --model markov --grid 20", ["region", "{examples}/pendulum-2x2.json", "--model", "markov", "--grid", "20", "--out", "{scratch}/region-pendulum", "--json"], "region.schema.json"),
    Command("simulate network (actuator hold) --trajectories 2000", ["simulate", "{scratch}/specs/network.json", "--trajectories", "2000", "--steps", "50", "--out", "{scratch}/sim-network", "--json"], "simulate.schema.json",
            (("{scratch}/sim-network/simulate.json", "simulate.schema.json"),)),
    Command("design network (actuator hold) max-loss-tolerance", ["design", "{scratch}/specs/network.json", "--objective", "max-loss-tolerance", "--along", "network.sensor.loss.p", "--max-evaluations", "40", "--json"], "design.schema.json"),
    Command("simulate network (actuator hold) importance", ["simulate", "{scratch}/specs/network.json", "--estimator", "importance", "--trajectories", "500", "--steps", "30", "--out", "{scratch}/sim-network-importance", "--json"], "simulate.schema.json",
            (("{scratch}/sim-network-importance/simulate.json", "simulate.schema.json"),)),
    Command("lyapunov network (actuator hold)", ["lyapunov", "{scratch}/specs/network.json", "--json"], "lyapunov.schema.json"),
    Command("region network (two links) --grid 8", ["region", "{scratch}/specs/network.json", "--grid", "8", "--threads", "2", "--out", "{scratch}/region-network", "--json"], "region.schema.json",
            (("{scratch}/region-network/region.json", "region.schema.json"),)),
    Command("region frozen Markov chain --grid 10", ["region", "{scratch}/specs/frozen-markov.json", "--grid", "10", "--out", "{scratch}/region-frozen", "--json"], "region.schema.json"),
    Command("curves (no spec)", ["curves", "--capacity", "0:12:0.5", "--out", "{scratch}/curves", "--json"], "curves.schema.json",
            (("{scratch}/curves/curves.json", "curves.schema.json"),)),
    Command("curves paper-bernoulli-scalar", ["curves", "{examples}/paper-bernoulli-scalar.json", "--capacity", "0:12:0.5", "--out", "{scratch}/curves-spec", "--json"], "curves.schema.json"),
    Command("simulate paper-bernoulli-scalar plain", ["simulate", "{examples}/paper-bernoulli-scalar.json", "--trajectories", "2000", "--steps", "50", "--quiet", "--out", "{scratch}/sim-plain", "--json"], "simulate.schema.json",
            (("{scratch}/sim-plain/simulate.json", "simulate.schema.json"),)),
    Command("simulate paper-bernoulli-scalar finite quantizer (diverges)", ["simulate", "{examples}/paper-bernoulli-scalar.json", "--quantizer", "finite", "--trajectories", "300", "--steps", "200", "--quiet", "--out", "{scratch}/sim-finite", "--json"], "simulate.schema.json"),
    Command("simulate paper-bernoulli-scalar zoom quantizer, hold", ["simulate", "{examples}/paper-bernoulli-scalar.json", "--quantizer", "zoom", "--on-loss", "hold", "--trajectories", "500", "--steps", "50", "--quiet", "--out", "{scratch}/sim-zoom", "--json"], "simulate.schema.json"),
    Command("simulate paper-markov-scalar conditional", ["simulate", "{examples}/paper-markov-scalar.json", "--estimator", "conditional", "--trajectories", "2000", "--steps", "50", "--quiet", "--out", "{scratch}/sim-conditional", "--json"], "simulate.schema.json"),
    Command("simulate paper-markov-scalar importance", ["simulate", "{examples}/paper-markov-scalar.json", "--estimator", "importance", "--trajectories", "2000", "--steps", "50", "--quiet", "--out", "{scratch}/sim-importance", "--json"], "simulate.schema.json"),
    Command("simulate paper-markov-scalar enumerate", ["simulate", "{examples}/paper-markov-scalar.json", "--estimator", "enumerate", "--steps", "12", "--record", "4,8,12", "--quiet", "--out", "{scratch}/sim-enumerate", "--json"], "simulate.schema.json"),
    Command("simulate two-input-3x3-markov importance", ["simulate", "{examples}/two-input-3x3-markov.json", "--estimator", "importance", "--trajectories", "1000", "--steps", "30", "--quiet", "--out", "{scratch}/sim-3x3", "--json"], "simulate.schema.json"),
    Command("simulate pendulum-2x2 --log", ["simulate", "{examples}/pendulum-2x2.json", "--trajectories", "1", "--steps", "2000", "--seed", "7", "--log", "{scratch}/pendulum-log.csv", "--quiet", "--out", "{scratch}/sim-log", "--json"], "simulate.schema.json"),
    Command("design pendulum-2x2 max-loss-tolerance", ["design", "{examples}/pendulum-2x2.json", "--objective", "max-loss-tolerance", "--write-spec", "{scratch}/designed.json", "--json"], "design.schema.json",
            (("{scratch}/designed.json", "spec.schema.json"),)),
    Command("design pendulum-2x2 min-norm", ["design", "{examples}/pendulum-2x2.json", "--objective", "min-norm", "--json"], "design.schema.json"),
    Command("design pendulum-2x2 norm-constrained-lqr (infeasible)", ["design", "{examples}/pendulum-2x2.json", "--objective", "norm-constrained-lqr", "--json"], "design.schema.json"),
    Command("design pendulum-2x2 min-cost-at-loss 0.5", ["design", "{examples}/pendulum-2x2.json", "--objective", "min-cost-at-loss", "--p-required", "0.5", "--json"], "design.schema.json"),
    Command("design paper-markov-scalar lqr", ["design", "{examples}/paper-markov-scalar.json", "--objective", "lqr", "--json"], "design.schema.json"),
    Command("design two-input-3x3-markov min-norm", ["design", "{examples}/two-input-3x3-markov.json", "--objective", "min-norm", "--json"], "design.schema.json"),
    Command("identify pendulum log", ["identify", "{scratch}/pendulum-log.csv", "--write-spec", "{scratch}/identified.json", "--json"], "identify.schema.json",
            (("{scratch}/identified.json", "spec.schema.json"),)),
    Command("identify pendulum log --model markov --robust huber", ["identify", "{scratch}/pendulum-log.csv", "--model", "markov", "--robust", "huber", "--write-spec", "{scratch}/identified-markov.json", "--json"], "identify.schema.json",
            (("{scratch}/identified-markov.json", "spec.schema.json"),)),
    Command("identify pendulum log (no spec written)", ["identify", "{scratch}/pendulum-log.csv", "--json"], "identify.schema.json"),
    Command("design cartpole-100hz max-loss-tolerance", ["design", "{examples}/cartpole-100hz.json", "--objective", "max-loss-tolerance", "--max-evaluations", "50", "--json"], "design.schema.json"),
    Command("lyapunov cartpole-100hz", ["lyapunov", "{examples}/cartpole-100hz.json", "--json"], "lyapunov.schema.json"),
    Command("bench lyapunov --n 6", ["bench", "lyapunov", "--n", "6", "--repeat", "1", "--json"], "bench-lyapunov.schema.json"),
    Command("bench analyze --n 6", ["bench", "analyze", "--n", "6", "--repeat", "1", "--json"], "bench-analyze.schema.json"),
    Command("bench analyze --n 6 markov", ["bench", "analyze", "--n", "6", "--model", "markov", "--repeat", "1", "--json"], "bench-analyze.schema.json"),
    Command("bench region --grid 20 --n 3", ["bench", "region", "--grid", "20", "--n", "3", "--json"], "bench-region.schema.json"),
    Command("bench simulate", ["bench", "simulate", "--trajectories", "1000", "--steps", "20", "--json"], "bench-simulate.schema.json"),
    Command("verify batch", ["verify", "{scratch}/batch.json", "--out", "{scratch}/verify", "--json"], "verify.schema.json",
            (("{scratch}/verify/verify.json", "verify.schema.json"),)),
]

# Specs written to {scratch}/specs/NAME.json before the commands run.
SCRATCH_SPECS = {
    "fixed-gain": {"plant": {"A": [[1.2, 1], [0, 1.1]], "B": [[0], [1]], "C": [[1, 0]], "V": [[0.1]]},
                   "loss": {"model": "bernoulli", "p": 0.1}, "estimator": {"type": "fixed-gain", "K": "kalman"}},
    "kalman": {"plant": {"A": [[1.5]], "B": [[1]], "C": [[1]], "V": [[1]]}, "gain": {"L": [[1]]},
               "loss": {"model": "bernoulli", "p": 0.2}, "estimator": {"type": "kalman"}},
    "minimal": {"plant": {"A": 2, "B": 1}},
    "frozen-markov": {"plant": {"A": 0.5, "B": 1}, "loss": {"model": "markov", "p": 0, "q": 0, "pi0": 1}},
    "network": {"plant": {"A": [[1.2, 1], [0, 1.1]], "B": [[0], [1]]},
                "network": {"sensor": {"loss": {"model": "gilbert-elliott", "p": 0.05, "q": 0.5, "loss_good": 0.01, "loss_bad": 0.6}},
                            "actuator": {"loss": {"model": "bernoulli", "p": 0.1}, "on_loss": "hold"}}},
}

# Bad invocations: (name, args, the field the error must name). Each must exit 2, print
# nothing on stdout and one error object on stderr. {bad:KEY} is a file of BAD_FILES.
ERRORS = [
    ("error: B rows do not match A", ["analyze", "{bad:b-rows}", "--json"], "plant.B"),
    ("error: unknown spec key", ["analyze", "{bad:unknown-key}", "--json"], "plant.E"),
    ("error: malformed JSON", ["analyze", "{bad:malformed}", "--json"], "spec"),
    ("error: missing spec file", ["analyze", "{scratch}/does-not-exist.json", "--json"], "spec"),
    ("error: unknown flag", ["analyze", "{examples}/pendulum-2x2.json", "--bogus", "--json"], "command line"),
    ("error: --p out of range", ["analyze", "{examples}/pendulum-2x2.json", "--p", "1.5", "--json"], "--p"),
    ("error: region --grid 1", ["region", "{examples}/pendulum-2x2.json", "--grid", "1", "--out", "{scratch}/region-bad", "--json"], "--grid"),
    ("error: simulate unknown estimator", ["simulate", "{examples}/paper-bernoulli-scalar.json", "--estimator", "magic", "--out", "{scratch}/sim-bad", "--json"], "--estimator"),
    ("error: simulate without a loss model", ["simulate", "{scratch}/specs/minimal.json", "--out", "{scratch}/sim-bad", "--json"], "loss"),
    ("error: simulate enumerate on a network spec", ["simulate", "{scratch}/specs/network.json", "--estimator", "enumerate", "--out", "{scratch}/sim-bad", "--json"], "--estimator"),
    ("error: lyapunov on a Markov spec", ["lyapunov", "{examples}/two-input-3x3-markov.json", "--json"], "loss.model"),
    ("error: bench lyapunov without --n", ["bench", "lyapunov", "--json"], "command line"),
]
BAD_FILES = {
    "b-rows": '{"plant": {"A": [[1, 0], [0, 1]], "B": [[1], [0], [0]]}}\n',
    "unknown-key": '{"plant": {"A": 2, "B": 1, "E": 1}}\n',
    "malformed": '{"plant": {"A": 2, "B": 1}\n',
}

# Spec documents beyond examples/: schema and covop must both accept VALID_SPECS and both
# refuse INVALID_SPECS. A str is written verbatim (for what Python's json cannot produce).
VALID_SPECS = [
    ("minimal scalar (LQR defaults)", {"plant": {"A": 2, "B": 1}}),
    ("capacity \"inf\"", {"plant": {"A": 2, "B": 1}, "gain": {"L": 1.5}, "channel": {"capacity_bits": "inf"}}),
    ("capacity null, epsilon", {"plant": {"A": 2, "B": 1}, "channel": {"capacity_bits": None, "epsilon": 1e-3}}),
    ("lqr with Q only", {"plant": {"A": [[1.2, 1], [0, 1.1]], "B": [[0], [1]]}, "gain": {"lqr": {"Q": [[2, 0], [0, 1]]}}}),
    ("markov p = q = 0 with pi0", {"plant": {"A": 0.5, "B": 1}, "loss": {"model": "markov", "p": 0, "q": 0, "pi0": 1}}),
    ("network: chain sensor, markov actuator with hold", {"plant": {"A": 2, "B": 1}, "network": {
        "sensor": {"loss": {"model": "chain", "transition": [[0.9, 0.1], [0.5, 0.5]], "loss": [0, 0.8], "initial": [1, 0]}},
        "actuator": {"loss": {"model": "markov", "p": 0.1, "q": 0.6}, "on_loss": "hold"}, "acknowledged": False}}),
    ("network: sensor predict, UDP-like", {"plant": {"A": 2, "B": 1}, "network": {
        "sensor": {"loss": {"model": "bernoulli", "p": 0.2}, "on_loss": "predict"}, "acknowledged": False}}),
    ("MATLAB jsonencode: flat B and L, Ts, C, cost", {"plant": {"A": [[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 0.9, 0.1], [0, 0, 0, 0.8]],
        "B": [0, 0.1, 0, 1], "C": [1, 0, 0, 0], "Ts": 0.01}, "gain": {"L": [0.5, 0.9, 0.1, 0.2]},
        "cost": {"Q": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "R": 2}}),
    ("output feedback: C, V, kalman estimator", {"plant": {"A": [[1.2, 1], [0, 1.1]], "B": [[0], [1]], "C": [[1, 0]],
        "V": [[0.5]]}, "loss": {"model": "bernoulli", "p": 0.1}, "estimator": {"type": "kalman"}}),
    ("continuous double integrator", {"plant": {"A": [[0, 1], [0, 0]], "B": [[0], [1]], "W": [[0, 0], [0, 1]],
        "Ts": 0.1, "continuous": True}}),
    ("simulation with 1e4 trajectories", "{\"plant\": {\"A\": 2, \"B\": 1}, \"loss\": {\"model\": \"bernoulli\", \"p\": 0.1},"
                                         " \"simulation\": {\"steps\": 10, \"trajectories\": 1e4, \"seed\": 0, \"quantizer\": \"zoom\"}}"),
]
INVALID_SPECS = [
    ("top level not an object", [1, 2]),
    ("unknown top-level key", {"plant": {"A": 2, "B": 1}, "plnat": {}}),
    ("missing plant", {"name": "x"}),
    ("missing plant.B", {"plant": {"A": 2}}),
    ("unknown plant key", {"plant": {"A": 2, "B": 1, "E": 1}}),
    ("flat array matrix", {"plant": {"A": [1, 2], "B": 1}}),
    ("empty matrix", {"plant": {"A": [], "B": 1}}),
    ("empty row", {"plant": {"A": [[]], "B": 1}}),
    ("matrix nested too deeply", {"plant": {"A": [[[2]]], "B": 1}}),
    ("matrix entry a string", {"plant": {"A": [["2"]], "B": 1}}),
    ("overflowing number", '{"plant": {"A": 1e400, "B": 1}}'),
    ("name not a string", {"name": 3, "plant": {"A": 2, "B": 1}}),
    ("gain with L and lqr", {"plant": {"A": 2, "B": 1}, "gain": {"L": 1, "lqr": {}}}),
    ("gain with neither", {"plant": {"A": 2, "B": 1}, "gain": {}}),
    ("unknown lqr key", {"plant": {"A": 2, "B": 1}, "gain": {"lqr": {"S": 1}}}),
    ("loss without model", {"plant": {"A": 2, "B": 1}, "loss": {"p": 0.1}}),
    ("unknown loss model", {"plant": {"A": 2, "B": 1}, "loss": {"model": "gilbert", "p": 0.1}}),
    ("bernoulli without p", {"plant": {"A": 2, "B": 1}, "loss": {"model": "bernoulli"}}),
    ("bernoulli with q", {"plant": {"A": 2, "B": 1}, "loss": {"model": "bernoulli", "p": 0.1, "q": 0.5}}),
    ("p above 1", {"plant": {"A": 2, "B": 1}, "loss": {"model": "bernoulli", "p": 1.5}}),
    ("markov without q", {"plant": {"A": 2, "B": 1}, "loss": {"model": "markov", "p": 0.1}}),
    ("markov q negative", {"plant": {"A": 2, "B": 1}, "loss": {"model": "markov", "p": 0.1, "q": -0.1}}),
    ("markov p = q = 0 without pi0", {"plant": {"A": 2, "B": 1}, "loss": {"model": "markov", "p": 0, "q": 0.0}}),
    ("negative capacity", {"plant": {"A": 2, "B": 1}, "channel": {"capacity_bits": -1}}),
    ("capacity \"infinite\"", {"plant": {"A": 2, "B": 1}, "channel": {"capacity_bits": "infinite"}}),
    ("epsilon 0", {"plant": {"A": 2, "B": 1}, "channel": {"epsilon": 0}}),
    ("unknown channel key", {"plant": {"A": 2, "B": 1}, "channel": {"bits": 3}}),
    ("simulation steps 0", {"plant": {"A": 2, "B": 1}, "simulation": {"steps": 0}}),
    ("simulation steps 2.5", {"plant": {"A": 2, "B": 1}, "simulation": {"steps": 2.5}}),
    ("simulation seed negative", {"plant": {"A": 2, "B": 1}, "simulation": {"seed": -1}}),
    ("loss and network together", {"plant": {"A": 2, "B": 1}, "loss": {"model": "bernoulli", "p": 0.1}, "network": {}}),
    ("network: unknown link", {"plant": {"A": 2, "B": 1}, "network": {"controller": {}}}),
    ("network: predict on the actuator link", {"plant": {"A": 2, "B": 1}, "network": {"actuator": {"on_loss": "predict"}}}),
    ("network: unknown policy", {"plant": {"A": 2, "B": 1}, "network": {"sensor": {"on_loss": "extrapolate"}}}),
    ("network: gilbert-elliott without loss_bad", {"plant": {"A": 2, "B": 1}, "network": {"sensor": {"loss": {"model": "gilbert-elliott", "p": 0.1, "q": 0.5, "loss_good": 0}}}}),
    ("network: chain loss above 1", {"plant": {"A": 2, "B": 1}, "network": {"sensor": {"loss": {"model": "chain", "transition": [[1]], "loss": [1.5], "initial": [1]}}}}),
    ("gain.K instead of gain.L", {"plant": {"A": 2, "B": 1}, "gain": {"K": 1}}),
    ("continuous without Ts", {"plant": {"A": 2, "B": 1, "continuous": True}}),
    ("unknown quantizer", {"plant": {"A": 2, "B": 1}, "simulation": {"quantizer": "midrise"}}),
]

# Batch documents for `covop verify` (paths are relative to the batch file or absolute).
INLINE_SPEC = {"name": "inline-scalar", "plant": {"A": 3.3, "B": 1, "W": 1, "P0": 4}, "gain": {"L": 2.9},
               "loss": {"model": "bernoulli", "p": 0.05}}
INLINE_KALMAN = {"name": "inline-kalman", "plant": {"A": 1.5, "B": 1, "C": 1, "V": 1}, "gain": {"L": 1},
                 "loss": {"model": "bernoulli", "p": 0.05}, "estimator": {"type": "kalman"}}
RUNNABLE_BATCH = {  # written to {scratch}/batch.json for the verify entry of COMMANDS
    "name": "schema-check batch", "description": "small budgets",
    "systems": ["{examples}/paper-bernoulli-scalar.json", INLINE_SPEC, INLINE_KALMAN],
    "sweeps": {"p": [0.02, 0.05]}, "estimator": "importance", "trajectories": 1000, "steps": 50, "seed": 1,
}
VALID_BATCHES = [
    ("runnable batch (path and inline spec, p sweep)", RUNNABLE_BATCH),
    ("minimal: one relative path", {"systems": ["pendulum-2x2.json"]}),
    ("all sweeps and settings", {"systems": [INLINE_SPEC], "sweeps": {"p": [0, 0.5, 1], "q": [0.9, 1],
                                 "capacity_bits": [0, 4.5, "inf"]}, "estimator": "plain", "trajectories": 10,
                                 "steps": 10, "seed": 0}),
]
INVALID_BATCHES = [
    ("no systems", {"sweeps": {"p": [0.1]}}),
    ("empty systems", {"systems": []}),
    ("system neither path nor spec", {"systems": [3]}),
    ("inline spec with an unknown key", {"systems": [{"plant": {"A": 2, "B": 1}, "bogus": 1}]}),
    ("inline spec with p above 1", {"systems": [{"plant": {"A": 2, "B": 1}, "loss": {"model": "bernoulli", "p": 2}}]}),
    ("unknown top-level key", {"systems": ["a.json"], "threads": 2}),
    ("unknown sweep", {"systems": ["a.json"], "sweeps": {"r": [0.1]}}),
    ("p sweep above 1", {"systems": ["a.json"], "sweeps": {"p": [0.5, 1.5]}}),
    ("negative capacity sweep", {"systems": ["a.json"], "sweeps": {"capacity_bits": [-1]}}),
    ("capacity sweep null", {"systems": ["a.json"], "sweeps": {"capacity_bits": [None]}}),
    ("unknown estimator", {"systems": ["a.json"], "estimator": "magic"}),
    ("trajectories 0", {"systems": ["a.json"], "trajectories": 0}),
    ("steps 1.5", {"systems": ["a.json"], "steps": 1.5}),
    ("seed negative", {"systems": ["a.json"], "seed": -1}),
    ("name not a string", {"systems": ["a.json"], "name": 1}),
]

# The schemas must be strict: each (command name, JSON pointer, new value) spoils one real
# output of COMMANDS (DELETE removes the key) and the result must be rejected.
DELETE = object()
MUTATIONS = [
    ("analyze paper-bernoulli-scalar", "/bernoulli/critical_p_exact", None),  # a NaN, as nlohmann prints it
    ("analyze paper-bernoulli-scalar", "/norms/A_spectral_norm", DELETE),
    ("analyze paper-bernoulli-scalar", "/gain/L", [2.9]),
    ("analyze paper-bernoulli-scalar", "/bernoulli/mean_square_stable", False),
    ("analyze paper-bernoulli-scalar", "/provenance/bernoulli.critical_p_paper", "exact: Theorem 7"),
    ("analyze paper-bernoulli-scalar", "/capacity/bits", "inf"),
    ("analyze paper-markov-scalar", "/markov/paper_verdict_differs", True),
    ("analyze paper-markov-scalar", "/markov/operator_spectral_radius", None),
    ("simulate paper-bernoulli-scalar plain", "/theory", "paper"),
    ("simulate paper-bernoulli-scalar plain", "/final/mean", "nan"),
    ("simulate paper-bernoulli-scalar plain", "/final_quantiles", DELETE),
    ("simulate paper-bernoulli-scalar plain", "/diverged", None),
    ("simulate paper-markov-scalar importance", "/tilt", DELETE),
    ("region paper-markov-scalar --grid 20", "/boundary/0/rho", 0.99),
    ("region paper-markov-scalar --grid 20", "/areas/both_stable", None),
    ("region paper-bernoulli-scalar --grid 20", "/exact/critical_p", None),
    ("curves paper-bernoulli-scalar", "/series/0/p_data_rate/5", 1.5),
    ("design pendulum-2x2 max-loss-tolerance", "/gain/L", None),
    ("design pendulum-2x2 max-loss-tolerance", "/spectral_norm_feasible", True),
    ("identify pendulum log", "/robust/scale", 1.0),
    ("identify pendulum log", "/loss/q", 0.5),
    ("bench lyapunov --n 6", "/methods/kronecker", DELETE),
    ("bench analyze --n 6", "/parts/critical_p/median_seconds", -1.0),
    ("bench analyze --n 6", "/dense_reference_agrees", "yes"),
    ("bench region --grid 20 --n 3", "/identical_across_thread_counts", False),
    ("bench simulate", "/normals_per_second", None),
]
# Error objects the error schema must refuse.
INVALID_ERRORS = [
    ("error without message", {"error": {"field": "plant.B"}}),
    ("error with an extra key", {"error": {"field": "plant.B", "message": "m", "code": 2}}),
    ("field not a string", {"error": {"field": None, "message": "m"}}),
]

COMMAND_TIMEOUT_S = 120


# ---- machinery --------------------------------------------------------------------------
class StrictJSONError(ValueError):
    pass


def _reject_constant(name):
    raise StrictJSONError(f"non-JSON number {name}")


def _finite_float(text):
    value = float(text)
    if not math.isfinite(value):
        raise StrictJSONError(f"number {text} overflows a double")
    return value


def _no_duplicates(pairs):
    seen = {}
    for key, value in pairs:
        if key in seen:
            raise StrictJSONError(f"duplicate key {key!r}")
        seen[key] = value
    return seen


def strict_loads(text):
    """JSON as docs/cli.md promises it: no NaN/Infinity, no overflow, no duplicate keys."""
    return json.loads(text, parse_constant=_reject_constant, parse_float=_finite_float,
                      object_pairs_hook=_no_duplicates)


def load_file(path):
    return strict_loads(pathlib.Path(path).read_text(encoding="utf-8"))


class Schemas:
    """Validators for the files of the schemas folder; relative $refs ("common.schema.json",
    "spec.schema.json") resolve to files of that folder, with jsonschema 4.10 (RefResolver)
    and with jsonschema >= 4.18 (referencing)."""

    def __init__(self, folder):
        self.folder = pathlib.Path(folder).resolve()
        self._cache = {}

    def path(self, name):
        return self.folder / name

    def exists(self, name):
        return self.path(name).is_file()

    def validator(self, name):
        if name not in self._cache:
            path = self.path(name)
            schema = load_file(path)
            cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
            cls.check_schema(schema)
            self._cache[name] = self._make(cls, schema, path.as_uri())
        return self._cache[name]

    @staticmethod
    def _make(cls, schema, uri):
        try:
            import referencing
            import referencing.jsonschema
        except ImportError:
            referencing = None
        if referencing is not None:
            def retrieve(target):
                parsed = urllib.parse.urlparse(target)
                if parsed.scheme != "file":
                    raise ValueError(f"refusing to fetch {target}")
                contents = load_file(urllib.request.url2pathname(parsed.path))
                return referencing.Resource.from_contents(
                    contents, default_specification=referencing.jsonschema.DRAFT202012)
            try:
                return cls(dict(schema, **{"$id": schema.get("$id", uri)}),
                           registry=referencing.Registry(retrieve=retrieve))
            except TypeError:  # a jsonschema older than its referencing
                pass
        return cls(schema, resolver=jsonschema.RefResolver(base_uri=uri, referrer=schema))

    def errors(self, name, document):
        """Up to three readable validation errors ([] when valid)."""
        found = sorted(self.validator(name).iter_errors(document),
                       key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path))))
        out = []
        for error in found[:3]:
            where = "/" + "/".join(map(str, error.absolute_path))
            message = error.message if len(error.message) <= 160 else error.message[:157] + "..."
            out.append(f"at {where}: {message}")
        if len(found) > 3:
            out.append(f"(+{len(found) - 3} more)")
        return out


class Report:
    def __init__(self):
        self.passed = 0
        self.failed = 0
        self.skipped = 0

    def check(self, name, problems):
        """problems: [] (pass) or a list of strings (fail)."""
        if problems:
            self.failed += 1
            print(f"FAIL {name}: " + "; ".join(problems), flush=True)
        else:
            self.passed += 1
            print(f"PASS {name}", flush=True)

    def skip(self, name, why):
        self.skipped += 1
        print(f"SKIP {name}: {why}", flush=True)


def expand(text, context):
    if not isinstance(text, str):
        return text
    for key, value in context.items():
        text = text.replace("{" + key + "}", str(value))
    return text


def expand_document(document, context):
    if isinstance(document, dict):
        return {k: expand_document(v, context) for k, v in document.items()}
    if isinstance(document, list):
        return [expand_document(v, context) for v in document]
    return expand(document, context)


def run_covop(covop, args):
    start = time.monotonic()
    try:
        proc = subprocess.run([covop] + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              stdin=subprocess.DEVNULL, timeout=COMMAND_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None, "", f"timed out after {COMMAND_TIMEOUT_S} s", time.monotonic() - start
    return (proc.returncode, proc.stdout.decode("utf-8", "replace"), proc.stderr.decode("utf-8", "replace"),
            time.monotonic() - start)


def validate_text(schemas, schema, text, what):
    try:
        document = strict_loads(text)
    except (ValueError, StrictJSONError) as error:
        return [f"{what} is not strict JSON ({error})"]
    return schemas.errors(schema, document)


def brief(text, limit=300):
    text = " | ".join(line for line in text.strip().splitlines() if line.strip())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def check_schema_files(schemas, report):
    for path in sorted(schemas.folder.glob("*.schema.json")):
        try:
            schemas.validator(path.name)
            report.check(f"schema {path.name} is a valid JSON Schema", [])
        except Exception as error:  # noqa: BLE001 -- any failure is this check's failure
            report.check(f"schema {path.name} is a valid JSON Schema", [f"{type(error).__name__}: {error}"])


def check_specs(schemas, report, covop, examples, scratch):
    examples_found = sorted(pathlib.Path(examples).glob("*.json"))
    if not examples_found:
        report.check("examples/*.json present", [f"no .json files in {examples}"])
    for path in examples_found:
        try:
            problems = schemas.errors("spec.schema.json", load_file(path))
        except (ValueError, StrictJSONError) as error:
            problems = [f"not strict JSON ({error})"]
        report.check(f"spec example {path.name} is valid", problems)

    folder = pathlib.Path(scratch) / "specs"
    folder.mkdir(parents=True, exist_ok=True)
    for valid, cases in ((True, VALID_SPECS), (False, INVALID_SPECS)):
        for index, (name, document) in enumerate(cases):
            text = document if isinstance(document, str) else json.dumps(document)
            path = folder / f"{'valid' if valid else 'invalid'}-{index:02d}.json"
            path.write_text(text + "\n", encoding="utf-8")
            try:
                errors = schemas.errors("spec.schema.json", strict_loads(text))
            except (ValueError, StrictJSONError) as error:
                errors = [f"not strict JSON ({error})"]
            problems = []
            if valid and errors:
                problems.append("schema rejects it: " + "; ".join(errors))
            if not valid and not errors:
                problems.append("schema accepts it")
            rc, _, stderr, _ = run_covop(covop, ["analyze", str(path), "--json"])
            if valid and rc != 0:
                problems.append(f"covop analyze exits {rc} ({brief(stderr, 160)})")
            if not valid and rc != 2:
                problems.append(f"covop analyze exits {rc}, expected 2 (the parser accepts it)")
            label = "valid spec (schema and covop accept)" if valid else "invalid spec (schema and covop refuse)"
            report.check(f"{label}: {name}", problems)


def check_batches(schemas, report, context):
    if not schemas.exists("batch.schema.json"):
        report.check("batch schema", ["schemas/batch.schema.json is missing"])
        return
    for valid, cases in ((True, VALID_BATCHES), (False, INVALID_BATCHES)):
        for name, document in cases:
            errors = schemas.errors("batch.schema.json", expand_document(document, context))
            if valid:
                report.check(f"valid batch accepted: {name}", errors)
            else:
                report.check(f"invalid batch rejected: {name}", [] if errors else ["schema accepts it"])


def check_commands(schemas, report, covop, context):
    outputs = {}
    for command in COMMANDS:
        if not schemas.exists(command.schema):
            report.skip(command.name, f"schemas/{command.schema} does not exist yet")
            continue
        args = [expand(a, context) for a in command.args]
        rc, stdout, stderr, seconds = run_covop(covop, args)
        if rc != 0:
            report.check(f"{command.name} ({command.schema})", [f"exit status {rc}: {brief(stderr)}"])
            continue
        problems = validate_text(schemas, command.schema, stdout, "stdout")
        for path, schema in command.also:
            path = pathlib.Path(expand(path, context))
            if not path.is_file():
                problems.append(f"{path.name} was not written")
                continue
            problems += [f"{path.name} {p}" for p in validate_text(schemas, schema, path.read_text(encoding="utf-8"), path.name)]
        report.check(f"{command.name} ({command.schema}, {seconds:.1f} s)", problems)
        if not problems:  # the mutation checks spoil valid outputs only
            outputs[command.name] = strict_loads(stdout)
    return outputs


def fnv1a64(data):
    value = 14695981039346656037
    for byte in data:
        value = ((value ^ byte) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return f"fnv1a64:{value:016x}"


def check_spec_hash(report, outputs, examples):
    name = "analyze paper-bernoulli-scalar"
    if name not in outputs:
        return
    expected = fnv1a64((pathlib.Path(examples) / "paper-bernoulli-scalar.json").read_bytes())
    got = outputs[name].get("spec_hash")
    report.check("analyze spec_hash is FNV-1a 64 of the spec file's bytes",
                 [] if got == expected else [f"spec_hash {got!r}, expected {expected!r}"])


def _apply(document, pointer, value):
    """A deep copy of document with the JSON pointer's target replaced (or deleted)."""
    document = json.loads(json.dumps(document))
    parts = [p.replace("~1", "/").replace("~0", "~") for p in pointer.lstrip("/").split("/")]
    target = document
    for part in parts[:-1]:
        target = target[int(part)] if isinstance(target, list) else target[part]
    last = int(parts[-1]) if isinstance(target, list) else parts[-1]
    if value is DELETE:
        del target[last]
    else:
        target[last] = value
    return document


def check_mutations(schemas, report, outputs):
    by_name = {c.name: c for c in COMMANDS}
    for name, pointer, value in MUTATIONS:
        shown = "deleted" if value is DELETE else json.dumps(value)
        label = f"schema refuses {name} with {pointer} {shown}"
        if name not in outputs:
            report.skip(label, "no valid output of that command to spoil")
            continue
        try:
            spoiled = _apply(outputs[name], pointer, value)
        except (KeyError, IndexError, ValueError, TypeError) as error:
            report.check(label, [f"cannot apply ({type(error).__name__}: {error})"])
            continue
        report.check(label, [] if schemas.errors(by_name[name].schema, spoiled) else ["schema accepts it"])
    for name, document in INVALID_ERRORS:
        report.check(f"error schema refuses: {name}", [] if schemas.errors("error.schema.json", document) else ["schema accepts it"])


def check_errors(schemas, report, covop, context):
    folder = pathlib.Path(context["scratch"]) / "bad"
    folder.mkdir(parents=True, exist_ok=True)
    files = {}
    for key, text in BAD_FILES.items():
        files[f"bad:{key}"] = folder / f"{key}.json"
        files[f"bad:{key}"].write_text(text, encoding="utf-8")
    context = dict(context, **files)
    for name, args, field in ERRORS:
        rc, stdout, stderr, _ = run_covop(covop, [expand(a, context) for a in args])
        problems = []
        if rc != 2:
            problems.append(f"exit status {rc}, expected 2")
        if stdout.strip():
            problems.append(f"wrote to stdout: {brief(stdout, 120)}")
        objects = [line for line in stderr.splitlines() if line.startswith("{")]
        if len(objects) != 1:
            problems.append(f"expected one JSON line on stderr, got {len(objects)}: {brief(stderr, 200)}")
        else:
            problems += validate_text(schemas, "error.schema.json", objects[0], "stderr error object")
            if not problems:
                got = strict_loads(objects[0])["error"]["field"]
                if got != field:
                    problems.append(f"error.field is {got!r}, expected {field!r}")
        report.check(f"{name} (error.schema.json)", problems)


def check_docs_table(report, schemas_dir):
    """docs/json.md's table names every schema in schemas/ and no other (the reference
    cannot drift from the contracts)."""
    docs = schemas_dir.resolve().parent / "docs" / "json.md"
    problems = []
    if not docs.exists():
        problems.append(f"{docs} is missing")
    else:
        import re
        named = set(re.findall(r"^\| `([a-z-]+\.schema\.json)` \|", docs.read_text(encoding="utf-8"), re.M))
        present = {path.name for path in schemas_dir.glob("*.schema.json")}
        for name in sorted(present - named):
            problems.append(f"docs/json.md does not list {name}")
        for name in sorted(named - present):
            problems.append(f"docs/json.md lists {name}, which schemas/ does not have")
    report.check("docs/json.md lists every schema", problems)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--covop", required=True, help="the covop binary")
    parser.add_argument("--examples", required=True, help="the examples folder (spec files)")
    parser.add_argument("--schemas", required=True, help="the schemas folder")
    parser.add_argument("--scratch", required=True, help="a folder for outputs (created if missing)")
    options = parser.parse_args()

    scratch = pathlib.Path(options.scratch).resolve()
    scratch.mkdir(parents=True, exist_ok=True)
    examples = pathlib.Path(options.examples).resolve()
    context = {"examples": examples, "scratch": scratch}
    schemas = Schemas(options.schemas)
    report = Report()
    start = time.monotonic()

    check_schema_files(schemas, report)
    check_docs_table(report, pathlib.Path(options.schemas))
    if schemas.exists("spec.schema.json"):
        check_specs(schemas, report, options.covop, examples, scratch)
    else:
        report.check("spec schema", ["schemas/spec.schema.json is missing"])
    check_batches(schemas, report, context)
    (scratch / "batch.json").write_text(json.dumps(expand_document(RUNNABLE_BATCH, context), indent=2) + "\n",
                                        encoding="utf-8")
    (scratch / "specs").mkdir(exist_ok=True)
    for name, document in SCRATCH_SPECS.items():
        (scratch / "specs" / f"{name}.json").write_text(json.dumps(document) + "\n", encoding="utf-8")
    outputs = check_commands(schemas, report, options.covop, context)
    check_spec_hash(report, outputs, examples)
    check_mutations(schemas, report, outputs)
    if schemas.exists("error.schema.json"):
        check_errors(schemas, report, options.covop, context)
    else:
        report.check("error schema", ["schemas/error.schema.json is missing"])

    if report.skipped:
        print(f"({report.skipped} skipped; {time.monotonic() - start:.1f} s)")
    else:
        print(f"({time.monotonic() - start:.1f} s)")
    print(f"{report.passed} passed, {report.failed} failed")
    return 1 if report.failed else 0


if __name__ == "__main__":
    sys.exit(main())
