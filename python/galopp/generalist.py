"""galopp generalist: policies trained on a pool of floor plans, evaluated zero-shot.

    python3 -m galopp.generalist --policy runs/generalist/runs/default__s1/policy.pt \\
        --specialist open_room=runs/open_room/policy.pt --out runs/generalist_eval
        [--maps open_room,two_room,four_room] [--plans 100] [--plan-seed 1000] [--episodes 100]
        [--plan-episodes 20] [--seed 0] [--device cpu|cuda] [--threads N] [--set key=value ...]
        [--planner] [--planner-plans 10]
                                                                    # or: galopp generalist ...

The targets: each map of --maps (shipped maps, or map files) and --plans floor plans of seed
--plan-seed, written by galopp-maps into OUT/plans/ (rooms_0000.txt, ..., summary.csv) with the
first policy's plan keys (random_height, random_width, room_side_min, room_side_max,
door_width, corridor_width) and --set. On each target a policy is evaluated with the env config
it records (its team, sensing and communication ranges, T, ...) with the map replaced by the
target's and --set applied, as galopp.evaluate(..., allow_config_mismatch=True) does: GS, the
policy's argmax and its sampled actions on the same episodes (env seed --seed, the paper's
protocol), --episodes on a map, --plan-episodes on a plan; and a map's specialist (--specialist
MAP=POLICY: a policy trained on that map with the same team) on the map's episodes, or, with
--specialist-runs MAP=CSV, the specialists of a run table evaluated already on these episodes
(galopp.sweep's runs.csv: the mean argmax R_avg of its runs of that map). With
--planner, the reference planner (`plan`, docs/PLANNER.md, its default budget) on the same
episodes of every map and of the first --planner-plans plans (it costs ~100x a policy per
env-step: docs/results/planner).

A row per (policy, target) in OUT/generalist.csv and OUT/generalist.json: R_avg and its
standard error (std / sqrt(episodes), the std over episodes as evaluate gives it) of GS,
argmax, sampled, the specialist and the planner; z = (R_policy - R_gs) / sqrt(se_policy^2 + se_gs^2) of
argmax and sampled; the gain over GS (100 (1 - R_policy / R_gs), %); each one's worst staleness
(max over episodes). The flags: beats GS where z >= 3; within the specialist where
|R_policy - R_spec| <= 0.10 |R_spec|; a target passes where argmax and sampled both beat GS and,
on a map, both are within its specialist (no specialist: the map is not judged, `passes`
empty). OUT/summary.md: a table per policy, the maps and then the plans summarized (how many
pass, the least z, the mean gain over GS). generalist.json also holds the card, the CPU, the
date, the commit and each policy's record.

Refused, exit status 2, with one line naming the input: a policy or specialist that is missing
or not a policy; a --set key that is not an env key, or a value the config refuses; a
specialist trained for another map or team; a plan seed that is the training seed of a policy
trained on floor plans (its pool) or, with keep_best, its validation seed (the pool its kept
mark was chosen on); a plan that is also in a policy's training pool is counted in the summary.
The policy's training config is RUN/config.yaml beside policy.pt. Every file goes through
galopp.files; a failed write ends the command with one line naming the file, exit status 2.

galopp-maps: beside $GALOPP_BIN (`galopp generalist` sets it), else beside the galopp binary
that galopp.sweep.find_binary finds.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

import galopp
from galopp import files, sweep
from galopp.machine import card_name, cpu_name, source_commit

ROOT = Path(__file__).resolve().parents[2]
SHIPPED_MAPS = "open_room,two_room,four_room"
# The keys that make a map (the rest of an env config is the team, its sensors and T): a
# target replaces them, and a specialist must match a generalist on the others.
MAP_KEYS = ("map", "random_height", "random_width", "obstacle_density", "room_side_min", "room_side_max",
            "door_width", "corridor_width", "pool_size")
Z_PASS = 3.0                # beats GS: at least this many standard errors of the difference
SPECIALIST_TOLERANCE = 0.10  # within the specialist: |R - R_spec| <= this x |R_spec|

CSV_FIELDS = ["policy", "target", "kind", "height", "width", "free_cells", "rooms", "episodes",
              "gs_r_avg", "gs_r_se", "argmax_r_avg", "argmax_r_se", "sampled_r_avg", "sampled_r_se",
              "specialist_r_avg", "specialist_r_se",
              "argmax_z_vs_gs", "sampled_z_vs_gs", "argmax_gain_vs_gs_pct", "sampled_gain_vs_gs_pct",
              "argmax_beats_gs", "sampled_beats_gs", "argmax_within_specialist", "sampled_within_specialist",
              "passes", "gs_worst_staleness", "argmax_worst_staleness", "sampled_worst_staleness",
              "specialist_worst_staleness", "specialist", "plan_r_avg", "plan_r_se", "plan_worst_staleness",
              "plan_gain_vs_gs_pct"]


class Refused(Exception):
    """An input the command refuses: main prints "generalist: MESSAGE" and exits 2."""


def progress(text: str) -> None:
    print(f"generalist: {text}", file=sys.stderr, flush=True)


# ---- inputs ---------------------------------------------------------------------------------

def parse_sets(sets: list[str]) -> dict[str, str]:
    """--set key=value pairs; the key an env key other than the target's map and its pool."""
    known = set(galopp.EnvConfig.keys())
    out = {}
    for kv in sets:
        key, eq, value = kv.partition("=")
        if not eq or not key:
            raise Refused(f"--set '{kv}': expected key=value")
        if key not in known:
            raise Refused(f"--set '{kv}': '{key}' is not an env key (known: {', '.join(sorted(known))})")
        if key in ("map", "pool_size"):
            raise Refused(f"--set '{kv}': the targets set {key} (--maps, --plans)")
        out[key] = value
    try:
        galopp.EnvConfig.from_dict(out)
    except (ValueError, TypeError) as e:
        raise Refused(f"--set: {e}") from None
    return out


