"""A plain PyTorch MAPPO trainer of galopp's network and update, for timing `galopp train`
against what a PyTorch user would write (bench/trainer_vs_torch.py runs both).

    PYTHONPATH=build/python python3 bench/plain_torch_mappo.py [--device cpu|cuda]
        [--config configs/open_room.yaml] [--envs 4096] [--rollout-steps 25] [--epochs 8]
        [--minibatches 4] [--updates 10] [--warmup 3] [--compile] [--seed 1]
        [--set KEY=VALUE ...] [--json PATH]

One file, top to bottom: the config, the network, the value normalizer, GAE, the rollout, the
PPO update, the timed loop. It learns with what train/mappo.cpp does by default, plainly:
  network   GaloppNet of train/networks.h: nn.Conv2d ConvNet 2-16-32-32 (k8 s4 p1, k4 s2 p1,
            k3 s1 p1) + the normalized 6-value state; one GCN layer Linear(A_hat x) with
            A_hat = D^-1/2 (A + I) D^-1/2; per-agent actors (weights [N, in, out], einsum) on
            [embedding, GCN output, one-hot last action] (actor_input concat,
            actor_last_action), blocked moves masked (action_mask blocked); the critic on the
            mean over agents of the embeddings. The parameter names are galopp's, so a
            galopp policy's parameters load into it (python/tests/test_plain_torch_bench.py).
  rollout   K steps of the VecEnv's tensors on the same device (reset by the env itself at
            the time limit), actions sampled by Gumbel-max; rewards times reward_scale
            (0: 1 / free cells) plus reward_tail_coef's stalest-cell term; staggered episode
            starts (stagger_episodes).
  update    GAE(gamma, lambda) with truncation bootstrapping from the finished episodes' last
            observations; value normalization (the moments of every return of the run);
            epochs x minibatches over a permutation of the K x E env-samples; per-minibatch
            advantage normalization; clipped surrogate averaged over agents with the team
            advantage; clipped value loss in normalized units; entropy bonus with the linear
            schedule; gradient clipping to max_grad_norm; Adam (eps 1e-5) with the linear
            learning-rate schedule over total_env_steps.
The hyper-parameters come from the config's train: section (defaults: train/train_config.h);
--envs, --rollout-steps, --epochs, --minibatches, --seed and --set override it. On CUDA, TF32
matmuls and convolutions (precision: tf32, the config's default) and cudnn.benchmark.

Prints one line per update and, at the end, env-steps/s over the timed updates (the warm-up
updates are not timed) with the phase split: rollout s (the K steps and GAE) and learning s
per update, each read after torch.cuda.synchronize(). --json writes the same as a JSON object.
"""
import argparse
import json
import math
import os
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

import galopp
from galopp.files import atomic_write_text

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# ---- 1. The config -----------------------------------------------------------------------------
# The train keys this trainer reads, with train/train_config.h's defaults.
TRAIN_DEFAULTS = {
    "total_env_steps": 30000000, "num_envs": 4096, "rollout_steps": 25, "stagger_episodes": False,
    "gamma": 0.99, "gae_lambda": 0.95, "reward_scale": 0.0, "reward_tail_coef": 0.0,
    "value_norm": True, "value_norm_window": 0, "popart": False, "advantage_norm": True,
    "lr": 2e-3, "lr_schedule": "linear", "clip": 0.2, "value_clip": 0.2,
    "entropy_coef": 0.01, "entropy_schedule": "linear", "entropy_coef_final": 0.0,
    "value_coef": 0.5, "max_grad_norm": 0.5, "epochs": 8, "minibatches": 4,
    "shared_actor": False, "actor_input": "concat", "actor_last_action": True,
    "hidden1": 500, "hidden2": 256, "action_mask": "blocked", "precision": "tf32",
    "cudnn_benchmark": True, "seed": 1, "num_threads": 0,
}
CHOICES = {"lr_schedule": ("linear", "constant"), "entropy_schedule": ("linear", "constant"),
           "actor_input": ("concat", "gcn"), "action_mask": ("blocked", "none"), "precision": ("tf32", "fp32")}


