"""scripts/paired-diff.py: the paired difference of two arms per row, over the seeds both ran.

Standard library only (`python3 -m unittest discover scripts/tests`; CI runs it with pytest).
"""
import importlib.util
import io
import os
import tempfile
import unittest
from contextlib import redirect_stdout

HERE = os.path.dirname(os.path.abspath(__file__))
SPEC = importlib.util.spec_from_file_location("paired_diff", os.path.join(HERE, "..", "paired-diff.py"))
pd = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(pd)

COLUMNS = ["experiment", "env", "method", "rule", "noise_semantics", "feedback_sigma", "seed", "success_rate"]


def runs_csv(dir_, rows):
    with open(os.path.join(dir_, "runs.csv"), "w") as f:
        f.write(",".join(COLUMNS) + "\n")
        for r in rows:
            f.write(",".join(r) + "\n")


class PairedDiff(unittest.TestCase):
    def test_pairs_by_seed_and_quotes_do_not_shift_columns(self):
        with tempfile.TemporaryDirectory() as d:
            slip = '"slip:rate=0.07,steps=2"'
            rows = []
            for seed, (a, b) in enumerate([(0.5, 0.3), (0.6, 0.5), (0.4, 0.4)]):
                rows.append(["x", "panda", "full", "auto", "recorded", slip, str(seed), str(a)])
                rows.append(["x", "panda", "idm-relabel", "", "recorded", slip, str(seed), str(b)])
            # A seed only one arm ran is not paired.
            rows.append(["x", "panda", "full", "auto", "recorded", slip, "9", "1.0"])
            runs_csv(d, rows)
            out = io.StringIO()
            with redirect_stdout(out):
                self.assertEqual(pd.main([d, "full/auto", "idm-relabel"]), 0)
            line = [l for l in out.getvalue().splitlines() if "slip:rate=0.07,steps=2" in l]
            self.assertEqual(len(line), 1, out.getvalue())
            cells = [c.strip() for c in line[0].strip("|").split("|")]
            self.assertEqual(cells[3], "3")
            self.assertEqual(cells[4], "+10.0")  # (20 + 10 + 0) / 3
            lo, hi = cells[5].strip("[]").split(", ")
            self.assertLessEqual(float(lo), 10.0)
            self.assertGreaterEqual(float(hi), 10.0)
            self.assertGreaterEqual(float(lo), 0.0)
            self.assertLessEqual(float(hi), 20.0)


if __name__ == "__main__":
    unittest.main()
