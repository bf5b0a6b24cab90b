#!/usr/bin/env python3
"""Learning curve of a galopp run: mean episode return per update (progress.csv) against
env-steps, with the baselines' R_avg from the run's eval.json as horizontal lines.

    python3 scripts/plot_curve.py RUN_DIR [--out RUN_DIR/learning_curve.png] [--title ...]
"""
import argparse
import csv
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("run_dir")
    p.add_argument("--out", default=None)
    p.add_argument("--title", default=None)
    a = p.parse_args()
    steps, returns = [], []
    with open(os.path.join(a.run_dir, "progress.csv")) as f:
        for row in csv.DictReader(f):
            if row["episode_return"]:
                steps.append(int(row["env_steps"]))
                returns.append(float(row["episode_return"]))
    if not steps:
        raise SystemExit(f"{a.run_dir}/progress.csv has no finished episodes yet")
    eval_path = os.path.join(a.run_dir, "eval.json")
    results = []
    if os.path.exists(eval_path):
        with open(eval_path) as f:
            results = json.load(f)["results"]
    means = {r["policy"]: r["episode_return"]["mean"] for r in results}
    # Left: the whole run (symmetric log scale); right: linear, zoomed on GS and the end.
    fig, axes = plt.subplots(1, 2 if "gs" in means else 1, figsize=(12 if "gs" in means else 7, 4), squeeze=False)
    colors = {"gs": "C3", "rsec": "C2", "rs": "C7", "galopp": "C0", "galopp-sampled": "C9"}
    for k, ax in enumerate(axes[0]):
        ax.plot(steps, returns, label="GALOPP (training, sampled actions)", color="C0")
        for r in results:
            mean = r["episode_return"]["mean"]
            style = ":" if r["policy"].startswith("galopp") else "--"
            ax.axhline(mean, ls=style, color=colors.get(r["policy"], "k"), label=f"{r['policy']} eval: {mean:.4g}")
        ax.set_xlabel("env-steps")
        ax.set_ylabel("episode return (closer to 0 is better)")
        ax.grid(alpha=0.3)
        if k == 0:
            ax.set_title(a.title or os.path.basename(os.path.normpath(a.run_dir)), fontsize=10)
            ax.set_yscale("symlog", linthresh=max(1.0, abs(min(returns)) / 1000))
            ax.legend(fontsize=8, loc="lower right")
        else:
            top = max(max(returns), *means.values())
            ax.set_ylim(1.5 * means["gs"], top + 0.25 * abs(top))
            ax.set_title("zoom: linear scale around GS", fontsize=10)
    fig.tight_layout()
    out = a.out or os.path.join(a.run_dir, "learning_curve.png")
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
