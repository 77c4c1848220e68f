#!/usr/bin/env bash
# End-to-end test of sharded reproduction on a real (one-node) Slurm cluster.
#
# Brings up munge + slurmctld + slurmd from Debian's packages (installing them if missing; needs
# root), submits a small grid as a job array of scripts/reproduce.sbatch (one shard per task, one
# shared output folder), waits, and checks that `consistency-il report --require-complete` sees every
# planned run exactly once and that every run was executed by exactly one task. Stops only the
# daemons it started, by PID.
#
#   scripts/slurm-test.sh           # the real learner, --profile quick, 4 runs in 2 tasks
#   scripts/slurm-test.sh --fake    # the synthetic test fixture (--learner synthetic), 20 runs in 3 tasks
#   scripts/slurm-test.sh --fifty   # the 50-seed grid of all four experiments (8,100 runs) in 20
#                                   # tasks, with the synthetic fixture (no sleep): the sharding,
#                                   # the shared folder and the coverage check at full size
#
# Environment: CARGO_TARGET_DIR (where to build), SLURM_TEST_TASKS (array size),
# SLURM_TEST_TIMEOUT (seconds to wait for the array, default 1800), SLURM_TEST_KEEP=1 (keep the
# scratch folder).
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
fake=0
fifty=0
[ "${1:-}" = "--fake" ] && fake=1
[ "${1:-}" = "--fifty" ] && fake=1 && fifty=1
tasks=${SLURM_TEST_TASKS:-$([ $fifty = 1 ] && echo 20 || { [ $fake = 1 ] && echo 3 || echo 2; })}
timeout=${SLURM_TEST_TIMEOUT:-1800}
[ "$(id -u)" = 0 ] || { echo "slurm-test: must run as root (starts daemons)" >&2; exit 2; }

work=$(mktemp -d /tmp/slurm-test.XXXXXX)
chmod 0755 "$work"
pids=()
munge_started=0
cleanup() {
    local rc=$?
    for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    for pid in "${pids[@]}"; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    done
    if [ "$munge_started" = 1 ] && [ -f /run/munge/munged.pid ]; then
        kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
    fi
    rm -f "$work/slurmctld.pid" "$work/slurmd.pid" /run/slurmctld.pid /run/slurmd.pid
    if [ $rc = 0 ] && [ "${SLURM_TEST_KEEP:-0}" != 1 ]; then rm -rf "$work"; else echo "slurm-test: scratch kept in $work"; fi
    exit $rc
}
trap cleanup EXIT

echo "== building consistency-il"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
(cd "$root" && cargo build --release -q -p harness --bin consistency-il)
# A private copy: other builds sharing the target folder may replace the binary meanwhile.
cp "$CARGO_TARGET_DIR/release/consistency-il" "$work/consistency-il"

echo "== packages"
missing=()
for p in munge slurmctld slurmd slurm-client; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null 2>&1 || {
        apt-get update -qq >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    }
fi

echo "== munge"
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    echo "reusing the running munged"
else
    mkdir -p /run/munge && chown munge:munge /run/munge && chmod 0755 /run/munge
    [ -s /etc/munge/munge.key ] || mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key && chmod 0400 /etc/munge/munge.key
    runuser -u munge -- /usr/sbin/munged --origin=127.0.0.1
    munge_started=1
    for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
    munge -n | unmunge >/dev/null
fi

echo "== slurm"
host=$(hostname -s)
cpus=$(env -u OMP_NUM_THREADS nproc)
mem=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.95 }' /proc/meminfo)
mkdir -p "$work/state" "$work/spool" "$work/log" "$work/out" "$work/logs"
chown slurm:slurm "$work/state" "$work/log"
comm=""
# NoInAddrAny only when the short host name resolves to exactly 127.0.0.1 (else srun can hang).
[ "$(getent ahostsv4 "$host" | awk '{print $1}' | sort -u | tr '\n' ' ')" = "127.0.0.1 " ] && comm="CommunicationParameters=NoInAddrAny"
cat > "$work/slurm.conf" <<EOF
ClusterName=citest
SlurmctldHost=$host(127.0.0.1)
SlurmUser=slurm
AuthType=auth/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
ReturnToService=2
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
MailProg=/bin/true
MinJobAge=300
$comm
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$work/slurm.conf
slurmctld -f "$SLURM_CONF"
for _ in $(seq 100); do [ -s "$work/slurmctld.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$work/slurmctld.pid")")
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.1; done
scontrol ping | grep -q UP || { cat "$work/log/slurmctld.log"; exit 1; }
slurmd -N "$host" -f "$SLURM_CONF"
for _ in $(seq 100); do [ -s "$work/slurmd.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$work/slurmd.pid")")
for _ in $(seq 200); do [ "$(sinfo -h -o %t)" = idle ] && break; sleep 0.1; done
[ "$(sinfo -h -o %t)" = idle ] || { sinfo; cat "$work/log/slurmd.log"; exit 1; }

