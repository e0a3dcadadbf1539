#!/bin/sh
# Best of N runs of `covop bench simulate` (1 thread, 2 threads, draws) and of
# tools/numpy_loop.py, measured back to back. Other load on the machine (a parallel build)
# lowers the 2-thread figure most, so take the best of several runs.
# Usage: tools/bench_simulate.sh [runs] [covop binary]   (from the repository root)
runs=${1:-5}
covop=${2:-./build/apps/covop}
i=0
while [ "$i" -lt "$runs" ]; do
  "$covop" bench simulate --json
  i=$((i + 1))
done | /usr/bin/python3 -c '
import json, sys
text = sys.stdin.read()
dec, i, runs = json.JSONDecoder(), 0, []
while i < len(text):
    if text[i].isspace():
        i += 1
        continue
    obj, i = dec.raw_decode(text, i)
    runs.append(obj)
one = max(r["steps_per_second_1thread"] for r in runs)
two = max(r["steps_per_second_2threads"] for r in runs)
draws = max(r["normals_per_second"] for r in runs)
print(f"covop (best of {len(runs)}): 1 thread {one:.3g}, 2 threads {two:.3g} (x{two / one:.2f}), draws {draws:.3g}/s")
'
OPENBLAS_NUM_THREADS=1 /usr/bin/python3 tools/numpy_loop.py
