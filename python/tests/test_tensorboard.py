"""TensorBoard for `galopp train` (train key tensorboard, python -m galopp.tensorboard): the
event files that tensorboard's own reader (EventAccumulator) loads, one point per update,
written while the run goes; the follower's handling of replaced logs (resume); auto / on /
off without the tensorboard package.
"""
import glob
import json
import os
import subprocess
import sys
import time

import pytest

pytest.importorskip("tensorboard", reason="tensorboard is not installed (scripts/install_deps.sh installs it)")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

import galopp  # noqa: E402
from galopp import tensorboard as follower  # noqa: E402

CLI = os.environ.get("GALOPP_CLI", os.path.join(os.path.dirname(os.path.dirname(galopp.__file__)), "..", "galopp"))
needs_cli = pytest.mark.skipif(not os.path.exists(CLI), reason="galopp CLI not built next to the package")
PER_UPDATE = ["losses/policy_loss", "losses/value_loss", "losses/entropy", "losses/approx_kl", "losses/clipfrac",
              "losses/explained_variance", "losses/grad_norm", "charts/sps", "charts/lr", "time/env_s"]
SMALL = ["--set", "map=small_room", "--set", "num_agents=2", "--set", "num_anchors=1", "--set", "sensing_range=5",
         "--set", "episode_length=20", "--set", "num_envs=4", "--set", "rollout_steps=10", "--set", "epochs=1",
         "--set", "minibatches=2", "--set", "device=cpu", "--set", "num_threads=1", "--no-eval", "--quiet"]


def scalars(run_dir):
    """tag -> [(step, value)] from every event file in run_dir, as tensorboard reads them."""
    ea = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    ea.Reload()
    return {tag: [(e.step, e.value) for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def env_for_cli(**extra):
    return dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join(sys.path), **extra)


@needs_cli
def test_galopp_train_writes_tensorboard_scalars_while_it_runs(tmp_path):
    run_dir = tmp_path / "run"
    steps = 6000  # 150 updates of 40 env-steps: long enough to be seen running
    cmd = [CLI, "train", "--set", f"run_dir={run_dir}", "--set", f"total_env_steps={steps}", "--set", "tensorboard=on",
           "--set", "eval_every=3000", "--set", "eval_mark_episodes=2"] + SMALL
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env_for_cli())
    seen_while_running = 0
    while p.poll() is None:
        if glob.glob(str(run_dir / "events.out.tfevents.*")):
            seen_while_running = max(seen_while_running, len(scalars(run_dir).get("losses/entropy", [])))
        time.sleep(0.5)
    out, err = p.communicate()
    assert p.returncode == 0, err.decode()
    assert seen_while_running > 0, "no scalar was readable before the run ended"

    rows = [json.loads(line) for line in open(run_dir / "metrics.jsonl")]
    assert len(rows) == steps // 40
    s = scalars(run_dir)
    for tag in PER_UPDATE:  # one point per update, at its env-steps
        assert [step for step, _ in s[tag]] == [r["env_steps"] for r in rows], tag
    assert [v for _, v in s["losses/entropy"]] == pytest.approx([r["entropy"] for r in rows], rel=1e-6)
    finished = [r for r in rows if "episode_return" in r]
    assert len(finished) == steps // 80  # T = 20, rollout 10: an episode ends every second update
    assert [v for _, v in s["train/episode_return"]] == pytest.approx([r["episode_return"] for r in finished], rel=1e-6)
    assert len(s["train/disconnection_pct"]) == len(finished)
    # Evaluations against GS at the marks (3000 and 6000 env-steps); GS at 0 and at each mark.
    for policy in ("galopp", "galopp-sampled"):
        assert [step for step, _ in s[f"eval/{policy}/r_avg"]] == [3000, 6000], policy
    assert [step for step, _ in s["eval/gs/r_avg"]] == [0, 3000, 6000]
    assert len({v for _, v in s["eval/gs/r_avg"]}) == 1
    assert "points" in open(run_dir / "tensorboard.log").read()  # the follower ended by itself


def write_lines(path, lines):
    tmp = str(path) + ".tmp"
    with open(tmp, "w") as f:
        f.writelines(line + "\n" for line in lines)
    os.replace(tmp, path)  # a new inode, as the trainer's trim on --resume


