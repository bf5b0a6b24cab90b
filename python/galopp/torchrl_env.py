"""TorchRL front end: E galopp environments as one batched ``torchrl.envs.EnvBase``.

Pinned: torchrl 0.15.0 with tensordict 0.15.7, the release made for torch 2.11 (its import
warns that torch < 2.13 support ends in torchrl 0.17; the pin is unaffected). Its
synchronous collector is ``torchrl.collectors.Collector`` (SyncDataCollector before 0.15).

``GaloppEnv(config, num_envs, device="cpu" | "cuda", seed=0)`` has batch_size [E] and one
agent group, "agents" (batch [E, N], agents in galopp's order: anchors 0..K-1 first).
Its keys, specs and dtypes (g = 2 * sensing_range + 1):

  ("agents", "observation")  float32 [E, N, 2, g, g]  Bounded(-1, 1): local map, mini-map
  ("agents", "state")        float32 [E, N, 6]        Unbounded: Kalman mean and covariance (raw)
  ("agents", "adjacency")    uint8   [E, N, N]        Bounded(0, 1): the communication graph
                                                      (row i: agent i's neighbours, no self loops)
  ("agents", "localized")    uint8   [E, N, 1]        Bounded(0, 1)
  ("agents", "action")       int64   [E, N]           Categorical(5): an index, 0 stay, 1 up, 2 down,
                                                      3 left, 4 right (TorchRL's categorical
                                                      convention, what its Categorical distribution
                                                      samples; not one-hot)
  ("agents", "reward")       float32 [E, N, 1]        Bounded(-rmax * free cells, 0): the team reward,
                                                      the same for every agent
  "done", "terminated", "truncated"  bool [E, 1]     episodes end only by the time limit T: done ==
                                                      truncated, terminated is always False

adjacency and localized describe the group (its graph and who is localized), so they sit
in the group with the per-agent keys rather than at the root. For GAE over the per-agent
reward, expand done/terminated to [E, N, 1] as TorchRL's multi-agent tutorials do (see
examples/torchrl_mappo.py).

Episodes and resets. The C++ VecEnv resets an env by itself at t == T (the finished
episode's last observation kept in final_*), so its regular buffers already hold the first
observation of the next episode when TorchRL asks for the reset. Every env starts in
lock-step: all truncate together every T steps, GaloppEnv counts the steps on the host and
knows, without reading the device, that the T-th step returns the final_* buffers as the
("next", ...) observations. ``_reset`` takes TorchRL's "_reset" mask ([E] or [E, 1] bool):
  - no mask, or an all-True one: every env starts a new episode (nothing to do for an env
    whose buffers already hold a fresh one: right after its truncation, a reset or a seed);
  - an all-False mask: nothing is reset;
  - a mask that selects some envs: those start their next episode (``VecEnv.reset(mask)``,
    on the device), the others go on. Episodes then end at different steps, and each step
    returns, per env, the final_* buffers where it truncated and the regular ones elsewhere,
    merged on the device (``torch.where`` into buffers the wrapper owns) until an all-True
    reset brings every env back to the start of an episode. An env the mask selects right
    after its own truncation is not reset again (its new episode has just started).
Reading the mask costs one host read per reset (TorchRL's collectors read the done flags on
the host before each reset anyway); a step reads nothing back.

Zero copies. With ``zero_copy=True`` every tensor of the TensorDicts returned by reset and
step is one of the env's buffers or a view of it (reward: an expanded view of the [E]
team reward; done: a bool view of the uint8 done buffer; terminated: a constant False
tensor the wrapper owns; after a partial reset, a step's merged observations are buffers the
wrapper owns, rewritten by every step). The next step overwrites them in place, so the data is only
valid until then, and the root ("agents", "observation") of a stepped TensorDict already
holds the new observation. That suits loops that consume each step before the next (the
bench, a hand-written learner); it does not suit TorchRL's ``rollout()`` and collectors,
which keep every step's TensorDict and stack them at the end (with live views every step
would read as the last one). The default, ``zero_copy=False``, therefore clones each
output once per step (a device-to-device copy; TorchRL's own IsaacLab wrapper clones
Isaac's in-place buffers the same way). In both modes a step on CUDA issues no host-device
copy and no synchronisation: actions are read in place (int32 [E, N] as they are, int64
saturated to the int32 range and narrowed into the env's own int32 action buffer by two
device ops into buffers allocated once).

Errors. Bad actions (out of range, wrong shape, dtype or device) raise the C++ ValueError
/ TypeError, prefixed with "GaloppEnv.step: ", and change nothing. Seeds (the constructor's,
``set_seed``) are integers in 0..2**64 - 1 (the C++ VecEnv's uint64), else a TypeError or
ValueError naming the seed; ``step`` and ``reset`` after ``close()`` raise RuntimeError. On CUDA the range check runs on the device: the envs that
received an out-of-range action are not stepped and the error is raised (with the C++
message) by the next ``reset`` or by ``check_errors()``; the reset then restarts every env
so that episodes are in lock-step again.
"""
from __future__ import annotations


