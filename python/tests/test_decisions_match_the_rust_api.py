"""The binding decides exactly as the Rust API: every output in fixtures/decisions.json was
computed by the core (tests/tests/python_binding_decisions_match_core.rs checks that it still is),
and here the same inputs go through `consistency_il`."""

import json

import numpy as np
import pytest

import consistency_il as cil
from conftest import consensus_active, f32, make_encoder, make_rule


def canon(x):
    """A JSON-like value with every float rounded to float32: the fixture's numbers and the
    binding's may be written in different (equally exact) decimal forms of the same float32."""
    if isinstance(x, dict):
        return {k: canon(v) for k, v in x.items()}
    if isinstance(x, list):
        return [canon(v) for v in x]
    if isinstance(x, float):
        return float(np.float32(x))
    return x


def same_f32(a, b):
    return np.array_equal(f32(a), f32(b))


def check_decision(d, exp, action_dim):
    """Attribute-level comparison of a binding Decision with the core's serde form."""
    assert isinstance(d, cil.Decision)
    assert d.kind == exp["decision"]
    assert d.reason == exp.get("reason")
    if d.kind == "correct":
        assert d.steps == exp["steps"]
        assert same_f32(d.replacement, f32(exp["replacement"]).reshape(-1, action_dim))
    else:
        assert d.steps is None and d.replacement is None
    if d.kind == "requery":
        assert d.outliers == exp["outliers"]
        assert same_f32(d.proposal, f32(exp["proposal"]).reshape(-1, action_dim))
    else:
        assert d.outliers is None and d.proposal is None
    ev, e = d.evidence, exp["evidence"]
    if e["max_similarity"] is None:
        assert ev.max_similarity is None
    else:
        assert np.float32(ev.max_similarity) == np.float32(e["max_similarity"])
    assert np.float32(ev.conflict_fraction) == np.float32(e["conflict_fraction"])
    assert ev.reference == e["reference"]
    assert same_f32(ev.step_gaps, e["step_gaps"])
    assert np.array_equal(ev.step_support, np.asarray(e.get("step_support", []), dtype=np.uint32))
    assert same_f32(ev.step_thresholds, e.get("step_thresholds", []))
    assert same_f32(ev.step_expected, e.get("step_expected", []))
    assert same_f32(ev.step_weights, e.get("step_weights", []))
    assert same_f32(ev.consensus, f32(e.get("consensus", [])).reshape(-1, action_dim))
    assert len(ev.neighbours) == len(e["neighbours"])
    for n, ne in zip(ev.neighbours, e["neighbours"]):
        assert n.id == ne["id"] and n.conflicting == ne["conflicting"]
        assert np.float32(n.similarity) == np.float32(ne["similarity"])
        assert np.float32(n.action_gap) == np.float32(ne["action_gap"])
        assert np.float32(n.reward_gap) == np.float32(ne["reward_gap"])
    # The serde form itself is the core's, field for field.
    assert canon(d.to_dict()) == canon(exp)


def reversed_proposal(segment, proposal):
    """The fixture's oracle: the rule's proposal reversed in time."""
    assert isinstance(segment, cil.Segment) and proposal.shape == segment.actions.shape
    return proposal[::-1]


def test_episode_filter_outputs_match(fixture):
    inputs, expected = fixture["inputs"], fixture["expected"]
    assert len(inputs["filters"]) == len(expected["filters"]) > 0
    blocks_checked = 0
    for spec, exp in zip(inputs["filters"], expected["filters"]):
        f = cil.ConsistencyFilter(
            make_encoder(spec["encoder"]),
            make_rule(spec["rule"]),
            segment_len=spec["segment_len"],
            requery=spec["requery"],
            capacity=spec.get("capacity"),
        )
        seeded = [f.seed_demo(d["states"], d["actions"], episode=i) for i, d in enumerate(inputs["demos"])]
        assert seeded == exp["seeded"], spec["name"]
        for i, (ep, out_exp) in enumerate(zip(inputs["episodes"], exp["outputs"])):
            out = f.filter_episode(
                np.asarray(ep["states"]),  # float64 on purpose: the binding casts
                ep["actions"],
                ep["expert"],
                rewards=ep["rewards"],
                # As the Rust side: the oracle only where the policy asks it (elsewhere it would be
                # unused, which the output's diagnostics name).
                oracle=reversed_proposal if spec["requery"] == "expert" else None,
                episode=100 + i,
            )
            admitted = out_exp["admitted"]
            assert out.indices.tolist() == [s["index"] for s in admitted]
            assert same_f32(out.actions, f32([s["action"] for s in admitted]).reshape(-1, 1))
            assert out.changed.tolist() == [s["changed"] for s in admitted]
            assert len(out.blocks) == len(out_exp["blocks"])
            for b, be in zip(out.blocks, out_exp["blocks"]):
                assert (b.start, b.len, b.outcome, b.stored_as) == (be["start"], be["len"], be["outcome"], be["stored_as"])
                if be["decision"] is None:
                    assert b.decision is None
                else:
                    check_decision(b.decision, be["decision"], 1)
                    blocks_checked += 1
            assert out.stats.to_dict() == out_exp["stats"]
            assert canon(out.to_dict()) == canon(out_exp), spec["name"]
        assert f.stats.to_dict() == exp["stats"]
        assert canon(json.loads(f.memory.to_json())) == canon(exp["memory"]), spec["name"]
    assert blocks_checked > 20


def test_single_decisions_match(fixture):
    d, expected = fixture["inputs"]["decisions"], fixture["expected"]["decisions"]
    memory = cil.CosineMemory(d["memory"]["dim"])
    for e in d["memory"]["entries"]:
        memory.insert(e["states"], e["actions"], e["embedding"], rewards=e["rewards"])
    kinds = set()
    for spec, per in zip(d["rules"], expected):
        rule = make_rule(spec)
        assert isinstance(rule, cil.AdmissionRule)
        for c, exp in zip(d["candidates"], per):
            got = rule.decide(memory, c["states"], c["actions"], c["embedding"], rewards=c["rewards"])
            check_decision(got, exp, 1)
            kinds.add(got.kind)
    assert len(kinds) >= 3


def test_rule_settings_are_the_cores(fixture):
    """Keyword names and defaults come from the core's configs: a rule built with the fixture's
    full config reports exactly that config back."""
    for spec in fixture["inputs"]["filters"]:
        rule = make_rule(spec["rule"])
        if spec["rule"]["family"] == "consistency":
            assert canon(rule.config) == canon(spec["rule"]["config"])
        if spec["rule"]["family"] == "consensus":
            # The keys its test reads come back as given (the others are not settable).
            assert canon(consensus_active(rule.config)) == canon(consensus_active(spec["rule"]["config"]))
    with pytest.raises(TypeError, match="tau_simm"):
        cil.ConsistencyRule(tau_simm=0.5)
