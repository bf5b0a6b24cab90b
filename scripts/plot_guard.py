#!/usr/bin/env python3
"""The staleness guard's view of a sweep (train keys keep_best, keep_best_guard_staleness): per
seed, the argmax policy's worst staleness at each mark on the validation episodes
(run_dir/validation.csv, which choose the policy) and on the marks' evaluation episodes
(run_dir/evals.csv, env seed 0), GS's worst staleness on each as a dashed line, the kept mark
(best.json) circled. One panel per seed; PNG and SVG.

    python3 scripts/plot_guard.py SWEEP_DIR --out docs/results/x/guard [--variant NAME]
"""
import argparse
import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def rows(path: Path, policy: str):
    with open(path) as f:
        return [(int(r["env_steps"]), float(r["worst_staleness_max"])) for r in csv.DictReader(f)
                if r["policy"] == policy]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep")
    ap.add_argument("--out", required=True, help="output path without extension")
    ap.add_argument("--variant", default=None, help="only this variant's runs")
    a = ap.parse_args(argv)
    root = Path(a.sweep) / "runs"
    if not root.is_dir():
        raise SystemExit(f"plot_guard: {root}: no such folder (a sweep's output holds runs/)")
    # A run has its validation rows and keep_best's choice once its first mark is done.
    runs = sorted(p for p in root.iterdir()
                  if (p / "validation.csv").exists() and (p / "best.json").exists()
                  and (a.variant is None or p.name.startswith(a.variant + "__")))
    if not runs:
        raise SystemExit(f"plot_guard: no run with a validation.csv and a best.json under {root}")
    cols = min(3, len(runs))
    lines = (len(runs) + cols - 1) // cols
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 3.2 * lines), squeeze=False, sharey=True)
    for ax, run in zip(axes.flat, runs):
        val, ev = run / "validation.csv", run / "evals.csv"
        best = json.loads((run / "best.json").read_text())
        kept = best["env_steps"]
        validation = rows(val, "galopp")
        for marks, path, label, colour in (
                (validation, val, f"validation (env seed {best.get('validation_seed', 1)})", "tab:blue"),
                (rows(ev, "galopp"), ev, "marks (env seed 0)", "tab:orange")):
            pts = [(s / 1e6, w) for s, w in marks if s > 0]
            ax.plot([x for x, _ in pts], [y for _, y in pts], "o-", ms=3, color=colour, label=f"argmax, {label}")
            ax.axhline(rows(path, "gs")[0][1], ls="--", color=colour, lw=1, label=f"GS, {label}")
        k = [w for s, w in validation if s == kept]
        ax.plot([kept / 1e6], k, "o", ms=11, mfc="none", mec="black", label="kept mark")
        ax.set_title(run.name)
        ax.set_xlabel("env-steps (millions)")
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("worst staleness (steps)")
    for ax in list(axes.flat)[len(runs):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8)
    fig.suptitle("Worst staleness at each mark (max over the episodes) and the mark the guard kept")
    fig.tight_layout(rect=(0, 0.07, 1, 0.95))
    for ext in ("png", "svg"):
        fig.savefig(f"{a.out}.{ext}", dpi=90)
        print(f"plot_guard: wrote {a.out}.{ext}")


if __name__ == "__main__":
    main()