def test_follower_rewrites_the_run_when_a_log_is_replaced(tmp_path):
    row = lambda u: json.dumps({"update": u, "env_steps": 40 * u, "entropy": 1.0 / u, "sps": 100.0})  # noqa: E731
    metrics = tmp_path / "metrics.jsonl"
    write_lines(metrics, [row(u) for u in range(1, 6)])
    with open(metrics, "a") as f:
        f.write('{"update": 6, "env_st')  # a line being written: not read yet
    f = follower.Follower(str(tmp_path))
    f.poll()
    f.writer.flush()
    assert [st for st, _ in scalars(tmp_path)["losses/entropy"]] == [40, 80, 120, 160, 200]
    write_lines(metrics, [row(u) for u in range(1, 4)])  # resumed from update 3
    with open(metrics, "a") as fh:
        fh.write(row(4) + "\n")
    f.poll()
    f.close()
    assert [st for st, _ in scalars(tmp_path)["losses/entropy"]] == [40, 80, 120, 160]
    assert len(glob.glob(str(tmp_path / "events.out.tfevents.*"))) == 1


@needs_cli
@pytest.mark.parametrize("mode, code, needle", [
    ("auto", 0, "tensorboard: off (python3 has no tensorboard package"),
    ("on", 2, "tensorboard: on, but `python3 -m galopp.tensorboard"),
])
def test_without_the_tensorboard_package(tmp_path, mode, code, needle):
    fake = tmp_path / "fake"
    (fake / "tensorboard").mkdir(parents=True)
    (fake / "tensorboard" / "__init__.py").write_text("raise ImportError('no tensorboard here')\n")
    env = env_for_cli()
    env["PYTHONPATH"] = os.pathsep.join([str(fake)] + sys.path)
    run_dir = tmp_path / "run"
    cmd = [CLI, "train", "--set", f"run_dir={run_dir}", "--set", "total_env_steps=400", "--set", f"tensorboard={mode}",
           "--stop-after", "40"] + [a for a in SMALL if a != "--quiet"]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == code, p.stderr
    assert needle in p.stderr, p.stderr
    assert not glob.glob(str(run_dir / "events.out.tfevents.*"))


@needs_cli
def test_tensorboard_off_starts_nothing(tmp_path):
    run_dir = tmp_path / "run"
    cmd = [CLI, "train", "--set", f"run_dir={run_dir}", "--set", "total_env_steps=400", "--set", "tensorboard=off",
           "--stop-after", "40"] + SMALL
    p = subprocess.run(cmd, capture_output=True, text=True, env=env_for_cli(), timeout=300)
    assert p.returncode == 0, p.stderr
    assert (run_dir / "metrics.jsonl").exists()
    assert not glob.glob(str(run_dir / "events.out.tfevents.*")) and not (run_dir / "tensorboard.log").exists()


def followers_of(run_dir):
    """pids of the python processes following run_dir."""
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
        except OSError:
            continue
        if b"galopp.tensorboard" in cmd and str(run_dir).encode() in cmd:
            pids.append(int(pid))
    return pids


@needs_cli
def test_a_killed_run_leaves_no_follower_behind(tmp_path):
    run_dir = tmp_path / "run"
    cmd = [CLI, "train", "--set", f"run_dir={run_dir}", "--set", "total_env_steps=400000", "--set", "tensorboard=on"] + SMALL
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env_for_cli())
    try:
        deadline = time.time() + 120
        while not (glob.glob(str(run_dir / "events.out.tfevents.*")) and (run_dir / "metrics.jsonl").exists()):
            assert p.poll() is None and time.time() < deadline, "the run ended or never started its follower"
            time.sleep(0.2)
        assert len(followers_of(run_dir)) == 1
    finally:
        p.kill()
        p.wait()
    deadline = time.time() + 30
    while followers_of(run_dir) and time.time() < deadline:
        time.sleep(0.2)
    assert not followers_of(run_dir), "the follower outlived its killed run"
    assert "points" in open(run_dir / "tensorboard.log").read()  # it finished by itself, flushed
