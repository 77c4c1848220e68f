"""How Gymnasium's heuristic ends its windy lander episodes: the peer of
`cargo run --release -p harness --example lander_wind_probe -- W T N`, same output.

Run in the parity venv (scripts/parity.sh makes it): python scripts/lander_wind_probe.py W T N
Episodes use seeds 0..N-1, no action noise. Prints the success rate, how the episodes ended
(crashed, out of bounds, at rest, time limit) and whether a leg had touched the ground before,
the first touchdown's |x| and |vx| (observation units) and how often the legs' contact toggled.
"""

import sys

import numpy as np


def main():
    import gymnasium as gym
    from gymnasium.envs.box2d.lunar_lander import heuristic

    w, t, n = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    env = gym.make("LunarLander-v3", continuous=True, enable_wind=(w != 0 or t != 0),
                   wind_power=w, turbulence_power=t)
    ends, successes, touchdowns, toggles = {}, 0, [], 0
    for seed in range(n):
        o, _ = env.reset(seed=seed)
        ret, first, prev = 0.0, None, False
        while True:
            a = np.clip(heuristic(env.unwrapped, o), -1, 1).astype(np.float32)
            o, r, term, trunc, _ = env.step(a)
            ret += r
            contact = bool(o[6] or o[7])
            if contact and first is None:
                first = (abs(o[0]), abs(o[2]))
            toggles += contact != prev
            prev = contact
            if term or trunc:
                break
        u = env.unwrapped
        end = "time" if trunc else ("rest" if not u.lander.awake else ("crash" if u.game_over else "oob"))
        key = end + ("+touched" if first else "+air")
        ends[key] = ends.get(key, 0) + 1
        successes += ret >= 200
        if first:
            touchdowns.append(first)
    td = np.array(touchdowns) if touchdowns else np.zeros((1, 2))
    print("success {:.2}; ends {}".format(successes / n, " ".join(
        "{} {}".format(k, v) for k, v in sorted(ends.items()))))
    print("first touchdown: |x| mean {:.3}, |vx| mean {:.3}; contact toggles per episode {:.1}".format(
        td[:, 0].mean(), td[:, 1].mean(), toggles / n))


if __name__ == "__main__":
    main()
