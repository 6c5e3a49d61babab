#!/usr/bin/env bash
# Submits a mastsim campaign to Slurm as a job array of N shards plus its merge, which waits for
# every task to succeed (--dependency=afterok), and prints the two job ids (docs/scale-out.md):
#
#   scripts/slurm/submit.sh approach --trials 300 --timing off --out /shared/R --shards 30
#   array_job=1234
#   merge_job=1235
#
# CAMPAIGN-ARGS is a campaign command as mastsim takes it, with --out (on a file system every
# node sees) and without --shard: dataset ..., approach ..., point experiment ...,
# handoff experiment ..., budget .... Its merge is `mastsim <campaign> merge OUT`; the budget's is
# the budget command itself without --shard.
#
# Options (anywhere among the campaign's arguments):
#   --shards N       the number of shards (array tasks 0 .. N-1); required
#   --tasks LIST     submit only these tasks (Slurm's --array syntax, e.g. 1 or 3,7): the
#                    re-submission of tasks that were cancelled or failed; they resume
#   --after JOBS     the merge also waits for these jobs to end, however they end
#                    (colon-separated; with --tasks, the first array: --after 1234)
#   --mastsim PATH   the mastsim binary the nodes run (default: mastsim on PATH)
#   --logs DIR       the jobs' output files (default: slurm-logs in the current folder)
#   --sbatch ARGS    more sbatch options for both jobs, one word each time (--sbatch --partition=long)
# A task the array's merge needed and that was cancelled leaves that merge never satisfied:
# Slurm cancels it (--kill-on-invalid-dep=yes), and the re-submission brings a new one, which
# waits for the re-submitted tasks to succeed (afterok) and for the first array to end
# (afterany: its cancelled task never succeeds, and the merge checks every shard anyway).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)

die() {
  echo "submit.sh: $*" >&2
  exit 2
}

shards="" tasks="" after="" mastsim="mastsim" logs="slurm-logs"
sbatch_args=() campaign=()
while (($#)); do
  case $1 in
    --shards | --tasks | --after | --mastsim | --logs | --sbatch)
      (($# >= 2)) || die "$1: needs a value"
      case $1 in
        --shards) shards=$2 ;;
        --tasks) tasks=$2 ;;
        --after) after=$2 ;;
        --mastsim) mastsim=$2 ;;
        --logs) logs=$2 ;;
        --sbatch) sbatch_args+=("$2") ;;
      esac
      shift 2
      ;;
    --shard | --shard=* | --shard-count | --shard-count=*) die "$1: the array gives each task its shard (--shard auto); give --shards N" ;;
    *)
      campaign+=("$1")
      shift
      ;;
  esac
done
[[ $shards =~ ^[1-9][0-9]*$ ]] || die "--shards: '${shards}' is not a number of shards >= 1"
((${#campaign[@]} > 0)) || die "no campaign: give e.g. approach --trials 30 --out R"

# The campaign's output folder and its merge command.
out=""
for ((i = 0; i < ${#campaign[@]}; i++)); do
  case ${campaign[i]} in
    --out) out=${campaign[i + 1]:-} ;;
    --out=*) out=${campaign[i]#--out=} ;;
  esac
done
[[ -n $out ]] || die "the campaign has no --out folder"
case "${campaign[0]} ${campaign[1]:-}" in
  "dataset "*) merge=(dataset merge "$out") ;;
  "approach "*) merge=(approach merge "$out") ;;
  "point experiment") merge=(point experiment merge "$out") ;;
  "handoff experiment") merge=(handoff experiment merge "$out") ;;
  # The budget has no merge subcommand: the same command without --shard runs any profile still
  # missing and writes the report once every profile's figures are in.
  "budget "*) merge=("${campaign[@]}") ;;
  *) die "'${campaign[*]:0:2}' is not a campaign (dataset, approach, point experiment, handoff experiment, budget)" ;;
esac
command -v sbatch > /dev/null || die "sbatch is not on PATH (Slurm's client commands; slurm-client on Debian)"
if [[ $mastsim == */* ]]; then mastsim=$(cd "$(dirname "$mastsim")" && pwd)/$(basename "$mastsim"); fi
mkdir -p "$logs"
logs=$(cd "$logs" && pwd)

# The jobs inherit this environment (sbatch's default --export=ALL): MASTSIM, and with --tasks
# the campaign's shard count.
export MASTSIM=$mastsim
if [[ -n $tasks ]]; then export MASTSIM_SHARD_COUNT=$shards; else unset MASTSIM_SHARD_COUNT; fi
array=$(sbatch --parsable --array="${tasks:-0-$((shards - 1))}" --output="$logs/%A_%a.out" "${sbatch_args[@]}" \
  "$here/shard.sbatch" "${campaign[@]}")
array=${array%%;*}
merge_job=$(sbatch --parsable --dependency="afterok:$array${after:+,afterany:$after}" --kill-on-invalid-dep=yes \
  --output="$logs/%j-merge.out" "${sbatch_args[@]}" "$here/merge.sbatch" "${merge[@]}")
merge_job=${merge_job%%;*}
echo "array_job=$array"
echo "merge_job=$merge_job"
