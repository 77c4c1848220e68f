#!/usr/bin/env python3
"""One line per row of `report`'s headroom tables: the oracle's headroom over ThriftyDAgger, the
filter's gain (default rule and auto) and the best alternative's, each with its share of the
headroom — the first-screen table of docs/results.md. Standard library only.

Usage: scripts/headroom-summary.py REPORT_DIR [--min-headroom 8] [--all]

REPORT_DIR is `report`'s output (it reads tables/*headroom*.csv). By default only rows whose
headroom is at least --min-headroom points with an interval excluding 0 (issue 30's bar); --all
prints every row (shares only where the headroom's interval excludes 0). A cell with fewer than
10 pairs is marked with its n.
"""
import csv
import glob
import os
import sys

FILTERS = {"full_consensus": "filter (default)", "full_auto": "filter (auto)"}
ALTERNATIVES = {"huber": "huber", "small_loss": "small-loss",
                "ensemble_weight": "ensemble-weight", "idm_relabel": "idm-relabel"}


def cell(row, key):
    m = row.get(f"{key}_mean", "")
    if m == "":
        return None
    return float(m), float(row[f"{key}_lo"]), float(row[f"{key}_hi"]), int(row[f"{key}_n"])


def fmt(c, head):
    """A paired gain with its interval, and its share of `head` (None: no share shown)."""
    if c is None:
        return "—"
    m, lo, hi, n = c
    share = f", {100 * m / head:.0f}%" if head else ""
    warn = f" (n {n})" if n < 10 else ""
    return f"{m:+.1f} [{lo:+.1f}, {hi:+.1f}]{share}{warn}"


def main():
    args = sys.argv[1:]
    if not args:
        sys.exit(__doc__)
    min_head = 8.0
    if "--min-headroom" in args:
        min_head = float(args[args.index("--min-headroom") + 1])
    show_all = "--all" in args
    print("| env | feedback errors | semantics | headroom (oracle − ThriftyDAgger) | filter (default) | filter (auto) | best alternative |")
    print("|---|---|---|---|---|---|---|")
    for path in sorted(glob.glob(os.path.join(args[0], "tables", "*headroom*.csv"))):
        stem = os.path.basename(path)[:-4]
        env = "Panda" if "_panda" in stem else "lander"
        sem = "recorded" if stem.endswith("_recorded") else "executed"
        suffix = "_recorded" if sem == "recorded" else ""
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                head = cell(row, "headroom_pts")
                if head is None:
                    continue
                if not show_all and not (head[0] >= min_head and head[1] > 0):
                    continue
                # A share only of a headroom whose interval excludes 0 (as report's tables).
                of = head[0] if head[1] > 0 else None
                filters = [fmt(cell(row, f"{k}{suffix}_delta_pts"), of) for k in FILTERS]
                best = None
                for k, name in ALTERNATIVES.items():
                    c = cell(row, f"{k}{suffix}_delta_pts")
                    if c is not None and (best is None or c[0] > best[1][0]):
                        best = (name, c)
                alt = "—" if best is None else f"{best[0]} {fmt(best[1], of)}"
                noise = row[list(row)[0]].split(":")[0]
                h = f"{head[0]:+.1f} [{head[1]:+.1f}, {head[2]:+.1f}]"
                print(f"| {env} | {noise} | {sem} | {h} | {filters[0]} | {filters[1]} | {alt} |")


if __name__ == "__main__":
    main()
