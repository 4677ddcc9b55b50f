#!/usr/bin/env bash
# Whole-run A/B of grainbox builds: the measure phase of the paper's scene, each binary in turn,
# round after round, so that the host's slow and fast minutes fall on every binary alike.
#
#   benches/ab_runs.sh N CYCLES ROUNDS BINARY...        e.g.
#   benches/ab_runs.sh 1000 10 7 /tmp/gb_before target/release/grainbox
#
# Each run: `BINARY run configs/lee_A0.01_f100.toml --quiet --set particles.count=N
# --set box.width=N/100 --set run.relax_steps=RELAX --set run.warmup_cycles=0
# --set run.measure_cycles=CYCLES` with RAYON_NUM_THREADS=THREADS; the wall time of its
# `phase measure` line (CYCLES × 2,000 vibrating steps) is what is compared. Environment:
# RELAX (settling steps, default 30000), THREADS (default 1). Prints, per binary, the median and
# the smallest time and its speed-up over the first binary: the median of the per-round ratios,
# then every round's ratio. Copy the binaries aside first (`cp target/release/grainbox /tmp/gb_x`):
# a rebuild replaces target/release/grainbox.
set -euo pipefail
if [ $# -lt 4 ]; then
    sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
n=$1 cycles=$2 rounds=$3
shift 3
root=$(cd "$(dirname "$0")/.." && pwd)
width=$(python3 -c "print(max(1.0, $n / 100))")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for r in $(seq "$rounds"); do
    for b in "$@"; do
        line=$(RAYON_NUM_THREADS=${THREADS:-1} "$b" run "$root/configs/lee_A0.01_f100.toml" --quiet \
            --out "$out/run.h5" --set particles.count="$n" --set box.width="$width" \
            --set run.relax_steps="${RELAX:-30000}" --set run.warmup_cycles=0 \
            --set run.measure_cycles="$cycles" 2>&1 | grep 'phase measure') || {
            echo "ab_runs.sh: $b failed (no 'phase measure' line)" >&2
            exit 1
        }
        echo "$r $b $(echo "$line" | awk '{print $5}')"
    done
done | python3 -c '
import sys, statistics as st
times, order = {}, []
for line in sys.stdin:
    _, b, t = line.split()
    if b not in times:
        times[b] = []
        order.append(b)
    times[b].append(float(t))
if not order:
    sys.exit(1)
base = times[order[0]]
for b in order:
    r = [x / y for x, y in zip(base, times[b])]
    print(f"{b}: median {st.median(times[b]):.3f} s, min {min(times[b]):.3f} s; "
          f"speed-up over {order[0]}: median {st.median(r):.3f} [" + " ".join(f"{x:.3f}" for x in r) + "]")
'
