#!/usr/bin/env python3
"""Compare label references by their truth-chosen ceilings, from per-label dumps.

Usage: scripts/reference-agreement.py DUMP_DIR   (made by scripts/reference-agreement.sh)

DUMP_DIR holds ENV-REGIME/SEED.jsonl files of `consistency-il run --dump-labels` (REGIME: p1,
p0.25, clean). Each line is one online label: raw, clean, consensus (or null), policy (the
learner's ensemble mean before it trained on the episode). A reference test flags a label when
its score exceeds a threshold τ and replaces it by a replacement action; the references are

- consensus: score ‖raw − consensus‖, replacement the consensus (what `labels.ceiling` measures);
- policy: score ‖raw − policy‖, replacement the policy (`labels.policy_ceiling`);
- both disagree → policy / → consensus: score min(‖raw − consensus‖, ‖raw − policy‖), i.e. a
  label is flagged only when *both* references are farther than τ from it.

Table 1 gives, per environment and noisy regime, the best any τ could do chosen with the truth
(mean over seeds of the per-run values). Table 2 asks whether one τ serves noisy and clean
feedback at once: for fixed τ, admitted/raw under p 1 against the share of clean labels altered
and the admitted error under clean feedback. A label is corrupted when the noise moved it by more
than δ = 0.1·√A. Standard library only.
"""
import glob
import json
import math
import os
import sys


def l2(a, b):
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))


def both(r):
    if r["consensus"] is None:
        return None
    return min(l2(r["raw"], r["consensus"]), l2(r["raw"], r["policy"]))


REFERENCES = [
    ("consensus", lambda r: None if r["consensus"] is None else l2(r["raw"], r["consensus"]), lambda r: r["consensus"]),
    ("policy", lambda r: l2(r["raw"], r["policy"]), lambda r: r["policy"]),
    ("both disagree → policy", both, lambda r: r["policy"]),
    ("both disagree → consensus", both, lambda r: r["consensus"]),
]
TAUS = [0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.2]


def load(folder):
    runs = []
    for path in sorted(glob.glob(os.path.join(folder, "*.jsonl"))):
        with open(path) as f:
            rows = [json.loads(line) for line in f if line.strip()]
        if rows:
            runs.append(rows)
    return runs


def ceiling(rows, score, replace):
    """(recall at precision ≥ 0.9, precision at recall ≥ 0.8, best admitted/raw) over every τ."""
    raw_total = sum(l2(r["raw"], r["clean"]) for r in rows)
    corrupted = sum(r["corrupted"] for r in rows)
    items = []
    for r in rows:
        s = score(r)
        if s is not None:
            items.append((s, r["corrupted"], l2(r["raw"], r["clean"]), l2(replace(r), r["clean"])))
    items.sort(key=lambda x: -x[0])
    flagged_bad = flagged_good = 0
    admitted = raw_total
    r90 = p80 = 0.0
    best = 1.0
    for i, (s, bad, e_raw, e_rep) in enumerate(items):
        flagged_bad += bad
        flagged_good += not bad
        admitted += e_rep - e_raw
        if i + 1 < len(items) and items[i + 1][0] == s:
            continue
        precision = flagged_bad / (flagged_bad + flagged_good)
        recall = flagged_bad / corrupted if corrupted else 0.0
        if precision >= 0.9:
            r90 = max(r90, recall)
        if recall >= 0.8:
            p80 = max(p80, precision)
        if raw_total > 0:
            best = min(best, admitted / raw_total)
    return r90, p80, best


def at_tau(rows, score, replace, tau):
    """(admitted/raw, share of uncorrupted labels altered, admitted error) with threshold τ."""
    raw = adm = 0.0
    altered = clean = 0
    for r in rows:
        e = l2(r["raw"], r["clean"])
        s = score(r)
        flag = s is not None and s > tau
        raw += e
        adm += l2(replace(r), r["clean"]) if flag else e
        if not r["corrupted"]:
            clean += 1
            altered += flag
    return (adm / raw if raw > 0 else None), altered / max(1, clean), adm / len(rows)


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else float("nan")


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    top = sys.argv[1]
    envs = sorted({os.path.basename(d).split("-")[0] for d in glob.glob(os.path.join(top, "*-*"))})
    print("Best threshold chosen with the truth (mean over seeds):\n")
    print("| env | feedback | reference | seeds | recall at precision ≥ 0.9 | precision at recall ≥ 0.8 | admitted/raw, best τ |")
    print("|---|---|---|---:|---:|---:|---:|")
    for env in envs:
        for regime, name in [("p0.25", "σ 0.3 p 0.25"), ("p1", "σ 0.3 p 1")]:
            runs = load(os.path.join(top, f"{env}-{regime}"))
            if not runs:
                continue
            for ref, score, replace in REFERENCES:
                vals = [ceiling(rows, score, replace) for rows in runs]
                print(
                    f"| {env} | {name} | {ref} | {len(runs)} | "
                    + " | ".join(f"{mean(v[i] for v in vals):.2f}" for i in range(3))
                    + " |"
                )
    print("\nOne threshold for noisy and clean feedback (mean over seeds; p 1: admitted/raw; clean: share of labels altered, admitted error):\n")
    print("| env | reference | " + " | ".join(f"τ {t:g}" for t in TAUS) + " |")
    print("|---|---|" + "---:|" * len(TAUS))
    for env in envs:
        noisy = load(os.path.join(top, f"{env}-p1"))
        clean = load(os.path.join(top, f"{env}-clean"))
        if not noisy or not clean:
            continue
        for ref, score, replace in REFERENCES:
            cells = []
            for t in TAUS:
                ratio = mean(at_tau(rows, score, replace, t)[0] for rows in noisy)
                c = [at_tau(rows, score, replace, t) for rows in clean]
                cells.append(f"{ratio:.2f}; {100 * mean(x[1] for x in c):.1f}%, {mean(x[2] for x in c):.3f}")
            print(f"| {env} | {ref} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
