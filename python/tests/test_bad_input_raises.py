"""Bad input raises ConsistencyError (a ValueError) with the core's message; nothing panics and a
rejected call changes nothing."""

import numpy as np
import pytest

import consistency_il as cil


@pytest.fixture
def f():
    f = cil.ConsistencyFilter(cil.ContextEncoder(2, 1.0), cil.ConsistencyRule(), segment_len=4)
    f.seed_demo(np.ones((8, 2)), np.ones((8, 1)))
    return f


def test_the_exception_is_a_value_error():
    assert issubclass(cil.ConsistencyError, ValueError)


@pytest.mark.parametrize(
    "states, actions, expert, message",
    [
        (np.ones((7, 2)), np.ones((5, 1)), np.ones(5, bool), r"states has 7 rows, expected 5 \(one per step"),
        (np.ones(6), np.ones((6, 1)), np.ones(6, bool), "states must be a 2-D array"),
        (np.ones((6, 2)), np.ones((6, 1)), np.ones(5, bool), "expert flags: expected 6 values, got 5"),
        (np.ones((6, 2)), np.full((6, 1), np.nan), np.ones(6, bool), "actions value at index 0 is not finite"),
        (np.ones((0, 2)), np.ones((0, 1)), np.ones(0, bool), "episode has no steps"),
        (np.ones((6, 0)), np.ones((6, 1)), np.ones(6, bool), "state_dim must be at least 1"),
        (np.ones((6, 3)), np.ones((6, 1)), np.ones(6, bool), "segment context has dimension 3, expected 2"),
        ([["a", "b"]], [[1.0]], [True], "states is not an array of numbers"),
        (np.ones((6, 2)), np.ones((6, 1)), np.ones((6, 1), bool), "expert must be a 1-D array"),
    ],
)
def test_bad_episodes(f, states, actions, expert, message):
    size, stats = len(f), f.stats.to_dict()
    with pytest.raises(cil.ConsistencyError, match=message):
        f.filter_episode(states, actions, expert)
    assert len(f) == size and f.stats.to_dict() == stats


def test_bad_settings():
    with pytest.raises(cil.ConsistencyError, match=r"invalid config: tau_sim = 2 \(a value in \[-1, 1\]\)"):
        cil.ConsistencyRule(tau_sim=2.0)
    with pytest.raises(cil.ConsistencyError, match="min_support"):
        cil.ConsensusRule(min_support=40)
    with pytest.raises(cil.ConsistencyError, match="tau_a"):
        cil.ConsensusRule(tau_a=float("nan"))
    with pytest.raises(TypeError, match="no setting"):
        cil.ConsensusRule(radiu=1.0)
    with pytest.raises(TypeError):
        cil.ConsistencyRule(k="five")
    with pytest.raises(cil.ConsistencyError, match="requery must be"):
        cil.ConsistencyFilter(cil.ContextEncoder(2, 1.0), cil.AdmitAll(), requery="ask")
    with pytest.raises(cil.ConsistencyError, match="segment_len"):
        cil.ConsistencyFilter(cil.ContextEncoder(2, 1.0), cil.AdmitAll(), segment_len=0)
    with pytest.raises(cil.ConsistencyError, match="length_scale"):
        cil.ContextEncoder(2, 0.0)
    with pytest.raises(cil.ConsistencyError, match="capacity must be at least 1"):
        cil.CosineMemory(2, capacity=0)
    with pytest.raises(cil.ConsistencyError, match="encoder output has dimension 3, expected 4"):
        cil.ConsistencyFilter(cil.ContextEncoder(2, 1.0), cil.AdmitAll(), memory=cil.CosineMemory(4))
    with pytest.raises(cil.ConsistencyError, match="scale"):
        cil.Standardizer([0.0, 1.0], [1.0, 0.0])


def test_bad_memory_calls():
    m = cil.CosineMemory(2)
    with pytest.raises(cil.ConsistencyError, match="embedding has zero norm"):
        m.insert(np.ones((2, 1)), np.ones((2, 1)), [0.0, 0.0])
    with pytest.raises(cil.ConsistencyError, match="embedding has dimension 3, expected 2"):
        m.insert(np.ones((2, 1)), np.ones((2, 1)), [1.0, 0.0, 0.0])
    with pytest.raises(cil.ConsistencyError, match="query embedding value at index 1 is not finite"):
        m.top_k([1.0, np.inf], 1)
    with pytest.raises(cil.ConsistencyError, match="source must be"):
        m.insert(np.ones((2, 1)), np.ones((2, 1)), [1.0, 0.0], source="demo")
    assert len(m) == 0
    m.insert(np.ones((2, 1)), np.ones((2, 1)), [1.0, 0.0])
    with pytest.raises(cil.ConsistencyError, match="action dimension 2 does not match the memory's 1"):
        cil.ConsistencyRule(tau_sim=0.0).decide(m, np.ones((2, 1)), np.ones((2, 2)), [1.0, 0.0])


def test_standardizer_and_segments_helper():
    s = cil.Standardizer.fit([[0.0, 10.0], [2.0, 30.0]])
    assert np.array_equal(s.apply([[1.0, 20.0], [2.0, 30.0]]), np.array([[0, 0], [1, 1]], np.float32))
    with pytest.raises(cil.ConsistencyError, match="context row has dimension 3, expected 2"):
        s.apply(np.ones((1, 3)))
    flags = [False, True, True, True, True, True, True, True, False, True]
    assert cil.expert_segments(flags, 3) == [(1, 3), (4, 4), (9, 1)]
