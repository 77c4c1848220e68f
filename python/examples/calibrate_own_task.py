"""Calibrating the consensus rule on your own task, with consistency_il.calibrate.

Replace `expert_episodes` with episodes of your task whose labels you trust (a scripted
controller, or a known-good operator), with the contexts your filter will see, and the action
bounds with your action space's. Here: a point mass in 2-D driven to the origin by a saturating
controller, forces in [-3, 3] on each axis.

    python python/examples/calibrate_own_task.py        # about a second

Units: every action quantity of the calibration (the injected sigma, the label errors, the
returned rule's tau_a / tau_floor / noise_demo_var) is in actions scaled to [-1, 1] by the bounds.
Filter with the returned rule on scaled actions (cil.scale_actions), and unscale the labels it
admits (cil.unscale_actions).
"""

import numpy as np

import consistency_il as cil

LOW, HIGH = [-3.0, -3.0], [3.0, 3.0]
DT, STEPS = 0.1, 60


def controller(s):
    """The trusted expert: a saturating PD controller on (x, y, vx, vy)."""
    return np.clip(-4.0 * s[:2] - 3.0 * s[2:], LOW, HIGH)


def expert_episodes(rng, n):
    """n episodes of the trusted expert: T + 1 states and T actions each."""
    episodes = []
    for _ in range(n):
        s = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)])
        states, actions = [s], []
        for _ in range(STEPS):
            a = controller(s)
            s = s + DT * np.concatenate([s[2:], a])
            states.append(s)
            actions.append(a)
        episodes.append((np.array(states), np.array(actions)))
    return episodes


def main():
    rng = np.random.default_rng(1000)  # a calibration seed, not one you evaluate on
    episodes = expert_episodes(rng, 24)
    # The contexts the filter will see (here: standardised states).
    std = cil.Standardizer.fit(np.vstack([s for s, _ in episodes]))
    trusted = [{"states": s, "actions": a, "contexts": std.apply(s)} for s, a in episodes]

    # Which noise to calibrate for: occasional gross errors (10% of the labels, sigma 1 in scaled
    # units, i.e. half an action range) here; noise="gaussian" for jitter on every label.
    report = cil.calibrate(trusted, LOW, HIGH, noise="gross", sigma=1.0, fraction=0.1, seed=1000, segment_len=8)
    print(report)
    print(f"{'setting':<52} {'precision':>9} {'recall':>6} {'clean altered':>13} {'admitted/raw':>12}")
    f = lambda v: "-" if v is None else f"{v:.3f}"
    for i, row in enumerate(report.table):
        thresholds = {k: row[k] for k in ("kappa", "gate", "tau_a", "z") if k in row}
        name = f"{row['mode']} radius {row['radius']} {thresholds}"
        mark = "  <- chosen" if i == report.chosen else ""
        print(f"{name:<52} {f(row['precision']):>9} {f(row['recall']):>6} {f(row['clean_altered']):>13} {f(row['admitted_over_raw']):>12}{mark}")
    print(f"raw label error {report.raw_error:.4f}, ceiling {report.ceiling:.4f} (scaled units)")

    # Using the result: the rule works on scaled actions.
    rule = report.rule
    filt = cil.ConsistencyFilter(cil.ContextEncoder(4, 2.0), rule, segment_len=8)
    for i, (s, a) in enumerate(episodes[:12]):
        filt.seed_demo(s, cil.scale_actions(a, LOW, HIGH), contexts=std.apply(s), episode=i)
    s, a = expert_episodes(rng, 1)[0]
    labels = a.copy()
    labels[10] = -labels[10]  # a gross error in the recorded labels
    out = filt.filter_episode(s, cil.scale_actions(labels, LOW, HIGH), np.ones(len(a), bool), contexts=std.apply(s), episode=100)
    admitted = cil.unscale_actions(out.actions, LOW, HIGH)
    print(f"rule {rule}")
    print(f"altered steps {out.indices[out.changed].tolist()}; step 10: label {labels[10]}, admitted {admitted[10]}, expert {a[10]}")


if __name__ == "__main__":
    main()
