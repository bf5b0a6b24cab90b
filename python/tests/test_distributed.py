"""Data-parallel training on torch.distributed (docs/DISTRIBUTED.md), CPU ranks over Gloo.

- 2 Gloo ranks (`galopp train --nproc-per-node 2`, and torchrun) end with the parameters of
  one process over the same envs, with minibatches = 1 and = 4 (a global permutation: the
  ranks' shards together are one process's minibatches);
- a run started on 2 ranks and resumed on 1 ends where an uninterrupted run ends;
- a rank killed mid-run makes the other fail with a clear message within a bound.
"""
import os
import signal
import subprocess
import sys
import time

import pytest

import galopp

CLI = os.environ.get("GALOPP_CLI", os.path.join(os.path.dirname(os.path.dirname(galopp.__file__)), "..", "galopp"))
pytestmark = pytest.mark.skipif(not os.path.exists(CLI), reason="galopp CLI not built next to the package")

SMALL = ["--set", "map=small_room", "--set", "num_agents=2", "--set", "num_anchors=1", "--set", "sensing_range=5",
         "--set", "episode_length=20", "--set", "num_envs=8", "--set", "rollout_steps=10", "--set", "epochs=2",
         "--set", "device=cpu", "--set", "num_threads=1", "--set", "tensorboard=off", "--no-eval", "--quiet"]
TIMEOUT = "60"  # GALOPP_DIST_TIMEOUT of every run here


def environment():
    package = os.path.dirname(os.path.dirname(galopp.__file__))
    path = os.environ.get("PYTHONPATH", "")
    return dict(os.environ, OMP_NUM_THREADS="1", GALOPP_DIST_TIMEOUT=TIMEOUT,
                PYTHONPATH=package + (":" + path if path else ""))


def train_args(run_dir, minibatches, steps, *extra):
    return ["train", "--set", f"run_dir={run_dir}", "--set", f"minibatches={minibatches}",
            "--set", f"total_env_steps={steps}"] + SMALL + list(extra)


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True, env=environment(), timeout=600)
    assert p.returncode == 0, f"{' '.join(cmd)}\n{p.stderr[-3000:]}"
    return p


def max_difference(a_dir, b_dir):
    a = galopp.load_policy(str(a_dir / "policy.pt")).parameters()
    b = galopp.load_policy(str(b_dir / "policy.pt")).parameters()
    assert a.keys() == b.keys()
    diff = max(float((a[k] - b[k]).abs().max()) for k in a)
    scale = max(float(a[k].abs().max()) for k in a)
    return diff, scale


@pytest.mark.parametrize("minibatches", [1, 4])
def test_two_gloo_ranks_end_with_the_parameters_of_one_process(tmp_path, minibatches):
    run([CLI] + train_args(tmp_path / "single", minibatches, 240))
    p = run([CLI] + train_args(tmp_path / "ranks", minibatches, 240, "--nproc-per-node", "2"))
    diff, scale = max_difference(tmp_path / "single", tmp_path / "ranks")
    assert scale > 0.01
    assert diff < 1e-5 * max(1.0, scale), f"after 3 updates, minibatches={minibatches}: {diff}\n{p.stderr}"
    # The comparison can fail: another seed moves the parameters.
    run([CLI] + train_args(tmp_path / "other", minibatches, 240, "--set", "seed=9"))
    assert max_difference(tmp_path / "single", tmp_path / "other")[0] > 1e-3


def test_torchrun_starts_gloo_ranks(tmp_path):
    run([CLI] + train_args(tmp_path / "single", 4, 240))
    run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
         "-m", "galopp.distributed"] + train_args(tmp_path / "torchrun", 4, 240))
    diff, scale = max_difference(tmp_path / "single", tmp_path / "torchrun")
    assert diff < 1e-5 * max(1.0, scale)


