"""Throughput of TorchRL over GaloppEnv against the raw VecEnv step (issue 19).

    PYTHONPATH=build/python:python python3 bench/torchrl_collector.py [--device cpu|cuda] [--envs 64,1024]

For each E, env-steps per second of:
  raw     VecEnv.step_inplace() (the C++ step, its own action buffer; the ceiling)
  step    GaloppEnv.step(td) with zero_copy=True (TorchRL's step path, no copy)
  step+copy  GaloppEnv.step(td), the default (each output cloned once)
  collector  Collector(GaloppEnv, RandomPolicy), frames_per_batch = E x 20: what a
             TorchRL learner gets (step_and_maybe_reset, step_mdp, the random policy,
             stacking the batch)
on the configs/quick.yaml setting (small_room, N = 2, T = 100) or, with --paper, the
paper's open_room (N = 4, T = 1000). Prints a table and writes
bench/results/torchrl_collector_<device>_<date>.json with the card, date and commit.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import time

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector  # SyncDataCollector before torchrl 0.15
from torchrl.collectors import RandomPolicy

import galopp
from galopp.files import atomic_write_text
from galopp.machine import card_name, source_commit
from galopp.torchrl_env import GaloppEnv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
QUICK = dict(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, comm_range=8, episode_length=100)


def sync(device):
    if device == "cuda":
        torch.cuda.synchronize()


def rate(fn, device, seconds, steps_per_call):
    """env-steps per second of fn (called until `seconds` have passed, after a warm-up)."""
    for _ in range(2):
        fn()
    sync(device)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    sync(device)
    return n * steps_per_call / (time.perf_counter() - start)


def bench_one(cfg, E, device, seconds, threads):
    res = {"num_envs": E}
    v = galopp.VecEnv(cfg, E, device, 1, threads)
    v.actions.copy_(torch.randint(0, 5, (E, v.num_agents), dtype=torch.int32, device=device))
    res["raw_sps"] = rate(v.step_inplace, device, seconds, E)
    for name, zero_copy in (("step_sps", True), ("step_copy_sps", False)):
        env = GaloppEnv(cfg, num_envs=E, device=device, seed=1, num_threads=threads, zero_copy=zero_copy)
        td = env.reset()
        td.set(("agents", "action"), torch.randint(0, 5, (E, env.num_agents), device=device))
        res[name] = rate(lambda: env.step(td), device, seconds, E)
    env = GaloppEnv(cfg, num_envs=E, device=device, seed=1, num_threads=threads)
    frames = E * 20
    collector = Collector(env, RandomPolicy(env.full_action_spec), frames_per_batch=frames, total_frames=-1)
    it = iter(collector)
    res["collector_sps"] = rate(lambda: next(it), device, seconds, frames)
    collector.shutdown()
    return res


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--envs", default="64,1024")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--threads", type=int, default=0, help="C++ env threads on the CPU (0: all cores)")
    p.add_argument("--paper", action="store_true", help="open_room, N = 4, T = 1000 instead of the quick setting")
    p.add_argument("--note", default="", help="a line about the machine, kept in the results file")
    args = p.parse_args()
    cfg = galopp.EnvConfig() if args.paper else galopp.EnvConfig(**QUICK)
    rows = [bench_one(cfg, int(e), args.device, args.seconds, args.threads) for e in args.envs.split(",")]
    commit = source_commit()
    res = {"card": card_name(args.device), "date": datetime.date.today().isoformat(), "commit": commit,
           "device": args.device, "cpu_cores": os.cpu_count(), "setting": "open_room (paper)" if args.paper else
           "configs/quick.yaml env", "torch": torch.__version__, "torchrl": __import__("torchrl").__version__,
           "env_threads": args.threads, "omp_num_threads": os.environ.get("OMP_NUM_THREADS", ""),
           "seconds_per_measurement": args.seconds, "collector_frames_per_batch": "E x 20", "note": args.note,
           "rows": rows}
    print(f"{res['card']} ({args.device}), {res['setting']}; env-steps/s (share of raw)")
    print("| E | raw VecEnv.step_inplace | GaloppEnv.step zero_copy | GaloppEnv.step (copies) | Collector |")
    print("|---|---|---|---|---|")
    for r in rows:
        cell = lambda k: f"{r[k]:,.0f} ({100 * r[k] / r['raw_sps']:.0f}%)"  # noqa: E731
        print(f"| {r['num_envs']} | {r['raw_sps']:,.0f} | {cell('step_sps')} | {cell('step_copy_sps')} | "
              f"{cell('collector_sps')} |")
    os.makedirs(os.path.join(ROOT, "bench", "results"), exist_ok=True)
    tag = "paper" if args.paper else "quick"
    path = os.path.join(ROOT, "bench", "results", f"torchrl_collector_{args.device}_{tag}_{res['date']}.json")
    atomic_write_text(path, json.dumps(res, indent=2))
    print("wrote", path)


if __name__ == "__main__":
    main()
