"""gymnasium front ends for galopp.

``GaloppEnv``: one environment, the team as one agent (a gymnasium.Env; passes
``gymnasium.utils.env_checker.check_env``). ``GaloppVectorEnv``: E environments as a
gymnasium VectorEnv stepping the C++ batch in one call (auto-reset, as galopp does).

Observation (per env): dict of ``obs`` float32 [N, 2, g, g] (local map, mini-map; -1 for
obstacles and outside the grid), ``state`` float32 [N, 6] (Kalman mean and covariance) and
``adjacency`` uint8 [N, N]. Action: MultiDiscrete([5] * N) (0 stay, 1 up, 2 down, 3 left,
4 right). Reward: the shared team reward (negative total staleness). Episodes end only by
the time limit: ``truncated`` is True at t == T, ``terminated`` is always False.

Inputs are checked here, before anything reaches C++, and every error names the front end,
the value and what was expected: actions must be integers (an integer dtype: numpy, torch or
a list of Python ints) of exactly the action space's shape, each in 0..4; seeds are integers
in 0..2**64 - 1 (the C++ VecEnv's uint64); ``step`` and ``reset`` after ``close()`` raise
gymnasium's ClosedEnvironmentError. ``check_actions`` and ``check_seed`` are shared with the
PettingZoo front end.
"""
from __future__ import annotations

import operator

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError

from . import _galopp

NUM_ACTIONS = 5  # 0 stay, 1 up, 2 down, 3 left, 4 right (galopp.ACTIONS)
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


def check_actions(actions, shape, where, what, position):
    """actions (numpy, torch, a list or a scalar) -> an int32 numpy array of `shape`.

    Floats are refused even when integer-valued, as the C++ VecEnv refuses a float tensor and
    gymnasium's MultiDiscrete / Discrete do not contain them: a float action is a policy's
    bug (logits, a mean) more often than a deliberate integer. Raises TypeError for a value
    that is not an integer, ValueError for a wrong shape or a value outside 0..4, each
    naming `where`, the value and, through `position(index)`, whose action it is (e.g.
    "env 0 agent 1"). `what` names the whole input in the shape error.
    """
    if isinstance(actions, torch.Tensor):
        t = actions.detach().cpu()
        a = (t.double() if t.is_floating_point() else t).numpy()
    else:
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError, OverflowError):  # ragged lists, ints beyond int64
            a = np.asarray(actions, dtype=object) if not isinstance(actions, dict) else None
        if a is None or (a.dtype == object and a.shape == () and not isinstance(actions, (int, np.integer))):
            raise TypeError(f"{where}: {what} {actions!r} is not an array of shape {tuple(shape)} of integers "
                            f"in 0..{NUM_ACTIONS - 1}")
    if a.shape != tuple(shape):
        text = "a scalar" if a.ndim == 0 else f"of shape {a.shape}"
        raise ValueError(f"{where}: {what} {text}, expected shape {tuple(shape)}: one integer in "
                         f"0..{NUM_ACTIONS - 1} per {'env and agent' if len(shape) == 2 else 'agent'}")
    for index in np.ndindex(a.shape):
        v = a[index]
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{where}: action {v!r} for {position(index)} is not an integer in 0..{NUM_ACTIONS - 1}"
                            + (f" (a {a.dtype} array; pass integers)" if a.dtype != object else ""))
        if not 0 <= int(v) < NUM_ACTIONS:
            raise ValueError(f"{where}: action {int(v)} for {position(index)} is not an integer in "
                             f"0..{NUM_ACTIONS - 1}")
    return a.astype(np.int32)


def _config(config, overrides):
    if config is None:
        config = _galopp.EnvConfig(**overrides)
    elif isinstance(config, dict):
        config = _galopp.EnvConfig.from_dict({**config, **overrides})
    elif overrides:
        raise ValueError("pass either an EnvConfig or keyword overrides, not both")
    return config


