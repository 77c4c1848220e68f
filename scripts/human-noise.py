#!/usr/bin/env python3
"""Human-like feedback error models (issue 30, item 1): calibration of their defaults and the
measurement on calibration seeds.

    scripts/human-noise.py calibrate [--bin B] [--out DIR] [--jobs 2]
    scripts/human-noise.py measure   [--bin B] [--out DIR] [--jobs 2] [--methods thrifty,full,oracle]
    scripts/human-noise.py table     [--out DIR] [--methods ...]

`calibrate`: ThriftyDAgger, recorded semantics, profile quick, seed 1000, lander and Panda;
for Gaussian medium (sigma 0.3, p 1) and each candidate parameter of each model, the RMS of the
online label error ||raw - clean|| over every online label of the runs (from --dump-labels), so
that a model's default can be matched to the medium Gaussian's RMS (what an MSE learner sees of
label noise). `measure`: recorded semantics, profile paper, seeds 1000-1004, both environments,
every model at its defaults and Gaussian medium, methods thrifty, full (the default filter) and
oracle. `table`: success and label metrics per (environment, noise, method) from the results in
--out. Standard library only; runs that already have a result are not rerun.
"""

import argparse
import concurrent.futures as cf
import json
import math
import os
import subprocess
import sys

MODELS = ["slip", "gripper-timing", "lag", "drift", "overshoot", "hesitation", "mix"]
# The defaults, written out (the binary's defaults are these; the results record them in full).
DEFAULTS = ["slip:rate=0.07,steps=2", "gripper-timing:shift=2", "lag:steps=2",
            "drift:sigma=0.3,theta=0.1", "overshoot:gain=1.5", "hesitation:steps=2,scale=0.1"]
if os.environ.get("WITH_MIX", "1") == "1":
    DEFAULTS.append("mix")
CANDIDATES = {
    "medium": ["medium"],
    "slip": ["slip:rate=0.05", "slip:rate=0.07", "slip:rate=0.1"],
    "gripper-timing": ["gripper-timing:shift=1", "gripper-timing:shift=2", "gripper-timing:shift=3"],
    "lag": ["lag:steps=1", "lag:steps=2", "lag:steps=3"],
    "drift": ["drift:sigma=0.3"],
    "overshoot": ["overshoot:gain=0.5", "overshoot:gain=1", "overshoot:gain=1.5"],
    "hesitation": ["hesitation:steps=1", "hesitation:steps=2", "hesitation:steps=3"],
}
CAL_SEEDS = (1000,)
ENVS = ["lander", "panda"]


def envs_for(noise):
    return ["panda"] if noise.startswith("gripper-timing") else ENVS


def tag(noise):
    return noise.replace(":", "_").replace("=", "").replace(",", "_")


def run(binary, out_dir, env, method, noise, seed, profile, labels, extra=()):
    stem = f"{env}-{method}-{tag(noise)}-{profile}-s{seed}"
    out = os.path.join(out_dir, stem + ".json")
    dump = os.path.join(out_dir, stem + ".jsonl")
    if os.path.exists(out) and (not labels or os.path.exists(dump)):
        return out
    args = [binary, "run", "--env", env, "--method", method, "--feedback-noise", noise,
            "--noise-semantics", "recorded", "--profile", profile, "--seed", str(seed),
            "--out", out, *extra]
    if labels:
        args += ["--dump-labels", dump]
    subprocess.run(["nice", *args], check=True, stderr=subprocess.DEVNULL)
    return out


def calibrate(a):
    jobs = [(env, n, s) for group in CANDIDATES.values() for n in group
            for env in envs_for(n) for s in CAL_SEEDS]
    with cf.ThreadPoolExecutor(a.jobs) as ex:
        list(ex.map(lambda j: run(a.bin, a.out, j[0], "thrifty", j[1], j[2], "quick", True), jobs))
    print(f"{'noise':<26} {'env':<7} {'labels':>6} {'mean':>6} {'rms':>6} {'corrupted':>9}")
    for group in CANDIDATES.values():
        for n in group:
            for env in envs_for(n):
                errs, bad = [], 0
                for s in CAL_SEEDS:
                    path = os.path.join(a.out, f"{env}-thrifty-{tag(n)}-quick-s{s}.jsonl")
                    for line in open(path):
                        r = json.loads(line)
                        errs.append(r["noise"])
                        bad += r["corrupted"]
                k = max(len(errs), 1)
                rms = math.sqrt(sum(e * e for e in errs) / k)
                print(f"{n:<26} {env:<7} {len(errs):>6} {sum(errs) / k:>6.3f} {rms:>6.3f} {bad / k:>9.3f}")


def grid(a):
    noises = ["medium", *DEFAULTS]
    # Two seeds of both environments first, then the rest (Panda before the lander).
    blocks = [a.seeds[:2], a.seeds[2:]]
    return [(env, m, n, s) for block in blocks for env in ["panda", "lander"] for s in block
            for n in noises if env in envs_for(n) for m in a.methods]


def measure(a):
    jobs = grid(a)
    with cf.ThreadPoolExecutor(a.jobs) as ex:
        list(ex.map(lambda j: run(a.bin, a.out, j[0], j[1], j[2], j[3], "paper", False), jobs))
    table(a)


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else float("nan")


def table(a):
    rows = {}
    for env, m, n, s in grid(a):
        path = os.path.join(a.out, f"{env}-{m}-{tag(n)}-paper-s{s}.json")
        if not os.path.exists(path):
            continue
        r = json.load(open(path))
        rows.setdefault((env, n, m), []).append(r)
    print("| env | noise | method | runs | success % | raw error | admitted/raw | precision | recall | clean altered | error corr. (raw) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (env, n, m), rs in rows.items():
        online = [r["labels"]["online"] for r in rs]
        raw = mean([o.get("online_error_raw") for o in online])
        adm = mean([o.get("online_error_admitted") for o in online])
        f = lambda k: mean([o.get(k) for o in online])
        fmt = lambda x: "–" if math.isnan(x) else f"{x:.2f}"
        print(f"| {env} | {n} | {m} | {len(rs)} | {100 * mean([r['success_rate'] for r in rs]):.1f} | "
              f"{fmt(raw)} | {fmt(adm / raw if raw else float('nan'))} | {fmt(f('detection_precision'))} | "
              f"{fmt(f('detection_recall'))} | {fmt(f('clean_labels_altered'))} | {fmt(f('error_correlation_raw'))} |")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", choices=["calibrate", "measure", "table"])
    p.add_argument("--bin", default="target/release/consistency-il")
    p.add_argument("--out", default="/tmp/human-noise")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seeds", default="1000,1001,1002,1003,1004",
                   type=lambda s: [int(x) for x in s.split(",")])
    p.add_argument("--methods", default="thrifty,full,oracle", type=lambda s: s.split(","))
    a = p.parse_args()
    os.makedirs(a.out, exist_ok=True)
    {"calibrate": calibrate, "measure": measure, "table": table}[a.command](a)


if __name__ == "__main__":
    sys.exit(main())
