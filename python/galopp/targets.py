"""galopp targets: the training targets (issue 15) read off galopp.sweep folders; trains nothing.

    python3 -m galopp.targets table LABEL=SWEEP[:VARIANT] [...] [--limit-s S]
    python3 -m galopp.targets marks LABEL=SWEEP [...] [--variant NAME]

table: one markdown row per run of each SWEEP/results.jsonl (VARIANT's alone when given):
- target 1: argmax and sampled each beat GS by >= 3 standard errors of the difference;
- target 2: no argmax episode worse than 1.5 x GS's mean R_avg, and argmax's worst staleness
  (max over episodes) at most GS's;
- the time: training seconds (with its marks) against --limit-s, and where each policy first
  passed GS at a mark.

marks: what a shorter budget would give, read off the evaluation marks (run_dir/evals.csv):
each mark taken as if training had stopped there, per sweep and mark how many runs would meet
- target 1, argmax and sampled. The marks keep each policy's mean and standard deviation over
  their episodes, not the episodes, so the standard error of the difference is the unpaired
  sqrt(s_a^2/n + s_gs^2/n), larger than the paired one wherever the policies' returns on the
  same seeded episodes correlate positively: a conservative count on the mark's own episodes,
  not a forecast of the final evaluation (other, more episodes);
- target 2's staleness half (argmax's worst staleness at most GS's on the same episodes; GS's
  row is the mark at env-step 0); its other half needs per-episode returns, which the marks
  do not keep;
and the mean training seconds to the mark (evals.csv's train_seconds: the marks' own
evaluations not counted). A mark is a screen, not the target's proof.
"""
import argparse
import csv
import math
import sys
from pathlib import Path

from . import sweep
from .sweep import run_dirs


def rows_of(spec: str) -> tuple[str, list[dict]]:
    label, _, where = spec.partition("=")
    path, _, variant = where.partition(":")
    results = Path(path) / "results.jsonl"
    if not label or not results.exists():
        raise SystemExit(f"targets: {spec}: expected LABEL=SWEEP[:VARIANT] with SWEEP/results.jsonl")
    # One row per (variant, seed), as the sweep's own summary reads them (a resumed run's last).
    rows = [r for r in sweep.load_rows(results) if r["status"] == "ok" and (not variant or r["variant"] == variant)]
    if not rows:
        raise SystemExit(f"targets: {spec}: no finished run{' of ' + variant if variant else ''}")
    return label, sorted(rows, key=lambda r: r["seed"])


def passes(r: dict, p: str) -> str:
    steps, secs = r.get(f"{p}_pass_gs_env_steps"), r.get(f"{p}_pass_gs_train_seconds")
    return "-" if steps is None else f"{steps / 1e6:.2f}M, {secs:.0f} s"


def table(specs: list[str], limit_s: float | None) -> tuple[str, int]:
    head = ("| label | seed | argmax gain % (z) | sampled gain % (z) | T1 | argmax worst episode / 1.5 x GS | "
            "worst staleness argmax / GS | T2 | train s | argmax passes GS | sampled passes GS |")
    out, misses = [head, "|" + "---|" * (head.count("|") - 1)], 0
    for spec in specs:
        label, rows = rows_of(spec)
        for r in rows:
            za, zs = r["galopp_z_vs_gs"], r["galopp-sampled_z_vs_gs"]
            t1 = za >= 3 and zs >= 3
            bound = 1.5 * r["gs_r_avg"]
            t2 = r["galopp_worst_return"] >= bound and r["galopp_worst_staleness"] <= r["gs_worst_staleness"]
            secs = r["train_seconds"]
            over = limit_s is not None and secs > limit_s
            misses += (not t1) + (not t2) + over
            out.append(f"| {label} | {r['seed']} | {r['galopp_gain_vs_gs_pct']:+.1f} ({za:.1f}) | "
                       f"{r['galopp-sampled_gain_vs_gs_pct']:+.1f} ({zs:.1f}) | {'yes' if t1 else '**no**'} | "
                       f"{r['galopp_worst_return']:,.0f} / {bound:,.0f} | "
                       f"{r['galopp_worst_staleness']:.0f} / {r['gs_worst_staleness']:.0f} | {'yes' if t2 else '**no**'} | "
                       f"{secs:.0f}{' (over)' if over else ''} | {passes(r, 'galopp')} | {passes(r, 'galopp-sampled')} |")
    return "\n".join(out), misses


def read_marks(run_dir: Path) -> tuple[dict, dict]:
    """GS's row and {env_steps: {policy: row}} of one run, numbers as floats."""
    with open(run_dir / "evals.csv") as f:
        rows = [{k: (v if k == "policy" else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]
    gs = next((r for r in rows if r["policy"] == "gs"), None)
    if gs is None:
        raise SystemExit(f"targets: {run_dir}/evals.csv has no gs row")
    marks: dict = {}
    for r in rows:
        if r["policy"] != "gs":
            marks.setdefault(int(r["env_steps"]), {})[r["policy"]] = r
    return gs, marks


def z_vs(r: dict, gs: dict) -> float:
    se = math.sqrt(r["r_std"] ** 2 / r["episodes"] + gs["r_std"] ** 2 / gs["episodes"])
    return (r["r_avg"] - gs["r_avg"]) / se if se > 0 else math.inf * (r["r_avg"] - gs["r_avg"])


def marks_table(specs: list[str], variant: str | None = None) -> str:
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
                    raise SystemExit(f"targets: {label} mark {steps} lacks an argmax or sampled row")
                ok_a, ok_s = z_vs(a, gs) >= 3, z_vs(s, gs) >= 3
                ok_t = a["worst_staleness_max"] <= gs["worst_staleness_max"]
                za, zs, tail, both = za + ok_a, zs + ok_s, tail + ok_t, both + (ok_a and ok_s and ok_t)
                gains.append(100.0 * (a["r_avg"] - gs["r_avg"]) / abs(gs["r_avg"]))
                secs.append(a["train_seconds"])
            n = len(runs)
            out.append(f"| {label or path} | {steps / 1e6:.3g}M | {sum(secs) / n:.0f} | {n} | {za}/{n} | {zs}/{n} "
                       f"| {tail}/{n} | {both}/{n} | {min(gains):+.1f}..{max(gains):+.1f} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m galopp.targets", description=__doc__.split("\n")[0],
                                 epilog="\n".join(__doc__.split("\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    t = sub.add_parser("table", help="targets 1 and 2 and the time, per run")
    t.add_argument("sweeps", nargs="+", help="LABEL=SWEEP[:VARIANT]")
    t.add_argument("--limit-s", type=float, default=None, help="the time target for training, seconds")
    m = sub.add_parser("marks", help="targets 1 and 2 at each evaluation mark")
    m.add_argument("sweeps", nargs="+", help="LABEL=SWEEP_DIR (a sweep folder with runs/, or one run dir)")
    m.add_argument("--variant", default=None, help="only runs of this variant")
    a = ap.parse_args(argv)
    if a.what == "table":
        text, misses = table(a.sweeps, a.limit_s)
        print(text)
        print(f"\n{misses} target misses")
    else:
        print(marks_table(a.sweeps, a.variant))
    return 0


if __name__ == "__main__":
    sys.exit(main())
