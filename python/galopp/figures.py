"""galopp figures: the studies' figures and every learning curve, drawn one way.

    python3 -m galopp.figures studies --out runs/studies [--only NAME[,NAME]] [--seeds 1[,2]] [--seeds NAME=1 ...] [--svg]
    python3 -m galopp.figures curves SWEEP_DIR|RUN_DIR [...] --out PATH [--variant NAME] [--ymin Y] [--svg]
    python3 -m galopp.figures guard SWEEP_DIR --out PATH [--variant NAME] [--svg]
    python3 -m galopp.figures generalist EVAL_DIR --out PATH [--svg]

studies: per study OUT/<study>/figure.png like the paper's (lines over the swept parameter, or
bars), with error bars of one standard deviation over seeds and episodes pooled, and
OUT/<study>/curves.png, the learning curves of every configuration from its runs' evaluation
marks (OUT/<study>/runs/*/evals.csv: a suite's own folder, not the curated one, which keeps no
runs). --seeds draws only those training seeds (as galopp.report --seeds reports them).

curves: the evaluation marks (run_dir/evals.csv, train key eval_every) of one or more sweeps
(galopp.sweep folders) or run dirs: R_avg of the argmax and the sampled policy against
env-steps, one line per seed, GS's R_avg on the same episodes dotted; one panel per argument.

guard: the staleness guard's view of a sweep (train keys keep_best, keep_best_guard_staleness):
per seed, the argmax policy's worst staleness at each mark on the validation episodes
(validation.csv, which choose the policy) and on the marks' episodes (evals.csv, env seed 0),
GS's on each dashed, the kept mark (best.json) circled.

generalist: a generalist's zero-shot evaluation (galopp.generalist's generalist.json files in
EVAL_DIR and its subfolders): left, the gain over GS on each shipped map and on the held-out
plans (their mean) of the planner, the map's specialist and the generalist's argmax and sampled
policies (bars: the mean over the generalist's seeds, dots: each seed); right, each plan's gain
of the argmax policy (mean over seeds, sorted) with the planner's on the plans it played.

PNG, and SVG beside it with --svg, each written atomically (galopp.files); a figure that cannot
be written ends the command with one line naming it, exit status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import files, studies  # noqa: E402
from .sweep import read_evals, run_dirs  # noqa: E402

POLICY_STYLE = {  # label, colour, marker
    "galopp": ("GALOPP (argmax)", "C0", "o"),
    "galopp-sampled": ("GALOPP (sampled)", "C9", "s"),
    "gs": ("GS", "k", "D"),
    "rsec": ("RSEC", "C2", "^"),
    "rs": ("RS", "C7", "v"),
}
ORDER = ["galopp", "galopp-sampled", "gs", "rsec", "rs"]
RETURN_NOTE = "sum over the episode of the team reward"


def scale_of(values) -> tuple[float, str]:
    top = max((abs(v) for v in values if v is not None and math.isfinite(v)), default=1.0)
    if top >= 1e6:
        return 1e6, "millions"
    if top >= 1e3:
        return 1e3, "thousands"
    return 1.0, ""


def r_label(unit: str) -> str:
    return f"R_avg{' (' + unit + ')' if unit else ''}\nmean episode return, higher is better"


SVG = False  # --svg: an SVG beside every PNG


def save(fig, path: Path, legend_from=None, ncol: int = 6, dpi: int = 130) -> list[Path]:
    """PNG (and SVG with --svg); the legend of the axes legend_from goes below the panels
    (figures use the constrained layout)."""
    if legend_from is not None:
        handles, labels = legend_from.get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8, frameon=False)
    files.make_directories(path.parent)
    written = [path.with_suffix(".png")] + ([path.with_suffix(".svg")] if SVG else [])
    try:
        for f in written:
            with files.atomic_path(f) as tmp:
                fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    return written


def subtitle(doc: dict) -> str:
    seeds = len(doc["seeds"])
    eps = next((r.get("episodes") for r in doc["rows"] if r.get("episodes")), "?")
    s = f"{seeds} seed(s) x {eps} evaluation episodes; error bars: 1 std over seeds and episodes"
    return s + ("\nCPU SMOKE TEST: tiny budgets, the numbers mean nothing" if doc.get("smoke") else "")


def pct_err(aggs) -> list[list[float]]:
    """Error bars of one std for percentages, cut at 0 and 100."""
    return [[min(a.std, a.mean) for a in aggs], [min(a.std, 100 - a.mean) for a in aggs]]


def heading(doc: dict) -> str:
    return textwrap.fill(f"{doc['title']}: {doc['setting']}", 120) + "\n" + subtitle(doc)


def line_figure(doc: dict, path: Path) -> list[Path]:
    """R_avg and disconnection % against the swept parameter, one line per policy."""
    labels = [c["label"] for c in doc["configurations"]]
    xs = [c["params"][doc["x"]] for c in doc["configurations"]]
    r = studies.aggregate(doc, "r_avg")
    d = studies.aggregate(doc, "disconnection_pct")
    k, unit = scale_of([a.mean for a in r.values()])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    dodge = 0.012 * (max(xs) - min(xs) or 1)  # policies side by side, so the error bars stay apart
    for j, p in enumerate(ORDER):
        name, color, marker = POLICY_STYLE[p]
        off = (j - (len(ORDER) - 1) / 2) * dodge
        pts = [(x + off, r[(c, p)]) for x, c in zip(xs, labels) if (c, p) in r]
        if pts:
            ax1.errorbar([x for x, _ in pts], [a.mean / k for _, a in pts], yerr=[a.std / k for _, a in pts],
                         color=color, marker=marker, capsize=3, lw=1.4, ms=5, label=name)
        pts = [(x + off, d[(c, p)]) for x, c in zip(xs, labels) if (c, p) in d]
        if pts:
            ax2.errorbar([x for x, _ in pts], [a.mean for _, a in pts], yerr=pct_err([a for _, a in pts]),
                         color=color, marker=marker, capsize=3, lw=1.4, ms=5, label=name)
    for ax in (ax1, ax2):
        ax.set_xlabel(doc["x_label"])
        ax.set_xticks(xs)
        ax.grid(alpha=0.3)
    ax1.set_ylabel(r_label(unit))
    ax2.set_ylabel("disconnection\n(% of auxiliary-steps unlocalized)")
    fig.suptitle(heading(doc), fontsize=9)
    return save(fig, path, legend_from=ax1)


def team_figure(doc: dict, path: Path) -> list[Path]:
    """Grouped bars: R_avg of GALOPP (argmax) per N, one bar per K, GS as a black tick on each."""
    r = studies.aggregate(doc, "r_avg")
    d = studies.aggregate(doc, "disconnection_pct")
    confs = doc["configurations"]
    Ns = sorted({c["params"]["num_agents"] for c in confs})
    Kmax = max(c["params"]["num_anchors"] for c in confs)
    k, unit = scale_of([a.mean for a in r.values()])
    width = 0.8 / Kmax
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    cmap = plt.get_cmap("viridis")
    for K in range(1, Kmax + 1):
        color = cmap((K - 1) / max(1, Kmax - 1) * 0.85)
        xs, ys, es, gs, ds, des = [], [], [], [], [], []
        for i, N in enumerate(Ns):
            c = next((c["label"] for c in confs if c["params"] == {"num_agents": N, "num_anchors": K}), None)
            if c is None or (c, "galopp") not in r:
                continue
            xs.append(i + (K - 1 - (Kmax - 1) / 2) * width)
            ys.append(r[(c, "galopp")].mean / k)
            es.append(r[(c, "galopp")].std / k)
            gs.append(r[(c, "gs")].mean / k if (c, "gs") in r else np.nan)
            ds.append(d[(c, "galopp")].mean if (c, "galopp") in d else np.nan)
            des.append(d[(c, "galopp")] if (c, "galopp") in d else studies.Agg(0, 0, 0, 0, 0))
        if not xs:
            continue
        ax1.bar(xs, ys, width * 0.95, yerr=es, capsize=2, color=color, label=f"K = {K} anchor(s)")
        ax1.scatter(xs, gs, marker="_", s=200, color="k", zorder=4, label="GS" if K == 1 else None)
        ax2.bar(xs, ds, width * 0.95, yerr=pct_err(des), capsize=2, color=color, label=f"K = {K}")
    for ax in (ax1, ax2):
        ax.set_xticks(range(len(Ns)))
        ax.set_xticklabels([f"N = {N}" for N in Ns])
        ax.set_xlabel("agents N (K anchors, N - K auxiliaries)")
        ax.grid(alpha=0.3, axis="y")
    ax1.set_ylabel("GALOPP (argmax) " + r_label(unit))
    ax2.set_ylabel("GALOPP (argmax) disconnection\n(% of auxiliary-steps unlocalized)")
    fig.suptitle(heading(doc), fontsize=9)
    return save(fig, path, legend_from=ax1)


def grouped_bars(ax, labels: list[str], policies: list[str], agg: dict, scale: float = 1.0, err=None) -> None:
    """One bar per policy at each configuration of `labels` (agg: (configuration, policy) ->
    Agg); error bars one std, or err(aggs) where given."""
    width = 0.8 / len(policies)
    for j, p in enumerate(policies):
        name, color, _ = POLICY_STYLE[p]
        cs = [c for c in labels if (c, p) in agg]
        xs = [labels.index(c) + (j - (len(policies) - 1) / 2) * width for c in cs]
        aggs = [agg[(c, p)] for c in cs]
        ax.bar(xs, [a.mean / scale for a in aggs], width * 0.95,
               yerr=err(aggs) if err else [a.std / scale for a in aggs], capsize=2, color=color, label=name)


def bars_figure(doc: dict, path: Path) -> list[Path]:
    """Grouped bars: x = configuration, one bar per policy (R_avg), and disconnection %."""
    r = studies.aggregate(doc, "r_avg")
    d = studies.aggregate(doc, "disconnection_pct")
    labels = [c["label"] for c in doc["configurations"]]
    k, unit = scale_of([a.mean for a in r.values()])
    # The middle panel leaves RS and RSEC out: they score 20-30x worse than GS and GALOPP,
    # which the left panel's scale then hides.
    zoom = [p for p in ORDER if p not in ("rs", "rsec")]
    kz, unit_z = scale_of([a.mean for (c, p), a in r.items() if p in zoom])
    fig, (ax1, axz, ax2) = plt.subplots(1, 3, figsize=(15, 4.6), layout="constrained")
    grouped_bars(ax1, labels, ORDER, r, k)
    grouped_bars(axz, labels, zoom, r, kz)
    grouped_bars(ax2, labels, ORDER, d, err=pct_err)
    axz.set_ylabel(r_label(unit_z))
    axz.set_title("GALOPP and GS only (RS, RSEC off this scale)", fontsize=9)
    for ax in (ax1, axz, ax2):
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels)
        ax.set_xlabel(doc["x_label"])
        ax.grid(alpha=0.3, axis="y")
    ax1.set_ylabel(r_label(unit))
    ax2.set_ylabel("disconnection\n(% of auxiliary-steps unlocalized)")
    fig.suptitle(heading(doc), fontsize=9)
    return save(fig, path, legend_from=ax1)


def trajectories_figure(doc: dict, path: Path) -> list[Path]:
    """Per map, each agent's share of steps per region (stacked bars)."""
    maps = doc["maps"]
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.8), squeeze=False,
                             layout="constrained")
    for ax, m in zip(axes[0], maps):
        rows = [r for r in doc["rows"] if r["map"] == m["map"]]
        bottom = np.zeros(len(rows))
        for j, region in enumerate(m["regions"]):
            v = np.array([100 * r[region] for r in rows])
            ax.bar(range(len(rows)), v, bottom=bottom, color=plt.get_cmap("tab10")(j), label=region)
            bottom += v
        ax.set_xticks(range(len(rows)))
        ax.set_xticklabels([f"{r['role']} {r['agent']}" for r in rows], rotation=30, fontsize=8)
        ax.set_ylabel("share of the episode's steps (%)")
        ax.set_xlabel("agent")
        ax.set_ylim(0, 100)
        ax.set_title(f"{m['map']} (GALOPP argmax, {rows[0]['steps'] if rows else 0} steps)", fontsize=9)
        ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
    fig.suptitle(f"{doc['title']}: where each agent spends its time, in one evaluation episode (env seed 0, "
                 f"episode 0) of seed {doc['seeds'][0]}'s policy"
                 + ("\nCPU SMOKE TEST: tiny budgets, the numbers mean nothing" if doc.get("smoke") else ""), fontsize=9)
    return save(fig, path)


