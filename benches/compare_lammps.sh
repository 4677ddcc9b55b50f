#!/usr/bin/env bash
# Side-by-side single-core speed comparison of LAMMPS and grainbox on the same scene: J. Lee's
# vibrating box (A = 0.01 cm, f = 100 Hz, dt = 5e-6 s), N disks in a box of width W = N/100
# (a ~20-layer bed for every N), under one contact law in both codes (LAW below).
#
# usage: benches/compare_lammps.sh            (from anywhere; see BENCHMARKS.md)
#
# environment (all optional):
#   NS="100 1000 10000"  particle counts to compare
#   NSETTLE=50000        settling steps, plate fixed, both codes (not timed)
#   STEPS_<N>            vibrating (timed) steps for that N; a multiple of 2000 (one drive cycle).
#                        Defaults: STEPS_100=200000, STEPS_1000=20000, STEPS_10000=2000, and
#                        2e7/N rounded to whole cycles for any other N (a few seconds a run).
#   PAIRS=3              alternating pairs per N: LAMMPS, grainbox, LAMMPS, grainbox, ...
#   LAW=cundall-strack   the contact law of both codes:
#                          cundall-strack  the anchor deck as it is (`gran/hooke/history` and
#                                          `wall/gran hooke/history`, k_n = k_s = 1e5 dyn/cm,
#                                          γ_n = 200 1/s, μ = 0.2) and configs/lee_A0.01_f100.toml;
#                          hertz-mindlin   configs/lee_hertz.toml's constants (k_n = k_s =
#                                          1.6667e7 dyn/cm², γ_n = 4.4323e4 1/(cm s), μ = 0.2):
#                                          LAMMPS runs a copy of the deck written into the
#                                          temporary folder with `gran/hertz/history` and
#                                          `wall/gran hertz/history` (same constants, γ_t = 0),
#                                          grainbox the same config with --set contact.law=
#                                          "hertz-mindlin" --set contact.k_n=... k_s, gamma_n.
#   LMP=lmp              the LAMMPS binary (installed with apt-get if `lmp` is missing)
#   GRAINBOX             a grainbox binary to time; then nothing is built (default: cargo build
#                        --release in the repository and its target/release/grainbox)
#   TIMING_LOCK          a lock file: every timed program run (LAMMPS's settle + timed run, one
#                        grainbox run) is taken under `flock TIMING_LOCK`, so that runs of
#                        other jobs holding the same lock do not overlap ours (default: no lock)
#   LAMMPS_ANCHOR_DIR    folder holding run_bench.sh; overrides the default location
#                        $(git rev-parse --show-toplevel)/../shared/anchors/lammps (outside the
#                        repository: a clone does not hold the LAMMPS deck)
#   BENCH_CPU            pin both programs to this CPU with taskset (default: not pinned)
#   KEEP_TMP=1           keep the temporary folder with all logs (kept anyway on failure)
#
# What is timed, and why it is comparable:
#   LAMMPS:   the anchor driver settles NSETTLE steps, then times `run STEPS` of the vibrating
#             plate (LAMMPS's own "Loop time"); the deck writes a sample every T/100 (20 steps).
#   grainbox: `--set run.relax_steps=NSETTLE --set run.warmup_cycles=0 --set
#             run.measure_cycles=C` and the wall time of its "measure" phase, i.e. C cycles =
#             2000*C vibrating steps plus sampling 100 times a cycle (the same T/100 cadence).
#   STEPS = 2000*C, so both codes take the same number of vibrating steps.
#   One core each: OMP_NUM_THREADS=1 (LAMMPS, serial, one MPI rank) and RAYON_NUM_THREADS=1.
set -euo pipefail

prog=compare_lammps.sh
die() { echo "$prog: error: $*" >&2; exit 1; }
note() { echo "$prog: $*" >&2; }

export OMP_NUM_THREADS=1
export RAYON_NUM_THREADS=1

