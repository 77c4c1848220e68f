#!/usr/bin/env python3
"""The chaos floor (harness/configs/chaos-floor.toml) as a markdown table.

Usage: scripts/chaos-floor.py CHAOS_DIR [LABEL_QUALITY_DIR]

CHAOS_DIR holds ThriftyDAgger runs with `probe_label_epsilon` 0 and the probe's ε values: the same
run with one online label moved by ε. Per environment and feedback regime, the per-seed paired
success difference (probed − plain): mean with a 95% bootstrap interval (10,000 resamples, seed 0
for every row), standard deviation, largest |Δ| and how many seeds moved at all. With LABEL_QUALITY_DIR
(the label-quality grid, same seeds and cells), the same for full (consensus) − thrifty next to
it, with the share of labels the filter altered, and a check that the plain arm reproduces the
grid's thrifty runs. Standard library only.
"""
import importlib.util
import math
import os
import sys
from collections import defaultdict

_here = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location("label_quality", os.path.join(_here, "label-quality.py"))
lq = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lq)


def epsilon(d):
    return (d.get("settings") or {}).get("probe_label_epsilon", 0.0)


def cell(d):
    c = d["config"]
    n = (d.get("final_eval") or {}).get("episodes", 50)
    return (c["env"], lq.regime(c) + ("" if n == 50 else f", {n} final episodes"))


def sd(xs):
    if len(xs) < 2:
        return None
    m = sum(xs) / len(xs)
    return math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))


def paired(a, b):
    """Per-seed differences a − b (success, points) over the seeds both have; the bootstrap has its
    own fixed seed, so a row's interval does not depend on the rows printed before it."""
    diffs = [100.0 * d for d in lq.success_diffs(a, b)]
    lo, hi = lq.boot_ci(diffs)
    return {
        "n": len(diffs),
        "mean": lq.mean(diffs),
        "ci": (lo, hi),
        "sd": sd(diffs),
        "max": max((abs(x) for x in diffs), default=None),
        "moved": sum(1 for x in diffs if x != 0.0),
    }


def altered_share(d):
    """Share of a run's online labels the filter changed or dropped."""
    seen = d["labels"]["online_labels_seen"]
    if not seen:
        return 0.0
    dropped = 1.0 - (d["labels"].get("admitted_share") or 0.0)
    return d["filter"]["steps_changed"] / seen + dropped


def fmt_paired(p):
    if p is None or p["n"] == 0:
        return "–"
    lo, hi = p["ci"]
    ci = f" [{lo:+.1f}, {hi:+.1f}]" if lo is not None else ""
    return (
        f"{p['mean']:+.1f}{ci}; SD {lq.fmt(p['sd'], 1)}; max {p['max']:.1f}; "
        f"{p['moved']}/{p['n']} moved"
    )


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    runs = lq.load(sys.argv[1])
    if not runs:
        sys.exit(f"no results in {sys.argv[1]}")
    arms = defaultdict(dict)  # (cell, ε) -> seed -> run
    for d in runs:
        if d["config"]["method"] == "thrifty":
            arms[(cell(d), epsilon(d))][d["config"]["seed"]] = d
    eps = sorted({e for (_, e) in arms if e != 0.0})
    cells = sorted({c for (c, _) in arms})
    grid = defaultdict(dict)  # (cell, method label) -> seed -> run
    if len(sys.argv) > 2:
        for d in lq.load(sys.argv[2]):
            if d["config"].get("noise_semantics", "executed") == "executed":
                grid[(cell(d), lq.label(d))][d["config"]["seed"]] = d
    head = ["env", "feedback", "thrifty success %"]
    head += [f"Δ ε {e:g} (points)" for e in eps]
    if grid:
        head += ["full (consensus) − thrifty (points)", "labels altered by full"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    same = total = 0
    for c in cells:
        plain = arms.get((c, 0.0), {})
        row = [c[0], c[1], lq.fmt(lq.mean([100.0 * d["success_rate"] for d in plain.values()]), 1)]
        row += [fmt_paired(paired(arms.get((c, e), {}), plain)) for e in eps]
        if grid:
            full = next(
                (v for (gc, m), v in grid.items() if gc == c and m.startswith("full (consensus")),
                {},
            )
            row.append(fmt_paired(paired(full, plain)) if full else "–")
            altered = [altered_share(d) for d in full.values()]
            row.append(f"{100.0 * lq.mean(altered):.2f}%" if altered else "–")
            grid_thrifty = grid.get((c, "thrifty"), {})
            for s, d in plain.items():
                if s in grid_thrifty:
                    total += 1
                    g = grid_thrifty[s]
                    same += all(d[k] == g[k] for k in ("success_rate", "expert_steps", "robot_steps", "labels"))
        print("| " + " | ".join(row) + " |")
    if grid:
        print(f"\nplain arm equals the label-quality grid's thrifty run (success, steps, labels): {same}/{total}")
    # Runs that differ only in the final evaluation's size must have trained identically.
    base = {}
    for (c, e), m in arms.items():
        for seed, d in m.items():
            if d["final_eval"]["episodes"] == 50:
                base[(c[0], lq.regime(d["config"]), e, seed)] = d
    same = total = 0
    for (c, e), m in arms.items():
        for seed, d in m.items():
            b = base.get((c[0], lq.regime(d["config"]), e, seed))
            if d["final_eval"]["episodes"] != 50 and b is not None:
                total += 1
                same += all(d[k] == b[k] for k in ("expert_steps", "robot_steps", "labels", "iterations"))
    if total:
        print(f"runs with a larger final evaluation trained as the 50-episode ones (steps, labels, iterations): {same}/{total}")


if __name__ == "__main__":
    main()
