#!/usr/bin/env python3
"""The evaluation's episodes one by one: which argmax episodes are worst, and what the agents
do in one of them (how the looping episodes of docs/results/quick_cpu were found).

    PYTHONPATH=build/python:python python3 scripts/worst_episodes.py RUN_DIR            # worst 5, GS beside
    PYTHONPATH=build/python:python python3 scripts/worst_episodes.py RUN_DIR --trace 57 # one episode, step by step

RUN_DIR holds the run's config.yaml and policy.pt. Episodes are the paper's protocol's: env
seed 0 (--seed), episode k of env k, T steps each, so episode k here is episode k of
`galopp eval` and of the run's eval.json (with --episodes at most 1024, one round).
"""
import argparse

import torch
import yaml

import galopp


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sampled", action="store_true", help="the sampled policy instead of argmax")
    ap.add_argument("--trace", type=int, default=None, help="print this episode step by step")
    ap.add_argument("--every", type=int, default=1, help="with --trace: every this many steps")
    args = ap.parse_args()
    if args.episodes > 1024:
        ap.error("--episodes: at most 1024 (one round of the evaluation)")
    with open(f"{args.run_dir}/config.yaml") as f:
        cfg = galopp.EnvConfig.from_dict(yaml.safe_load(f)["env"])
    policy = galopp.load_policy(f"{args.run_dir}/policy.pt", "cpu")
    E = args.episodes
    for name in ("galopp", "gs"):
        env = galopp.VecEnv(cfg, E, "cpu", args.seed)
        T = env.episode_length
        ret = torch.zeros(E, dtype=torch.float64)
        for t in range(T):
            before = env.buffer("position").clone()
            actions = policy.act(env, args.sampled).clone() if name == "galopp" else env.baseline_actions("gs").clone()
            env.step_inplace()
            b = env.buffers()
            ret += b["reward"].double()
            w = args.trace
            if name == "galopp" and w is not None and t % args.every == 0 and t < T - 1:
                print(f"t {t:4d} actions {actions[w].tolist()} from {before[w].tolist()} to "
                      f"{b['position'][w].tolist()} localized {b['localized'][w].tolist()} reward {float(b['reward'][w]):.0f}")
        order = ret.argsort()
        worst = [(int(i), round(float(ret[i]))) for i in order[:5]]
        print(f"{name}: mean R_avg {float(ret.mean()):.6g}; worst 5 (episode, R): {worst}")


if __name__ == "__main__":
    main()
