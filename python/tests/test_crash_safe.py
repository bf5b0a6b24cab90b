"""Crash-safe training: `galopp train` is killed with SIGKILL at random moments (at least 20
times, checkpoints every episode so that kills land during checkpoint writes too) and
resumed each time; every resume must load a valid checkpoint, and the finished run's final
parameters must equal those of an uninterrupted run with the same seed (CPU).
"""
import os
import random
import signal
import subprocess
import time

import pytest
import torch

import galopp

CLI = os.environ.get("GALOPP_CLI", os.path.join(os.path.dirname(os.path.dirname(galopp.__file__)), "..", "galopp"))

# 240 updates of 80 env-steps. Each run is killed after its log has gained 1 to 3 updates
# (plus up to 50 ms, so kills land inside updates and checkpoint writes too): the kills are
# sized by steps, not seconds, so 20 of them cannot finish the run on any machine speed (20 x
# (3 + the updates of 50 ms) is far below 240 unless an update takes under 10 ms; one takes
# ~170 ms on the 2-core machine).
TOTAL_ENV_STEPS = 19200
ARGS = ["--set", "map=small_room", "--set", "num_agents=2", "--set", "num_anchors=1", "--set", "sensing_range=5",
        "--set", "episode_length=20", "--set", "num_envs=8", "--set", "rollout_steps=10", "--set", "epochs=2",
        "--set", "minibatches=2", "--set", f"total_env_steps={TOTAL_ENV_STEPS}", "--set", "checkpoint_every_episodes=1",
        "--set", "device=cpu", "--set", "num_threads=1", "--set", "seed=11", "--set", "tensorboard=off", "--no-eval",
        "--quiet"]


def train(run_dir, resume, timeout=None):
    cmd = [CLI, "train", "--set", f"run_dir={run_dir}"] + ARGS + (["--resume-or-start"] if resume else [])
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)


def last_update(run_dir):
    """The last update in run_dir/progress.csv (0 when there is none yet)."""
    try:
        rows = (run_dir / "progress.csv").read_text().splitlines()[1:]
    except FileNotFoundError:
        return 0
    for row in reversed(rows):
        try:
            return int(row.split(",")[0])
        except ValueError:
            continue  # a torn last line
    return 0


@pytest.mark.skipif(not os.path.exists(CLI), reason="galopp CLI not built next to the package")
def test_sigkill_and_resume_gives_the_uninterrupted_result(tmp_path):
    rng = random.Random(2026)
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "killed"
    p = train(ref_dir, False)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()
    kills = resumes = 0
    first = True
    while kills < 20:
        start = last_update(run_dir)
        p = train(run_dir, not first)
        first = False
        target = start + rng.randint(1, 3)
        deadline = time.time() + 300
        while p.poll() is None and last_update(run_dir) < target and time.time() < deadline:
            time.sleep(0.002)
        time.sleep(rng.uniform(0.0, 0.05))
        if p.poll() is None:
            p.send_signal(signal.SIGKILL)
            kills += 1
        out, err = p.communicate(timeout=600)
        text = err.decode()
        assert p.returncode in (0, -signal.SIGKILL), text
        assert "error" not in text.lower(), text  # a torn checkpoint would fail to load
        resumes += "resumed from" in text
        if p.returncode == 0:
            break
    p = train(run_dir, True)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err.decode()
    assert kills >= 20, f"the run finished after {kills} kills"
    assert resumes >= 5, f"only {resumes} resumes loaded a checkpoint"
    a = galopp.load_policy(str(ref_dir / "policy.pt")).state_dict()
    b = galopp.load_policy(str(run_dir / "policy.pt")).state_dict()
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    # The log holds each update once, in order, after the truncation on resume.
    rows = (run_dir / "progress.csv").read_text().strip().splitlines()[1:]
    updates = [int(r.split(",")[0]) for r in rows]
    assert updates == list(range(1, len(updates) + 1)) and updates[-1] == TOTAL_ENV_STEPS // 80
