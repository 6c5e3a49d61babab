#!/usr/bin/env bash
# One shard of a mastsim campaign, as one task of a Slurm job array (docs/scale-out.md):
#
#   sbatch --array=0-9 scripts/slurm/shard.sbatch approach --trials 300 --timing off --out /shared/R
#
# runs `mastsim approach --trials 300 --timing off --out /shared/R --shard auto` in each task:
# the task's place in the array (SLURM_ARRAY_TASK_ID, _MIN, _COUNT) is its shard. A re-submission
# of some tasks (--array=3,7) sets MASTSIM_SHARD_COUNT to the campaign's shard count: the array
# indices are then the shards' numbers from 0. MASTSIM is the mastsim binary (default: on PATH).
# scripts/slurm/submit.sh submits this array and the merge job that waits for it.
#
# Every shard writes only its own files, each atomically, into the campaign folder on a shared
# file system; a task re-queued after a node failure (--requeue) or re-submitted resumes, keeping
# what it had finished.
#SBATCH --job-name=mastsim-shard
#SBATCH --cpus-per-task=1
#SBATCH --requeue
set -euo pipefail
args=("$@" --shard auto)
# A dataset's shard resumes (its other campaigns resume by themselves): a re-queued or
# re-submitted task keeps the items it had finished.
if [[ ${1:-} == dataset && " $* " != *" --resume "* ]]; then args+=(--resume); fi
if [[ -n ${MASTSIM_SHARD_COUNT:-} ]]; then args+=(--shard-count "$MASTSIM_SHARD_COUNT"); fi
# Render threads: the CPUs Slurm gave the task, unless the campaign's arguments say.
threads=1
for a in "$@"; do if [[ $a == --threads || $a == --threads=* ]]; then threads=""; fi; done
if [[ -n $threads ]]; then args+=(--threads "${SLURM_CPUS_PER_TASK:-1}"); fi
task="task ${SLURM_ARRAY_TASK_ID:-?} of array job ${SLURM_ARRAY_JOB_ID:-?}"
echo "mastsim-shard: $task on $(hostname -s): ${MASTSIM:-mastsim} ${args[*]}" >&2
# The shard's own time, beside what the scheduler adds (docs/scale-out.md).
start=$(date +%s.%N)
rc=0
"${MASTSIM:-mastsim}" "${args[@]}" || rc=$?
echo "mastsim-shard: $task exited $rc after $(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.2f", b - a }') s" >&2
exit $rc
