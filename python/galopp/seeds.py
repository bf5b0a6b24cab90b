"""The seed check the Python front ends share (gymnasium, PettingZoo, TorchRL): a seed is a
Python integer in 0..SEED_MAX, the C++ VecEnv's uint64."""
import operator

import numpy as np

SEED_MAX = 2**64 - 1  # the C++ VecEnv's seed is a uint64


def check_seed(seed, where):
    """seed as a Python int in 0..SEED_MAX; TypeError (not an integer) or ValueError (out of
    range) naming it and `where` (e.g. "GaloppVectorEnv.reset")."""
    expected = f"an integer in 0..{SEED_MAX} (the C++ VecEnv's uint64 seed)"
    try:
        if isinstance(seed, (bool, np.bool_)):
            raise TypeError
        value = operator.index(seed)  # int, numpy integer, one-element integer tensor; not 2.5
    except TypeError:
        raise TypeError(f"{where}: seed {seed!r} is not {expected}") from None
    if not 0 <= value <= SEED_MAX:
        raise ValueError(f"{where}: seed {value} is not {expected}")
    return value
