"""The calibration helper's Python surface (input forms, errors, determinism, the table's configs
rebuild the rule) and the bindings of the noise tools (estimate_label_noise, ResidualTally,
the filter's noise gate)."""

import numpy as np
import pytest

import consistency_il as cil
from toy_pendulum import U_MAX, demos


def trusted(seed=1000, n=8):
    return [(s, c) for s, _, c in demos(np.random.default_rng(seed), n, 0.0)]


def test_same_seed_same_report_and_rows_rebuild_their_rule():
    eps = trusted()
    a = cil.calibrate(eps, [-U_MAX], [U_MAX], noise="gross", fraction=0.2, seed=3, segment_len=5)
    b = cil.calibrate(eps, [-U_MAX], [U_MAX], noise="gross", fraction=0.2, seed=3, segment_len=5)
    c = cil.calibrate(eps, [-U_MAX], [U_MAX], noise="gross", fraction=0.2, seed=4, segment_len=5)
    assert a.to_dict() == b.to_dict()
    assert a.raw_error != c.raw_error
    assert a.table[0]["mode"] == "noise-aware" and a.table[0]["radius"] == 1.5  # row 0: the default
    for row in a.table:
        rule = cil.ConsensusRule(**row["config"])  # every row's keys are a valid rule
        assert rule.config["radius"] == pytest.approx(row["radius"])
    assert a.rule.config == cil.ConsensusRule(**a.table[a.chosen]["config"]).config
    assert "Calibration(settings=" in repr(a)


def test_dict_episodes_with_expert_flags_only_count_expert_steps():
    (s, c), = trusted(n=1)
    flags = np.arange(len(c)) % 20 < 12  # takeovers of 12 steps
    eps = [{"states": s, "actions": c, "expert": flags}] * 2 + [{"states": s, "actions": c}] * 2
    report = cil.calibrate(eps, [-U_MAX], [U_MAX], segment_len=4, memory_share=0.5)
    assert report.labels == 2 * len(c)  # the two filtered episodes have no flags: every step


def test_bad_input_is_named():
    eps = trusted(n=4)
    with pytest.raises(cil.ConsistencyError, match="action bounds"):
        cil.calibrate(eps, [-1.0, -1.0], [1.0, 1.0])
    with pytest.raises(cil.ConsistencyError, match=r"episode 0, step \d+: action dimension 0 is -?\d.*outside the bounds \[-1, 1\]"):
        cil.calibrate(eps, [-1.0], [1.0])  # the torques reach ±2
    with pytest.raises(cil.ConsistencyError, match="noise must be"):
        cil.calibrate(eps, [-U_MAX], [U_MAX], noise="uniform")
    with pytest.raises(cil.ConsistencyError, match="fraction is a setting of noise=\"gross\""):
        cil.calibrate(eps, [-U_MAX], [U_MAX], fraction=0.1)
    with pytest.raises(cil.ConsistencyError, match="noise.sigma"):
        cil.calibrate(eps, [-U_MAX], [U_MAX], sigma=-1.0)
    with pytest.raises(cil.ConsistencyError, match="episodes"):
        cil.calibrate(eps[:1], [-U_MAX], [U_MAX])
    with pytest.raises(TypeError, match=r"episodes\[1\]"):
        cil.calibrate([eps[0], "nope"], [-U_MAX], [U_MAX])
    with pytest.raises(TypeError, match='unknown key "labels"'):
        cil.calibrate([{"states": eps[0][0], "labels": eps[0][1]}] * 2, [-U_MAX], [U_MAX])
    with pytest.raises(cil.ConsistencyError, match=r"episodes\[0\]: rewards"):
        cil.calibrate([{"states": eps[0][0], "actions": eps[0][1], "rewards": np.zeros(3)}] * 2, [-U_MAX], [U_MAX])
    with pytest.raises(TypeError, match='grid has no list "taus"'):
        cil.calibrate(eps, [-U_MAX], [U_MAX], grid={"taus": [1.0]})
    with pytest.raises(TypeError, match="base must be a ConsensusRule"):
        cil.calibrate(eps, [-U_MAX], [U_MAX], base=cil.AdmitAll())


def test_scale_and_unscale_actions():
    a = np.array([[-2.0, 0.0], [2.0, 10.0], [0.0, 5.0]])
    u = cil.scale_actions(a, [-2.0, 0.0], [2.0, 10.0])
    assert u.dtype == np.float32 and np.allclose(u, [[-1, -1], [1, 1], [0, 0]])
    assert np.allclose(cil.unscale_actions(u, [-2.0, 0.0], [2.0, 10.0]), a)


def seeded(noise, seed=0):
    """A filter over 1-D contexts with demos whose labels carry Gaussian noise of std `noise`."""
    rng = np.random.default_rng(seed)
    f = cil.ConsistencyFilter(cil.ContextEncoder(1, 1.0), cil.ConsensusRule(), segment_len=4)
    for e in range(6):
        x = np.linspace(-1, 1, 40)[:, None]
        f.seed_demo(x, 0.5 * x + rng.normal(0, noise, x.shape), contexts=x, episode=e)
    return f


def test_estimate_label_noise_sees_the_demo_noise():
    f = seeded(0.2)
    est = cil.estimate_label_noise(f.memory, 0.03)
    assert isinstance(est, cil.LabelNoise) and est.pairs > 100
    assert 0.02 < est.var < 0.06, est  # sigma 0.2: variance 0.04
    assert cil.estimate_label_noise(seeded(0.0).memory, 0.03).var < 1e-3
    segs = [f.memory.get(i) for i in f.memory.ids()]
    assert cil.estimate_label_noise(segs, 0.03).var == est.var
    assert cil.estimate_label_noise(cil.CosineMemory(2), 0.1) is None
    with pytest.raises(cil.ConsistencyError, match="radius"):
        cil.estimate_label_noise(f.memory, 0.0)
    with pytest.raises(TypeError, match="CosineMemory or a list of Segments"):
        cil.estimate_label_noise(42, 0.1)


def test_residual_tally_and_the_noise_gate():
    f = seeded(0.05)
    x = np.linspace(-1, 1, 12)[:, None]
    tally = cil.ResidualTally()
    assert tally.ratio is None and tally.steps == 0
    out = f.filter_episode(x, 0.5 * x + 0.3, np.ones(12, bool), contexts=x, episode=10)
    tally.observe(out)
    assert tally.steps > 0 and tally.ratio == pytest.approx(tally.residual2 / tally.expected)
    before = tally.steps
    tally.observe(out.blocks[0].decision)
    tally.observe(out.blocks[0].decision.evidence)
    assert tally.steps > before
    with pytest.raises(TypeError, match="FilterOutput, a Decision or an Evidence"):
        tally.observe(3)
    assert f.noise_gate == 120.0
    f.set_noise_gate(float(tally.ratio))
    assert f.noise_gate == pytest.approx(tally.ratio)
    g = cil.ConsistencyFilter(cil.ContextEncoder(1, 1.0), cil.ConsensusRule(noise_kappa=0.0, tau_a=0.5), segment_len=4)
    assert g.noise_gate is None
    with pytest.raises(cil.ConsistencyError, match="noise_gate"):
        g.set_noise_gate(1.0)
