"""Decision latency through Python, and the subprocess client's round trip.

    python python/bench/bench_decide.py                       # binding only
    python python/bench/bench_decide.py --cli target/release/consistency-il
    python python/bench/bench_decide.py --check-us 50         # exit 1 if the 10k median is above 50 µs

The binding rows time `rule.decide(memory, states, actions, embedding, contexts=...)` from Python, the
setup of `consistency-il bench core`: a candidate of 8 steps × (22-D state, 4-D action, 9 context
features) against a memory of n
random unit embeddings of dimension 64 (the paper rule with k = 5 and τ_sim 0.2, so every neighbour
is examined; the consensus rule at its defaults with radius 100), one call at a time. Each time is
one Python call: array conversion, GIL release, the core's decision, building the Decision object.
The client row times one `decide` round trip (JSON encode, pipe, service, JSON decode) through
`consistency_il.client` against a memory of 1000 segments. Median and 99th percentile in µs.

`--check-us` compares the median of the paper rule at 10k segments (over many calls, after a
warm-up) with a bound and fails above it; CI runs it with the issue's target, 50 µs.
"""

import argparse
import sys
import time

import numpy as np

import consistency_il as cil

DIM, STEPS, S, A, C = 64, 8, 22, 4, 9  # as `bench core`: 9 context features per step


def unit(rng, n):
    z = rng.normal(size=(n, DIM)).astype(np.float32)
    return z / np.linalg.norm(z, axis=1, keepdims=True)


def fill(rng, n):
    memory = cil.CosineMemory(DIM)
    pool = [segment(rng) for _ in range(256)]
    for i, z in enumerate(unit(rng, n)):
        states, actions, contexts = pool[i % len(pool)]
        memory.insert(states, actions, z, contexts=contexts)
    return memory


def segment(rng):
    """Uniform states, actions and contexts in [-1, 1], as `bench core`."""
    return tuple(rng.uniform(-1, 1, size=(STEPS, d)).astype(np.float32) for d in (S, A, C))


def timed(fn, calls, warmup=20):
    for _ in range(warmup):
        fn()
    lat = np.empty(calls)
    for i in range(calls):
        t = time.perf_counter()
        fn()
        lat[i] = time.perf_counter() - t
    return float(np.median(lat) * 1e6), float(np.percentile(lat, 99) * 1e6)


def bench_binding(sizes, seed=0):
    rows = []
    rules = {
        "paper": cil.ConsistencyRule(tau_sim=0.2, tau_a=0.3, tau_frac=0.5, k=5, rho=0.25),
        "consensus": cil.ConsensusRule(radius=100.0),
    }
    for n in sizes:
        rng = np.random.default_rng(seed + n)
        memory = fill(rng, n)
        states, actions, contexts = segment(rng)
        queries = unit(rng, 64)
        calls = int(np.clip(2_000_000 // n, 500, 5000))
        for name, rule in rules.items():
            i = iter(range(10**9))
            med, p99 = timed(lambda: rule.decide(memory, states, actions, queries[next(i) % 64], contexts=contexts), calls)
            rows.append((f"binding {name}.decide", n, calls, med, p99))
    return rows


def bench_client(binary, n=1000, calls=500, seed=0):
    from consistency_il.client import FilterClient

    rng = np.random.default_rng(seed)
    states = rng.normal(size=(STEPS, S)).round(3).tolist()
    actions = rng.normal(size=(STEPS, A)).round(3).tolist()
    with FilterClient(binary, settings={"admission": "paper", "rule.tau_sim": 0.2}) as client:
        for z in unit(rng, n):
            client.insert(states, actions, embedding=z.round(4))
        queries = unit(rng, 64).round(4).tolist()
        i = iter(range(10**9))
        med, p99 = timed(lambda: client.decide(states, actions, embedding=queries[next(i) % 64]), calls)
    return [("client decide round trip", n, calls, med, p99)]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1000,10000", help="memory sizes, comma-separated")
    ap.add_argument("--cli", help="path of the consistency-il binary, to time the subprocess client")
    ap.add_argument("--check-us", type=float, help="fail when the paper rule's median at 10000 exceeds this")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = bench_binding(sizes)
    if args.cli:
        rows += bench_client(args.cli)
    print("| what | memory size | calls | median µs | p99 µs |")
    print("|---|---:|---:|---:|---:|")
    for what, n, calls, med, p99 in rows:
        print(f"| {what} | {n} | {calls} | {med:.1f} | {p99:.1f} |")
    if args.check_us is not None:
        med = next((r[3] for r in rows if r[0] == "binding paper.decide" and r[1] == 10000), None)
        if med is None:
            sys.exit("--check-us needs 10000 in --sizes")
        verdict = "within" if med <= args.check_us else "ABOVE"
        print(f"paper rule at 10000 segments through Python: median {med:.1f} µs, {verdict} the {args.check_us:g} µs bound")
        if med > args.check_us:
            sys.exit(1)


if __name__ == "__main__":
    main()
