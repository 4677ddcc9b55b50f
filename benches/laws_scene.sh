#!/usr/bin/env bash
# How much of the paper's result depends on the linear spring: the paper's standard scene under
# the linear Cundall-Strack law (configs/lee_A0.01_f100.toml) and under Hertz-Mindlin
# (configs/lee_hertz.toml, same scene, constants matched at the plate speed), several seeds each.
#
#   benches/laws_scene.sh                          e.g.
#   GRAINBOX=/tmp/gb_laws SEEDS="1 2 3 4" KEEP=/tmp/laws_runs benches/laws_scene.sh
#
# Each run: `nice -n 10 GRAINBOX run CONFIG --quiet --out DIR/LAW_sS.h5 --set run.seed=S`
# (RAYON_NUM_THREADS=1, ~6 s), then `GRAINBOX analyze DIR/LAW_sS.h5 --quiet`, which stores
# /analysis in the file; runs go JOBS at a time. From each file's /analysis attributes: y_exp_mean,
# y_exp_std, max_V_y, phase_max_V_y, dominant_frequency, drive_power_ratio. Prints a markdown
# table, one row per observable: linear and hertz as mean +- sample standard deviation over the
# seeds, and |difference| / combined standard error sqrt(sd_lin^2/n + sd_hz^2/n); the phase is
# averaged on the circle. Then a table of every run's values.
# Environment:
#   GRAINBOX  binary (default target/release/grainbox, built with `cargo build --release` if
#             missing; copy it aside first if others may rebuild: a rebuild replaces it)
#   SEEDS     seeds, space-separated (default "1 2 3 4")
#   KEEP      directory to write and keep the run files and logs in (default: a temporary
#             directory, removed at exit)
#   JOBS      runs at a time (default 2)
set -euo pipefail
if [ $# -gt 0 ]; then
    awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"
    exit 2
fi
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${GRAINBOX:-$root/target/release/grainbox}
if [ ! -x "$bin" ]; then
    if [ -n "${GRAINBOX:-}" ]; then
        echo "laws_scene.sh: GRAINBOX=$bin is not an executable" >&2
        exit 1
    fi
    (cd "$root" && cargo build --release)
fi
seeds=${SEEDS:-1 2 3 4}
jobs=${JOBS:-2}
if [ -n "${KEEP:-}" ]; then
    out=$KEEP
    mkdir -p "$out"
else
    out=$(mktemp -d)
    trap 'rm -rf "$out"' EXIT
fi
export LAWS_BIN=$bin LAWS_OUT=$out LAWS_ROOT=$root

# One "law seed" pair per line; each run, then its analysis, logged to DIR/LAW_sS.log.
for law in linear hertz; do
    for s in $seeds; do
        echo "$law $s"
    done
done | xargs -P "$jobs" -n 2 bash -c '
    law=$1 s=$2
    case $law in
        linear) cfg=$LAWS_ROOT/configs/lee_A0.01_f100.toml ;;
        hertz) cfg=$LAWS_ROOT/configs/lee_hertz.toml ;;
    esac
    f=$LAWS_OUT/${law}_s$s.h5
    rm -f "$f"
    if ! { RAYON_NUM_THREADS=1 nice -n 10 "$LAWS_BIN" run "$cfg" --quiet --out "$f" \
            --set run.seed="$s" && nice -n 10 "$LAWS_BIN" analyze "$f" --quiet; } \
            >"$LAWS_OUT/${law}_s$s.log" 2>&1; then
        echo "laws_scene.sh: $law seed $s failed; see $LAWS_OUT/${law}_s$s.log:" >&2
        tail -5 "$LAWS_OUT/${law}_s$s.log" >&2
        exit 255
    fi
' _ || {
    echo "laws_scene.sh: a run failed" >&2
    exit 1
}

python3 - "$out" $seeds <<'EOF'
import math, sys, statistics as st, tomllib
import h5py

