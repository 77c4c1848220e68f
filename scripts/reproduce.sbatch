#!/bin/bash
# Slurm job array for `consistency-il reproduce`: task k of an array of N runs shard k/N of the
# plan, every task writing into the same shared results folder. See docs/cluster.md.
#
#   sbatch --array=0-15 scripts/reproduce.sbatch            # all four experiments in 16 shards
#   EXPERIMENT=ablation PROFILE=quick sbatch --array=0-3 scripts/reproduce.sbatch
#
# Environment (all optional): CIL (binary, default `consistency-il` on PATH), EXPERIMENT (default
# `all`), OUT (shared results folder, default `results`), SEEDS, PROFILE (quick|paper, default
# paper), EXTRA_ARGS (appended verbatim, e.g. "--config my.toml").
#SBATCH --job-name=consistency-il
#SBATCH --cpus-per-task=4
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail

: "${SLURM_ARRAY_TASK_ID:?submit with sbatch --array=0-(N-1)}"
# Shard index counts from the array's first index, so --array=1-16 works as well as 0-15.
index=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
count=${SLURM_ARRAY_TASK_COUNT:-1}

args=(reproduce)
[ "${EXPERIMENT:-all}" != none ] && args+=("${EXPERIMENT:-all}")
args+=(--out "${OUT:-results}" --jobs "${SLURM_CPUS_PER_TASK:-1}" --shard "$index/$count" --profile "${PROFILE:-paper}")
[ -n "${SEEDS:-}" ] && args+=(--seeds "$SEEDS")
# shellcheck disable=SC2206 # EXTRA_ARGS is split on purpose
[ -n "${EXTRA_ARGS:-}" ] && args+=($EXTRA_ARGS)

echo "task $SLURM_ARRAY_TASK_ID on $(hostname): ${CIL:-consistency-il} ${args[*]}"
exec "${CIL:-consistency-il}" "${args[@]}"
