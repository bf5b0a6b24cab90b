#!/usr/bin/env python3
"""What a shorter budget would give, read off the evaluation marks (run_dir/evals.csv).

    scripts/marks_budget.py LABEL=SWEEP_DIR [LABEL=SWEEP_DIR ...] [--variant NAME]

Each mark is taken as if training had stopped there. Per sweep and mark it prints how many of
the sweep's runs would meet issue 15's targets 1 and 2 at that mark:
- beat GS by >= 3 standard errors, argmax and sampled. The marks keep each policy's mean and
  standard deviation over their episodes, not the episodes, so the standard error of the
  difference is the unpaired sqrt(s_a^2/n + s_gs^2/n), larger than the paired one wherever the
  policies' returns on the same seeded episodes correlate positively: a conservative count on
  the mark's own episodes, not a forecast of the final evaluation (other, more episodes);
- argmax's worst staleness (max over the mark's episodes) at most GS's on the same episodes
  (GS's row is the mark at env-step 0): target 2's staleness half; its other half (no episode
  worse than 1.5 x GS's mean) needs per-episode returns, which the marks do not keep;
and the mean training seconds to the mark (evals.csv's train_seconds: the marks' own
evaluations not counted). The marks' episodes are fewer
than the final evaluation's (eval_episodes), so a mark is a screen, not the target's proof.
Reads only the result files; trains nothing.
"""
import argparse
import csv
import math
from pathlib import Path


def read_marks(run_dir: Path) -> tuple[dict, dict]:
    """GS's row and {env_steps: {policy: row}} of one run, numbers as floats."""
    with open(run_dir / "evals.csv") as f:
        rows = [{k: (v if k == "policy" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
    gs = next((r for r in rows if r["policy"] == "gs"), None)
    if gs is None:
        raise SystemExit(f"marks_budget: {run_dir}/evals.csv has no gs row")
    marks: dict = {}
    for r in rows:
        if r["policy"] != "gs":
            marks.setdefault(int(r["env_steps"]), {})[r["policy"]] = r
    return gs, marks


def z_vs(r: dict, gs: dict) -> float:
    se = math.sqrt(r["r_std"] ** 2 / r["episodes"] + gs["r_std"] ** 2 / gs["episodes"])
    return (r["r_avg"] - gs["r_avg"]) / se if se > 0 else math.inf * (r["r_avg"] - gs["r_avg"])


def run_dirs(sweep: Path, variant: str | None, who: str = "marks_budget") -> list[Path]:
    """The run dirs with evals.csv of a sweep folder (SWEEP/runs/VARIANT__sSEED), or SWEEP itself
    when it is one run dir; only VARIANT's runs when given. Fails naming the folder when none."""
    if (sweep / "evals.csv").exists():
        return [sweep]
    runs = []
    if (sweep / "runs").is_dir():
        runs = sorted(d for d in (sweep / "runs").iterdir() if (d / "evals.csv").exists())
    if variant:
        runs = [d for d in runs if d.name.split("__s")[0] == variant]
    if not runs:
        raise SystemExit(f"{who}: no runs with evals.csv under {sweep}")
    return runs


def table(specs: list[str], variant: str | None = None) -> str:
    out = ["| sweep | mark (env-steps) | train s to the mark (mean) | runs | argmax z >= 3 | sampled z >= 3 "
           "| argmax worst staleness <= GS's | targets 1 and 2 | argmax gain vs GS % (min..max) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for spec in specs:
        label, _, path = spec.rpartition("=")
        runs = [read_marks(d) for d in run_dirs(Path(path), variant)]
        for steps in sorted(set.intersection(*(set(m) for _, m in runs))):
            za = zs = tail = both = 0
            gains, secs = [], []
            for gs, marks in runs:
                a, s = marks[steps].get("galopp"), marks[steps].get("galopp-sampled")
                if a is None or s is None:
                    raise SystemExit(f"marks_budget: {label} mark {steps} lacks an argmax or sampled row")
                ok_a, ok_s = z_vs(a, gs) >= 3, z_vs(s, gs) >= 3
                ok_t = a["worst_staleness_max"] <= gs["worst_staleness_max"]
                za, zs, tail, both = za + ok_a, zs + ok_s, tail + ok_t, both + (ok_a and ok_s and ok_t)
                gains.append(100.0 * (a["r_avg"] - gs["r_avg"]) / abs(gs["r_avg"]))
                secs.append(a["train_seconds"])
            n = len(runs)
            out.append(f"| {label or path} | {steps / 1e6:.3g}M | {sum(secs) / n:.0f} | {n} | {za}/{n} | {zs}/{n} "
                       f"| {tail}/{n} | {both}/{n} | {min(gains):+.1f}..{max(gains):+.1f} |")
    return "\n".join(out)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("sweeps", nargs="+", help="LABEL=SWEEP_DIR (a sweep folder with runs/, or one run dir)")
    p.add_argument("--variant", default=None, help="only runs of this variant")
    a = p.parse_args()
    print(table(a.sweeps, a.variant))


if __name__ == "__main__":
    main()
