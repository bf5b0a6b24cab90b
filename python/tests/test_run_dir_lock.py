"""A run directory is owned: while one `galopp train` trains into it, a second one on the same
run_dir is refused (exit 2) with a message naming the directory and the holder's pid, and the
first goes on; once the first has ended (here: killed), the directory can be trained into again.
"""
import os
import signal
import subprocess
import time

import galopp

CLI = os.environ.get("GALOPP_CLI", os.path.join(os.path.dirname(os.path.dirname(galopp.__file__)), "..", "galopp"))
ARGS = ["--set", "map=small_room", "--set", "num_agents=2", "--set", "num_anchors=1", "--set", "episode_length=20",
        "--set", "num_envs=4", "--set", "rollout_steps=10", "--set", "epochs=1", "--set", "minibatches=1",
        "--set", "device=cpu", "--set", "num_threads=1", "--set", "tensorboard=off", "--no-eval", "--quiet"]


def test_a_second_training_on_a_run_dir_is_refused_naming_the_holder(tmp_path):
    run_dir = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    first = subprocess.Popen([CLI, "train", "--set", f"run_dir={run_dir}", "--set", "total_env_steps=100000000"] + ARGS,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (run_dir / "progress.csv").exists():
            assert first.poll() is None, first.communicate()[1].decode()
            time.sleep(0.05)
        assert (run_dir / ".lock").read_text() == str(first.pid)
        second = subprocess.run([CLI, "train", "--set", f"run_dir={run_dir}", "--stop-after", "40"] + ARGS,
                                capture_output=True, text=True, env=env, timeout=120)
        assert second.returncode == 2, second.stderr
        assert f"run_dir {run_dir} is in use by another training (pid {first.pid})" in second.stderr, second.stderr
        assert first.poll() is None  # the first goes on
    finally:
        first.send_signal(signal.SIGKILL)
        first.communicate(timeout=60)
    # The kernel dropped the killed holder's lock: the directory is free again.
    again = subprocess.run([CLI, "train", "--set", f"run_dir={run_dir}", "--set", "total_env_steps=80", "--overwrite"]
                           + ARGS,
                           capture_output=True, text=True, env=env, timeout=120)
    assert again.returncode == 0, again.stderr
