#!/usr/bin/env bash
# A campaign on a real Slurm (docs/scale-out.md), brought up on this machine by the test itself:
#   1. slurm-wlm and munge installed when missing (scripts/install-deps.sh);
#   2. a one-node slurm.conf for this host in a private temporary folder (private ports, state
#      and spool folders, munge socket and key; proctrack/linuxproc, task/none: no cgroups);
#   3. munged, slurmctld and slurmd started, each in the foreground of a background job whose
#      process id the test keeps;
#   4. a small dataset campaign (9 Hazcam items, 1 spp) submitted by scripts/slurm/submit.sh as a
#      3-task array plus the merge that depends on it;
#   5. waited for with a bounded timeout;
#   6. the merged dataset compared, byte for byte, with a single-machine run;
#   7. the fault: the same campaign again, one task cancelled (scancel) after its first item and
#      re-submitted; the merged dataset is still identical;
#   8. the daemons stopped by their process ids, on every exit path (trap).
# It prints the single-machine and Slurm times, and what Slurm adds over the bare shards: the
# array's and the merge's wall time against the shards' and the merge's own times (each task
# times its mastsim, scripts/slurm/*.sbatch). If a daemon cannot start, the test fails and prints
# the daemons' own log lines: it never skips.
#
# Usage: slurm_test.sh MASTSIM SOURCE_DIR
set -euo pipefail
M=$(realpath "$1")
SRC=$(realpath "$2")
# Every wait is bounded by one deadline, well inside CTest's TIMEOUT, so that the test fails (and
# stops its daemons) before CTest would kill it.
DEADLINE=$(($(date +%s) + ${MASTSIM_SLURM_TIMEOUT_S:-200}))

say() { echo "slurm_test: $*"; }
fail() {
  echo "slurm_test: FAIL: $*" >&2
  exit 1
}
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

((EUID == 0)) || fail "needs root: slurmd starts the jobs as their users (CI runs as root)"
bash "$SRC/scripts/install-deps.sh"
for c in munged mungekey slurmctld slurmd sbatch squeue scancel scontrol sinfo; do
  command -v "$c" > /dev/null || fail "$c is not installed (slurm-wlm and munge: scripts/install-deps.sh)"
done

late() { (($(date +%s) > DEADLINE)); }

