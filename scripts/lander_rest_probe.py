"""Rest probe for Gymnasium's LunarLanderContinuous (Box2D), the counterpart of
`cargo run --release -p harness --example lander_rest_probe` (issue 11, the lander at sigma 0.5).

Part 1 (kick): the clean heuristic lands seed S; once both legs have touched for K steps, one
side-engine command a1 is executed for one step (main engine off), then the landed heuristic's
own action again; every step prints the end-of-step speeds of hull and legs as multiples of Box2D's
sleep tolerances (0.01 units/s, 2 deg/s), and whether all six are below them.
Part 2 (statistics): at sigma 0.5 (same noise as parity.py), over landed steps (both leg flags set
in the observation the action was chosen from), the fraction whose end-of-step speeds are all
below the tolerances, for steps with a side-engine fire (|a1| > 0.5) and without, and how often each
of the six speeds is over its tolerance. With TRACE=1 in the environment, episode 0's landed steps
are printed one per line.

Usage (in the parity venv): python scripts/lander_rest_probe.py [--seed 0] [--after 15]
    [--kick 0.75] [--kicks 1] [--episodes 200] [--sigma 0.5]
"""

import argparse
import math

import numpy as np
import gymnasium as gym
from gymnasium.envs.box2d.lunar_lander import heuristic

LIN_TOL = 0.01
ANG_TOL = 2.0 / 180.0 * math.pi
TRACE = bool(__import__('os').environ.get('TRACE'))
NOISE_SEED_MIX = 0x6A09E667F3BCC909


def speeds(u):
    out = []
    for b in [u.lander] + u.legs:
        v = b.linearVelocity
        out.append((math.hypot(v[0], v[1]) / LIN_TOL, abs(b.angularVelocity) / ANG_TOL))
    return out


def quiet(sp):
    return all(l < 1.0 and a < 1.0 for l, a in sp)


def fmt(sp):
    return " ".join(f"{l:7.2f} {a:6.2f}" for l, a in sp)


def kick(env, seed, after, a1, kicks, steps_after):
    u = env.unwrapped
    o, _ = env.reset(seed=seed)
    both = 0
    n = 0
    while both < after:
        o, r, term, trunc, _ = u.step(np.asarray(heuristic(u, o), dtype=np.float32))
        n += 1
        both = both + 1 if (o[6] and o[7]) else 0
        if term or n > 1000:
            print(f"seed {seed}: episode ended before the kick (step {n})")
            return
    print(f"seed {seed}: kick at step {n + 1}; masses hull {u.lander.mass:.4f} legs "
          f"{u.legs[0].mass:.4f} {u.legs[1].mass:.4f}; hull inertia {u.lander.inertia:.4f}")
    print(" step  action        | hull |v|/tol |w|/tol | leg0 ...        | leg1 ...        | quiet awake")
    for k in range(kicks + steps_after):
        a = np.asarray(heuristic(u, o), dtype=np.float32)
        if k < kicks:
            a = np.array([-1.0, a1], dtype=np.float32)
        o, r, term, trunc, _ = u.step(a)
        n += 1
        sp = speeds(u)
        print(f"{n:5d} [{a[0]:5.2f} {a[1]:5.2f}] | {fmt(sp)} | {int(quiet(sp))} {int(u.lander.awake)}")
        if not u.lander.awake:
            print("asleep")
            break


def stats(env, sigma, episodes, seed):
    u = env.unwrapped
    counts = {True: [0, 0], False: [0, 0]}  # fired -> [landed steps, quiet steps]
    which = {True: np.zeros(6), False: np.zeros(6)}  # fired -> count of each speed over tolerance
    for i in range(episodes):
        s = seed + i
        rng = np.random.default_rng((s ^ NOISE_SEED_MIX) & 0xFFFFFFFFFFFFFFFF)
        o, _ = env.reset(seed=s)
        n = 0
        while True:
            a = np.asarray(heuristic(u, o), dtype=np.float64)
            if sigma > 0:
                a = a + rng.normal(0.0, sigma, size=2)
            a = np.clip(a, -1.0, 1.0).astype(np.float32)
            landed = bool(o[6] and o[7])
            o, r, term, trunc, _ = u.step(a)
            n += 1
            if landed and not term:
                fired = bool(abs(a[1]) > 0.5)
                sp = speeds(u)
                if i == 0 and TRACE:
                    print(f"trace a=[{a[0]:5.2f} {a[1]:5.2f}] obs vx {o[2]:8.4f} vy {o[3]:8.4f} w {o[5]:8.4f} | {fmt(sp)}")
                counts[fired][0] += 1
                counts[fired][1] += int(quiet(sp))
                which[fired] += np.array([x >= 1.0 for pair in sp for x in pair])
            if term or n >= 1000:
                break
    for fired in (True, False):
        tot, q = counts[fired]
        frac = q / max(tot, 1)
        over = " ".join(f"{x / max(tot, 1):.3f}" for x in which[fired])
        print(f"sigma {sigma} side engine {'fired' if fired else 'idle '}: landed steps {tot}, "
              f"quiet {frac:.3f}; over tolerance (hull v w, leg0 v w, leg1 v w): {over}")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--after", type=int, default=15)
    p.add_argument("--kick", type=float, default=0.75)
    p.add_argument("--kicks", type=int, default=1)
    p.add_argument("--steps-after", type=int, default=40)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--sigma", type=float, default=0.5)
    p.add_argument("--no-stats", action="store_true")
    args = p.parse_args()
    env = gym.make("LunarLander-v3", continuous=True)
    kick(env, args.seed, args.after, args.kick, args.kicks, args.steps_after)
    if not args.no_stats:
        stats(env, args.sigma, args.episodes, 0)


if __name__ == "__main__":
    main()
