#!/usr/bin/env python3
"""Summarise a label-quality grid (harness/configs/label-quality.toml) as markdown tables.

Usage: scripts/label-quality.py [RESULTS_DIR ...]   (default results/label-quality)

Several folders are read as one grid (runs of the same arm and seed in two folders: the last wins).

Per environment and feedback regime, for each method (and rule family): mean over seeds of the raw
and admitted online label error and their ratio, detection precision and recall, the share of clean
labels altered, final success and the expert share of environment steps; then per-seed paired
differences of success against ThriftyDAgger with a 95% bootstrap interval (10,000 resamples,
each interval from its own stream seeded 0, so it does not depend on the other arms read); and,
for the runs that record it (consensus rule), the ceiling of the rule's
consensus (`labels.ceiling`: the best any threshold on the residual could do, chosen with the
truth; docs/consensus.md), and the same ceiling with the learner's own policy as the reference
(`labels.policy_ceiling`, every online run that records it); and, for the runs that record them,
the error correlations of consecutive labels (`labels.error_correlation_*`). Standard library only.
"""
import glob
import json
import os
import random
import sys
from collections import defaultdict


def load(folder):
    runs = []
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        if os.path.basename(path) == "plan.json":
            continue
        with open(path) as f:
            d = json.load(f)
        if "config" in d:
            runs.append(d)
    return runs


def label(d):
    c = d["config"]
    m = c["method"]
    if m in ("similarity-only", "no-requery", "full"):
        rule = c.get("rule", "consensus")
        # ablations away from the method: requery answered otherwise, changed labels dropped
        ablation = ""
        if c.get("requery", "proposal") != "proposal":
            ablation += f"; requery by {c['requery']}"
        changed = d.get("settings", {}).get("changed_labels", "admit")
        if changed != "admit":
            ablation += {"drop": "; changed labels dropped", "ask": "; changed labels asked again"}.get(
                changed, f"; changed labels: {changed}"
            )
        cons = d.get("settings", {}).get("consensus", {})
        gain = d.get("settings", {}).get("transition_context_gain", 0.0)
        # how the consensus sees a step: transition-aware context, action dimensions left to the
        # label (both absent from results that predate them)
        context = (
            f", transition gain {gain:g}, radius {cons.get('radius', 0.0):g}" if gain > 0.0 else ""
        )
        if cons.get("exempt_dims"):
            context += f", action dims {','.join(map(str, cons['exempt_dims']))} exempt"
        if rule == "consensus" and cons.get("noise_kappa", 0.0) > 0.0:
            # the noise-aware mode: kappa, demo label variance, block gate
            rg = d.get("settings", {}).get("run_gate", {})
            run = (
                f", run gate {rg['ratio']:g} open {rg.get('open', 0.0):g}"
                if rg.get("ratio", 0.0) > 0.0
                else ""
            )
            # settings away from the harness defaults that a calibration varies
            extra = context
            if cons.get("min_support", 5) != 5:
                extra += f", min support {cons['min_support']}"
            probe = d.get("settings", {}).get("probe_clean_labels", "off")
            if probe != "off":
                extra += f"; probe: clean labels where {probe}"
            return (
                f"{m} (consensus, noise κ {cons['noise_kappa']:g}, "
                f"σ_d² {cons.get('noise_demo_var', 0.0):g}, gate {cons.get('noise_gate', 0.0):g}{run}{extra}{truth_probe(d)}{ablation})"
            )
        if rule == "consensus" and cons.get("tau_a") is not None:
            # a fixed outlier threshold instead of the noise-scaled one
            return f"{m} (consensus, fixed τ_a {cons['tau_a']:g}{context}{truth_probe(d)}{ablation})"
        if rule == "auto":
            return f"{m} (auto{context}{truth_probe(d)}{ablation})"
        return f"{m} ({rule}{truth_probe(d)}{ablation})"
    return m + truth_probe(d)


def truth_probe(d):
    """The truth-based probe of a run (`probe_truth`, absent when off)."""
    probe = d.get("settings", {}).get("probe_truth", "off")
    return "" if probe == "off" else f" [probe: {probe}]"


def regime(c):
    fb = c["feedback_noise"]
    if fb["sigma"] == 0 or fb["p"] == 0:
        return "clean feedback"
    return f"feedback σ {fb['sigma']:g} p {fb['p']:g}, {c.get('noise_semantics', 'executed')}"


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def success_diffs(a, b):
    """Per-seed success differences a − b over the seeds both arms have (seed -> run maps)."""
    return [a[s]["success_rate"] - b[s]["success_rate"] for s in sorted(set(a) & set(b))]


def boot_ci(diffs, n=10_000):
    """95% percentile bootstrap interval of the mean of `diffs` (n resamples). Every interval draws
    from its own random stream, seeded 0, so it depends on its own differences only, never on
    which other arms or folders a call reads."""
    if len(diffs) < 2:
        return (None, None)
    rng = random.Random(0)
    means = sorted(
        sum(rng.choice(diffs) for _ in diffs) / len(diffs) for _ in range(n)
    )
    return means[int(0.025 * n)], means[int(0.975 * n) - 1]


def fmt(x, d=3):
    return "–" if x is None else f"{x:.{d}f}"


ORDER = ["thrifty", "full (paper)", "full (consensus)", "oracle"]


def ordered(methods):
    """Method labels in table order: the ORDER ones first, then the rest as they sort."""
    return sorted(methods, key=lambda k: ORDER.index(k) if k in ORDER else 99)