# ---------------------------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------------------------
NS=${NS:-"100 1000 10000"}
# The bed has collapsed by NSETTLE = 50000: the fall time from the top of the ~11 cm insertion
# band (area fraction 0.3) is sqrt(2*11/981) = 0.15 s = 3e4 steps. Settling is not timed in
# either code.
NSETTLE=${NSETTLE:-50000}
PAIRS=${PAIRS:-3}
AMP=0.01          # cm, = drive.amplitude in the config
FREQ=100          # Hz, = drive.frequency in the config
SPC=2000          # steps per drive cycle: 1/(f*dt) = 1/(100 * 5e-6)
export LMP=${LMP:-lmp}
LAW=${LAW:-cundall-strack}
# The law's LAMMPS style and constants (k_n k_s γ_n γ_t μ dampflag), and grainbox's --set's.
# dampflag 0 only forces γ_t to 0; γ_t is 0 for both laws here.
case $LAW in
    cundall-strack)
        LMP_STYLE="hooke/history 1.0e5 1.0e5 200.0 0.0 0.2 0"
        GB_LAW=()
        ;;
    hertz-mindlin)
        LMP_STYLE="hertz/history 1.6667e7 1.6667e7 4.4323e4 0.0 0.2 1"
        GB_LAW=(--set contact.law="hertz-mindlin" --set contact.k_n=1.6667e7
            --set contact.k_s=1.6667e7 --set contact.gamma_n=4.4323e4)
        ;;
    *) die "LAW must be cundall-strack or hertz-mindlin (got '$LAW')" ;;
esac
LOCK=()
if [ -n "${TIMING_LOCK:-}" ]; then
    command -v flock >/dev/null || die "TIMING_LOCK is set but flock is not installed"
    LOCK=(flock "$TIMING_LOCK")
fi

is_uint() { [[ $1 =~ ^[0-9]+$ ]]; }
is_uint "$NSETTLE" || die "NSETTLE must be a whole number of steps (got '$NSETTLE')"
is_uint "$PAIRS" && [ "$PAIRS" -ge 1 ] || die "PAIRS must be >= 1 (got '$PAIRS')"
[ "$PAIRS" -ge 3 ] || note "warning: PAIRS=$PAIRS < 3; the ratio statistics are not meaningful"
[ "$NSETTLE" -ge 30000 ] ||
    note "warning: NSETTLE=$NSETTLE < 3e4 steps: the bed is still falling when the timing starts"
for n in $NS; do
    is_uint "$n" && [ "$n" -ge 1 ] || die "NS must hold positive particle counts (got '$n')"
done

steps_for() { # vibrating steps for N: STEPS_<N> or the default
    local n=$1 var="STEPS_$1" s
    s=${!var:-}
    if [ -z "$s" ]; then
        case $n in
            100) s=200000 ;; 1000) s=20000 ;; 10000) s=2000 ;;
            *) s=$(awk -v n="$n" -v c="$SPC" 'BEGIN { k = int(2e7 / n / c + 0.5); if (k < 1) k = 1; print k * c }') ;;
        esac
    fi
    is_uint "$s" && [ "$s" -ge "$SPC" ] && [ $((s % SPC)) -eq 0 ] ||
        die "$var=$s: vibrating steps must be a positive multiple of $SPC (one cycle at f = $FREQ Hz, dt = 5e-6 s)"
    echo "$s"
}
for n in $NS; do steps_for "$n" >/dev/null; done   # validate everything before any work

# Machine state before any work of our own (build, install). nproc honours OMP_NUM_THREADS
# (exported as 1 above), so ask it without that variable.
NPROC=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)
LOAD1=$(cut -d' ' -f1 /proc/loadavg 2>/dev/null || echo '?')
if awk -v l="$LOAD1" 'BEGIN { exit !(l + 0 > 0.5) }'; then
    note "warning: load average $LOAD1: something else is running; the timings will be noisy"
fi

# ---------------------------------------------------------------------------------------------
# Locations
# ---------------------------------------------------------------------------------------------
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(git -C "$HERE" rev-parse --show-toplevel 2>/dev/null) || REPO=$(cd "$HERE/.." && pwd)
CONFIG=$REPO/configs/lee_A0.01_f100.toml
[ -f "$CONFIG" ] || die "scene $CONFIG not found"
if [ -n "${LAMMPS_ANCHOR_DIR:-}" ]; then
    ANCHOR=$LAMMPS_ANCHOR_DIR/run_bench.sh
    [ -f "$ANCHOR" ] || die "LAMMPS_ANCHOR_DIR=$LAMMPS_ANCHOR_DIR holds no run_bench.sh"
else
    ANCHOR=$REPO/../shared/anchors/lammps/run_bench.sh
    [ -f "$ANCHOR" ] ||
        die "LAMMPS anchor driver not found at $ANCHOR; set LAMMPS_ANCHOR_DIR to the folder holding run_bench.sh"
