"""The noisy-control curve on the original simulators, side by side with this project's.

Run through scripts/parity.sh (which makes the venv). Measures, per noise level sigma:
  * panda-gym PandaPickAndPlace-v3 with the plain P-controller expert (gain 10, the same rules as
    harness::env::parity::plain_panda_expert), success and failure modes;
  * Gymnasium LunarLanderContinuous (LunarLander-v3, continuous=True) with Gymnasium's heuristic,
    success (return >= 200) and mean return.
Every executed action gets independent N(0, sigma) noise per value and is clipped to [-1, 1].
Episode i uses env seed `seed + i` and its own noise stream.

Usage: python parity.py [--episodes N] [--seed S] [--sigmas 0,0.1,0.3,0.5]
                        [--env panda|lander|both] [--wind W --turbulence T]
                        [--ours ours.json] [--json out.json]
`--wind`/`--turbulence` (default 0, calm) make the lander Gymnasium's windy one (`enable_wind=True`
with that `wind_power` and `turbulence_power`; either non-zero turns the wind on).
`--ours` is the JSON of `cargo run --release -p harness --example noisy_expert_curve -- --json`;
with it the tables show both sides.
"""

import argparse
import json
import sys
import time

import numpy as np

LIFT_HEIGHT = 0.01  # cube centre this far above its resting height counts as lifted (m)
HELD_DISTANCE = 0.03  # grasp target to cube distance under which a lifted cube is in the gripper
CUBE_REST_Z = 0.02
NOISE_SEED_MIX = 0x6A09E667F3BCC909


def plain_panda_expert(obs, goal, reopen=False):
    """The reference notes' stateless P-controller (gain 10). With `reopen`, a closed gripper over
    the cube opens before descending (as the project's PandaExpert)."""
    k = 10.0
    ee, width, obj = obs[0:3], obs[6], obs[7:10]
    d = np.linalg.norm(ee - obj)
    xy = np.linalg.norm(ee[:2] - obj[:2])
    if d < 0.02 and 0.03 < width < 0.05:
        a = np.concatenate([k * (goal - obj), [-1.0]])
    elif xy > 0.01:
        target = obj + np.array([0.0, 0.0, 0.05])
        a = np.concatenate([k * (target - ee), [1.0]])
    elif ee[2] - obj[2] > 0.01 and width > 0.05:
        a = np.concatenate([k * (obj - ee), [1.0]])
    elif reopen and ee[2] - obj[2] > 0.01:
        a = np.array([k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, 1.0])
    else:
        a = np.array([k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, -1.0])
    return np.clip(a, -1.0, 1.0)


def noise_rng(seed):
    return np.random.default_rng((seed ^ NOISE_SEED_MIX) & 0xFFFFFFFFFFFFFFFF)


def panda_point(env, sigma, episodes, seed, reopen=False):
    p = dict(sigma=sigma, episodes=episodes, successes=0, never_lifted=0, dropped=0,
             carried_not_placed=0, mean_length=0.0)
    total = 0
    for i in range(episodes):
        s = seed + i
        rng = noise_rng(s)
        o, _ = env.reset(seed=s)
        lifted = False
        n = 0
        while True:
            obs, goal = o["observation"], o["desired_goal"]
            a = plain_panda_expert(obs, goal, reopen)
            if sigma > 0:
                a = a + rng.normal(0.0, sigma, size=4)
            a = np.clip(a, -1.0, 1.0).astype(np.float32)
            o, _, term, trunc, info = env.step(a)
            n += 1
            obs = o["observation"]
            lifted |= bool(obs[9] > CUBE_REST_Z + LIFT_HEIGHT)
            if term or trunc:
                success = bool(info.get("is_success", term))
                break
        total += n
        if success:
            p["successes"] += 1
        elif not lifted:
            p["never_lifted"] += 1
        else:
            held = np.linalg.norm(obs[0:3] - obs[7:10]) < HELD_DISTANCE and obs[9] > CUBE_REST_Z + LIFT_HEIGHT
            p["carried_not_placed" if held else "dropped"] += 1
    p["mean_length"] = total / max(episodes, 1)
    return p


def lander_point(env, heuristic, sigma, episodes, seed):
    successes, ret_sum, len_sum = 0, 0.0, 0
    for i in range(episodes):
        s = seed + i
        rng = noise_rng(s)
        o, _ = env.reset(seed=s)
        ret = 0.0
        while True:
            a = np.asarray(heuristic(env.unwrapped, o), dtype=np.float64)
            if sigma > 0:
                a = a + rng.normal(0.0, sigma, size=2)
            a = np.clip(a, -1.0, 1.0).astype(np.float32)
            o, r, term, trunc, _ = env.step(a)
            ret += r
            len_sum += 1
            if term or trunc:
                break
        successes += int(ret >= 200.0)
        ret_sum += ret
    n = max(episodes, 1)
    return dict(sigma=sigma, episodes=episodes, successes=successes, mean_return=ret_sum / n,
                mean_length=len_sum / n)


def pct(k, n):
    return 100.0 * k / max(n, 1)


