"""scripts/label-quality.py: a paired interval depends on its own runs only.

Standard library only (`python3 -m unittest discover scripts/tests`; CI runs it with pytest).
"""
import importlib.util
import io
import json
import os
import random
import re
import sys
import tempfile
import unittest
from contextlib import redirect_stdout

HERE = os.path.dirname(os.path.abspath(__file__))
SPEC = importlib.util.spec_from_file_location("label_quality", os.path.join(HERE, "..", "label-quality.py"))
lq = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(lq)


def result(method, seed, success, p=1.0, rule=None):
    """A run result with the fields the script reads (σ 0.3 executed feedback on Panda)."""
    config = {
        "env": "panda",
        "method": method,
        "seed": seed,
        "feedback_noise": {"sigma": 0.3, "p": p},
        "demo_noise": {"sigma": 0.3, "p": 1.0},
    }
    if rule:
        config["rule"] = rule
    return {
        "config": config,
        "settings": {},
        "success_rate": success,
        "expert_steps": 100,
        "robot_steps": 100,
        "labels": {"online_error_raw": 0.5, "online_error_admitted": 0.5},
    }


def write(folder, runs):
    os.makedirs(folder, exist_ok=True)
    for i, d in enumerate(runs):
        with open(os.path.join(folder, f"{i:04}.json"), "w") as f:
            json.dump(d, f)


def report(*folders):
    out = io.StringIO()
    argv = sys.argv
    sys.argv = ["label-quality.py", *folders]
    try:
        with redirect_stdout(out):
            lq.main()
    finally:
        sys.argv = argv
    return out.getvalue()


def intervals(text, arm):
    """The `[lo, hi]` of every paired row `arm − thrifty`, one per feedback regime."""
    found = [
        re.search(r"\[[^]]*\]", line).group(0)
        for line in text.splitlines()
        if line.startswith(f"| {arm} − thrifty |")
    ]
    if not found:
        raise AssertionError(f"no row for {arm} in:\n{text}")
    return found


class PairedIntervals(unittest.TestCase):
    def setUp(self):
        rng = random.Random(7)
        self.tmp = tempfile.TemporaryDirectory()
        self.base = os.path.join(self.tmp.name, "base")
        self.extra = os.path.join(self.tmp.name, "extra")
        seeds, regimes = range(10), (0.25, 0.5, 1.0)
        write(
            self.base,
            [
                result(m, s, rng.randrange(51) / 50, p)
                for p in regimes
                for m in ("thrifty", "oracle")
                for s in seeds
            ],
        )
        # Arms that sort before the oracle in every table: with one random stream per call (the
        # script before 2026-12-23), their resamples came first and moved the oracle's intervals.
        write(
            self.extra,
            [
                result("full", s, rng.randrange(51) / 50, p, rule)
                for p in regimes
                for rule in ("paper", "consensus")
                for s in seeds
            ],
        )

    def tearDown(self):
        self.tmp.cleanup()

    def test_an_interval_does_not_move_with_the_other_arms_read(self):
        alone = report(self.base)
        both = report(self.base, self.extra)
        self.assertEqual(len(intervals(alone, "oracle")), 3)
        self.assertEqual(intervals(alone, "oracle"), intervals(both, "oracle"))
        # the extra arms have their rows, so they were bootstrapped too
        self.assertEqual(len(intervals(both, "full (paper)")), 3)
        self.assertEqual(len(intervals(both, "full (consensus)")), 3)

    def test_the_interval_is_the_seeded_percentile_bootstrap_of_the_differences(self):
        diffs = [0.1, -0.2, 0.0, 0.3, 0.05, -0.1, 0.2, 0.0, 0.15, -0.05]
        lo, hi = lq.boot_ci(diffs)
        rng = random.Random(0)
        means = sorted(sum(rng.choice(diffs) for _ in diffs) / len(diffs) for _ in range(10_000))
        self.assertEqual((lo, hi), (means[250], means[9749]))
        self.assertLess(lo, sum(diffs) / len(diffs))
        self.assertGreater(hi, sum(diffs) / len(diffs))
        self.assertEqual(lq.boot_ci(diffs), (lo, hi))
        self.assertEqual(lq.boot_ci([0.1]), (None, None))


if __name__ == "__main__":
    unittest.main()
