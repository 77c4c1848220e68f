"""State that travels: a filter's snapshot carries its rule, encoder and segment length and is
checked on load; filters, rules, encoders, memories and standardizers pickle and deepcopy; repr
shows the rule and its mode."""

import copy
import json
import pickle

import numpy as np
import pytest

import consistency_il as cil
from conftest import HERE

T = 16
STATES = np.linspace(0, 1, T)[:, None]


def make(rule=None, segment_len=4, length_scale=1.0):
    f = cil.ConsistencyFilter(cil.ContextEncoder(1, length_scale), rule or cil.ConsensusRule(), segment_len=segment_len)
    f.seed_demo(STATES, np.full((T, 1), 0.5))
    return f


def test_a_snapshot_loads_into_a_filter_with_the_same_settings(tmp_path):
    f = make()
    f.save(tmp_path / "m.json")
    saved = json.loads((tmp_path / "m.json").read_text())
    assert saved["settings"]["segment_len"] == 4
    assert saved["settings"]["encoder"] == "context context_dim=1 length_scale=1"
    assert saved["settings"]["rule"].startswith("consensus mode=noise-aware")
    g = cil.ConsistencyFilter(cil.ContextEncoder(1, 1.0), cil.ConsensusRule(), segment_len=4)
    g.load(tmp_path / "m.json")
    assert g.memory == f.memory


@pytest.mark.parametrize(
    "other, what, saved, now",
    [
        (dict(segment_len=8), "segment length", "4", "8"),
        (dict(length_scale=2.0), "encoder", "length_scale=1", "length_scale=2"),
        (dict(rule=cil.ConsensusRule.preset("gross-errors-recorded")), "rule", "mode=noise-aware", "mode=fixed"),
        (dict(rule=cil.ConsistencyRule()), "rule", "consensus", "paper"),
    ],
)
def test_a_snapshot_of_other_settings_is_refused_naming_both(tmp_path, other, what, saved, now):
    make().save(tmp_path / "m.json")
    g = make(**other)
    before = g.memory
    with pytest.raises(cil.ConsistencyError, match=f"snapshot {what} mismatch") as e:
        g.load(tmp_path / "m.json")
    assert saved in str(e.value) and now in str(e.value)
    assert g.memory == before  # unchanged


def test_a_memory_only_and_an_old_snapshot_load_unchecked(tmp_path):
    f = make()
    f.memory.save(tmp_path / "memory.json")  # CosineMemory.save: no settings
    g = make(segment_len=8)
    g.load(tmp_path / "memory.json")
    assert g.memory == f.memory
    # A v2 snapshot from before the settings existed (the checked-in fixture's) still loads.
    with open(HERE / "fixtures" / "decisions.json") as fh:
        old = json.load(fh)["expected"]["filters"][0]["memory"]
    assert old["version"] == 2 and "settings" not in old
    (tmp_path / "old.json").write_text(json.dumps(old))
    h = cil.ConsistencyFilter(cil.ContextEncoder(old["dim"] - 1, 1.0), cil.AdmitAll(), segment_len=3)
    h.load(tmp_path / "old.json")
    assert len(h) == len(old["entries"])


def run(f):
    actions = np.full((T, 1), 0.5)
    actions[6] = -0.9
    return f.filter_episode(STATES, actions, np.arange(T) >= 4, episode=5).to_dict()


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda x: pickle.loads(pickle.dumps(x))])
def test_filters_pickle_and_deepcopy(clone):
    f = make(rule=cil.ConsensusRule(noise_kappa=0.0, tau_a=0.5), segment_len=4)
    run(f)
    g = clone(f)
    assert g is not f and repr(g) == repr(f)
    assert g.memory == f.memory and g.stats.to_dict() == f.stats.to_dict()
    assert (g.segment_len, g.requery) == (f.segment_len, f.requery)
    assert run(g) == run(f)  # the copy decides as the original
    assert g.memory == f.memory


@pytest.mark.parametrize(
    "obj",
    [
        cil.ConsensusRule(),
        cil.ConsensusRule.preset("gross-errors-recorded"),
        cil.ConsensusRule(exempt_dims=[1], ridge=0.1),
        cil.ConsistencyRule(tau_a=0.4),
        cil.SimilarityGate(0.8),
        cil.AdmitAll(),
    ],
)
def test_rules_pickle_and_deepcopy(obj):
    for other in (copy.deepcopy(obj), pickle.loads(pickle.dumps(obj))):
        assert type(other) is type(obj) and other.config == obj.config and repr(other) == repr(obj)


def test_encoders_memories_and_standardizers_pickle():
    for enc in (cil.ContextEncoder(3, 1.7), cil.MeanPoolEncoder(2, 1, action_weight=0.0, bias=1.0)):
        other = pickle.loads(pickle.dumps(enc))
        assert type(other) is type(enc) and repr(other) == repr(enc)
        x = np.random.default_rng(0).normal(size=(4, 3 if isinstance(enc, cil.ContextEncoder) else 2))
        args = (x, np.zeros((4, 1))) if isinstance(enc, cil.MeanPoolEncoder) else (x, np.zeros((4, 1)))
        assert np.array_equal(other.encode(*args), enc.encode(*args))
    m = make().memory
    assert pickle.loads(pickle.dumps(m)) == m
    s = cil.Standardizer.fit(np.random.default_rng(1).normal(size=(10, 2)))
    t = copy.deepcopy(s)
    assert np.array_equal(t.mean, s.mean) and np.array_equal(t.scale, s.scale)


def test_repr_shows_the_rule_and_its_mode():
    assert repr(cil.ConsensusRule()).startswith("ConsensusRule(mode='noise-aware', k_segments=32")
    assert "noise_gate=120" in repr(cil.ConsensusRule())
    fixed = repr(cil.ConsensusRule(noise_kappa=0.0, tau_a=0.75))
    assert fixed.startswith("ConsensusRule(mode='fixed'") and "tau_a=0.75" in fixed and "noise_gate" not in fixed
    assert repr(cil.SimilarityGate(0.5)) == "SimilarityGate(tau_sim=0.5)"
    assert repr(cil.AdmitAll()) == "AdmitAll()"
    r = repr(make())
    assert r.startswith("ConsistencyFilter(rule=ConsensusRule(mode='noise-aware'")
    assert "encoder=ContextEncoder(context_dim=1, length_scale=1" in r and "segment_len=4" in r
