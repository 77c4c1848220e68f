#!/usr/bin/env python3
"""The tables of docs/notebook/2026-12-25-auto-mode.md from a folder of run results (issue 30 item
3): per regime, each arm's success per seed and the paired mean against ThriftyDAgger with a 95%
bootstrap interval; each `auto` run's branches and final statistics; and the targets (clean
feedback: labels altered and cost; share of the oracle's headroom captured; never more than 2
points below ThriftyDAgger). Standard library only.

Usage: scripts/auto-summary.py DIR [--seeds 1000,1001,...]
"""
import collections
import glob
import json
import os
import random
import sys


def regime(c):
    fb = c["feedback_noise"]
    if fb["sigma"] == 0 or fb["p"] == 0:
        return "clean"
    sem = c.get("noise_semantics", "executed")
    short = {"recorded": "rec", "executed": "exe"}[sem]
    if fb["p"] < 1:
        return f"{short} σ{fb['sigma']:g} on {fb['p']:.0%}"
    return f"{short} σ{fb['sigma']:g}"


def arm(d):
    c, s = d["config"], d.get("settings", {})
    probe = s.get("probe_truth", "off")
    if probe != "off":
        return f"{c['method']} + probe {probe}"
    if c["method"] != "full":
        return c["method"]
    if c.get("rule") == "auto":
        # the first version (a build of e25bfc4: tail share 0.15, no lag-1 guard, the base's
        # gate 120 open); the frozen one closes the gate (in that build by consensus.noise_gate)
        commit = (d.get("provenance") or {}).get("git_commit", "")
        gate = s.get("consensus", {}).get("noise_gate", 120)
        if commit.startswith("e25bfc4") and gate < 1e29:
            return "auto (first version)"
        return "auto"
    if s.get("transition_context_gain", 0) > 0 and s.get("consensus", {}).get("tau_a") is not None:
        return "recipe (transition-aware, fixed τ_a 0.75)"
    if s.get("transition_context_gain", 0) > 0:
        return "full (transition-aware, noise-aware)"
    return "full (default)"


def boot(diffs, n=10_000):
    if len(diffs) < 2:
        return None
    rng = random.Random(0)
    m = sorted(sum(rng.choice(diffs) for _ in diffs) / len(diffs) for _ in range(n))
    return m[int(0.025 * n)], m[int(0.975 * n) - 1]


def main():
    args = sys.argv[1:]
    seeds = None
    if "--seeds" in args:
        i = args.index("--seeds")
        seeds = {int(x) for x in args[i + 1].split(",")}
        args = args[:i] + args[i + 2:]
    runs = []
    for p in sorted(glob.glob(os.path.join(args[0], "*.json"))):
        with open(p) as f:
            d = json.load(f)
        if "config" in d and (seeds is None or d["config"]["seed"] in seeds):
            runs.append(d)
    cells = collections.defaultdict(lambda: collections.defaultdict(dict))
    for d in runs:
        cells[regime(d["config"])][arm(d)][d["config"]["seed"]] = d
    order = ["rec σ0.3", "rec σ1 on 25%", "exe σ0.3", "clean"]
    print("| regime | arm | success per seed | mean | Δ vs ThriftyDAgger (paired) | admitted/raw | clean altered |")
    print("|---|---|---|---:|---|---:|---:|")
    targets = []
    for reg in sorted(cells, key=lambda r: order.index(r) if r in order else 9):
        arms = cells[reg]
        base = arms.get("thrifty", {})
        for a in sorted(arms, key=lambda a: (a != "thrifty", a != "oracle", a)):
            by = arms[a]
            ss = sorted(by)
            succ = [100 * by[s]["success_rate"] for s in ss]
            common = [s for s in ss if s in base]
            diffs = [100 * (by[s]["success_rate"] - base[s]["success_rate"]) for s in common]
            ci = boot(diffs)
            delta = "–" if a == "thrifty" or not diffs else (
                f"{sum(diffs)/len(diffs):+.1f}" + (f" [{ci[0]:+.1f}, {ci[1]:+.1f}]" if ci else "") + f" (n {len(diffs)})")
            raw = [by[s]["labels"]["online_error_raw"] for s in ss]
            adm = [by[s]["labels"]["online_error_admitted"] for s in ss]
            ratio = sum(adm) / sum(raw) if sum(raw) > 0 else None
            alt = sum(by[s]["labels"]["clean_labels_altered"] for s in ss) / len(ss)
            print(f"| {reg} | {a} | {', '.join(f'{x:.0f}' for x in succ)} | {sum(succ)/len(succ):.1f} | {delta} | "
                  f"{'–' if ratio is None else f'{ratio:.2f}'} | {100*alt:.1f}% |")
        if "auto" in arms and base:
            oracle = arms.get("oracle", {})
            auto = arms["auto"]
            common = [s for s in auto if s in base]
            d_auto = [100 * (auto[s]["success_rate"] - base[s]["success_rate"]) for s in common]
            both = [s for s in common if s in oracle]
            head = [100 * (oracle[s]["success_rate"] - base[s]["success_rate"]) for s in both]
            targets.append((reg, common, d_auto, both, head, auto))
    print()
    print("| regime | auto run | branches (episodes) | median | tail | lag-1 | last branch |")
    print("|---|---|---|---:|---:|---:|---|")
    for reg in sorted(cells, key=lambda r: order.index(r) if r in order else 9):
        for a in ("auto (first version)", "auto"):
            for s, d in sorted(cells[reg].get(a, {}).items()):
                rec = d.get("auto") or {}
                st = rec.get("stats") or {}
                br = dict(collections.Counter(rec.get("branches", [])))
                last = (rec.get("last") or {}).get("branch")
                lag = st.get("lag1")
                print(f"| {reg} | {a}, seed {s} | {', '.join(f'{k} {v}' for k, v in br.items())} | "
                      f"{st.get('median_residual', 0):.3f} | {st.get('tail_share', 0):.3f} | "
                      f"{'–' if lag is None else f'{lag:.2f}'} | {last} |")
    print()
    print("| regime | target | measured | verdict |")
    print("|---|---|---|---|")
    for reg, common, d_auto, both, head, auto in targets:
        mean = sum(d_auto) / len(d_auto) if d_auto else float("nan")
        if reg == "clean":
            alt = max(auto[s]["labels"]["clean_labels_altered"] for s in auto)
            print(f"| clean | alters ≤ 1% of labels | at most {100*alt:.2f}% per run | {'met' if alt <= 0.01 else 'missed'} |")
            print(f"| clean | costs ≤ 1 point | {mean:+.1f} points (n {len(d_auto)}) | {'met' if mean >= -1 else 'missed'} |")
            continue
        h = sum(head) / len(head) if head else float("nan")
        if h >= 8:
            share = mean / h if h else float("nan")
            print(f"| {reg} | captures ≥ 50% of a headroom ≥ 8 | headroom {h:+.1f} (n {len(head)}), auto {mean:+.1f}: {100*share:.0f}% | {'met' if share >= 0.5 else 'missed'} |")
        else:
            print(f"| {reg} | (headroom {h:+.1f} < 8: no capture target) | auto {mean:+.1f} | – |")
        print(f"| {reg} | not below ThriftyDAgger by more than 2 | {mean:+.1f} (n {len(d_auto)}) | {'met' if mean >= -2 else 'missed'} |")


if __name__ == "__main__":
    main()
