"""galopp studies: the paper's seven studies as data, each trained through galopp.sweep into
OUT/<study>/ (resumable), with one results table per study.

  python3 -m galopp.studies [--only NAME[,NAME]] [--seeds 1,2,3] [--set k=v ...] [--parallel P]
      [--out runs/studies] [--deadline S] [--budget-s S] [--estimate] [--smoke]   # or: galopp studies ...

Each study is a list of configurations (a config file and overrides); every configuration is
trained with each seed (`galopp train`: the recipe of docs/TRAINING.md, the final evaluation
of galopp, galopp-sampled, RS, RSEC and GS on the same seeded episodes: 100 x 1000 steps,
env seed 0). A configuration that two studies share (open_room 2 + 2, l = 7, rho = 20,
decentralized is in five) is trained once: its row is copied into the other studies' results
(field `donor`). Per study, OUT/<study>/table.csv and table.json hold one row per
(configuration, seed, policy) with R_avg, its std and the SPEC section-13 metrics; table.json
lists the grid's missing cells. The trajectories study trains nothing: it renders the
baselines study's policies (galopp.render, which needs the extension) and measures where each
agent spends its time. Then draw the figures (python3 -m galopp.figures studies --out OUT) and
write the report (python3 -m galopp.report --out OUT).

Before training, the number of runs and an estimate of their GPU time are printed (--estimate:
print only; --budget-s S: say whether they fit S seconds and what would). --deadline S starts no
run expected to end more than S seconds after the start; the same command again trains the
runs left (so do --max-runs and an interrupted run: every finished run has its row).

--smoke replaces the budgets by tiny CPU ones (a few hundred env-steps, 50-step episodes,
4 evaluation episodes): the numbers mean nothing, the files have every field.

Every file goes through galopp.files (tables atomic, results.jsonl and log.jsonl a whole line
per append); a write that fails ends the command with one line naming the file, exit status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from . import files, sweep
from .machine import card_name, source_commit

# The configs are read relative to the repository root: the package's own when it runs from
# the source tree, else the working directory (a build's copy of the package, a wheel).
ROOT = sweep.ROOT if (sweep.ROOT / "configs").is_dir() else Path.cwd()

POLICIES = sweep.POLICIES  # galopp (argmax, the paper's), galopp-sampled, rs, rsec, gs
# Per (configuration, seed, policy): R_avg and its std over episodes, the worst episode's
# return, the means over episodes of the section-13 metrics, worst_staleness (the maximum
# over the episodes), worst_staleness_mean (the mean of each episode's maximum).
METRICS = ("r_avg", "r_std", "worst_return", "disconnection_pct", "mean_staleness", "fresh_fraction",
           "worst_staleness", "episodes")

# ---- the planner's throughput: measured defaults ---------------------------------------------
# The estimate and the deadline use these rates, measured on the 30M suite's trainings (the
# throughput table of docs/results/studies/README.md) and a 30M run alone on an H100 (60 s of
# training, 77 s with its evaluations). Another card is counted as an H100.
SOLO_SECONDS_PER_30M = 60.0        # one 30M-step run of 4 agents alone: its training
SOLO_EVAL_SECONDS = 17.0           # its marks and final evaluation
# 8 concurrent runs of 30M of 4 agents under MPS, evaluations and start-up included (663-666k
# env-steps/s on an H100 in three measurements; 7 at a time 628k, 11 at a time 638k: 8 is the
# width that gains most).
AGGREGATE_STEPS_PER_S = 664_000
CARD_STEPS_PER_S = {"H100": AGGREGATE_STEPS_PER_S, "H200": 757_000}
# A run's cost per env-step grows with its team, but not in proportion: a run of N agents costs
# (AGENT_COST_OFFSET + N) / (AGENT_COST_OFFSET + 4) of a run of 4 (N = 2: 0.76, N = 5: 1.12).
# Fitted to an H200 wave of 12 (6 runs of 4 agents, 3 of 2, 3 of 3: 433 s, against 8 of 4 in
# 317 s); it predicts an H200 wave of 10 (3 of 3, 6 of 4, 1 of 5: 387 s, measured 386 s) and an
# H100 wave of 11 (3 of 3, 3 of 4, 5 of 5: 508 s, measured 517 s).
AGENT_COST_OFFSET = 4.4
# Fewer than FULL_WIDTH runs in flight do not fill the card: the aggregate rate is FILL[k] of
# the rates above with k runs (linear between the points). 1: one run alone, its evaluations
# included (30M in 77 s: 390k of 664k); 4: an H100 wave of 4 runs of 5 agents (234 s, 575k in
# 4-agent env-steps/s), which also predicts its wave of 5 (281 s; measured 286 s).
FULL_WIDTH = 8
FILL = {1: 0.587, 4: 0.866, FULL_WIDTH: 1.0}

# Tiny CPU budgets for --smoke: 8 envs x 50-step episodes, 2 updates, marks at 200 and 400.
SMOKE_SETS = ["total_env_steps=400", "num_envs=8", "rollout_steps=25", "epochs=1", "minibatches=2",
              "episode_length=50", "eval_episodes=4", "eval_every=200", "eval_mark_episodes=2",
              "checkpoint_every_episodes=0", "num_threads=1"]


@dataclass
class Configuration:
    label: str                 # the sweep variant: unique within its study
    config: str                # config file, relative to the repository root
    overrides: list[str]       # key=value
    params: dict               # the swept parameters, for tables and figures
    smoke: list[str] = field(default_factory=list)  # extra overrides under --smoke only


@dataclass
class Study:
    name: str
    title: str
    setting: str
    finding: str               # the paper's finding, in words
    x: str                     # the parameter on the figure's x axis
    x_label: str
    configurations: list[Configuration]


# The studies train the map configs' recipe without keep_best, as the published tables were
# trained (docs/results/studies): keep_best only chooses which mark is handed over, and every
# seed of a study is trained alike.
STUDY_OVERRIDES = ["keep_best=false"]


def _open_room(label, overrides, params, smoke=()):
    return Configuration(label, "configs/open_room.yaml", list(overrides) + STUDY_OVERRIDES, params, list(smoke))


def _random_map(density_pct: int) -> Configuration:
    d = density_pct / 100
    # reward_scale 0 (1 / free cells) is refused for a pool of maps of different free-cell
    # counts; 1 / the expected free cells of a 30 x 30 map keeps the reward in the same units.
    return _open_room(f"d{density_pct:02d}", ["map=random", f"obstacle_density={d:g}",
                                              f"reward_scale={1 / (900 * (1 - d)):.6g}"],
                      {"obstacle_density_pct": density_pct}, smoke=["pool_size=16"])


STUDIES: list[Study] = [
    Study("comm_range", "Communication range rho",
          "open_room, 2 anchors + 2 auxiliaries, l = 7, decentralized maps; rho in {10, 15, 20, 25, 30} cells",
          "rho = 10 and 15 fail to monitor the region, 20 improves, above 20 the gain is marginal",
          "comm_range", "communication range rho (cells)",
          [_open_room(f"rho{r}", [f"comm_range={r}"], {"comm_range": r}) for r in (10, 15, 20, 25, 30)]),
    Study("sensing_range", "Sensing range l",
          "open_room, 2 anchors + 2 auxiliaries, rho = 20, decentralized maps; l in {5, 6, 7} cells "
          "(field of view g = 2l + 1)",
          "l = 5 -> 6 is a significant gain, 6 -> 7 a smaller one",
          "sensing_range", "sensing range l (cells)",
          [_open_room(f"l{l}", [f"sensing_range={l}"], {"sensing_range": l}) for l in (5, 6, 7)]),
    Study("team", "Team size N and anchors K",
          "open_room, l = 7, rho = 20, decentralized maps; N in 2..5 agents, each with K in 1..N anchors",
          "with one anchor R_avg improves with N, 4 -> 5 marginally; at N = 2 two anchors beat one; "
          "at N = 3..5 more anchors give marginal gains",
          "num_agents", "agents N",
          [_open_room(f"N{n}K{k}", [f"num_agents={n}", f"num_anchors={k}"], {"num_agents": n, "num_anchors": k})
           for n in range(2, 6) for k in range(1, n + 1)]),
    Study("obstacle_density", "Obstacle density",
          "random 30 x 30 maps (a new map per episode from a pool of 1024 made from the seed; "
          "the evaluation's pool comes from env seed 0, so its maps are not the training maps), "
          "2 anchors + 2 auxiliaries, l = 7, rho = 20; density 5%..30% in 5% steps",
          "5-15% is monitored well with < 10% disconnection; 20-30% gives a worse R_avg but fewer disconnections",
          "obstacle_density_pct", "obstacle density (% of cells)",
          [_random_map(p) for p in (5, 10, 15, 20, 25, 30)]),
    Study("map_sharing", "Centralized against decentralized maps",
          "open_room, 2 anchors + 2 auxiliaries, l = 7, rho = 20",
          "centralized maps are marginally better, statistically similar",
          "map_sharing", "map sharing",
          [_open_room(s, [f"map_sharing={s}"], {"map_sharing": s}) for s in ("centralized", "decentralized")]),
    Study("baselines", "GALOPP against RS, RSEC and GS",
          "open_room (2 anchors + 2 auxiliaries), two_room (1 anchor + 2 auxiliaries), four_room (2 + 2); "
          "l = 7, rho = 20, decentralized maps",
          "GALOPP beats RS, RSEC and GS on every map; GS is the best baseline",
          "map", "map",
          [Configuration(m, f"configs/{m}.yaml", list(STUDY_OVERRIDES), {"map": m})
           for m in ("open_room", "two_room", "four_room")]),
    Study("trajectories", "Trajectories",
          "an evaluation episode (env seed 0, episode 0) of the baselines study's argmax policy of the first "
          "seed on each map, rendered; per agent the share of steps in each region of the map",
          "on two_room the anchor holds the corridor while the auxiliaries take the rooms; on four_room and "
          "open_room the team splits the map",
          "map", "map", []),
]
BY_NAME = {s.name: s for s in STUDIES}
TRAJECTORY_SOURCE = "baselines"

# ---- configurations, keys and the estimate --------------------------------------------------

def config_sections(path: str) -> tuple[dict, dict]:
    """(env, train) key -> text value of a config file (env keys at the top level or under env:)."""
    doc = yaml.safe_load((ROOT / path).read_text()) or {}
    env = {k: v for k, v in doc.items() if k not in ("env", "train")}
    env.update(doc.get("env") or {})
    return ({k: str(v) for k, v in env.items()}, {k: str(v) for k, v in (doc.get("train") or {}).items()})


def _norm(v: str) -> str:
    try:
        return repr(float(v))
    except ValueError:
        return v.lower()


def config_key(c: Configuration, sets: list[str]) -> str:
    """The configuration as trained: the config file's keys with the overrides and the suite's
    --set applied, values normalized ("20" == "20.0"). Env and train keys have distinct names
    (`galopp train --set` tells them apart by name). Two configurations of one key are the
    same training run; a key the file does not name counts only where it is set."""
    env, train = config_sections(c.config)
    merged = {**env, **train}
    for kv in c.overrides + sets:
        k, _, v = kv.partition("=")
        merged[k] = v
    merged.pop("run_dir", None)
    return json.dumps({k: _norm(v) for k, v in sorted(merged.items())}, sort_keys=True)


def budget_of(c: Configuration, sets: list[str]) -> int:
    _, train = config_sections(c.config)
    steps = int(float(train.get("total_env_steps", 30_000_000)))
    for kv in c.overrides + sets:
        k, _, v = kv.partition("=")
        if k == "total_env_steps":
            steps = int(float(v))
    return steps


def agents_of(c: Configuration) -> int:
    env, _ = config_sections(c.config)
    n = int(env.get("num_agents", 4))
    for kv in c.overrides:
        if kv.startswith("num_agents="):
            n = int(kv.partition("=")[2])
    return n


def relative_cost(c: Configuration) -> float:
    """Cost per env-step of a run of this configuration against one of 4 agents."""
    return (AGENT_COST_OFFSET + agents_of(c)) / (AGENT_COST_OFFSET + 4)


def work_of(c: Configuration, sets: list[str]) -> float:
    """The run's budget in env-steps of a 4-agent run, the unit of the measured rates."""
    return budget_of(c, sets) * relative_cost(c)


