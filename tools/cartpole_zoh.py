#!/usr/bin/env python3
"""Writes examples/cartpole-100hz.json: the cart-pole linearised about the upright pole,
discretised by zero-order hold at dt = 0.01 s.

Model (point mass m on a massless rod of length l, cart mass M, no friction, g = 9.81):
  x'' = (u - m g theta) / M,   theta'' = ((M + m) g theta - u) / (M l),
state [x, x', theta, theta'], input the force u in N.  ZOH: exp([[Ac, Bc], [0, 0]] dt)
= [[A, B], [0, I]], computed here by its Taylor series (||[[Ac, Bc],[0,0]] dt|| < 0.25, so
30 terms reach round-off).  Pure Python, no numpy needed.  The gain is the spec's
LQR (Q = diag(1, 0.1, 10, 0.1), R = 1), solved by covop itself (dlqr).
"""
import json, re, sys

M, m, l, g, dt = 1.0, 0.1, 0.5, 9.81, 0.01
Ac = [[0, 1, 0, 0],
      [0, 0, -m * g / M, 0],
      [0, 0, 0, 1],
      [0, 0, (M + m) * g / (M * l), 0]]
Bc = [0, 1 / M, 0, -1 / (M * l)]
N = 5
Z = [[0.0] * N for _ in range(N)]
for i in range(4):
    for j in range(4):
        Z[i][j] = Ac[i][j] * dt
    Z[i][4] = Bc[i] * dt

def mul(X, Y):
    return [[sum(X[i][k] * Y[k][j] for k in range(N)) for j in range(N)] for i in range(N)]

E = [[float(i == j) for j in range(N)] for i in range(N)]
term = [row[:] for row in E]
for k in range(1, 31):
    term = [[v / k for v in row] for row in mul(term, Z)]
    E = [[E[i][j] + term[i][j] for j in range(N)] for i in range(N)]
A = [[E[i][j] for j in range(4)] for i in range(4)]
B = [[E[i][4]] for i in range(4)]
spec = {
    "name": "cartpole-100hz",
    "description": "Cart-pole (M = 1 kg, m = 0.1 kg, l = 0.5 m) linearised upright, ZOH at dt = 0.01 s "
                   "(tools/cartpole_zoh.py), LQR Q = diag(1, 0.1, 10, 0.1), R = 1, Bernoulli losses.",
    "plant": {"A": A, "B": B, "dt": dt},
    "gain": {"lqr": {"Q": [[1, 0, 0, 0], [0, 0.1, 0, 0], [0, 0, 10, 0], [0, 0, 0, 0.1]], "R": [[1]]}},
    "loss": {"model": "bernoulli", "p": 0.1},
}
out = sys.argv[1] if len(sys.argv) > 1 else "examples/cartpole-100hz.json"
text = json.dumps(spec, indent=2)
# Rows of a matrix on one line each: collapse the number lists json.dumps spreads out.
text = re.sub(r"\[\s+([-0-9.e, \n]+?)\s+\]", lambda g: "[" + " ".join(g.group(1).split()) + "]", text)
with open(out, "w") as f:
    f.write(text + "\n")
