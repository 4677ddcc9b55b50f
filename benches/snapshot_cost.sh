#!/usr/bin/env bash
# The cost of particle snapshots (output.snapshot_every): the same binary on the paper's scene
# with snapshots off and with EVERY frames a cycle, alternating round after round so that the
# host's slow and fast minutes fall on both alike.
#
#   benches/snapshot_cost.sh N CYCLES ROUNDS [EVERY] [BINARY]     e.g.
#   benches/snapshot_cost.sh 100 200 9 1 target/release/grainbox
#
# Each run: `BINARY run configs/lee_A0.01_f100.toml --quiet --set particles.count=N
# --set box.width=N/100 --set run.relax_steps=30000 --set run.warmup_cycles=0
# --set run.measure_cycles=CYCLES --set output.snapshot_every=0|EVERY`, one thread; the wall
# time of its `phase measure` line (which includes writing and flushing every frame) is compared.
# Prints the medians, the median of the per-round ratios on/off, and the file size per frame.
set -euo pipefail
if [ $# -lt 3 ]; then
    sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
n=$1 cycles=$2 rounds=$3 every=${4:-1}
bin=${5:-target/release/grainbox}
root=$(cd "$(dirname "$0")/.." && pwd)
width=$(python3 -c "print(max(1.0, $n / 100))")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for r in $(seq "$rounds"); do
    for s in 0 "$every"; do
        line=$(RAYON_NUM_THREADS=1 "$bin" run "$root/configs/lee_A0.01_f100.toml" --quiet \
            --out "$out/run_$s.h5" --set particles.count="$n" --set box.width="$width" \
            --set run.relax_steps=30000 --set run.warmup_cycles=0 \
            --set run.measure_cycles="$cycles" --set output.snapshot_every="$s" 2>&1 \
            | grep 'phase measure')
        echo "$r $s $(echo "$line" | awk '{print $5}')"
    done
done | python3 -c '
import sys, os, statistics as st
every, n, cycles, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
t = {}
for line in sys.stdin:
    r, s, sec = line.split()
    t.setdefault(s, []).append(float(sec))
off, on = t["0"], t[every]
ratios = [b / a for a, b in zip(off, on)]
frames = 2 + round(cycles / float(every))
size = os.path.getsize(f"{out}/run_{every}.h5") - os.path.getsize(f"{out}/run_0.h5")
print(f"N = {n}, {cycles} cycles, snapshots every {every} cycle(s): {frames} frames")
print(f"measure phase, median of {len(off)} rounds: off {st.median(off):.3f} s, on {st.median(on):.3f} s")
print(f"on/off: median of per-round ratios {st.median(ratios):.4f} (rounds: " + " ".join(f"{x:.3f}" for x in ratios) + ")")
print(f"file size per frame: {size / frames:.0f} bytes ({size / frames / n:.1f} bytes a disk)")
' "$every" "$n" "$cycles" "$out"
