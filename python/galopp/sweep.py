"""galopp sweep: train a grid of configurations x seeds concurrently, one row per run.

Each run is one `galopp train` process (its own run dir under OUT/runs/), so several small
trainers share one GPU (or the CPU cores). A row per finished run goes to OUT/results.jsonl
and OUT/results.csv: the variant, its overrides, the seed, the env-steps and training seconds
at which the argmax and the sampled policy first passed GS (from the run's evaluation marks,
train key eval_every), and the final evaluation against RS, RSEC and GS (the paper's protocol,
the same seeded episodes for every policy). OUT/summary.md aggregates the variants over seeds.
Running it again with the same OUT skips the runs that already have a row (resume); a run
that fails (an invalid config, a crash) gets a row with its error and the others go on.

  python3 -m galopp.sweep --config configs/open_room.yaml --out runs/sweeps/cadence \\
      --variant base="" --variant k25="rollout_steps=25" --grid epochs=4,8 --seeds 1,2,3 \\
      --set eval_every=2500000 --parallel 4          # or: galopp sweep ...

--stack-seeds trains each variant's seeds as stacked runs in one `galopp train` process (one
batched learning phase, a run_dir and a row per seed; docs/TRAINING.md), its logs in the first
seed's run dir; --parallel then counts processes.
--variant NAME="k=v k=v" adds a named variant; --grid key=v1,v2 crosses every variant with each
value (with no --variant, the grid alone). --set applies to every run. A run dir that holds a
checkpoint.pt (a run cut short by --time-limit or a crash) continues from it with --resume; one
that holds only another attempt's files (progress.csv, policy.pt, metrics.jsonl: a run without
checkpoints) starts over with --overwrite. Every file goes through galopp.files (atomic tables,
results.jsonl a whole line per append); a write that fails ends the sweep with one line naming
the file, exit status 2.
The galopp binary: --galopp PATH, else $GALOPP_BIN, else build/galopp of the repository or of
the working directory, else `galopp` on PATH (find_binary).
"""
from __future__ import annotations

import argparse
import csv
import concurrent.futures as cf
import io
import itertools
import json
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from . import files

# The repository root when the package runs from its source tree (python/galopp/); the build
# tree when it runs from a build's copy (BUILD/python/galopp/).
ROOT = Path(__file__).resolve().parents[2]
POLICIES = ("galopp", "galopp-sampled", "rs", "rsec", "gs")
# eval.json's per-episode metrics besides the return (SPEC section 13). Its worst_staleness
# (the per-episode maximum, mean over episodes) becomes the row's {p}_worst_staleness_mean;
# the row's {p}_worst_staleness is worst_staleness_max, the maximum over episodes.
SECTION13 = ("disconnection_pct", "mean_staleness", "fresh_fraction", "worst_staleness")


def find_binary(explicit: str | None = None) -> str:
    """The galopp binary the experiments run: `explicit` (--galopp), else $GALOPP_BIN, else
    build/galopp under the repository root or the working directory, else `galopp` on PATH.
    Fails naming every place it looked."""
    if explicit:
        if not Path(explicit).is_file():
            raise SystemExit(f"--galopp {explicit}: no such file")
        return explicit
    env = os.environ.get("GALOPP_BIN")
    if env:
        if not Path(env).is_file():
            raise SystemExit(f"GALOPP_BIN={env}: no such file")
        return env
    # From a build's copy of the package (BUILD/python/galopp), ROOT is the build tree itself.
    tried = [ROOT / "build" / "galopp", Path.cwd() / "build" / "galopp"]
    if (ROOT / "CMakeCache.txt").exists():
        tried.insert(0, ROOT / "galopp")
    for cand in tried:
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand)
    on_path = shutil.which("galopp")
    if on_path:
        return on_path
    raise SystemExit("no galopp binary: not given (--galopp PATH), no $GALOPP_BIN, none at "
                     f"{', '.join(dict.fromkeys(map(str, tried)))}, none on PATH (build it: scripts/build.sh)")