echo "== submitting a $tasks-task array"
if [ $fifty = 1 ]; then
    # All four embedded experiments at 50 seeds, the paper profile (the synthetic learner ignores
    # the budget; the plan and its shards are the real ones).
    export CIL=$work/consistency-il OUT=$work/out EXPERIMENT=all SEEDS=50 PROFILE=paper \
        EXTRA_ARGS="--learner synthetic --synthetic-sleep-ms 0"
    plan_args=(all --seeds 50 --profile paper)
    report_args="--allow-synthetic"
elif [ $fake = 1 ]; then
    cat > "$work/grid.toml" <<'EOF'
experiment = "ablation"
name = "slurmgrid"
seeds = 2
[[grid]]
envs = ["lander", "panda"]
methods = ["bc", "thrifty", "similarity-only", "no-requery", "full"]
demos = [10]
demo_noise = ["medium"]
feedback_noise = ["medium"]
EOF
    learner_args="--learner synthetic --synthetic-sleep-ms 100"
    # `report` refuses results marked synthetic unless told.
    report_args="--allow-synthetic"
else
    cat > "$work/grid.toml" <<'EOF'
experiment = "ablation"
name = "slurmgrid"
seeds = 1
[[grid]]
envs = ["lander", "panda"]
methods = ["bc", "full"]
demos = [3]
demo_noise = ["medium"]
feedback_noise = ["medium"]
EOF
    learner_args=""
fi
if [ $fifty = 0 ]; then
    export CIL=$work/consistency-il OUT=$work/out EXPERIMENT=none PROFILE=quick EXTRA_ARGS="--config $work/grid.toml $learner_args"
    plan_args=(--config "$work/grid.toml" --profile quick)
fi
job=$(sbatch --parsable --array=0-$((tasks - 1)) --cpus-per-task=1 --chdir="$work" \
    --output="$work/logs/task-%a.out" "$root/scripts/reproduce.sbatch")
job=${job%%;*}
echo "job $job"
start=$(date +%s)
while [ -n "$(squeue -h -j "$job" 2>/dev/null)" ]; do
    [ $(($(date +%s) - start)) -lt "$timeout" ] || { squeue; echo "slurm-test: timeout" >&2; scancel "$job"; exit 1; }
    sleep 0.5
done
echo "array finished in $(($(date +%s) - start)) s"
cat "$work"/logs/task-*.out

echo "== checking"
states=$(scontrol -o show job "$job" | grep -o 'JobState=[A-Z]*' | sort | uniq -c | tr -s ' ')
echo "task states:$states"
completed=$(scontrol -o show job "$job" | grep -c 'JobState=COMPLETED' || true)
[ "$completed" = "$tasks" ] || { echo "slurm-test: $completed of $tasks tasks completed" >&2; exit 1; }
"$CIL" reproduce "${plan_args[@]}" --dry-run --out "$work/out" > "$work/plan.txt"
total=$(awk '/^shard 0\/1: [0-9]+ runs/ {print $3}' "$work/plan.txt")
[ -n "$total" ] || { cat "$work/plan.txt"; echo "slurm-test: no run count in the dry run" >&2; exit 1; }
# "<folder> <hash> env=..." lines: the planned result files, by folder.
planned=$(awk '$3 ~ /^env=/ {print $1 "/" $2}' "$work/plan.txt" | sort)
ondisk=$(cd "$work/out" && find . -mindepth 2 -maxdepth 2 -name '[0-9a-f]*.json' -printf '%P\n' | sed 's/\.json$//' | sort)
[ "$planned" = "$ondisk" ] || { echo "slurm-test: result files differ from the plan" >&2; exit 1; }
# Each run executed by exactly one task: the tasks' "finished now" counts add up to the plan.
ran=$(grep -ho '[0-9]* finished now' "$work"/logs/task-*.out | awk '{s += $1} END {print s + 0}')
[ "$ran" = "$total" ] || { echo "slurm-test: tasks executed $ran runs, plan has $total" >&2; exit 1; }
"$CIL" report "$work/out" --require-complete ${report_args:-} | tee "$work/report.txt"
# One coverage line per experiment folder, each complete; their planned counts add up to the plan.
covered=$(grep -o 'coverage .*: planned [0-9]*, found [0-9]*, missing 0, unplanned 0, duplicates 0, misnamed 0, unreadable 0' "$work/report.txt" \
    | sed -E 's/.*planned ([0-9]+), found ([0-9]+),.*/\1 \2/' | awk '$1 == $2 {s += $1} END {print s + 0}')
[ "$covered" = "$total" ] || { echo "slurm-test: the report covers $covered complete runs, plan has $total" >&2; exit 1; }
echo "slurm-test: OK ($total runs in $tasks array tasks, each run exactly once)"
