#!/usr/bin/env python3
"""Per-seed success of the lander's ThriftyDAgger and oracle runs, by wind (and any other setting the runs set), with the paired
oracle - thrifty difference.

Usage: scripts/lander-wind.py RESULTS_DIR [RESULTS_DIR ...]

Reads the result files (`consistency-il reproduce --out DIR` writes DIR/<name>/*.json; give the
<name> folders) and groups the lander runs by their resolved wind (the result's
`settings.lander`, calm when absent), the other settings the run's config sets, and method. Per wind it prints every seed's final success
rate, the per-method mean, and the paired difference oracle - thrifty over the seeds both hold
with a 95% bootstrap interval (10,000 resamples, seeded 0: scripts/label-quality.py's boot_ci)
and a 95% Student t interval. Standard library only.
"""
import importlib.util
import math
import os
import statistics
import sys
from collections import defaultdict

_here = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location("label_quality", os.path.join(_here, "label-quality.py"))
lq = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lq)

# Two-sided 95% Student t quantiles by degrees of freedom (1..30).
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def t_ci(diffs):
    n = len(diffs)
    if n < 2 or n - 1 > len(T975):
        return (None, None)
    m = statistics.mean(diffs)
    h = T975[n - 2] * statistics.stdev(diffs) / math.sqrt(n)
    return m - h, m + h


def wind_of(d):
    w = d.get("settings", {}).get("lander") or {}
    return (w.get("wind_power", 0.0), w.get("turbulence_power", 0.0))


def other_settings(d):
    """The run's explicitly set settings other than the wind, as a sortable string."""
    s = dict(d["config"].get("settings") or {})
    s.pop("lander", None)
    return ", ".join(f"{k} {v}" for k, v in sorted(s.items()))


def pct(x):
    return "–" if x is None else f"{100 * x:+.1f}"


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    cells = defaultdict(dict)  # (wind, method) -> seed -> run
    for folder in sys.argv[1:]:
        for d in lq.load(folder):
            c = d["config"]
            if c["env"] == "lander" and c["method"] in ("thrifty", "oracle"):
                cells[((wind_of(d), other_settings(d)), c["method"])][c["seed"]] = d
    for cell in sorted({w for w, _ in cells}):
        (wind, other) = cell
        t, o = cells.get((cell, "thrifty"), {}), cells.get((cell, "oracle"), {})
        extra = f"; {other}" if other else ""
        print(f"## wind_power {wind[0]:g}, turbulence_power {wind[1]:g}{extra}\n")
        print("| seed | thrifty | oracle | oracle - thrifty |")
        print("|---|---|---|---|")
        for s in sorted(set(t) | set(o)):
            a = t[s]["success_rate"] if s in t else None
            b = o[s]["success_rate"] if s in o else None
            diff = None if a is None or b is None else b - a
            fa = "–" if a is None else f"{100 * a:.0f}%"
            fb = "–" if b is None else f"{100 * b:.0f}%"
            print(f"| {s} | {fa} | {fb} | {pct(diff)} |")
        mt = lq.mean([r["success_rate"] for r in t.values()])
        mo = lq.mean([r["success_rate"] for r in o.values()])
        diffs = lq.success_diffs(o, t)
        md = lq.mean(diffs)
        blo, bhi = lq.boot_ci(diffs)
        tlo, thi = t_ci(diffs)
        fm = lambda x: "–" if x is None else f"{100 * x:.1f}%"
        print(f"| mean | {fm(mt)} (n {len(t)}) | {fm(mo)} (n {len(o)}) | {pct(md)} |")
        print()
        print(f"oracle - thrifty, paired over {len(diffs)} seeds: {pct(md)} points; "
              f"95% bootstrap [{pct(blo)}, {pct(bhi)}], 95% t [{pct(tlo)}, {pct(thi)}]\n")


if __name__ == "__main__":
    main()
