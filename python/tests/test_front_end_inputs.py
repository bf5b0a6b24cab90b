"""Bad inputs to the Python front ends (gymnasium, PettingZoo, TorchRL): each is refused with
a message naming the front end, the value and the expected range, and changes nothing.
One test per row of docs/RELIABILITY.md's "Python front ends" table.

Run from the build tree: PYTHONPATH=build/python:python python3 -m pytest python/tests
"""
import re

import numpy as np
import pytest
import torch
from gymnasium.error import ClosedEnvironmentError

import galopp
from galopp.gym_env import GaloppEnv, GaloppVectorEnv
from galopp.pettingzoo_env import GaloppParallelEnv

SMALL = dict(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, comm_range=8, episode_length=20)
E, N = 2, 2
UINT64_MAX = 2**64 - 1


def vector_env(**kw):
    return GaloppVectorEnv(E, num_threads=1, **SMALL, **kw)


def positions(env):
    return env._env.buffer("position").clone()


# ---- gymnasium ---------------------------------------------------------------------------


def test_gym_non_integer_actions_are_refused():
    venv = vector_env()
    venv.reset(seed=1)
    before = positions(venv)
    with pytest.raises(TypeError, match=r"GaloppVectorEnv\.step: action 2\.7 for env 0 agent 1 is not an integer "
                                        r"in 0\.\.4"):
        venv.step([[1, 2.7], [0.2, 3]])  # cast to [[1, 2], [0, 3]] before the check
    # Integer-valued floats and bools are refused too: not in MultiDiscrete, refused by the C++.
    with pytest.raises(TypeError, match=r"action 2\.0 for env 0 agent 0 is not an integer in 0\.\.4 \(float32"):
        venv.step(np.full((E, N), 2.0, dtype=np.float32))
    with pytest.raises(TypeError, match=r"action True for env 0 agent 0 is not an integer in 0\.\.4 \(bool"):
        venv.step(np.ones((E, N), dtype=bool))
    with pytest.raises(TypeError, match=r"action 1\.5 for env 1 agent 0 .*\(torch\.float64"):
        venv.step(torch.tensor([[1, 1], [1.5, 1]], dtype=torch.float64))
    assert torch.equal(positions(venv), before)
    env = GaloppEnv(**SMALL)
    env.reset(seed=1)
    with pytest.raises(TypeError, match=r"GaloppEnv\.step: action 2\.7 for agent 0 is not an integer in 0\.\.4"):
        env.step([2.7, 0.2])


def test_gym_scalar_action_is_refused_not_broadcast():
    venv = vector_env()
    venv.reset(seed=1)
    before = positions(venv)
    with pytest.raises(ValueError, match=r"GaloppVectorEnv\.step: actions 1 is a scalar, expected shape \(2, 2\): "
                                         r"one integer in 0\.\.4 per env and agent"):
        venv.step(1)  # broadcast to every agent of every env before the check
    with pytest.raises(ValueError, match=r"is a scalar"):
        venv.step(np.int64(3))
    assert torch.equal(positions(venv), before)
    env = GaloppEnv(**SMALL)
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"GaloppEnv\.step: action 1 is a scalar, expected shape \(2,\)"):
        env.step(1)


@pytest.mark.parametrize("shape", [(3, N), (E,), (E, N + 1), (E * N,), (1, E, N)])
def test_gym_wrong_action_count_names_the_expected_shape(shape):
    venv = vector_env()
    venv.reset(seed=1)
    before = positions(venv)
    expected = rf"GaloppVectorEnv\.step: actions of shape \({', '.join(map(str, shape))},?\), expected shape \(2, 2\)"
    with pytest.raises(ValueError, match=expected):  # torch's broadcast message, or the C++ one, before
        venv.step(np.ones(shape, dtype=np.int64))
    assert torch.equal(positions(venv), before)
    with pytest.raises(ValueError, match=r"GaloppVectorEnv\.step: actions \[\[1, 2\], \[3\]\] is not an array"):
        venv.step([[1, 2], [3]])
    env = GaloppEnv(**SMALL)
    env.reset(seed=1)
    with pytest.raises(ValueError, match=r"GaloppEnv\.step: action of shape \(3,\), expected shape \(2,\): one "
                                         r"integer in 0\.\.4 per agent"):
        env.step([1, 2, 3])


