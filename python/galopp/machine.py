"""What a result file records about where it was measured: the card (or CPU) and the commit."""
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def cpu_name() -> str:
    """The CPU's model name (/proc/cpuinfo), else what platform says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def card_name(device: str | None = None) -> str:
    """The GPU of a CUDA device ("cuda", "cuda:1"), the CPU for "cpu"; with no device, the first
    GPU nvidia-smi names, else the CPU."""
    if device is not None and device.startswith("cuda"):
        import torch
        return torch.cuda.get_device_name(torch.device(device))
    if device is None:
        try:
            names = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                                   text=True, timeout=20).stdout.strip().splitlines()
            if names:
                return names[0]
        except (OSError, subprocess.SubprocessError):
            pass
    return cpu_name()


def source_commit() -> str:
    """scripts/source_commit.sh's answer ($GALOPP_COMMIT, git's HEAD with -dirty, .galopp_commit in
    a copy without .git), from the source tree (found through the build's CMakeCache.txt when the
    package runs from a build), else $GALOPP_COMMIT, else "unknown"."""
    trees = [ROOT]
    cache = ROOT / "CMakeCache.txt"
    if cache.is_file():
        for line in cache.read_text(errors="replace").splitlines():
            if line.startswith("CMAKE_HOME_DIRECTORY:"):
                trees.insert(0, Path(line.split("=", 1)[1]))
    for tree in trees:
        script = tree / "scripts" / "source_commit.sh"
        if script.is_file():
            try:
                run = subprocess.run(["bash", str(script)], capture_output=True, text=True, cwd=tree, timeout=20)
            except (OSError, subprocess.SubprocessError):
                continue
            if run.stdout.strip():
                return run.stdout.strip()
    return os.environ.get("GALOPP_COMMIT") or "unknown"