def recorded_env(path: Path) -> tuple[dict[str, str], dict[str, int] | None]:
    """(env config, network size) a policy file records (galopp.load_policy: its env_config and
    shape); else the env section of RUN/config.yaml beside it and no size. Refused when neither
    has one."""
    import galopp
    env, size = {}, None
    try:
        policy = galopp.load_policy(str(path))
        env = key_values(policy.env_config)
        size = {"num_agents": policy.num_agents, "window": policy.window, "height": policy.height,
                "width": policy.width}
    except ValueError as e:
        raise Refused(str(e)) from None
    if not env:
        env = dict(train_config_of(path).get("env") or {})
    if not env:
        raise Refused(f"policy {path} records no env config and has no config.yaml beside it")
    return env, size


def key_values(text: str) -> dict[str, str]:
    """EnvConfig::to_yaml's "key: value" lines, the values as written (the text the config
    tables parse back)."""
    out = {}
    for line in text.splitlines():
        key, colon, value = line.partition(":")
        if colon and key.strip():
            out[key.strip()] = value.strip()
    return out


def train_config_of(path: Path) -> dict:
    """RUN/config.yaml beside a policy.pt, every value a string ({} when absent or unreadable)."""
    cfg = path.parent / "config.yaml"
    try:
        loaded = yaml.load(cfg.read_text(), Loader=yaml.BaseLoader)
    except (OSError, yaml.YAMLError):
        return {}
    return loaded if isinstance(loaded, dict) else {}


def load(path_text: str, device: str, what: str):
    """(path, galopp.Policy, recorded env, network size) or Refused naming the file."""
    path = Path(path_text)
    if not path.is_file():
        raise Refused(f"{what} {path}: no such file")
    try:
        policy = galopp.load_policy(str(path), device)
    except (ValueError, RuntimeError) as e:
        raise Refused(f"{what} {path}: {str(e).splitlines()[0]}") from None
    env, size = recorded_env(path)
    return path, policy, env, size


def training_seeds(path: Path) -> tuple[int | None, int | None, bool]:
    """(train seed, validation seed, keep_best) of the policy's run (RUN/config.yaml), None
    where it records none."""
    train = train_config_of(path).get("train") or {}
    def as_int(v):
        try:
            return int(v)
        except (TypeError, ValueError):
            return None
    keep = str(train.get("keep_best", "false")).lower() == "true"
    return as_int(train.get("seed")), as_int(train.get("validation_seed", 1)), keep


# ---- plans ----------------------------------------------------------------------------------

def maps_tool() -> str:
    """galopp-maps beside $GALOPP_BIN, else beside the galopp binary find_binary finds."""
    try:
        binary = Path(sweep.find_binary())
    except SystemExit as e:
        raise Refused(f"no galopp-maps: {e}") from None
    tool = binary.with_name("galopp-maps")
    if not (tool.is_file() and os.access(tool, os.X_OK)):
        raise Refused(f"no galopp-maps beside {binary} (built with the CLI: scripts/build.sh)")
    return str(tool)


