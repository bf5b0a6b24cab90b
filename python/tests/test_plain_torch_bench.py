"""bench/plain_torch_mappo.py, the plain PyTorch trainer that bench/trainer_vs_torch.py times
against `galopp train`: it trains on the CPU, and its network is galopp's (the same parameter
names, shapes and count; with galopp's parameters loaded, the same argmax actions).

Run from the build tree: PYTHONPATH=build/python python3 -m pytest python/tests/test_plain_torch_bench.py
"""
import importlib
import json
import math
import os
import subprocess
import sys

import pytest
import torch

import galopp

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
PLAIN = os.path.join(ROOT, "bench", "plain_torch_mappo.py")
OPEN_ROOM = os.path.join(ROOT, "configs", "open_room.yaml")
# A small room, 3 agents (N > 2, so that an agent order or a transposed mix shows), a short
# episode, a short comm range (agents lose localization: the covariance inputs move).
SMALL = dict(map="small_room", num_agents=3, num_anchors=1, sensing_range=5, comm_range=3, episode_length=8)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny tensors: on a busy machine torch's OpenMP pool spends its time in spinning barriers
    (docs/TRAINING.md, "CPU threads")."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def plain_module():
    """bench/plain_torch_mappo.py as a module (bench/ on the import path, as a script run from there
    would have it)."""
    bench = os.path.dirname(PLAIN)
    if bench not in sys.path:
        sys.path.insert(0, bench)
    return importlib.import_module("plain_torch_mappo")


def test_plain_trainer_trains_on_the_cpu_and_reports_a_finite_rate(tmp_path):
    out = tmp_path / "plain.json"
    sets = [f"{k}={v}" for k, v in SMALL.items()] + ["hidden1=32", "hidden2=16", "num_threads=1"]
    cmd = [sys.executable, PLAIN, "--device", "cpu", "--config", OPEN_ROOM, "--envs", "8", "--rollout-steps", "4",
           "--epochs", "1", "--minibatches", "2", "--updates", "1", "--warmup", "1", "--json", str(out)]
    for kv in sets:
        cmd += ["--set", kv]
    # The package the test imports, for the subprocess too.
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(os.path.dirname(galopp.__file__)),
                                                        os.environ.get("PYTHONPATH", "")]), OMP_NUM_THREADS="1")
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "env-steps/s over 1 timed updates" in run.stdout
    doc = json.loads(out.read_text())
    assert math.isfinite(doc["env_steps_per_s"]) and doc["env_steps_per_s"] > 0
    assert [r["timed"] for r in doc["rows"]] == [False, True]
    # The config's cadence keys were overridden, the rest read from open_room.yaml.
    assert doc["train"]["num_envs"] == 8 and doc["train"]["rollout_steps"] == 4
    assert doc["train"]["stagger_episodes"] is True and doc["train"]["reward_tail_coef"] == 0.01
    last = doc["rows"][-1]
    assert all(math.isfinite(last[k]) for k in ("policy_loss", "value_loss", "entropy", "approx_kl", "grad_norm"))
    assert last["approx_kl"] > 0  # the second minibatch saw the first one's step


def galopp_parameters(env_cfg, train):
    """The named parameters of the network a galopp Trainer builds for these keys (CPU, untrained)."""
    keys = dict(num_envs=8, rollout_steps=4, device="cpu", num_threads=1, **train)
    return galopp.Trainer(env_cfg, keys).policy().parameters()


def test_plain_network_has_galopps_parameters_at_the_open_room_shape():
    plain = plain_module()
    env_cfg, hp, _ = plain.load_config(OPEN_ROOM, ["num_envs=8", "rollout_steps=4"])
    network_keys = ("actor_input", "actor_last_action", "action_mask", "hidden1", "hidden2", "shared_actor")
    theirs = galopp_parameters(env_cfg, {k: hp[k] for k in network_keys})
    net = plain.make_net(galopp.VecEnv(env_cfg, 1, "cpu", 1, 1), hp)
    mine = dict(net.named_parameters())
    assert {k: tuple(v.shape) for k, v in mine.items()} == {k: tuple(v.shape) for k, v in theirs.items()}
    count = sum(v.numel() for v in mine.values())
    assert count == sum(v.numel() for v in theirs.values())
    # actor_input concat (2 x 38) + the one-hot last action, 4 per-agent actors of 500-256-5.
    assert tuple(mine["agent1.weight"].shape) == (4, 2 * 38 + 5, 500)


@pytest.mark.parametrize("train", [
    {},  # the shipped network: concat, last action, blocked moves masked, per-agent actors
    dict(actor_input="gcn", actor_last_action=False, action_mask="none"),  # the paper's table
    dict(shared_actor=True),
], ids=["open_room", "paper_table", "shared_actor"])
def test_plain_network_with_galopps_parameters_takes_galopps_argmax_actions(train):
    """galopp's Policy.act (argmax) and the plain network's argmax on the same env states, for
    galopp's own initialization and for two random weight draws (one with the convolutions'
    weights zeroed, so that the state, graph and last-action paths decide). A mismatch counts
    only where galopp's action is not within float noise of the plain argmax."""
    plain = plain_module()
    env_cfg = galopp.EnvConfig(**SMALL)
    policy = galopp.Trainer(env_cfg, dict(num_envs=8, rollout_steps=4, device="cpu", num_threads=1, hidden1=32,
                                          hidden2=16, **train)).policy()
    params = policy.parameters()  # shared with the policy: writing them changes its network
    hp = dict(plain.TRAIN_DEFAULTS, hidden1=32, hidden2=16, **train)
    g = torch.Generator().manual_seed(0)
    draws = [{k: v.clone() for k, v in params.items()}]
    for zero_conv in (False, True):
        draw = {k: torch.randn(v.shape, generator=g) for k, v in params.items()}
        for k in ("conv1.weight", "conv2.weight", "conv3.weight") if zero_conv else ():
            draw[k].zero_()
        draws.append(draw)
    compared = 0
    for d, draw in enumerate(draws):
        with torch.no_grad():
            for k, v in params.items():
                v.copy_(draw[k])
        env = galopp.VecEnv(env_cfg, 32, "cpu", 3, 1)
        net = plain.make_net(env, hp)
        net.load_state_dict(draw)
        b = {k: env.buffer(k) for k in ("obs", "state", "adjacency", "done", "t", "actions")}
        for step in range(20):  # two and a half episodes: starts, finishes, last actions
            with torch.no_grad():
                last = b["actions"].masked_fill((b["done"].bool() | (b["t"] == 0)).unsqueeze(-1), 0)
                logits, _ = net(b["obs"], b["state"], b["adjacency"], last)
            theirs = policy.act(env).long()
            best = logits.max(-1).values
            gap = best - logits.gather(-1, theirs.unsqueeze(-1)).squeeze(-1)
            bad = (gap > 1e-4 * (1 + best.abs())).nonzero()
            assert bad.numel() == 0, (f"draw {d}, step {step}: env, agent {bad[0].tolist()} galopp chose "
                                      f"{theirs[tuple(bad[0])].item()}, the plain logits "
                                      f"{logits[tuple(bad[0])].tolist()}")
            compared += theirs.numel()
            env.step_inplace()
    assert compared == 3 * 20 * 32 * 3
