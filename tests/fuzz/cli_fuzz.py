#!/usr/bin/env python3
"""Mutation fuzzer for the covop command line.

Starts from the specs and batches in examples/, mutates them (extreme and non-finite-looking
numbers, wrong types, missing/duplicate/unknown keys, zero, huge or defective matrices,
hostile strings, invalid UTF-8, truncation, random bytes) and runs them through every
command with small, fast settings. Each run is classified:

  crash   killed by a signal (SIGSEGV, SIGABRT, a sanitizer abort), or a sanitizer report
  hang    still running after --timeout seconds
  nan     "nan" printed in stdout or in a written file
  inf     "inf" printed (infinite capacities and bounds are written so: examined, not failed)
  exit1   exit code 1 (an internal error: each one is a bug, or documented as internal)
  other   any exit code but 0, 1, 2
  ok      exit 0 or 2 (an answer, or bad input named with its rule)

Usage: cli_fuzz.py --covop build/apps/covop --cases 3000 [--seed 1] [--jobs 2]
                   [--timeout 20] [--report DIR]
Exit status 1 when any crash, hang, nan or other was found (exit1 cases are listed, and
fail the run with --strict). Python 3 standard library only.
"""
import argparse
import concurrent.futures
import copy
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

EXTREME_NUMBERS = [0, -0.0, 1, -1, 0.5, 1e-300, -1e-300, 5e-324, 1e-16, 1 - 1e-16, 1 + 1e-15, 1e154, -1e154,
                   1e200, 1e300, -1e300, 1.7976931348623157e308, 2 ** 63, 2 ** 64 - 1, -(2 ** 63), 1e3, 12.5,
                   1e-8, 1e8, 3.9, 0.9999999, 1e50, 1e38, 9e37, 1e37]
HOSTILE_STRINGS = ["", "x\n!touch INJECTED\n#", "a'b", "`touch INJECTED`", "$(touch INJECTED)", "!touch INJECTED",
                   "</script><script>alert(1)</script>", "\u0000", "\u001b[31mred", "é" * 50, "x" * 5000,
                   "inf", "nan", "-inf", "bernoulli", "markov", "ideal", "zoom", "finite", "\\", "%s%n"]
# A NaN printed as a word ("nan", "-nan", "NaN"): never an answer.
NAN_PATTERN = re.compile(rb"(?<![A-Za-z_])-?nan(?![A-Za-z_(])", re.IGNORECASE)
# "inf" as a word: covop writes infinite capacity and infinite bounds as "inf" (documented),
# so these are counted apart ("inf") for a person to examine, and do not fail the run.
INF_PATTERN = re.compile(rb"(?<![A-Za-z_])-?(inf|infinity)(?![A-Za-z_(])", re.IGNORECASE)
# Embedded figures (base64) contain any letters.
BASE64_PATTERN = re.compile(rb"data:image/png;base64,[A-Za-z0-9+/=]*")
SANITIZER_PATTERN = re.compile(rb"(AddressSanitizer|UndefinedBehaviorSanitizer|runtime error:|LeakSanitizer)")


def load_seeds():
    specs, batches = [], []
    examples = os.path.join(ROOT, "examples")
    for name in sorted(os.listdir(examples)):
        if name.endswith(".json"):
            with open(os.path.join(examples, name), encoding="utf-8") as f:
                specs.append(json.load(f))
    batch_dir = os.path.join(examples, "batches")
    for name in sorted(os.listdir(batch_dir)):
        if name.endswith(".json"):
            with open(os.path.join(batch_dir, name), encoding="utf-8") as f:
                batch = json.load(f)
            # Inline the systems so the batch does not depend on where it is written.
            inline = []
            for system in batch["systems"]:
                if isinstance(system, str):
                    with open(os.path.normpath(os.path.join(batch_dir, system)), encoding="utf-8") as f:
                        inline.append(json.load(f))
                else:
                    inline.append(system)
            batch["systems"] = inline
            batches.append(batch)
    return specs, batches


def paths(value, prefix=()):
    """Every (path, value) in a JSON document."""
    yield prefix, value
    if isinstance(value, dict):
        for k, v in value.items():
            yield from paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from paths(v, prefix + (i,))


