"""The DART check's collection protocol on panda-gym 3.0.7 (issue 29, item 1, the peer).

Two modes, run in a venv with panda-gym (scripts/parity.sh makes one; any venv with
`pip install panda-gym==3.0.7` works):

  collect: N demos of PandaPickAndPlace-v3 with the project's expert rules (scripts/parity.py's
           plain_panda_expert with reopen=True, the rules of harness::env::panda::PandaExpert),
           executed actions = clean + N(0, sigma) per value, clipped to [-1, 1]; writes the policy
           observations (observation 19 + desired goal 3, the harness's 22 values), the clean and the
           executed actions as JSON for `--example dart_check -- --train-file`.
  eval:    loads the ensemble the harness trained (safetensors, EnsemblePolicy::save) and runs its
           mean action without noise on `--episodes` layouts not solved at reset; prints the success
           rate and where the episodes end (furthest milestone, as in dart_check.rs).

  python scripts/dart_check_peer.py collect --demos 10 --sigma 0.3 --seed 1000 --out demos.json
  python scripts/dart_check_peer.py eval --weights policy.safetensors --episodes 50 --seed 1000

Episode seeds: demo i uses env seed 10_000_000 * (seed % 1000 + 1) + i, evaluation episode j uses
20_000_000 * (seed % 1000 + 1) + j (disjoint); the noise of demo i comes from
numpy.random.default_rng([seed, i]).
"""

import argparse
import json
import os
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from parity import plain_panda_expert  # noqa: E402


def make_env():
    import gymnasium as gym
    import panda_gym  # noqa: F401

    return gym.make("PandaPickAndPlace-v3")


def pobs(o):
    return np.concatenate([o["observation"], o["desired_goal"]]).astype(np.float32)


def expert(obs, goal, xy_tol):
    """plain_panda_expert (reopen=True) with the xy tolerance for "over the cube" as a parameter
    (0.01 there); with 0.01 it calls plain_panda_expert itself."""
    if xy_tol == 0.01:
        return plain_panda_expert(obs, goal, reopen=True)
    k = 10.0
    ee, width, obj = obs[0:3], obs[6], obs[7:10]
    if np.linalg.norm(ee - obj) < 0.02 and 0.03 < width < 0.05:
        a = np.concatenate([k * (goal - obj), [-1.0]])
    elif np.linalg.norm(ee[:2] - obj[:2]) > xy_tol:
        a = np.concatenate([k * (obj + np.array([0.0, 0.0, 0.05]) - ee), [1.0]])
    elif ee[2] - obj[2] > 0.01:
        a = np.concatenate([k * (obj - ee), [1.0]]) if width > 0.05 else \
            np.array([k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, 1.0])
    else:
        a = np.array([k * (obj[0] - ee[0]), k * (obj[1] - ee[1]), 0.0, -1.0])
    return np.clip(a, -1.0, 1.0)


def collect(args):
    env = make_env()
    base = 10_000_000 * (args.seed % 1000 + 1)
    out = dict(pobs=[], clean=[], executed=[], successes=0, demos=args.demos, steps=0)
    for i in range(args.demos):
        rng = np.random.default_rng([args.seed, i])
        o, _ = env.reset(seed=base + i)
        while True:
            s = pobs(o)
            a = expert(o["observation"], o["desired_goal"], args.xy_tol)
            e = a + rng.normal(0.0, args.sigma, size=4) if args.sigma > 0 else a
            e = np.clip(e, -1.0, 1.0).astype(np.float32)
            out["pobs"].extend(float(v) for v in s)
            out["clean"].extend(float(v) for v in a)
            out["executed"].extend(float(v) for v in e)
            o, _, term, trunc, info = env.step(e)
            out["steps"] += 1
            if term or trunc:
                out["successes"] += int(bool(info.get("is_success", term)))
                break
    with open(args.out, "w") as f:
        json.dump(out, f)
    print(f"collected {args.demos} demos, {out['steps']} steps, expert success {out['successes']}/{args.demos}")


def load_safetensors(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    out = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        assert meta["dtype"] == "F32", meta
        lo, hi = meta["data_offsets"]
        out[name] = np.frombuffer(data[lo:hi], dtype="<f4").reshape(meta["shape"])
    return out


def policy_from(weights):
    """The ensemble mean of harness::models::StackedMlp (`policy.w1`..`policy.b3`, shapes
    [M, in, out] and [M, 1, out]): relu, relu, linear, tanh, member mean (bounds [-1, 1])."""
    layers = [(weights[f"policy.w{k}"], weights[f"policy.b{k}"]) for k in (1, 2, 3)]

    def act(x):
        h = x[None, None, :]
        for k, (w, b) in enumerate(layers):
            h = h @ w + b
            if k < 2:
                h = np.maximum(h, 0.0)
        return np.tanh(h).mean(axis=0)[0]

    return act


def furthest(obs_seq, success):
    if success:
        return 4
    m = 0
    for o in obs_seq:
        ee, width, cube = o[0:3], o[6], o[7:10]
        reached = np.linalg.norm(ee - cube) < 0.02
        grasped = reached and 0.03 < width < 0.05
        lifted = grasped and cube[2] > 0.03
        m = max(m, 3 if lifted else 2 if grasped else 1 if reached else 0)
    return m


def evaluate(args):
    env = make_env()
    act = policy_from(load_safetensors(args.weights))
    base = 20_000_000 * (args.seed % 1000 + 1)
    succ, j, run = 0, 0, 0
    ends = [0] * 5
    while run < args.episodes:
        o, _ = env.reset(seed=base + j)
        j += 1
        if np.linalg.norm(o["achieved_goal"] - o["desired_goal"]) < 0.05:
            continue
        run += 1
        seq = [o["observation"]]
        while True:
            a = np.clip(act(pobs(o)), -1.0, 1.0).astype(np.float32)
            o, _, term, trunc, info = env.step(a)
            seq.append(o["observation"])
            if term or trunc:
                s = bool(info.get("is_success", term))
                break
        succ += s
        ends[furthest(seq, s)] += 1
    print(json.dumps(dict(episodes=run, successes=succ, success_rate=succ / run,
                          furthest=dict(zip(["none", "reached", "grasped", "lifted", "success"], ends)))))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=["collect", "eval"])
    p.add_argument("--demos", type=int, default=10)
    p.add_argument("--sigma", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--out", default="demos.json")
    p.add_argument("--weights", default="policy.safetensors")
    p.add_argument("--xy-tol", type=float, default=0.01,
                   help="collect: the expert's xy tolerance for 'over the cube' (ablation; 0.01 as panda-gym's notes)")
    args = p.parse_args()
    (collect if args.mode == "collect" else evaluate)(args)


if __name__ == "__main__":
    main()
