"""A toy task of the binding's tests, numpy only: an inverted pendulum kept upright by a scripted
expert with a saturating controller, in an HG-DAgger loop (the learner drives, the expert takes
over far from upright, and its noisy actions are executed and recorded as labels).

State (theta, omega); torque u in [-2, 2] (as Gymnasium's Pendulum-v1). The expert plays
u* = clip(-6 theta - 2.5 omega, -2, 2): saturated away from upright, linear near it, so the clean
label changes regime inside the state space. The learner is a least-squares linear policy.
"""

import numpy as np

DT, STEPS = 0.05, 100
U_MAX = 2.0
TAKEOVER = 0.3  # the expert takes over while |theta| > TAKEOVER


def expert(states):
    states = np.atleast_2d(states)
    return np.clip(-6.0 * states[:, 0] - 2.5 * states[:, 1], -U_MAX, U_MAX)[:, None]


def step(s, u):
    theta, omega = s
    omega = omega + DT * (4.0 * np.sin(theta) + 4.0 * float(u) - 0.5 * omega)
    return np.array([theta + DT * omega, omega])


def start(rng):
    return np.array([rng.uniform(-1.2, 1.2), rng.uniform(-1.5, 1.5)])


class Linear:
    """Least-squares policy on (theta, omega, 1)."""

    def __init__(self):
        self.w = np.zeros((3, 1))

    def fit(self, states, actions):
        feats = np.hstack([states, np.ones((len(states), 1))])
        self.w = np.linalg.lstsq(feats, actions, rcond=None)[0]

    def __call__(self, s):
        return float(np.clip(np.append(s, 1.0) @ self.w, -U_MAX, U_MAX)[0])


def noisy(clean, rng, sigma):
    """Gaussian label noise of std `sigma` (torque units), clipped to the bounds."""
    return np.clip(clean + rng.normal(scale=sigma, size=clean.shape), -U_MAX, U_MAX)


def demos(rng, n, sigma):
    """Expert-only episodes: T + 1 states, T noisy executed actions, the T clean actions."""
    out = []
    for _ in range(n):
        s, states, actions, clean = start(rng), [], [], []
        for _ in range(STEPS):
            c = expert(s)[0]
            a = noisy(c, rng, sigma)
            states.append(s)
            actions.append(a)
            clean.append(c)
            s = step(s, a[0])
        states.append(s)
        out.append((np.array(states), np.array(actions), np.array(clean)))
    return out


def rollout(policy, rng, sigma):
    """One HG-DAgger episode: T + 1 states, T executed actions, expert flags, clean actions."""
    s, states, actions, flags, clean = start(rng), [], [], [], []
    for _ in range(STEPS):
        c = expert(s)[0]
        takeover = abs(s[0]) > TAKEOVER
        a = noisy(c, rng, sigma) if takeover else np.array([policy(s)])
        states.append(s)
        actions.append(a)
        flags.append(takeover)
        clean.append(c)
        s = step(s, a[0])
    states.append(s)
    return np.array(states), np.array(actions), np.array(flags), np.array(clean)