def read_yaml(path):
    """{section: {key: value}} of a config file: PyYAML's, else the two-level subset the
    shipped configs use ("section:" lines, indented "key: value" lines, # comments)."""
    with open(path) as f:
        text = f.read()
    try:
        import yaml
        return yaml.safe_load(text) or {}
    except ImportError:
        pass
    doc, section = {}, None
    for line in text.splitlines():
        body = line.split("#", 1)[0].rstrip()
        if not body.strip():
            continue
        if not body.startswith((" ", "\t")):
            section = doc.setdefault(body.rstrip(":").strip(), {})
        elif section is not None:
            key, _, value = body.strip().partition(":")
            section[key.strip()] = value.strip()
    return doc


def coerce(key, value, source):
    """value (YAML's or --set's text) as the type of the key's default, or a ValueError naming both."""
    default = TRAIN_DEFAULTS[key]
    try:
        if isinstance(default, bool):
            if isinstance(value, bool):
                return value
            if str(value).lower() in ("true", "false"):
                return str(value).lower() == "true"
            raise ValueError
        if isinstance(default, int):
            as_float = float(value)
            if as_float != int(as_float):
                raise ValueError
            return int(as_float)
        if isinstance(default, float):
            return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{source}: {key} = {value!r}: expected a {type(default).__name__}") from None
    value = str(value)
    if key in CHOICES and value not in CHOICES[key]:
        raise ValueError(f"{source}: {key} = {value!r}: expected one of {', '.join(CHOICES[key])} "
                         "(the others are not in this plain trainer)")
    return value


def load_config(path, sets):
    """(galopp.EnvConfig, train hyper-parameters, the train keys read from the file but not used).
    sets: "key=value" overrides, env keys (galopp.EnvConfig.keys()) or train keys."""
    env_cfg = galopp.EnvConfig.from_yaml(path)
    hp, ignored = dict(TRAIN_DEFAULTS), []
    for key, value in (read_yaml(path).get("train") or {}).items():
        if key in hp:
            hp[key] = coerce(key, value, path)
        else:
            ignored.append(key)  # the runner's keys (marks, checkpoints, run_dir) and galopp's machinery
    env_keys = set(galopp.EnvConfig.keys())
    for kv in sets:
        key, eq, value = kv.partition("=")
        if not eq:
            raise ValueError(f"--set {kv!r}: expected KEY=VALUE")
        if key in env_keys:
            env_cfg.set(key, value)
        elif key in hp:
            hp[key] = coerce(key, value, "--set")
        else:
            raise ValueError(f"--set {key}: not an env key ({', '.join(sorted(env_keys))}) nor a train key this "
                             f"trainer reads ({', '.join(sorted(hp))})")
    if hp["popart"] or hp["value_norm_window"] != 0:
        raise ValueError("popart and value_norm_window are not in this plain trainer (value_norm_window: 0, "
                         "popart: false are galopp's defaults)")
    generated = env_cfg.to_dict()["map"] in ("random", "rooms")  # a pool of maps of different free cells
    if generated and (hp["reward_scale"] == 0 or hp["reward_tail_coef"] > 0):
        raise ValueError("map: random and rooms: reward_scale 0 (1 / free cells) and reward_tail_coef need one "
                         "free-cell count (galopp takes the pool's mean); set reward_scale > 0, reward_tail_coef 0")
    T = int(env_cfg.to_dict()["episode_length"])
    K, E, M = hp["rollout_steps"], hp["num_envs"], hp["minibatches"]
    if K < 1 or T % K != 0:
        raise ValueError(f"rollout_steps = {K} must divide episode_length = {T}")
    if E < 1 or M < 1 or (K * E) % M != 0:
        raise ValueError(f"minibatches = {M} must divide rollout_steps x num_envs = {K} x {E} = {K * E}")
    if hp["epochs"] < 1:
        raise ValueError(f"epochs = {hp['epochs']}: expected >= 1")
    return env_cfg, hp, ignored


