"""One measured-safe default (issue 31, item 1): `ConsensusRule()`, `ConsensusRule.preset("safe")`,
`filter_from_settings({})` and the `consistency-il filter` service with no settings are the same
rule (the core's `ConsensusConfig::default()`); the other presets are the measured configurations
the harness uses (harness/src/run/settings.rs checks its defaults against the same presets)."""

import numpy as np
import pytest

import consistency_il as cil
from consistency_il.client import FilterClient

PRESETS = ["safe", "panda", "lander", "gross-errors-recorded", "noise-scaled"]


def test_the_default_rule_is_the_safe_preset_in_its_noise_aware_mode():
    default, safe = cil.ConsensusRule(), cil.ConsensusRule.preset("safe")
    assert default.config == safe.config
    assert repr(default) == repr(safe)
    assert repr(default).startswith("ConsensusRule(mode='noise-aware'")
    assert default.config["noise_kappa"] > 0  # the noise-aware test, not v0.1's z threshold


def test_each_preset_is_the_safe_default_but_for_what_it_names():
    safe = cil.ConsensusRule.preset("safe").config
    for name, var in [("panda", 0.09), ("lander", 0.06)]:
        c = cil.ConsensusRule.preset(name).config
        assert {k for k in c if c[k] != safe.get(k)} == {"noise_demo_var"}, name
        assert c["noise_demo_var"] == pytest.approx(var)
    gross = cil.ConsensusRule.preset("gross-errors-recorded")
    assert repr(gross).startswith("ConsensusRule(mode='fixed'")
    assert gross.config == cil.ConsensusRule(radius=4.0, noise_kappa=0.0, tau_a=0.75).config
    assert repr(cil.ConsensusRule.preset("noise-scaled")).startswith("ConsensusRule(mode='noise-scaled'")


def test_the_presets_are_documented_and_an_unknown_one_names_the_choices():
    doc = cil.ConsensusRule.preset.__doc__
    for name in PRESETS:
        assert f'"{name}"' in doc, name
    with pytest.raises(cil.ConsistencyError, match=r'unknown preset "safest" \(expected safe, panda'):
        cil.ConsensusRule.preset("safest")


def episode():
    """Demos of a constant action and an expert block with a few gross labels, so that the default
    rule has something to change."""
    states = np.stack([np.linspace(-1, 1, 40), np.ones(40)], axis=1)
    demo = np.full((40, 1), 0.5) + 0.02 * np.sin(np.arange(40))[:, None]
    actions = np.full((20, 1), 0.5) + 0.02 * np.cos(np.arange(20))[:, None]
    actions[[6, 9, 13], 0] = [2.5, -1.5, 3.0]
    expert = np.arange(20) >= 4
    return states, demo, states[10:30], actions, expert


def test_the_service_and_filter_from_settings_default_to_the_same_rule(cli_binary):
    states, demo, ep_states, actions, expert = episode()
    explicit = cil.ConsistencyFilter(cil.ContextEncoder(2, np.sqrt(2.0)), cil.ConsensusRule())
    from_settings = cil.filter_from_settings({}, state_dim=2, action_dim=1)
    assert repr(from_settings) == repr(explicit)
    outs = []
    for f in (explicit, from_settings):
        f.seed_demo(states, demo)
        outs.append(f.filter_episode(ep_states, actions, expert, episode=1))
    with FilterClient(cli_binary, encoder="context") as client:
        client.seed_demo(states, demo)
        got = client.filter_episode(ep_states, actions, expert)
    a, b = outs
    assert a.changed.any()  # the gross labels are changed: the comparison is not vacuous
    for out in (b,):
        assert np.array_equal(out.indices, a.indices) and np.array_equal(out.actions, a.actions)
    assert got["indices"] == a.indices.tolist()
    assert np.array_equal(np.asarray(got["actions"], np.float32).reshape(-1, 1), a.actions)
    assert got["stats"] == a.stats.to_dict()
