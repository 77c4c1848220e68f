#!/usr/bin/env bash
# Per-label dumps of `full` (consensus) runs on the calibration seeds 1000-1004, both environments,
# feedback σ 0.3 at p 1 and p 0.25 and clean feedback (default budget, 10 demos at medium demo
# noise, executed noise): `consistency-il run --dump-labels`. Then scripts/reference-agreement.py
# compares references by their truth-chosen ceilings (docs/consensus.md, "Two references that
# must agree"). 30 runs, about 8 minutes on 2 cores. Build first:
#   cargo build --release -p harness
# Usage: scripts/reference-agreement.sh [OUT_DIR]   (default results/reference-agreement)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="$root/target/release/consistency-il"
[ -x "$bin" ] || { echo "build first: cargo build --release -p harness" >&2; exit 1; }
out="${1:-results/reference-agreement}"
jobs=()
for env in lander panda; do
    for regime in p1 p0.25 clean; do
        mkdir -p "$out/$env-$regime"
        case $regime in
            p1) fb="--feedback-p 1" ;;
            p0.25) fb="--feedback-p 0.25" ;;
            clean) fb="--feedback-noise none" ;;
        esac
        for seed in 1000 1001 1002 1003 1004; do
            jobs+=("$bin run --env $env --method full $fb --seed $seed --out $out/$env-$regime/$seed.json --dump-labels $out/$env-$regime/$seed.jsonl")
        done
    done
done
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} sh -c '{} 2>/dev/null'
python3 "$root/scripts/reference-agreement.py" "$out"