import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from . import _galopp
from .seeds import check_seed

# Not imported from gym_env, which would make gymnasium a dependency of the TorchRL front end.
NUM_ACTIONS = 5
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def _config(config, overrides):
    if config is None:
        return _galopp.EnvConfig(**overrides)
    if isinstance(config, dict):
        return _galopp.EnvConfig.from_dict({**config, **overrides})
    if overrides:
        raise ValueError("pass either an EnvConfig or keyword overrides, not both")
    return config


class GaloppEnv(EnvBase):
    """E galopp environments as one TorchRL env (see the module docstring)."""

    def __init__(self, config=None, num_envs=64, device="cpu", seed=0, num_threads=0, zero_copy=False, **overrides):
        self._galopp_config = _config(config, overrides)
        self._galopp_threads = num_threads
        self._zero_copy = bool(zero_copy)
        self._galopp_seed = check_seed(seed, "GaloppEnv")
        self._galopp_num_envs = int(num_envs)
        self._make_vecenv(device)
        super().__init__(device=self.vecenv.device, batch_size=torch.Size([self.vecenv.num_envs]))
        self._make_specs()
        self.is_closed = False  # EnvBase starts it True (for envs started later); close() sets it

    # ---- construction ------------------------------------------------------------------

    def _make_vecenv(self, device):
        # Building a VecEnv resets it: t = 0, episode 0 of every env drawn from the seed.
        self.vecenv = _galopp.VecEnv(self._galopp_config, self._galopp_num_envs, str(device), self._galopp_seed,
                                     self._galopp_threads)
        v = self.vecenv
        self._E, self._N, self._T = v.num_envs, v.num_agents, v.episode_length
        self._episode_t = 0  # steps of the running episode while every env is in lock-step
        self._lockstep = True  # False after a partial reset, until an all-True one
        self._merged = None  # per-env choice of final_* or regular outputs (allocated on the first partial reset)
        b = v.buffers()
        self._vec_buffers = b
        self._action_buffer = v.actions  # int32 [E, N], the env's own action buffer
        self._action_int64 = torch.zeros_like(v.actions, dtype=torch.int64)  # int64 actions, saturated
        E, N = self._E, self._N
        # Views with TorchRL's shapes and dtypes, made once (no allocation per step).
        self._views = {
            "observation": b["obs"],
            "state": b["state"],
            "adjacency": b["adjacency"],
            "localized": b["localized"].view(E, N, 1),
            "reward": b["reward"].view(E, 1, 1).expand(E, N, 1),
            "done": b["done"].view(torch.bool).view(E, 1),
        }
        self._final_views = {
            "observation": b["final_obs"],
            "state": b["final_state"],
            "adjacency": b["final_adjacency"],
            "localized": b["final_localized"].view(E, N, 1),
        }
        self._false = torch.zeros((E, 1), dtype=torch.bool, device=b["obs"].device)

    def _make_specs(self):
        v = self.vecenv
        E, N, g = self._E, self._N, v.window
        cfg = self._galopp_config.to_dict()
        reward_low = -float(cfg["rmax"]) * v.max_free_cells
        dev = self.device
        agents = lambda **specs: Composite(specs, shape=(E, N), device=dev)  # noqa: E731
        self.observation_spec = Composite(
            agents=agents(
                observation=Bounded(-1.0, 1.0, shape=(E, N, 2, g, g), dtype=torch.float32, device=dev),
                state=Unbounded(shape=(E, N, 6), dtype=torch.float32, device=dev),
                adjacency=Bounded(0, 1, shape=(E, N, N), dtype=torch.uint8, device=dev),
                localized=Bounded(0, 1, shape=(E, N, 1), dtype=torch.uint8, device=dev),
            ),
            shape=(E,),
            device=dev,
        )
        self.action_spec = Composite(
            agents=agents(action=Categorical(NUM_ACTIONS, shape=(E, N), dtype=torch.int64, device=dev)),
            shape=(E,),
            device=dev,
        )
        self.reward_spec = Composite(
            agents=agents(reward=Bounded(reward_low, 0.0, shape=(E, N, 1), dtype=torch.float32, device=dev)),
            shape=(E,),
            device=dev,
        )
        flag = lambda: Categorical(2, shape=(E, 1), dtype=torch.bool, device=dev)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(E,), device=dev)

    # ---- TorchRL interface ---------------------------------------------------------------

    def _out(self, views, with_reward_done):
        E, N = self._E, self._N
        agents = {k: views[k] for k in ("observation", "state", "adjacency", "localized")}
        if with_reward_done:
            agents["reward"] = self._views["reward"]
            done = self._views["done"]
            flags = {"done": done, "truncated": done, "terminated": self._false}
        else:  # a reset: a new episode is not done
            flags = {"done": self._false, "truncated": self._false, "terminated": self._false}
        if not self._zero_copy:
            agents = {k: x.clone() for k, x in agents.items()}
            flags = {k: x.clone() for k, x in flags.items()}
        group = TensorDict(agents, batch_size=(E, N), device=self.device)
        return TensorDict({"agents": group, **flags}, batch_size=(E,), device=self.device)

    def _check_open(self, method):
        if self.is_closed:
            raise RuntimeError(f"GaloppEnv.{method}: the env is closed (close() was called); make a new one")

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._check_open("step")
        action = tensordict.get(("agents", "action"))
        try:
            if action.dtype == torch.int64 and action.shape == (self._E, self._N) and action.device == self.device:
                # Narrowed into the env's own int32 buffer (values outside int32 saturate, so the
                # C++ range check still sees them as out of range).
                torch.clamp(action, _INT32_MIN, _INT32_MAX, out=self._action_int64)
                self._action_buffer.copy_(self._action_int64)
                self.vecenv.step_inplace()
            elif action.dtype == torch.int64:
                self.vecenv.step(action.to(torch.int32))  # wrong shape or device: the C++ error
            else:
                self.vecenv.step(action)  # int32: read in place; any other dtype: the C++ TypeError
        except (TypeError, ValueError) as e:  # the C++ check (raised before anything changed)
            raise type(e)(f"GaloppEnv.step: {e}") from e
        if not self._lockstep:
            return self._out(self._merge_finished(), with_reward_done=True)
        self._episode_t += 1
        if self._episode_t == self._T:  # every env truncates at this step (lock-step episodes)
            self._episode_t = 0
            return self._out(self._final_views, with_reward_done=True)
        return self._out(self._views, with_reward_done=True)

    def _merge_finished(self):
        # Where an env truncated at this step its final_* buffers, elsewhere the regular ones.
        done = self._vec_buffers["done"].view(torch.bool)
        for key, out in self._merged.items():
            torch.where(done.view((self._E,) + (1,) * (out.dim() - 1)), self._final_views[key], self._views[key],
                        out=out)
        return self._merged

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self._check_open("reset")
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        if mask is not None:
            if mask.numel() != self._E or mask.shape[0] != self._E:
                raise ValueError(f"GaloppEnv: '_reset' mask of shape {list(mask.shape)}, expected [{self._E}] or "
                                 f"[{self._E}, 1]")
            mask = mask.reshape(self._E).to(device=self.device, dtype=torch.bool)
            selected = int(mask.sum())  # reset only: reads the mask on the host
            if selected == 0:
                return self._out(self._views, with_reward_done=False)
            if selected == self._E:
                mask = None
        try:
            self.vecenv.check_errors()  # CUDA: an invalid action recorded on the device
        except ValueError:
            self.vecenv.reset()  # the envs that were not stepped are back in lock-step
            self._episode_t, self._lockstep = 0, True
            raise
        if self._lockstep:
            if self._episode_t == 0:
                pass  # every env already holds a fresh episode (after T steps, a reset or a seed)
            elif mask is None:
                self.vecenv.reset()
                self._episode_t = 0
            else:
                self.vecenv.reset(mask)
                self._start_partial_episodes()
        else:
            # An env holds a fresh episode when its t is 0 (reset) or it truncated at the last step.
            b = self._vec_buffers
            fresh = (b["t"] == 0) | b["done"].view(torch.bool)
            selected = ~fresh if mask is None else mask & ~fresh
            self.vecenv.reset(selected)
            if mask is None:  # every env is at the start of an episode again
                self._episode_t, self._lockstep = 0, True
        return self._out(self._views, with_reward_done=False)

    def _start_partial_episodes(self):
        self._lockstep = False
        if self._merged is None:
            self._merged = {key: torch.empty_like(view) for key, view in self._final_views.items()}

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            return
        self._galopp_seed = check_seed(seed, "GaloppEnv.set_seed")
        self._make_vecenv(self.device)

    # ---- galopp ----------------------------------------------------------------------------

    def check_errors(self):
        """CUDA: raise (with the C++ message) an out-of-range action found on the device. Synchronizes."""
        self.vecenv.check_errors()

    @property
    def zero_copy(self):
        return self._zero_copy

    @property
    def num_envs(self):
        return self._E

    @property
    def num_agents(self):
        return self._N

    @property
    def galopp_config(self):
        """The EnvConfig of the wrapped VecEnv."""
        return self._galopp_config
