"""galopp: multi-agent persistent monitoring with localization constraints (GALOPP).

The C++ library does the work; this package re-exports it and adds thin front ends:
``galopp.gym_env.GaloppVectorEnv`` (gymnasium), ``galopp.pettingzoo_env.GaloppParallelEnv`` and
``galopp.torchrl_env.GaloppEnv`` (TorchRL, the whole batch as one EnvBase), plus
``python -m galopp.tensorboard RUN_DIR`` (the TensorBoard follower of ``galopp train``).
Import torch first: tensors cross between C++ and Python without copies.
"""
import os as _os

import torch as _torch  # noqa: F401  (loads LibTorch and its Python bindings first)

if "GALOPP_MAPS_DIR" not in _os.environ:
    _maps = _os.path.join(_os.path.dirname(__file__), "maps")
    if _os.path.isdir(_maps):
        _os.environ["GALOPP_MAPS_DIR"] = _maps

from ._galopp import (  # noqa: E402
    EnvConfig,
    Policy,
    Trainer,
    VecEnv,
    evaluate,
    load_policy,
)

ACTIONS = ("stay", "up", "down", "left", "right")

__all__ = ["EnvConfig", "VecEnv", "Trainer", "Policy", "evaluate", "load_policy", "ACTIONS"]