# ---- 2. The network (train/networks.h's GaloppNet) ------------------------------------------------
class AgentLinear(nn.Module):
    """N independent linear layers: x [B, N, in] -> [B, N, out], initialized as nn.Linear."""

    def __init__(self, num_agents, fan_in, fan_out):
        super().__init__()
        bound = 1.0 / math.sqrt(fan_in)
        self.weight = nn.Parameter(torch.empty(num_agents, fan_in, fan_out).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(num_agents, fan_out).uniform_(-bound, bound))

    def forward(self, x):
        return torch.einsum("bni,nio->bno", x, self.weight) + self.bias


class GaloppNet(nn.Module):
    MASKED_LOGIT = -1e9  # finite, so that p log p stays 0 for a blocked move

    def __init__(self, num_agents, window, height, width, episode_length, hidden1=500, hidden2=256,
                 actor_concat=True, last_action=True, mask_blocked=True, shared_actor=False):
        super().__init__()
        self.height, self.width, self.episode_length = height, width, episode_length
        self.actor_concat, self.last_action, self.mask_blocked = actor_concat, last_action, mask_blocked
        self.conv1 = nn.Conv2d(2, 16, 8, stride=4, padding=1)
        self.conv2 = nn.Conv2d(16, 32, 4, stride=2, padding=1)
        self.conv3 = nn.Conv2d(32, 32, 3, stride=1, padding=1)
        with torch.no_grad():
            feat = self.conv3(self.conv2(self.conv1(torch.zeros(1, 2, window, window)))).numel()
        d = feat + 6
        self.gcn = nn.Linear(d, d)
        actor_in = (2 * d if actor_concat else d) + (5 if last_action else 0)
        layer = (lambda i, o: nn.Linear(i, o)) if shared_actor else (lambda i, o: AgentLinear(num_agents, i, o))
        prefix = "actor" if shared_actor else "agent"
        for name, (i, o) in zip((prefix + "1", prefix + "2", prefix + "3"),
                                ((actor_in, hidden1), (hidden1, hidden2), (hidden2, 5))):
            setattr(self, name, layer(i, o))
        self.actor = [getattr(self, prefix + str(j)) for j in (1, 2, 3)]
        self.critic1 = nn.Linear(d, hidden1)
        self.critic2 = nn.Linear(hidden1, hidden2)
        self.critic3 = nn.Linear(hidden2, 1)

    def normalize_state(self, state):
        # mu / (size - 1); covariance entries sign(s) log1p(|s|) / log1p(T / 2) (docs/TRAINING.md).
        mu_r = state[..., 0:1] / max(1, self.height - 1)
        mu_c = state[..., 1:2] / max(1, self.width - 1)
        cov = state[..., 2:6]
        cov = torch.sign(cov) * torch.log1p(cov.abs()) / math.log1p(0.5 * self.episode_length)
        return torch.cat([mu_r, mu_c, cov], -1)

    def embed(self, obs, state):
        """obs [B, N, 2, g, g], state [B, N, 6] -> [B, N, feat + 6]"""
        B, N = obs.shape[:2]
        x = obs.reshape(B * N, *obs.shape[2:])
        x = F.relu(self.conv3(F.relu(self.conv2(F.relu(self.conv1(x))))))
        return torch.cat([x.reshape(B, N, -1), self.normalize_state(state)], -1)

    @staticmethod
    def normalized_adjacency(adjacency):
        """D^-1/2 (A + I) D^-1/2 from uint8 [B, N, N]"""
        a = adjacency.float() + torch.eye(adjacency.shape[-1], device=adjacency.device)
        inv_sqrt_deg = a.sum(-1).rsqrt()
        return inv_sqrt_deg.unsqueeze(-1) * a * inv_sqrt_deg.unsqueeze(-2)

    @staticmethod
    def blocked_moves(obs):
        """bool [B, N, 5]: stay, up, down, left, right; a move is blocked where the local map
        beside the centre reads -1 (an obstacle or off the grid)."""
        local, c = obs[:, :, 0], obs.shape[-1] // 2
        blocked = torch.stack([local[..., c - 1, c], local[..., c + 1, c], local[..., c, c - 1], local[..., c, c + 1]],
                              -1) < -0.5
        return F.pad(blocked, (1, 0))  # stay is never blocked

    def actor_logits(self, obs, emb, adjacency, last_action):
        h = self.gcn(torch.bmm(self.normalized_adjacency(adjacency), emb))
        if self.actor_concat:
            h = torch.cat([emb, h], -1)
        if self.last_action:
            h = torch.cat([h, F.one_hot(last_action.long(), 5).to(h.dtype)], -1)
        h = F.relu(self.actor[0](h))
        h = F.relu(self.actor[1](h))
        logits = self.actor[2](h)
        return logits.masked_fill(self.blocked_moves(obs), self.MASKED_LOGIT) if self.mask_blocked else logits

    def critic_value(self, emb):
        h = F.relu(self.critic1(emb.mean(1)))
        return self.critic3(F.relu(self.critic2(h))).squeeze(-1)

    def forward(self, obs, state, adjacency, last_action):
        """-> logits [B, N, 5], value [B] (normalized units)"""
        emb = self.embed(obs, state)
        return self.actor_logits(obs, emb, adjacency, last_action), self.critic_value(emb)

    def value(self, obs, state):
        return self.critic_value(self.embed(obs, state))