def set_at(doc, path, value):
    if not path:
        return value
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return doc


def delete_at(doc, path):
    if not path:
        return doc
    target = doc
    for key in path[:-1]:
        target = target[key]
    del target[path[-1]]
    return doc


def random_matrix(rng, rows, cols, scale):
    return [[rng.choice([0.0, scale, -scale, rng.uniform(-1, 1) * scale]) for _ in range(cols)] for _ in range(rows)]


def mutate_plant(rng, doc):
    """Plants the fuzz rounds found interesting: zero, defective, scaled, large."""
    if not isinstance(doc.get("plant"), dict):
        doc["plant"] = {"A": 2.0, "B": 1.0}
    plant = doc["plant"]
    kind = rng.randrange(6)
    if kind == 0:  # a zero n x n plant
        n = rng.choice([1, 2, 5, 20])
        plant["A"] = [[0.0] * n for _ in range(n)]
        plant["B"] = [[rng.choice([0.0, 1.0])] for _ in range(n)]
        doc.pop("gain", None)
        plant.pop("W", None), plant.pop("P0", None)
    elif kind == 1:  # a defective Jordan block, scaled
        n = rng.choice([2, 3, 5])
        scale = rng.choice([1.0, 1e8, 1e37, 1e50, 1e154, 1e-154])
        plant["A"] = [[(1.1 if i == j else (1.0 if j == i + 1 else 0.0)) * scale for j in range(n)] for i in range(n)]
        plant["B"] = [[1.0] for _ in range(n)]
        plant.pop("W", None), plant.pop("P0", None)
        doc["gain"] = {"lqr": {}} if rng.random() < 0.5 else {"L": [[rng.choice([0.0, 1.0, scale]) for _ in range(n)]]}
    elif kind == 2:  # the given matrices scaled
        scale = rng.choice([1e154, 1e200, 1e-300, 1e37, 1e50, -1.0, 0.0])
        for key in ("A", "B", "W", "P0"):
            if key in plant and rng.random() < 0.5:
                plant[key] = json.loads(json.dumps(plant[key]), parse_float=lambda s: float(s) * scale,
                                        parse_int=lambda s: float(s) * scale)
    elif kind == 3:  # a random larger plant with LQR
        n = rng.choice([size for size in (6, 12, 30, 80) if size <= MAX_STATES] or [6])
        plant["A"] = [[rng.gauss(0, 1.0 / n ** 0.5) * 1.5 for _ in range(n)] for _ in range(n)]
        plant["B"] = [[rng.gauss(0, 1)] for _ in range(n)]
        plant.pop("W", None), plant.pop("P0", None)
        doc["gain"] = {"lqr": {}}
        doc["channel"] = {"capacity_bits": rng.choice([0, 1e-300, 1e300, 1e6, 64, "inf"])}
    elif kind == 4:  # A = 2 with an enormous L
        plant["A"], plant["B"] = 2.0, 1.0
        plant.pop("W", None), plant.pop("P0", None)
        doc["gain"] = {"L": rng.choice([1e200, 1e154, -1e300, 2.0, 1.0, 3.0, 1e50])}
    else:  # W or P0 extreme / not PSD
        n = len(plant["A"]) if isinstance(plant.get("A"), list) else 1
        plant[rng.choice(["W", "P0"])] = random_matrix(rng, n, n, rng.choice([1e300, 1e-300, 1.0, -1.0]))
    return doc


