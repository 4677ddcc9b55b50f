#!/usr/bin/env bash
# Few-disk collisions, grainbox against LAMMPS: the same initial states (through
# `particles.initial` and a LAMMPS data file), the same contact law in both codes, no gravity,
# 0.01 s of simulated time, `nve/sphere disc` in LAMMPS. Prints a markdown table of the
# velocities and spins after the collision from LAMMPS (velocity Verlet) and from grainbox with
# each integrator, and their relative differences.
#
#   benches/collisions_lammps.sh            (DTS="5e-6 1.25e-6" by default; LMP=lmp)
#   LAW=hertz-mindlin benches/collisions_lammps.sh
#
# LAW selects the contact law of both codes (no tangential damping in either):
#   cundall-strack (default)  k_n = k_s = 1e5 dyn/cm, γ_n = 200 1/s, μ = 0.2; LAMMPS
#                             `pair gran/hooke/history` and `fix wall/gran hooke/history`,
#                             grainbox's default law.
#   hertz-mindlin             configs/lee_hertz.toml's constants: k_n = k_s = 1.6667e7 dyn/cm²,
#                             γ_n = 4.4323e4 1/(cm s), μ = 0.2; LAMMPS `pair gran/hertz/history`
#                             and `fix wall/gran hertz/history`, grainbox
#                             `--set contact.law="hertz-mindlin"` (units cgs: LAMMPS's pressure
#                             to force/distance² factor nktv2p is 1, so the same numbers mean the
#                             same forces).
#
# Other environment: GRAINBOX (the binary; default target/release/grainbox, built if missing),
# KEEP_TMP=1 (keep the working folder).
#
# Cases (ρ = 0.1 g/cm², LAMMPS `set density/disc`: m = ρ π a²):
#   pair-stick-slip  a = 0.1 at +20 cm/s spinning +50 rad/s meets a = 0.08 at rest, impact
#                    parameter 0.5 (a₁ + a₂): the slip reverses during the contact.
#   pair-head-on     two a = 0.1 disks at ±5 cm/s (normal restitution only).
#   plate-stick-slip a = 0.1 falling at 20 cm/s onto the fixed bottom plate, moving at +5 cm/s
#                    with backspin −100 rad/s.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
LMP=${LMP:-lmp}
DTS=${DTS:-"5e-6 1.25e-6"}
LAW=${LAW:-cundall-strack}
# The law's constants (k_n k_s γ_n μ), the LAMMPS style name and dampflag (γ_t = 0 either way:
# dampflag 0 only forces γ_t to 0), and grainbox's extra arguments.
GB_LAW=()
case $LAW in
cundall-strack)
    KN=1.0e5 KS=1.0e5 GN=200.0 MU=0.2 LSTYLE=hooke/history DF=0
    ;;
hertz-mindlin)
    KN=1.6667e7 KS=1.6667e7 GN=4.4323e4 MU=0.2 LSTYLE=hertz/history DF=1
    GB_LAW=(--set contact.law="hertz-mindlin")
    ;;
*)
    echo "collisions_lammps.sh: LAW=$LAW: expected cundall-strack or hertz-mindlin" >&2
    exit 1
    ;;
esac
command -v "$LMP" >/dev/null || {
    echo "collisions_lammps.sh: $LMP not found (apt-get install lammps)" >&2
    exit 1
}
GB=${GRAINBOX:-$root/target/release/grainbox}
[ -x "$GB" ] || (cd "$root" && cargo build --release --quiet)
tmp=$(mktemp -d)
[ -n "${KEEP_TMP:-}" ] || trap 'rm -rf "$tmp"' EXIT

# case → "x y radius vx vy omega" per disk, box width, whether the plate takes part.
states() {
    case $1 in
    pair-stick-slip)
        # Disk 2 at (2, 5); disk 1 level with it minus the impact parameter 0.09 cm, 0.02 cm
        # short of touching along x.
        python3 -c 'import math; a1,a2=0.1,0.08; b=0.5*(a1+a2); dx=math.sqrt((a1+a2)**2-b*b)+0.02
print(f"{2-dx!r} {5-b!r} 0.1 20 0 50"); print("2 5 0.08 0 0 0")'
        ;;
    pair-head-on)
        echo "1.88 5 0.1 5 0 0"
        echo "2.12 5 0.1 -5 0 0"
        ;;
    plate-stick-slip)
        echo "2 0.12 0.1 5 -20 -100"
        ;;
    esac
}

