"""The transition-context helper (issue 31, item 3): `TransitionContexts` turns a rollout's T + 1
observations into T rows of the standardised observation followed by `gain` times its standardised
change, as the harness's `transition_context_gain` and the README's hand-written recipe do."""

import pickle

import numpy as np
import pytest

import consistency_il as cil


def rollouts(rng, n=6, t=15, c=3):
    """n episodes of t + 1 observations of a drifting c-dimensional state."""
    return [np.cumsum(rng.normal(0.1, 0.5, (t + 1, c)), axis=0) for _ in range(n)]


def by_hand(states, std, std_d, gain=2.0):
    """The recipe as python/README.md wrote it before the helper."""
    c = std.apply(states)
    return np.hstack([c[:-1], gain * std_d.apply(c[1:] - c[:-1])])


def test_the_helper_is_the_hand_written_recipe():
    rng = np.random.default_rng(1000)
    demos = rollouts(rng)
    std = cil.Standardizer.fit(np.vstack(demos))
    std_d = cil.Standardizer.fit(np.vstack([np.diff(std.apply(s), axis=0) for s in demos]))
    tc = cil.TransitionContexts.fit(demos, gain=2.0)
    assert tc.dim == 6 and repr(tc) == "TransitionContexts(dim=6, gain=2)"
    for states in rollouts(rng, n=3):
        got = tc.apply(states)
        assert got.shape == (len(states) - 1, 6) and got.dtype == np.float32
        np.testing.assert_allclose(got, by_hand(states, std, std_d), rtol=1e-5, atol=1e-5)
    # gain scales the change half only
    half = cil.TransitionContexts.fit(demos, gain=1.0).apply(demos[0])
    np.testing.assert_allclose(half[:, :3], tc.apply(demos[0])[:, :3])
    np.testing.assert_allclose(2 * half[:, 3:], tc.apply(demos[0])[:, 3:], rtol=1e-6)


def test_gymnasium_rollouts_go_straight_into_the_filter():
    """T + 1 observations, (T,) actions of a 1-D action space, the helper's T contexts."""
    rng = np.random.default_rng(1001)
    demos = rollouts(rng, n=8, t=20)
    tc = cil.TransitionContexts.fit(demos)
    f = cil.ConsistencyFilter(cil.ContextEncoder(tc.dim, np.sqrt(tc.dim)), cil.ConsensusRule(), segment_len=5)
    for i, s in enumerate(demos):
        f.seed_demo(s, np.full(20, 0.3), contexts=tc.apply(s), episode=i)
    obs = rollouts(rng, n=1, t=20)[0]
    out = f.filter_episode(obs, np.full(20, 0.3), np.ones(20, bool), contexts=tc.apply(obs), episode=99)
    assert list(out.indices) == list(range(20)) and not out.changed.any()


def test_bad_observations_are_named():
    rng = np.random.default_rng(1002)
    tc = cil.TransitionContexts.fit(rollouts(rng))
    with pytest.raises(cil.ConsistencyError, match=r"observations has 1 row\(s\): a transition needs T \+ 1 >= 2"):
        tc.apply(np.zeros((1, 3)))
    with pytest.raises(cil.ConsistencyError, match="observations have 2 columns, expected 3"):
        tc.apply(np.zeros((5, 2)))
    with pytest.raises(cil.ConsistencyError, match=r"observations must be a 2-D array"):
        tc.apply(np.zeros(5))
    with pytest.raises(cil.ConsistencyError, match="non-finite"):
        tc.apply(np.full((5, 3), np.nan))
    with pytest.raises(cil.ConsistencyError, match=r"observations\[1\] has 1 row"):
        cil.TransitionContexts.fit([np.zeros((4, 3)), np.zeros((1, 3))])
    with pytest.raises(cil.ConsistencyError, match="no episodes"):
        cil.TransitionContexts.fit([])
    with pytest.raises(cil.ConsistencyError, match="different dimensions"):
        cil.TransitionContexts.fit([np.zeros((4, 3)), np.zeros((4, 2))])
    with pytest.raises(cil.ConsistencyError, match="gain must be a finite value >= 0, got -1"):
        cil.TransitionContexts.fit(rollouts(rng), gain=-1)


def test_it_pickles():
    rng = np.random.default_rng(1003)
    tc = cil.TransitionContexts.fit(rollouts(rng), gain=1.5)
    back = pickle.loads(pickle.dumps(tc))
    obs = rollouts(rng, n=1)[0]
    assert np.array_equal(back.apply(obs), tc.apply(obs)) and back.gain == 1.5
