#!/usr/bin/env python3
"""Issue #10's targets for the filter, measured on a reproduction folder.

Usage: scripts/filter-targets.py [RUNS_DIR]   (default docs/reproduction/runs)

Reads the ablation, frequency and noise-grid result files of `consistency-il reproduce all` and
prints, per environment, the consensus rule's `full` method against each target of issue #10
(seeds 0-9, 10 demos at medium demo noise):

- feedback sigma 0.3 p 1 (ablation): admitted label error <= 0.7 x raw;
- feedback sigma 0.3 p 0.25 (frequency): detection precision >= 0.9, recall >= 0.8, admitted <= 0.5 x raw;
- clean feedback (noise grid, feedback none): admitted error <= 0.03, clean labels altered <= 2%;
- success (frequency): full - thrifty >= 0 in mean paired difference at every cell;
- success (ablation): oracle >= full >= thrifty.

Label numbers are means over seeds (ratios are of the means, as in scripts/label-quality.py).
Paired differences use the same seeds of both arms, with a 95% bootstrap interval (10,000
resamples, fixed seed). Standard library only.
"""
import importlib.util
import os
import sys
from collections import defaultdict

_here = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location("label_quality", os.path.join(_here, "label-quality.py"))
lq = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lq)


def arm(d):
    """(method, rule) of a run; rule only for the filtering methods."""
    c = d["config"]
    if c["method"] in ("similarity-only", "no-requery", "full"):
        return (c["method"], c.get("rule", "consensus"))
    return (c["method"], None)


def index(runs):
    """(env, semantics, feedback (sigma, p), demo (sigma, p), arm) -> seed -> run."""
    out = defaultdict(dict)
    for d in runs:
        c = d["config"]
        fb, dn = c["feedback_noise"], c["demo_noise"]
        key = (
            c["env"],
            c.get("noise_semantics", "executed"),
            (fb["sigma"], fb["p"]),
            (dn["sigma"], dn["p"]),
            arm(d),
        )
        out[key][c["seed"]] = d
    return out


def labels(runs, field):
    return lq.mean([r["labels"].get(field) for r in runs])


def verdict(ok):
    return "met" if ok else "**missed**"


def paired(a, b):
    """Mean and 95% interval of success(a) - success(b) over their common seeds."""
    diffs = lq.success_diffs(a, b)
    if not diffs:
        return None
    lo, hi = lq.boot_ci(diffs)
    return len(diffs), lq.mean(diffs), lo, hi


def fmt_paired(p):
    if p is None:
        return "–"
    n, m, lo, hi = p
    return f"{100 * m:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}] (n {n})"


def main():
    root = sys.argv[1] if len(sys.argv) > 1 else "docs/reproduction/runs"
    runs = []
    for exp in ("ablation", "frequency", "noise-grid"):
        folder = os.path.join(root, exp)
        if os.path.isdir(folder):
            runs += [(exp, d) for d in lq.load(folder)]
    if not runs:
        sys.exit(f"no results under {root}")
    by_exp = {exp: index([d for e, d in runs if e == exp]) for exp in ("ablation", "frequency", "noise-grid")}
    medium = (0.3, 1.0)
    full, thrifty, oracle = ("full", "consensus"), ("thrifty", None), ("oracle", None)
    envs = sorted({d["config"]["env"] for _, d in runs})

    print("### Label targets (consensus rule, `full`)\n")
    print("| env | semantics | target | measured | verdict |")
    print("|---|---|---|---|---|")
    for env in envs:
        for sem in ("executed", "recorded"):
            cell = list(by_exp["ablation"].get((env, sem, (0.3, 1.0), medium, full), {}).values())
            if cell:
                raw, adm = labels(cell, "online_error_raw"), labels(cell, "online_error_admitted")
                ratio = adm / raw if raw else None
                print(
                    f"| {env} | {sem} | σ 0.3 p 1: admitted ≤ 0.7 × raw | {lq.fmt(ratio, 2)} "
                    f"({lq.fmt(adm)} / {lq.fmt(raw)}) | {verdict(ratio is not None and ratio <= 0.7)} |"
                )
            cell = list(by_exp["frequency"].get((env, sem, (0.3, 0.25), medium, full), {}).values())
            if cell:
                prec, rec = labels(cell, "detection_precision"), labels(cell, "detection_recall")
                raw, adm = labels(cell, "online_error_raw"), labels(cell, "online_error_admitted")
                ratio = adm / raw if raw else None
                ok = (prec or 0) >= 0.9 and (rec or 0) >= 0.8 and ratio is not None and ratio <= 0.5
                print(
                    f"| {env} | {sem} | σ 0.3 p 0.25: precision ≥ 0.9, recall ≥ 0.8, admitted ≤ 0.5 × raw | "
                    f"{lq.fmt(prec, 2)}, {lq.fmt(rec, 2)}, {lq.fmt(ratio, 2)} | {verdict(ok)} |"
                )
        # Clean feedback is the same under both semantics; the noise grid runs it executed.
        cell = list(by_exp["noise-grid"].get((env, "executed", (0.0, 0.0), medium, full), {}).values())
        if cell:
            adm, alt = labels(cell, "online_error_admitted"), labels(cell, "clean_labels_altered")
            ok = adm is not None and adm <= 0.03 and alt is not None and alt <= 0.02
            print(
                f"| {env} | – | clean: admitted ≤ 0.03, clean labels altered ≤ 2% | "
                f"{lq.fmt(adm)}, {100 * alt:.1f}% | {verdict(ok)} |"
            )

    print("\n### Success targets (percentage points, paired by seed, 95% bootstrap intervals)\n")
    print("| env | semantics | cell | comparison | difference | verdict |")
    print("|---|---|---|---|---|---|")
    for env in envs:
        for sem in ("executed", "recorded"):
            for p in (0.25, 0.5, 0.75, 1.0):
                f = by_exp["frequency"].get((env, sem, (0.3, p), medium, full), {})
                t = by_exp["frequency"].get((env, sem, (0.3, p), medium, thrifty), {})
                d = paired(f, t)
                if d:
                    print(
                        f"| {env} | {sem} | frequency σ 0.3 p {p:g} | full − thrifty | {fmt_paired(d)} | "
                        f"{verdict(d[1] >= 0)} |"
                    )
            cells = {a: by_exp["ablation"].get((env, sem, (0.3, 1.0), medium, a), {}) for a in (full, thrifty, oracle)}
            for name, a, b in (("oracle − full", oracle, full), ("full − thrifty", full, thrifty)):
                d = paired(cells[a], cells[b])
                if d:
                    print(
                        f"| {env} | {sem} | ablation σ 0.3 p 1 | {name} | {fmt_paired(d)} | "
                        f"{verdict(d[1] >= 0)} |"
                    )


if __name__ == "__main__":
    main()