def solo_seconds(work: float) -> float:
    """Wall time of one run of this work (4-agent env-steps) alone on an H100, its evaluations
    included."""
    return SOLO_SECONDS_PER_30M * work / 30e6 + SOLO_EVAL_SECONDS


def card_rate(card: str) -> float:
    """Aggregate env-steps per second of 8 runs of 4 agents under MPS on this card."""
    return next((rate for name, rate in CARD_STEPS_PER_S.items() if name in card), AGGREGATE_STEPS_PER_S)


def fill(in_flight: int) -> float:
    """The share of the card's full aggregate rate that this many concurrent runs reach."""
    k = max(1, in_flight)
    points = sorted(FILL.items())
    for (k0, f0), (k1, f1) in zip(points, points[1:]):
        if k <= k1:
            return f0 + (f1 - f0) * (k - k0) / (k1 - k0)
    return 1.0


def wave_seconds(works: list[float], parallel: int, rate: float) -> float:
    """Wall time of a wave of these runs sharing the card (at most `parallel` at a time): their
    mean work times the runs in flight, over the aggregate rate those runs reach."""
    if not works:
        return 0.0
    k = min(max(1, parallel), len(works))
    shared = k * (sum(works) / len(works)) / (rate * fill(k))
    # Never less than the longest run alone (a wave of one or two does not fill the card).
    alone = max(solo_seconds(w) for w in works) * AGGREGATE_STEPS_PER_S / rate
    return max(shared, alone)