def write_pool(env: dict[str, str], seed: int, count: int, out: Path) -> list[dict]:
    """Floor plans 0..count-1 of seed's pool under env's keys (map: rooms), written by
    galopp-maps into out; the rows of its summary.csv, each file checked to be there."""
    cmd = [maps_tool(), "--seed", str(seed), "--count", str(count), "--out", str(out)]
    for key, value in {**env, "map": "rooms", "pool_size": "0"}.items():
        cmd += ["--set", f"{key}={value}"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise Refused(f"galopp-maps (plans of seed {seed}) exited {run.returncode}: "
                      f"{(run.stderr.strip().splitlines() or ['no message'])[-1]}")
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if len(rows) != count:
        raise Refused(f"{out / 'summary.csv'}: {len(rows)} plans, expected {count}")
    for r in rows:
        if not (out / r["file"]).is_file():
            raise Refused(f"galopp-maps wrote no {out / r['file']}")
    return rows


def plans_in_pool(plans: Path, rows: list[dict], env: dict[str, str], seed: int) -> int:
    """How many of the plans are also maps of seed's whole pool under env's keys (a training
    pool): the pool is written to a temporary folder and compared file by file."""
    pool_size = int(env.get("pool_size", "0")) or 1024
    texts = {(plans / r["file"]).read_text() for r in rows}
    with tempfile.TemporaryDirectory(prefix="galopp_pool_") as tmp:
        pool = write_pool(env, seed, pool_size, Path(tmp))
        return len(texts & {(Path(tmp) / r["file"]).read_text() for r in pool})


# ---- evaluation -----------------------------------------------------------------------------

def target_config(env: dict[str, str], map_value: str, sets: dict[str, str]):
    """The policy's recorded env config with the target's map (its own pool of one) and --set."""
    values = {**env, "map": map_value, "pool_size": "0", **sets}
    try:
        return galopp.EnvConfig.from_dict(values)
    except (ValueError, TypeError) as e:
        raise Refused(f"the env config of target {map_value}: {e}") from None


def summary_of(m: dict) -> dict:
    """R_avg, its standard error and the worst staleness of evaluate's metrics."""
    mean, std = m["episode_return"]
    return {"r_avg": mean, "r_se": std / math.sqrt(m["episodes"]), "worst_staleness": m["worst_staleness_max"],
            "episodes": m["episodes"]}


def z_vs(p: dict, gs: dict) -> float:
    """(R_p - R_gs) / sqrt(se_p^2 + se_gs^2); +-inf (or 0) where both have no spread."""
    se = math.hypot(p["r_se"], gs["r_se"])
    diff = p["r_avg"] - gs["r_avg"]
    return diff / se if se > 0 else (math.inf if diff > 0 else -math.inf if diff < 0 else 0.0)


def gain_pct(r_avg: float, gs_r_avg: float) -> float | None:
    """100 (1 - R / R_gs): the share of GS's (negative) return a policy saves."""
    return 100 * (1 - r_avg / gs_r_avg) if gs_r_avg else None


def specialist_of_runs(spec: str, maps: list[str], episodes: int) -> tuple[str, str, dict]:
    """--specialist-runs MAP=CSV: (map, label, summary) of the specialists in a run table
    (galopp.sweep's runs.csv or results.csv) whose map is MAP and status ok: R_avg the mean of
    their argmax R_avg, its standard error that of the mean over their episodes (sqrt(sum of
    std^2 / episodes) / runs), the worst staleness the largest."""
    name, eq, path = spec.partition("=")
    if not eq or not name or not path:
        raise Refused(f"--specialist-runs '{spec}': expected MAP=CSV")
    if name not in maps:
        raise Refused(f"--specialist-runs '{spec}': {name} is not one of --maps ({','.join(maps)})")
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("map") == name and r.get("status", "ok") == "ok"]
    except OSError as e:
        raise Refused(f"--specialist-runs {path}: {e.strerror}") from None
    if not rows:
        raise Refused(f"--specialist-runs {path}: no run of map {name} with status ok")
    try:
        means = [float(r["argmax_r_avg"]) for r in rows]
        stds = [float(r["argmax_r_std"]) for r in rows]
        worsts = [float(r["argmax_worst_staleness"]) for r in rows if r.get("argmax_worst_staleness")]
    except (KeyError, ValueError) as e:
        raise Refused(f"--specialist-runs {path}: no argmax R_avg and std in its rows of map {name} ({e})") from None
    worst = max(worsts) if worsts else None
    se = math.sqrt(sum(x * x for x in stds) / episodes) / len(rows)
    return name, f"{path} ({len(rows)} runs of {name})", {"r_avg": sum(means) / len(means), "r_se": se,
                                                          "worst_staleness": worst, "episodes": episodes}


def within(p: dict, spec: dict) -> bool:
    return abs(p["r_avg"] - spec["r_avg"]) <= SPECIALIST_TOLERANCE * abs(spec["r_avg"])


class Evaluator:
    """galopp.evaluate on one device and seed, GS and specialists cached by env config (every
    policy of a target with one team meets the same GS episodes)."""

    def __init__(self, device: str, seed: int, threads: int):
        self.device, self.seed, self.threads = device, seed, threads
        self.cache: dict[tuple, dict] = {}

    def __call__(self, cfg, policy, episodes: int, sampled: bool = False, key: str | None = None) -> dict:
        cache_key = (key, tuple(cfg.to_dict().items()), episodes) if key else None
        if cache_key in self.cache:
            return self.cache[cache_key]
        try:
            m = galopp.evaluate(cfg, policy, episodes=episodes, seed=self.seed, device=self.device,
                                num_threads=self.threads, sampled=sampled, allow_config_mismatch=True)
        except ValueError as e:
            raise Refused(f"evaluate on {cfg.to_dict()['map']}: {e}") from None
        out = summary_of(m)
        if cache_key:
            self.cache[cache_key] = out
        return out