@pytest.mark.parametrize("value", [5, -1, 2**32 + 1, 2**40])
def test_gym_out_of_range_actions_name_env_agent_and_range(value):
    venv = vector_env()
    venv.reset(seed=1)
    before = positions(venv)
    a = np.zeros((E, N), dtype=np.int64)
    a[1, 0] = value  # 2**32 + 1 ran as 1 (up) and 2**40 as 0 (stay): int32 cast before the check
    with pytest.raises(ValueError, match=rf"GaloppVectorEnv\.step: action {value} for env 1 agent 0 is not an "
                                         r"integer in 0\.\.4"):
        venv.step(a)
    assert torch.equal(positions(venv), before)
    env = GaloppEnv(**SMALL)
    env.reset(seed=1)
    with pytest.raises(ValueError, match=rf"GaloppEnv\.step: action {value} for agent 1 is not an integer in 0\.\.4"):
        env.step(np.array([0, value], dtype=np.int64))


def test_gym_integer_actions_of_any_integer_type_step_as_the_vecenv():
    ref = galopp.VecEnv(galopp.EnvConfig(**SMALL), E, "cpu", 3, 1)
    venv = vector_env(seed=3)
    rows = [[1, 2], [3, 4]]
    for actions in (rows, np.array(rows, dtype=np.int8), np.array(rows, dtype=np.uint64), torch.tensor(rows),
                    torch.tensor(rows, dtype=torch.int32), np.array(rows, dtype=object)):
        obs, *_ = venv.step(actions)
        b = ref.step(torch.tensor(rows, dtype=torch.int32))
        assert np.array_equal(obs["obs"], b["obs"].numpy()), type(actions)


def test_gym_step_and_reset_after_close_raise():
    venv = vector_env()
    venv.reset(seed=1)
    venv.close()
    with pytest.raises(ClosedEnvironmentError, match=r"GaloppVectorEnv\.step: the env is closed"):
        venv.step(np.zeros((E, N), dtype=np.int64))
    with pytest.raises(ClosedEnvironmentError, match=r"GaloppVectorEnv\.reset: the env is closed"):
        venv.reset()
    env = GaloppEnv(**SMALL)
    env.reset(seed=1)
    env.close()
    with pytest.raises(ClosedEnvironmentError, match=r"GaloppEnv\.step: the env is closed"):
        env.step([0, 0])
    with pytest.raises(ClosedEnvironmentError, match=r"GaloppEnv\.reset: the env is closed"):
        env.reset(seed=2)


SEED_RANGE = r"is not an integer in 0\.\.18446744073709551615 \(the C\+\+ VecEnv's uint64 seed\)"
BAD_SEEDS = [(-1, ValueError), (2**64, ValueError), (2.5, TypeError), (True, TypeError), ([1, 2], TypeError),
             ("3", TypeError)]


@pytest.mark.parametrize("seed, error", BAD_SEEDS)
def test_gym_seeds_are_validated(seed, error):
    needle = rf"seed {re.escape(repr(seed))} {SEED_RANGE}"
    with pytest.raises(error, match=r"GaloppVectorEnv: " + needle):
        vector_env(seed=seed)  # 2.5 ran as seed 2
    venv = vector_env()
    with pytest.raises(error, match=r"GaloppVectorEnv\.reset: " + needle):
        venv.reset(seed=seed)
    with pytest.raises(error, match=r"GaloppEnv\.reset: " + needle):
        GaloppEnv(**SMALL).reset(seed=seed)
    # The ends of the range and numpy integers are accepted.
    venv.reset(seed=UINT64_MAX)
    venv.reset(seed=np.uint64(UINT64_MAX))
    GaloppEnv(**SMALL).reset(seed=np.int32(0))


# ---- PettingZoo --------------------------------------------------------------------------


def parallel_env():
    env = GaloppParallelEnv(**SMALL)
    env.reset(seed=1)
    return env


def test_pettingzoo_missing_agent_is_refused():
    env = parallel_env()
    before = positions(env)
    with pytest.raises(ValueError, match=r"GaloppParallelEnv\.step: no action for auxiliary_0 \(expected one action "
                                         r"for each of anchor_0, auxiliary_0\)"):
        env.step({"anchor_0": 1})  # auxiliary_0 moved "stay" before
    with pytest.raises(ValueError, match=r"no action for anchor_0, auxiliary_0"):
        env.step({})
    with pytest.raises(TypeError, match=r"GaloppParallelEnv\.step: actions \[1, 2\] are not a dict"):
        env.step([1, 2])
    assert torch.equal(positions(env), before)


def test_pettingzoo_unknown_agent_is_refused():
    env = parallel_env()
    before = positions(env)
    with pytest.raises(ValueError, match=r"GaloppParallelEnv\.step: unknown agents 'auxiliary_1' \(expected one "
                                         r"action for each of anchor_0, auxiliary_0\)"):
        env.step({"anchor_0": 1, "auxiliary_0": 2, "auxiliary_1": 3})  # ignored before
    with pytest.raises(ValueError, match=r"no action for auxiliary_0; unknown agents 'auxiliary0'"):
        env.step({"anchor_0": 1, "auxiliary0": 2})
    assert torch.equal(positions(env), before)