def estimate(runs: list[tuple[Configuration, int]], sets: list[str], parallel: int,
             budget_s: float = 0, card: str = "H100") -> str:
    """The runs' GPU time on `card` from the measured rates, `parallel` at a time; with
    budget_s > 0, whether they fit that many seconds and, if not, what would."""
    steps = sum(budget_of(c, sets) for c, _ in runs)
    work = sum(work_of(c, sets) for c, _ in runs)
    solo = sum(solo_seconds(work_of(c, sets)) for c, _ in runs)
    rate = card_rate(card)
    full = rate * fill(parallel)  # fewer than FULL_WIDTH at a time do not fill the card
    total = work / full
    per_run = work / len(runs) if runs else 0
    wave = parallel * per_run / full
    lines = [
        f"estimate: {len(runs)} training runs, {steps / 1e9:.2f}B env-steps "
        f"(mean {agents_of_mean(runs):.1f} agents per run; a run of N agents costs "
        f"({AGENT_COST_OFFSET:g} + N) / {AGENT_COST_OFFSET + 4:g} of one of 4, the team of the measured rates).",
        f"  one at a time: {solo / 60:.0f} min (60 s per 30M-step run alone + ~17 s of evaluation);",
        f"  {parallel} at a time under MPS on {card}: {total / 60:.1f} min at {full / 1e3:.0f}k env-steps/s "
        f"aggregate; a wave of {parallel} runs takes {wave:.0f} s.",
    ]
    if budget_s > 0:
        if total <= budget_s:
            lines.append(f"  fits the budget of {budget_s:.0f} s ({total:.0f} s).")
        else:
            avail = budget_s * full
            seeds = len({s for _, s in runs}) or 1
            lines.append(f"  does NOT fit the budget of {budget_s:.0f} s ({total:.0f} s). What would:")
            lines.append(f"   - fewer seeds: {int(avail // (work / seeds)) if work else 0} seed(s) of every configuration "
                         f"({len(runs) // seeds} runs per seed);")
            lines.append(f"   - shorter budgets: {math.floor(avail / work * steps / len(runs) / 1e5) / 10:.1f}M env-steps "
                         f"per run with {seeds} seeds (the recipe passes GS at 10-22M on open_room);")
            lines.append(f"   - or {math.ceil(total / budget_s)} runs of the command with --deadline {budget_s:.0f} "
                         "(the suite resumes); more runs at a time do not help (11 at a time: 638k env-steps/s on an H100).")
    return "\n".join(lines)


def agents_of_mean(runs) -> float:
    return sum(agents_of(c) for c, _ in runs) / len(runs) if runs else 0.0


# ---- running the studies --------------------------------------------------------------------