def print_panda(ref, ours):
    print("Panda pick-and-place, plain P-controller expert, executed clipped Gaussian noise")
    hdr = "sigma | {:^40} | {:^40}".format("panda-gym (PyBullet)", "this project (Rapier)")
    print(hdr)
    sub = "      | succ  never_lift dropped carried len   | succ  never_lift dropped carried len"
    print(sub)
    by_sigma = {round(p["sigma"], 4): p for p in (ours or [])}
    for r in ref:
        o = by_sigma.get(round(r["sigma"], 4))

        def cells(p):
            if p is None:
                return "{:^40}".format("-")
            n = p["episodes"]
            return "{:5.1f}% {:8.1f}% {:6.1f}% {:6.1f}% {:5.1f}".format(
                pct(p["successes"], n), pct(p["never_lifted"], n), pct(p["dropped"], n),
                pct(p["carried_not_placed"], n), p["mean_length"])
        diff = ""
        if o is not None:
            diff = "  diff {:+.3f}".format((o["successes"] / max(o["episodes"], 1))
                                           - (r["successes"] / max(r["episodes"], 1)))
        print("{:5.2f} | {} | {}{}".format(r["sigma"], cells(r), cells(o), diff))


def print_lander(ref, ours, wind=0.0, turbulence=0.0):
    print("Lunar lander (continuous), Gymnasium heuristic, executed clipped Gaussian noise, "
          "wind {} / turbulence {}".format(wind, turbulence))
    print("sigma | Gymnasium (Box2D): success mean_return len | this project (Rapier): success mean_return len")
    by_sigma = {round(p["sigma"], 4): p for p in (ours or [])}
    for r in ref:
        o = by_sigma.get(round(r["sigma"], 4))

        def cells(p):
            if p is None:
                return "{:^30}".format("-")
            return "{:6.1f}% {:9.2f} {:6.1f}".format(pct(p["successes"], p["episodes"]),
                                                     p["mean_return"], p["mean_length"])
        diff = ""
        if o is not None:
            diff = "  diff {:+.3f}".format((o["successes"] / max(o["episodes"], 1))
                                           - (r["successes"] / max(r["episodes"], 1)))
        print("{:5.2f} | {} | {}{}".format(r["sigma"], cells(r), cells(o), diff))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sigmas", default="0,0.1,0.3,0.5")
    ap.add_argument("--env", default="both", choices=["panda", "lander", "both"])
    ap.add_argument("--expert", default="plain", choices=["plain", "project"],
                    help="project: as the project's PandaExpert, a closed gripper over the cube opens before descending")
    ap.add_argument("--wind", type=float, default=0.0, help="lander: wind_power (0 and --turbulence 0: calm)")
    ap.add_argument("--turbulence", type=float, default=0.0, help="lander: turbulence_power")
    ap.add_argument("--ours", help="JSON from the harness example noisy_expert_curve --json")
    ap.add_argument("--json", help="write the reference curves to this file")
    args = ap.parse_args()
    sigmas = [float(s) for s in args.sigmas.split(",")]
    ours = {}
    if args.ours:
        with open(args.ours) as f:
            ours = json.load(f)
        got = (ours.get("wind", 0.0), ours.get("turbulence", 0.0))
        if got != (args.wind, args.turbulence):
            sys.exit("--ours was measured with wind {} / turbulence {}, not {} / {}".format(
                *got, args.wind, args.turbulence))

    import gymnasium as gym

    out = {"episodes": args.episodes, "seed": args.seed, "expert": args.expert,
           "wind": args.wind, "turbulence": args.turbulence, "panda": [], "lander": []}
    t0 = time.time()
    if args.env in ("panda", "both"):
        import panda_gym  # noqa: F401  (registers the environments)
        env = gym.make("PandaPickAndPlace-v3")
        for s in sigmas:
            out["panda"].append(panda_point(env, s, args.episodes, args.seed, args.expert == "project"))
            print("  panda-gym sigma {} done ({:.0f} s)".format(s, time.time() - t0), file=sys.stderr)
        env.close()
    if args.env in ("lander", "both"):
        try:
            from gymnasium.envs.box2d.lunar_lander import heuristic
            windy = args.wind != 0.0 or args.turbulence != 0.0
            env = gym.make("LunarLander-v3", continuous=True, enable_wind=windy,
                           wind_power=args.wind, turbulence_power=args.turbulence)
        except Exception as e:  # box2d missing
            print("lander reference unavailable: {}".format(e), file=sys.stderr)
            env = None
        if env is not None:
            for s in sigmas:
                out["lander"].append(lander_point(env, heuristic, s, args.episodes, args.seed))
            env.close()
    out["seconds"] = time.time() - t0
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f)
    print()
    if out["panda"]:
        print_panda(out["panda"], ours.get("panda"))
        print()
    if out["lander"]:
        print_lander(out["lander"], ours.get("lander"), args.wind, args.turbulence)
    elif args.env in ("lander", "both") and ours.get("lander"):
        print("Lander: Gymnasium side unavailable; this project's curve:")
        print_lander([dict(p) for p in ours["lander"]], ours["lander"], args.wind, args.turbulence)


if __name__ == "__main__":
    main()