def make_net(env, hp):
    return GaloppNet(env.num_agents, env.window, env.height, env.width, env.episode_length, hp["hidden1"],
                     hp["hidden2"], hp["actor_input"] == "concat", hp["actor_last_action"],
                     hp["action_mask"] == "blocked", hp["shared_actor"])


# ---- 3. The value normalizer (train/value_norm.cpp, window 0) -----------------------------------------
class ValueNorm:
    """Running mean and variance of every return so far, float64 on the device."""

    def __init__(self, device):
        self.mean = torch.zeros((), dtype=torch.float64, device=device)
        self.var = torch.ones((), dtype=torch.float64, device=device)
        self.count = torch.full((), 1e-4, dtype=torch.float64, device=device)

    def update(self, x):
        x = x.double()
        n, batch_mean, batch_var = x.numel(), x.mean(), x.var(unbiased=False)
        total = self.count + n
        w = n / total
        delta = batch_mean - self.mean
        self.mean = self.mean + w * delta
        self.var = (1 - w) * self.var + w * batch_var + w * (1 - w) * delta ** 2
        self.count = total

    def normalize(self, x):
        return ((x.double() - self.mean) / (self.var + 1e-8).sqrt()).float()

    def denormalize(self, x):
        return (x.double() * (self.var + 1e-8).sqrt() + self.mean).float()


# ---- 4. GAE ----------------------------------------------------------------------------------------
def compute_gae(rewards, values, dones, final_values, last_value, gamma, lam):
    """[K, E] advantages. Where dones[k] the episode was truncated by the time limit: the step
    bootstraps from final_values[k] (its last observation's value) and the trace stops there."""
    K = rewards.shape[0]
    adv = torch.empty_like(rewards)
    running = torch.zeros_like(last_value)
    for k in reversed(range(K)):
        next_value = last_value if k == K - 1 else values[k + 1]
        alive = 1.0 - dones[k]
        delta = rewards[k] + gamma * (alive * next_value + dones[k] * final_values[k]) - values[k]
        running = delta + gamma * lam * alive * running
        adv[k] = running
    return adv