def plan(studies: list[Study], seeds: list[int], sets: list[str], out: Path):
    """(owners, followers, copies) of the cells not done yet. owners: {(config key, seed):
    (study, configuration)}, one run to train per key and seed; followers: the other cells of
    an owner's key, which get its row once it ran; copies: cells whose key and seed an
    earlier run of the suite trained (an ok row with that config_key in OUT/*/results.jsonl),
    with that row."""
    done: dict[tuple[str, int], tuple[str, dict]] = {}
    for results in sorted(out.glob("*/results.jsonl")):
        for r in sweep.load_rows(results):
            if r["status"] == "ok" and "config_key" in r:
                done.setdefault((r["config_key"], r["seed"]), (results.parent.name, r))
    owners, followers, copies = {}, [], []
    for st in studies:
        have = {(r["variant"], r["seed"]) for r in sweep.load_rows(out / st.name / "results.jsonl")
                if r["status"] == "ok"}
        for c in st.configurations:
            key = config_key(c, sets)
            for seed in seeds:
                if (c.label, seed) in have:
                    continue
                if (key, seed) in done:
                    copies.append((st, c, seed, done[(key, seed)]))
                elif (key, seed) in owners:
                    followers.append((st, c, seed, owners[(key, seed)]))
                else:
                    owners[(key, seed)] = (st, c)
    return owners, followers, copies


def append_row(st: Study, row: dict, out: Path) -> None:
    files.make_directories(out / st.name)
    with sweep._WRITE_LOCK:
        files.append_line(out / st.name / "results.jsonl", json.dumps(row))


def copy_row(st: Study, c: Configuration, donor_study: str, row: dict, out: Path) -> None:
    append_row(st, dict(row, variant=c.label, overrides=" ".join(c.overrides),
                        donor=f"{donor_study}/{row['variant']}"), out)


def import_runs(studies: list[Study], seeds: list[int], sets: list[str], out: Path, sources: list[Path]) -> int:
    """Rows of runs trained outside the suite (galopp.sweep output folders) become the cells
    whose configuration they are.
    A run matches a configuration when every key of its config_key (the file's keys, the
    overrides and --set) has that value in the run's own config.yaml, and its seed is one
    asked for; the run folder is copied to OUT/<study>/runs/ without weights (but for the
    policy.pt of the trajectories study's source, which it renders), the row keeps `donor` =
    "import:<source>/<variant>". Cells already done are kept. Returns the rows imported."""
    runs = []  # (source, row, run folder, its resolved config normalized), read once
    for src in sources:
        for r in sweep.load_rows(src / "results.jsonl"):
            run = src / "runs" / Path(r["run_dir"]).name
            if r["status"] == "ok" and r["seed"] in seeds and (run / "config.yaml").exists():
                env, train = config_sections(str((run / "config.yaml").resolve()))
                runs.append((src, r, run, {k: _norm(v) for k, v in {**env, **train}.items()}))
    n = 0
    for st in studies:
        have = {(r["variant"], r["seed"]) for r in sweep.load_rows(out / st.name / "results.jsonl")
                if r["status"] == "ok"}
        for c in st.configurations:
            key = config_key(c, sets)
            want = json.loads(key)
            for src, r, run, got in runs:
                if (c.label, r["seed"]) in have or any(got.get(k) != v for k, v in want.items()):
                    continue
                dest = out / st.name / "runs" / f"{c.label}__s{r['seed']}"
                if dest.exists():
                    shutil.rmtree(dest)
                keep = {"policy.pt"} if st.name == TRAJECTORY_SOURCE else set()
                files.make_directories(dest.parent)
                files.copy_tree(run, dest, ignore=lambda _, names, keep=keep: [
                    x for x in names if x.endswith(".pt") and x not in keep])
                append_row(st, dict(r, variant=c.label, overrides=" ".join(c.overrides), run_dir=str(dest),
                                    config_key=key, config=c.config, study=st.name,
                                    donor=f"import:{src}/{r['variant']}"), out)
                have.add((c.label, r["seed"]))
                n += 1
                print(f"studies: imported {st.name}/{c.label} seed {r['seed']} from {run}", flush=True)
    return n


