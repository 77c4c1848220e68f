#!/usr/bin/env python3
"""Do checked-in results come back byte for byte from today's binary?

    scripts/bit-identity.py [--bin target/release/consistency-il] [--base OLD_BIN] [--per-cell 2]
                            [--out DIR] FOLDER...

For every (environment, rule family) cell found in the result folders, takes the first
`--per-cell` results of a filtering method (full, no-requery, similarity-only; sorted by file
name, so the choice is fixed), reruns each with `consistency-il run` from the flags and `--set`
overrides its own `config` records, and compares the new result without `wall_seconds` and
`provenance` with the checked-in one, or, with `--base`, with the same run of another binary
(e.g. main's, before a refactoring: results checked in by older commits may lack metrics added
since). Prints one line per run and exits non-zero when any differs. Standard library only.
"""

import argparse
import glob
import json
import os
import subprocess
import sys


def leaves(tree, prefix=""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def command(binary, config, out):
    args = [binary, "run", "--env", config["env"], "--method", config["method"],
            "--demos", str(config["demos"]),
            "--demo-noise", str(config["demo_noise"]["sigma"]), "--demo-p", str(config["demo_noise"]["p"]),
            "--feedback-noise", str(config["feedback_noise"]["sigma"]),
            "--feedback-p", str(config["feedback_noise"]["p"]),
            "--requery", config["requery"], "--rule", config["rule"],
            "--noise-semantics", config["noise_semantics"], "--profile", config["profile"],
            "--seed", str(config["seed"]), "--out", out]
    for key, value in leaves(config.get("settings", {})):
        args += ["--set", f"{key}={json.dumps(value)}"]
    return args


def comparable(path):
    with open(path) as f:
        result = json.load(f)
    result.pop("wall_seconds", None)
    result.pop("provenance", None)
    return result


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default="target/release/consistency-il")
    ap.add_argument("--base", help="compare with this binary's run instead of the checked-in file")
    ap.add_argument("--per-cell", type=int, default=2)
    ap.add_argument("--out", default="/tmp/consistency-il-bit-identity")
    ap.add_argument("folders", nargs="+")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    cells = {}
    for folder in a.folders:
        for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
            if os.path.basename(path) == "plan.json":
                continue
            with open(path) as f:
                config = json.load(f)["config"]
            if config["method"] not in ("full", "no-requery", "similarity-only"):
                continue
            cell = cells.setdefault((config["env"], config["rule"]), [])
            if len(cell) < a.per_cell:
                cell.append(path)
    failed = 0
    for (env, rule), paths in sorted(cells.items()):
        for path in paths:
            with open(path) as f:
                config = json.load(f)["config"]
            out = os.path.join(a.out, os.path.basename(path))
            run = subprocess.run(command(a.bin, config, out), capture_output=True, text=True)
            if run.returncode != 0:
                print(f"FAILED to run {path}: {run.stderr.strip()}")
                failed += 1
                continue
            reference = path
            if a.base:
                reference = out + ".base.json"
                base = subprocess.run(command(a.base, config, reference), capture_output=True, text=True)
                if base.returncode != 0:
                    print(f"FAILED to run the base binary on {path}: {base.stderr.strip()}")
                    failed += 1
                    continue
            old, new = comparable(reference), comparable(out)
            differing = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
            what = f"{env} {rule} {config['method']} seed {config['seed']} ({path})"
            print(("same      " if not differing else "DIFFERENT ") + what
                  + ("" if not differing else " in " + ", ".join(differing)))
            failed += bool(differing)
    print(f"{sum(len(p) for p in cells.values()) - failed} same, {failed} different or failed")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