def draw_marks(ax, runs: list[tuple[str, list[dict]]], k: float, steps_k: float) -> float | None:
    """The one drawing of learning curves: per run (seed label, its evals.csv rows), the argmax
    (solid) and sampled (dashed) R_avg / k at each mark against env-steps / steps_k, one colour
    per run; GS's R_avg on the same episodes as a dotted line. Returns GS's R_avg / k."""
    gs = None
    for i, (label, rows) in enumerate(runs):
        for policy, style in (("galopp", "-o"), ("galopp-sampled", "--s")):
            pts = [(float(m["env_steps"]) / steps_k, float(m["r_avg"]) / k) for m in rows if m["policy"] == policy]
            if pts:
                ax.plot(*zip(*pts), style, color=f"C{i}", ms=3, lw=1.1,
                        label=f"{label} {'argmax' if policy == 'galopp' else 'sampled'}")
        g = [float(m["r_avg"]) / k for m in rows if m["policy"] == "gs"]
        gs = g[0] if g else gs
    if gs is not None:
        ax.axhline(gs, color="k", ls=":", lw=1.3, label="GS")
    ax.grid(alpha=0.3)
    return gs


def seed_label(run: Path) -> str:
    return f"seed {run.name.split('__s')[-1]}" if "__s" in run.name else run.name


