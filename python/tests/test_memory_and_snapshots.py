"""Memory retrieval order, capacity, and snapshot round trips (memory and filter)."""

import numpy as np
import pytest

import consistency_il as cil


def seg(a=1.0, steps=2):
    return np.zeros((steps, 1)), np.full((steps, 1), a)


def test_top_k_is_ordered_by_similarity_then_id():
    m = cil.CosineMemory(2)
    ids = [m.insert(*seg(), z) for z in ([1.0, 0.0], [0.0, 3.0], [1.0, 1.0], [2.0, 0.0])]
    assert ids == [0, 1, 2, 3]
    hits = m.top_k([1.0, 0.0], 3)
    assert [h[0] for h in hits] == [0, 3, 2]  # 0 and 3 tie at similarity 1: lower id first
    assert hits[0][1] == pytest.approx(1.0) and hits[2][1] == pytest.approx(np.sqrt(0.5), rel=1e-6)
    assert m.top_k([1.0, 0.0], 10)[-1][0] == 1  # min(k, len) results
    assert len(m) == 4 and m.dim == 2 and m.capacity is None


def test_capacity_evicts_the_oldest():
    m = cil.CosineMemory(2, capacity=2)
    a = m.insert(*seg(), [1.0, 0.0])
    m.insert(*seg(), [0.0, 1.0])
    m.insert(*seg(), [1.0, 1.0])
    assert m.get(a) is None and len(m) == 2 and m.ids() == [1, 2]


def test_memory_snapshot_round_trip(tmp_path):
    m = cil.CosineMemory(3, capacity=3)
    rng = np.random.default_rng(0)
    for i in range(5):  # wraps around: ids 2, 3, 4 remain
        m.insert(rng.normal(size=(4, 2)), rng.normal(size=(4, 1)), rng.normal(size=3), rewards=rng.normal(size=4),
                 contexts=rng.normal(size=(4, 2)), episode=i, start=i, source="online")
    path = tmp_path / "memory.json"
    m.save(path)
    back = cil.CosineMemory.load(path)
    assert back == m and back.ids() == [2, 3, 4]
    assert back.to_json() == m.to_json()
    s, t = back.get(3), m.get(3)
    assert np.array_equal(s.states, t.states) and np.array_equal(s.contexts, t.contexts)
    assert (s.episode, s.start, s.source, s.has_contexts) == (3, 3, "online", True)
    q = rng.normal(size=3)
    assert back.top_k(q, 3) == m.top_k(q, 3)
    # The next insertion continues the ids.
    assert back.insert(*seg(), [1.0, 0.0, 0.0]) == 5


def test_snapshots_are_validated(tmp_path):
    m = cil.CosineMemory(2)
    m.insert(*seg(), [1.0, 0.0])
    text = m.to_json().replace('"next_id":1', '"next_id":0')
    with pytest.raises(cil.ConsistencyError, match="invalid memory snapshot"):
        cil.CosineMemory.from_json(text)
    with pytest.raises(cil.ConsistencyError, match="invalid memory snapshot"):
        cil.CosineMemory.from_json("{not json")
    with pytest.raises(OSError):
        cil.CosineMemory.load(tmp_path / "missing.json")


def demo(rng, steps=32):
    x = np.linspace(-1, 1, steps)
    states = np.stack([x, np.ones(steps)], axis=1)
    return states, (-0.5 * x)[:, None] + rng.normal(scale=0.01, size=(steps, 1))


def test_filter_save_load_gives_the_same_decisions(tmp_path):
    rng = np.random.default_rng(1)
    make = lambda: cil.ConsistencyFilter(cil.ContextEncoder(2, 1.0), cil.ConsensusRule(min_support=3, chunk_support=3, noise_kappa=0.0), segment_len=4)
    f = make()
    for _ in range(3):
        f.seed_demo(*demo(rng))
    path = tmp_path / "filter-memory.json"
    f.save(path)
    g = make()
    assert len(g) == 0
    g.load(path)
    assert len(g) == len(f) and g.memory == f.memory
    states, actions = demo(rng)
    states, actions = states[8:20], actions[8:20]  # the demos' grid of states
    actions[6] += 1.0  # one bad label
    expert = np.arange(12) >= 4
    a, b = f.filter_episode(states, actions, expert), g.filter_episode(states, actions, expert)
    assert a.to_dict() == b.to_dict()
    assert a.stats.corrected == 1 and a.indices[a.changed].tolist() == [6]
    # A snapshot of another dimension is refused.
    other = tmp_path / "other.json"
    cil.CosineMemory(5).save(other)
    with pytest.raises(cil.ConsistencyError, match="memory snapshot has dimension 5, expected 3"):
        g.load(other)


def test_a_filter_can_start_from_a_memory():
    enc = cil.MeanPoolEncoder(1, 1, action_weight=0.0, bias=1.0)
    m = cil.CosineMemory(enc.dim)
    m.insert(np.full((4, 1), 0.5), np.ones((4, 1)), enc.encode(np.full((4, 1), 0.5), np.ones((4, 1))))
    f = cil.ConsistencyFilter(enc, cil.ConsistencyRule(), segment_len=4, memory=m)
    assert len(f) == 1
    d = f.decide(np.full((4, 1), 0.5), np.ones((4, 1)))
    assert (d.kind, d.reason, d.evidence.reference) == ("keep", "consistent", 0)
    f.seed_segment(np.zeros((4, 1)), np.ones((4, 1)))
    assert len(f) == 2 and len(m) == 1  # the filter holds a copy


def test_a_changed_snapshot_is_refused_and_the_memory_kept(tmp_path):
    """Issue 32, defect 4: the checksum catches a changed label; a refused load changes nothing."""
    import json

    rng = np.random.default_rng(2)
    f = cil.ConsistencyFilter(cil.ContextEncoder(2, 1.0), cil.ConsensusRule(), segment_len=4)
    f.seed_demo(*demo(rng))
    path = tmp_path / "m.json"
    f.save(path)
    snapshot = json.loads(path.read_text())
    assert snapshot["version"] == 2 and len(snapshot["checksum"]) == 16
    before = f.memory
    snapshot["entries"][0]["segment"]["actions"][0] += 1.0  # e.g. a label 0.5 -> 1.5
    changed = tmp_path / "changed.json"
    changed.write_text(json.dumps(snapshot))
    with pytest.raises(cil.ConsistencyError, match="checksum mismatch"):
        f.load(changed)
    with pytest.raises(cil.ConsistencyError, match="checksum mismatch"):
        cil.CosineMemory.load(changed)
    assert f.memory == before
    snapshot["version"] = 1
    del snapshot["checksum"]
    changed.write_text(json.dumps(snapshot))
    with pytest.raises(cil.ConsistencyError, match="unsupported snapshot version 1"):
        f.load(changed)
    assert f.memory == before