fi
ANCHOR=$(cd "$(dirname "$ANCHOR")" && pwd)/run_bench.sh
ANCHOR_DECK=$(dirname "$ANCHOR")/vibrating_box.in
[ -f "$ANCHOR_DECK" ] || die "LAMMPS deck $ANCHOR_DECK not found next to run_bench.sh"

PIN=()
if [ -n "${BENCH_CPU:-}" ]; then
    command -v taskset >/dev/null || die "BENCH_CPU is set but taskset is not installed"
    PIN=(taskset -c "$BENCH_CPU")
fi

# ---------------------------------------------------------------------------------------------
# LAMMPS (Debian's package) and python3 (the anchor's packing generator and log parser)
# ---------------------------------------------------------------------------------------------
pkgs=()
if ! command -v "$LMP" >/dev/null; then
    [ "$LMP" = lmp ] || die "LMP=$LMP is not an executable"
    pkgs+=(lammps)
fi
command -v python3 >/dev/null || pkgs+=(python3)
if [ ${#pkgs[@]} -gt 0 ]; then
    SUDO=()
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null || die "need ${pkgs[*]} but am not root and sudo is missing"
        SUDO=(sudo)
    fi
    note "installing ${pkgs[*]} (apt-get update && apt-get install -y ${pkgs[*]})"
    export DEBIAN_FRONTEND=noninteractive
    "${SUDO[@]}" apt-get update || die "apt-get update failed"
    "${SUDO[@]}" apt-get install -y "${pkgs[@]}" || die "apt-get install -y ${pkgs[*]} failed"
    command -v "$LMP" >/dev/null || die "lmp still missing after installing lammps"
fi

# ---------------------------------------------------------------------------------------------
# grainbox
# ---------------------------------------------------------------------------------------------
if [ -n "${GRAINBOX:-}" ]; then
    [ -x "$GRAINBOX" ] || die "GRAINBOX=$GRAINBOX is not an executable"
    GRAINBOX=$(cd "$(dirname "$GRAINBOX")" && pwd)/$(basename "$GRAINBOX")
    note "timing $GRAINBOX (GRAINBOX; not built)"
else
    note "building grainbox (cargo build --release in $REPO)"
    (cd "$REPO" && cargo build --release) || die "cargo build --release failed"
    GRAINBOX=${CARGO_TARGET_DIR:-$REPO/target}/release/grainbox
    [ -x "$GRAINBOX" ] || die "built binary $GRAINBOX not found"
fi

WORK=$(mktemp -d -t compare_lammps.XXXXXX)
finish() {
    local rc=$?
    if [ "$rc" -ne 0 ] || [ "${KEEP_TMP:-0}" = 1 ]; then
        note "logs kept in $WORK"
    else
        rm -rf "$WORK"
    fi
}
trap finish EXIT

# The LAMMPS deck: the anchor's own under the linear law; under Hertz–Mindlin a copy in $WORK
# with the pair style and both wall fixes switched (run_bench.sh takes it as DECK, and still
# finds gen_init.py next to itself).
DECK=$ANCHOR_DECK
if [ "$LAW" != cundall-strack ]; then
    DECK=$WORK/vibrating_box.$LAW.in
    # the linear law's style and constants, however the deck spaces them
    sp='[[:space:]]+'
    hooke="hooke/history${sp}1\\.0e5${sp}1\\.0e5${sp}200\\.0${sp}0\\.0${sp}0\\.2${sp}0([[:space:]]|\$)"
    nhooke=$(grep -cE "$hooke" "$ANCHOR_DECK" || true)
    [ "$nhooke" = 3 ] ||
        die "expected the deck $ANCHOR_DECK to name gran/hooke/history 1.0e5 1.0e5 200.0 0.0 0.2 0 on 3 lines (pair_style, two wall fixes), found $nhooke"
    {
        echo "# $ANCHOR_DECK with gran/$LMP_STYLE for the pair style and both wall fixes"
        echo "# (written by benches/compare_lammps.sh, LAW=$LAW; the comments below are the original's)"
        sed -E "s#${hooke}#${LMP_STYLE}\\1#" "$ANCHOR_DECK"
    } >"$DECK"
    [ "$(grep -v '^#' "$DECK" | grep -cF "$LMP_STYLE")" = 3 ] || die "could not write the $LAW deck $DECK"
    grep -v '^#' "$DECK" | grep -q 'hooke' && die "the $LAW deck $DECK still names a hooke style"
fi

# ---------------------------------------------------------------------------------------------
# Machine
# ---------------------------------------------------------------------------------------------
CPU_MODEL=$(awk -F': *' '/^model name/ { print $2; exit }' /proc/cpuinfo 2>/dev/null || true)
LMP_BANNER=$("$LMP" -h 2>/dev/null | awk '/Parallel Simulator/ && !d { sub(/^ +/, ""); print; d = 1 }' || true)
LMP_DEB=$(dpkg-query -W -f='${Version}' lammps 2>/dev/null || true)
GB_REV=$(git -C "$REPO" rev-parse --short HEAD 2>/dev/null || echo unknown)
if [ "$GB_REV" != unknown ] && [ -n "$(git -C "$REPO" status --porcelain --untracked-files=no 2>/dev/null)" ]; then
    GB_REV="$GB_REV (uncommitted changes)"
fi
GB_VER=$("$GRAINBOX" --version 2>/dev/null || echo '?')
MACHINE=(
    "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
    "host: $(hostname 2>/dev/null || echo '?'), nproc = $NPROC, load average at start $LOAD1"
    "CPU: ${CPU_MODEL:-unknown}"
    "LAMMPS: $(command -v "$LMP"), ${LMP_BANNER:-version unknown}${LMP_DEB:+ (Debian package $LMP_DEB)}"
    "grainbox: $GRAINBOX ($GB_VER; repository at $GB_REV), $(rustc -V 2>/dev/null || echo 'rustc ?')"
    "law: $LAW (LAMMPS gran/${LMP_STYLE%% *}, deck $DECK${GB_LAW[*]:+; grainbox ${GB_LAW[*]}})"
    "one core each: OMP_NUM_THREADS=1, RAYON_NUM_THREADS=1, serial lmp${BENCH_CPU:+, both pinned to CPU $BENCH_CPU}"
    "settle $NSETTLE steps (not timed), then the timed vibrating steps; $PAIRS alternating pair(s) per N"
)
echo "== machine"
printf '  %s\n' "${MACHINE[@]}"

# ---------------------------------------------------------------------------------------------
# One run of each code; each sets RUN_T (timed seconds) and RUN_R (particle-steps/s)
# ---------------------------------------------------------------------------------------------
kv() { # value of key $1 in a "key=value key=value" line $2
    tr ' ' '\n' <<<"$2" | awk -F= -v k="$1" '$1 == k { print $2; exit }'
}

run_lammps() { # N W STEPS TAG
    local n=$1 w=$2 steps=$3 tag=$4 log line got_n got_steps t rate
    note "N=$n: LAMMPS ($tag)"
    log=$WORK/$tag.out
    if ! WORKDIR=$WORK/$tag DECK=$DECK "${LOCK[@]}" "${PIN[@]}" "$ANCHOR" "$n" "$steps" "$w" "$NSETTLE" 1 "$AMP" "$FREQ" >"$log" 2>&1; then
        tail -n 20 "$log" >&2
        die "LAMMPS failed (N=$n W=$w STEPS=$steps); driver output $log, LAMMPS log in $WORK/$tag/"
    fi
    line=$(grep '^vibrate ' "$log" | tail -n 1) ||
        die "no 'vibrate ...' line in the LAMMPS driver output $log"
    got_n=$(kv N "$line"); got_steps=$(kv steps "$line")
    t=$(kv loop_s "$line"); rate=$(kv particle-steps/s "$line")
    [ "$got_n" = "$n" ] && [ "$got_steps" = "$steps" ] ||
        die "LAMMPS ran N=$got_n steps=$got_steps, expected N=$n steps=$steps ($log)"
    [ -n "$t" ] && [ -n "$rate" ] || die "cannot parse loop_s / particle-steps/s from: $line"
    # LAMMPS's own breakdown, for the record
    RUN_EXTRA=$(sed 's/.*particle-steps\/s=[^ ]* *//' <<<"$line")
    RUN_T=$t; RUN_R=$rate
}

run_grainbox() { # N W STEPS TAG
    local n=$1 w=$2 steps=$3 tag=$4 out line
    note "N=$n: grainbox ($tag)"
    out=$WORK/$tag.out
    if ! (cd "$REPO" && "${LOCK[@]}" "${PIN[@]}" "$GRAINBOX" run "$CONFIG" --quiet --out "$WORK/$tag.h5" \
        "${GB_LAW[@]}" --set particles.count="$n" --set box.width="$w" --set run.relax_steps="$NSETTLE" \
        --set run.warmup_cycles=0 --set run.measure_cycles=$((steps / SPC))) >"$out" 2>&1; then
        tail -n 20 "$out" >&2
        die "grainbox failed (N=$n W=$w STEPS=$steps); output in $out"
    fi
    rm -f "$WORK/$tag.h5"
    # phase measure   <steps> steps <seconds> s  <rate> particle-steps/s
    line=$(awk '$1 == "phase" && $2 == "measure" && $4 == "steps" && $6 == "s" && $8 == "particle-steps/s"' "$out")
    [ -n "$line" ] || die "no 'phase measure <steps> steps <s> s <rate> particle-steps/s' line in $out"
    set -- $line
    [ "$3" = "$steps" ] || die "grainbox measured $3 steps, expected $steps ($out)"
    RUN_T=$5; RUN_R=$7
}

stats() { # min median max of the arguments
    printf '%s\n' "$@" | sort -g | awk '{ a[NR] = $1 }
        END { m = (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2
              printf "%.6g %.6g %.6g\n", a[1], m, a[NR] }'
}
med() { stats "$@" | awk '{ print $2 }'; }

# ---------------------------------------------------------------------------------------------
# The comparison
# ---------------------------------------------------------------------------------------------
ROWS=()
for n in $NS; do
    w=$(awk -v n="$n" 'BEGIN { printf "%g", n / 100 }')
    steps=$(steps_for "$n")
    echo
    echo "== N=$n  W=$w  settle $NSETTLE + $steps timed vibrating steps ($((steps / SPC)) cycles), $PAIRS pair(s)"
    lt=(); lr=(); gt=(); gr=(); ratio=()
    for ((p = 1; p <= PAIRS; p++)); do
        run_lammps "$n" "$w" "$steps" "lammps_N${n}_p$p"
        t=$RUN_T; r=$RUN_R
        lt+=("$t"); lr+=("$r")
        printf '  pair %d  LAMMPS    %9.3f s  %.4e s/step  %.4e particle-steps/s   [%s]\n' \
            "$p" "$t" "$(awk -v t="$t" -v s="$steps" 'BEGIN { print t / s }')" "$r" \
            "$RUN_EXTRA"
        run_grainbox "$n" "$w" "$steps" "grainbox_N${n}_p$p"
        t=$RUN_T; r=$RUN_R
        gt+=("$t"); gr+=("$r")
        printf '  pair %d  grainbox  %9.3f s  %.4e s/step  %.4e particle-steps/s\n' \
            "$p" "$t" "$(awk -v t="$t" -v s="$steps" 'BEGIN { print t / s }')" "$r"
        ratio+=("$(awk -v g="$r" -v l="${lr[-1]}" 'BEGIN { printf "%.6g", g / l }')")
    done
    read -r rmin rmed rmax <<<"$(stats "${ratio[@]}")"
    lts=$(awk -v t="$(med "${lt[@]}")" -v s="$steps" 'BEGIN { printf "%.4e", t / s }')
    gts=$(awk -v t="$(med "${gt[@]}")" -v s="$steps" 'BEGIN { printf "%.4e", t / s }')
    lrm=$(awk -v r="$(med "${lr[@]}")" 'BEGIN { printf "%.4e", r }')
    grm=$(awk -v r="$(med "${gr[@]}")" 'BEGIN { printf "%.4e", r }')
    echo "  ratio grainbox/LAMMPS (particle-steps/s, per pair): ${ratio[*]}"
    printf '  ratio min %.3f  median %.3f  max %.3f\n' "$rmin" "$rmed" "$rmax"
    ROWS+=("$(printf '| %s | %s | %s | %s | %s | %s | %s | %.3f | %.3f | %.3f |' \
        "$n" "$w" "$steps" "$lts" "$lrm" "$gts" "$grm" "$rmin" "$rmed" "$rmax")")
done

echo
echo "== Markdown"
echo
printf -- '- %s\n' "${MACHINE[@]}"
echo
echo "| N | W | vibrating steps | LAMMPS s/step (median) | LAMMPS particle-steps/s (median) | grainbox s/step (median) | grainbox particle-steps/s (median) | ratio min | ratio median | ratio max |"
echo "|---|---|---|---|---|---|---|---|---|---|"
printf '%s\n' "${ROWS[@]}"
echo
echo "ratio = grainbox particle-steps/s / LAMMPS particle-steps/s, per alternating pair (> 1: grainbox faster)."
