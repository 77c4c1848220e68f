#!/usr/bin/env python3
"""Where a consensus filter cleans labels: online labels split by whether the rule's consensus
supported them, from `consistency-il run --dump-labels` files (harness::labels::LabelRecord).

Usage: scripts/supported-split.py DUMP.jsonl [DUMP.jsonl ...]

Prints a markdown table, one row per dump and a pooled row: the share of supported labels, the
mean raw and admitted error (‖label − clean action‖, dropped labels left out) on supported and on
unsupported labels, and the ensemble's mean novelty on each. (How correlated consecutive labels'
errors are is a run metric, `labels.error_correlation_*`, printed by scripts/label-quality.py.) docs/consensus.md, "A
transition-aware context", makes the dumps with:

    for s in 0 1 2; do
      target/release/consistency-il run --env panda --method full --demos 10 --demo-noise medium \
        --feedback-noise 0.3 --feedback-p 1 --noise-semantics recorded --seed $s \
        --set transition_context_gain=2 --set consensus.radius=4 --set consensus.noise_gate=30 \
        --set run_gate.ratio=4.5 --set run_gate.open=12 \
        --out results/split-$s.json --dump-labels results/split-$s.jsonl
    done
    scripts/supported-split.py results/split-{0,1,2}.jsonl

Standard library only.
"""
import json
import math
import os
import sys


def dist(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def mean(v):
    return sum(v) / len(v) if v else float("nan")


def row(name, recs):
    sup = [r for r in recs if r["consensus"] is not None]
    uns = [r for r in recs if r["consensus"] is None]

    def err(rs, key):
        return mean([dist(r[key], r["clean"]) for r in rs if r[key] is not None])

    def nov(rs):
        return mean([r["novelty"] for r in rs])

    return (
        f"| {name} | {len(recs)} | {len(sup) / len(recs):.2f} | {err(sup, 'raw'):.3f} | "
        f"{err(sup, 'admitted'):.3f} | {nov(sup):.4f} | {err(uns, 'raw'):.3f} | "
        f"{err(uns, 'admitted'):.3f} | {nov(uns):.4f} |"
    )


def main(paths):
    if not paths:
        sys.exit(__doc__)
    print(
        "| dump | labels | supported | raw error (supported) | admitted error (supported) | "
        "novelty (supported) | raw error (unsupported) | admitted error (unsupported) | "
        "novelty (unsupported) |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    pooled = []
    for p in paths:
        with open(p) as f:
            recs = [json.loads(line) for line in f if line.strip()]
        if not recs:
            continue
        pooled += recs
        print(row(os.path.basename(p), recs))
    if len(paths) > 1 and pooled:
        print(row("pooled", pooled))


if __name__ == "__main__":
    main(sys.argv[1:])
