"""Data-parallel galopp ranks on torch.distributed (docs/DISTRIBUTED.md).

    torchrun --nproc-per-node 2 -m galopp.distributed train --config configs/quick.yaml --set device=cpu
    python3 -m galopp.distributed train ...     # one rank; RANK, WORLD_SIZE, MASTER_ADDR/PORT set

Each process makes the process group with ``torch.distributed.init_process_group`` from
torchrun's variables (Gloo for CPU ranks; Gloo and NCCL when CUDA is there, so that CUDA
tensors go over NCCL) and runs the galopp command line as its rank of that group: the C++
trainer calls the group's collectives through c10d's base classes. ``galopp train
--nproc-per-node K`` starts CPU ranks this way. GALOPP_DIST_TIMEOUT (seconds, default 300)
bounds how long a collective waits for a rank that has died or hangs.
"""

from __future__ import annotations

import datetime
import os
import sys

import torch
import torch.distributed as dist

from . import _galopp

__all__ = ["init_group", "main"]


def timeout_seconds() -> int:
    value = os.environ.get("GALOPP_DIST_TIMEOUT", "300")
    try:
        seconds = int(value)
    except ValueError:
        raise ValueError(f"GALOPP_DIST_TIMEOUT={value}: expected seconds >= 1") from None
    if seconds < 1:
        raise ValueError(f"GALOPP_DIST_TIMEOUT={value}: expected seconds >= 1")
    return seconds


def init_group() -> "dist.ProcessGroup":
    """The default process group from torchrun's environment variables (env://)."""
    missing = [v for v in ("RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT") if v not in os.environ]
    if missing:
        raise RuntimeError(
            "galopp.distributed: set " + ", ".join(missing) + " (torchrun sets them; see docs/DISTRIBUTED.md)"
        )
    backend = "cpu:gloo,cuda:nccl" if torch.cuda.is_available() and dist.is_nccl_available() else "gloo"
    if torch.cuda.is_available():
        torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", os.environ["RANK"])))
    dist.init_process_group(backend, init_method="env://",
                            timeout=datetime.timedelta(seconds=timeout_seconds()))
    return dist.group.WORLD


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    group = init_group()
    try:
        return _galopp.cli(["galopp"] + args, group)
    finally:
        # A rank that failed does not wait for the others in a collective shutdown.
        try:
            dist.destroy_process_group()
        except Exception:  # noqa: BLE001 - the group may already be broken
            pass


if __name__ == "__main__":
    sys.exit(main())
