#!/usr/bin/env python3
"""Per-point agreement of two sweeps of the same points: for each statistic of summary_mean.csv
(seed means and their standard errors, written by `grainbox sweep FILE --summary`),
z = (B - A) / sqrt(se_A^2 + se_B^2) per point, and a Markdown table of how many points fall
within 2 and 3 combined standard errors. Standard library only.

    scripts/sweep_z.py DIR_A/summary_mean.csv DIR_B/summary_mean.csv
"""
import csv
import math
import sys

STATS = ["y_exp_std", "v_y_std", "tau_std", "p_o_std", "y_exp_mean", "tau_mean", "p_o_mean"]


def load(path):
    # Headers are "name [unit]" (older files: "name"): keyed by the name alone.
    with open(path, newline="") as f:
        rows = [{k.split(" [")[0]: v for k, v in r.items()} for r in csv.DictReader(f)]
    return {(r["A"], r["f"]): r for r in rows}


def main(a_path, b_path):
    a, b = load(a_path), load(b_path)
    common = sorted(set(a) & set(b), key=lambda k: (float(k[1]), float(k[0])))
    if len(common) != len(a) or len(common) != len(b):
        print(f"note: {len(a)} and {len(b)} points, {len(common)} in common", file=sys.stderr)
    print("| statistic | points | \\|z\\| < 2 | \\|z\\| < 3 | largest \\|z\\| |")
    print("|---|---|---|---|---|")
    for s in STATS:
        zs = []
        for k in common:
            d = math.hypot(float(a[k][s + "_se"]), float(b[k][s + "_se"]))
            if d > 0:
                zs.append(((float(b[k][s]) - float(a[k][s])) / d, k))
        worst = max(zs, key=lambda t: abs(t[0]))
        print(
            f"| {s} | {len(zs)} | {sum(abs(z) < 2 for z, _ in zs)} | "
            f"{sum(abs(z) < 3 for z, _ in zs)} | {abs(worst[0]):.2f} "
            f"(A = {worst[1][0]}, f = {worst[1][1]}) |"
        )


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
