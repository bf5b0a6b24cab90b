"""galopp: multi-agent persistent monitoring with localization constraints (GALOPP).

The C++ library does the work; this package re-exports it and adds thin front ends:
``galopp.gym_env.GaloppVectorEnv`` (gymnasium), ``galopp.pettingzoo_env.GaloppParallelEnv`` and
``galopp.torchrl_env.GaloppEnv`` (TorchRL, the whole batch as one EnvBase), plus
``python -m galopp.tensorboard RUN_DIR`` (the TensorBoard follower of ``galopp train``).

The experiments drive the ``galopp`` binary and need neither torch nor the extension:
``python -m galopp.sweep`` (a grid of trainings), ``galopp.studies`` (the paper's studies),
``galopp.report`` (docs/REPORT.md from their tables), ``galopp.figures`` (their figures and
learning curves), ``galopp.targets`` (the targets read off a sweep) and ``galopp.render`` (an
episode drawn like the paper's figures; it needs the extension).

The extension (``galopp._galopp``) is imported on first use of a C++ name (``galopp.VecEnv``,
...), torch first: tensors cross between C++ and Python without copies.
"""
import importlib as _importlib
import os as _os

if "GALOPP_MAPS_DIR" not in _os.environ:
    _maps = _os.path.join(_os.path.dirname(__file__), "maps")
    if _os.path.isdir(_maps):
        _os.environ["GALOPP_MAPS_DIR"] = _maps

ACTIONS = ("stay", "up", "down", "left", "right")

_CPP_NAMES = ("EnvConfig", "VecEnv", "Trainer", "Policy", "evaluate", "load_policy")

__all__ = [*_CPP_NAMES, "ACTIONS"]


def _extension():
    """galopp._galopp, imported after torch (which loads LibTorch and its Python bindings)."""
    try:
        import torch  # noqa: F401
        return _importlib.import_module("galopp._galopp")
    except ImportError as e:
        raise ImportError(
            f"galopp's C++ extension (galopp._galopp) cannot be imported from {_os.path.dirname(__file__)}: {e}. "
            "Build it (scripts/build.sh) and put build/python on PYTHONPATH, or pip install the package; "
            "galopp.sweep, galopp.studies, galopp.report and galopp.figures work without it.") from e


def __getattr__(name):
    # `from . import _galopp` in the front ends asks for the attribute first, so it lands here too.
    if name == "_galopp":
        return _extension()
    if name in _CPP_NAMES:
        value = getattr(_extension(), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'galopp' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_CPP_NAMES))
