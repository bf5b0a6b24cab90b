"""Times the learning minibatch's candidate slow ops one at a time, each with its backward,
at the open_room training shapes. The goal is to name the op behind a kernel of the traced
update (docs/PERF.md).

    python3 bench/train_ops.py [--device cpu|cuda] [--batch 51200] [--agents 4] [--tf32]

The ops are the graph convolution's mix, as bmm([B, N, N], [B, N, 38]) and as the broadcast
product of `gcn_mix: broadcast`; the GCN's
38 -> 38 Linear over B*N rows; conv3's 32 x 32 dense matrix over B*N rows; critic1's
38 -> 500 Linear over B rows. For each op it prints the time of forward + backward and,
on CUDA, the kernels that ran and their device time. Prints a table. Writes
bench/results/train_ops_<device>_<date>.json with card, date and commit.
"""
import argparse
import datetime
import json
import os
import sys
import time

import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.append(os.path.join(str(ROOT), "python"))  # galopp.files (the checked writes) where galopp is not installed
from galopp.files import atomic_write_text  # noqa: E402
from galopp.machine import card_name, source_commit  # noqa: E402


def sync(device):
    if device == "cuda":
        torch.cuda.synchronize()


def candidates(batch, agents, device):
    """name -> a function running one forward and backward of that op (fresh inputs made once)."""
    rows = batch * agents
    adj = torch.rand(batch, agents, agents, device=device)
    emb = torch.randn(batch, agents, 38, device=device, requires_grad=True)
    x38 = torch.randn(rows, 38, device=device, requires_grad=True)
    gcn = torch.nn.Linear(38, 38).to(device)
    x32 = torch.randn(rows, 32, device=device, requires_grad=True)
    conv3 = torch.nn.Linear(32, 32).to(device)
    xc = torch.randn(batch, 38, device=device, requires_grad=True)
    critic1 = torch.nn.Linear(38, 500).to(device)
    return {
        "gcn mix bmm [B,N,N]x[B,N,38]": lambda: torch.bmm(adj, emb).sum().backward(),
        "gcn mix broadcast (gcn_mix: broadcast)": lambda: (adj.unsqueeze(-1) * emb.unsqueeze(-3)).sum(-2).sum().backward(),
        "gcn linear 38->38 over B*N rows": lambda: gcn(x38).sum().backward(),
        "conv3 dense 32x32 over B*N rows": lambda: conv3(x32).sum().backward(),
        "critic1 38->500 over B rows": lambda: critic1(xc).sum().backward(),
    }


def time_op(fn, device, reps):
    for _ in range(3):
        fn()
    sync(device)
    start = time.perf_counter()
    for _ in range(reps):
        fn()
    sync(device)
    return (time.perf_counter() - start) / reps


def kernels_of(fn, device):
    """[(kernel name, device us per call)] of one call of fn, longest first (CUDA only)."""
    if device != "cuda":
        return []
    activities = [torch.profiler.ProfilerActivity.CUDA]
    with torch.profiler.profile(activities=activities) as prof:
        fn()
        sync(device)
    rows = [(e.key, e.device_time_total) for e in prof.key_averages() if e.device_time_total > 0]
    return sorted(rows, key=lambda r: -r[1])[:4]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", choices=["cpu", "cuda"])
    ap.add_argument("--batch", type=int, default=51200, help="env-samples per minibatch (default: open_room's 51,200)")
    ap.add_argument("--agents", type=int, default=4)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--tf32", action="store_true", help="allow TF32 matmuls (the trainer's default precision)")
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "results"))
    args = ap.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("train_ops: --device cuda, but torch sees no CUDA device")
    torch.backends.cuda.matmul.allow_tf32 = args.tf32
    card = card_name(args.device)
    print(f"card: {card} | batch {args.batch} | agents {args.agents} | tf32 {args.tf32}")
    print(f"| {'op (forward + backward)':<40} | {'us':>10} | top kernel (device us) |")
    print(f"|{'-' * 42}|{'-' * 12}|------------------------|")
    results = []
    for name, fn in candidates(args.batch, args.agents, args.device).items():
        us = time_op(fn, args.device, args.reps) * 1e6
        ks = kernels_of(fn, args.device)
        top = f"{ks[0][0][:60]} ({ks[0][1]:.0f})" if ks else "-"
        print(f"| {name:<40} | {us:>10.1f} | {top} |")
        results.append({"op": name, "us_forward_backward": us, "kernels": [{"name": k, "device_us": t} for k, t in ks]})
    commit = source_commit()
    date = datetime.date.today().isoformat()
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, f"train_ops_{args.device}_{date}.json")
    atomic_write_text(path, json.dumps({"card": card, "date": date, "commit": commit, "batch": args.batch,
                                        "agents": args.agents, "tf32": args.tf32, "results": results}, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
