"""The simulator's cost over map size, team size and env count: `galopp bench` at every point
of a grid (random maps of SIZE x SIZE at 10% obstacles, N agents with N / 2 anchors, E envs),
one table of env-steps/s, agent-steps/s, the bytes a step must move, their share of the card's
copy bandwidth and the step kernel, plus the shipped maps at N = 4.

    python3 bench/env_scaling.py --device cuda [--sizes 30,60,120,240] [--agents 2,4,8,16,32]
        [--envs 1024,4096,16384] [--seconds 1] [--max-gib 40] [--out bench/results]
    python3 bench/env_scaling.py --device cpu --threads 1,2 --envs 64,256   # agent-steps/s per core

A point whose env buffers would take more than --max-gib of memory (the bytes per env that
galopp bench reports, from 1 to 16 envs, times E) is skipped and listed as such. Writes
OUT/env_scaling_<device>_<date>_<card>.json (card, date, commit, every point) and prints the table.
"""
import argparse
import datetime
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(os.path.join(str(ROOT), "python"))  # galopp.files (the checked writes) where galopp is not installed
from galopp.files import atomic_write_text  # noqa: E402


def galopp_binary(given):
    for cand in (given, os.environ.get("GALOPP_BIN"), ROOT / "build" / "galopp"):
        if cand and Path(cand).is_file():
            return str(cand)
    sys.exit("env_scaling: no galopp binary (build it, or pass --galopp PATH)")


def bench(binary, device, envs, threads, seconds, sets):
    """Runs `galopp bench` once; returns its JSON document."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [binary, "bench", "--device", device, "--envs", ",".join(map(str, envs)),
               "--threads", ",".join(map(str, threads)), "--seconds", str(seconds), "--out", out]
        for kv in sets:
            cmd += ["--set", kv]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: rc {run.returncode}: {run.stderr.strip()[-400:]}")
        (doc,) = [json.loads(p.read_text()) for p in Path(out).glob("*.json")]
        return doc


def points(args):
    """(label, map key=values, N) for every configuration of the grid."""
    for size in args.sizes:
        for n in args.agents:
            sets = ["map=random", f"random_height={size}", f"random_width={size}", "obstacle_density=0.1",
                    f"pool_size={args.pool}", f"num_agents={n}", f"num_anchors={max(1, n // 2)}"]
            yield f"random {size} x {size}", sets, n
    for m in args.maps:
        yield m, [f"map={m}", "num_agents=4", "num_anchors=2"], 4


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--sizes", default="30,60,120,240")
    ap.add_argument("--agents", default="2,4,8,16,32")
    ap.add_argument("--envs", default="1024,4096,16384")
    ap.add_argument("--threads", default="1", help="CPU thread counts (cpu device)")
    ap.add_argument("--maps", default="open_room,two_room,four_room", help="shipped maps at N = 4 ('' for none)")
    ap.add_argument("--pool", type=int, default=64, help="random maps in the pool")
    ap.add_argument("--seconds", type=float, default=1.0, help="timed seconds per point")
    ap.add_argument("--max-gib", type=float, default=40.0, help="skip points whose env buffers exceed this")
    ap.add_argument("--galopp", help="the galopp binary (default $GALOPP_BIN, else build/galopp)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    args = ap.parse_args(argv)
    args.sizes = [int(s) for s in args.sizes.split(",") if s]
    args.agents = [int(s) for s in args.agents.split(",") if s]
    args.maps = [m for m in args.maps.split(",") if m]
    envs = [int(s) for s in args.envs.split(",") if s]
    threads = [int(s) for s in args.threads.split(",") if s] if args.device == "cpu" else [1]
    binary = galopp_binary(args.galopp)

    gpu = args.device.startswith("cuda")
    rows, header, path = [], None, None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def rate(x):  # env-steps/s and agent-steps/s: M above a million, k below
        return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k"

    def show(r):
        if "skipped" in r:
            print(f"| {r['map']} | {r['num_agents']} | {r['num_envs']} | skipped: {r['skipped']} |", flush=True)
            return
        tail = (f"{100 * r['share_of_copy_bandwidth']:.1f}% |" if gpu else
                f"{r['threads']} | {rate(r['agent_steps_per_s_per_core'])} |")
        print(f"| {r['map']} | {r['num_agents']} | {r['num_envs']} | {rate(r['env_steps_per_s'])} | "
              f"{rate(r['agent_steps_per_s'])} | {r['step_bytes_per_env']:.0f} | {tail}", flush=True)

    for label, sets, n in points(args):
        # The env buffers' bytes per env: the growth from 1 to 16 envs (the map pool and the
        # tables are shared by every env, so bytes / E at E = 1 would count them as one env's).
        probe = bench(binary, args.device, [1, 16], [1], 0.01, sets)
        per_env = (16 * probe["results"][1]["memory_bytes_per_env"] - probe["results"][0]["memory_bytes_per_env"]) / 15
        if header is None:  # the table's head, once the card is known
            header = {k: probe.get(k) for k in ("card", "date", "commit", "device", "step_kernel")}
            header["copy_bandwidth_bytes_per_s"] = None
            print(f"card: {header['card']} | commit {header['commit']} | {header['date']}"
                  + (f" | kernel {header['step_kernel']}" if gpu else ""))
            cols = "| map | N | E | env-steps/s | agent-steps/s | bytes/step | " + (
                "of D2D |" if gpu else "threads | per core |")
            print(cols)
            print("|" + "---|" * (cols.count("|") - 1), flush=True)
            card = re.sub(r"[^A-Za-z0-9]", "_", header["card"])[:40]
            path = out / f"env_scaling_{'cuda' if gpu else 'cpu'}_{datetime.date.today()}_{card}.json"
        fit = [e for e in envs if e * per_env <= args.max_gib * 2**30]
        new = [{"map": label, "num_agents": n, "num_envs": e, "skipped":
                f"{e * per_env / 2**30:.0f} GiB of env buffers > --max-gib {args.max_gib:g}"}
               for e in sorted(set(envs) - set(fit))]
        if fit:
            doc = bench(binary, args.device, fit, threads, args.seconds, sets)
            bw = doc.get("copy_bandwidth_bytes_per_s") or 0
            header["copy_bandwidth_bytes_per_s"] = header["copy_bandwidth_bytes_per_s"] or bw or None
            for r in doc["results"]:
                new.append({"map": label, "num_agents": n, "num_envs": r["num_envs"], "threads": r["threads"],
                            "env_steps_per_s": r["env_steps_per_s"], "agent_steps_per_s": r["agent_steps_per_s"],
                            "agent_steps_per_s_per_core": r["agent_steps_per_s"] / r["threads"],
                            "step_bytes_per_env": r["step_bytes_per_env"],
                            "share_of_copy_bandwidth": r["achieved_bytes_per_s"] / bw if bw else None,
                            "memory_bytes_per_env": r["memory_bytes_per_env"], "step_kernel": doc.get("step_kernel")})
        new.sort(key=lambda r: r["num_envs"])
        for r in new:
            show(r)
        rows += new
        # Rewritten after every configuration, so that a cut run keeps what it measured.
        atomic_write_text(path, json.dumps(dict(header, points=rows), indent=1) + "\n")
    if header and gpu and header["copy_bandwidth_bytes_per_s"]:
        print(f"D2D copy bandwidth {header['copy_bandwidth_bytes_per_s'] / 1e9:.0f} GB/s (read + write)")
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
