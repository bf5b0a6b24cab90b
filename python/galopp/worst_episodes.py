"""The evaluation's episodes one by one: which argmax episodes are worst, and what the agents
do in one of them (how the looping episodes of docs/results/quick_cpu were found). Needs the
extension (PYTHONPATH=build/python).

    python3 -m galopp.worst_episodes RUN_DIR              # worst 5, GS beside
    python3 -m galopp.worst_episodes RUN_DIR --trace 57   # one episode, step by step
    python3 -m galopp.worst_episodes RUN_DIR --staleness  # the cells left unseen longest

RUN_DIR holds the run's config.yaml and policy.pt. Episodes are the paper's protocol's: env
seed 0 (--seed), episode k of env k, T steps each, so episode k here is episode k of
`galopp eval` and of the run's eval.json (with --episodes at most 1024, one round).
"""
import argparse

import torch
import yaml

import galopp


def main():
    ap = argparse.ArgumentParser(prog="python -m galopp.worst_episodes", description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sampled", action="store_true", help="the sampled policy instead of argmax")
    ap.add_argument("--trace", type=int, default=None, help="print this episode step by step")
    ap.add_argument("--every", type=int, default=1, help="with --trace: every this many steps")
    ap.add_argument("--staleness", action="store_true",
                    help="per policy, the episodes with the worst staleness: which cell, when, when it was seen again")
    args = ap.parse_args()
    if args.episodes > 1024:
        ap.error("--episodes: at most 1024 (one round of the evaluation)")
    with open(f"{args.run_dir}/config.yaml") as f:
        cfg = galopp.EnvConfig.from_dict(yaml.safe_load(f)["env"])
    policy = galopp.load_policy(f"{args.run_dir}/policy.pt", "cpu")
    E = args.episodes
    gs_worst = None
    for name in ("gs", "galopp"):  # GS first: its worst staleness is the bar
        env = galopp.VecEnv(cfg, E, "cpu", args.seed)
        T, W = env.episode_length, env.buffer("penalty").shape[2]
        ret = torch.zeros(E, dtype=torch.float64)
        stale = torch.zeros(E)                        # max over steps and cells of -R
        where = torch.zeros(E, 3, dtype=torch.int64)  # (t, row, col) where it was reached
        seen_by = torch.zeros(E, dtype=torch.int64)   # step the worst cell was fresh again (-1: never)
        for t in range(T):
            before = env.buffer("position").clone()
            actions = policy.act(env, args.sampled).clone() if name == "galopp" else env.baseline_actions("gs").clone()
            env.step_inplace()
            b = env.buffers()
            ret += b["reward"].double()
            if args.staleness and t < T - 1:  # the last step's buffers hold the next episode
                s = -b["penalty"].reshape(E, -1)
                m, idx = s.max(1)
                up = m > stale
                stale = torch.where(up, m, stale)
                where[up] = torch.stack([torch.full_like(idx, t), idx // W, idx % W], 1)[up]
                seen_by[up] = -1
                fresh = s.gather(1, (where[:, 1] * W + where[:, 2]).unsqueeze(1)).squeeze(1) == 0
                seen_by = torch.where((seen_by < 0) & fresh & ~up, torch.full_like(seen_by, t), seen_by)
            w = args.trace
            if name == "galopp" and w is not None and t % args.every == 0 and t < T - 1:
                print(f"t {t:4d} actions {actions[w].tolist()} from {before[w].tolist()} to "
                      f"{b['position'][w].tolist()} localized {b['localized'][w].tolist()} reward {float(b['reward'][w]):.0f}")
        exact = env.buffer("episode_stats")[:, 4].clone()  # the env's own worst staleness (SPEC 13), last step included
        order = ret.argsort()
        worst = [(int(i), round(float(ret[i]))) for i in order[:5]]
        print(f"{name}: mean R_avg {float(ret.mean()):.6g}; worst 5 (episode, R): {worst}")
        if args.staleness:
            # Which cell, reached when, and when it was seen again.
            for e in exact.argsort(descending=True, stable=True)[:5].tolist():
                t, r, c = where[e].tolist()
                again = "never" if seen_by[e] < 0 else f"at t {int(seen_by[e])}"
                # The last step is not traced (its buffers hold the next episode): exact may be 1 more.
                print(f"  episode {e}: staleness {float(exact[e]):.0f} (cell ({r}, {c}) at {float(stale[e]):.0f} at t {t}; "
                      f"fresh again {again})")
            if gs_worst is None:
                gs_worst = float(exact.max())
            print(f"  worst staleness over episodes: {float(exact.max()):.0f}; episodes above GS's worst "
                  f"({gs_worst:.0f}): {int((exact > gs_worst).sum())}")


if __name__ == "__main__":
    main()
