"""A DAgger-style loop with a noisy expert, with and without the consistency filter.

The environment (written here, numpy only): a 1-D cart with position x and velocity v that must be
brought to rest at x = 0. Action a in [-1, 1] is the acceleration. The scripted expert plays
a* = clip(-1.2 x - 1.6 v, -1, 1), but its *labels* are noisy: Gaussian jitter, plus, on a fraction
of the steps, a slip (a label of the wrong sign). The learner is a least-squares linear policy on
(x, v, 1).

Each round the learner drives; whenever the cart is far from the goal (|x| > 0.6) the expert takes
over and its (noisy) actions are both executed and recorded as labels, as in HG-DAgger or
ThriftyDAgger. After the episode the labels go into the training buffer either raw, or through
`ConsistencyFilter.filter_episode` (consensus rule over standardised states), which keeps,
corrects, re-queries (here: substitutes the consensus) or discards each takeover segment.

Prints, per seed and on average, the label error of the online labels in each buffer (mean
|label - a*|), how many slips reach the buffer with the wrong sign (where |a*| > 0.1), and the
learner's final distance to the goal.

    python python/examples/dagger_toy.py            # five seeds, about two seconds
"""

import numpy as np

import consistency_il as cil

DT, STEPS, ROUNDS = 0.1, 60, 30
TAKEOVER = 0.6  # the expert takes over while |x| > TAKEOVER
NOISE, SLIP = 0.05, 0.12  # label jitter (std) and slip probability of the expert


def expert(states):
    x, v = states[:, 0], states[:, 1]
    return np.clip(-1.2 * x - 1.6 * v, -1.0, 1.0)[:, None]


def noisy(labels, rng, slip=SLIP):
    out = labels + rng.normal(scale=NOISE, size=labels.shape)
    slips = rng.random(len(labels)) < slip
    out[slips] = -np.sign(labels[slips]) * rng.uniform(0.5, 1.0, size=(slips.sum(), 1))
    return np.clip(out, -1.0, 1.0), slips


def step(s, a):
    x, v = s
    v = v + DT * float(a)
    return np.array([x + DT * v, v])


class Linear:
    """Least-squares policy on (x, v, 1)."""

    def __init__(self):
        self.w = np.zeros((3, 1))

    def fit(self, states, actions):
        feats = np.hstack([states, np.ones((len(states), 1))])
        self.w = np.linalg.lstsq(feats, actions, rcond=None)[0]

    def __call__(self, s):
        return float(np.clip(np.append(s, 1.0) @ self.w, -1.0, 1.0)[0])


def rollout(policy, rng, labels=True):
    """One episode; returns states, executed actions, expert flags, slip flags."""
    s = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5)])
    states, actions, flags, slips = [], [], [], []
    for _ in range(STEPS):
        takeover = labels and abs(s[0]) > TAKEOVER
        if takeover:
            a, slipped = noisy(expert(s[None]), rng)
            a, slipped = a[0, 0], bool(slipped[0])
        else:
            a, slipped = policy(s), False
        states.append(s)
        actions.append([a])
        flags.append(takeover)
        slips.append(slipped)
        s = step(s, a)
    return np.array(states), np.array(actions), np.array(flags), np.array(slips)


def bootstrap(rng, episodes=8):
    """Demonstrations by the expert alone (jitter, no slips)."""
    demos = []
    for _ in range(episodes):
        s = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5)])
        states = []
        for _ in range(STEPS):
            states.append(s)
            s = step(s, expert(s[None])[0, 0])
        states = np.array(states)
        demos.append((states, noisy(expert(states), rng, slip=0.0)[0]))
    return demos


def run(use_filter, seed=0):
    rng = np.random.default_rng(seed)
    demos = bootstrap(rng)
    buf_s = [d[0] for d in demos]
    buf_a = [d[1] for d in demos]
    policy = Linear()
    policy.fit(np.vstack(buf_s), np.vstack(buf_a))
    std = cil.Standardizer.fit(np.vstack(buf_s))
    filt = cil.ConsistencyFilter(
        cil.ContextEncoder(2, np.sqrt(2.0)), cil.ConsensusRule(), segment_len=8, requery="proposal"
    )
    for i, (s, a) in enumerate(demos):
        filt.seed_demo(s, a, contexts=std.apply(s), episode=i)
    online_s, online_a, online_slip = [], [], []
    for r in range(ROUNDS):
        states, actions, flags, slips = rollout(policy, rng)
        if use_filter:
            out = filt.filter_episode(states, actions, flags, contexts=std.apply(states), episode=100 + r)
            idx, labels = out.indices, out.actions
        else:
            idx = np.flatnonzero(flags)
            labels = actions[idx]
        online_s.append(states[idx])
        online_a.append(labels)
        online_slip.append(slips[idx])
        policy.fit(np.vstack(buf_s + online_s), np.vstack(buf_a + online_a))
    s, a = np.vstack(online_s), np.vstack(online_a)
    error = float(np.mean(np.abs(a - expert(s)))) if len(s) else 0.0
    # A slip "reaches the buffer" if its step was admitted with a label still of the wrong sign.
    slip_rows = np.concatenate(online_slip)
    wrong_sign = (np.sign(a[:, 0]) != np.sign(expert(s)[:, 0])) & (np.abs(expert(s)[:, 0]) > 0.1)
    eval_rng = np.random.default_rng(1000 + seed)
    final = np.mean([abs(rollout(policy, eval_rng, labels=False)[0][-1, 0]) for _ in range(20)])
    return {
        "labels": len(s),
        "label_error": error,
        "slips_kept": int(np.sum(slip_rows & wrong_sign)),
        "slips": int(np.sum(slip_rows)),
        "final_distance": float(final),
        "stats": filt.stats if use_filter else None,
    }


def main(seeds=5):
    print(f"{'seed':>4} {'buffer':<9} {'online labels':>13} {'label error':>12} {'slips in buffer':>16} {'final |x|':>10}")
    totals = {"raw": [], "filtered": []}
    for seed in range(seeds):
        for name, use in (("raw", False), ("filtered", True)):
            r = run(use, seed)
            totals[name].append(r)
            print(
                f"{seed:>4} {name:<9} {r['labels']:>13} {r['label_error']:>12.4f} "
                f"{r['slips_kept']:>7} of {r['slips']:<6} {r['final_distance']:>10.4f}"
            )
        print(f"{'':>4} filter: {r['stats']}")
    for name, rs in totals.items():
        kept, slips = sum(r["slips_kept"] for r in rs), sum(r["slips"] for r in rs)
        print(
            f"mean {name:<9} label error {np.mean([r['label_error'] for r in rs]):.4f}, "
            f"slips in buffer {kept} of {slips}, final |x| {np.mean([r['final_distance'] for r in rs]):.4f}"
        )


if __name__ == "__main__":
    main()
