"""PettingZoo ParallelEnv front end for one galopp environment.

Agents are named ``anchor_0 .. anchor_{K-1}`` and ``auxiliary_0 .. auxiliary_{N-K-1}`` in
galopp's agent order. Each observes a dict of ``obs`` float32 [2, g, g] (local map,
mini-map), ``state`` float32 [6] (its Kalman mean and covariance) and ``neighbors`` uint8
[N] (its row of the communication graph); acts in Discrete(5). All agents share the team
reward. Episodes end by the time limit only: every agent is truncated at t == T.

``step`` takes a dict with exactly one action per live agent (a missing agent is not moved
"stay", an unknown key is not ignored: both are errors naming the agents), each an integer
in 0..4; seeds are integers in 0..2**64 - 1; ``step`` and ``reset`` after ``close()`` raise
gymnasium's ClosedEnvironmentError. The checks and messages are gym_env's.
"""
from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np
import torch
from gymnasium import spaces
from gymnasium.error import ClosedEnvironmentError
from pettingzoo import ParallelEnv

from . import _galopp
from .gym_env import check_actions, check_seed


class GaloppParallelEnv(ParallelEnv):
    metadata = {"render_modes": ["rgb_array"], "name": "galopp_v0", "is_parallelizable": True}

    def __init__(self, config=None, render_mode=None, **overrides):
        if config is None:
            config = _galopp.EnvConfig(**overrides)
        elif isinstance(config, dict):
            config = _galopp.EnvConfig.from_dict({**config, **overrides})
        self._config = config
        self.render_mode = render_mode
        self._env = _galopp.VecEnv(config, 1, "cpu", 0, 1)
        n, k = self._env.num_agents, self._env.num_anchors
        self.possible_agents = [f"anchor_{i}" for i in range(k)] + [f"auxiliary_{i}" for i in range(n - k)]
        self.agents = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._actions = torch.zeros((1, n), dtype=torch.int32)
        self._closed = False

    def _check_open(self, method):
        if self._closed:
            raise ClosedEnvironmentError(f"GaloppParallelEnv.{method}: the env is closed (close() was called); "
                                         "make a new one")

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        g, n = self._env.window, self._env.num_agents
        return spaces.Dict(
            {
                "obs": spaces.Box(-1.0, 1.0, shape=(2, g, g), dtype=np.float32),
                "state": spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float32),
                "neighbors": spaces.Box(0, 1, shape=(n,), dtype=np.uint8),
            }
        )

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return spaces.Discrete(5)

    def _observations(self, prefix=""):
        b = self._env.buffers()
        obs, st, adj = b[prefix + "obs"][0].numpy(), b[prefix + "state"][0].numpy(), b[prefix + "adjacency"][0].numpy()
        return {
            a: {"obs": obs[i].copy(), "state": st[i].copy(), "neighbors": adj[i].copy()}
            for a, i in self._index.items()
        }

    def reset(self, seed=None, options=None):
        self._check_open("reset")
        if seed is not None:
            self._env = _galopp.VecEnv(self._config, 1, "cpu", check_seed(seed, "GaloppParallelEnv.reset"), 1)
        else:
            self._env.reset()
        self.agents = list(self.possible_agents)
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions):
        self._check_open("step")
        if not self.agents:
            raise ValueError("GaloppParallelEnv.step: the episode has ended (or reset() was not called): call reset()")
        where = "GaloppParallelEnv.step"
        if not isinstance(actions, Mapping):
            raise TypeError(f"{where}: actions {actions!r} are not a dict of agent name -> action in 0..4 "
                            f"(agents: {', '.join(self.agents)})")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.agents]
        if missing or unknown:
            text = "; ".join(([f"no action for {', '.join(missing)}"] if missing else [])
                             + ([f"unknown agents {', '.join(map(repr, unknown))}"] if unknown else []))
            raise ValueError(f"{where}: {text} (expected one action for each of {', '.join(self.agents)})")
        # Checked for every agent before any is written, so a refused step changes nothing.
        checked = [check_actions(actions[a], (), where, f"the action for {a}", lambda _, a=a: a) for a in self.agents]
        for a, value in zip(self.agents, checked):
            self._actions[0, self._index[a]] = int(value)
        b = self._env.step(self._actions)
        done = bool(b["done"][0])
        reward = float(b["reward"][0])
        loc = b["localized"][0].numpy()
        obs = self._observations("final_" if done else "")
        rewards = {a: reward for a in self.agents}
        terminations = {a: False for a in self.agents}
        truncations = {a: done for a in self.agents}
        infos = {a: {"localized": bool(loc[i])} for a, i in self._index.items()}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.render(0, 8).numpy()
        return None

    def state(self):
        return self._env.buffer("penalty")[0].numpy().copy()

    def close(self):
        self._closed = True
