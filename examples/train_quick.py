"""Train GALOPP from Python on the quick preset's setting and plot the learning curve.

    PYTHONPATH=build/python python3 examples/train_quick.py --steps 160000 --out curve.png
"""
import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import galopp  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=160000)
    p.add_argument("--envs", type=int, default=32)
    p.add_argument("--out", default="learning_curve.png")
    args = p.parse_args()
    env_cfg = galopp.EnvConfig(map="small_room", num_agents=2, num_anchors=1, sensing_range=5, comm_range=8,
                               episode_length=100)
    trainer = galopp.Trainer(env_cfg, {"num_envs": args.envs, "rollout_steps": 50, "total_env_steps": args.steps,
                                       "lr": 5e-4, "gamma": 0.95, "device": "cpu", "run_dir": "/tmp/galopp_example"})
    steps, returns = [], []
    while trainer.env_steps < args.steps:
        log = trainer.update()
        if log["episode_return"] is not None:
            steps.append(log["env_steps"])
            returns.append(log["episode_return"])
            print(f"env-steps {log['env_steps']:>8}  return {log['episode_return']:>10.0f}  entropy {log['entropy']:.3f}")
    rs = galopp.evaluate(env_cfg, "rs", episodes=50)["episode_return"][0]
    gs = galopp.evaluate(env_cfg, "gs", episodes=50)["episode_return"][0]
    learned = galopp.evaluate(env_cfg, trainer.policy(), episodes=50, sampled=True)["episode_return"][0]
    print(f"evaluation (50 episodes): galopp-sampled {learned:.0f}, RS {rs:.0f}, GS {gs:.0f}")
    plt.figure(figsize=(6, 4))
    plt.plot(steps, returns, label="GALOPP (training episodes)")
    plt.axhline(rs, color="gray", ls="--", label="RS")
    plt.axhline(gs, color="green", ls="--", label="GS")
    plt.xlabel("env-steps")
    plt.ylabel("episode return")
    plt.legend()
    plt.tight_layout()
    plt.savefig(args.out, dpi=100)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