def curves_figure(doc: dict, out: Path, path: Path) -> list[Path]:
    """Small multiples, one panel per configuration: per seed the learning curves of its run
    (draw_marks)."""
    confs = doc["configurations"]
    runs: dict[str, list[tuple[int, Path]]] = {}
    for r in doc["rows"]:
        if r["policy"] == "galopp":
            runs.setdefault(r["configuration"], []).append((r["seed"], out / r["run"] / "evals.csv"))
    ncols = min(5, len(confs))
    nrows = math.ceil(len(confs) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.3 * ncols, 2.8 * nrows), squeeze=False,
                             layout="constrained")
    marks = {}
    for c in confs:
        for seed, p in runs.get(c["label"], []):
            if not p.exists():
                raise SystemExit(f"figures: {p} missing (the marks of {doc['study']}/{c['label']} seed {seed}; "
                                 "the curves need a suite's run dirs)")
            marks[(c["label"], seed)] = read_evals(p)
    k, unit = scale_of([float(m["r_avg"]) for rows in marks.values() for m in rows])
    steps_k, steps_unit = scale_of([float(m["env_steps"]) for rows in marks.values() for m in rows] or [1])
    for ax, c in zip(axes.flat, confs):
        draw_marks(ax, [(f"seed {seed}", marks[(c["label"], seed)]) for seed, _ in sorted(runs.get(c["label"], []))],
                   k, steps_k)
        ax.set_title(c["label"], fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[len(confs):]:
        ax.axis("off")
    for ax in axes.flat[:len(confs)]:
        ax.set_xlabel(f"training env-steps ({steps_unit})" if steps_unit else "training env-steps", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel(f"R_avg ({unit})" if unit else "R_avg", fontsize=8)
    axes.flat[0].legend(fontsize=6)
    fig.suptitle(f"{doc['title']}: learning curves (evaluation marks; R_avg is the {RETURN_NOTE}, "
                 f"higher is better)" + ("\nCPU SMOKE TEST: tiny budgets" if doc.get("smoke") else ""), fontsize=9)
    return save(fig, path)


def sweeps_curves(folders: list[Path], path: Path, variant: str | None = None, ymin: float | None = None) -> list[Path]:
    """One panel per sweep folder or run dir: its runs' learning curves (draw_marks), the y axis
    from 3 x GS's R_avg (or ymin, in the plot's units) to half of it."""
    fig, axes = plt.subplots(1, len(folders), figsize=(5.2 * len(folders), 4.2), squeeze=False, layout="constrained")
    for ax, folder in zip(axes[0], folders):
        runs = [(seed_label(r), read_evals(r / "evals.csv")) for r in run_dirs(folder, variant)]
        rows = [m for _, rs in runs for m in rs]
        gs_rows = [float(m["r_avg"]) for m in rows if m["policy"] == "gs"]
        if not gs_rows:
            raise SystemExit(f"figures: {folder}: no gs row in its evals.csv")
        k, unit = scale_of(gs_rows)
        gs = draw_marks(ax, runs, k, 1e6)
        ax.set_title(folder.name)
        ax.set_xlabel("training env-steps (millions)")
        ax.set_ylabel(f"R_avg at the marks ({unit + '; ' if unit else ''}higher is better)")
        ax.set_ylim(ymin if ymin is not None else 3.0 * gs, 0.5 * gs)
        ax.legend(fontsize=7, loc="lower right")
    return save(fig, path, dpi=110)


def _staleness(path: Path, policy: str) -> list[tuple[int, float]]:
    return [(int(r["env_steps"]), float(r["worst_staleness_max"])) for r in read_evals(path) if r["policy"] == policy]


def guard_figure(folder: Path, path: Path, variant: str | None = None) -> list[Path]:
    """One panel per run of a sweep: the worst staleness at each mark on the validation and the
    marks' episodes, GS's on each, and the mark keep_best kept."""
    root = folder / "runs"
    if not root.is_dir():
        raise SystemExit(f"figures: {root}: no such folder (a sweep's output holds runs/)")
    # A run has its validation rows and keep_best's choice once its first mark is done.
    runs = sorted(p for p in root.iterdir()
                  if (p / "validation.csv").exists() and (p / "best.json").exists()
                  and (variant is None or p.name.startswith(variant + "__")))
    if not runs:
        raise SystemExit(f"figures: no run with a validation.csv and a best.json under {root}")
    cols = min(3, len(runs))
    lines = (len(runs) + cols - 1) // cols
    fig, axes = plt.subplots(lines, cols, figsize=(4.2 * cols, 3.2 * lines), squeeze=False, sharey=True,
                             layout="constrained")
    for ax, run in zip(axes.flat, runs):
        val, ev = run / "validation.csv", run / "evals.csv"
        best = json.loads((run / "best.json").read_text())
        kept = best["env_steps"]
        validation = _staleness(val, "galopp")
        for marks, source, label, colour in (
                (validation, val, f"validation (env seed {best.get('validation_seed', 1)})", "tab:blue"),
                (_staleness(ev, "galopp"), ev, "marks (env seed 0)", "tab:orange")):
            pts = [(st / 1e6, w) for st, w in marks if st > 0]
            ax.plot([x for x, _ in pts], [y for _, y in pts], "o-", ms=3, color=colour, label=f"argmax, {label}")
            ax.axhline(_staleness(source, "gs")[0][1], ls="--", color=colour, lw=1, label=f"GS, {label}")
        ax.plot([kept / 1e6], [w for st, w in validation if st == kept], "o", ms=11, mfc="none", mec="black",
                label="kept mark")
        ax.set_title(run.name)
        ax.set_xlabel("env-steps (millions)")
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("worst staleness (steps)")
    for ax in list(axes.flat)[len(runs):]:
        ax.axis("off")
    fig.suptitle("Worst staleness at each mark (max over the episodes) and the mark the guard kept")
    return save(fig, path, legend_from=axes.flat[0], ncol=5, dpi=90)


FIGURES = {"comm_range": line_figure, "sensing_range": line_figure, "obstacle_density": line_figure,
           "team": team_figure, "map_sharing": bars_figure, "baselines": bars_figure,
           "trajectories": trajectories_figure}


def studies_figures(out: Path, names: list[str], seeds: dict | None) -> list[Path]:
    written = []
    for name in names:
        if name not in studies.BY_NAME:
            raise SystemExit(f"figures: --only {name}: no such study (studies: {', '.join(studies.BY_NAME)})")
        table = out / name / "table.json"
        if not table.exists():
            raise SystemExit(f"figures: {table} missing (run python3 -m galopp.studies --only {name})")
        doc = studies.load_table(table, studies.seeds_for(seeds, name))
        if not doc["rows"]:
            raise SystemExit(f"figures: {table} has no rows")
        written += FIGURES[name](doc, out / name / "figure")
        if doc.get("configurations"):
            written += curves_figure(doc, out, out / name / "curves")
    return written


def generalist_figure(folder: Path, path: Path) -> list[Path]:
    """The generalist's figure (see the module's docstring) from folder's generalist.json files."""
    from . import generalist
    header, rows = generalist.read_results(folder)
    policies = [p["path"] for p in header["policies"]]
    maps = [m for m in header["maps"] if any(r["target"] == m for r in rows)]
    plans = sorted({r["target"] for r in rows if r["kind"] == "plan"})
    groups = maps + ([f"{len(plans)} held-out plans"] if plans else [])

    def gains(policy: str, key: str) -> list:
        """Per group: key's gain over GS for policy (plans: the mean over the plans that have it)."""
        out = []
        for m in maps:
            r = next((x for x in rows if x["policy"] == policy and x["target"] == m), None)
            out.append(None if r is None or r.get(key) is None else r[key])
        if plans:
            vals = [x[key] for x in rows if x["policy"] == policy and x["kind"] == "plan" and x.get(key) is not None]
            out.append(sum(vals) / len(vals) if vals else None)
        return out

    def spec_gain(m: str):
        r = next((x for x in rows if x["target"] == m and x.get("specialist_r_avg") is not None), None)
        return None if r is None else generalist.gain_pct(r["specialist_r_avg"], r["gs_r_avg"])

    series = [("planner (plan)", "C3", [gains(policies[0], "plan_gain_vs_gs_pct")]),
              ("specialist", "C1", [[spec_gain(m) for m in maps] + ([None] if plans else [])]),
              ("generalist argmax", "C0", [gains(p, "argmax_gain_vs_gs_pct") for p in policies]),
              ("generalist sampled", "C9", [gains(p, "sampled_gain_vs_gs_pct") for p in policies])]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.6), layout="constrained", width_ratios=[1.3, 1])
    width, labeled = 0.8 / len(series), set()
    for j, (name, color, per_seed) in enumerate(series):
        for g in range(len(groups)):
            vals = [v[g] for v in per_seed if v[g] is not None]
            if not vals:
                continue
            x = g + (j - (len(series) - 1) / 2) * width
            ax1.bar(x, sum(vals) / len(vals), width * 0.95, color=color, label=None if name in labeled else name)
            labeled.add(name)
            if len(vals) > 1:
                ax1.plot([x] * len(vals), vals, "o", color="k", ms=3)
    ax1.axhline(0, color="k", lw=0.8)
    ax1.set_xticks(range(len(groups)))
    ax1.set_xticklabels(groups)
    ax1.set_ylabel("gain over GS (% of GS's R_avg)")
    ax1.grid(alpha=0.3, axis="y")
    ax1.set_title(f"{len(policies)} generalist seed(s): bars their mean, dots each seed; "
                  f"planner on {header.get('planner_plans') or 0} of the plans", fontsize=9)
    if plans:
        per_plan = []
        for t in plans:
            vals = [x["argmax_gain_vs_gs_pct"] for x in rows if x["target"] == t]
            plan = next((x["plan_gain_vs_gs_pct"] for x in rows
                         if x["target"] == t and x.get("plan_gain_vs_gs_pct") is not None), None)
            per_plan.append((sum(vals) / len(vals), plan))
        per_plan.sort(key=lambda v: v[0])
        xs = range(len(per_plan))
        ax2.plot(xs, [v[0] for v in per_plan], ".", color="C0", label="generalist argmax (mean over seeds)")
        planned = [(i, v[1]) for i, v in enumerate(per_plan) if v[1] is not None]
        if planned:
            ax2.plot([i for i, _ in planned], [v for _, v in planned], "x", color="C3", label="planner")
        ax2.axhline(0, color="k", lw=0.8)
        ax2.set_xlabel("held-out plan (sorted by the generalist's gain)")
        ax2.set_ylabel("gain over GS (%)")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    else:
        ax2.set_axis_off()
    fig.suptitle(f"Zero-shot evaluation of a generalist trained on floor plans (env seed {header['seed']}, "
                 f"{header['episodes']} episodes per map, {header['plan_episodes']} per plan); "
                 f"{header['card']}, commit {header['commit']}", fontsize=9)
    return save(fig, path, legend_from=ax1, ncol=4)


