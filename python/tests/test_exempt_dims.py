"""`exempt_dims` leaves an action dimension to the label: a gripper-like command whose switching step
varies from demo to demo is never tested or corrected, while gross errors in the other dimensions
are still caught."""

import numpy as np
import pytest

import consistency_il as cil

STATE_DIM, T = 3, 20


def episode(rng, noise=0.0, p=0.0):
    """T + 1 states, T labels (two position commands and a gripper command that switches from +1 to
    -1 at a step drawn per episode) and which labels were corrupted (positions only)."""
    s = np.zeros((T + 1, STATE_DIM), np.float32)
    a = np.zeros((T, 3), np.float32)
    bad = np.zeros(T, bool)
    s[0, :2] = rng.uniform(-1, 1, 2)
    switch = rng.integers(8, 13)
    for t in range(T):
        clean = np.clip(-2 * s[t, :2] + 0.5, -1, 1)
        a[t, :2] = clean
        a[t, 2] = 1.0 if t < switch else -1.0
        s[t + 1] = s[t]
        s[t + 1, :2] += 0.1 * clean
        s[t + 1, 2] = t / T
        if rng.random() < p:
            a[t, :2] = np.clip(clean + rng.normal(0, noise, 2), -1, 1)
            bad[t] = np.linalg.norm(a[t, :2] - clean) > 0.1 * np.sqrt(3)
    return s, a, bad


def run(exempt):
    rng = np.random.default_rng(0)
    demos = [episode(rng) for _ in range(30)]
    std = cil.Standardizer.fit(np.vstack([s for s, _, _ in demos]))
    kwargs = {"exempt_dims": exempt} if exempt is not None else {}
    f = cil.ConsistencyFilter(
        cil.ContextEncoder(STATE_DIM, np.sqrt(STATE_DIM)),
        cil.ConsensusRule(radius=1.5, noise_kappa=0.0, tau_a=0.75, **kwargs),
        segment_len=5,
    )
    for s, a, _ in demos:
        f.seed_demo(s[:-1], a, contexts=std.apply(s[:-1]))
    caught = false_alarms = corrupted = gripper_changed = 0
    for _ in range(10):
        s, a, bad = episode(rng, noise=1.0, p=0.25)
        out = f.filter_episode(s[:-1], a, np.ones(T, bool), contexts=std.apply(s[:-1]))
        corrupted += int(bad.sum())
        for i, x in zip(out.indices, out.actions):
            if not np.array_equal(x, a[i]):
                caught += int(bad[i])
                false_alarms += int(not bad[i])
            gripper_changed += int(x[2] != a[i, 2])
    return caught, false_alarms, corrupted, gripper_changed


def test_an_exempt_gripper_is_never_changed_and_position_errors_are_still_caught():
    caught, false_alarms, corrupted, gripper_changed = run([2])
    assert gripper_changed == 0
    assert corrupted > 20
    assert caught >= 0.4 * corrupted, (caught, corrupted)
    # Without the exemption the switching step's spread between demos decides the test there.
    caught0, false_alarms0, _, gripper_changed0 = run(None)
    assert gripper_changed0 > 0
    assert false_alarms < false_alarms0, (false_alarms, false_alarms0)


def test_bad_exempt_dims():
    with pytest.raises(cil.ConsistencyError, match="exempt_dims"):
        cil.ConsensusRule(exempt_dims=[64])
    with pytest.raises(TypeError, match="exempt_dims"):
        cil.ConsensusRule(exempt_dims="gripper")
    f = cil.ConsistencyFilter(
        cil.ContextEncoder(2, 1.0), cil.ConsensusRule(exempt_dims=[5], min_support=1), segment_len=4
    )
    f.seed_demo(np.ones((8, 2)), np.ones((8, 1)))
    size = len(f)
    with pytest.raises(cil.ConsistencyError, match="exempt_dims"):
        f.filter_episode(np.ones((8, 2)), np.ones((8, 1)), np.ones(8, bool))
    assert len(f) == size