def mutate_document(rng, doc, is_batch):
    doc = copy.deepcopy(doc)
    if is_batch and rng.random() < 0.4:
        target_index = rng.randrange(len(doc["systems"]))
        doc["systems"][target_index] = mutate_document(rng, doc["systems"][target_index], False)
        return doc
    choice = rng.randrange(10)
    all_paths = list(paths(doc))[1:]
    if choice <= 2 and all_paths:  # replace a number (or anything) with an extreme number
        path, _ = rng.choice(all_paths)
        set_at(doc, path, rng.choice(EXTREME_NUMBERS))
    elif choice == 3 and all_paths:  # a wrong type
        path, _ = rng.choice(all_paths)
        set_at(doc, path, rng.choice([None, True, "1", [], {}, [[]], [1, 2], [[1], [2, 3]], [[[1]]]]))
    elif choice == 4 and all_paths:  # delete a key
        path, _ = rng.choice(all_paths)
        delete_at(doc, path)
    elif choice == 5:  # an unknown key (a typo of a real one)
        keys = [p for p, v in paths(doc) if isinstance(v, dict)]
        container = rng.choice(keys) if keys else ()
        target = doc
        for key in container:
            target = target[key]
        if target:
            key = rng.choice(list(target))
            target[key[:-1] + "x" if key else "x"] = 1
    elif choice == 6 and not is_batch:
        mutate_plant(rng, doc)
    elif choice == 7:  # loss extremes
        if is_batch:
            doc["sweeps"] = {k: [rng.choice([0, 1e-300, 1e-16, 0.5, 1 - 1e-16, 1, 1.5, -0.0])] for k in ("p", "q")
                             if rng.random() < 0.8}
        else:
            model = rng.choice(["bernoulli", "markov"])
            loss = {"model": model, "p": rng.choice([0, 1e-300, 1e-16, 1e-8, 0.5, 1 - 1e-16, 1])}
            if model == "markov":
                loss["q"] = rng.choice([0, 1e-300, 1e-16, 0.5, 1 - 1e-16, 1])
                if rng.random() < 0.3:
                    loss["pi0"] = rng.choice([0, 1, 0.5])
            doc["loss"] = loss
    elif choice == 8:  # a hostile string somewhere a string goes
        key = "name" if not is_batch or rng.random() < 0.5 else "estimator"
        doc[key] = rng.choice(HOSTILE_STRINGS)
    else:  # simulation / batch counts
        target = doc if is_batch else doc.setdefault("simulation", {})
        target[rng.choice(["steps", "trajectories", "seed"])] = rng.choice(
            [0, 1, 2, 8, 1e3, 2 ** 64 - 1, -1, 2 ** 63, 1.5, "10"])
    return doc


def serialize(rng, doc):
    text = json.dumps(doc, ensure_ascii=rng.random() < 0.5).encode("utf-8")
    r = rng.random()
    if r < 0.08:  # an invalid UTF-8 byte inside a string, or after a key
        i = text.find(b'"name": "')
        i = i + 9 if i >= 0 else rng.randrange(len(text) + 1)
        text = text[:i] + bytes([rng.choice([0xFF, 0xC3, 0x80, 0xED, 0xF5])]) + text[i:]
    elif r < 0.11:  # UTF-16
        text = text.decode("utf-8").encode(rng.choice(["utf-16", "utf-16-le"]))
    elif r < 0.15:  # truncated
        text = text[:rng.randrange(len(text) + 1)]
    elif r < 0.19:  # random bytes flipped
        data = bytearray(text)
        for _ in range(rng.randrange(1, 4)):
            if data:
                data[rng.randrange(len(data))] = rng.randrange(256)
        text = bytes(data)
    elif r < 0.22:  # a duplicate key
        text = text.replace(b"{", b'{"name": "dup", ', 1) if b'"name"' in text else text.replace(b'{"', b'{"plant": 1, "', 1)
    return text