def _single_spaces(n, g):
    obs_space = spaces.Dict(
        {
            "obs": spaces.Box(-1.0, 1.0, shape=(n, 2, g, g), dtype=np.float32),
            "state": spaces.Box(-np.inf, np.inf, shape=(n, 6), dtype=np.float32),
            "adjacency": spaces.Box(0, 1, shape=(n, n), dtype=np.uint8),
        }
    )
    return obs_space, spaces.MultiDiscrete([5] * n)


class GaloppEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config=None, render_mode=None, num_threads=1, **overrides):
        self._config = _config(config, overrides)
        self.render_mode = render_mode
        self._threads = num_threads
        self._env = _galopp.VecEnv(self._config, 1, "cpu", 0, num_threads)
        self.observation_space, self.action_space = _single_spaces(self._env.num_agents, self._env.window)
        self._actions = torch.zeros((1, self._env.num_agents), dtype=torch.int32)

    def _obs(self):
        b = self._env.buffers()
        return {
            "obs": b["obs"][0].numpy().copy(),
            "state": b["state"][0].numpy().copy(),
            "adjacency": b["adjacency"][0].numpy().copy(),
        }

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._env = _galopp.VecEnv(self._config, 1, "cpu", int(seed), self._threads)
        else:
            self._env.reset()
        return self._obs(), {}

    def step(self, action):
        self._actions[0] = torch.as_tensor(np.asarray(action, dtype=np.int32))
        b = self._env.step(self._actions)
        truncated = bool(b["done"][0])
        info = {"localized": b["localized"][0].numpy().copy()}
        obs = self._obs()
        if truncated:
            info["final_observation"] = {
                "obs": b["final_obs"][0].numpy().copy(),
                "state": b["final_state"][0].numpy().copy(),
                "adjacency": b["final_adjacency"][0].numpy().copy(),
            }
            obs = info["final_observation"]
        return obs, float(b["reward"][0]), False, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render(0, 8).numpy()
        return None


class GaloppVectorEnv(gym.vector.VectorEnv):
    """E environments stepped by galopp in one call (device "cpu" or "cuda"); returns numpy
    arrays (copies).

    For zero-copy training use galopp.VecEnv directly: its buffers are torch tensors.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP} if hasattr(gym.vector, "AutoresetMode") else {}

    def __init__(self, num_envs, config=None, seed=0, num_threads=0, device="cpu", **overrides):
        self._config = _config(config, overrides)
        self.num_envs = num_envs
        self._seed = seed
        self._threads = num_threads
        self._device = device
        self._env = _galopp.VecEnv(self._config, num_envs, device, seed, num_threads)
        n, g = self._env.num_agents, self._env.window
        self.single_observation_space, self.single_action_space = _single_spaces(n, g)
        self.observation_space = spaces.Dict(
            {
                "obs": spaces.Box(-1.0, 1.0, shape=(num_envs, n, 2, g, g), dtype=np.float32),
                "state": spaces.Box(-np.inf, np.inf, shape=(num_envs, n, 6), dtype=np.float32),
                "adjacency": spaces.Box(0, 1, shape=(num_envs, n, n), dtype=np.uint8),
            }
        )
        self.action_space = spaces.MultiDiscrete(np.full((num_envs, n), 5))

    def _obs(self, b):
        return {k: b[k].cpu().numpy().copy() for k in ("obs", "state", "adjacency")}

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._env = _galopp.VecEnv(self._config, self.num_envs, self._device, int(seed), self._threads)
            b = self._env.buffers()
        else:
            b = self._env.reset()
        return self._obs(b), {}

    def step(self, actions):
        a = torch.as_tensor(np.asarray(actions, dtype=np.int32)).contiguous().to(self._env.device)
        b = self._env.step(a)
        self._env.check_errors()  # CUDA: invalid actions are reported here (CPU: by step)
        done = b["done"].cpu().numpy().astype(bool)
        infos = {}
        if done.any():
            infos["final_obs"] = {k: b["final_" + k].cpu().numpy().copy() for k in ("obs", "state", "adjacency")}
            infos["_final_obs"] = done.copy()
            infos["episode_return"] = b["episode_stats"][:, 0].cpu().numpy().copy()
        return self._obs(b), b["reward"].cpu().numpy().copy(), np.zeros_like(done), done, infos