def parse_variants(variants: list[str], grids: list[str]) -> list[tuple[str, list[str]]]:
    """[(name, ["key=value", ...])] from --variant NAME="k=v ..." and --grid key=v1,v2."""
    base: list[tuple[str, list[str]]] = []
    for v in variants:
        if "=" not in v:
            raise SystemExit(f"sweep: --variant '{v}': expected NAME=\"key=value ...\"")
        name, _, rest = v.partition("=")
        base.append((name, rest.split()))
    if not base:
        base = [("", [])]
    axes = []
    for g in grids:
        key, _, values = g.partition("=")
        if not key or not values:
            raise SystemExit(f"sweep: --grid '{g}': expected key=v1,v2,...")
        axes.append([(f"{key}={v}", f"{key}{v}") for v in values.split(",")])
    out = []
    for name, sets in base:
        for combo in itertools.product(*axes) if axes else [()]:
            parts = [name] if name else []
            parts += [tag for _, tag in combo]
            out.append(("_".join(parts) or "default", sets + [kv for kv, _ in combo]))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise SystemExit(f"sweep: variant names repeat: {names}")
    return out


def read_evals(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def run_dirs(folder: Path, variant: str | None = None) -> list[Path]:
    """The run dirs with evals.csv of a sweep folder (FOLDER/runs/VARIANT__sSEED), or FOLDER
    itself when it is one run dir; only VARIANT's runs when given. Fails naming the folder."""
    if (folder / "evals.csv").exists():
        return [folder]
    runs = sorted(d for d in (folder / "runs").iterdir() if (d / "evals.csv").exists()) \
        if (folder / "runs").is_dir() else []
    if variant:
        runs = [d for d in runs if d.name.split("__s")[0] == variant]
    if not runs:
        raise SystemExit(f"no runs with evals.csv under {folder}"
                         + (f" of variant {variant}" if variant else ""))
    return runs


def first_pass(evals: list[dict], policy: str) -> tuple[float | None, float | None]:
    """(env_steps, train_seconds) of the first mark where policy's R_avg beats GS's."""
    gs = [float(r["r_avg"]) for r in evals if r["policy"] == "gs"]
    if not gs:
        return None, None
    for r in evals:
        if r["policy"] == policy and float(r["r_avg"]) > gs[0]:
            return int(r["env_steps"]), float(r["train_seconds"])
    return None, None


def z_score(a: dict, b: dict) -> float:
    """(a - b) / standard error of the difference of two means over independent episodes."""
    se = math.sqrt(a["episode_return"]["std"] ** 2 / a["episodes"] + b["episode_return"]["std"] ** 2 / b["episodes"])
    diff = a["episode_return"]["mean"] - b["episode_return"]["mean"]
    return diff / se if se > 0 else (math.inf if diff > 0 else -math.inf if diff < 0 else 0.0)


def result_row(name: str, sets: list[str], seed: int, run_dir: Path, rc: int, err: str, wall: float) -> dict:
    row = {"variant": name, "overrides": " ".join(sets), "seed": seed, "run_dir": str(run_dir),
           "status": "ok" if rc == 0 else "failed", "wall_seconds": round(wall, 2)}
    if rc != 0:
        row["error"] = err.strip().splitlines()[-1] if err.strip() else f"exit code {rc}"
        return row
    eval_path = run_dir / "eval.json"
    if not eval_path.exists():
        row["status"] = "failed"
        row["error"] = "no eval.json (run stopped early?)"
        return row
    ev = json.loads(eval_path.read_text())
    res = {r["policy"]: r for r in ev["results"]}
    row["env_steps"] = ev["env_steps"]
    row["train_seconds"] = round(ev["train_seconds"], 2)
    for p in POLICIES:
        if p in res:
            row[f"{p}_episodes"] = res[p]["episodes"]
            row[f"{p}_r_avg"] = res[p]["episode_return"]["mean"]
            row[f"{p}_r_std"] = res[p]["episode_return"]["std"]
            row[f"{p}_worst_staleness"] = res[p]["worst_staleness_max"]
            if "episode_return_min" in res[p]:
                row[f"{p}_worst_return"] = res[p]["episode_return_min"]
            # The other metrics of SPEC section 13, mean and (population) std over episodes.
            for metric in SECTION13:
                if metric in res[p]:
                    name = "worst_staleness_mean" if metric == "worst_staleness" else metric
                    row[f"{p}_{name}"] = res[p][metric]["mean"]
                    row[f"{p}_{name}_std"] = res[p][metric]["std"]
    if "gs" in res:
        for p in ("galopp", "galopp-sampled"):
            if p in res:
                row[f"{p}_z_vs_gs"] = round(z_score(res[p], res["gs"]), 2)
                row[f"{p}_gain_vs_gs_pct"] = round(100 * (1 - res[p]["episode_return"]["mean"] / res["gs"]["episode_return"]["mean"]), 2)
    evals = read_evals(run_dir / "evals.csv")
    for p in ("galopp", "galopp-sampled"):
        steps, secs = first_pass(evals, p)
        row[f"{p}_pass_gs_env_steps"] = steps
        row[f"{p}_pass_gs_train_seconds"] = secs
    return row


CSV_FIELDS = ["variant", "seed", "status", "env_steps", "train_seconds", "wall_seconds",
              "galopp_r_avg", "galopp_r_std", "galopp-sampled_r_avg", "galopp-sampled_r_std", "gs_r_avg", "gs_r_std",
              "galopp_z_vs_gs", "galopp-sampled_z_vs_gs", "galopp_gain_vs_gs_pct", "galopp-sampled_gain_vs_gs_pct",
              "galopp_pass_gs_env_steps", "galopp_pass_gs_train_seconds",
              "galopp-sampled_pass_gs_env_steps", "galopp-sampled_pass_gs_train_seconds",
              "galopp_worst_return", "gs_worst_return", "galopp_worst_staleness", "gs_worst_staleness",
              "rs_r_avg", "rsec_r_avg",
              *[f"{p}_{m}" for p in POLICIES for m in ("disconnection_pct", "mean_staleness", "fresh_fraction")],
              "overrides", "error", "run_dir"]


def fmt(v, spec=".0f") -> str:
    if v is None or v == "":
        return "-"
    if isinstance(v, (int, float)):
        return format(v, spec)
    return str(v)


def csv_text(fields: list[str], rows: list[dict], extrasaction: str = "raise") -> str:
    """rows as csv.DictWriter writes them to a file opened with newline="" (\r\n line ends)."""
    f = io.StringIO(newline="")
    w = csv.DictWriter(f, fieldnames=fields, extrasaction=extrasaction)
    w.writeheader()
    w.writerows(rows)
    return f.getvalue()


def write_tables(out: Path, rows: list[dict], aggregate: str) -> str:
    by_run = sorted(rows, key=lambda r: (r["variant"], r["seed"]))
    files.atomic_write_text(out / "results.csv", csv_text(CSV_FIELDS, by_run, extrasaction="ignore"))
    lines = ["| variant | seed | argmax R_avg | sampled R_avg | GS R_avg | argmax z | sampled z | "
             "argmax passes GS at (env-steps, s) | sampled passes GS at | train s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["variant"], r["seed"])):
        if r["status"] != "ok":
            lines.append(f"| {r['variant']} | {r['seed']} | failed: {r.get('error', '')} | | | | | | | |")
            continue
        def when(p):
            s, t = r.get(f"{p}_pass_gs_env_steps"), r.get(f"{p}_pass_gs_train_seconds")
            return "never" if s is None else f"{s / 1e6:.2f}M, {t:.0f} s"
        lines.append(f"| {r['variant']} | {r['seed']} | {fmt(r.get('galopp_r_avg'))} | {fmt(r.get('galopp-sampled_r_avg'))} | "
                     f"{fmt(r.get('gs_r_avg'))} | {fmt(r.get('galopp_z_vs_gs'), '.1f')} | "
                     f"{fmt(r.get('galopp-sampled_z_vs_gs'), '.1f')} | {when('galopp')} | {when('galopp-sampled')} | "
                     f"{fmt(r.get('train_seconds'), '.0f')} |")
    # Per variant over seeds: mean gain and the runs that beat GS by >= 3 standard errors.
    agg = ["| variant | seeds ok | argmax gain vs GS % (mean) | sampled gain % | argmax >= 3 SE | sampled >= 3 SE | train s (mean) |",
           "|---|---|---|---|---|---|---|"]
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["variant"], []).append(r)
    for name in sorted(by):
        ok = [r for r in by[name] if r["status"] == "ok"]
        def mean(key):
            vals = [r[key] for r in ok if r.get(key) is not None]
            return sum(vals) / len(vals) if vals else None
        def wins(p):
            return sum(1 for r in ok if (r.get(f"{p}_z_vs_gs") or -1e9) >= 3)
        agg.append(f"| {name} | {len(ok)}/{len(by[name])} | {fmt(mean('galopp_gain_vs_gs_pct'), '+.1f')} | "
                   f"{fmt(mean('galopp-sampled_gain_vs_gs_pct'), '+.1f')} | {wins('galopp')}/{len(ok)} | "
                   f"{wins('galopp-sampled')}/{len(ok)} | {fmt(mean('train_seconds'), '.0f')} |")
    text = "# Sweep summary\n\n" + aggregate + "\n\n## Per variant\n\n" + "\n".join(agg) + "\n\n## Per run\n\n" + "\n".join(lines) + "\n"
    files.atomic_write_text(out / "summary.md", text)
    return text


def load_rows(results_path: Path) -> list[dict]:
    """The rows of results.jsonl, one per (variant, seed): the last ok row, else the last row."""
    if not results_path.exists():
        return []
    best: dict[tuple[str, int], dict] = {}
    for line in results_path.read_text().splitlines():
        if not line.strip():
            continue
        r = json.loads(line)
        key = (r["variant"], r["seed"])
        if r["status"] == "ok" or best.get(key, {}).get("status") != "ok":
            best[key] = r
    return list(best.values())


# Appends to results.jsonl from every Sweep of this process (several may share one OUT).
_WRITE_LOCK = threading.Lock()


class Sweep:
    """One base config x variants x seeds into OUT; the runs are `galopp train` processes.

    main() runs one Sweep in its own pool; galopp.studies submits the jobs of
    several Sweeps (several OUT folders, or several configs into one OUT) to one pool.
    """

    def __init__(self, config: str, out: Path, variants: list[tuple[str, list[str]]], seeds: list[int],
                 sets: list[str], binary: str, time_limit: float = 0, quiet: bool = False,
                 row_extra: dict[str, dict] | None = None, threads: int = 0):
        self.config, self.out, self.variants, self.seeds = config, Path(out), variants, seeds
        self.threads = threads  # CPU threads per run (OMP_NUM_THREADS, num_threads); 0: left as they are
        self.sets, self.binary, self.time_limit, self.quiet = sets, binary, time_limit, quiet
        self.row_extra = row_extra if row_extra is not None else {}  # variant -> fields added to its rows
        files.make_directories(self.out / "runs")
        self.results_path = self.out / "results.jsonl"
        self.done = {(r["variant"], r["seed"]) for r in load_rows(self.results_path) if r["status"] == "ok"}
        self.todo = [(n, s, seed) for n, s in variants for seed in seeds if (n, seed) not in self.done]
        self.new_steps = 0

    def base_command(self, sets: list[str]) -> list[str]:
        """`galopp train` with the sweep's config and --set's, then sets."""
        cmd = [self.binary, "train", "--config", self.config, "--quiet"]
        threads = [f"num_threads={self.threads}"] if self.threads > 0 else []
        # No TensorBoard follower per run unless asked for (a Python process each; the sweep's
        # own tables are its record).
        for kv in ["tensorboard=off"] + threads + self.sets + sets:
            cmd += ["--set", kv]
        return cmd

    def command(self, sets: list[str], seed: int, run_dir: Path) -> list[str]:
        cmd = self.base_command(sets + [f"seed={seed}", f"run_dir={run_dir}"])
        if self.time_limit > 0:
            cmd += ["--time-limit", str(self.time_limit)]
        cmd += resume_flags(run_dir)
        return cmd

    def run_dir(self, name: str, seed: int) -> Path:
        return self.out / "runs" / f"{name}__s{seed}"

    def jobs(self, stack_seeds: bool = False) -> list:
        """The runs to train: (variant, sets, seed) each, or with stack_seeds one job per variant,
        (variant, sets, [seeds]), trained as stacked runs in one process (`galopp train --run`)."""
        if not stack_seeds:
            return list(self.todo)
        groups: dict[str, tuple[str, list[str], list[int]]] = {}
        for name, sets, seed in self.todo:
            groups.setdefault(name, (name, sets, []))[2].append(seed)
        return list(groups.values())

    def _train(self, cmd: list[str], log_dir: Path) -> tuple[int, str, float]:
        """Runs one `galopp train` with its logs in log_dir: (exit code, stderr, wall seconds)."""
        # Each run's torch (OpenMP) pool sized to its share of the cores: oversubscribed
        # OpenMP pools spin against each other (seen: a 2-core CPU sweep ~100x slower).
        env = dict(os.environ)
        if self.threads > 0:
            env.update(OMP_NUM_THREADS=str(self.threads), MKL_NUM_THREADS=str(self.threads))
        t0 = time.time()
        with files.log_file(log_dir / "stdout.txt") as so, files.log_file(log_dir / "stderr.txt") as se:
            rc = subprocess.call(cmd, stdout=so, stderr=se, env=env)
        return rc, (log_dir / "stderr.txt").read_text(), time.time() - t0

    def run(self, job):
        """Trains a job of jobs(): its row, or for stacked seeds the list of their rows."""
        name, sets, seed = job
        if isinstance(seed, list):
            return self.run_stacked(name, sets, seed)
        run_dir = self.run_dir(name, seed)
        files.make_directories(run_dir)
        rc, err, wall = self._train(self.command(sets, seed, run_dir), run_dir)
        return self.record(name, sets, seed, run_dir, rc, err, wall)

    def run_stacked(self, name: str, sets: list[str], seeds: list[int]) -> list[dict]:
        dirs = [self.run_dir(name, seed) for seed in seeds]
        for d in dirs:
            files.make_directories(d)
        flags = [resume_flags(d) for d in dirs]
        flag = ["--resume"] if all(f == ["--resume"] for f in flags) else (["--overwrite"] if any(flags) else [])
        cmd = self.base_command(sets)
        for seed, d in zip(seeds, dirs):
            cmd += ["--run", f"seed={seed} run_dir={d}"]
        if self.time_limit > 0:
            cmd += ["--time-limit", str(self.time_limit)]
        rc, err, wall = self._train(cmd + flag, dirs[0])  # the process's logs in the first run's dir
        return [self.record(name, sets, seed, d, rc, err, wall) for seed, d in zip(seeds, dirs)]

    def record(self, name: str, sets: list[str], seed: int, run_dir: Path, rc: int, err: str, wall: float) -> dict:
        """The run's row, appended to results.jsonl and said."""
        row = result_row(name, sets, seed, run_dir, rc, err, wall)
        row.update(self.row_extra.get(name, {}))
        with _WRITE_LOCK:
            files.append_line(self.results_path, json.dumps(row))
            self.new_steps += row.get("env_steps", 0) or 0
            if not self.quiet:
                status = row["status"] if row["status"] != "ok" else (
                    f"argmax {fmt(row.get('galopp_r_avg'))} sampled {fmt(row.get('galopp-sampled_r_avg'))} "
                    f"GS {fmt(row.get('gs_r_avg'))} in {row['train_seconds']:.0f} s")
                print(f"sweep {self.out.name}: {name} seed {seed}: {status}" +
                      (f" ({row.get('error')})" if row["status"] != "ok" else ""), flush=True)
        return row

    def finish(self, wall: float, parallel: int) -> tuple[str, bool]:
        """Writes results.csv and summary.md from every row in OUT; (summary, all rows ok)."""
        rows = load_rows(self.results_path)
        aggregate = (f"{len(self.todo)} runs trained now in {wall:.0f} s, {parallel} at a time: "
                     f"{self.new_steps / wall if wall > 0 and self.todo else 0:,.0f} env-steps/s aggregate "
                     f"(training, evaluation and start-up included).")
        return write_tables(self.out, rows, aggregate), all(r["status"] == "ok" for r in rows)


# What `galopp train` counts as a run already in run_dir, checkpoint.pt aside (train/runner.cpp,
# run_evidence): without --resume or --overwrite it refuses such a run_dir.
PREVIOUS_RUN_FILES = ("policy.pt", "progress.csv", "metrics.jsonl")


def resume_flags(run_dir: Path) -> list[str]:
    """The `galopp train` flag for run_dir: --resume where a checkpoint.pt is (a run cut short
    by --time-limit or a crash continues from it), else --overwrite where a previous attempt
    left its files (a run without checkpoints, a finished run without a row), else none."""
    if (run_dir / "checkpoint.pt").exists():
        return ["--resume"]
    if any((run_dir / name).exists() for name in PREVIOUS_RUN_FILES):
        return ["--overwrite"]
    return []


def run_jobs(fn, jobs: list, parallel: int) -> list:
    """[fn(job) for job in jobs], `parallel` at a time in threads. Once a job raises (a row
    that cannot be written), no job starts any more; the exception is raised when the running
    ones have ended."""
    stop = threading.Event()

    def guarded(job):
        if stop.is_set():
            return None
        try:
            return fn(job)
        except BaseException:
            stop.set()
            raise

    with cf.ThreadPoolExecutor(max_workers=max(1, parallel)) as pool:
        futures = [pool.submit(guarded, job) for job in jobs]
    for f in futures:
        if f.exception() is not None:
            raise f.exception()
    return [f.result() for f in futures]


def parse_seeds(text: str) -> list[int]:
    """'1,2,3' (or '1 2 3') -> [1, 2, 3]; anything else is refused with the form it takes."""
    parts = text.replace(",", " ").split()
    try:
        seeds = [int(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds are comma-separated integers, e.g. 1,2,3 (got {text!r})") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"no seed in {text!r}: give e.g. 1,2,3")
    return seeds


@files.exit_on_write_error("sweep")
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m galopp.sweep", description=__doc__.split("\n")[0],
                                 epilog="\n".join(__doc__.split("\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", required=True, help="base YAML config")
    ap.add_argument("--out", required=True, help="sweep directory (results, run dirs)")
    ap.add_argument("--variant", action="append", default=[], help='NAME="key=value ..." (repeatable)')
    ap.add_argument("--grid", action="append", default=[], help="key=v1,v2,... crossed with every variant")
    ap.add_argument("--set", action="append", default=[], help="key=value for every run")
    ap.add_argument("--seeds", default="1", type=parse_seeds, help="comma-separated training seeds, e.g. 1,2,3")
    ap.add_argument("--parallel", type=int, default=1, help="runs (processes) at a time")
    ap.add_argument("--stack-seeds", action="store_true",
                    help="train each variant's seeds as stacked runs in one process (galopp train --run: one "
                         "batched learning phase; docs/TRAINING.md)")
    ap.add_argument("--galopp", default=None, metavar="PATH",
                    help="the galopp binary (default: $GALOPP_BIN, else build/galopp, else galopp on PATH)")
    ap.add_argument("--time-limit", type=float, default=0, help="per-run --time-limit seconds (0: none)")
    ap.add_argument("--threads-per-run", type=int, default=0,
                    help="CPU threads of each run (OMP_NUM_THREADS and num_threads); 0: cores / parallel")
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    binary = find_binary(a.galopp)
    sweep = Sweep(a.config, Path(a.out), parse_variants(a.variant, a.grid), a.seeds,
                  a.set, binary, a.time_limit, a.quiet,
                  threads=a.threads_per_run or max(1, (os.cpu_count() or 1) // max(1, a.parallel)))
    if not a.quiet:
        print(f"sweep: {len(sweep.variants)} variants x {len(sweep.seeds)} seeds; {len(sweep.done)} done, "
              f"{len(sweep.todo)} to run, {a.parallel} at a time", flush=True)
    t0 = time.time()
    run_jobs(sweep.run, sweep.jobs(a.stack_seeds), a.parallel)
    text, ok = sweep.finish(time.time() - t0, a.parallel)
    if not a.quiet:
        print(text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
