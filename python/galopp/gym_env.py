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


import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError

from . import _galopp
from .seeds import SEED_MAX, check_seed  # noqa: F401  (check_seed: shared with pettingzoo_env)

NUM_ACTIONS = 5  # 0 stay, 1 up, 2 down, 3 left, 4 right (galopp.ACTIONS)


def _shown(v):
    return repr(v.item() if isinstance(v, np.generic) else v)


def check_actions(actions, shape, where, what, position):
    """actions (numpy, torch, a list or a scalar) -> an int32 numpy array of `shape`.

    Raises TypeError for a value that is not an integer, ValueError for a wrong shape or a
    value outside 0..4, naming `where`, the value and whose action it is (`position(index)`,
    e.g. "env 0 agent 1"); `what` names the whole input in the shape error. Floats are
    refused even when integer-valued: the C++ VecEnv refuses a float tensor, gymnasium's
    MultiDiscrete and Discrete do not contain one, and a float action is more often a
    policy's bug (a mean, a logit) than a deliberate integer.
    """
    expected = f"an integer in 0..{NUM_ACTIONS - 1}"
    if isinstance(actions, torch.Tensor):
        t = actions.detach().cpu()
        a = (t.double() if t.is_floating_point() else t).numpy()  # bfloat16 has no numpy dtype
        dtype = str(t.dtype)
    else:
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError) as e:  # a ragged list
            raise ValueError(f"{where}: {what} {actions!r} is not an array of shape {tuple(shape)} ({e})") from None
        dtype = str(a.dtype)
    if a.shape != tuple(shape):
        if not shape:
            wanted = f"a scalar ({expected})"
        else:
            wanted = f"shape {tuple(shape)}: one integer in 0..{NUM_ACTIONS - 1} per " + \
                ("env and agent" if len(shape) == 2 else "agent")
        if a.ndim == 0:
            raise ValueError(f"{where}: {what} {_shown(a[()])} is a scalar, expected {wanted}")
        raise ValueError(f"{where}: {what} of shape {a.shape}, expected {wanted}")
    is_int = lambda v: isinstance(v, (int, np.integer)) and not isinstance(v, bool)  # noqa: E731
    if a.dtype == object and all(is_int(v) for v in a.reshape(-1)):
        a_int = a  # Python ints beyond int64: range-checked below one by one
    elif np.issubdtype(a.dtype, np.integer):
        a_int = a
    else:
        # Name the first value that is not integer-valued (else the first value): e.g. 2.7.
        def integral(v):
            return is_int(v) or (isinstance(v, (float, np.floating)) and float(v).is_integer())
        index = next((i for i in np.ndindex(a.shape) if not integral(a[i])), (0,) * a.ndim)
        raise TypeError(f"{where}: action {_shown(a[index])} for {position(index)} is not {expected}"
                        + ("" if a.dtype == object else f" ({dtype} actions: pass an integer array)"))
    bad = (a_int < 0) | (a_int >= NUM_ACTIONS)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{where}: action {_shown(a_int[index])} for {position(index)} is not {expected}")
    return a_int.astype(np.int32)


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
        self._closed = False

    def _check_open(self, method):
        if self._closed:
            raise ClosedEnvironmentError(f"GaloppEnv.{method}: the env is closed (close() was called); make a new one")

    def _obs(self):
        b = self._env.buffers()
        return {
            "obs": b["obs"][0].numpy().copy(),
            "state": b["state"][0].numpy().copy(),
            "adjacency": b["adjacency"][0].numpy().copy(),
        }

    def reset(self, *, seed=None, options=None):
        self._check_open("reset")
        if seed is not None:
            seed = check_seed(seed, "GaloppEnv.reset")
        super().reset(seed=seed)
        if seed is not None:
            self._env = _galopp.VecEnv(self._config, 1, "cpu", seed, self._threads)
        else:
            self._env.reset()
        return self._obs(), {}

    def step(self, action):
        self._check_open("step")
        # One integer per agent, shape [N] as action_space; a scalar is refused, not broadcast.
        self._actions[0] = torch.from_numpy(
            check_actions(action, self.action_space.shape, "GaloppEnv.step", "action", lambda i: f"agent {i[0]}"))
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

    def close(self):
        self._closed = True
        super().close()


class GaloppVectorEnv(gym.vector.VectorEnv):
    """E environments stepped by galopp in one call (device "cpu" or "cuda"); returns numpy
    arrays (copies).

    For zero-copy training use galopp.VecEnv directly: its buffers are torch tensors.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP} if hasattr(gym.vector, "AutoresetMode") else {}

    def __init__(self, num_envs, config=None, seed=0, num_threads=0, device="cpu", **overrides):
        self._config = _config(config, overrides)
        self.num_envs = num_envs
        seed = check_seed(seed, "GaloppVectorEnv")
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

    def _check_open(self, method):
        if self.closed:  # gymnasium's VectorEnv.close() sets it
            raise ClosedEnvironmentError(f"GaloppVectorEnv.{method}: the env is closed (close() was called); "
                                         "make a new one")

    def reset(self, *, seed=None, options=None):
        self._check_open("reset")
        if seed is not None:
            # One seed for the batch (env e's episodes are drawn from it and e); gymnasium's list
            # of per-env seeds is refused by check_seed rather than read as something else.
            seed = check_seed(seed, "GaloppVectorEnv.reset")
            self._env = _galopp.VecEnv(self._config, self.num_envs, self._device, seed, self._threads)
            b = self._env.buffers()
        else:
            b = self._env.reset()
        return self._obs(b), {}

    def step(self, actions):
        self._check_open("step")
        # Exactly action_space's shape [E, N], as gymnasium's vector API passes an element of the
        # batched action space (SyncVectorEnv splits it along the env axis). A scalar is refused
        # rather than broadcast to every agent of every env: it is not in action_space (N >= 2,
        # so not even at E = 1) and is most often a caller that dropped the batch axis.
        a = check_actions(actions, self.action_space.shape, "GaloppVectorEnv.step", "actions",
                          lambda i: f"env {i[0]} agent {i[1]}")
        a = torch.from_numpy(a).to(self._env.device)
        b = self._env.step(a)
        self._env.check_errors()  # CUDA: invalid actions are reported here (CPU: by step)
        done = b["done"].cpu().numpy().astype(bool)
        infos = {}
        if done.any():
            infos["final_obs"] = {k: b["final_" + k].cpu().numpy().copy() for k in ("obs", "state", "adjacency")}
            infos["_final_obs"] = done.copy()
            infos["episode_return"] = b["episode_stats"][:, 0].cpu().numpy().copy()
        return self._obs(b), b["reward"].cpu().numpy().copy(), np.zeros_like(done), done, infos
