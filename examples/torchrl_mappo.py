"""MAPPO on galopp with TorchRL's components: GaloppEnv, MultiAgentMLP actors (one per
agent) and a centralized MultiAgentMLP critic, ClipPPOLoss, GAE and the synchronous collector
(torchrl.collectors.Collector, named SyncDataCollector before torchrl 0.15).

    PYTHONPATH=build/python:python python3 examples/torchrl_mappo.py --env-steps 160000 --csv curve.csv

The setting and the PPO hyper-parameters are those of configs/quick.yaml (small_room,
N = 2, K = 1, l = 5, rho = 8, T = 100; 32 envs x 50 steps per update, 4 epochs of 4
minibatches, lr 5e-4, entropy 0.01, gamma 0.99, lambda 0.95, clip 0.2, grad norm 0.5).
The networks are not GALOPP's (no ConvNet, no graph convolution): an MLP over the flattened
local map and mini-map and the normalized Kalman state. The reward the learner sees is
the team reward divided by rmax x free cells (the mean staleness as a fraction of rmax);
the episode returns printed and written are the raw ones, as `galopp train` logs them
(the env's episode_stats buffer, written by the C++ env when an episode ends).
"""
from __future__ import annotations

import argparse
import csv
import time

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector  # SyncDataCollector before torchrl 0.15
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss, ValueEstimators

import galopp
from galopp.torchrl_env import GaloppEnv

QUICK = dict(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, comm_range=8, episode_length=100)


