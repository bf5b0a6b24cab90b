"""Run a baseline on one environment and render the episode as a montage of frames.

    PYTHONPATH=build/python python3 examples/render_episode.py --policy gs --map four_room --out gs.png
"""
import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import galopp  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--policy", default="gs", choices=["rs", "rsec", "gs"])
    p.add_argument("--map", default="four_room")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--out", default="episode.png")
    args = p.parse_args()
    env = galopp.VecEnv(galopp.EnvConfig(map=args.map), num_envs=1, seed=3)
    every = max(1, args.steps // args.frames)
    images, total = [], 0.0
    for t in range(1, args.steps + 1):
        env.step(env.baseline_actions(args.policy))
        total += float(env.reward[0])
        if t % every == 0 and len(images) < args.frames:
            images.append((t, env.render(0, 8).numpy()))
    cols = min(4, len(images))
    rows = (len(images) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, (t, img) in zip(axes.flat, images):
        ax.imshow(img)
        ax.set_title(f"t = {t}", fontsize=9)
    fig.suptitle(f"{args.policy.upper()} on {args.map}: return {total:.0f} over {args.steps} steps")
    fig.tight_layout()
    fig.savefig(args.out, dpi=90)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