def evaluate_target(ev: Evaluator, kind: str, policy, cfg, episodes: int, specialist=None,
                    planner: bool = False) -> dict:
    """The row of one (policy, target of kind map or plan): GS, argmax, sampled (and the
    specialist: (path, policy), and the planner) on the same episodes, the z values, the gains
    and the flags."""
    res = {"gs": ev(cfg, "gs", episodes, key="gs"),
           "argmax": ev(cfg, policy, episodes),
           "sampled": ev(cfg, policy, episodes, sampled=True)}
    if specialist is not None:
        res["specialist"] = (specialist[1] if isinstance(specialist[1], dict)  # --specialist-runs: evaluated already
                             else ev(cfg, specialist[1], episodes, key=f"specialist {specialist[0]}"))
    if planner:
        res["plan"] = ev(cfg, "plan", episodes, key="plan")
    row: dict = {"episodes": episodes}
    for p, r in res.items():
        row[f"{p}_r_avg"], row[f"{p}_r_se"] = r["r_avg"], r["r_se"]
        row[f"{p}_worst_staleness"] = r["worst_staleness"]
    if planner:
        row["plan_gain_vs_gs_pct"] = gain_pct(res["plan"]["r_avg"], res["gs"]["r_avg"])
    for p in ("argmax", "sampled"):
        row[f"{p}_z_vs_gs"] = z_vs(res[p], res["gs"])
        row[f"{p}_gain_vs_gs_pct"] = gain_pct(res[p]["r_avg"], res["gs"]["r_avg"])
        row[f"{p}_beats_gs"] = row[f"{p}_z_vs_gs"] >= Z_PASS
        row[f"{p}_within_specialist"] = within(res[p], res["specialist"]) if "specialist" in res else None
    beats = row["argmax_beats_gs"] and row["sampled_beats_gs"]
    if specialist is not None:
        row["specialist"] = str(specialist[0])
        row["passes"] = beats and row["argmax_within_specialist"] and row["sampled_within_specialist"]
    else:
        row["passes"] = beats if kind == "plan" else None
    return row


# ---- tables ---------------------------------------------------------------------------------

def num(v, spec: str = ",.0f") -> str:
    if v is None or v == "":
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return format(v, spec)


def flag(v) -> str:
    return "-" if v is None else ("yes" if v else "no")