# ---- 5. The trainer ----------------------------------------------------------------------------------
class PlainMappo:
    def __init__(self, env_cfg, hp, device, compile_net=False):
        self.hp, self.device = hp, torch.device(device)
        torch.manual_seed(hp["seed"])
        if self.device.type == "cuda":
            torch.backends.cuda.matmul.allow_tf32 = hp["precision"] == "tf32"
            torch.backends.cudnn.allow_tf32 = hp["precision"] == "tf32"
            torch.backends.cudnn.benchmark = hp["cudnn_benchmark"]
        E, K = hp["num_envs"], hp["rollout_steps"]
        self.env = galopp.VecEnv(env_cfg, E, device, hp["seed"], hp["num_threads"])
        env = self.env
        self.T, self.N = env.episode_length, env.num_agents
        # The env's buffers, written in place by every step (read here without copies).
        self.b = {k: env.buffer(k) for k in ("obs", "state", "adjacency", "reward", "done", "t", "actions",
                                             "final_obs", "final_state", "penalty", "episode_stats")}
        if hp["stagger_episodes"]:  # env e starts at time e T / E
            self.b["t"].copy_((torch.arange(E, device=self.device) * self.T // E).int())
        free = env.max_free_cells
        self.reward_scale = hp["reward_scale"] if hp["reward_scale"] > 0 else 1.0 / free
        self.tail_scale = hp["reward_tail_coef"] * free * self.reward_scale
        self.net = make_net(env, hp).to(self.device)
        self.policy, self.critic = self.net, self.net.value
        if compile_net:
            self.policy = torch.compile(self.net, dynamic=False)
            self.critic = torch.compile(self.net.value, dynamic=False)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=hp["lr"], eps=1e-5)
        self.value_norm = ValueNorm(self.device)
        self.total_updates = max(1, -(-hp["total_env_steps"] // (E * K)))
        self.updates = 0
        f32 = dict(dtype=torch.float32, device=self.device)
        g = env.window
        self.ro = {
            "obs": torch.zeros(K, E, self.N, 2, g, g, **f32), "state": torch.zeros(K, E, self.N, 6, **f32),
            "adj": torch.zeros(K, E, self.N, self.N, dtype=torch.uint8, device=self.device),
            "actions": torch.zeros(K, E, self.N, dtype=torch.int64, device=self.device),
            "last": torch.zeros(K, E, self.N, dtype=torch.int64, device=self.device),
            "logp": torch.zeros(K, E, self.N, **f32),
            **{k: torch.zeros(K, E, **f32) for k in ("values", "raw_values", "rewards", "dones", "final_values")},
        }

    def value(self, obs, state):
        """The critic's prediction in return units."""
        v = self.critic(obs, state)
        return self.value_norm.denormalize(v) if self.hp["value_norm"] else v

    @torch.no_grad()
    def collect_rollout(self):
        """K steps of every env into self.ro; returns (advantages, returns) [K, E] and the mean
        return of the episodes that finished (None if none)."""
        hp, ro, b = self.hp, self.ro, self.b
        self.net.eval()
        for k in range(hp["rollout_steps"]):
            ro["obs"][k].copy_(b["obs"])
            ro["state"][k].copy_(b["state"])
            ro["adj"][k].copy_(b["adjacency"])
            # The actors' last action: the env's action buffer, stay at an episode's first step.
            started = b["done"].bool() | (b["t"] == 0)
            ro["last"][k].copy_(b["actions"].masked_fill(started.unsqueeze(-1), 0))
            logits, v = self.policy(ro["obs"][k], ro["state"][k], ro["adj"][k], ro["last"][k])
            gumbel = -torch.empty_like(logits).exponential_().log()
            a = (logits + gumbel).argmax(-1)
            ro["actions"][k] = a
            ro["logp"][k] = logits.log_softmax(-1).gather(-1, a.unsqueeze(-1)).squeeze(-1)
            ro["raw_values"][k] = v
            ro["values"][k] = self.value_norm.denormalize(v) if hp["value_norm"] else v
            b["actions"].copy_(a)
            self.env.step_inplace()
            ro["rewards"][k] = b["reward"] * self.reward_scale
            if self.tail_scale > 0:  # the stalest cell's R, weighted as c x (free cells) cells
                ro["rewards"][k] += self.tail_scale * b["penalty"].flatten(1).amin(1)
            ro["dones"][k] = b["done"]
        # K <= T: at most one finished episode per env per rollout, its last observation in final_*.
        ro["final_values"].copy_(ro["dones"] * self.value(b["final_obs"], b["final_state"]).unsqueeze(0))
        last_value = self.value(b["obs"], b["state"])
        adv = compute_gae(ro["rewards"], ro["values"], ro["dones"], ro["final_values"], last_value, hp["gamma"],
                          hp["gae_lambda"])
        finished = ro["dones"].amax(0).bool()
        n_finished = int(finished.sum())
        episode_return = float(b["episode_stats"][finished, 0].mean()) if n_finished else None
        return adv, adv + ro["values"], episode_return

    def schedule(self):
        f = min(1.0, self.updates / self.total_updates)
        hp = self.hp
        lr = hp["lr"] * max(0.0, 1.0 - f) if hp["lr_schedule"] == "linear" else hp["lr"]
        ent = hp["entropy_coef"] + f * (hp["entropy_coef_final"] - hp["entropy_coef"]) \
            if hp["entropy_schedule"] == "linear" else hp["entropy_coef"]
        return lr, ent

    def learn(self, advantages, returns):
        """epochs x minibatches of the clipped objective; returns the mean diagnostics."""
        hp, ro = self.hp, self.ro
        self.net.train()
        lr, ent_coef = self.schedule()
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        if hp["value_norm"]:
            self.value_norm.update(returns)
        targets = self.value_norm.normalize(returns) if hp["value_norm"] else returns
        var_ret = returns.var()
        explained_variance = float(1 - (returns - ro["values"]).var() / var_ret) if var_ret > 0 else 0.0
        n = advantages.numel()
        flat = {k: v.flatten(0, 1) for k, v in ro.items()}
        adv_flat, targets_flat = advantages.flatten(), targets.flatten()
        mb = n // hp["minibatches"]
        sums = torch.zeros(6, device=self.device)
        for _ in range(hp["epochs"]):
            perm = torch.randperm(n, device=self.device)
            for m in range(hp["minibatches"]):
                idx = perm[m * mb:(m + 1) * mb]
                adv = adv_flat[idx]
                if hp["advantage_norm"]:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                logits, values = self.policy(flat["obs"][idx], flat["state"][idx], flat["adj"][idx], flat["last"][idx])
                logp_all = logits.log_softmax(-1)
                logp = logp_all.gather(-1, flat["actions"][idx].unsqueeze(-1)).squeeze(-1)
                entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
                log_ratio = logp - flat["logp"][idx]
                ratio = log_ratio.exp()
                a = adv.unsqueeze(1)  # the team advantage, for every agent
                policy_loss = -torch.min(ratio * a, ratio.clamp(1 - hp["clip"], 1 + hp["clip"]) * a).mean()
                tgt, old = targets_flat[idx], flat["raw_values"][idx]
                value_loss = (values - tgt) ** 2
                if hp["value_clip"] > 0:
                    clipped = old + (values - old).clamp(-hp["value_clip"], hp["value_clip"])
                    value_loss = torch.max(value_loss, (clipped - tgt) ** 2)
                value_loss = 0.5 * value_loss.mean()
                loss = policy_loss + hp["value_coef"] * value_loss - ent_coef * entropy
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                grad_norm = nn.utils.clip_grad_norm_(self.net.parameters(), hp["max_grad_norm"])
                self.optimizer.step()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clipfrac = ((ratio - 1).abs() > hp["clip"]).float().mean()
                    sums += torch.stack([policy_loss, value_loss, entropy, approx_kl, clipfrac, grad_norm]).detach()
        means = (sums / (hp["epochs"] * hp["minibatches"])).tolist()  # one read-back per update
        names = ("policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac", "grad_norm")
        return dict(zip(names, means), explained_variance=explained_variance, lr=lr)

    def sync(self):
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)

    def update(self):
        """One rollout and one learning phase; returns the log row with its phase times."""
        self.sync()
        start = time.perf_counter()
        advantages, returns, episode_return = self.collect_rollout()
        self.sync()
        learn_start = time.perf_counter()
        log = self.learn(advantages, returns)
        self.sync()
        end = time.perf_counter()
        self.updates += 1
        return dict(log, update=self.updates, rollout_s=learn_start - start, learn_s=end - learn_start,
                    episode_return=episode_return)


# ---- 6. The timed loop -------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", choices=["cpu", "cuda"])
    ap.add_argument("--config", default=os.path.join(ROOT, "configs", "open_room.yaml"))
    ap.add_argument("--envs", type=int, help="num_envs E (default: the config's)")
    ap.add_argument("--rollout-steps", type=int, help="rollout_steps K (default: the config's)")
    ap.add_argument("--epochs", type=int, help="default: the config's")
    ap.add_argument("--minibatches", type=int, help="default: the config's")
    ap.add_argument("--updates", type=int, default=10, help="timed updates")
    ap.add_argument("--warmup", type=int, default=3, help="untimed updates before them (cuDNN's and torch.compile's "
                    "first shapes)")
    ap.add_argument("--compile", action="store_true", help="torch.compile the network (dynamic=False)")
    ap.add_argument("--seed", type=int, help="default: the config's")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an env or train key of the config (repeatable)")
    ap.add_argument("--json", help="write the result (config, per-update rows, the timed summary) here")
    args = ap.parse_args(argv)
    if args.device == "cuda" and not torch.cuda.is_available():
        ap.error("--device cuda: torch sees no CUDA device")
    if args.updates < 1 or args.warmup < 0:
        ap.error(f"--updates {args.updates} (>= 1), --warmup {args.warmup} (>= 0)")
    flags = {"num_envs": args.envs, "rollout_steps": args.rollout_steps, "epochs": args.epochs,
             "minibatches": args.minibatches, "seed": args.seed}
    sets = args.set + [f"{k}={v}" for k, v in flags.items() if v is not None]
    env_cfg, hp, ignored = load_config(args.config, sets)
    trainer = PlainMappo(env_cfg, hp, args.device, args.compile)
    E, K = hp["num_envs"], hp["rollout_steps"]
    params = sum(p.numel() for p in trainer.net.parameters())
    print(f"plain torch MAPPO: {E} envs x {K} steps, {hp['epochs']} epochs x {hp['minibatches']} minibatches on "
          f"{args.device}{' (torch.compile)' if args.compile else ''}; {params} parameters; "
          f"train keys not read: {', '.join(ignored) or 'none'}", flush=True)
    rows = []
    for i in range(args.warmup + args.updates):
        r = trainer.update()
        r["timed"] = i >= args.warmup
        rows.append(r)
        ret = f"{r['episode_return']:.4g}" if r["episode_return"] is not None else "-"
        print(f"update {r['update']}{'' if r['timed'] else ' (warm-up)'} | "
              f"sps {E * K / (r['rollout_s'] + r['learn_s']):.0f} | rollout {r['rollout_s']:.3f} s | "
              f"learn {r['learn_s']:.3f} s | return {ret} | ent {r['entropy']:.3f} | kl {r['approx_kl']:.4f} | "
              f"clipfrac {r['clipfrac']:.3f} | ev {r['explained_variance']:.3f}", flush=True)
    timed = [r for r in rows if r["timed"]]
    rollout_s = sum(r["rollout_s"] for r in timed) / len(timed)
    learn_s = sum(r["learn_s"] for r in timed) / len(timed)
    sps = E * K / (rollout_s + learn_s)
    print(f"plain torch MAPPO: {sps:.1f} env-steps/s over {len(timed)} timed updates | rollout {rollout_s:.4f} s "
          f"| learning {learn_s:.4f} s per update", flush=True)
    if args.json:
        out = {"trainer": "plain+compile" if args.compile else "plain", "device": args.device,
               "config": args.config, "sets": args.set, "train": hp, "env": env_cfg.to_dict(),
               "parameters": params, "warmup": args.warmup, "updates": args.updates, "env_steps_per_s": sps,
               "rollout_s": rollout_s, "learn_s": learn_s, "rows": rows, "torch": torch.__version__}
        atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
