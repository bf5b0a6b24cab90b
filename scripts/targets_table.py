#!/usr/bin/env python3
"""The table of issue 15's targets per map and seed, from sweep folders (scripts/sweep.py).

    scripts/targets_table.py LABEL=SWEEP[:VARIANT] [LABEL=SWEEP[:VARIANT] ...] [--limit-s S]

Reads each SWEEP/results.jsonl (the rows of VARIANT alone when given) and prints one markdown
row per run:
- target 1: argmax and sampled each beat GS by >= 3 standard errors of the difference;
- target 2: no argmax episode worse than 1.5 x GS's mean R_avg, and argmax's worst staleness
  (max over episodes) at most GS's;
- the time: training seconds (with its marks) against --limit-s, and where each policy first
  passed GS at a mark.
Reads only the result files; trains nothing.
"""
import argparse
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("sweep", ROOT / "scripts" / "sweep.py")
sweep = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("sweep", sweep)
_spec.loader.exec_module(sweep)


def rows_of(spec: str) -> tuple[str, list[dict]]:
    label, _, where = spec.partition("=")
    path, _, variant = where.partition(":")
    results = Path(path) / "results.jsonl"
    if not label or not results.exists():
        raise SystemExit(f"targets_table: {spec}: expected LABEL=SWEEP[:VARIANT] with SWEEP/results.jsonl")
    # One row per (variant, seed), as the sweep's own summary reads them (a resumed run's last).
    rows = [r for r in sweep.load_rows(results) if r["status"] == "ok" and (not variant or r["variant"] == variant)]
    if not rows:
        raise SystemExit(f"targets_table: {spec}: no finished run{' of ' + variant if variant else ''}")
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sweeps", nargs="+", help="LABEL=SWEEP[:VARIANT]")
    ap.add_argument("--limit-s", type=float, default=None, help="the time target for training, seconds")
    a = ap.parse_args(argv)
    text, misses = table(a.sweeps, a.limit_s)
    print(text)
    print(f"\n{misses} target misses")
    return 0


if __name__ == "__main__":
    sys.exit(main())
