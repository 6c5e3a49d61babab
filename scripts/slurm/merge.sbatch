#!/usr/bin/env bash
# The merge of a sharded mastsim campaign (docs/scale-out.md), run once its array has finished:
# scripts/slurm/submit.sh submits it with --dependency=afterok:ARRAY, e.g.
#
#   sbatch --dependency=afterok:1234 scripts/slurm/merge.sbatch approach merge /shared/R
#
# The merge checks that every shard's files are present, intact and of the campaign, then writes
# the outputs a single-machine run writes (the same bytes); otherwise it exits 2 with one line
# naming the file and the field, and writes nothing. MASTSIM is the mastsim binary.
#SBATCH --job-name=mastsim-merge
#SBATCH --cpus-per-task=1
set -euo pipefail
echo "mastsim-merge: job ${SLURM_JOB_ID:-?} on $(hostname -s): ${MASTSIM:-mastsim} $*" >&2
start=$(date +%s.%N)
rc=0
"${MASTSIM:-mastsim}" "$@" || rc=$?
echo "mastsim-merge: job ${SLURM_JOB_ID:-?} exited $rc after $(awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.2f", b - a }') s" >&2
exit $rc