def run_studies(studies, seeds, sets, out: Path, parallel: int, binary: str, time_limit: float, quiet: bool,
                max_runs: int = 0, deadline: float = 0, stack_seeds: bool = False) -> bool:
    """Trains the cells not done yet (at most max_runs runs). deadline > 0 (seconds from the
    start of the training): a run starts only if it is expected to end before it, so that a
    suite bounded from outside (a job's time limit) still ends with its tables; the same
    command again trains the runs left. Expected: the run's budget at the slowest rate
    (env-steps per wall second) of the runs finished so far, and never less than the wave
    estimate (wave_seconds: these runs weighted by their teams, at the rate of the card they
    run on). A rate, not a wall time: the first run to end is the shortest (fewer agents, a
    resumed run), not a typical one. stack_seeds: a configuration's seeds train as stacked runs
    in one process (galopp train --run), one job."""
    owners, followers, copies = plan(studies, seeds, sets, out)
    if max_runs > 0:  # the first max_runs runs now; the same command again resumes with the rest
        owners = dict(list(owners.items())[:max_runs])
    for st, c, seed, (donor_study, row) in copies:
        copy_row(st, c, donor_study, row, out)
    # One Sweep per (study, config file), each with the configurations it owns.
    sweeps: dict[tuple[str, str], sweep.Sweep] = {}
    jobs, works = [], []
    stacked: dict[tuple, int] = {}  # stack_seeds: (sweep, configuration) -> its job
    for (key, seed), (st, c) in owners.items():
        k = (st.name, c.config)
        if k not in sweeps:
            sweeps[k] = sweep.Sweep(str(ROOT / c.config), out / st.name, [], [], sets, binary, time_limit, quiet,
                                    row_extra={}, threads=max(1, (os.cpu_count() or 1) // max(1, parallel)))
        sw = sweeps[k]
        sw.row_extra[c.label] = {"config_key": key, "config": c.config, "study": st.name}
        overrides = c.overrides + (c.smoke if SMOKE else [])
        if stack_seeds and (k, c.label) in stacked:  # one more stacked run of this configuration
            i = stacked[(k, c.label)]
            jobs[i][1][2].append(seed)
            jobs[i] = (sw, jobs[i][1], jobs[i][2] + budget_of(c, sets))
        else:
            stacked[(k, c.label)] = len(jobs)
            jobs.append((sw, (c.label, overrides, [seed] if stack_seeds else seed), budget_of(c, sets)))
        works.append(work_of(c, sets))
    print(f"studies: {len(jobs)} runs to train, {len(followers)} shared with another study, "
          f"{len(copies)} copied from earlier runs; {parallel} at a time", flush=True)

    rates: list[float] = []  # env-steps per wall second of the runs finished so far
    card = card_name() if deadline > 0 else ""
    rate = card_rate(card)
    wave = wave_seconds(works, parallel, rate)
    if deadline > 0 and jobs:
        print(f"studies: a wave of these runs is expected to take {wave:.0f} s on {card} "
              f"({rate / 1e3:.0f}k env-steps/s of 4-agent runs)", flush=True)

    def run(job):
        sw, j, budget = job
        if deadline > 0:
            expected = wave
            if rates:
                expected = max(expected, budget / min(rates))
            if time.time() - t0 + expected > deadline:
                print(f"studies: {sw.out.name}/{j[0]} seed {j[2]} not started: expected {expected:.0f} s, "
                      f"{deadline - (time.time() - t0):.0f} s left before the deadline", flush=True)
                return None
        started = time.time()
        got = sw.run(j)
        elapsed = time.time() - started
        rows = got if isinstance(got, list) else [got]  # stacked seeds: a row each
        steps = sum(r.get("env_steps") or 0 for r in rows if r["status"] == "ok")
        if steps and elapsed > 0:
            rates.append(steps / elapsed)
        for row in rows:
            if row["status"] != "ok":
                continue
            for fst, fc, fseed, (ost, oc) in followers:
                if (ost.name, oc.label, fseed) == (sw.out.name, j[0], row["seed"]):
                    copy_row(fst, fc, ost.name, row, out)
        return rows

    t0 = time.time()
    results = sweep.run_jobs(run, jobs, parallel)
    wall = time.time() - t0
    rows = [r for got in results if got is not None for r in got]
    skipped = sum(len(j[1][2]) if isinstance(j[1][2], list) else 1 for j, got in zip(jobs, results) if got is None)
    if skipped:
        print(f"studies: {skipped} runs not started before the deadline of {deadline:.0f} s: "
              f"the same command again trains them", flush=True)
    for sw in sweeps.values():
        sw.finish(wall, parallel)
    steps = sum(r.get("env_steps", 0) or 0 for r in rows)
    print(f"studies: {len(rows)} runs in {wall:.0f} s: {steps / wall if rows and wall > 0 else 0:,.0f} "
          f"env-steps/s aggregate", flush=True)
    if rows:
        log_run(out, {"studies": [s.name for s in studies], "runs": len(rows), "parallel": parallel,
                       "wall_seconds": round(wall, 1), "env_steps": steps,
                       "failed": sum(r["status"] != "ok" for r in rows),
                       **({"deadline_seconds": deadline, "not_started": skipped} if deadline > 0 else {})})
    return all(r["status"] == "ok" for r in rows)


def log_run(out: Path, info: dict) -> None:
    """One line per run of the suite that trained something, OUT/log.jsonl: what ran, for how
    long, on what card, at what commit (a results README's card, date and commit)."""
    info = {"date": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()), "card": card_name(),
            "commit": source_commit(), "smoke": SMOKE, **info}
    files.append_line(out / "log.jsonl", json.dumps(info))


# ---- per-study tables -----------------------------------------------------------------------

def run_path(row: dict) -> str:
    """The run dir relative to OUT: <study>/runs/<variant>__s<seed> (rows carry the absolute
    path of the machine that trained them)."""
    parts = Path(row["run_dir"]).parts
    return str(Path(*parts[-3:]))


def table_rows(st: Study, seeds: list[int], out: Path) -> tuple[list[dict], list[str]]:
    rows = {(r["variant"], r["seed"]): r for r in sweep.load_rows(out / st.name / "results.jsonl")}
    table, missing = [], []
    for c in st.configurations:
        for seed in seeds:
            r = rows.get((c.label, seed))
            if r is None or r["status"] != "ok":
                why = "not run" if r is None else f"failed: {r.get('error', '')}"
                missing.append(f"{st.name}/{c.label} seed {seed} ({why})")
                continue
            for p in POLICIES:
                if f"{p}_r_avg" not in r:
                    missing.append(f"{st.name}/{c.label} seed {seed} policy {p} (not in eval.json)")
                    continue
                t = {"study": st.name, "configuration": c.label, "config": c.config,
                     "overrides": " ".join(c.overrides), **c.params, "seed": seed, "policy": p}
                for m in METRICS:
                    src = {"worst_staleness": f"{p}_worst_staleness", "episodes": f"{p}_episodes"}.get(m, f"{p}_{m}")
                    t[m] = r.get(src)
                t["worst_staleness_mean"] = r.get(f"{p}_worst_staleness_mean")
                for m in ("disconnection_pct", "mean_staleness", "fresh_fraction"):
                    t[f"{m}_std"] = r.get(f"{p}_{m}_std")
                t["env_steps"] = r.get("env_steps")
                t["train_seconds"] = r.get("train_seconds")
                t["run"] = run_path(r)
                t["donor"] = r.get("donor", "")
                table.append(t)
    return table, missing


TABLE_FIELDS = ["study", "configuration", "config", "overrides", "seed", "policy", "episodes", "r_avg", "r_std",
                "worst_return", "disconnection_pct", "mean_staleness", "fresh_fraction", "worst_staleness",
                "worst_staleness_mean", "disconnection_pct_std", "mean_staleness_std", "fresh_fraction_std", "env_steps", "train_seconds", "run", "donor"]


def write_table(st: Study, seeds: list[int], out: Path, command: str, sets: list[str]) -> list[str]:
    # The seeds asked for and every seed trained before: a run of the suite for seeds 2,3 keeps seed 1.
    labels = {c.label for c in st.configurations}
    seeds = sorted(set(seeds) | {r["seed"] for r in sweep.load_rows(out / st.name / "results.jsonl")
                                 if r["variant"] in labels})
    table, missing = table_rows(st, seeds, out)
    params = list(dict.fromkeys(k for c in st.configurations for k in c.params))
    fields = TABLE_FIELDS[:4] + params + TABLE_FIELDS[4:]
    files.make_directories(out / st.name)
    files.atomic_write_text(out / st.name / "table.csv", sweep.csv_text(fields, table, extrasaction="ignore"))
    doc = {"study": st.name, "title": st.title, "setting": st.setting, "paper_finding": st.finding,
           "x": st.x, "x_label": st.x_label, "params": params, "command": command, "sets": sets, "seeds": seeds,
           "smoke": SMOKE, "policies": list(POLICIES),
           "configurations": [{"label": c.label, "config": c.config, "overrides": c.overrides, "params": c.params}
                              for c in st.configurations],
           "rows": table, "missing": missing}
    files.atomic_write_text(out / st.name / "table.json", json.dumps(doc, indent=1) + "\n")
    return missing


def grid_cells(st: Study, seeds: list[int]) -> set[tuple[str, int, str]]:
    return {(c.label, s, p) for c in st.configurations for s in seeds for p in POLICIES}


def parse_seed_choice(text: str) -> tuple[str | None, list[int]]:
    """One --seeds item of galopp.report and galopp.figures: '1,2' (every study's seeds) or
    'NAME=1' (study NAME's alone, over the first form), as (None or NAME, seeds)."""
    name, sep, rest = text.partition("=")
    if not sep:
        return None, sweep.parse_seeds(text)
    if name not in BY_NAME:
        raise argparse.ArgumentTypeError(f"--seeds {text}: no such study {name!r} "
                                         f"(the studies: {', '.join(s.name for s in STUDIES)})")
    return name, sweep.parse_seeds(rest)


def seed_choice(items: list[tuple[str | None, list[int]]] | None) -> dict | None:
    """The repeated --seeds items as {None: every study's seeds, NAME: study NAME's}; None
    when none was given (every seed of every table). A later item wins over an earlier one."""
    return dict(items) if items else None


def seeds_for(choice: dict | None, name: str) -> list[int] | None:
    """The seeds of a seed_choice that study NAME is restricted to (None: all of its table's)."""
    return choice.get(name, choice.get(None)) if choice else None


def describe_seeds(choice: dict | None) -> tuple[str, str]:
    """(the --seeds arguments, the words) of a seed_choice; ("", "") for none."""
    if not choice:
        return "", ""
    join = lambda ss: ",".join(map(str, ss))  # noqa: E731
    words = lambda ss: f"seed{'s' if len(ss) > 1 else ''} {', '.join(map(str, ss))}"  # noqa: E731
    args = "".join(f" --seeds {join(ss)}" for n, ss in choice.items() if n is None)
    args += "".join(f" --seeds {n}={join(ss)}" for n, ss in choice.items() if n is not None)
    default = choice.get(None)
    text = words(default).capitalize() if default else "All seeds"
    named = [f"{n}: {words(ss)}" for n, ss in choice.items() if n is not None]
    text += f" ({'; '.join(named)})" if named else ""
    return args.strip(), text


def load_table(path: Path, seeds: list[int] | None = None) -> dict:
    """A study's table.json; with seeds, restricted to them: its rows, its "seeds" (the ones
    asked for, so a seed it never trained shows as missing cells) and its "missing" list. A
    table without configurations (the trajectories study) is returned whole."""
    doc = json.loads(path.read_text())
    if seeds is None or not doc.get("configurations"):
        return doc
    keep = set(seeds)
    doc["rows"] = [r for r in doc["rows"] if r.get("seed") in keep]
    doc["seeds"] = sorted(keep)
    # "<study>/<configuration> seed <s> (<why>)", as table_rows writes them
    doc["missing"] = [m for m in doc.get("missing", [])
                      if int(m.split(" seed ", 1)[1].split()[0]) in keep]
    return doc


def check_table(path: Path | dict) -> list[str]:
    """The cells of the study's grid (configurations x seeds x policies) that table.json (or
    a table loaded with load_table) lacks, and rows without a finite R_avg; [] for a complete
    table."""
    doc = path if isinstance(path, dict) else json.loads(path.read_text())
    st = BY_NAME[doc["study"]]
    have = {(r["configuration"], r["seed"], r["policy"]) for r in doc["rows"]
            if isinstance(r.get("r_avg"), (int, float)) and math.isfinite(r["r_avg"])}
    return sorted(f"{st.name}/{c} seed {s} {p}" for c, s, p in grid_cells(st, doc["seeds"]) - have)


@dataclass
class Agg:
    """One (configuration, policy) over its seeds: each seed has n episodes of mean m_s and
    (population) std sd_s. mean: the mean over all episodes; std: their std (seeds and
    episodes pooled, what the figures' error bars show); se: the standard error of the mean,
    the larger of the between-seed one (sd of the seed means / sqrt(S), S >= 2) and the
    episode one (std / sqrt(S n)): a seed's episodes share its policy, so the seed is the
    unit where seeds differ more than their episodes say. The baselines do not depend on the
    training seed (same env seed, same episodes), so theirs is the episode one."""
    mean: float
    std: float
    se: float
    seeds: int
    episodes: int


def pooled(rows: list[dict], key: str, std_key: str | None) -> Agg | None:
    vals = [(r[key], r.get(std_key) if std_key else 0.0, r.get("episodes") or 1) for r in rows
            if isinstance(r.get(key), (int, float))]
    if not vals:
        return None
    n = sum(w for _, _, w in vals)
    mean = sum(m * w for m, _, w in vals) / n
    var = sum(w * ((sd or 0.0) ** 2 + (m - mean) ** 2) for m, sd, w in vals) / n
    std = math.sqrt(var)
    se = std / math.sqrt(n)
    if len(vals) >= 2:
        means = [m for m, _, _ in vals]
        mm = sum(means) / len(means)
        se = max(se, math.sqrt(sum((m - mm) ** 2 for m in means) / (len(means) - 1) / len(means)))
    return Agg(mean, std, se, len(vals), int(n))


def aggregate(doc: dict, metric: str = "r_avg") -> dict[tuple[str, str], Agg]:
    """{(configuration, policy): Agg} of a study's table.json for r_avg (std r_std) or a
    section-13 metric (std <metric>_std)."""
    std_key = "r_std" if metric == "r_avg" else f"{metric}_std"
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in doc["rows"]:
        groups.setdefault((r["configuration"], r["policy"]), []).append(r)
    out = {}
    for k, rows in groups.items():
        a = pooled(rows, metric, std_key)
        if a is not None:
            out[k] = a
    return out


# ---- the trajectories study ----------------------------------------------------------------

def run_trajectories(seeds: list[int], out: Path, steps: int | None, every: int, command: str = "") -> list[str]:
    """Renders the baselines study's argmax policy of the first seed on each map (an
    evaluation episode: env seed 0, episode 0) and writes OUT/trajectories/table.json with
    each agent's share of steps per region. Needs the Python module and the policies."""
    try:
        from galopp import _galopp, render  # noqa: F401  (torch and the extension)
    except ImportError as e:
        raise SystemExit(f"studies: the trajectories study needs the galopp extension "
                         f"(PYTHONPATH=build/python): {e}")

    st = BY_NAME["trajectories"]
    src = BY_NAME[TRAJECTORY_SOURCE]
    rows_by = {(r["variant"], r["seed"]): r for r in sweep.load_rows(out / src.name / "results.jsonl")}
    seed = seeds[0]
    rows, missing, maps = [], [], []
    for c in src.configurations:
        r = rows_by.get((c.label, seed))
        run_dir = out / run_path(r) if r else None
        if r is None or r["status"] != "ok" or not (run_dir / "policy.pt").exists():
            missing.append(f"{st.name}/{c.label} seed {seed} (no {TRAJECTORY_SOURCE} policy.pt"
                           f"{' at ' + str(run_dir) if run_dir else ''})")
            continue
        dest = out / st.name / c.label
        ep = render.main(["--run-dir", str(run_dir), "--out", str(dest), "--every", str(every),
                          *(["--steps", str(steps)] if steps else []), "--quiet"])
        regions = render.regions_for(ep.map_name, *ep.obstacles.shape)
        occ = render.occupancy(ep, regions)
        for i, shares in enumerate(occ):
            rows.append({"study": st.name, "map": c.label, "seed": seed, "agent": i,
                         "role": "anchor" if ep.is_anchor[i] else "auxiliary", **shares,
                         "top_region": max(shares, key=shares.get), "steps": ep.steps,
                         "episode_return": ep.episode_return, "render": f"{c.label}/episode.gif",
                         "trajectory": f"{c.label}/trajectory.png"})
        maps.append({"map": c.label, "regions": [n for n, _ in regions], "run": run_path(r)})
    files.make_directories(out / st.name)
    doc = {"study": st.name, "title": st.title, "setting": st.setting, "paper_finding": st.finding,
           "seeds": [seed], "smoke": SMOKE, "maps": maps, "rows": rows, "missing": missing,
           "command": command, "x": st.x, "x_label": st.x_label, "params": ["map"], "configurations": []}
    files.atomic_write_text(out / st.name / "table.json", json.dumps(doc, indent=1) + "\n")
    files.atomic_write_text(out / st.name / "table.csv",
                            sweep.csv_text(list(dict.fromkeys(k for r in rows for k in r)), rows))
    return missing


SMOKE = False


@files.exit_on_write_error("studies")
def main(argv: list[str] | None = None) -> int:
    global SMOKE
    ap = argparse.ArgumentParser(prog="python -m galopp.studies", description=__doc__.split("\n")[0],
                                 epilog="\n".join(__doc__.split("\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default="", help="comma-separated studies: " + ", ".join(BY_NAME))
    ap.add_argument("--seeds", default=None, type=sweep.parse_seeds,
                    help="comma-separated training seeds (default 1,2,3; --smoke: 1,2)")
    ap.add_argument("--set", action="append", default=[], help="key=value for every run (after --smoke's)")
    ap.add_argument("--parallel", type=int, default=FULL_WIDTH, help="runs at a time (default %(default)s)")
    ap.add_argument("--stack-seeds", action="store_true",
                    help="train each configuration's seeds as stacked runs in one process (galopp train --run; "
                         "--parallel then counts processes)")
    ap.add_argument("--out", default="runs/studies", help="results folder (default %(default)s)")
    ap.add_argument("--galopp", default=None, metavar="PATH",
                    help="the galopp binary (default: $GALOPP_BIN, else build/galopp, else galopp on PATH)")
    ap.add_argument("--time-limit", type=float, default=0, help="per-run --time-limit seconds (0: none)")
    ap.add_argument("--max-runs", type=int, default=0,
                    help="train at most this many runs now (0: all); the same command again trains the rest")
    ap.add_argument("--deadline", type=float, default=0, metavar="SECONDS",
                    help="start no run that is expected to end more than SECONDS after the start (0: none); "
                         "the same command again trains the runs left")
    ap.add_argument("--budget-s", type=float, default=0, metavar="SECONDS",
                    help="the GPU seconds the estimate checks the runs against (0: no check)")
    ap.add_argument("--card", default="H100",
                    help="the card the estimate is for (H100 or H200: the measured rates; default %(default)s)")
    ap.add_argument("--smoke", action="store_true", help="tiny CPU budgets (numbers mean nothing)")
    ap.add_argument("--estimate", action="store_true", help="print the runs and the GPU estimate, run nothing")
    ap.add_argument("--render-steps", type=int, default=None, help="trajectories: steps rendered (default T - 1)")
    ap.add_argument("--render-every", type=int, default=5, help="trajectories: one GIF frame every this many steps")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--import-runs", default="",
                    help="comma-separated sweep folders whose runs fill the cells of their configuration "
                         "(matched on config.yaml with the same --set; nothing is trained for those cells; "
                         "with --estimate too, which then shows what is left to train)")
    a = ap.parse_args(argv)
    SMOKE = a.smoke
    if a.smoke:  # torch's CPU threads spin against each other in concurrent small runs (7x slower)
        os.environ.setdefault("OMP_NUM_THREADS", "1")
    names = [n for n in a.only.split(",") if n] or [s.name for s in STUDIES]
    for n in names:
        if n not in BY_NAME:
            raise SystemExit(f"studies: --only {n}: no such study (studies: {', '.join(BY_NAME)})")
    studies = [BY_NAME[n] for n in names]
    seeds = a.seeds or ([1, 2] if a.smoke else [1, 2, 3])
    sets = (SMOKE_SETS if a.smoke else []) + a.set
    out = Path(a.out)
    command = "python3 -m galopp.studies " + " ".join(shlex.quote(x) for x in (argv if argv is not None else sys.argv[1:]))

    trained = [s for s in studies if s.configurations]
    if a.import_runs:
        sources = [Path(x) for x in a.import_runs.split(",") if x]
        for src in sources:
            if not (src / "results.jsonl").exists():
                raise SystemExit(f"studies: --import-runs {src}: no results.jsonl there")
        n = import_runs(trained, seeds, sets, out, sources)
        print(f"studies: {n} runs imported from {', '.join(map(str, sources))}")
    owners, followers, copies = plan(trained, seeds, sets, out)
    configs = sum(len(s.configurations) for s in trained)
    print(f"studies: {len(trained)} studies, {configs} configurations x {len(seeds)} seeds = "
          f"{configs * len(seeds)} cells; {len(owners)} runs to train here ({len(followers)} cells share a run, "
          f"{len(copies)} copied from earlier runs)")
    print(estimate([(c, seed) for (key, seed), (st, c) in owners.items()], sets, a.parallel, a.budget_s, a.card))
    if a.estimate:
        all_runs = plan(trained, seeds, sets, Path("/nonexistent"))[0]
        print("the whole selection from scratch:")
        print(estimate([(c, seed) for (key, seed), (st, c) in all_runs.items()], sets, a.parallel, a.budget_s,
                       a.card))
        return 0
    binary = sweep.find_binary(a.galopp) if trained and owners else ""
    ok = run_studies(trained, seeds, sets, out, a.parallel, binary, a.time_limit, a.quiet,
                     a.max_runs, a.deadline, a.stack_seeds) if trained else True
    missing = []
    for st in trained:
        missing += write_table(st, seeds, out, command, sets)
    if "trajectories" in names:
        missing += run_trajectories(seeds, out, a.render_steps, a.render_every, command)
    for m in missing:
        print(f"studies: missing {m}")
    # With --max-runs or --deadline, cells not run yet are left for the same command again, not an error.
    later = (a.max_runs > 0 or a.deadline > 0) and all(m.endswith("(not run)") for m in missing)
    print(f"studies: tables in {out}/<study>/table.csv and table.json"
          + (f"; {len(missing)} cells missing" if missing else "")
          + ("; pass the same command again to train them" if missing and later else ""))
    return 0 if ok and (not missing or later) else 1


if __name__ == "__main__":
    sys.exit(main())
