#!/usr/bin/env bash
# Slurm test, for real: a one-node Slurm cluster on localhost runs the job-array script that
# `grainbox sweep --emit-slurm` writes for configs/quick_sweep.toml, and the summary must cover
# every point exactly once. Needs root (apt-get, daemons). Called by .ci/run; by hand:
#
#   sudo bash .ci/slurm_test.sh
#
# It installs Debian's slurm-wlm and munge, writes a minimal slurm.conf for this host (node line
# from `slurmd -C`), starts munged, slurmctld and slurmd with all state under a temporary
# directory, submits the array twice (as emitted, --array=0-3, and rewritten to the 1-based
# --array=1-4), waits with a timeout for the array and the summary job its first task submits,
# checks, and stops the daemons it started.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

export DEBIAN_FRONTEND=noninteractive
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    apt-get install -y -qq slurm-wlm munge >/dev/null
fi

cargo build --release --quiet
exe="$repo/target/release/grainbox"

work=$(mktemp -d /tmp/grainbox-slurm.XXXXXX)
chmod 755 "$work"
cleanup() {
    local status=$? pids=() pid f
    for f in "$work"/slurmd.pid "$work"/slurmctld.pid "$work"/munged.pid; do
        if [ -s "$f" ]; then
            pid=$(cat "$f")
            pids+=("$pid")
            kill "$pid" 2>/dev/null || true
        fi
    done
    # Wait (up to 10 s each) for the daemons to exit: slurmctld saves its state on the way out,
    # and removing the folder while it writes fails with "Directory not empty".
    for pid in "${pids[@]}"; do
        for _ in $(seq 100); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.1
        done
    done
    # Keep the logs of a failed run for inspection. A folder that still cannot be removed is
    # reported, not a failure: the test itself has passed.
    if [ "$status" = 0 ]; then
        rm -rf "$work" 2>/dev/null || { sleep 1; rm -rf "$work"; } ||
            echo "slurm_test: could not remove $work" >&2
    else
        echo "slurm_test: logs kept in $work" >&2
    fi
    return "$status"
}
trap cleanup EXIT

# munge: our own key, socket and state, so a system munged (if any) is left alone.
mkdir -p "$work/munge"
chown munge:munge "$work/munge" 2>/dev/null || true
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chown munge:munge "$work/munge/munge.key" 2>/dev/null || true
chmod 400 "$work/munge/munge.key"
sock="$work/munge/munge.socket"
munged --force --key-file="$work/munge/munge.key" --socket="$sock" \
    --pid-file="$work/munged.pid" --log-file="$work/munge/munged.log" \
    --seed-file="$work/munge/munge.seed"
for _ in $(seq 50); do [ -S "$sock" ] && break; sleep 0.1; done

host=$(hostname -s)
node=$(slurmd -C | head -1)
mkdir -p "$work/state" "$work/spool"
cat >"$work/slurm.conf" <<EOF
ClusterName=grainbox-ci
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$sock
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmctldPort=16817
SlurmdPort=16818
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
$node State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$work/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"

# Wait for the node to come up idle.
for i in $(seq 60); do
    state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && break
    if [ "$i" = 60 ]; then
        echo "slurm_test: node $host did not become idle (state: '$state')" >&2
        tail -20 "$work/slurmctld.log" "$work/slurmd.log" >&2 || true
        exit 1
    fi
    sleep 1
done
echo "slurm_test: one-node cluster up ($(sinfo --version), node $host idle)"

sweep="$repo/configs/quick_sweep.toml"
points=$("$exe" sweep "$sweep" --list | wc -l)

