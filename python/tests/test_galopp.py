"""pytest suite of the Python module: zero-copy buffers, errors, agreement with the C++ CLI,
the gymnasium and PettingZoo front ends, the trainer and the examples.

Run from the build tree: PYTHONPATH=build/python python3 -m pytest python/tests
(GALOPP_CLI names the galopp binary; default: next to the package, build/galopp).
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

import galopp

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
CLI = os.environ.get("GALOPP_CLI", os.path.join(os.path.dirname(os.path.dirname(galopp.__file__)), "..", "galopp"))
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def small(**kw):
    base = dict(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, comm_range=8, episode_length=30)
    base.update(kw)
    return galopp.EnvConfig(**base)


def test_config_from_kwargs_dict_and_yaml(tmp_path):
    c = galopp.EnvConfig(num_agents=5, num_anchors=1, line_of_sight=False, comm_range=7.5)
    d = c.to_dict()
    assert d["num_agents"] == "5" and d["line_of_sight"] == "false" and d["comm_range"] == "7.5"
    assert galopp.EnvConfig.from_dict({"map": "two_room"}).to_dict()["map"] == "two_room"
    p = tmp_path / "c.yaml"
    p.write_text("env:\n  map: four_room\n  spawn: uniform\n")
    assert galopp.EnvConfig.from_yaml(str(p)).to_dict()["spawn"] == "uniform"


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(num_agentz=3), "num_agentz"),
        (dict(comm_range=-1), "comm_range"),
        (dict(num_agents=3, num_anchors=4), "num_anchors"),
        (dict(map_sharing="shared"), "map_sharing"),
    ],
)
def test_config_errors_are_value_errors_with_the_cpp_message(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        galopp.EnvConfig(**kwargs)


def test_config_value_of_wrong_type_is_a_type_error():
    with pytest.raises(TypeError):
        galopp.EnvConfig(num_agents=[1, 2])


@pytest.mark.parametrize("device", DEVICES)
def test_buffers_are_zero_copy_and_writes_are_seen(device):
    env = galopp.VecEnv(small(), 4, device=device, seed=3)
    b1 = env.reset()
    a = env.baseline_actions("rs")
    b2 = env.step(a)
    for name in ("obs", "state", "adjacency", "reward", "penalty", "agent_maps", "actions"):
        assert b1[name].data_ptr() == b2[name].data_ptr() == env.buffer(name).data_ptr(), name
    assert env.actions.data_ptr() == env.buffer("actions").data_ptr()
    # A write through Python is what the next step reads: actions ...
    pos = env.buffer("position").clone()
    env.actions.fill_(0)  # stay
    env.step_inplace()
    assert torch.equal(env.buffer("position"), pos)
    # ... and state: push the ground truth to the cap, the next step's reward sees it.
    env.buffer("penalty").fill_(-1000.0)
    env.buffer("penalty").clamp_(min=-400.0)
    env.step_inplace()
    assert env.reward.min().item() < -400.0 * 50
    assert env.obs.device.type == device


@pytest.mark.parametrize("device", DEVICES)
def test_bad_inputs_raise_and_leave_the_env_usable(device):
    env = galopp.VecEnv(small(), 3, device=device, seed=1)
    before = {k: v.clone() for k, v in env.buffers().items()}
    with pytest.raises(TypeError, match="int32"):
        env.step(torch.zeros((3, 2), dtype=torch.int64, device=device))
    with pytest.raises(ValueError, match=r"\[3, 2\]"):
        env.step(torch.zeros((2, 2), dtype=torch.int32, device=device))
    other = "cpu" if device == "cuda" else ("cuda" if "cuda" in DEVICES else None)
    if other:
        with pytest.raises(ValueError, match="actions are on " + other):
            env.step(torch.zeros((3, 2), dtype=torch.int32, device=other))
    bad = torch.zeros((3, 2), dtype=torch.int32, device=device)
    bad[1, 1] = 9
    with pytest.raises(ValueError, match="action 9 of env 1, agent 1"):
        # CPU: checked before stepping; CUDA: recorded on the device (no sync in step) and
        # raised at the next check; the env with the bad action is not stepped.
        env.step(bad)
        env.check_errors()
    if device == "cpu":
        for k, v in env.buffers().items():
            assert torch.equal(v, before[k]), k
    else:
        assert torch.equal(env.buffer("position")[1], before["position"][1])
        env.check_errors()  # cleared
    with pytest.raises(ValueError, match="device"):
        galopp.VecEnv(small(), 1, device="tpu")
    with pytest.raises(ValueError, match="rs, rsec or gs"):
        env.baseline_actions("greedy")
    with pytest.raises(ValueError, match="g = 31"):
        galopp.VecEnv(galopp.EnvConfig(sensing_range=15), 1)
    env.step(torch.zeros((3, 2), dtype=torch.int32, device=device))  # still usable
    env.check_errors()


@pytest.mark.skipif(not os.path.exists(CLI), reason="galopp CLI not built next to the package")
@pytest.mark.parametrize("device", DEVICES)
def test_evaluate_is_bit_identical_to_the_cli(tmp_path, device):
    # The CLI evaluates on the CPU; on CUDA the Python side must still agree bit for bit.
    out = tmp_path / "eval.json"
    subprocess.run(
        [CLI, "eval", "--policy", "gs", "--policy", "rsec", "--episodes", "6", "--seed", "4", "--quiet",
         "--set", "episode_length=80", "--set", "map=two_room", "--json", str(out)],
        check=True, capture_output=True)
    cli = {r["policy"]: r for r in json.loads(out.read_text())["results"]}
    cfg = galopp.EnvConfig(map="two_room", episode_length=80)
    for name in ("gs", "rsec"):
        py = galopp.evaluate(cfg, name, episodes=6, seed=4, device=device)
        assert py["episode_return"][0] == cli[name]["episode_return"]["mean"]
        assert py["episode_return"][1] == cli[name]["episode_return"]["std"]
        assert py["disconnection_pct"][0] == cli[name]["disconnection_pct"]["mean"]


@pytest.mark.parametrize("device", DEVICES)
def test_render_is_an_rgb_image(device):
    env = galopp.VecEnv(small(), 2, device=device, seed=0)
    img = env.render(1, 4).numpy()
    assert img.shape == (60, 60, 3) and img.dtype == np.uint8
    assert img.max() > img.min()
    with pytest.raises(ValueError, match="env_index"):
        env.render(5)


def test_pettingzoo_parallel_api():
    from pettingzoo.test import parallel_api_test

    from galopp.pettingzoo_env import GaloppParallelEnv

    env = GaloppParallelEnv(map="small_room", num_agents=3, num_anchors=1, sensing_range=5, episode_length=40)
    assert env.possible_agents == ["anchor_0", "auxiliary_0", "auxiliary_1"]
    parallel_api_test(env, num_cycles=120)


@pytest.mark.parametrize("device", DEVICES)
def test_gymnasium_env_checker_and_vector_env(device):
    from gymnasium.utils.env_checker import check_env

    from galopp.gym_env import GaloppEnv, GaloppVectorEnv

    check_env(GaloppEnv(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, episode_length=25))
    venv = GaloppVectorEnv(4, map="small_room", num_agents=2, num_anchors=1, sensing_range=5, episode_length=10,
                          device=device)
    obs, _ = venv.reset(seed=1)
    assert obs["obs"].shape == (4, 2, 2, 11, 11)
    for t in range(10):
        obs, rew, term, trunc, info = venv.step(venv.action_space.sample())
    assert trunc.all() and not term.any() and "final_obs" in info
    assert rew.shape == (4,) and obs["state"].shape == (4, 2, 6)


@pytest.mark.parametrize("device", DEVICES)
def test_trainer_from_python_save_load_act(tmp_path, device):
    cfg = small(episode_length=20)
    t = galopp.Trainer(cfg, {"num_envs": 4, "rollout_steps": 10, "total_env_steps": 400, "device": device,
                             "run_dir": str(tmp_path / "run")})
    logs = [t.update() for _ in range(4)]
    assert logs[-1]["env_steps"] == 160 and logs[1]["episode_return"] is not None
    for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac", "explained_variance"):
        assert np.isfinite(logs[-1][k]), k
    t.save(str(tmp_path / "ckpt.pt"))
    t.export_policy(str(tmp_path / "policy.pt"))
    pol = galopp.load_policy(str(tmp_path / "policy.pt"), device=device)
    assert pol.num_agents == 2 and pol.window == 11
    env = galopp.VecEnv(cfg, 3, device=device, seed=2)
    a = pol.act(env)
    assert a.dtype == torch.int32 and a.shape == (3, 2) and int(a.min()) >= 0 and int(a.max()) <= 4
    assert a.device.type == device
    m = galopp.evaluate(cfg, pol, episodes=4, sampled=True, device=device)
    assert m["policy"] == "galopp-sampled" and m["episodes"] == 4


def test_examples_run(tmp_path):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    subprocess.run([sys.executable, os.path.join(ROOT, "examples", "render_episode.py"), "--steps", "40",
                    "--out", str(tmp_path / "ep.png")], check=True, env=env, capture_output=True)
    assert (tmp_path / "ep.png").stat().st_size > 1000
    subprocess.run([sys.executable, os.path.join(ROOT, "examples", "train_quick.py"), "--steps", "6400",
                    "--envs", "16", "--out", str(tmp_path / "curve.png")], check=True, env=env, capture_output=True)
    assert (tmp_path / "curve.png").stat().st_size > 1000
