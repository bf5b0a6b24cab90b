"""Runs a command while nvidia-smi samples the card, and says how much of the card it used.

    python3 bench/gpu_power.py [--interval-ms 500] [--gpu 0] [--csv FILE] [--json FILE] -- CMD ARGS...

Samples power draw, GPU utilization (the share of time a kernel ran) and the SM clock every
--interval-ms while CMD runs, then prints one line: the command's wall time and exit code, mean
and peak power and their share of the card's power limit, mean utilization, mean SM clock.
--csv keeps the samples; --json the summary (with card, date and commit). Exits with CMD's code.
"""
import argparse
import datetime
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.append(os.path.join(ROOT, "python"))  # galopp.files (the checked writes) where galopp is not installed
from galopp.files import atomic_write_text  # noqa: E402
from galopp.machine import source_commit  # noqa: E402

FIELDS = "timestamp,power.draw,utilization.gpu,clocks.sm,memory.used"


def query(gpu, fields):
    out = subprocess.run(["nvidia-smi", f"--id={gpu}", f"--query-gpu={fields}", "--format=csv,noheader,nounits"],
                         capture_output=True, text=True, check=True).stdout.strip()
    return [v.strip() for v in out.split(",")]


def number(text):
    try:
        return float(text)
    except ValueError:
        return None


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        print("gpu_power: usage: gpu_power.py [options] -- CMD ARGS...", file=sys.stderr)
        return 2
    split = argv.index("--")
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--interval-ms", type=int, default=500)
    ap.add_argument("--gpu", type=int, default=0)
    ap.add_argument("--csv", help="write the samples here")
    ap.add_argument("--json", help="write the summary here")
    a = ap.parse_args(argv[:split])
    cmd = argv[split + 1:]
    if not cmd:
        print("gpu_power: no command after --", file=sys.stderr)
        return 2
    try:
        name, limit = query(a.gpu, "name,power.limit")
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"gpu_power: nvidia-smi failed: {e}", file=sys.stderr)
        return 2
    limit_w = number(limit)
    sampler = subprocess.Popen(["nvidia-smi", f"--id={a.gpu}", f"--query-gpu={FIELDS}", "--format=csv,noheader,nounits",
                                f"-lms={a.interval_ms}"], stdout=subprocess.PIPE, text=True)
    t0 = time.time()
    rc = subprocess.call(cmd)
    wall = time.time() - t0
    sampler.terminate()
    lines = sampler.communicate()[0].strip().splitlines()
    samples = [[v.strip() for v in line.split(",")] for line in lines if line.count(",") == 4]
    power = [p for p in (number(s[1]) for s in samples) if p is not None]
    util = [u for u in (number(s[2]) for s in samples) if u is not None]
    clock = [c for c in (number(s[3]) for s in samples) if c is not None]
    mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")  # noqa: E731
    summary = {"card": name, "power_limit_w": limit_w, "command": cmd, "exit_code": rc, "wall_s": round(wall, 2),
               "samples": len(samples), "power_mean_w": round(mean(power), 1), "power_max_w": max(power, default=None),
               "util_mean_pct": round(mean(util), 1), "sm_clock_mean_mhz": round(mean(clock)),
               "date": datetime.date.today().isoformat(), "commit": source_commit()}
    share = (f" ({100 * summary['power_mean_w'] / limit_w:.0f}% of the {limit_w:.0f} W limit)" if limit_w else "")
    print(f"gpu_power: {name}: rc {rc} in {wall:.1f} s | power mean {summary['power_mean_w']:.0f} W{share}, "
          f"max {summary['power_max_w']} W | util mean {summary['util_mean_pct']:.0f}% | SM clock "
          f"{summary['sm_clock_mean_mhz']} MHz | {len(samples)} samples")
    if a.csv:
        atomic_write_text(a.csv, FIELDS + "\n" + "\n".join(",".join(s) for s in samples) + "\n")
    if a.json:
        atomic_write_text(a.json, json.dumps(summary, indent=1) + "\n")
    return rc


if __name__ == "__main__":
    sys.exit(main())
