"""A run directory belongs to its run, and a policy to the env config it was trained for, from the
command line and from Python:

- `galopp train` into a run_dir that holds a run is refused (exit 2) unless `--resume` or
  `--overwrite`; `--overwrite` replaces the run, `--resume` without a checkpoint is an error and
  `--resume-or-start` starts fresh;
- `galopp eval` of a policy on another map, team or window is refused naming the keys, unless
  `--allow-config-mismatch`; `galopp.evaluate` likewise unless `allow_config_mismatch=True`;
- a map too large for memory is refused before anything is allocated, with the estimate.
"""
import os
import subprocess

import pytest

import galopp

CLI = os.environ.get("GALOPP_CLI", os.path.join(os.path.dirname(os.path.dirname(galopp.__file__)), "..", "galopp"))
ENV = ["--set", "map=small_room", "--set", "num_agents=2", "--set", "num_anchors=1", "--set", "sensing_range=5",
       "--set", "episode_length=20"]
TRAIN = ENV + ["--set", "num_envs=4", "--set", "rollout_steps=10", "--set", "epochs=1", "--set", "minibatches=1",
               "--set", "total_env_steps=80", "--set", "device=cpu", "--set", "num_threads=1",
               "--set", "tensorboard=off", "--no-eval", "--quiet"]

pytestmark = pytest.mark.skipif(not os.path.exists(CLI), reason="galopp CLI not built next to the package")


def galopp_cli(*args):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True, env=env, timeout=300)


def train(run_dir, *flags):
    return galopp_cli("train", "--set", f"run_dir={run_dir}", *TRAIN, *flags)


def test_a_run_dir_with_a_run_needs_resume_or_overwrite(tmp_path):
    run_dir = tmp_path / "run"
    assert train(run_dir).returncode == 0
    policy = (run_dir / "policy.pt").read_bytes()
    again = train(run_dir)
    assert again.returncode == 2, again.stderr
    assert f"run_dir {run_dir} holds a run" in again.stderr and "--overwrite" in again.stderr, again.stderr
    assert (run_dir / "policy.pt").read_bytes() == policy  # untouched
    replaced = train(run_dir, "--overwrite", "--set", "seed=5")
    assert replaced.returncode == 0, replaced.stderr
    assert "removed the run" in replaced.stderr
    assert (run_dir / "policy.pt").read_bytes() != policy  # another seed's run
    both = train(run_dir, "--overwrite", "--resume")
    assert both.returncode == 2 and "--overwrite" in both.stderr, both.stderr


def test_resume_without_a_checkpoint_is_an_error_unless_asked_to_start(tmp_path):
    run_dir = tmp_path / "empty"
    r = train(run_dir, "--resume")
    assert r.returncode == 2, r.stderr
    assert "no checkpoint.pt" in r.stderr and "--resume-or-start" in r.stderr, r.stderr
    assert not (run_dir / "progress.csv").exists()
    r = train(run_dir, "--resume-or-start")
    assert r.returncode == 0, r.stderr
    assert "starting a fresh run" in r.stderr and (run_dir / "policy.pt").exists()


def test_a_policy_is_evaluated_only_on_its_env_config_unless_allowed(tmp_path):
    run_dir = tmp_path / "run"
    assert train(run_dir).returncode == 0
    policy = run_dir / "policy.pt"
    base = ["eval", "--policy", "galopp", "--checkpoint", policy, "--episodes", "1", "--quiet"] + ENV
    same = galopp_cli(*base)
    assert same.returncode == 0, same.stderr
    other = galopp_cli(*base, "--set", "comm_range=9", "--set", "num_agents=3")
    assert other.returncode == 2, other.stderr
    for part in (f"policy {policy} was trained for another env config", "num_agents: 2 (trained) vs 3 (here)",
                 "comm_range", "--allow-config-mismatch"):
        assert part in other.stderr, other.stderr
    allowed = galopp_cli(*base, "--set", "comm_range=9", "--allow-config-mismatch")
    assert allowed.returncode == 0, allowed.stderr

    p = galopp.load_policy(str(policy))
    cfg = galopp.EnvConfig(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, episode_length=20,
                           comm_range=9)
    with pytest.raises(ValueError, match=r"comm_range: .* \(trained\) vs 9 \(here\).*allow_config_mismatch=True"):
        galopp.evaluate(cfg, p, episodes=1)
    assert galopp.evaluate(cfg, p, episodes=1, allow_config_mismatch=True)["episodes"] == 1


def test_a_map_too_large_for_memory_is_refused_with_the_estimate(tmp_path):
    r = galopp_cli("bench", "--set", "map=random", "--set", "random_height=1024", "--set", "random_width=1024",
                   "--set", "pool_size=1", "--envs", "1000000", "--threads", "1", "--seconds", "0.01",
                   "--out", tmp_path)
    assert r.returncode == 2, r.stderr
    assert "needs about" in r.stderr and "GB" in r.stderr and "num_envs" in r.stderr, r.stderr
