"""The kernels of one traced training update against the card's roofline.

`galopp train --set trace_update=K` writes run_dir/trace_update_K.json (a Kineto chrome trace
with input shapes). This reads it and prints, for the learning phase (the `galopp::learn` scope)
and for the rollout (`galopp::rollout`), one row per kernel and launching op: calls, device
time, the counted FLOPs of the op (GEMMs from their shapes: 2 M N K; elementwise ops none), the
bytes the op must read and write (its tensors once), the achieved rate, and the roofline bound
(the larger of FLOPs / peak and bytes / bandwidth) with how far the kernel is above it.

    python3 bench/update_kernels.py runs/x/trace_update_20.json [--peak-tflops 495]
        [--bandwidth-gbs 3350] [--top 25] [--out FILE.md]

The peaks default to the card named in the trace's device properties (H100 / H200 SXM: 495 dense
TF32 TFLOP/s; 3,350 / 4,800 GB/s HBM); give them for another card or precision.
"""
import argparse
import collections
import json
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

sys.path.append(os.path.join(ROOT, "python"))  # galopp.files (the checked writes) where galopp is not installed
from galopp.files import atomic_write_text  # noqa: E402

# Dense TF32 tensor-core TFLOP/s and HBM GB/s by card name fragment (NVIDIA's data sheets, SXM).
CARDS = {"H200": (495.0, 4800.0), "H100": (495.0, 3350.0), "A100": (156.0, 2039.0)}
DTYPE_BYTES = {"float": 4, "c10::Half": 2, "c10::BFloat16": 2, "double": 8, "long int": 8, "int": 4,
               "unsigned char": 1, "bool": 1, "signed char": 1, "short int": 2}


def numel(dims):
    """Elements of a tensor's shape; a list of shapes (a TensorList input) counts all of them."""
    if dims and any(isinstance(d, list) for d in dims):
        return sum(numel(d) for d in dims if isinstance(d, list))
    return math.prod(dims) if dims else 1


def gemm_flops(name, dims):
    """2 M N K for the matrix products torch dispatches to cuBLAS; 0 otherwise (or unknown shapes)."""
    shapes = [d for d in dims if isinstance(d, list)]
    try:
        if name in ("aten::mm", "aten::matmul") and len(shapes) >= 2 and len(shapes[0]) == 2:
            (m, k), (_, n) = shapes[0], shapes[1]
            return 2 * m * n * k
        if name == "aten::addmm" and len(shapes) >= 3:
            (m, k), (_, n) = shapes[1], shapes[2]
            return 2 * m * n * k
        if name == "aten::bmm" and len(shapes) >= 2:
            (b, m, k), (_, _, n) = shapes[0], shapes[1]
            return 2 * b * m * n * k
        if name == "aten::baddbmm" and len(shapes) >= 3:
            (b, m, k), (_, _, n) = shapes[1], shapes[2]
            return 2 * b * m * n * k
    except (ValueError, TypeError):
        return 0
    return 0


def op_bytes(name, dims, types):
    """The bytes of the op's tensor inputs plus an output of its largest input's size (a lower
    bound on the traffic: each tensor read or written once)."""
    sizes = [numel(d) * DTYPE_BYTES.get(t, 4) for d, t in zip(dims, types) if isinstance(d, list) and d]
    if not sizes:
        return 0
    flops = gemm_flops(name, dims)
    if flops:  # a GEMM writes M x N (x B): its output
        shapes = [d for d in dims if isinstance(d, list)]
        a, b = (shapes[1], shapes[2]) if name in ("aten::addmm", "aten::baddbmm") else (shapes[0], shapes[1])
        out = numel(a[:-1]) * b[-1] * 4
        return sum(sizes) + out
    return sum(sizes) + max(sizes)


def load(path):
    with open(path) as f:
        trace = json.load(f)
    return trace, trace.get("traceEvents", trace if isinstance(trace, list) else [])


def card_of(trace):
    for d in trace.get("deviceProperties", []) if isinstance(trace, dict) else []:
        if d.get("name"):
            return d["name"]
    return ""