def summary_text(header: dict, rows: list[dict]) -> str:
    lines = ["# Generalist: zero-shot evaluation", "",
             f"Card: {header['card']}; CPU: {header['cpu']}; date {header['date']}; commit {header['commit']}. "
             f"Env seed {header['seed']} for every policy; {header['episodes']} episodes per map, "
             f"{header['plan_episodes']} per plan; "
             + (f"{header['plans']} plans of seed {header['plan_seed']} ({header['plans_dir']})" if header["plans"]
                else "no plans") + f". Beats GS: z >= {Z_PASS:g}; within the specialist: "
             f"|R - R_spec| <= {SPECIALIST_TOLERANCE:.0%} |R_spec|.", ""]
    for pol in header["policies"]:
        mine = [r for r in rows if r["policy"] == pol["path"]]
        maps = [r for r in mine if r["kind"] == "map"]
        plans = [r for r in mine if r["kind"] == "plan"]
        lines += [f"## {pol['path']}", "",
                  f"Team: N = {pol['env'].get('num_agents')}, K = {pol['env'].get('num_anchors')}, "
                  f"l = {pol['env'].get('sensing_range')}, rho = {pol['env'].get('comm_range')}, "
                  f"T = {pol['env'].get('episode_length')}; trained on map {pol['env'].get('map')}"
                  + (f", train seed {pol['train_seed']}" if pol["train_seed"] is not None else "")
                  + (f"; plans also in its training pool: {pol['plans_in_training_pool']}"
                     if pol["plans_in_training_pool"] is not None else "") + ".", ""]
        if maps:
            with_plan = any(r.get("plan_r_avg") is not None for r in maps)
            lines += ["| map | GS R_avg (se) | argmax R_avg (se) | z | sampled R_avg (se) | z | "
                      "specialist R_avg (se) | argmax R / R_spec | sampled R / R_spec | passes |"
                      + (" planner R_avg (se) | planner vs GS % |" if with_plan else ""),
                      "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if with_plan else "")]
            for r in maps:
                def ratio(p):
                    s = r.get("specialist_r_avg")
                    return f"{r[f'{p}_r_avg'] / s:.3f} ({flag(r[f'{p}_within_specialist'])})" if s else "-"
                spec = (f"{num(r['specialist_r_avg'])} ({num(r['specialist_r_se'])})"
                        if r.get("specialist_r_avg") is not None else "-")
                lines.append(f"| {r['target']} | {num(r['gs_r_avg'])} ({num(r['gs_r_se'])}) | "
                             f"{num(r['argmax_r_avg'])} ({num(r['argmax_r_se'])}) | {num(r['argmax_z_vs_gs'], '.1f')} | "
                             f"{num(r['sampled_r_avg'])} ({num(r['sampled_r_se'])}) | {num(r['sampled_z_vs_gs'], '.1f')} | "
                             f"{spec} | {ratio('argmax')} | {ratio('sampled')} | "
                             f"{'not judged (no specialist)' if r['passes'] is None else flag(r['passes'])} |"
                             + (f" {num(r['plan_r_avg'])} ({num(r['plan_r_se'])}) | {num(r['plan_gain_vs_gs_pct'], '+.1f')} |"
                                if with_plan else ""))
            lines.append("")
        if plans:
            n = len(plans)
            def count(key):
                return sum(1 for r in plans if r[key])
            def least(key):
                return min(r[key] for r in plans)
            def mean(key):
                vals = [r[key] for r in plans if r[key] is not None]
                return sum(vals) / len(vals) if vals else None
            lines += ["| plans | argmax beats GS | sampled beats GS | both (pass) | least z argmax | "
                      "least z sampled | mean gain argmax % | mean gain sampled % | worst staleness argmax / GS |",
                      "|---|---|---|---|---|---|---|---|---|",
                      f"| {n} | {count('argmax_beats_gs')}/{n} | {count('sampled_beats_gs')}/{n} | "
                      f"{count('passes')}/{n} | {num(least('argmax_z_vs_gs'), '.1f')} | "
                      f"{num(least('sampled_z_vs_gs'), '.1f')} | {num(mean('argmax_gain_vs_gs_pct'), '+.1f')} | "
                      f"{num(mean('sampled_gain_vs_gs_pct'), '+.1f')} | "
                      f"{num(max(r['argmax_worst_staleness'] for r in plans), '.0f')} / "
                      f"{num(max(r['gs_worst_staleness'] for r in plans), '.0f')} |", ""]
            planned = [r for r in plans if r.get("plan_r_avg") is not None]
            if planned:
                def avg(key):
                    return sum(r[key] for r in planned) / len(planned)
                lines += [f"The planner on the first {len(planned)} plans: mean gain over GS "
                          f"{avg('plan_gain_vs_gs_pct'):+.1f}% (argmax {avg('argmax_gain_vs_gs_pct'):+.1f}%, sampled "
                          f"{avg('sampled_gain_vs_gs_pct'):+.1f}% on the same plans); worst staleness "
                          f"{max(r['plan_worst_staleness'] for r in planned):.0f}.", ""]
            failing = sorted((r for r in plans if not r["passes"]),
                             key=lambda r: min(r["argmax_z_vs_gs"], r["sampled_z_vs_gs"]))
            if failing:
                lines += ["Plans that do not pass (least z first): " + ", ".join(
                    f"{r['target']} (z {num(r['argmax_z_vs_gs'], '.1f')} / {num(r['sampled_z_vs_gs'], '.1f')})"
                    for r in failing[:10]) + (f", and {len(failing) - 10} more" if len(failing) > 10 else "") + ".", ""]
    return "\n".join(lines)


# ---- reading results back -------------------------------------------------------------------

def read_results(folder: Path) -> tuple[dict, list[dict]]:
    """(header, rows) of every generalist.json in folder and its subfolders (e.g. one run on the
    maps with the planner beside one on the plans): the rows keyed by (policy, target), a later
    file filling the fields an earlier one left empty; the header the first file's, with the
    plans and planner_plans the largest any file has. Raises FileNotFoundError when there is
    none, ValueError when a file is not a generalist.json."""
    paths = sorted(Path(folder).glob("generalist.json")) + sorted(Path(folder).glob("*/generalist.json"))
    if not paths:
        raise FileNotFoundError(f"no generalist.json in {folder} or its subfolders")
    header, rows = None, {}
    for path in paths:
        try:
            doc = json.loads(path.read_text())
            file_rows = doc.pop("rows")
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not a generalist.json ({e})") from None
        if header is None:
            header = doc
        else:
            for key in ("plans", "planner_plans"):
                header[key] = max(header.get(key) or 0, doc.get(key) or 0)
            header["planner"] = header.get("planner") or doc.get("planner")
        for r in file_rows:
            mine = rows.setdefault((r["policy"], r["target"]), dict(r))
            for k, v in r.items():
                if mine.get(k) is None and v is not None:
                    mine[k] = v
    return header, list(rows.values())


def report_section(folder: Path, rel) -> tuple[str, list[str]]:
    """(verdict, lines) of docs/REPORT.md's section on a generalist's evaluation (read_results
    of folder, its figure.png and its render/ beside them; rel turns a path into the link from
    the report). The verdict is issue 55's target: "met" where on every target argmax and
    sampled beat GS by Z_PASS standard errors and on every shipped map with a specialist both
    are within SPECIALIST_TOLERANCE of it, for every seed; "partly met" where some seed and
    target pass; else "not met"."""
    header, rows = read_results(folder)
    policies = header["policies"]
    seed_of = {p["path"]: (p.get("train_seed") if p.get("train_seed") is not None else i + 1)
               for i, p in enumerate(policies)}
    maps = [m for m in header["maps"] if any(r["target"] == m for r in rows)]
    plans = sorted({r["target"] for r in rows if r["kind"] == "plan"})
    judged = [r for r in rows if r["passes"] is not None]
    passing = [r for r in judged if r["passes"]]
    verdict = "met" if judged and len(passing) == len(judged) else "partly met" if passing else "not met"
    env = policies[0]["env"]

    def pct(v) -> str:
        return "-" if v is None else f"{v:+.1f}%"

    lines = [f"- Setting: one policy with open_room's team (N = {env.get('num_agents')}, K = {env.get('num_anchors')}, "
             f"l = {env.get('sensing_range')}, rho = {env.get('comm_range')}, T = {env.get('episode_length')}) trained "
             f"on a pool of {env.get('random_height')} x {env.get('random_width')} floor plans (`map: rooms`, "
             "configs/generalist_rooms.yaml, docs/GENERALIST.md) and evaluated zero-shot on the shipped maps and on "
             f"{len(plans)} plans of seed {header['plan_seed']}, which it never trained on; beside GS, the map's "
             "specialist (open_room's config trained on that map alone) and the reference planner (`plan`, "
             "docs/PLANNER.md: it sees the whole state and simulates 16 x 8 env-steps per env-step).",
             f"- Seeds: {', '.join(str(seed_of[p['path']]) for p in policies)}; env seed {header['seed']}: "
             f"{header['episodes']} episodes per map, {header['plan_episodes']} per plan; the planner on every map "
             f"and the first {header.get('planner_plans') or 0} plans; {header['card']}, commit {header['commit']}, "
             f"{header['date']}; results: `{rel(folder)}/`.",
             f"- The target (issue 55): argmax and sampled beat GS by at least {Z_PASS:g} standard errors on every "
             f"target and are within {SPECIALIST_TOLERANCE:.0%} of each map's specialist.", "",
             "The command (docs/GENERALIST.md trains the policies):", "", "```",
             "python3 -m galopp.generalist --policy GEN_SEED1 --policy ... --specialist open_room=SPEC ... "
             f"--planner --planner-plans {header.get('planner_plans') or 0} --out {rel(folder)}", "```", "",
             "Gain over GS (100 (1 - R / R_GS)), z against GS in standard errors of the difference:", "",
             "| map | GS R_avg | planner | specialist | "
             + " | ".join(f"seed {seed_of[p['path']]} argmax (z) | sampled (z)" for p in policies) + " | passes |",
             "|---|---|---|---|" + "---|---|" * len(policies) + "---|"]
    for m in maps:
        mine = {r["policy"]: r for r in rows if r["target"] == m}
        first = next(iter(mine.values()))
        spec = (gain_pct(first["specialist_r_avg"], first["gs_r_avg"])
                if first.get("specialist_r_avg") is not None else None)
        cells = []
        for p in policies:
            r = mine.get(p["path"])
            cells += ["-", "-"] if r is None else [
                f"{pct(r['argmax_gain_vs_gs_pct'])} ({r['argmax_z_vs_gs']:.1f})",
                f"{pct(r['sampled_gain_vs_gs_pct'])} ({r['sampled_z_vs_gs']:.1f})"]
        verdicts = [r["passes"] for r in mine.values()]
        ok = ("not judged" if any(v is None for v in verdicts)
              else f"{sum(1 for v in verdicts if v)}/{len(verdicts)} seeds")
        lines.append(f"| {m} | {first['gs_r_avg']:,.0f} | {pct(first.get('plan_gain_vs_gs_pct'))} | {pct(spec)} | "
                     + " | ".join(cells) + f" | {ok} |")
    if plans:
        lines += ["", f"On the {len(plans)} held-out plans (per seed: plans where the policy beats GS by "
                  f"{Z_PASS:g} standard errors, the least z, the mean gain over GS):", "",
                  "| seed | argmax beats GS | sampled beats GS | both | least z argmax / sampled | "
                  "mean gain argmax / sampled |", "|---|---|---|---|---|---|"]
        for p in policies:
            mine = [r for r in rows if r["policy"] == p["path"] and r["kind"] == "plan"]
            n = len(mine)
            lines.append(f"| {seed_of[p['path']]} | {sum(r['argmax_beats_gs'] for r in mine)}/{n} | "
                         f"{sum(r['sampled_beats_gs'] for r in mine)}/{n} | {sum(bool(r['passes']) for r in mine)}/{n} | "
                         f"{min(r['argmax_z_vs_gs'] for r in mine):.1f} / {min(r['sampled_z_vs_gs'] for r in mine):.1f} | "
                         f"{pct(sum(r['argmax_gain_vs_gs_pct'] for r in mine) / n)} / "
                         f"{pct(sum(r['sampled_gain_vs_gs_pct'] for r in mine) / n)} |")
        planned = sorted({r["target"] for r in rows if r["kind"] == "plan" and r.get("plan_r_avg") is not None})
        if planned:
            plan_gain = [next(r["plan_gain_vs_gs_pct"] for r in rows if r["target"] == t
                              and r.get("plan_gain_vs_gs_pct") is not None) for t in planned]
            gen_gain = [r["argmax_gain_vs_gs_pct"] for r in rows if r["target"] in planned]
            lines += ["", f"The planner on {len(planned)} of the plans: mean gain over GS {pct(sum(plan_gain) / len(plan_gain))}; "
                      f"the generalist's argmax on the same plans {pct(sum(gen_gain) / len(gen_gain))} "
                      f"(mean over seeds)."]
    lines += ["", f"![generalist]({rel(folder / 'figure.png')})", ""]
    render = folder / "render"
    if (render / "trajectory.png").exists():
        lines += [f"The generalist on a plan it never saw: ![trajectories]({rel(render / 'trajectory.png')})"
                  + (f" (render: [episode.gif]({rel(render / 'episode.gif')}))" if (render / "episode.gif").exists()
                     else "") + ".", ""]
    fails = [f"seed {seed_of[r['policy']]} on {r['target']}" for r in judged if not r["passes"]]
    lines += [f"**Target {verdict}:** {len(passing)} of {len(judged)} (seed, target) pairs pass"
              + (f"; not: {', '.join(fails[:12])}" + (f" and {len(fails) - 12} more" if len(fails) > 12 else "")
                 if fails else "") + ".", ""]
    return verdict, lines


# ---- main -----------------------------------------------------------------------------------

def run(a) -> int:
    for name, v, least in (("--plans", a.plans, 0), ("--episodes", a.episodes, 1),
                           ("--plan-episodes", a.plan_episodes, 1), ("--plan-seed", a.plan_seed, 0),
                           ("--seed", a.seed, 0), ("--threads", a.threads, 0),
                           ("--planner-plans", a.planner_plans, 0)):
        if v < least:
            raise Refused(f"{name} {v}: expected >= {least}")
    maps = [m for m in a.maps.split(",") if m]
    if not maps and a.plans == 0:
        raise Refused("no targets: --maps is empty and --plans 0")
    # Missing files first: no extension to load for that.
    for what, path in [("policy", p) for p in a.policy] + [
            (f"specialist {spec.partition('=')[0]}", spec.partition("=")[2]) for spec in a.specialist]:
        if path and not Path(path).is_file():
            raise Refused(f"{what} {path}: no such file")
    import torch
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    sets = parse_sets(a.set)
    policies = [load(p, a.device, "policy") for p in a.policy]
    specialists = {}
    for spec in a.specialist:
        name, eq, path = spec.partition("=")
        if not eq or not name or not path:
            raise Refused(f"--specialist '{spec}': expected MAP=POLICY")
        if name not in maps:
            raise Refused(f"--specialist '{spec}': {name} is not one of --maps ({','.join(maps)})")
        specialists[name] = load(path, a.device, f"specialist {name}")
    for spec in a.specialist_runs:
        name, label, summary = specialist_of_runs(spec, maps, a.episodes)
        if name in specialists:
            raise Refused(f"--specialist-runs '{spec}': map {name} has a --specialist already")
        specialists[name] = (label, summary, None, None)

    # A specialist is the generalist's team trained on one map (a run table records no team:
    # --specialist-runs vouches for it).
    for name, (path, _, env, _) in specialists.items():
        if env is None:
            continue
        if Path(env.get("map", "")).stem != Path(name).stem:
            raise Refused(f"specialist {name} {path} was trained on map {env.get('map')}, not {name}")
        for gpath, _, genv, _ in policies:
            differ = [f"{k}: {env[k]} (specialist) vs {genv[k]} ({gpath})" for k in env
                      if k not in MAP_KEYS and k in genv and env[k] != genv[k]]
            if differ:
                raise Refused(f"specialist {name} {path} has another team than policy {gpath}: {'; '.join(differ)}")

    # Every map's env config and size before anything is evaluated: a map that does not load is
    # refused before the plans are made.
    map_sizes = {(str(path), m): map_size(m, target_config(env, m, sets))
                 for path, _, env, _ in policies for m in maps}

    # The plans must be unseen: not the pool a policy trained on, nor the one its mark was kept on.
    for path, _, env, _ in policies if a.plans > 0 else []:
        seed, validation, keep_best = training_seeds(path)
        if env.get("map") != "rooms":
            continue
        if seed is None:
            progress(f"warning: {path} has no config.yaml beside it naming its train seed: the plans may be "
                     "its training pool's")
        if a.plan_seed == seed:
            raise Refused(f"--plan-seed {a.plan_seed} is the training seed of {path}: its plans are the "
                          "training pool's (choose another)")
        if keep_best and a.plan_seed == validation:
            raise Refused(f"--plan-seed {a.plan_seed} is the validation seed of {path} (keep_best chose its "
                          "policy on that pool; choose another)")

    out = Path(a.out)
    files.make_directories(out)
    plan_rows, plans_dir = [], out / "plans"
    if a.plans > 0:
        plan_env = {k: v for k, v in policies[0][2].items() if k not in ("map", "pool_size")}
        plan_env.update(sets)
        files.make_directories(plans_dir)
        progress(f"{a.plans} plans of seed {a.plan_seed} into {plans_dir}")
        plan_rows = write_pool(plan_env, a.plan_seed, a.plans, plans_dir)

    records = []
    for path, _, env, size in policies:
        seed, validation, keep_best = training_seeds(path)
        overlap = None
        if plan_rows and env.get("map") == "rooms" and seed is not None:
            overlap = plans_in_pool(plans_dir, plan_rows, env, seed)
            if overlap:
                progress(f"warning: {overlap} of the {len(plan_rows)} plans are also in the training pool of {path}")
        records.append({"path": str(path), "env": env, "network": size, "train_seed": seed,
                        "validation_seed": validation if keep_best else None, "plans_in_training_pool": overlap})

    targets = [{"target": m, "kind": "map", "map": m} for m in maps]
    targets += [{"target": Path(r["file"]).stem, "kind": "plan", "map": str((plans_dir / r["file"]).resolve()),
                 "free_cells": int(r["free_cells"]), "rooms": int(r["rooms"]) if r["rooms"] else None,
                 "size": (int(r["height"]), int(r["width"]))} for r in plan_rows]
    ev = Evaluator(a.device, a.seed, a.threads)
    rows = []
    total = len(policies) * len(targets)
    for i, (path, policy, env, size) in enumerate(policies):
        for j, t in enumerate(targets):
            cfg = target_config(env, t["map"], sets)
            episodes = a.episodes if t["kind"] == "map" else a.plan_episodes
            spec = specialists.get(t["target"]) if t["kind"] == "map" else None
            row = dict.fromkeys(CSV_FIELDS)  # every field in every row: None where it does not apply
            row.update(policy=str(path), target=t["target"], kind=t["kind"], free_cells=t.get("free_cells"),
                       rooms=t.get("rooms"))
            row["height"], row["width"] = t.get("size") or map_sizes[(str(path), t["map"])]
            planner = a.planner and (t["kind"] == "map" or j - len(maps) < a.planner_plans)
            row.update(evaluate_target(ev, t["kind"], policy, cfg, episodes, spec[:2] if spec else None, planner))
            if size and (row["height"], row["width"]) != (size["height"], size["width"]):
                progress(f"warning: {t['target']} is {row['height']} x {row['width']}, the network of {path} was "
                         f"built for {size['height']} x {size['width']} (its critic; the actors read local maps)")
            rows.append(row)
            progress(f"[{i * len(targets) + j + 1}/{total}] {path} on {t['target']}: GS {num(row['gs_r_avg'])}, "
                     f"argmax {num(row['argmax_r_avg'])} (z {num(row['argmax_z_vs_gs'], '.1f')}), sampled "
                     f"{num(row['sampled_r_avg'])} (z {num(row['sampled_z_vs_gs'], '.1f')})"
                     + (f", specialist {num(row['specialist_r_avg'])}" if row.get("specialist_r_avg") is not None
                        else "") + (f", planner {num(row['plan_r_avg'])}" if row.get("plan_r_avg") is not None else ""))

    header = {"card": card_name(a.device), "cpu": cpu_name(), "device": a.device,
              "date": datetime.date.today().isoformat(), "commit": source_commit(), "torch": torch.__version__,
              "seed": a.seed, "episodes": a.episodes, "planner": a.planner,
              "planner_plans": min(a.planner_plans, len(plan_rows)) if a.planner else 0, "plan_episodes": a.plan_episodes, "plan_seed": a.plan_seed,
              "plans": len(plan_rows), "plans_dir": str(plans_dir) if plan_rows else None, "maps": maps,
              "sets": sets, "z_pass": Z_PASS, "specialist_tolerance": SPECIALIST_TOLERANCE, "policies": records,
              "specialists": {n: {"path": str(s[0]), "env": s[2]} if s[2] is not None
                              else {"runs": s[0], **s[1]} for n, s in specialists.items()}}
    files.atomic_write_text(out / "generalist.csv", sweep.csv_text(CSV_FIELDS, rows))
    files.atomic_write_text(out / "generalist.json", json.dumps({**header, "rows": rows}, indent=1) + "\n")
    text = summary_text(header, rows)
    files.atomic_write_text(out / "summary.md", text)
    if not a.quiet:
        print(text)
    return 0


def map_size(map_value: str, cfg) -> tuple[int, int]:
    """(height, width) of a map, from a one-env VecEnv of cfg (Refused where it does not load)."""
    try:
        env = galopp.VecEnv(cfg, 1, "cpu", 0, 1)
    except (ValueError, RuntimeError) as e:
        raise Refused(f"map {map_value}: {str(e).splitlines()[0]}") from None
    return env.height, env.width


@files.exit_on_write_error("generalist")
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m galopp.generalist", description=__doc__.split("\n")[0],
                                 epilog="\n".join(__doc__.split("\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", action="append", required=True, help="a policy.pt (repeatable)")
    ap.add_argument("--specialist", action="append", default=[], metavar="MAP=POLICY",
                    help="the policy trained on MAP (one of --maps) with the same team (repeatable)")
    ap.add_argument("--specialist-runs", action="append", default=[], metavar="MAP=CSV",
                    help="MAP's specialists as evaluated already: the runs of map MAP in a run table (galopp.sweep's "
                         "runs.csv), their mean argmax R_avg (they must have the policies' team and been evaluated "
                         "on the same episodes: env seed --seed, --episodes)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--maps", default=SHIPPED_MAPS, help=f"comma-separated maps (default {SHIPPED_MAPS}; '' for none)")
    ap.add_argument("--plans", type=int, default=100, help="floor plans of --plan-seed (0: none)")
    ap.add_argument("--plan-seed", type=int, default=1000, help="env seed of the plans' pool")
    ap.add_argument("--episodes", type=int, default=100, help="episodes per map")
    ap.add_argument("--plan-episodes", type=int, default=20, help="episodes per plan")
    ap.add_argument("--seed", type=int, default=0, help="env seed of the episodes (the evaluation's: 0)")
    ap.add_argument("--device", default="cpu", help="cpu or cuda[:index]")
    ap.add_argument("--threads", type=int, default=0, help="CPU threads of the env and of torch (0: all cores)")
    ap.add_argument("--set", action="append", default=[], help="env key=value for every target (repeatable)")
    ap.add_argument("--planner", action="store_true",
                    help="also the reference planner (plan) on every map and the first --planner-plans plans")
    ap.add_argument("--planner-plans", type=int, default=10, help="plans the planner plays with --planner")
    ap.add_argument("--quiet", action="store_true", help="no summary on stdout")
    a = ap.parse_args(argv)
    try:
        return run(a)
    except Refused as e:
        print(f"generalist: {e}", file=sys.stderr, flush=True)
        return 2


if __name__ == "__main__":
    sys.exit(main())