lammps_run() { # case dt → "vx vy omega" per disk, one line each
    local c=$1 dt=$2 d=$tmp/lmp_${1}_$2
    mkdir -p "$d"
    local n
    n=$(states "$c" | wc -l)
    {
        echo "collision $c"
        echo
        echo "$n atoms"
        echo "1 atom types"
        echo "0 4 xlo xhi"
        echo "-0.5 10 ylo yhi"
        echo "-0.5 0.5 zlo zhi"
        echo
        echo "Atoms # sphere"
        echo
        states "$c" | awk '{printf "%d 1 %.17g 1 %.17g %.17g 0\n", NR, 2*$3, $1, $2}'
    } >"$d/in.data"
    local steps
    steps=$(python3 -c "print(round(0.01/$dt))")
    local wall=""
    [[ $c == plate-* ]] && wall="fix wall all wall/gran $LSTYLE $KN $KS $GN 0.0 $MU $DF yplane 0.0 NULL"
    {
        echo "units cgs"
        echo "dimension 2"
        echo "boundary p f p"
        echo "atom_style sphere"
        echo "atom_modify map array"
        echo "comm_modify vel yes"
        echo "read_data in.data"
        echo "set group all density/disc 0.1"
        echo "pair_style gran/$LSTYLE $KN $KS $GN 0.0 $MU $DF"
        echo "pair_coeff * *"
        echo "neighbor 0.02 bin"
        echo "neigh_modify delay 0 every 1 check yes"
        echo "timestep $dt"
        echo "fix integ all nve/sphere disc"
        echo "$wall"
        echo "fix 2d all enforce2d"
        states "$c" | awk '{printf "set atom %d vx %.17g vy %.17g\nset atom %d omega 0 0 %.17g\n", NR, $4, $5, NR, $6}'
        echo "run $steps"
        echo "write_dump all custom final.txt id vx vy omegaz modify sort id format float %.17g"
    } >"$d/in.lmp"
    (cd "$d" && "$LMP" -in in.lmp -log log.lammps >out.txt 2>&1) || {
        echo "collisions_lammps.sh: LAMMPS failed on $c (see $d)" >&2
        trap - EXIT
        exit 1
    }
    # (write_dump's file: nine header lines, then "id vx vy omegaz" per atom, sorted by id.)
    tail -n +10 "$d/final.txt" | awk '{print $2, $3, $4}'
}

grainbox_run() { # case dt integrator → "vx vy omega" per disk
    local c=$1 dt=$2 integ=$3 d=$tmp/gb_${1}_${2}_$3
    mkdir -p "$d"
    { echo "x,y,radius,vx,vy,omega"; states "$c" | tr ' ' ','; } >"$d/state.csv"
    cat >"$d/scene.toml" <<EOF
[particles]
density = 0.1
initial = "state.csv"
[contact]
k_n = $KN
k_s = $KS
gamma_n = $GN
mu = $MU
[box]
width = 4.0
height = 10.0
gravity = 0.0
[drive]
amplitude = 0.0
frequency = 100.0
[run]
dt = $dt
relax_steps = 0
warmup_cycles = 0
measure_cycles = 1
samples_per_cycle = 10
integrator = "$integ"
[output]
path = "run.h5"
y_bins = 0
final_state = "final.csv"
EOF
    (cd "$d" && "$GB" run scene.toml "${GB_LAW[@]}" --quiet >/dev/null)
    grep -v '^#' "$d/final.csv" | tail -n +2 | awk -F, '{print $4, $5, $6}'
}

echo "| case | dt (s) | disk | quantity | LAMMPS | grainbox Gear-5 | rel. diff | grainbox Verlet | rel. diff |"
echo "|---|---|---|---|---|---|---|---|---|"
for c in pair-stick-slip pair-head-on plate-stick-slip; do
    for dt in $DTS; do
        paste -d' ' <(lammps_run "$c" "$dt") <(grainbox_run "$c" "$dt" gear5) \
            <(grainbox_run "$c" "$dt" verlet) | awk -v c="$c" -v dt="$dt" '
            function rel(a, b) { s = (a < 0 ? -a : a); if (s < 1e-9) return (b - a); return (b - a) / s }
            { split("vx vy omega", q, " ")
              for (k = 1; k <= 3; k++) {
                  l = $(k); g = $(k + 3); v = $(k + 6)
                  if ((l < 0 ? -l : l) < 1e-12 && (g < 0 ? -g : g) < 1e-12 && (v < 0 ? -v : v) < 1e-12) continue
                  printf "| %s | %s | %d | %s | %.7g | %.7g | %.2e | %.7g | %.2e |\n", c, dt, NR, q[k], l, g, rel(l, g), v, rel(l, v)
              } }'
    done
done
