"""bench/update_kernels.py: a traced update's kernels tied to their ops, with counted GEMM FLOPs,
bytes and the roofline bound (a synthetic Kineto trace of one addmm in the learning scope and
one elementwise kernel in the rollout scope)."""
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TOOL = os.path.join(ROOT, "bench", "update_kernels.py")


def trace(tmp_path, card="NVIDIA H100 80GB HBM3"):
    ev = [
        {"ph": "X", "cat": "user_annotation", "name": "galopp::rollout", "ts": 0, "dur": 100, "args": {}},
        {"ph": "X", "cat": "cpu_op", "name": "aten::relu", "ts": 10, "dur": 5,
         "args": {"External id": 3, "Input Dims": [[1000, 250]], "Input type": ["float"]}},
        {"ph": "X", "cat": "cuda_runtime", "name": "cudaLaunchKernel", "ts": 11, "dur": 1, "args": {"correlation": 8}},
        {"ph": "X", "cat": "kernel", "name": "vectorized_elementwise_kernel", "ts": 120, "dur": 2,
         "args": {"correlation": 8, "External id": 3}},
        {"ph": "X", "cat": "user_annotation", "name": "galopp::learn", "ts": 200, "dur": 1000, "args": {}},
        {"ph": "X", "cat": "cpu_op", "name": "aten::addmm", "ts": 210, "dur": 50,
         "args": {"External id": 2, "Input Dims": [[500], [25600, 81], [81, 500], [], []],
                  "Input type": ["float", "float", "float", "Scalar", "Scalar"]}},
        {"ph": "X", "cat": "cuda_runtime", "name": "cudaLaunchKernel", "ts": 220, "dur": 5, "args": {"correlation": 7}},
        {"ph": "X", "cat": "kernel", "name": "sm90_xmma_gemm_tf32", "ts": 230, "dur": 40,
         "args": {"correlation": 7, "External id": 2}},
    ]
    path = tmp_path / "trace_update_1.json"
    path.write_text(json.dumps({"traceEvents": ev, "deviceProperties": [{"name": card}]}))
    return path


def run(*args):
    return subprocess.run([sys.executable, TOOL, *map(str, args)], capture_output=True, text=True, timeout=60)


def test_kernels_are_tied_to_their_ops_with_counted_flops_and_the_bound(tmp_path):
    r = run(trace(tmp_path), "--out", tmp_path / "k.md")
    assert r.returncode == 0, r.stderr
    learn = r.stdout.split("## learn")[1].split("## rollout")[0]
    rollout = r.stdout.split("## rollout")[1]
    row = next(line for line in learn.splitlines() if line.startswith("| sm90_xmma_gemm_tf32"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "aten::addmm" and cells[3] == "1"
    assert cells[6] == f"{2 * 25600 * 81 * 500 / 1e9:.2f}"  # 2 M N K
    # bytes: bias + A + B (float32) + the M x N output
    assert cells[7] == f"{(500 + 25600 * 81 + 81 * 500 + 25600 * 500) * 4 / 1e6:.1f}"
    assert "vectorized_elementwise_kernel" in rollout and "vectorized_elementwise_kernel" not in learn
    assert (tmp_path / "k.md").read_text().startswith("# Kernels of")


def test_an_unknown_card_needs_its_peaks_and_a_trace_without_kernels_is_refused(tmp_path):
    path = trace(tmp_path, card="Some GPU")
    r = run(path)
    assert r.returncode == 2 and "--peak-tflops" in r.stderr
    assert run(path, "--peak-tflops", "100", "--bandwidth-gbs", "1000").returncode == 0
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"traceEvents": []}))
    r = run(empty, "--peak-tflops", "100", "--bandwidth-gbs", "1000")
    assert r.returncode == 2 and "no GPU kernels" in r.stderr
