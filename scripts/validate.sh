#!/usr/bin/env bash
# Produce every grainbox number in VALIDATION.md: an ensemble of runs of the paper's scene
# (configs/lee_A0.01_f100.toml) at the (A, f) the checks need, `grainbox analyze` on each, and a
# table of mean ± standard deviation over seeds of the /analysis values (read with h5dump).
#
#   scripts/validate.sh [OUT_DIR]        (default out/validate; about 5 min on 2 free cores)
#
# Runs that already exist complete are not redone. JOBS=2 runs two at a time.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/validate}
JOBS=${JOBS:-2}
GB=${GRAINBOX:-target/release/grainbox}
[ -x "$GB" ] || cargo build --release --quiet
mkdir -p "$OUT"

# (f, A, seeds): f = 100 Hz A-scan (rows 1-5, 8-17, 19-21), f = 50 Hz (row 18), f = 20 Hz A-scan (row 6).
runs() {
  for s in 1 2 3 4; do
    for a in 0.005 0.01 0.02 0.03 0.05; do echo "100 $a $s"; done
    for a in 0.01 0.02; do echo "50 $a $s"; done
  done
  for s in 1 2; do
    for a in 0.05 0.2 0.3 0.4 0.5 0.7; do echo "20 $a $s"; done
  done
}

one() {
  local f=$1 a=$2 s=$3
  local file="$OUT/f${f}_A${a}_s${s}.h5"
  if [ -f "$file" ] && h5dump -a complete "$file" 2>/dev/null | grep -q "(0): TRUE"; then
    :
  else
    "$GB" run configs/lee_A0.01_f100.toml --quiet --out "$file" \
      --set drive.frequency="$f" --set drive.amplitude="$a" --set run.seed="$s" >/dev/null
  fi
  "$GB" analyze "$file" >"${file%.h5}.txt"
}
export -f one
export OUT GB
# A run the engine stops (e.g. overlaps beyond run.max_overlap) is reported and left out.
runs | xargs -P "$JOBS" -L 1 bash -c 'one $0 $1 $2' || echo "validate: some runs did not finish (see above)" >&2

# One /analysis attribute of a file.
attr() { h5dump -a "/analysis/$2" "$1" 2>/dev/null | awk '/\(0\):/ {print $2; exit}'; }
sattr() { h5dump -a "/summary/$2" "$1" 2>/dev/null | awk '/\(0\):/ {print $2; exit}'; }

# mean ± sd (population over seeds) of a list of numbers on stdin.
stats() { awk '{x[NR]=$1; s+=$1} END {m=s/NR; l=""; for(i=1;i<=NR;i++) {v+=(x[i]-m)^2; l=l sprintf("%s%.4g", i>1?", ":"", x[i])}; printf "%.4g ± %.2g (n=%d: %s)", m, sqrt(v/NR), NR, l}'; }
# Phases (rad): circular mean and circular standard deviation sqrt(-2 ln R), also in cycles.
cstats() { awk '{x[NR]=$1; c+=cos($1); s+=sin($1)} END {m=atan2(s,c); R=sqrt(c*c+s*s)/NR; l=""; for(i=1;i<=NR;i++) l=l sprintf("%s%.3g", i>1?", ":"", x[i]); printf "%.3f rad = %.3f cycle, circ. sd %.2g rad (n=%d: %s)", m, m/6.283185307, sqrt(-2*log(R>1?1:R)), NR, l}'; }

keys="dominant_frequency drive_power_ratio other_peak_frequency p_o_mean y_exp_std v_y_mean v_y_std \
V_y_fundamental_fraction max_V_y phase_max_V_y max_p_o phase_max_p_o max_p_o_inst phase_max_p_o_inst \
p_o_std p_o_inst_std tau_mean tau_std wave_speed_v_y wave_speed_T phi_max_slope_v_y phi_max_slope_T \
fit_y_lo fit_y_hi decay_length_v_y decay_length_T theory_mean_p_o theory_max_V_y theory_max_p_o \
p_o_fundamental_fraction v_y_field_max T_field_max density_cycle_variation phi_max_T_minus_v_y \
travel_periods_v_y phi_max_slope_v_y_lower phi_max_slope_v_y_upper y_exp_mean"
echo "| f (Hz) | A (cm) | quantity | grainbox (mean ± sd over seeds) |"
echo "|---|---|---|---|"
for cond in $(runs | awk '{print $1"_"$2}' | sort -u -t_ -k1,1nr -k2,2n); do
  f=${cond%_*}; a=${cond#*_}
  # (`|| true`: under `set -e` a condition whose last seed has no complete file must not end
  # the script.)
  files=$(for x in "$OUT"/f${f}_A${a}_s*.h5; do h5dump -a complete "$x" 2>/dev/null | grep -q "(0): TRUE" && h5dump -a /analysis/samples "$x" >/dev/null 2>&1 && echo "$x"; done || true)
  [ -n "$files" ] || { echo "| $f | $a | (no completed run) | |"; continue; }
  for k in $keys; do
    vals=$(for x in $files; do attr "$x" "$k"; done | grep -v '^$' || true)
    case $k in phase_*|phi_max_T_minus_v_y) st=cstats ;; *) st=stats ;; esac
    [ -n "$vals" ] && echo "| $f | $a | $k | $(echo "$vals" | $st) |"
  done
  # Max |V_y - dy/dt| over the samples relative to dV_y is checked in tests (row 3); the mean
  # plate force against Mg/W (row 1) uses the run's own weight:
  vals=$(for x in $files; do echo "$(attr "$x" p_o_mean) $(sattr "$x" weight_per_width)"; done | awk '{print $1/$2-1}')
  echo "| $f | $a | p_o_mean/(Mg/W) - 1 | $(echo "$vals" | stats) |"
done
