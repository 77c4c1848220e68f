#!/usr/bin/env bash
# The detection ceiling of the consensus rule's reference (docs/consensus.md, "The ceiling of the
# consensus reference"). For each row, `label_probe --ceiling` (seeds 1000-1002, 10 expert-driven
# episodes per seed, executed noise) prints what the best threshold on the residual ‖a_t − c_t‖
# could reach, chosen knowing which labels are corrupted, and the same for a consensus without
# context bias. Rows marked "recorded noise" execute the clean action and record the noisy label;
# rows with a transition gain append the context's change over the step to each step's context
# (docs/consensus.md, "A transition-aware context"). Prints a markdown table. Build first:
#   cargo build --release -p harness --example label_probe
set -euo pipefail
P="$(cd "$(dirname "$0")/.." && pwd)/target/release/examples/label_probe"
[ -x "$P" ] || { echo "build first: cargo build --release -p harness --example label_probe" >&2; exit 1; }
lander="--z 5 --noise-kappa 2 --noise-demo-var 0.06 --noise-gate 30"
panda="--z 3 --noise-kappa 2 --noise-demo-var 0.09 --noise-gate 30"
row() {
    local env=$1 base=$2 label=$3; shift 3
    local out=()
    for p in 0.25 1; do
        # The rule's consensus (first line) and the bias-free median (last line); a temporal row
        # takes the probe's temporal reference in place of the consensus.
        local all
        all="$("$P" --env "$env" --fb-p "$p" --ceiling $base "$@" 2>/dev/null)"
        if [ "${label#temporal}" != "$label" ]; then
            out+=("$(echo "$all" | grep '^ceiling (temporal')")
        else
            out+=("$(echo "$all" | grep '^ceiling (' | sed -n '1p;$p')")
        fi
    done
    parse() {
        sed -E 's/.*supported ([0-9.]+).*reference error q50\/q90 ([0-9.]+)\/([0-9.]+).*precision ≥ 0.9 ([0-9.]+), precision at recall ≥ 0.8 ([0-9.]+).*admitted\/raw best τ ([0-9.]+), per-step oracle ([0-9.]+)/\1 \2 \3 \4 \5 \6 \7/'
    }
    read -r s25 q50 q90 r90 p80 ratio25 _ <<<"$(echo "${out[0]}" | head -1 | parse)"
    read -r _ _ _ _ _ ratio1 oracle1 <<<"$(echo "${out[1]}" | head -1 | parse)"
    printf '| %s | %s | %s | %s / %s | %s | %s | %s | %s | %s |\n' "$env" "$label" "$s25" "$q50" "$q90" "$r90" "$p80" "$ratio25" "$ratio1" "$oracle1"
    if [ "$label" = "default" ]; then
        read -r _ bq50 bq90 br90 bp80 bratio25 _ <<<"$(echo "${out[0]}" | tail -1 | parse)"
        read -r _ _ _ _ _ bratio1 boracle1 <<<"$(echo "${out[1]}" | tail -1 | parse)"
        printf '| %s | %s | %s | %s / %s | %s | %s | %s | %s | %s |\n' "$env" "no context bias (16 demo-noise labels)" "1" "$bq50" "$bq90" "$br90" "$bp80" "$bratio25" "$bratio1" "$boracle1"
    fi
}
echo "| env | consensus | supported (p 0.25) | reference error q50 / q90 (p 0.25) | recall at precision ≥ 0.9 (p 0.25) | precision at recall ≥ 0.8 (p 0.25) | admitted/raw, best τ (p 0.25) | admitted/raw, best τ (p 1) | admitted/raw, per-step oracle (p 1) |"
echo "|---|---|---:|---:|---:|---:|---:|---:|---:|"
row lander "$lander" default --radius 1.5
row lander "$lander" "radius 0.4" --radius 0.4
row lander "$lander" "radius 3" --radius 3
row lander "$lander" "k_steps 64, k_segments 64" --radius 1.5 --k-steps 64 --k-segments 64
row lander "$lander" "local-linear (ridge 0.1, k_steps 32)" --radius 1.5 --ridge 0.1 --k-steps 32
row lander "$lander" "clean demos" --radius 1.5 --demo-sigma 0
row lander "$lander" "30 clean demos" --radius 1.5 --demo-sigma 0 --demos 30
row lander "$lander" "temporal median of the label's own episode, t ± 1..3 (no memory)" --radius 1.5 --ceiling-temporal 3
row lander "$lander" "recorded noise" --radius 1.5 --recorded
row lander "$lander" "recorded noise, transition gain 1, radius 2.5" --radius 2.5 --recorded --transition-gain 1
row panda "$panda" default --radius 1.5
row panda "$panda" "radius 3" --radius 3
row panda "$panda" "radius 3, k_steps 32, k_segments 64" --radius 3 --k-steps 32 --k-segments 64
row panda "$panda" "local-linear (ridge 0.1, k_steps 32)" --radius 1.5 --ridge 0.1 --k-steps 32
row panda "$panda" "clean demos" --radius 1.5 --demo-sigma 0
row panda "$panda" "30 clean demos" --radius 1.5 --demo-sigma 0 --demos 30
row panda "$panda" "temporal median of the label's own episode, t ± 1..3 (no memory)" --radius 1.5 --ceiling-temporal 3
row panda "$panda" "transition gain 2, radius 4" --radius 4 --transition-gain 2
row panda "$panda" "recorded noise" --radius 1.5 --recorded
row panda "$panda" "recorded noise, transition gain 2, radius 4" --radius 4 --recorded --transition-gain 2