# Submit, wait, and check that every point ran exactly once and the summary has every point once.
submit_and_check() {
    local label=$1 script=$2 out=$3
    local job
    job=$(sbatch --parsable "$script")
    echo "slurm_test: $label: submitted job $job"
    local t0=$SECONDS
    while [ -n "$(squeue -h -j "$job" 2>/dev/null)" ]; do
        if [ $((SECONDS - t0)) -gt 600 ]; then
            echo "slurm_test: $label: job $job still queued after 600 s" >&2
            squeue >&2 || true
            scancel "$job" || true
            exit 1
        fi
        sleep 2
    done
    echo "slurm_test: $label: job $job finished after $((SECONDS - t0)) s"
    local logs
    logs=$(ls "$out"/slurm-"$job"_*.out 2>/dev/null | wc -l)
    local tasks
    tasks=$(grep -c '^#SBATCH --array' "$script")
    # Every point ran in exactly one task: the "ran INDEX NAME" lines of all task logs.
    local ran
    ran=$(cat "$out"/slurm-"$job"_*.out | awk '$1 == "ran" {print $2}' | sort -n)
    local expected
    expected=$(seq 0 $((points - 1)))
    if [ "$ran" != "$expected" ]; then
        echo "slurm_test: $label: points run (one line each) != 0..$((points - 1)):" >&2
        echo "$ran" | tr '\n' ' ' >&2
        echo >&2
        cat "$out"/slurm-"$job"_*.out >&2 || true
        exit 1
    fi
    # The array's first task submitted the summary as a job depending on the array: wait for it,
    # then its log must report every point (its tables are rewritten below, by hand, the same).
    t0=$SECONDS
    while [ -n "$(squeue -h -n "grainbox-quick_sweep-summary" 2>/dev/null)" ]; do
        if [ $((SECONDS - t0)) -gt 300 ]; then
            echo "slurm_test: $label: summary job still queued after 300 s" >&2
            squeue >&2 || true
            exit 1
        fi
        sleep 2
    done
    local summary_logs
    summary_logs=$(ls "$out"/slurm-*-summary.out 2>/dev/null | wc -l)
    if [ "$summary_logs" != 1 ] ||
        ! grep -q "^$points of $points points complete" "$out"/slurm-*-summary.out ||
        [ ! -s "$out/summary.csv" ]; then
        echo "slurm_test: $label: the dependent summary job did not report $points of $points points ($summary_logs logs):" >&2
        cat "$out"/slurm-*-summary.out "$out"/slurm-"$job"_*.out >&2 || true
        exit 1
    fi
    echo "slurm_test: $label: the dependent summary job reported $points of $points points"
    "$exe" sweep "$sweep" --out "$out" --summary >"$work/summary_$label.txt"
    grep -q "^$points of $points points complete" "$work/summary_$label.txt"
    # The summary: a header and one row per point, every name exactly once.
    local rows names
    rows=$(($(wc -l <"$out/summary.csv") - 1))
    names=$(tail -n +2 "$out/summary.csv" | cut -d, -f2 | sort | uniq | wc -l)
    local listed
    listed=$("$exe" sweep "$sweep" --out "$out" --list | cut -f2 | sort)
    if [ "$rows" != "$points" ] || [ "$names" != "$points" ] ||
        [ "$(tail -n +2 "$out/summary.csv" | cut -d, -f2 | sort)" != "$listed" ]; then
        echo "slurm_test: $label: summary.csv has $rows rows, $names distinct names; expected $points" >&2
        cat "$out/summary.csv" >&2
        exit 1
    fi
    echo "slurm_test: $label: $logs task logs, $points points each run once, summary.csv has $rows rows, one per point"
}

cd "$work"
out0="$work/out0"
"$exe" sweep "$sweep" --out "$out0" --emit-slurm >"$work/sweep0.sbatch"
grep -q -- '--shard "$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT"' "$work/sweep0.sbatch"
submit_and_check "array=0-3" "$work/sweep0.sbatch" "$out0"

# The same script with a 1-based array (--array=1-4): task 4 takes shard 0.
out1="$work/out1"
n=$("$exe" sweep "$sweep" --out "$out1" --emit-slurm | sed -nE 's/^#SBATCH --array=0-([0-9]+)$/\1/p')
"$exe" sweep "$sweep" --out "$out1" --emit-slurm |
    sed -E "s/^#SBATCH --array=0-$n\$/#SBATCH --array=1-$((n + 1))/" >"$work/sweep1.sbatch"
grep -q -- "--array=1-$((n + 1))" "$work/sweep1.sbatch"
submit_and_check "array=1-$((n + 1))" "$work/sweep1.sbatch" "$out1"

echo "slurm_test: passed"