def test_a_group_of_one_learns_to_the_bit_what_one_process_learns(tmp_path):
    """A process group of one rank (Gloo here, NCCL in scripts/gpu.sh test) adds only
    identity collectives: its moments use the formula of one process, so 12 updates of 8
    Adam steps end with the same parameters to the bit (two formulas of the same moments
    differ in the last bits, and the Adam steps amplify that within a few updates)."""
    run([CLI] + train_args(tmp_path / "single", 4, 960))
    run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "1",
         "-m", "galopp.distributed"] + train_args(tmp_path / "group", 4, 960))
    diff, scale = max_difference(tmp_path / "single", tmp_path / "group")
    assert scale > 0.01
    assert diff == 0.0, f"a group of one after 12 updates: max |param difference| = {diff}"


def test_resume_with_another_number_of_ranks(tmp_path):
    run([CLI] + train_args(tmp_path / "single", 4, 480))
    # Two ranks stop after the first episode boundary past 160 env-steps; one process finishes.
    run([CLI] + train_args(tmp_path / "mixed", 4, 480, "--stop-after", "160", "--nproc-per-node", "2"))
    run([CLI] + train_args(tmp_path / "mixed", 4, 480, "--resume"))
    diff, scale = max_difference(tmp_path / "single", tmp_path / "mixed")
    assert diff < 1e-5 * max(1.0, scale)


def children_of(pid):
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            if ppid == pid:
                with open(f"/proc/{entry}/environ", "rb") as f:
                    env = dict(kv.split(b"=", 1) for kv in f.read().split(b"\0") if b"=" in kv)
                out.append((int(entry), env.get(b"RANK", b"").decode()))
        except (OSError, IndexError, ValueError):
            continue
    return out


def test_a_rank_that_dies_makes_the_other_fail_within_a_bound(tmp_path):
    run_dir = tmp_path / "killed"
    cmd = [CLI] + train_args(run_dir, 4, 50_000_000, "--nproc-per-node", "2")
    launcher = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=environment())
    try:
        deadline = time.time() + 300
        progress = run_dir / "progress.csv"
        while time.time() < deadline and launcher.poll() is None:
            if progress.exists() and len(progress.read_text().splitlines()) >= 3:
                break
            time.sleep(0.2)
        assert launcher.poll() is None, launcher.communicate()[1]
        ranks = dict((rank, pid) for pid, rank in children_of(launcher.pid))
        assert set(ranks) == {"0", "1"}, ranks
        os.kill(ranks["1"], signal.SIGKILL)
        killed = time.time()
        _, err = launcher.communicate(timeout=int(TIMEOUT) + 60)
        elapsed = time.time() - killed
    finally:
        if launcher.poll() is None:
            launcher.kill()
    assert launcher.returncode != 0
    assert "rank 1 failed" in err, err
    assert "distributed: rank 0 of 2" in err, err
    assert elapsed < int(TIMEOUT) + 30, elapsed


RANK_SCRIPT = r"""
import sys, torch, torch.distributed as dist, galopp
rank, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=2)
cfg = galopp.EnvConfig(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, episode_length=20)
train = {"num_envs": 8, "rollout_steps": 10, "epochs": 2, "minibatches": 4, "total_env_steps": 240,
         "device": "cpu", "num_threads": 1, "tensorboard": "off", "run_dir": out + f"/rank{rank}"}
t = galopp.Trainer(cfg, train, process_group=dist.group.WORLD)
assert t.env.num_envs == 4, t.env.num_envs  # this rank's half of the 8 envs
for _ in range(3):
    t.update()
t.export_policy(out + f"/rank{rank}.pt")
dist.destroy_process_group()
"""


def test_trainer_takes_a_torch_distributed_group(tmp_path):
    """galopp.Trainer(..., process_group=) runs as a rank of a group made in Python: both
    ranks end with the parameters of one process over the same 8 envs."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    script = tmp_path / "rank.py"
    script.write_text(RANK_SCRIPT)
    ranks = [subprocess.Popen([sys.executable, str(script), str(r), str(port), str(tmp_path)], env=environment(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for r in range(2)]
    for p in ranks:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-3000:]
    run([CLI] + train_args(tmp_path / "single", 4, 240))
    single = galopp.load_policy(str(tmp_path / "single" / "policy.pt")).parameters()
    for r in range(2):
        mine = galopp.load_policy(str(tmp_path / f"rank{r}.pt")).parameters()
        diff = max(float((mine[k] - single[k]).abs().max()) for k in single)
        assert diff < 1e-5, f"rank {r}: {diff}"