def command_for(rng, kind, spec_path, out_dir):
    """A command line with small, fast settings."""
    def maybe(flag, values, probability=0.3):
        return [flag, str(rng.choice(values))] if rng.random() < probability else []

    pq = [0, 1e-300, 1e-16, 0.1, 0.5, 1, 1 - 1e-16, 1.5, -0.1, "nan", "inf"]
    json_flag = ["--json"] if rng.random() < 0.5 else []
    if kind == "batch":
        return ["verify", spec_path, "--out", os.path.join(out_dir, "v")] + json_flag
    command = rng.choice(["analyze", "analyze", "lyapunov", "region", "simulate", "simulate", "design", "curves"])
    if command == "analyze":
        return ["analyze", spec_path] + maybe("--p", pq) + maybe("--q", pq) + json_flag
    if command == "lyapunov":
        return ["lyapunov", spec_path] + maybe("--p", pq) + maybe("--method", ["auto", "kronecker", "splitting",
                                                                               "krylov"]) + json_flag
    if command == "region":
        return ["region", spec_path, "--grid", str(rng.choice([2, 3, 8, 12])), "--out",
                os.path.join(out_dir, "r")] + maybe("--model", ["bernoulli", "markov"]) + maybe(
            "--capacity", [0, 1e-300, 6, 1e300]) + json_flag
    if command == "simulate":
        estimator = rng.choice(["plain", "conditional", "importance", "enumerate"])
        steps = rng.choice([1, 2, 10, 30]) if estimator != "enumerate" else rng.choice([1, 4, 8])
        return ["simulate", spec_path, "--estimator", estimator, "--trajectories", str(rng.choice([1, 2, 50, 300])),
                "--steps", str(steps), "--quiet", "--out", os.path.join(out_dir, "s")] + maybe(
            "--on-loss", ["zero", "hold"]) + maybe("--quantizer", ["ideal", "finite", "zoom"]) + json_flag
    if command == "design":
        objective = rng.choice(["lqr", "max-loss-tolerance", "norm-constrained-lqr", "min-cost-at-loss"])
        extra = ["--p-required", str(rng.choice([0.1, 0.5, 1e-300, 1]))] if objective == "min-cost-at-loss" else []
        return ["design", spec_path, "--objective", objective, "--max-evaluations", "60"] + extra + maybe(
            "--p", pq) + json_flag
    return ["curves", spec_path, "--capacity", "0:4:1", "--out", os.path.join(out_dir, "c")] + json_flag


def find_non_finite(blob, pattern=NAN_PATTERN):
    blob = BASE64_PATTERN.sub(b"", blob)
    match = pattern.search(blob)
    return None if not match else blob[max(0, match.start() - 60):match.end() + 20].decode("utf-8", "replace")


def run_case(covop, case_id, kind, text, rng_seed, timeout, report_dir, env):
    rng = random.Random(rng_seed)
    work = tempfile.mkdtemp(prefix=f"covop-fuzz-{case_id}-")
    try:
        spec_path = os.path.join(work, "input.json")
        with open(spec_path, "wb") as f:
            f.write(text)
        argv = command_for(rng, kind, spec_path, work)
        start = time.monotonic()
        try:
            proc = subprocess.run([covop] + argv, cwd=work, capture_output=True, timeout=timeout, env=env)
            rc, out, err = proc.returncode, proc.stdout, proc.stderr
        except subprocess.TimeoutExpired as e:
            rc, out, err = None, e.stdout or b"", e.stderr or b""
        seconds = time.monotonic() - start
        files = b""
        for folder, _, names in os.walk(work):
            for name in names:
                if name.endswith((".csv", ".json", ".md", ".html")) and name != "input.json":
                    with open(os.path.join(folder, name), "rb") as f:
                        files += f.read()
        injected = os.path.exists(os.path.join(work, "INJECTED")) or any(
            os.path.exists(os.path.join(work, d, "INJECTED")) for d in ("r", "s", "v", "c"))
        if rc is None:
            status = "hang"
        elif rc < 0 or SANITIZER_PATTERN.search(err):
            status = "crash"
        elif injected:
            status = "injection"
        elif rc == 1:
            status = "exit1"
        elif rc not in (0, 2):
            status = "other"
        else:
            status = "ok"
        detail = ""
        if status == "ok" and rc == 0:
            # A name like "-inf" is echoed as given: only numbers count.
            names = []
            try:
                doc = json.loads(text)
                docs = doc.get("systems", []) + [doc] if isinstance(doc, dict) else []
                names = [d["name"].encode() for d in docs if isinstance(d, dict) and isinstance(d.get("name"), str)]
            except (ValueError, AttributeError, TypeError):
                pass
            for name in names:
                if name:
                    out, files = out.replace(name, b""), files.replace(name, b"")
            found = find_non_finite(out) or find_non_finite(files)
            if found:
                status, detail = "nan", found
            else:
                found = find_non_finite(out, INF_PATTERN) or find_non_finite(files, INF_PATTERN)
                if found:
                    status, detail = "inf", found
        if status == "ok" and rc == 2 and b"--json" in b" ".join(a.encode() for a in argv):
            # With --json the error object must always be written (and be JSON).
            last = err.strip().splitlines()[-1:] or [b""]
            line = next((l for l in reversed(err.splitlines()) if l.startswith(b'{"error"')), None)
            try:
                json.loads(line) if line else (_ for _ in ()).throw(ValueError())
            except ValueError:
                status, detail = "nojsonerror", last[0].decode("utf-8", "replace")
        record = {"case": case_id, "status": status, "rc": rc, "seconds": round(seconds, 3),
                  "argv": argv, "stderr_tail": err[-400:].decode("utf-8", "replace"), "detail": detail}
        if status != "ok" and report_dir:
            keep = os.path.join(report_dir, f"case-{case_id:05d}-{status}")
            os.makedirs(keep, exist_ok=True)
            shutil.copy(spec_path, os.path.join(keep, "input.json"))
            with open(os.path.join(keep, "record.json"), "w") as f:
                json.dump(record, f, indent=1)
        return record
    finally:
        shutil.rmtree(work, ignore_errors=True)