T=$(mktemp -d /tmp/mastsim-slurm-test.XXXXXX)
pids=() watchdog="" names=(munged slurmctld slurmd)
stop_daemons() {
  local p
  # The jobs first (their processes are slurmd's children), then the daemons, newest first.
  if ((${#pids[@]} == 3)); then
    scancel --user="$(id -un)" 2> /dev/null || true
    for _ in $(seq 50); do [[ -z $(squeue -h 2> /dev/null) ]] && break; sleep 0.1; done
  fi
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do kill -TERM "${pids[i]}" 2> /dev/null || true; done
  for p in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2> /dev/null || break; sleep 0.1; done
    kill -KILL "$p" 2> /dev/null || true
    wait "$p" 2> /dev/null || true
  done
  pids=()
}
show_logs() {
  local d f
  for d in munged slurmctld slurmd; do
    # The daemon's log file; what it printed before it had one (a bad configuration) otherwise.
    f=$T/$d.log
    [[ -s $f ]] || f=$T/$d.err
    if [[ -s $f ]]; then
      echo "---- $d's own log ($(basename "$f"), last 40 lines) ----" >&2
      tail -n 40 "$f" >&2
    else
      echo "---- $d wrote no log ----" >&2
    fi
  done
}
cleanup() {
  local rc=$?
  if ((rc != 0)); then
    show_logs
    for f in "$T"/logs/*; do [[ -f $f ]] && { echo "---- job output $(basename "$f") ----" >&2; tail -n 20 "$f" >&2; }; done
  fi
  stop_daemons
  if [[ -n $watchdog ]]; then kill "$watchdog" 2> /dev/null || true; wait "$watchdog" 2> /dev/null || true; fi
  rm -rf "$T"
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# ---- 2. the configuration --------------------------------------------------------------------
# munged checks its folders: the socket's must be searchable by all, nothing writable by others.
chmod 711 "$T"
mkdir -p "$T/state" "$T/spool" "$T/logs" "$T/work"
mkdir -m 755 "$T/munge"
mungekey --create --keyfile="$T/munge.key"
chmod 400 "$T/munge.key"
read -r ctld_port slurmd_port < <(python3 -c '
import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])')
host=$(hostname -s)
cpus=$(nproc)
cat > "$T/slurm.conf" << EOF
# mastsim's Slurm test: one node, this host, everything private to $T.
ClusterName=mastsim$$
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$(id -un)
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge/munge.socket
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
MailProg=/bin/true
SlurmdParameters=config_overrides
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$T/slurm.conf

# ---- 3. the daemons --------------------------------------------------------------------------
munged -F --socket="$T/munge/munge.socket" --key-file="$T/munge.key" --pid-file="$T/munged.pid" \
  --seed-file="$T/munged.seed" > "$T/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do [[ -S $T/munge/munge.socket ]] && break; kill -0 "${pids[0]}" 2> /dev/null || break; sleep 0.1; done
[[ -S $T/munge/munge.socket ]] || fail "munged did not start (no socket $T/munge/munge.socket)"
slurmctld -D -i -f "$T/slurm.conf" > "$T/slurmctld.err" 2>&1 &
pids+=($!)
slurmd -D -f "$T/slurm.conf" -N "$host" > "$T/slurmd.err" 2>&1 &
pids+=($!)
# Should this script be killed outright (no trap runs), the watchdog stops the daemons it started.
(
  trap - EXIT INT TERM
  while kill -0 $$ 2> /dev/null; do sleep 1; done
  for p in "${pids[@]}"; do kill -TERM "$p" 2> /dev/null; done
  sleep 3
  for p in "${pids[@]}"; do kill -KILL "$p" 2> /dev/null; done
  rm -rf "$T"
) > /dev/null 2>&1 &
watchdog=$!
t_up=$(now)
up=""
for _ in $(seq 300); do
  for i in 0 1 2; do kill -0 "${pids[i]}" 2> /dev/null || fail "${names[i]} exited while starting (pid ${pids[i]})"; done
  if [[ $(sinfo -h -n "$host" -o %T 2> /dev/null) == idle ]]; then
    up=1
    break
  fi
  sleep 0.1
done
[[ -n $up ]] || fail "the node did not become idle within 30 s ($(sinfo -h -o '%N %T' 2>&1 || true))"
say "munged, slurmctld and slurmd up in $(since "$t_up") s (pids ${pids[*]}, ports $ctld_port and $slurmd_port)"

# ---- the campaign ----------------------------------------------------------------------------
cd "$T/work"
python3 - "$SRC/tests/data/plans/navcam-mast-small.json" plan.json << 'EOF'
import json, sys
p = json.load(open(sys.argv[1]))
p["name"] = "slurm-test"
p["description"] = ("mastsim's Slurm test: nine items of navcam-mast-small through the Hazcams (the "
                    "smallest images) at 1 spp; shard 2/3's last two items with both, so that it "
                    "is still running when the test cancels it after its first")
p["spp"] = 1
p["items"] = p["items"][:9]
for i, it in enumerate(p["items"]):
    it["cameras"] = ["hazcam_left", "hazcam_right"] if i in (4, 7) else ["hazcam_left"]
json.dump(p, open(sys.argv[2], "w"), indent=1)
EOF
campaign=(dataset --plan "$T/work/plan.json" --seed 5)
items=($(python3 -c 'import json; print(*[i["id"] for i in json.load(open("plan.json"))["items"]])'))

# Waits for jobs (ids) to leave the queue; fails after the bounded timeout.
wait_jobs() {
  while [[ -n $(squeue -h -j "$1" 2> /dev/null) ]]; do
    if late; then
      squeue >&2
      fail "jobs $1 not done by the deadline"
    fi
    sleep 0.2
  done
}
state() { scontrol show job "$1" 2> /dev/null | grep -o 'JobState=[A-Z_]*' | head -1 | cut -d= -f2; }
# A job's SubmitTime, StartTime or EndTime in seconds since the epoch (Slurm keeps whole seconds).
when() { date -d "$(scontrol show job "$1" 2> /dev/null | grep -o "$2=[0-9T:-]*" | head -1 | cut -d= -f2)" +%s; }
same() { diff -r "$1" "$2" > /dev/null || fail "$2 differs from the single-machine run $1: $(diff -rq "$1" "$2" | head -3)"; }

t0=$(now)
"$M" "${campaign[@]}" --threads 1 --out single 2> /dev/null
t_single=$(since "$t0")

# ---- 4-6. the array and its merge ------------------------------------------------------------
t0=$(now)
eval "$(bash "$SRC/scripts/slurm/submit.sh" "${campaign[@]}" --out slurm --shards 3 --mastsim "$M" --logs "$T/logs")"
wait_jobs "$array_job,$merge_job"
t_slurm=$(since "$t0")
for j in "${array_job}_0" "${array_job}_1" "${array_job}_2" "$merge_job"; do
  [[ $(state "$j") == COMPLETED ]] || fail "job $j ended $(state "$j")"
done
same single slurm
say "array job $array_job (3 tasks) and merge job $merge_job COMPLETED; merged dataset identical to the single-machine run"
# The bare shards: the tasks' own times (each timed its mastsim), laid on the node's CPUs in the
# array's order as the tasks were, then the merge's own time.
took() { grep -o 'exited 0 after [0-9.]*' "$1" | awk '{ print $4 }'; }
t_tasks=($(for j in 0 1 2; do took "$T/logs/${array_job}_$j.out"; done))
t_merge=$(took "$T/logs/$merge_job-merge.out")
((${#t_tasks[@]} == 3)) && [[ -n $t_merge ]] || fail "no shard times in the jobs' output"
t_bare=$(printf '%s\n' "${t_tasks[@]}" | awk -v c="$cpus" -v m="$t_merge" '
  { best = 0; for (i = 1; i < c; i++) if (free[i] < free[best]) best = i; free[best] += $1 }
  END { end = 0; for (i = 0; i < c; i++) if (free[i] > end) end = free[i]; printf "%.1f", end + m }')
# Where Slurm's time goes (whole seconds): the first task's start after the submission, the
# merge's start after the last task's end.
first_start=$(when "${array_job}_0" StartTime)
last_end=$(for j in 0 1 2; do when "${array_job}_$j" EndTime; done | sort -n | tail -1)
first_end=$(for j in 0 1; do when "${array_job}_$j" EndTime; done | sort -n | head -1)
third=""
# With two CPUs the third task waits for one of the first two.
if ((cpus == 2)); then third="the third task $(($(when "${array_job}_2" StartTime) - first_end)) s after the first CPU freed;"; fi
say "Slurm's latencies: first task started $((first_start - $(when "${array_job}_0" SubmitTime))) s after the submission;" \
  "$third" \
  "the merge $(($(when "$merge_job" StartTime) - last_end)) s after the last task ended;" \
  "the tasks ran $(for j in 0 1 2; do echo -n "$(($(when "${array_job}_$j" EndTime) - $(when "${array_job}_$j" StartTime))) "; done)s"

# ---- 7. the fault: one task cancelled mid-run, re-submitted ----------------------------------
t0=$(now)
eval "$(bash "$SRC/scripts/slurm/submit.sh" "${campaign[@]}" --out fault --shards 3 --mastsim "$M" --logs "$T/logs")"
first_merge=$merge_job
a=$array_job
# Task 1 is shard 2 of 3: items 1, 4, 7. Cancelled once its first item is recorded.
until [[ -f fault/items/${items[1]}.json ]] || late; do sleep 0.05; done
[[ -f fault/items/${items[1]}.json ]] || fail "task ${a}_1 recorded no item by the deadline"
scancel "${a}_1"
for _ in $(seq 200); do [[ $(state "${a}_1") == CANCELLED ]] && break; sleep 0.05; done
[[ $(state "${a}_1") == CANCELLED ]] || fail "task ${a}_1 is $(state "${a}_1") after scancel"
done_items=0
for i in 1 4 7; do [[ -f fault/items/${items[i]}.json ]] && done_items=$((done_items + 1)); done
((done_items < 3)) || fail "task ${a}_1 finished its three items before scancel took effect: no fault was injected"
# The re-submission: task 1 alone, its merge after it and after the first array's end.
eval "$(bash "$SRC/scripts/slurm/submit.sh" "${campaign[@]}" --out fault --shards 3 --tasks 1 --after "$a" \
  --mastsim "$M" --logs "$T/logs")"
wait_jobs "$a,$first_merge,$array_job,$merge_job"
t_fault=$(since "$t0")
[[ $(state "$first_merge") == CANCELLED ]] || fail "the first merge $first_merge ended $(state "$first_merge"), not cancelled by its failed dependency"
for j in "${a}_0" "${a}_2" "${array_job}_1" "$merge_job"; do [[ $(state "$j") == COMPLETED ]] || fail "job $j ended $(state "$j")"; done
grep -Eq " [12] already complete" "$T/logs/${array_job}_1.out" || fail "the re-submitted task did not resume: $(tail -n 2 "$T/logs/${array_job}_1.out")"
same single fault
say "fault: task ${a}_1 cancelled after $done_items of its 3 items; merge $first_merge cancelled by Slurm (dependency never satisfied);" \
  "task ${array_job}_1 re-submitted resumed, merge $merge_job COMPLETED; merged dataset identical to the single-machine run"

# ---- figures ---------------------------------------------------------------------------------
say "times: single-machine run $t_single s; bare shards ($cpus at a time: ${t_tasks[*]} s) + merge ($t_merge s) $t_bare s;" \
  "Slurm array + dependent merge (submission to the merge's end) $t_slurm s;" \
  "Slurm adds $(awk -v s="$t_slurm" -v b="$t_bare" 'BEGIN { printf "%.1f", s - b }') s over the bare shards;" \
  "fault run with the re-submission $t_fault s"
say "PASS"
