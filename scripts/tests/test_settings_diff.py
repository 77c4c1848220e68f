"""scripts/settings-diff.py: arms by their auto settings, paired by seed against a base arm.

Standard library only (`python3 -m unittest discover scripts/tests`; CI runs it with pytest).
"""
import importlib.util
import json
import os
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
SPEC = importlib.util.spec_from_file_location("settings_diff", os.path.join(HERE, "..", "settings-diff.py"))
sd = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(sd)


def result(dir_, name, seed, success, auto=None, fb=None):
    r = {
        "config": {
            "env": "panda",
            "feedback_noise": fb or {"model": "slip", "rate": 0.07, "steps": 2},
            "noise_semantics": "recorded",
            "seed": seed,
        },
        "success_rate": success,
        "settings": {"auto": auto} if auto else {},
    }
    with open(os.path.join(dir_, name + ".json"), "w") as f:
        json.dump(r, f)


class SettingsDiff(unittest.TestCase):
    def test_pairs_by_seed_and_names_arms_by_their_settings(self):
        with tempfile.TemporaryDirectory() as d:
            result(d, "a0", 0, 0.50, {"huber_delta": 0.0, "radius": 4.0})
            result(d, "a1", 1, 0.40, {"huber_delta": 0.0, "radius": 4.0})
            result(d, "b0", 0, 0.60)
            result(d, "b1", 1, 0.70)
            result(d, "b2", 2, 0.90)  # no base run on seed 2: not paired
            with open(os.path.join(d, "plan.json"), "w") as f:
                f.write("{}")
            rows = sd.load(d, ["huber_delta"])
            out = sd.table(rows, "huber_delta=0.0")
        row = [l for l in out.splitlines() if l.startswith("| panda | slip")][0]
        # base mean 45.0 over 2 seeds; default − base = (+10 + +30) / 2 = +20.0 on the 2 paired seeds
        self.assertIn("45.0 (n=2)", row)
        self.assertIn("+20.0 (n=2)", row)
        self.assertIn("| panda | recorded | default | +20.00 | 1 |", out)

    def test_clean_feedback_is_named_none(self):
        self.assertEqual(sd.feedback_name({"sigma": 0.0, "p": 0.0}), "none")
        self.assertEqual(sd.feedback_name({"model": "lag", "steps": 2}), "lag")


if __name__ == "__main__":
    unittest.main()
