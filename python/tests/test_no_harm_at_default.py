"""Done-when targets of issue 31 on a toy task of the tests' own (tests/toy_pendulum.py: an
inverted pendulum held by a saturating scripted expert, in an HG-DAgger loop):

- the README loop with the default ``ConsensusRule()`` does no harm under Gaussian label noise:
  clean labels altered <= 1%, admitted label error <= 1.02 x raw, on each of several seeds;
- ``calibrate`` on clean expert episodes of the same task with gross errors returns a setting with
  precision >= 0.8 and admitted/raw <= 0.7, and that setting does as well again on episodes and
  noise it was not calibrated on.

Seeds >= 1000 (the project's calibration block)."""

import numpy as np
import pytest

import consistency_il as cil
from toy_pendulum import U_MAX, Linear, demos, rollout

SEEDS = range(1000, 1005)
DELTA = 0.1  # a label is corrupted when the noise moved it by more than 0.1 sqrt(A) (A = 1)


def readme_loop(seed, sigma, rule=cil.ConsensusRule, rounds=20):
    """The Python README's loop as a user copies it: standardised states as contexts, the default
    rule (or `rule()`), L 8, the demos of the same noisy expert in memory, torques as they come.
    Returns the raw and the admitted label error (mean |label - clean| over the labels each
    admitted), the share of clean labels altered (changed or dropped), the number of clean labels
    and how many blocks the rule judged."""
    rng = np.random.default_rng(seed)
    ds = demos(rng, 10, sigma)
    std = cil.Standardizer.fit(np.vstack([s[:-1] for s, _, _ in ds]))
    f = cil.ConsistencyFilter(cil.ContextEncoder(2, np.sqrt(2.0)), rule(), segment_len=8)
    for i, (s, a, _) in enumerate(ds):
        f.seed_demo(s, a, contexts=std.apply(s), episode=i)
    policy = Linear()
    buf_s, buf_a = [s[:-1] for s, _, _ in ds], [a for _, a, _ in ds]
    policy.fit(np.vstack(buf_s), np.vstack(buf_a))
    raw, admitted, clean, altered_clean = [], [], 0, 0
    for r in range(rounds):
        states, actions, expert, clean_actions = rollout(policy, rng, sigma)
        out = f.filter_episode(states, actions, expert, contexts=std.apply(states), episode=100 + r)
        idx, labels = out.indices, np.flatnonzero(expert)
        e_raw = np.abs(actions[labels, 0] - clean_actions[labels, 0])
        raw.extend(e_raw)
        admitted.extend(np.abs(out.actions[:, 0] - clean_actions[idx, 0]))
        changed = np.ones(len(actions), bool)  # dropped unless admitted unchanged
        changed[idx] = out.changed
        clean += int(np.sum(e_raw <= DELTA))
        altered_clean += int(np.sum(changed[labels] & (e_raw <= DELTA)))
        buf_s.append(states[:-1][idx])
        buf_a.append(out.actions)
        policy.fit(np.vstack(buf_s), np.vstack(buf_a))
    decided = f.stats.kept + f.stats.corrected + f.stats.requeried + f.stats.discarded
    return np.mean(raw), np.mean(admitted), altered_clean / max(clean, 1), clean, decided


@pytest.mark.parametrize("sigma", [0.2, 0.6])
def test_the_default_does_no_harm_under_gaussian_noise(sigma):
    for seed in SEEDS:
        raw, admitted, clean_altered, clean, decided = readme_loop(seed, sigma)
        assert decided >= 3, (seed, decided)  # the rule judged blocks (not all passed through)
        assert clean > 0
        assert clean_altered <= 0.01, (seed, sigma, clean_altered)
        assert admitted <= 1.02 * raw, (seed, sigma, admitted / raw)


def test_the_check_catches_a_harmful_rule():
    """The same check fails the v0.1 default (the noise-scaled test, measured harmful in the
    harness): it is not passed by any rule that leaves labels alone."""
    harmful = [readme_loop(seed, 0.2, rule=lambda: cil.ConsensusRule.preset("noise-scaled")) for seed in SEEDS[:2]]
    for raw, admitted, clean_altered, _, _ in harmful:
        assert admitted > 1.02 * raw and clean_altered > 0.01, (admitted / raw, clean_altered)


def trusted_episodes(seed, n=24):
    """Episodes of the scripted expert's clean actions, with standardised-state contexts."""
    ds = demos(np.random.default_rng(seed), n, 0.0)
    std = cil.Standardizer.fit(np.vstack([s[:-1] for s, _, _ in ds]))
    return [{"states": s, "actions": c, "contexts": std.apply(s)} for s, _, c in ds]


def test_calibrate_finds_a_setting_that_cleans_gross_errors():
    for seed in (1000, 1001):
        report = cil.calibrate(
            trusted_episodes(seed), [-U_MAX], [U_MAX], noise="gross", sigma=1.0, fraction=0.1, seed=seed
        )
        best = report.table[report.chosen]
        assert report.within_limit and best["clean_altered"] <= 0.01, best
        assert best["precision"] >= 0.8, best
        assert best["admitted_over_raw"] <= 0.7, best
        assert report.ceiling < report.raw_error
        # The chosen setting holds on other episodes and other noise draws (the rule is returned for
        # scaled actions: calibrate again with it as the only setting).
        check = cil.calibrate(
            trusted_episodes(seed + 100),
            [-U_MAX],
            [U_MAX],
            noise="gross",
            sigma=1.0,
            fraction=0.1,
            seed=seed + 100,
            base=report.rule,
            grid={"radii": [], "kappas": [], "gates": [], "tau_as": [], "zs": []},
        )
        again = check.table[0]
        assert len(check.table) == 1 and again["config"] == best["config"]
        assert again["precision"] >= 0.8 and again["admitted_over_raw"] <= 0.7, again


if __name__ == "__main__":
    # The measured numbers behind the assertions: `python python/tests/test_no_harm_at_default.py`
    # (from the repository root, with the package installed).
    for name, rule in [("default", cil.ConsensusRule), ("noise-scaled", lambda: cil.ConsensusRule.preset("noise-scaled"))]:
        for sigma in (0.2, 0.6):
            rows = [readme_loop(seed, sigma, rule=rule) for seed in SEEDS]
            print(
                f"{name:12s} sigma {sigma}: clean altered "
                + " ".join(f"{r[2]:.4f}" for r in rows)
                + " | admitted/raw "
                + " ".join(f"{r[1] / r[0]:.3f}" for r in rows)
                + f" | raw {np.mean([r[0] for r in rows]):.3f} admitted {np.mean([r[1] for r in rows]):.3f}"
            )
    for seed in (1000, 1001):
        report = cil.calibrate(
            trusted_episodes(seed), [-U_MAX], [U_MAX], noise="gross", sigma=1.0, fraction=0.1, seed=seed
        )
        best = report.table[report.chosen]
        print(
            f"calibrate seed {seed}: chosen {best['config']} precision {best['precision']:.3f} "
            f"recall {best['recall']:.3f} clean altered {best['clean_altered']:.4f} "
            f"admitted/raw {best['admitted_over_raw']:.3f} raw {report.raw_error:.3f} ceiling {report.ceiling:.3f}"
        )