out, seeds = sys.argv[1], [int(s) for s in sys.argv[2:]]
laws = [("linear", "cundall-strack"), ("hertz", "hertz-mindlin")]
# (attribute in /analysis, row label, units, circular)
obs = [
    ("y_exp_mean", "mean ȳ_exp", "cm", False),
    ("y_exp_std", "fluctuation δy_exp", "cm", False),
    ("max_V_y", "max V_y(φ)", "cm/s", False),
    ("phase_max_V_y", "phase of max V_y(φ)", "rad", True),
    ("dominant_frequency", "dominant frequency of y_exp", "Hz", False),
    ("drive_power_ratio", "power at f / strongest other peak", "1", False),
]
extra = [("other_peak_frequency", "Hz")]

vals = {}
for law, law_name in laws:
    for s in seeds:
        path = f"{out}/{law}_s{s}.h5"
        with h5py.File(path, "r") as f:
            a = f.attrs
            cfg = a["config"]
            cfg = cfg.decode() if isinstance(cfg, bytes) else cfg
            got = tomllib.loads(cfg)["contact"].get("law", "cundall-strack")
            if not bool(a["complete"]) or int(a["seed"]) != s or got != law_name:
                sys.exit(f"laws_scene.sh: {path}: complete={a['complete']} seed={a['seed']} "
                         f"law={got}, expected a complete seed-{s} {law_name} run")
            g = f["analysis"]
            vals[law, s] = {k: float(g.attrs[k]) for k, *_ in obs + extra}


def circ_unwrap(xs):
    """Each phase shifted by 2π to lie within π of the circular mean."""
    m = math.atan2(sum(map(math.sin, xs)), sum(map(math.cos, xs)))
    return [m + math.remainder(x - m, math.tau) for x in xs]


def mean_sd(xs):
    return st.fmean(xs), (st.stdev(xs) if len(xs) > 1 else float("nan"))


def fmt(m, sd):
    if not (sd > 0):
        return f"{m:.4g} ± {sd:.2g}"
    d = max(0, min(10, 1 - math.floor(math.log10(sd))))
    return f"{m:.{d}f} ± {sd:.{d}f}" if abs(m) < 1e6 else f"{m:.3e} ± {sd:.1e}"


n = len(seeds)
print(f"| observable | linear (mean ± sd, {n} seeds) | hertz (mean ± sd, {n} seeds) "
      "| \\|Δ\\| / combined SE |")
print("|---|---|---|---|")
for key, label, unit, circ in obs:
    cols, ms = [], []
    raw = {law: [vals[law, s][key] for s in seeds] for law, _ in laws}
    if circ:  # unwrap both laws about one common mean, so that Δ is the short way round
        u = circ_unwrap(raw["linear"] + raw["hertz"])
        raw = {"linear": u[:n], "hertz": u[n:]}
    for law, _ in laws:
        m, sd = mean_sd(raw[law])
        ms.append((m, sd))
        cols.append(fmt(m % math.tau if circ else m, sd))
    (ma, sa), (mb, sb) = ms
    se = math.sqrt(sa * sa / n + sb * sb / n)
    diff = abs(mb - ma)
    z = (f"{diff / se:.1f}" if se > 0 else ("0 (no spread)" if diff == 0 else "∞ (no spread)"))
    print(f"| {label} ({unit}) | {cols[0]} | {cols[1]} | {z} |")

print()
print("Every run (units: " + ", ".join(f"{k} {u}" for k, _, u, _ in obs)
      + ", " + ", ".join(f"{k} {u}" for k, u in extra) + "):")
print()
keys = [k for k, *_ in obs] + [k for k, _ in extra]
print("| run | " + " | ".join(keys) + " |")
print("|---|" + "---|" * len(keys))
for law, _ in laws:
    for s in seeds:
        v = vals[law, s]
        print(f"| {law} s{s} | " + " | ".join(f"{v[k]:.5g}" for k in keys) + " |")
EOF
