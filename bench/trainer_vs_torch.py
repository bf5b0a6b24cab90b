"""`galopp train` against a plain PyTorch MAPPO trainer of the same network, the same PPO update
and the same cadence (bench/plain_torch_mappo.py), both stepping galopp's simulator on the
same device: the comparison isolates the trainer.

    PYTHONPATH=build/python python3 bench/trainer_vs_torch.py [--device cuda|cpu]
        [--envs 4096,16384] [--updates 10] [--warmup 3] [--compile] [--galopp build/galopp]
        [--config configs/open_room.yaml] [--set KEY=VALUE ...] [--out bench/results]

For each E of --envs it runs, one after the other, each in its own process:
  galopp         `galopp train --config CONFIG --stop-after (warmup + updates) x E x K --no-eval`
                 with num_envs E, no evaluation marks, checkpoints or TensorBoard, its run dir
                 under runs/trainer_vs_torch/; its per-update sps and learn_s from the run
                 dir's progress.csv (train/run_log.cpp), the first --warmup updates left out
                 (on CUDA the first update runs eagerly and the second captures the rollout's
                 CUDA graphs);
  plain          plain_torch_mappo.py at the same E, K, epochs and minibatches;
  plain+compile  the same with torch.compile (with --compile).
The cadence (rollout_steps, epochs, minibatches) and every other key are the config's; --set
overrides an env or train key for both trainers (e.g. a small map for a quick CPU run).
env-steps/s is E x K x (timed updates) over their time; rollout s per update is an update's
time less its learning phase (galopp: E x K / sps - learn_s). Prints the table and writes
OUT/trainer_vs_torch_<device>_<date>.json (card, date, commit, torch, every row), rewritten
after every E so that a cut run keeps what it measured. On a shared CPU set OMP_NUM_THREADS
for both (docs/TRAINING.md, "CPU threads"); it is recorded in the file.
"""
import argparse
import csv
import datetime
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(os.path.join(str(ROOT), "python"))  # galopp.files (the checked writes) where galopp is not installed
from galopp.files import atomic_write_text  # noqa: E402
from galopp.machine import card_name, source_commit  # noqa: E402
PLAIN = ROOT / "bench" / "plain_torch_mappo.py"
# Marks, validations, checkpoints and the follower are the runner's, not the update's.
RUNNER_OFF_SETS = ["eval_every=0", "keep_best=false", "checkpoint_every_episodes=0", "tensorboard=off"]


def train_cadence(config, sets):
    """rollout_steps, epochs, minibatches of the config's train: section and --set (the
    plain trainer's reading of both, so that the two trainers are told the same)."""
    sys.path.insert(0, str(PLAIN.parent))
    import plain_torch_mappo  # noqa: E402 (needs galopp on PYTHONPATH)
    _, hp, _ = plain_torch_mappo.load_config(config, sets)
    return hp["rollout_steps"], hp["epochs"], hp["minibatches"]


def run_checked(cmd, what):
    print("$ " + " ".join(cmd), flush=True)
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"trainer_vs_torch: {what} exited {run.returncode}:\n{run.stderr.strip()[-2000:]}")
    return run


def galopp_row(binary, args, E, K):
    """galopp train at E; its timed updates' env-steps/s and phase times from progress.csv."""
    run_dir = ROOT / "runs" / "trainer_vs_torch" / f"galopp_{args.device}_E{E}"
    shutil.rmtree(run_dir, ignore_errors=True)
    total = (args.warmup + args.updates) * E * K
    cmd = [binary, "train", "--config", args.config, "--quiet", "--no-eval", "--stop-after", str(total)]
    for kv in RUNNER_OFF_SETS + [f"num_envs={E}", f"device={args.device}", f"run_dir={run_dir}"] + args.set:
        cmd += ["--set", kv]
    run_checked(cmd, "galopp train")
    path = run_dir / "progress.csv"
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if len(rows) != args.warmup + args.updates:
        raise SystemExit(f"trainer_vs_torch: {path} has {len(rows)} updates, expected {args.warmup + args.updates}")
    timed = rows[args.warmup:]
    update_s = [E * K / float(r["sps"]) for r in timed]
    learn_s = sum(float(r["learn_s"]) for r in timed) / len(timed)
    per_update = sum(update_s) / len(update_s)
    return {"trainer": "galopp", "num_envs": E, "env_steps_per_s": E * K / per_update,
            "rollout_s": per_update - learn_s, "learn_s": learn_s, "run_dir": str(run_dir.relative_to(ROOT)),
            "per_update_sps": [float(r["sps"]) for r in timed]}


