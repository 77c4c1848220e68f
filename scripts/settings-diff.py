#!/usr/bin/env python3
"""Paired success differences between arms that differ only in `auto.*` settings, from a folder of
run results (a calibration such as harness/configs/calibration/auto-margin-huber.toml).

An arm is the run's non-default `auto` settings (`settings.auto` in the result; `default` when it
has none of the keys given); rows are (env, feedback errors, semantics). For each row and each arm
other than BASE, the mean over the seeds both ran of arm − BASE, in points; then the mean of those
row means per env and semantics. Standard library only.

Usage: scripts/settings-diff.py DIR --keys transition_margin,huber_delta [--base default]
"""
import argparse
import collections
import glob
import json
import os


def feedback_name(fb):
    if isinstance(fb, dict) and "model" in fb:
        return fb["model"]
    if isinstance(fb, dict) and (fb.get("sigma") == 0 or fb.get("p") == 0):
        return "none"
    if isinstance(fb, dict):
        return f"sigma={fb.get('sigma')},p={fb.get('p')}"
    return str(fb)


def arm_of(result, keys):
    auto = result.get("settings", {}).get("auto", {})
    parts = [f"{k}={auto[k]}" for k in keys if k in auto]
    return ",".join(parts) if parts else "default"


def load(dir_, keys):
    rows = collections.defaultdict(lambda: collections.defaultdict(dict))
    for path in sorted(glob.glob(os.path.join(dir_, "*.json"))):
        if os.path.basename(path) == "plan.json":
            continue
        with open(path) as f:
            r = json.load(f)
        c = r["config"]
        row = (c["env"], feedback_name(c["feedback_noise"]), c.get("noise_semantics", "executed"))
        rows[row][arm_of(r, keys)][c["seed"]] = 100.0 * r["success_rate"]
    return rows


def table(rows, base):
    arms = sorted({a for r in rows.values() for a in r if a != base})
    lines = ["| env | feedback | semantics | " + base + " (%) | " + " | ".join(f"{a} − {base}" for a in arms) + " |",
             "|---|---|---|---|" + "---|" * len(arms)]
    summary = collections.defaultdict(list)
    for row in sorted(rows):
        by_arm = rows[row]
        b = by_arm.get(base, {})
        cells = [f"{sum(b.values()) / len(b):.1f} (n={len(b)})" if b else ""]
        for a in arms:
            seeds = [s for s in by_arm.get(a, {}) if s in b]
            if not seeds:
                cells.append("")
                continue
            d = sum(by_arm[a][s] - b[s] for s in seeds) / len(seeds)
            cells.append(f"{d:+.1f} (n={len(seeds)})")
            summary[(row[0], row[2], a)].append(d)
        lines.append("| " + " | ".join(list(row) + cells) + " |")
    lines += ["", "| env | semantics | arm | mean of row means − " + base + " | rows |", "|---|---|---|---|---|"]
    for (env, sem, a), ds in sorted(summary.items()):
        lines.append(f"| {env} | {sem} | {a} | {sum(ds) / len(ds):+.2f} | {len(ds)} |")
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dir")
    p.add_argument("--keys", required=True, help="comma-separated auto.* keys that define the arms")
    p.add_argument("--base", default="default")
    a = p.parse_args()
    print(table(load(a.dir, a.keys.split(",")), a.base))


if __name__ == "__main__":
    main()