MAX_STATES = 80  # --max-states


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--covop", required=True)
    parser.add_argument("--cases", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=20)
    parser.add_argument("--budget", type=float, default=0, help="stop starting cases after this many seconds")
    parser.add_argument("--report", default="", help="folder for reproducers of non-ok cases")
    parser.add_argument("--strict", action="store_true", help="exit 1 cases fail the run too")
    parser.add_argument("--max-states", type=int, default=80,
                        help="largest random plant (30 and 80 states take minutes in region: slow, not hung)")
    args = parser.parse_args()
    global MAX_STATES
    MAX_STATES = args.max_states
    covop = os.path.abspath(args.covop)
    specs, batches = load_seeds()
    rng = random.Random(args.seed)
    env = dict(os.environ, OMP_NUM_THREADS="1", COVOP_NO_PROGRESS="1")
    cases = []
    for case_id in range(args.cases):
        is_batch = rng.random() < 0.12
        seed_doc = rng.choice(batches if is_batch else specs)
        doc = seed_doc
        for _ in range(rng.choice([1, 1, 2, 3])):
            try:
                doc = mutate_document(rng, doc, is_batch)
            except (TypeError, KeyError, IndexError, AttributeError):
                pass  # a mutation that does not fit what earlier ones left: skip it
        if is_batch:  # keep verify runs short whatever the mutation did
            doc.setdefault("trajectories", 200)
            doc.setdefault("steps", 16)
            if isinstance(doc.get("trajectories"), (int, float)) and not isinstance(doc["trajectories"], bool):
                doc["trajectories"] = min(doc["trajectories"], 400) if doc["trajectories"] > 0 else doc["trajectories"]
            if isinstance(doc.get("steps"), (int, float)) and not isinstance(doc["steps"], bool):
                doc["steps"] = min(doc["steps"], 40) if doc["steps"] > 8 else doc["steps"]
            if isinstance(doc.get("systems"), list):
                doc["systems"] = doc["systems"][:2]
        text = serialize(rng, doc)
        cases.append((case_id, "batch" if is_batch else "spec", text, rng.randrange(2 ** 32)))
    if args.report:
        os.makedirs(args.report, exist_ok=True)
    counts = {}
    records = []
    start = time.monotonic()
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = []
        for case in cases:
            futures.append(pool.submit(
                lambda c=case: None if args.budget and time.monotonic() - start > args.budget else
                run_case(covop, c[0], c[1], c[2], c[3], args.timeout, args.report, env)))
        for future in futures:
            record = future.result()
            if record is None:
                continue
            records.append(record)
            counts[record["status"]] = counts.get(record["status"], 0) + 1
    commands = {}
    for record in records:
        commands[record["argv"][0]] = commands.get(record["argv"][0], 0) + 1
    summary = {"cases": len(records), "seconds": round(time.monotonic() - start, 1), "counts": counts,
               "commands": commands}
    print(json.dumps(summary))
    for record in records:
        if record["status"] != "ok":
            print(f"{record['status']}: case {record['case']} covop {' '.join(record['argv'][:1])} rc={record['rc']}"
                  f" :: {record['detail'] or record['stderr_tail'].strip().splitlines()[-1:] }")
    bad = sum(counts.get(k, 0) for k in ("crash", "hang", "nan", "other", "injection", "nojsonerror"))
    if args.strict:
        bad += counts.get("exit1", 0)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