@pytest.mark.parametrize(
    "value, error, needle",
    [
        (2.7, TypeError, r"action 2\.7 for auxiliary_0 is not an integer in 0\.\.4"),  # ran as 2
        (np.float32(3.0), TypeError, r"action 3\.0 for auxiliary_0 is not an integer in 0\.\.4"),  # ran as 3
        (True, TypeError, r"action True for auxiliary_0 is not an integer in 0\.\.4"),  # ran as 1
        (7, ValueError, r"action 7 for auxiliary_0 is not an integer in 0\.\.4"),  # the C++ message
        (-1, ValueError, r"action -1 for auxiliary_0 is not an integer in 0\.\.4"),
        (2**40, ValueError, r"action 1099511627776 for auxiliary_0 is not an integer in 0\.\.4"),
        (np.array([1, 2]), ValueError, r"the action for auxiliary_0 of shape \(2,\), expected a scalar"),
    ],
)
def test_pettingzoo_non_integer_or_out_of_range_actions_are_refused(value, error, needle):
    env = parallel_env()
    before = positions(env)
    with pytest.raises(error, match=r"GaloppParallelEnv\.step: " + needle):
        env.step({"anchor_0": 1, "auxiliary_0": value})
    assert torch.equal(positions(env), before)
    # Integers of any integer type are accepted.
    env.step({"anchor_0": np.int8(1), "auxiliary_0": torch.tensor(2)})


def test_pettingzoo_step_and_reset_after_close_raise():
    env = parallel_env()
    env.close()
    with pytest.raises(ClosedEnvironmentError, match=r"GaloppParallelEnv\.step: the env is closed"):
        env.step({"anchor_0": 0, "auxiliary_0": 0})
    with pytest.raises(ClosedEnvironmentError, match=r"GaloppParallelEnv\.reset: the env is closed"):
        env.reset()


@pytest.mark.parametrize("seed, error", BAD_SEEDS)
def test_pettingzoo_seeds_are_validated(seed, error):
    env = GaloppParallelEnv(**SMALL)
    with pytest.raises(error, match=r"GaloppParallelEnv\.reset: seed .* " + SEED_RANGE):
        env.reset(seed=seed)
    env.reset(seed=UINT64_MAX)


# ---- TorchRL -----------------------------------------------------------------------------


def torchrl_env(**kw):
    pytest.importorskip("torchrl", reason="torchrl is not installed (scripts/install_deps.sh installs it)")
    from galopp.torchrl_env import GaloppEnv as TorchRLEnv

    return TorchRLEnv(galopp.EnvConfig(**SMALL), num_envs=E, device="cpu", num_threads=1, **kw)


def action_td(env, actions):
    from tensordict import TensorDict

    return TensorDict({"agents": TensorDict({"action": actions}, batch_size=(E, N))}, batch_size=(E,))


def test_torchrl_step_and_reset_after_close_raise():
    env = torchrl_env()
    env.reset()
    env.step(action_td(env, torch.zeros((E, N), dtype=torch.int64)))
    env.close()
    with pytest.raises(RuntimeError, match=r"GaloppEnv\.step: the env is closed"):
        env.step(action_td(env, torch.zeros((E, N), dtype=torch.int64)))
    with pytest.raises(RuntimeError, match=r"GaloppEnv\.reset: the env is closed"):
        env.reset()


@pytest.mark.parametrize("seed, error", BAD_SEEDS)
def test_torchrl_seeds_are_validated(seed, error):
    with pytest.raises(error, match=r"GaloppEnv: seed .* " + SEED_RANGE):
        torchrl_env(seed=seed)  # 2.5 ran as seed 2, -1 raised pybind11's argument list
    env = torchrl_env()
    with pytest.raises(error, match=r"GaloppEnv\.set_seed: seed .* " + SEED_RANGE):
        env.set_seed(seed)
    env.set_seed(UINT64_MAX)


@pytest.mark.parametrize(
    "actions, error, needle",
    [
        (torch.full((E, N), 7, dtype=torch.int64), ValueError, "action 7 of env 0, agent 0 is out of range"),
        (torch.full((E, N), 2.7), TypeError, "actions dtype is Float, expected int32"),
        (torch.zeros((E, N, 2), dtype=torch.int64), ValueError, r"actions shape is \[2, 2, 2\], expected \[2, 2\]"),
    ],
)
def test_torchrl_bad_actions_name_the_front_end(actions, error, needle):
    env = torchrl_env()
    env.reset()
    with pytest.raises(error, match=r"^GaloppEnv\.step: .*" + needle):
        env.step(action_td(env, actions))
