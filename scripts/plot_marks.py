#!/usr/bin/env python3
"""Curves of the evaluation marks (run_dir/evals.csv, train key eval_every) of one or more
sweeps: R_avg of the argmax and the sampled policy against env-steps, one line per seed,
GS's R_avg on the same episodes as a dashed line; one panel per sweep. PNG and SVG.

    python3 scripts/plot_marks.py SWEEP_DIR|RUN_DIR [...] --out docs/results/x/curves [--variant NAME]
"""
import argparse
import importlib.util
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


_spec = importlib.util.spec_from_file_location("marks_budget", Path(__file__).resolve().parent / "marks_budget.py")
marks_budget = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(marks_budget)


def load(run_dir: Path):
    """GS's R_avg and {policy: [(env-steps in millions, R_avg)]} in the units of unit()."""
    gs_row, marks = marks_budget.read_marks(run_dir)
    gs = gs_row["r_avg"]
    scale = unit(gs)[0]
    curves = {}
    for steps, by_policy in marks.items():
        for policy, r in by_policy.items():
            curves.setdefault(policy, []).append((steps / 1e6, r["r_avg"] / scale))
    return gs / scale, curves, unit(gs)


def unit(gs: float):
    """Returns plotted in millions (paper-size maps) or thousands (the quick preset)."""
    return (1e6, "millions", "M") if abs(gs) >= 1e6 else (1e3, "thousands", "k")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("sweeps", nargs="+", type=Path)
    p.add_argument("--out", required=True, help="output path without extension")
    p.add_argument("--variant", default=None, help="only runs of this variant")
    p.add_argument("--ymin", type=float, default=None, help="lower y limit in the plot's units (marks below are clipped)")
    a = p.parse_args()
    fig, axes = plt.subplots(1, len(a.sweeps), figsize=(5.2 * len(a.sweeps), 4.2), squeeze=False)
    for ax, sweep in zip(axes[0], a.sweeps):
        runs = marks_budget.run_dirs(sweep, a.variant, who="plot_marks")
        gs = None
        for i, run in enumerate(runs):
            gs, curves, (_, unit_name, suffix) = load(run)
            color = f"C{i}"
            seed = run.name.split("__s")[-1] if "__s" in run.name else "1"
            for policy, style in (("galopp", "-o"), ("galopp-sampled", "--s")):
                xs, ys = zip(*curves.get(policy, []))
                label = f"seed {seed} {'argmax' if policy == 'galopp' else 'sampled'}"
                ax.plot(xs, ys, style, color=color, ms=3, lw=1.2, label=label)
        ax.axhline(gs, color="k", ls=":", lw=1.5, label=f"GS ({gs:.2f}{suffix})")
        ax.set_title(sweep.name)
        ax.set_xlabel("training env-steps (millions)")
        ax.set_ylabel(f"R_avg at the marks ({unit_name}; higher is better)")
        lo = a.ymin if a.ymin is not None else 3.0 * gs
        ax.set_ylim(lo, 0.5 * gs)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "svg"):
        fig.savefig(out.with_suffix("." + ext), dpi=110)
    print(f"wrote {out}.png and .svg")


if __name__ == "__main__":
    main()
