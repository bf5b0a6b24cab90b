"""Python-side step overhead against the C++ step at the same E (issue 5's measurement).

    PYTHONPATH=build/python python3 bench/python_overhead.py [--device cpu|cuda] [--envs 4096]

Times VecEnv.step(actions) (returns the dict of buffers) and VecEnv.step_inplace() from
Python, and `galopp bench` (the C++ loop) for the same config and E; prints a table and
writes bench/results/python_overhead_<device>_<date>.json with card, date and commit.
"""
import argparse
import datetime
import json
import os
import subprocess
import time

import torch

import galopp
from galopp.files import atomic_write_text
from galopp.machine import card_name, source_commit

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sync(device):
    if device == "cuda":
        torch.cuda.synchronize()


def time_steps(fn, device, seconds):
    for _ in range(5):
        fn()
    sync(device)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(20):
            fn()
        n += 20
        sync(device)
    return (time.perf_counter() - start) / n


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--cli", default=os.path.join(ROOT, "build", "galopp"))
    args = p.parse_args()
    env = galopp.VecEnv(galopp.EnvConfig(), args.envs, device=args.device, seed=1)
    actions = torch.randint(0, 5, (args.envs, env.num_agents), dtype=torch.int32, device=args.device)
    env.actions.copy_(actions)
    t_dict = time_steps(lambda: env.step(actions), args.device, args.seconds)
    t_inplace = time_steps(env.step_inplace, args.device, args.seconds)
    out = subprocess.run([args.cli, "bench", "--device", args.device, "--envs", str(args.envs), "--threads", "0",
                          "--seconds", str(args.seconds), "--out", "/tmp"], capture_output=True, text=True, check=True)
    row = [l for l in out.stdout.splitlines() if l.startswith("|") and l.split("|")[1].strip() == str(args.envs)][0]
    t_cpp = float(row.split("|")[5]) * 1e-6
    card = card_name(args.device)
    commit = source_commit()
    res = {"card": card, "date": datetime.date.today().isoformat(), "commit": commit, "device": args.device,
           "num_envs": args.envs, "cpp_step_s": t_cpp, "python_step_dict_s": t_dict, "python_step_inplace_s": t_inplace,
           "overhead_dict_pct": 100 * (t_dict / t_cpp - 1), "overhead_inplace_pct": 100 * (t_inplace / t_cpp - 1)}
    print(f"| E = {args.envs} on {args.device} | us/step | vs C++ |")
    print("|---|---|---|")
    print(f"| C++ (galopp bench) | {1e6 * t_cpp:.1f} | |")
    print(f"| Python step(actions) -> dict | {1e6 * t_dict:.1f} | {res['overhead_dict_pct']:+.1f}% |")
    print(f"| Python step_inplace() | {1e6 * t_inplace:.1f} | {res['overhead_inplace_pct']:+.1f}% |")
    os.makedirs(os.path.join(ROOT, "bench", "results"), exist_ok=True)
    path = os.path.join(ROOT, "bench", "results", f"python_overhead_{args.device}_{res['date']}.json")
    atomic_write_text(path, json.dumps(res, indent=2))
    print("wrote", path)


if __name__ == "__main__":
    main()
