"""The TorchRL front end (galopp.torchrl_env.GaloppEnv): specs, the collector against the
VecEnv stepped directly, zero-copy storage, bad actions, seeds and resets.

Run from the build tree: PYTHONPATH=build/python:python python3 -m pytest python/tests
"""
import pytest
import torch

torchrl = pytest.importorskip("torchrl", reason="torchrl is not installed (scripts/install_deps.sh installs it)")

import galopp  # noqa: E402
from galopp.torchrl_env import GaloppEnv  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402  (SyncDataCollector before torchrl 0.15)
from torchrl.envs.utils import check_env_specs  # noqa: E402

CUDA = pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device"))
DEVICES = ["cpu", CUDA]
T = 30  # episode length of the small setting: 100 steps cross three truncations


def small(**kw):
    base = dict(map="small_room", num_agents=3, num_anchors=1, sensing_range=5, comm_range=8, episode_length=T)
    base.update(kw)
    return galopp.EnvConfig(**base)


def action_td(env, actions):
    return TensorDict({"agents": TensorDict({"action": actions}, batch_size=(env.num_envs, env.num_agents))},
                      batch_size=env.batch_size, device=env.device)


@pytest.mark.parametrize("zero_copy", [False, True])
@pytest.mark.parametrize("device", DEVICES)
def test_check_env_specs(device, zero_copy):
    env = GaloppEnv(small(), num_envs=4, device=device, seed=1, zero_copy=zero_copy)
    check_env_specs(env)
    E, N, g = 4, 3, 11
    obs = env.observation_spec["agents"]
    assert obs["observation"].shape == (E, N, 2, g, g) and obs["observation"].dtype == torch.float32
    assert float(obs["observation"].space.low.min()) == -1.0 and float(obs["observation"].space.high.max()) == 1.0
    assert obs["state"].shape == (E, N, 6) and obs["adjacency"].shape == (E, N, N)
    assert obs["adjacency"].dtype == torch.uint8 and obs["localized"].shape == (E, N, 1)
    act = env.action_spec["agents", "action"]
    assert act.shape == (E, N) and act.dtype == torch.int64 and act.space.n == 5
    rew = env.reward_spec["agents", "reward"]
    assert rew.shape == (E, N, 1) and float(rew.space.high.max()) == 0.0
    assert float(rew.space.low.min()) == -400.0 * env.vecenv.max_free_cells
    for key in ("done", "terminated", "truncated"):
        assert env.full_done_spec[key].shape == (E, 1) and env.full_done_spec[key].dtype == torch.bool