def analyse(events):
    """(rows by phase, phase walls): rows keyed by (kernel, op, shapes) with calls, ns, flops, bytes."""
    ops = {}  # External id -> (name, dims, types)
    scopes = []  # (phase, start us, end us)
    for e in events:
        if e.get("ph") != "X":
            continue
        cat, args = e.get("cat", ""), e.get("args", {})
        if cat in ("cpu_op", "user_annotation", "Operator") or e.get("name", "").startswith("galopp::"):
            if e.get("name") in ("galopp::rollout", "galopp::learn"):
                scopes.append((e["name"].split("::")[1], e["ts"], e["ts"] + e["dur"]))
            if "External id" in args:
                ops[args["External id"]] = (e["name"], args.get("Input Dims", []), args.get("Input type", []))
    # GPU kernels carry the External id of the op that launched them; their phase is the scope the
    # launch falls in (the runtime event with the same correlation id).
    launches = {}
    for e in events:
        if e.get("ph") == "X" and e.get("cat") in ("cuda_runtime", "cuda_driver"):
            launches[e.get("args", {}).get("correlation")] = e["ts"]
    rows = collections.defaultdict(lambda: collections.defaultdict(lambda: [0, 0.0, 0, 0]))
    walls = {p: (b - a) for p, a, b in scopes}
    for e in events:
        if e.get("ph") != "X" or e.get("cat") != "kernel":
            continue
        args = e.get("args", {})
        ts = launches.get(args.get("correlation"), e["ts"])
        phase = next((p for p, a, b in scopes if a <= ts <= b), "other")
        name, dims, types = ops.get(args.get("External id"), ("?", [], []))
        shapes = "x".join(str(d) for d in dims if isinstance(d, list) and d)
        r = rows[phase][(e["name"][:70], name, shapes)]
        r[0] += 1
        r[1] += e["dur"] * 1e3
        r[2] += gemm_flops(name, dims)
        r[3] += op_bytes(name, dims, types)
    return rows, walls


def table(rows, wall_us, peak_tflops, bandwidth_gbs, top):
    total_ns = sum(r[1] for r in rows.values())
    flops = sum(r[2] for r in rows.values())
    lines = [f"device time {total_ns / 1e6:.2f} ms in {sum(r[0] for r in rows.values())} kernels"
             f"{f' (phase wall {wall_us / 1e3:.2f} ms)' if wall_us else ''}; counted GEMM work {flops / 1e12:.3f} "
             f"TFLOP: {flops / max(total_ns, 1) / 1e3:.1f} TFLOP/s of device time"
             f"{f', {flops / (wall_us * 1e6):.1f} of wall' if wall_us else ''}", "",
             "| kernel | op | shapes | calls | ms | % | GFLOP | MB | TFLOP/s | GB/s | bound ms | x bound |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (kernel, op, shapes), (calls, ns, fl, by) in sorted(rows.items(), key=lambda kv: -kv[1][1])[:top]:
        bound_s = max(fl / (peak_tflops * 1e12), by / (bandwidth_gbs * 1e9))
        lines.append(f"| {kernel} | {op} | {shapes[:60]} | {calls} | {ns / 1e6:.3f} | {100 * ns / total_ns:.1f} | "
                     f"{fl / 1e9:.2f} | {by / 1e6:.1f} | {fl / ns / 1e3 if ns else 0:.1f} | "
                     f"{by / ns if ns else 0:.0f} | {bound_s * 1e3:.3f} | "
                     f"{(ns / 1e9) / bound_s if bound_s > 0 else float('nan'):.1f} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("trace", help="run_dir/trace_update_K.json")
    ap.add_argument("--peak-tflops", type=float, help="dense matrix TFLOP/s of the card at the run's precision")
    ap.add_argument("--bandwidth-gbs", type=float, help="the card's memory bandwidth, GB/s")
    ap.add_argument("--top", type=int, default=25, help="rows per phase")
    ap.add_argument("--out", help="also write the tables here (markdown)")
    a = ap.parse_args(argv)
    try:
        trace, events = load(a.trace)
    except (OSError, ValueError) as e:
        print(f"update_kernels: cannot read {a.trace}: {e}", file=sys.stderr)
        return 2
    card = card_of(trace)
    peak, bw = next((v for k, v in CARDS.items() if k in card), (None, None))
    peak, bw = a.peak_tflops or peak, a.bandwidth_gbs or bw
    if not peak or not bw:
        print(f"update_kernels: unknown card '{card}': give --peak-tflops and --bandwidth-gbs", file=sys.stderr)
        return 2
    rows, walls = analyse(events)
    if not any(rows.values()):
        print(f"update_kernels: {a.trace} has no GPU kernels (a CPU trace, or the phase ran as a CUDA graph)",
              file=sys.stderr)
        return 2
    text = [f"# Kernels of {a.trace}", "", f"card {card or '?'}: roofline {peak:.0f} TFLOP/s, {bw:.0f} GB/s", ""]
    for phase in ("learn", "rollout", "other"):
        if rows.get(phase):
            text += [f"## {phase}", "", table(rows[phase], walls.get(phase, 0), peak, bw, a.top), ""]
    out = "\n".join(text)
    print(out)
    if a.out:
        atomic_write_text(a.out, out + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
