#!/usr/bin/env python3
"""Statistics an auto mode can see, from `consistency-il run --dump-labels` files (issue 30 item 3;
docs/notebook/2026-12-25-auto-mode.md): per file, the online labels' residuals against the
consensus (supported steps) and against the learner's policy; their median, 90% quantile, the
share beyond 3x the median (the tail), the lag-1 correlation of consecutive residual vectors,
the support share; and, from the truth (not visible to a filter), the corrupted share and how
well the residual separates corrupted labels (AUC). Standard library only.

Usage: scripts/auto-stats.py [--hand] DUMP.jsonl ...   (--hand: leave out the last action
dimension, Panda's gripper)
"""
import json
import math
import sys


def norm(v):
    return math.sqrt(sum(x * x for x in v))


DIMS = None  # --hand: every action dimension but the last (Panda's gripper)


def sub(a, b):
    v = [x - y for x, y in zip(a, b)]
    return v[:-1] if DIMS == "hand" else v


def quantile(xs, q):
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def auc(pos, neg):
    if not pos or not neg:
        return float("nan")
    allv = sorted([(v, 1) for v in pos] + [(v, 0) for v in neg])
    rank_sum, r = 0.0, 0
    for i, (v, lab) in enumerate(allv):
        if lab:
            rank_sum += i + 1
    n1, n0 = len(pos), len(neg)
    return (rank_sum - n1 * (n1 + 1) / 2) / (n1 * n0)


def stats(rows, ref):
    res = {}
    for r in rows:
        c = r.get(ref)
        if c:
            res[(r["episode"], r["step"])] = (sub(r["raw"], c), r["corrupted"])
    gaps = [norm(v) for v, _ in res.values()]
    med = quantile(gaps, 0.5)
    tail = sum(g > 3 * med for g in gaps) / len(gaps) if gaps else float("nan")
    num = den1 = den2 = 0.0
    for (e, t), (v, _) in res.items():
        w = res.get((e, t + 1))
        if w:
            num += sum(a * b for a, b in zip(v, w[0]))
            den1 += sum(a * a for a in v)
            den2 += sum(b * b for b in w[0])
    lag = num / math.sqrt(den1 * den2) if den1 > 0 and den2 > 0 else float("nan")
    pos = [norm(v) for v, c in res.values() if c]
    neg = [norm(v) for v, c in res.values() if not c]
    return dict(n=len(gaps), med=med, q90=quantile(gaps, 0.9), tail3=tail, lag1=lag, auc=auc(pos, neg))


def main():
    print("| file | labels | corrupted | support | ref | median | q90 | tail>3med | lag1 | AUC |")
    print("|---|---:|---:|---:|---|---:|---:|---:|---:|---:|")
    global DIMS
    args = sys.argv[1:]
    if args and args[0] == "--hand":
        DIMS, args = "hand", args[1:]
    for path in args:
        rows = [json.loads(l) for l in open(path)]
        n = len(rows)
        corr = sum(r["corrupted"] for r in rows) / n if n else float("nan")
        sup = sum(1 for r in rows if r.get("consensus")) / n if n else float("nan")
        for ref in ("consensus", "policy"):
            s = stats(rows, ref)
            print(
                f"| {path.split('/')[-1]} | {n} | {corr:.2f} | {sup:.2f} | {ref} | {s['med']:.3f} | "
                f"{s['q90']:.3f} | {s['tail3']:.3f} | {s['lag1']:.2f} | {s['auc']:.2f} |"
            )


if __name__ == "__main__":
    main()