class Features(nn.Module):
    """Per-agent input [E, N, 2 g g + 6]: the two maps flattened and the Kalman state over the map size."""

    def __init__(self, height, width):
        super().__init__()
        self.register_buffer("scale", torch.tensor([height, width, height**2, height * width, height * width, width**2],
                                                   dtype=torch.float32))

    def forward(self, observation, state):
        return torch.cat([observation.flatten(-3), state / self.scale], dim=-1)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env-steps", type=int, default=640000, help="budget (configs/quick.yaml: 640000)")
    p.add_argument("--envs", type=int, default=32)
    p.add_argument("--rollout-steps", type=int, default=50)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--entropy-coef", type=float, default=0.01)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0, help="C++ env threads (0: all cores)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--csv", default="", help="write one row per update: the learning curve")
    p.add_argument("--eval-episodes", type=int, default=100, help="final evaluation (0: none)")
    args = p.parse_args()
    torch.manual_seed(args.seed)
    device = torch.device(args.device)

    env = GaloppEnv(galopp.EnvConfig(**QUICK), num_envs=args.envs, device=args.device, seed=args.seed,
                    num_threads=args.threads)
    E, N, g = env.num_envs, env.num_agents, env.vecenv.window
    v = env.vecenv
    reward_scale = 1.0 / (float(env.galopp_config.to_dict()["rmax"]) * v.max_free_cells)

    # ---- networks: per-agent actors, a centralized critic ---------------------------------
    n_in = 2 * g * g + 6
    features = TensorDictModule(Features(v.height, v.width).to(device),
                                in_keys=[("agents", "observation"), ("agents", "state")],
                                out_keys=[("agents", "features")])
    actor_mlp = MultiAgentMLP(n_in, 5, N, centralized=False, share_params=False, device=device, depth=2,
                              num_cells=args.hidden, activation_class=nn.Tanh)
    actor = ProbabilisticActor(
        TensorDictSequential(features, TensorDictModule(actor_mlp, in_keys=[("agents", "features")],
                                                        out_keys=[("agents", "logits")])),
        in_keys=[("agents", "logits")],
        out_keys=[("agents", "action")],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=("agents", "action_log_prob"),
    )
    critic_mlp = MultiAgentMLP(n_in, 1, N, centralized=True, share_params=True, device=device, depth=2,
                               num_cells=args.hidden, activation_class=nn.Tanh)
    critic = TensorDictSequential(features, TensorDictModule(critic_mlp, in_keys=[("agents", "features")],
                                                             out_keys=[("agents", "state_value")]))

    # ---- PPO loss, GAE, collector, minibatch sampler --------------------------------------
    loss = ClipPPOLoss(actor_network=actor, critic_network=critic, clip_epsilon=args.clip,
                       entropy_coeff=args.entropy_coef, normalize_advantage=True)
    loss.set_keys(reward=("agents", "reward_scaled"), action=("agents", "action"),
                  sample_log_prob=("agents", "action_log_prob"), value=("agents", "state_value"),
                  done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=args.gamma, lmbda=args.gae_lambda)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)
    frames = E * args.rollout_steps
    collector = Collector(env, actor, frames_per_batch=frames, total_frames=args.env_steps, device=device)
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames, device=device), sampler=SamplerWithoutReplacement(),
                          batch_size=frames // args.minibatches)

    writer = None
    if args.csv:
        out = open(args.csv, "w", newline="")
        writer = csv.writer(out)
        writer.writerow(["update", "env_steps", "sps", "seconds", "episode_return", "disconnection_pct",
                         "policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac"])
    start = time.perf_counter()
    env_steps = 0
    for update, data in enumerate(collector, 1):
        env_steps += data.numel()
        # Per-agent done / terminated for GAE over the per-agent reward, and the scaled reward.
        nxt = data["next"]
        nxt.set(("agents", "done"), nxt["done"].unsqueeze(-1).expand(E, args.rollout_steps, N, 1))
        nxt.set(("agents", "terminated"), nxt["terminated"].unsqueeze(-1).expand(E, args.rollout_steps, N, 1))
        nxt.set(("agents", "reward_scaled"), nxt["agents", "reward"] * reward_scale)
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        buffer.extend(data.reshape(-1))
        stats = {}
        for _ in range(args.epochs):
            for _ in range(args.minibatches):
                mb = buffer.sample()
                terms = loss(mb)
                total = terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]
                optim.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), args.max_grad_norm)
                optim.step()
                for k in ("loss_objective", "loss_critic", "entropy", "kl_approx", "clip_fraction"):
                    if k in terms.keys():
                        stats.setdefault(k, []).append(float(terms[k].detach()))
        collector.update_policy_weights_()
        seconds = time.perf_counter() - start
        ep_return = disc = None
        if bool(nxt["done"].any()):  # an episode ended in this batch (lock-step: in every env)
            es = v.buffer("episode_stats")
            ep_return, disc = float(es[:, 0].mean()), float(es[:, 1].mean())
        mean = lambda k: sum(stats[k]) / len(stats[k]) if k in stats else float("nan")  # noqa: E731
        row = [update, env_steps, env_steps / seconds, seconds, ep_return, disc, mean("loss_objective"),
               mean("loss_critic"), mean("entropy"), mean("kl_approx"), mean("clip_fraction")]
        if writer:
            writer.writerow(["" if x is None else x for x in row])
            out.flush()
        if ep_return is not None:
            print(f"update {update:4d}  env-steps {env_steps:8d}  sps {env_steps / seconds:7.0f}  "
                  f"return {ep_return:10.0f}  disconnected {disc:5.1f}%  entropy {mean('entropy'):.3f}  "
                  f"kl {mean('kl_approx'):.4f}", flush=True)
    collector.shutdown()
    print(f"done: {env_steps} env-steps in {time.perf_counter() - start:.1f} s")
    if args.eval_episodes > 0:
        # The paper's protocol on the episodes galopp.evaluate (and `galopp train`'s final
        # evaluation) uses: episode k is env k of a VecEnv seeded 0.
        cfg = galopp.EnvConfig(**QUICK)
        for name, kind in (("torchrl-mappo (argmax)", ExplorationType.MODE), ("torchrl-mappo (sampled)", ExplorationType.RANDOM)):
            ev = GaloppEnv(cfg, num_envs=args.eval_episodes, device=args.device, seed=0, num_threads=args.threads)
            with torch.no_grad(), set_exploration_type(kind):
                ev.rollout(QUICK["episode_length"], actor)
            es = ev.vecenv.buffer("episode_stats")
            print(f"eval {name}: R_avg {float(es[:, 0].mean()):.0f} +- {float(es[:, 0].std()):.0f}, "
                  f"disconnected {float(es[:, 1].mean()):.1f}% ({args.eval_episodes} episodes)")
        for base in ("gs", "rs"):
            m = galopp.evaluate(cfg, base, episodes=args.eval_episodes, device=args.device)
            print(f"eval {base}: R_avg {m['episode_return'][0]:.0f} +- {m['episode_return'][1]:.0f}, "
                  f"disconnected {m['disconnection_pct'][0]:.1f}%")


if __name__ == "__main__":
    main()