def main():
    folders = sys.argv[1:] or ["results/label-quality"]
    runs = [d for folder in folders for d in load(folder)]
    if not runs:
        sys.exit(f"no results in {' '.join(folders)}")
    cells = defaultdict(lambda: defaultdict(dict))  # (env, regime) -> label -> seed -> run
    for d in runs:
        c = d["config"]
        cells[(c["env"], regime(c))][label(d)][c["seed"]] = d
    for (env, reg) in sorted(cells):
        methods = cells[(env, reg)]
        print(f"\n### {env}, {reg}, medium demo noise\n")
        print("| method | seeds | raw error | admitted error | admitted/raw | precision | recall | recall (any change) | clean labels altered | success | expert share |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for m in ordered(methods):
            rs = list(methods[m].values())
            lab = [r["labels"] for r in rs]
            raw = mean([l.get("online_error_raw") for l in lab])
            adm = mean([l.get("online_error_admitted") for l in lab])
            share = mean([r["expert_steps"] / max(1, r["expert_steps"] + r["robot_steps"]) for r in rs])
            print(
                f"| {m} | {len(rs)} | {fmt(raw)} | {fmt(adm)} | "
                f"{fmt(adm / raw if raw and adm is not None else None, 2)} | "
                f"{fmt(mean([l.get('detection_precision') for l in lab]), 2)} | "
                f"{fmt(mean([l.get('detection_recall') for l in lab]), 2)} | "
                f"{fmt(mean([l.get('detection_recall_any') for l in lab]), 2)} | "
                f"{fmt(mean([l.get('clean_labels_altered') for l in lab]), 3)} | "
                f"{fmt(mean([r['success_rate'] for r in rs]), 2)} | {fmt(share, 2)} |"
            )
        base = methods.get("thrifty", {})
        lines = []
        for m in ordered(methods):
            if m == "thrifty":
                continue
            diffs = success_diffs(methods[m], base)
            if not diffs:
                continue
            lo, hi = boot_ci(diffs)
            lines.append(
                f"| {m} − thrifty | {len(diffs)} | {fmt(mean(diffs), 2)} | [{fmt(lo, 2)}, {fmt(hi, 2)}] |"
            )
        if lines:
            print("\nPaired success difference against ThriftyDAgger (same seeds):\n")
            print("| comparison | seeds | mean difference | 95% bootstrap interval |")
            print("|---|---:|---:|---|")
            print("\n".join(lines))
        correlation_table(methods)
        ceiling_table(
            methods,
            "ceiling",
            "Ceiling of the rule's consensus (best threshold on the residual, chosen with the truth; mean over seeds):",
        )
        ceiling_table(
            methods,
            "policy_ceiling",
            "Ceiling of the learner's own policy as the reference (its ensemble mean before it trains on the episode; best threshold, chosen with the truth; mean over seeds):",
        )


def correlation_table(methods):
    """The error correlation of consecutive labels, for the runs that record it (labels
    `error_correlation_raw`, `_admitted`, `_changed`; runs made before it existed have none)."""
    rows = []
    for m in ordered(methods):
        keys = ("error_correlation_raw", "error_correlation_admitted", "error_correlation_changed")
        lab = [r["labels"] for r in methods[m].values() if any(k in r["labels"] for k in keys)]
        if not lab:
            continue
        g = lambda k: mean([l.get(k) for l in lab])
        rows.append(
            f"| {m} | {len(lab)} | {fmt(g('error_correlation_raw'), 2)} | "
            f"{fmt(g('error_correlation_admitted'), 2)} | {fmt(g('error_correlation_changed'), 2)} |"
        )
    if rows:
        print(
            "\nError correlation of consecutive labels (Σ e_{t−1}·e_t / Σ (‖e_{t−1}‖² + ‖e_t‖²)/2, "
            "e = label − clean action; about 0 for independent noise; mean over seeds):\n"
        )
        print("| method | seeds | raw labels | admitted labels | labels the filter changed |")
        print("|---|---:|---:|---:|---:|")
        print("\n".join(rows))


def ceiling_table(methods, key, title):
    """One row per method of the runs that record `labels[key]` (a CeilingMetrics)."""
    rows = []
    for m in ordered(methods):
        cs = [r["labels"][key] for r in methods[m].values() if r["labels"].get(key)]
        if not cs:
            continue
        g = lambda k: mean([c.get(k) for c in cs])
        # Without corrupted labels (clean feedback) recall and precision are undefined.
        noisy = any(r["labels"].get("corrupted", 0) > 0 for r in methods[m].values())
        r90 = g("recall_at_precision_0_9") if noisy else None
        p80 = g("precision_at_recall_0_8") if noisy else None
        rows.append(
            f"| {m} | {len(cs)} | {fmt(g('supported_share'), 2)} | "
            f"{fmt(g('reference_error_q50'))} / {fmt(g('reference_error_q90'))} | "
            f"{fmt(r90, 2)} | {fmt(p80, 2)} | "
            f"{fmt(g('admitted_ratio_best'), 2)} | {fmt(g('admitted_ratio_oracle'), 2)} |"
        )
    if rows:
        print(f"\n{title}\n")
        print("| method | seeds | supported | reference error q50 / q90 | recall at precision ≥ 0.9 | precision at recall ≥ 0.8 | admitted/raw, best τ | admitted/raw, per-label oracle |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|")
        print("\n".join(rows))

if __name__ == "__main__":
    main()