def plain_row(args, E, compiled):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "plain.json")
        cmd = [sys.executable, str(PLAIN), "--device", args.device, "--config", args.config, "--envs", str(E),
               "--updates", str(args.updates), "--warmup", str(args.warmup), "--json", out]
        cmd += ["--compile"] if compiled else []
        for kv in args.set:
            cmd += ["--set", kv]
        run_checked(cmd, "plain_torch_mappo.py")
        with open(out) as f:
            doc = json.load(f)
    return {"trainer": doc["trainer"], "num_envs": E, "env_steps_per_s": doc["env_steps_per_s"],
            "rollout_s": doc["rollout_s"], "learn_s": doc["learn_s"], "parameters": doc["parameters"],
            "per_update_sps": [E * doc["train"]["rollout_steps"] / (r["rollout_s"] + r["learn_s"])
                               for r in doc["rows"] if r["timed"]]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", choices=["cpu", "cuda"])
    ap.add_argument("--envs", default="4096,16384", help="comma-separated num_envs E")
    ap.add_argument("--updates", type=int, default=10, help="timed updates of each trainer")
    ap.add_argument("--warmup", type=int, default=3, help="untimed updates before them (galopp: >= 2 on CUDA, "
                    "its rollout graphs are captured in the second)")
    ap.add_argument("--compile", action="store_true", help="also the plain trainer under torch.compile")
    ap.add_argument("--galopp", default="build/galopp", help="the galopp binary (relative to the repository root)")
    ap.add_argument("--config", default="configs/open_room.yaml", help="relative to the repository root")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an env or train key for both trainers (repeatable)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = ap.parse_args(argv)
    envs = [int(s) for s in args.envs.split(",") if s]
    if args.updates < 1 or args.warmup < 0 or not envs or min(envs) < 1:
        ap.error(f"--updates {args.updates} (>= 1), --warmup {args.warmup} (>= 0), --envs {args.envs} (>= 1 each)")
    if args.device == "cuda" and not torch.cuda.is_available():
        ap.error("--device cuda: torch sees no CUDA device")
    binary = str((ROOT / args.galopp).resolve())
    if not os.access(binary, os.X_OK):
        ap.error(f"--galopp {args.galopp}: no executable at {binary} (build it, or pass the path)")
    args.config = str((ROOT / args.config).resolve())
    K, epochs, minibatches = train_cadence(args.config, args.set)

    header = {"card": card_name(args.device), "date": datetime.date.today().isoformat(), "commit": source_commit(),
              "device": args.device, "torch": torch.__version__, "cpu_cores": os.cpu_count(),
              "omp_num_threads": os.environ.get("OMP_NUM_THREADS", ""),
              "config": os.path.relpath(args.config, ROOT), "sets": args.set, "rollout_steps": K, "epochs": epochs,
              "minibatches": minibatches, "warmup_updates": args.warmup, "timed_updates": args.updates,
              "command": " ".join(["python3", "bench/trainer_vs_torch.py", *(sys.argv[1:] if argv is None else argv)])}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"trainer_vs_torch_{args.device}_{header['date']}.json"
    rows = []
    for E in envs:
        new = [galopp_row(binary, args, E, K), plain_row(args, E, False)]
        if args.compile:
            new.append(plain_row(args, E, True))
        for r in new[1:]:
            r["galopp_over_plain"] = new[0]["env_steps_per_s"] / r["env_steps_per_s"]
        rows += new
        atomic_write_text(path, json.dumps(dict(header, rows=rows), indent=1) + "\n")

    print(f"\ncard: {header['card']} | commit {header['commit']} | {header['date']} | {header['config']} "
          f"{' '.join(args.set)} | K = {K}, {epochs} epochs x {minibatches} minibatches | "
          f"{args.updates} timed updates after {args.warmup}")
    print("| trainer | E | env-steps/s | rollout s/update | learning s/update | galopp / plain |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        ratio = f"{r['galopp_over_plain']:.2f}x" if "galopp_over_plain" in r else "-"
        print(f"| {r['trainer']} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} | {r['rollout_s']:.3f} | "
              f"{r['learn_s']:.3f} | {ratio} |")
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