def test_collector_rollout_equals_the_vecenv_stepped_directly():
    E, steps = 4, 100
    env = GaloppEnv(small(), num_envs=E, device="cpu", seed=5)
    torch.manual_seed(0)
    collector = Collector(env, policy=None, frames_per_batch=E * steps, total_frames=E * steps)
    data = next(iter(collector))
    collector.shutdown()
    assert data.batch_size == (E, steps)

    ref = galopp.VecEnv(small(), E, "cpu", 5)
    for t in range(steps):
        step = data[:, t]
        for key, buf in (("observation", "obs"), ("state", "state"), ("adjacency", "adjacency")):
            assert torch.equal(step["agents", key], ref.buffer(buf)), (t, key)
        assert torch.equal(step["agents", "localized"].squeeze(-1), ref.buffer("localized")), t
        actions = step["agents", "action"]
        assert actions.dtype == torch.int64 and int(actions.min()) >= 0 and int(actions.max()) <= 4
        b = ref.step(actions.to(torch.int32).contiguous())
        nxt = step["next"]
        done = bool(b["done"].all())
        assert done == ((t + 1) % T == 0) and bool(b["done"].any()) == done  # lock-step truncation
        prefix = "final_" if done else ""
        for key, buf in (("observation", "obs"), ("state", "state"), ("adjacency", "adjacency")):
            assert torch.equal(nxt["agents", key], b[prefix + buf]), (t, key)
        assert torch.equal(nxt["agents", "localized"].squeeze(-1), b[prefix + "localized"]), t
        assert torch.equal(nxt["agents", "reward"], b["reward"].view(E, 1, 1).expand(E, 3, 1)), t
        assert torch.equal(nxt["done"].squeeze(-1), b["done"].bool()), t
        assert torch.equal(nxt["truncated"].squeeze(-1), b["done"].bool()), t
        assert not bool(nxt["terminated"].any()), t
    assert int(data["next", "done"].sum()) == E * (steps // T)


@pytest.mark.parametrize("device", DEVICES)
def test_zero_copy_tensordicts_are_the_env_buffers(device):
    E = 3
    env = GaloppEnv(small(), num_envs=E, device=device, seed=2, zero_copy=True)
    v = env.vecenv
    ptr = lambda name: v.buffer(name).data_ptr()  # noqa: E731
    td = env.reset()
    for key, buf in (("observation", "obs"), ("state", "state"), ("adjacency", "adjacency"), ("localized", "localized")):
        assert td["agents", key].data_ptr() == ptr(buf), key
    actions = torch.randint(0, 5, (E, 3), dtype=torch.int64, device=device)
    for t in range(T):
        td = env.step(action_td(env, actions))
        nxt = td["next"]
        prefix = "final_" if t == T - 1 else ""
        for key, buf in (("observation", "obs"), ("state", "state"), ("adjacency", "adjacency"),
                         ("localized", "localized")):
            assert nxt["agents", key].data_ptr() == ptr(prefix + buf), (t, key)
        assert nxt["agents", "reward"].data_ptr() == ptr("reward") and nxt["agents", "reward"].stride()[1] == 0
        assert nxt["done"].data_ptr() == ptr("done") and nxt["truncated"].data_ptr() == ptr("done")
    assert bool(td["next", "done"].all())
    # int32 actions are handed to C++ as they are; int64 are narrowed into the env's buffer.
    assert torch.equal(v.actions, actions.to(torch.int32))
    # The default clones each output once per step: nothing is shared.
    copied = GaloppEnv(small(), num_envs=E, device=device, seed=2)
    td = copied.step(action_td(copied, actions))
    assert td["next", "agents", "observation"].data_ptr() != copied.vecenv.buffer("obs").data_ptr()
    assert torch.equal(td["next", "agents", "observation"], copied.vecenv.buffer("obs"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_step_does_not_synchronize():
    env = GaloppEnv(small(), num_envs=64, device="cuda", seed=0, zero_copy=True)
    env.reset()
    td = action_td(env, torch.randint(0, 5, (64, 3), device="cuda"))
    env.step(td)  # warm-up
    torch.cuda.set_sync_debug_mode("error")
    try:
        for _ in range(5):
            env.step(td)
        env.step(action_td(env, torch.randint(0, 5, (64, 3), device="cuda", dtype=torch.int32)))
    finally:
        torch.cuda.set_sync_debug_mode("default")
    env.check_errors()


@pytest.mark.parametrize(
    "actions, error, needle",
    [
        (lambda E, N: torch.full((E, N), 7, dtype=torch.int64), ValueError, "action 7 of env 0, agent 0 is out of range"),
        (lambda E, N: torch.full((E, N), -1, dtype=torch.int32), ValueError, "action -1 of env 0, agent 0 is out of range"),
        (lambda E, N: torch.full((E, N), 2**40, dtype=torch.int64), ValueError, "out of range"),
        (lambda E, N: torch.zeros((E, N, 2), dtype=torch.int64), ValueError, r"actions shape is \[2, 3, 2\], expected \[2, 3\]"),
        (lambda E, N: torch.zeros((E, N, 2), dtype=torch.int32), ValueError, r"actions shape is \[2, 3, 2\]"),
        (lambda E, N: torch.zeros((E, N), dtype=torch.float32), TypeError, "actions dtype is Float, expected int32"),
        (lambda E, N: torch.zeros((E, N), dtype=torch.uint8), TypeError, "actions dtype is Byte, expected int32"),
    ],
)
def test_bad_actions_raise_the_cpp_message_and_leave_the_env_usable(actions, error, needle):
    E, N = 2, 3
    env = GaloppEnv(small(), num_envs=E, device="cpu", seed=4)
    ref = galopp.VecEnv(small(), E, "cpu", 4)
    good = torch.tensor([[1, 2, 3], [4, 0, 1]])
    env.step(action_td(env, good))
    ref.step(good.to(torch.int32))
    with pytest.raises(error, match=needle):
        env.step(action_td(env, actions(E, N)))
    for _ in range(T + 2):  # across a truncation: the failed step did not count
        td = env.step(action_td(env, good))
        b = ref.step(good.to(torch.int32))
        prefix = "final_" if bool(b["done"].all()) else ""
        assert torch.equal(td["next", "agents", "observation"], b[prefix + "obs"])
        assert torch.equal(td["next", "done"].squeeze(-1), b["done"].bool())


def test_set_seed_gives_the_same_episode_and_another_seed_another():
    actions = torch.randint(0, 5, (4, 3), generator=torch.Generator().manual_seed(1))

    def run(seed):
        env = GaloppEnv(small(), num_envs=4, device="cpu", seed=99)
        env.set_seed(seed)
        td = env.reset()
        out = [td["agents", "observation"]]
        for _ in range(10):
            out.append(env.step(action_td(env, actions))["next", "agents", "observation"])
        return torch.stack(out)

    assert torch.equal(run(3), run(3))
    assert not torch.equal(run(3), run(4))
    assert torch.equal(run(3)[0], GaloppEnv(small(), num_envs=4, seed=3).reset()["agents", "observation"])


def test_reset_masks():
    E = 4
    env = GaloppEnv(small(), num_envs=E, device="cpu", seed=8)
    ref = galopp.VecEnv(small(), E, "cpu", 8)
    a = torch.ones((E, 3), dtype=torch.int64)
    for _ in range(5):
        env.step(action_td(env, a))
        ref.step(a.to(torch.int32))
    mask = torch.zeros((E, 1), dtype=torch.bool)
    # All False: nothing is reset (TorchRL keeps the input's data where the mask is False,
    # so the input carries it, as in a rollout).
    carrier = env.step_mdp(env.step(action_td(env, a)))
    ref.step(a.to(torch.int32))
    carrier.set("_reset", mask)
    td = env.reset(carrier)
    assert torch.equal(td["agents", "observation"], ref.buffer("obs"))
    assert torch.equal(env.vecenv.buffer("obs"), ref.buffer("obs"))
    # A mask of the wrong shape: a clear error, the env unchanged.
    with pytest.raises(ValueError, match=r"'_reset' mask of shape \[4, 2\]"):
        env.reset(TensorDict({"_reset": torch.ones((E, 2), dtype=torch.bool)}, batch_size=(E,)))
    env.step(action_td(env, a))
    ref.step(a.to(torch.int32))
    assert torch.equal(env.vecenv.buffer("obs"), ref.buffer("obs"))
    # All True (or no mask) mid-episode: every env starts its next episode, as VecEnv.reset().
    td = env.reset(TensorDict({"_reset": torch.ones((E, 1), dtype=torch.bool)}, batch_size=(E,)))
    ref.reset()
    assert torch.equal(td["agents", "observation"], ref.buffer("obs"))
    assert not bool(td["done"].any()) and not bool(td["truncated"].any())
    # The new episode lasts T steps from here (the step counter restarted).
    for t in range(T):
        td = env.step(action_td(env, a))
        assert bool(td["next", "done"].all()) == (t == T - 1)
    # Right after a truncation the C++ env has already drawn the next episode: reset() returns it.
    ref_after = env.vecenv.buffer("obs").clone()
    assert torch.equal(env.reset()["agents", "observation"], ref_after)


@pytest.mark.parametrize("device", DEVICES)
def test_partial_resets_then_a_rollout_equal_the_vecenv_stepped_directly(device):
    """A '_reset' mask that selects envs 1 and 3 mid-episode starts their next episodes (as
    VecEnv.reset(mask)); the rollout after it, where envs truncate at different steps and
    TorchRL resets each as it finishes, equals the VecEnv stepped directly."""
    E, N, warm = 4, 3, 5
    env = GaloppEnv(small(), num_envs=E, device=device, seed=6)
    ref = galopp.VecEnv(small(), E, device, 6)
    gen = torch.Generator().manual_seed(2)
    td = env.reset()
    for _ in range(warm):
        a = torch.randint(0, 5, (E, N), generator=gen).to(device)
        td = env.step_mdp(env.step(action_td(env, a)))
        ref.step(a.to(torch.int32))
    mask = torch.tensor([False, True, False, True], device=device)
    td.set("_reset", mask.view(E, 1))
    td = env.reset(td)
    ref.reset(mask)
    assert torch.equal(td["agents", "observation"], ref.buffer("obs"))
    assert torch.equal(ref.buffer("t").cpu(), torch.tensor([warm, 0, warm, 0], dtype=torch.int32))

    def policy(x):
        x.set(("agents", "action"), torch.randint(0, 5, (E, N), generator=gen).to(device))
        return x

    steps = 2 * T + 3
    data = env.rollout(steps, policy, auto_reset=False, tensordict=td, break_when_any_done=False)
    assert data.batch_size == (E, steps)
    partial = 0
    for t in range(steps):
        step = data[:, t]
        assert torch.equal(step["agents", "observation"], ref.buffer("obs")), t
        assert torch.equal(step["agents", "state"], ref.buffer("state")), t
        b = ref.step(step["agents", "action"].to(torch.int32))
        done = b["done"].bool()
        partial += int(bool(done.any()) and not bool(done.all()))
        for key, buf in (("observation", "obs"), ("state", "state"), ("adjacency", "adjacency")):
            shape = (E,) + (1,) * (b[buf].dim() - 1)
            want = torch.where(done.view(shape), b["final_" + buf], b[buf])
            assert torch.equal(step["next", "agents", key], want), (t, key)
        want = torch.where(done.view(E, 1), b["final_localized"], b["localized"])
        assert torch.equal(step["next", "agents", "localized"].squeeze(-1), want), t
        assert torch.equal(step["next", "agents", "reward"], b["reward"].view(E, 1, 1).expand(E, N, 1)), t
        assert torch.equal(step["next", "done"].squeeze(-1), done), t
    # Envs 0 and 2 truncate at T - warm, 2T - warm steps in; envs 1 and 3 at T and 2T.
    assert partial == 4
    assert torch.equal(data["next", "done"].squeeze(-1).sum(1).cpu(), torch.tensor([2, 2, 2, 2]))
    # An all-True reset brings every env back to the start of an episode (lock-step again).
    env.reset()
    ref.reset(~(ref.buffer("done").bool() | (ref.buffer("t") == 0)))
    assert torch.equal(env.vecenv.buffer("obs"), ref.buffer("obs"))
    for t in range(T):
        td = env.step(action_td(env, torch.zeros((E, N), dtype=torch.int64, device=device)))
        assert bool(td["next", "done"].all()) == (t == T - 1) and bool(td["next", "done"].any()) == (t == T - 1)
