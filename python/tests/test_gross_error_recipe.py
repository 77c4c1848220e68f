"""The README's recipe for recorded labels with occasional gross errors (docs/consensus.md, "Sparse
gross errors"): contexts followed by their change over the step, a consensus with a fixed outlier
threshold. On a toy task with a deterministic proportional expert whose labels, not actions, are
sometimes far off, the filter changes only corrupted labels, catches most of them, and leaves
clean episodes alone."""

import numpy as np

import consistency_il as cil

STATE_DIM, ACTION_DIM, T = 3, 2, 20


def episode(rng, noise=0.0, p=0.0):
    """T + 1 states, T labels and which labels are corrupted; the clean action is executed."""
    s = np.zeros((T + 1, STATE_DIM), np.float32)
    a = np.zeros((T, ACTION_DIM), np.float32)
    bad = np.zeros(T, bool)
    s[0, :ACTION_DIM] = rng.uniform(-1, 1, ACTION_DIM)
    for t in range(T):
        clean = np.clip(-2 * s[t, :ACTION_DIM] + 0.5, -1, 1)
        a[t] = clean
        s[t + 1] = s[t]
        s[t + 1, :ACTION_DIM] += 0.1 * clean
        s[t + 1, 2] = t / T
        if rng.random() < p:
            a[t] = np.clip(clean + rng.normal(0, noise, ACTION_DIM), -1, 1)
            bad[t] = np.linalg.norm(a[t] - clean) > 0.1 * np.sqrt(ACTION_DIM)
    return s, a, bad


def seeded_filter(rng):
    """The README's recipe: transition contexts, the gross-errors-recorded preset, L 5."""
    demos = [episode(rng) for _ in range(30)]
    tc = cil.TransitionContexts.fit([s for s, _, _ in demos])
    f = cil.ConsistencyFilter(
        cil.ContextEncoder(tc.dim, np.sqrt(tc.dim)),
        cil.ConsensusRule.preset("gross-errors-recorded"),
        segment_len=5,
    )
    for s, a, _ in demos:
        f.seed_demo(s, a, contexts=tc.apply(s))
    return f, tc


def changed_steps(f, tc, states, actions):
    expert = np.ones(len(actions), bool)
    out = f.filter_episode(states, actions, expert, contexts=tc.apply(states))
    assert list(out.indices) == list(range(T))  # nothing dropped
    return {int(i) for i, x in zip(out.indices, out.actions) if not np.array_equal(x, actions[i])}


def test_gross_label_errors_are_corrected_and_clean_labels_kept():
    rng = np.random.default_rng(0)
    f, tc = seeded_filter(rng)
    caught = corrupted = false_alarms = 0
    for _ in range(10):
        states, actions, bad = episode(rng, noise=1.0, p=0.25)
        changed = changed_steps(f, tc, states, actions)
        corrupted += int(bad.sum())
        caught += len(changed & set(np.flatnonzero(bad).tolist()))
        false_alarms += len(changed - set(np.flatnonzero(bad).tolist()))
    assert corrupted > 20
    assert caught >= 0.4 * corrupted, (caught, corrupted)  # 25 of 45 here
    assert false_alarms <= 0.1 * (caught + false_alarms), (false_alarms, caught)


def test_clean_feedback_is_left_alone():
    rng = np.random.default_rng(1)
    f, tc = seeded_filter(rng)
    for _ in range(5):
        states, actions, _ = episode(rng)
        assert changed_steps(f, tc, states, actions) == set()
