#!/usr/bin/env python3
"""Paired success difference of two arms of a report's runs.csv, per feedback-noise row, with a
95% bootstrap interval over seeds (10,000 resamples, fixed seed): `scripts/paired-diff.py
REPORT_DIR ARM_A ARM_B [--env panda] [--semantics recorded]`, an arm being `method` or
`method/rule` (e.g. `full/auto`, `idm-relabel`). Prints a Markdown table: row, n, mean of A − B in
points, interval."""
import argparse
import csv
import random
import sys
from collections import defaultdict


def arm_of(row):
    return row["method"] + (f"/{row['rule']}" if row["rule"] else "")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("report_dir")
    p.add_argument("arm_a")
    p.add_argument("arm_b")
    p.add_argument("--env")
    p.add_argument("--semantics")
    a = p.parse_args(argv)
    cells = defaultdict(dict)
    with open(f"{a.report_dir}/runs.csv", newline="") as f:
        for row in csv.DictReader(f):
            if a.env and row["env"] != a.env:
                continue
            if a.semantics and row["noise_semantics"] != a.semantics:
                continue
            key = (row["env"], row["feedback_sigma"], row["noise_semantics"])
            cells[key].setdefault(arm_of(row), {})[row["seed"]] = float(row["success_rate"])
    rng = random.Random(0)
    print("| env | feedback | semantics | n | A − B (points) | 95% interval |")
    print("|---|---|---|---|---|---|")
    for key in sorted(cells):
        x, y = cells[key].get(a.arm_a, {}), cells[key].get(a.arm_b, {})
        seeds = sorted(set(x) & set(y))
        if not seeds:
            continue
        d = [100 * (x[s] - y[s]) for s in seeds]
        means = sorted(
            sum(rng.choice(d) for _ in d) / len(d) for _ in range(10_000)
        )
        lo, hi = means[249], means[9_749]
        print(
            f"| {key[0]} | {key[1]} | {key[2]} | {len(d)} | {sum(d) / len(d):+.1f} | [{lo:+.1f}, {hi:+.1f}] |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
