"""scripts/headroom-summary.py: rows that qualify, shares of the headroom, the best alternative.

Standard library only (`python3 -m unittest discover scripts/tests`; CI runs it with pytest).
"""
import importlib.util
import io
import os
import tempfile
import unittest
from contextlib import redirect_stdout

HERE = os.path.dirname(os.path.abspath(__file__))
SPEC = importlib.util.spec_from_file_location("headroom_summary", os.path.join(HERE, "..", "headroom-summary.py"))
hs = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(hs)

KEYS = ["headroom_pts", "huber_recorded_delta_pts", "idm_relabel_recorded_delta_pts",
        "full_consensus_recorded_delta_pts", "full_auto_recorded_delta_pts"]


def table(dir_, rows):
    """A headroom table as `report` writes it: mean, lo, hi, n per column; empty cells blank."""
    os.makedirs(os.path.join(dir_, "tables"), exist_ok=True)
    header = ["Feedback noise"] + [f"{k}_{x}" for k in KEYS for x in ("mean", "lo", "hi", "n")]
    lines = [",".join(header)]
    for name, cells in rows:
        fields = [f'"{name}"']
        for k in KEYS:
            c = cells.get(k)
            fields += [str(v) for v in c] if c else ["", "", "", "0"]
        lines.append(",".join(fields))
    with open(os.path.join(dir_, "tables", "x_headroom_x_panda_recorded.csv"), "w") as f:
        f.write("\n".join(lines) + "\n")


def run(dir_, *flags):
    out = io.StringIO()
    import sys
    argv = sys.argv
    sys.argv = ["headroom-summary.py", dir_, *flags]
    try:
        with redirect_stdout(out):
            hs.main()
    finally:
        sys.argv = argv
    return out.getvalue().splitlines()[2:]


class HeadroomSummary(unittest.TestCase):
    def test_rows_shares_and_best_alternative(self):
        with tempfile.TemporaryDirectory() as d:
            table(d, [
                ("lag:steps=2", {"headroom_pts": (60, 50, 70, 10),
                                 "huber_recorded_delta_pts": (1, -2, 4, 10),
                                 "idm_relabel_recorded_delta_pts": (45, 40, 50, 10),
                                 "full_auto_recorded_delta_pts": (0, 0, 0, 10)}),
                # below the bar: 6 points
                ("drift:sigma=0.3", {"headroom_pts": (6, 1, 11, 10)}),
                # interval includes 0
                ("overshoot:gain=1.5", {"headroom_pts": (9, -1, 19, 10)}),
            ])
            rows = run(d)
            self.assertEqual(len(rows), 1, rows)
            cells = [c.strip() for c in rows[0].strip("|").split("|")]
            self.assertEqual(cells[:3], ["Panda", "lag", "recorded"])
            self.assertEqual(cells[4], "—")  # the default filter has no runs
            self.assertEqual(cells[5], "+0.0 [+0.0, +0.0], 0%")
            self.assertEqual(cells[6], "idm-relabel +45.0 [+40.0, +50.0], 75%")
            self.assertEqual(len(run(d, "--all")), 3)
            self.assertEqual(len(run(d, "--min-headroom", "5")), 2)


if __name__ == "__main__":
    unittest.main()
