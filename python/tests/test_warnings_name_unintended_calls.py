"""Legal calls that are probably mistakes raise a ConsistencyWarning (and are listed in the
output's diagnostics); an oracle that is not callable and float expert flags are refused up front."""

import warnings

import numpy as np
import pytest

import consistency_il as cil

T = 12
STATES = np.linspace(0, 1, T)[:, None]


def make(requery="proposal", seed=True):
    f = cil.ConsistencyFilter(cil.ContextEncoder(1, 1.0), cil.ConsensusRule(), segment_len=4, requery=requery)
    if seed:
        f.seed_demo(STATES, np.full((T, 1), 0.5))
    return f


def run(f, expert=None, **kwargs):
    expert = np.arange(T) >= 4 if expert is None else expert
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = f.filter_episode(STATES, np.full((T, 1), 0.5), expert, **kwargs)
    return out, [str(w.message) for w in caught if issubclass(w.category, cil.ConsistencyWarning)]


def test_a_normal_call_warns_nothing():
    out, caught = run(make())
    assert caught == [] and out.diagnostics == []


def test_filtering_before_seeding_warns():
    out, caught = run(make(seed=False))
    assert len(caught) == 1 and "memory is empty" in caught[0]
    assert out.diagnostics == [{"kind": "empty_memory"}]


def test_an_oracle_the_policy_never_calls_warns():
    _, caught = run(make("proposal"), oracle=lambda s, p: None)
    assert len(caught) == 1 and 'policy "proposal" never calls it' in caught[0]


def test_expert_requery_without_an_oracle_warns():
    out, caught = run(make("expert"))
    assert len(caught) == 1 and "without an oracle" in caught[0]
    assert out.diagnostics == [{"kind": "no_oracle"}]
    _, caught = run(make("expert"), oracle=lambda s, p: None)
    assert caught == []


def test_short_takeovers_warn_once_per_episode():
    expert = np.zeros(T, bool)
    expert[[0, 1, 5, 6, 7, 8, 11]] = True  # 0..2 and 11..12 are shorter than 4
    out, caught = run(make(), expert=expert)
    assert len(caught) == 1
    assert "expert blocks shorter than segment_len 4 were admitted unfiltered" in caught[0]
    assert out.diagnostics == [
        {"kind": "short_takeover", "start": 0, "len": 2, "segment_len": 4},
        {"kind": "short_takeover", "start": 11, "len": 1, "segment_len": 4},
    ]
    assert out.stats.passed_through == 2


def test_a_non_callable_oracle_is_a_type_error_up_front():
    f = make("expert")
    with pytest.raises(TypeError, match="oracle must be callable.*got int"):
        f.filter_episode(STATES, np.full((T, 1), 0.5), np.ones(T, bool), oracle=42)
    with pytest.raises(TypeError, match="oracle must be callable"):
        f.admit(STATES[:4], np.full((4, 1), 0.5), oracle="expert")
    assert f.stats.kept == 0  # nothing was decided


def test_float_expert_flags_are_refused():
    f = make()
    with pytest.raises(TypeError, match="expert must be booleans.*float64"):
        f.filter_episode(STATES, np.full((T, 1), 0.5), np.linspace(0, 1, T))
    with pytest.raises(cil.ConsistencyError, match="integer flags must be 0 or 1"):
        f.filter_episode(STATES, np.full((T, 1), 0.5), np.arange(T))
    out, _ = run(f, expert=(np.arange(T) >= 4).astype(int))  # 0/1 integers are flags
    assert len(out) == 8


def test_a_nan_from_the_oracle_is_named_as_such():
    f = cil.ConsistencyFilter(
        cil.ContextEncoder(1, 1.0), cil.ConsensusRule(noise_kappa=0.0, tau_a=0.1, chunk_support=1), segment_len=4, requery="expert"
    )
    f.seed_demo(STATES, np.full((T, 1), 0.5))
    actions = np.full((T, 1), 0.5)
    actions[4:] = np.array([[0.0], [1.0]] * 4)  # every label far from the consensus: requery
    with pytest.raises(cil.ConsistencyError, match=r"oracle returned a non-finite value \(NaN\) at step 1"):
        f.filter_episode(STATES, actions, np.arange(T) >= 4, oracle=lambda s, p: [[0.5], [np.nan], [0.5], [0.5]])