@files.exit_on_write_error("figures")
def main(argv: list[str] | None = None) -> int:
    global SVG
    ap = argparse.ArgumentParser(prog="python -m galopp.figures", description=__doc__.split("\n")[0],
                                 epilog="\n".join(__doc__.split("\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    st = sub.add_parser("studies", help="every study's figure.png and curves.png from its table.json")
    st.add_argument("--out", default="runs/studies", help="the studies' results folder (default %(default)s)")
    st.add_argument("--only", default="", help="comma-separated studies (default: all)")
    st.add_argument("--seeds", type=studies.parse_seed_choice, action="append", default=None,
                    help="draw only these training seeds, e.g. 1 or 1,2 (default: every seed in the tables); "
                         "NAME=1 for study NAME alone (repeatable)")
    cu = sub.add_parser("curves", help="learning curves of sweeps or runs from their evals.csv")
    cu.add_argument("folders", nargs="+", type=Path, help="sweep folders (with runs/) or run dirs")
    cu.add_argument("--out", required=True, type=Path, help="output path without extension")
    cu.add_argument("--variant", default=None, help="only runs of this variant")
    cu.add_argument("--ymin", type=float, default=None, help="lower y limit in the plot's units")
    gu = sub.add_parser("guard", help="the staleness guard's marks of a sweep")
    gu.add_argument("folder", type=Path, help="a sweep folder (with runs/)")
    gu.add_argument("--out", required=True, type=Path, help="output path without extension")
    gu.add_argument("--variant", default=None, help="only this variant's runs")
    ge = sub.add_parser("generalist", help="a generalist's zero-shot evaluation (galopp.generalist's output)")
    ge.add_argument("folder", type=Path, help="a folder with generalist.json (or subfolders with one)")
    ge.add_argument("--out", required=True, type=Path, help="output path without extension")
    for p in (st, cu, gu, ge):
        p.add_argument("--svg", action="store_true", help="an SVG beside each PNG")
    a = ap.parse_args(argv)
    SVG = a.svg
    if a.what == "studies":
        names = [n for n in a.only.split(",") if n] or [s.name for s in studies.STUDIES]
        written = studies_figures(Path(a.out), names, studies.seed_choice(a.seeds))
    elif a.what == "curves":
        written = sweeps_curves(a.folders, a.out, a.variant, a.ymin)
    elif a.what == "generalist":
        try:
            written = generalist_figure(a.folder, a.out)
        except (FileNotFoundError, ValueError) as e:
            print(f"figures: {e}", file=sys.stderr)
            return 2
    else:
        written = guard_figure(a.folder, a.out, a.variant)
    for p in written:
        print(f"figures: wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
