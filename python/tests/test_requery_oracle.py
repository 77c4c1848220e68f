"""A Python callable as the requery oracle: what it receives, answers, declines and raises."""

import numpy as np
import pytest

import consistency_il as cil


def make_filter(requery="expert"):
    f = cil.ConsistencyFilter(cil.ContextEncoder(2, 1.4), cil.ConsensusRule.preset("noise-scaled"), segment_len=4, requery=requery)
    states = np.stack([np.arange(12) * 0.1, np.ones(12)], axis=1)
    f.seed_demo(states, np.full((12, 1), 0.5))
    return f, states


def jittery():
    actions = np.full((12, 1), 0.5)
    actions[4:, 0] = [0.0, 1.0] * 4  # every step off the 0.5 consensus, same mean: a requery
    return actions, np.arange(12) >= 4


def test_the_oracle_labels_requeried_blocks():
    f, states = make_filter()
    actions, expert = jittery()
    calls = []

    def oracle(segment, proposal):
        calls.append((segment.start, len(segment), segment.source, segment.episode))
        assert segment.states.shape == (len(segment), 2) and proposal.shape == (len(segment), 1)
        assert np.array_equal(segment.actions, actions[segment.start:segment.start + len(segment)].astype(np.float32))
        return np.full((len(segment), 1), 0.25)

    out = f.filter_episode(states, actions, expert, oracle=oracle, episode=7)
    assert calls == [(4, 4, "online", 7), (8, 4, "online", 7)]
    assert out.indices.tolist() == list(range(4, 12))
    assert np.all(out.actions == np.float32(0.25)) and out.changed.all()
    assert [b.outcome for b in out.blocks] == ["requery_answered"] * 2
    assert out.stats.requery_expert_steps == 8 and f.stats.requeried == 2
    assert f.memory.get(out.blocks[0].stored_as).admission == "relabelled"


def test_declining_drops_the_block_and_no_oracle_means_declining():
    f, states = make_filter()
    actions, expert = jittery()
    out = f.filter_episode(states, actions, expert, oracle=lambda s, p: None)
    assert len(out) == 0 and out.stats.requery_dropped == 2
    out = f.filter_episode(states, actions, expert)
    assert [b.outcome for b in out.blocks] == ["requery_dropped"] * 2


def test_other_policies_never_call_the_oracle():
    for requery, outcome in (("proposal", "requery_substituted"), ("drop", "requery_dropped")):
        f, states = make_filter(requery)
        actions, expert = jittery()
        out = f.filter_episode(states, actions, expert, oracle=lambda s, p: pytest.fail("called"))
        assert [b.outcome for b in out.blocks] == [outcome] * 2


def test_an_oracle_exception_propagates_and_the_failing_block_is_not_stored():
    f, states = make_filter()
    actions, expert = jittery()
    before = len(f)
    answered = []

    def oracle(segment, proposal):
        if answered:
            raise KeyError("expert unavailable")
        answered.append(segment.start)
        return proposal

    with pytest.raises(KeyError, match="expert unavailable"):
        f.filter_episode(states, actions, expert, oracle=oracle)
    # The first block was admitted before the failure (as for any core error); the second was not.
    assert len(f) == before + 1 and f.stats.requeried == 1


def test_a_malformed_answer_is_a_consistency_error():
    f, states = make_filter()
    actions, expert = jittery()
    with pytest.raises(cil.ConsistencyError, match="requery oracle returned 3 action values, expected 4"):
        f.filter_episode(states, actions, expert, oracle=lambda s, p: [1.0, 2.0, 3.0])
    with pytest.raises(cil.ConsistencyError, match="not finite|non-finite"):
        f.admit(states[4:8], actions[4:8], oracle=lambda s, p: np.full((4, 1), np.nan))
    with pytest.raises(cil.ConsistencyError, match="not an array of numbers"):
        f.admit(states[4:8], actions[4:8], oracle=lambda s, p: "labels")


def test_admit_uses_the_same_oracle():
    f, states = make_filter()
    actions, _ = jittery()
    a = f.admit(states[4:8], actions[4:8], oracle=lambda s, p: p)
    assert (a.decision.kind, a.outcome) == ("requery", "requery_answered")
    assert np.array_equal(a.actions, a.decision.proposal) and a.stored_as == len(f) - 1
    assert "Admitted(outcome='requery_answered'" in repr(a)
