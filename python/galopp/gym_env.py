"""gymnasium front ends for galopp.

``GaloppEnv``: one environment, the team as one agent (a gymnasium.Env; passes
``gymnasium.utils.env_checker.check_env``). ``GaloppVectorEnv``: E environments as a
gymnasium VectorEnv stepping the C++ batch in one call (auto-reset, as galopp does).

Observation (per env): dict of ``obs`` float32 [N, 2, g, g] (local map, mini-map; -1 for
obstacles and outside the grid), ``state`` float32 [N, 6] (Kalman mean and covariance) and
``adjacency`` uint8 [N, N]. Action: MultiDiscrete([5] * N) (0 stay, 1 up, 2 down, 3 left,
4 right). Reward: the shared team reward (negative total staleness). Episodes end only by
the time limit: ``truncated`` is True at t == T, ``terminated`` is always False.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from . import _galopp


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
