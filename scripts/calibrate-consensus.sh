#!/usr/bin/env bash
# Calibrates the consensus rule's radius and z on seeds >= 1000 with the label probe (no learning):
# for each (env, radius, z) prints admitted/raw error at feedback σ 0.3 p 1, precision/recall and
# admitted/raw at p 0.25, and clean-feedback admitted error / clean labels altered.
# Usage: scripts/calibrate-consensus.sh [radii] [zs]   (build first: cargo build --release --workspace --examples)
set -euo pipefail
cd "$(dirname "$0")/.."
P=target/release/examples/label_probe
radii=${1:-"1.0 1.5 2.0"}
zs=${2:-"2 3 4"}
field() { sed -E "s/.*$1 ([^ ]+).*/\1/"; }
printf '%-6s %6s %4s | %8s | %6s %6s %8s | %7s %7s\n' env radius z "p1 ratio" prec recall "p.25 rat" clean_err altered
for env in lander panda; do
  for r in $radii; do
    for z in $zs; do
      a=$($P --env "$env" --fb-p 1 --radius "$r" --z "$z")
      b=$($P --env "$env" --fb-p 0.25 --radius "$r" --z "$z")
      c=$($P --env "$env" --fb-sigma 0 --radius "$r" --z "$z")
      printf '%-6s %6s %4s | %8s | %6s %6s %8s | %7s %7s\n' "$env" "$r" "$z" \
        "$(echo "$a" | field ratio)" "$(echo "$b" | field precision)" "$(echo "$b" | field 'recall')" \
        "$(echo "$b" | field ratio)" "$(echo "$c" | sed -E "s/.*admitted ([0-9.]+) ratio.*/\1/")" "$(echo "$c" | field 'clean altered')"
    done
  done
done
