#!/usr/bin/env python3
"""Write configs/brazil_nut.csv, the initial state of configs/brazil_nut.toml (docs/physics.md §23).

One intruder of radius 0.4 cm (4x the mean) resting on the bottom plate in the middle of a box
W = 4 cm wide between sidewalls, and 400 disks of the paper's radius distribution (Gaussian,
mean 0.1 cm, std 0.02 cm, truncated to [0.05, 0.15] cm) on a loose square lattice of pitch
0.32 cm above and beside it, at rest. The run's relaxation lets the lattice fall and settle
around the intruder. CGS units; deterministic (seed 1).

usage: scripts/brazil_nut_state.py [OUT]   (default: configs/brazil_nut.csv beside this script)
"""
import math
import os
import random
import sys

W, A_INTRUDER, N = 4.0, 0.4, 400
MEAN, STD, LO, HI = 0.1, 0.02, 0.05, 0.15
PITCH = 0.32  # cm: more than the largest diameter, so no two lattice disks touch

rng = random.Random(1)


def radius():
    while True:
        a = rng.gauss(MEAN, STD)
        if LO <= a <= HI:
            return a


xi, yi = W / 2, A_INTRUDER + 0.01
rows = [(xi, yi, A_INTRUDER)]
cols = int(W / PITCH)
x0 = (W - (cols - 1) * PITCH) / 2
k = 0
while len(rows) < N + 1:
    x = x0 + (k % cols) * PITCH
    y = 0.17 + (k // cols) * PITCH
    k += 1
    a = radius()
    if math.hypot(x - xi, y - yi) < A_INTRUDER + a + 0.01:
        continue
    rows.append((x, y, a))

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "configs", "brazil_nut.csv")
with open(out, "w") as f:
    f.write("# configs/brazil_nut.toml's initial state, written by scripts/brazil_nut_state.py\n")
    f.write("# cm; the first row is the intruder\n")
    f.write("x,y,radius\n")
    for x, y, a in rows:
        f.write(f"{x:.6f},{y:.6f},{a:.6f}\n")
print(f"wrote {out}: {len(rows)} disks")
