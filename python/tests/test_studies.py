"""The paper's studies (scripts/experiments.py, study_figures.py, report.py) and the episode
render (galopp.render), on the CPU with tiny budgets.

The tests that train need the galopp binary (GALOPP_BINARY, default build/galopp); the ones
that render need the Python module (PYTHONPATH=build/python:python). Each skips with its reason.
"""
import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("GALOPP_BINARY", ROOT / "build" / "galopp"))
SMOKE_RESULTS = ROOT / "docs" / "results" / "studies_cpu_smoke"
needs_binary = pytest.mark.skipif(not BINARY.exists(), reason=f"{BINARY} not built")


def load(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


experiments = load("experiments")


def galopp_module():
    try:
        import galopp  # noqa: F401
        from galopp import render
    except ImportError as e:
        pytest.skip(f"galopp Python module not importable (PYTHONPATH=build/python:python): {e}")
    return render


def run_script(script, *args, env=None):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / script), *args], capture_output=True, text=True,
                          timeout=900, env=env)


# ---- the studies as data --------------------------------------------------------------------

def test_the_studies_have_the_issues_grids():
    by = experiments.BY_NAME
    assert list(by) == ["comm_range", "sensing_range", "team", "obstacle_density", "map_sharing", "baselines",
                        "trajectories"]
    assert [c.params["comm_range"] for c in by["comm_range"].configurations] == [10, 15, 20, 25, 30]
    assert [c.params["sensing_range"] for c in by["sensing_range"].configurations] == [5, 6, 7]
    assert sorted((c.params["num_agents"], c.params["num_anchors"]) for c in by["team"].configurations) == [
        (n, k) for n in range(2, 6) for k in range(1, n + 1)]
    dens = by["obstacle_density"].configurations
    assert [c.params["obstacle_density_pct"] for c in dens] == [5, 10, 15, 20, 25, 30]
    assert all("map=random" in c.overrides for c in dens)
    assert [c.label for c in by["baselines"].configurations] == ["open_room", "two_room", "four_room"]
    # The configuration the studies share (open_room 2 + 2, l 7, rho 20, decentralized) is one key.
    keys = {experiments.config_key(c, []) for s, lab in [("comm_range", "rho20"), ("sensing_range", "l7"),
                                                         ("team", "N4K2"), ("map_sharing", "decentralized"),
                                                         ("baselines", "open_room")]
            for c in by[s].configurations if c.label == lab}
    assert len(keys) == 1
    assert experiments.config_key(by["map_sharing"].configurations[0], []) not in keys  # centralized
    # 33 configurations, 29 distinct trainings per seed.
    owners, followers, _ = experiments.plan([s for s in experiments.STUDIES if s.configurations], [1, 2, 3], [],
                                            Path("/nonexistent"))
    assert (len(owners), len(followers)) == (87, 12)


def test_the_estimate_says_whether_the_suite_fits():
    runs = [(c, s) for (_, s), (_, c) in experiments.plan(
        [st for st in experiments.STUDIES if st.configurations], [1, 2, 3], [], Path("/nonexistent"))[0].items()]
    text = experiments.estimate(runs, [], 8)
    assert "87 training runs" in text and "does NOT fit" in text
    one = experiments.estimate([r for r in runs if r[1] == 1], [], 8)
    assert "29 training runs" in one and "fits 30 minutes" in one


def test_a_wave_is_expected_to_take_longer_with_bigger_teams_and_less_on_an_h200():
    team = next(st for st in experiments.STUDIES if st.name == "team")
    by_label = {c.label: c for c in team.configurations}
    five = [experiments.work_of(by_label[f"N5K{k}"], []) for k in (1, 2, 3, 4, 5, 1, 2, 3, 4)]
    two = [experiments.work_of(by_label[f"N2K{k}"], []) for k in (1, 2, 1, 2, 1, 2, 1, 2, 1)]
    h100 = experiments.card_rate("NVIDIA H100 80GB HBM3")
    assert h100 == experiments.AGGREGATE_STEPS_PER_S == experiments.card_rate("some other card")
    assert experiments.card_rate("NVIDIA H200") > h100
    # 9 runs of 5 agents on an H100 (the last team cells of the 30M suite): counted as runs of 4
    # they would be expected in 9 x 30M / 664k = 407 s and started under a deadline of 425 s,
    # but such runs take ~455 s (the H100 wave of 11 with 5 of them: 517 s).
    wave = experiments.wave_seconds(five, 9, h100)
    assert wave > 425 and 9 * 30e6 / h100 < 425
    assert experiments.wave_seconds(two, 9, h100) < 9 * 30e6 / h100 < wave
    assert experiments.wave_seconds(five, 9, experiments.card_rate("NVIDIA H200")) < wave
    # Fewer runs than the width: the wave is the runs in flight, but never less than one alone.
    assert experiments.wave_seconds(five[:4], 9, h100) < wave
    assert experiments.wave_seconds(five[:1], 9, h100) >= experiments.SOLO_SECONDS_PER_30M + experiments.SOLO_EVAL_SECONDS
    # Fewer than 8 in flight do not fill the card: the thirty-ninth session's H100 waves of 5 and 4
    # runs of 5 agents took 286 s and 234 s, where the full card's rate would say 253 s and 202 s.
    assert 270 < experiments.wave_seconds(five[:5], 5, h100) < 300
    assert 225 < experiments.wave_seconds(five[:4], 4, h100) < 245
    assert experiments.fill(1) < experiments.fill(4) < experiments.fill(7) < experiments.fill(8) == experiments.fill(12) == 1
    # 8 runs of 4 agents (the measured width) keep the measured rate: 8 x 30M / 664k.
    four = [experiments.work_of(by_label["N4K2"], [])] * 8
    assert experiments.wave_seconds(four, 8, h100) == pytest.approx(8 * 30e6 / h100, rel=1e-3)


# ---- result files ---------------------------------------------------------------------------

@needs_binary
def test_a_smoke_suite_writes_every_cell_and_resumes(tmp_path):
    render = galopp_module()  # noqa: F841  (the trajectories study renders)
    out = tmp_path / "studies"
    args = ["--smoke", "--only", "map_sharing,baselines,trajectories", "--seeds", "1", "--parallel", "2",
            "--binary", str(BINARY), "--out", str(out), "--render-every", "10"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    r = run_script("experiments.py", *args, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 runs to train" in r.stdout  # 5 cells, open_room shared by map_sharing and baselines
    for name in ("map_sharing", "baselines"):
        table = out / name / "table.json"
        assert experiments.check_table(table) == []
        doc = json.loads(table.read_text())
        assert doc["missing"] == [] and doc["smoke"] is True
        with open(out / name / "table.csv") as f:
            rows = list(csv.DictReader(f))
        assert {(r["configuration"], r["seed"], r["policy"]) for r in rows} == {
            (c, "1", p) for c, _, p in experiments.grid_cells(experiments.BY_NAME[name], [1])}
        for row in rows:
            assert float(row["r_avg"]) < 0 and 0 <= float(row["disconnection_pct"]) <= 100
            assert 0 <= float(row["fresh_fraction"]) <= 1 and float(row["mean_staleness"]) >= 0
            assert (out / row["run"] / "evals.csv").exists()
    shared = {r["configuration"]: r for r in json.loads((out / "baselines" / "table.json").read_text())["rows"]}
    assert shared["open_room"]["donor"] == "map_sharing/decentralized"
    traj = json.loads((out / "trajectories" / "table.json").read_text())
    assert traj["missing"] == [] and {m["map"] for m in traj["maps"]} == {"open_room", "two_room", "four_room"}
    for r in traj["rows"]:
        shares = [r[k] for k in next(m for m in traj["maps"] if m["map"] == r["map"])["regions"]]
        assert sum(shares) == pytest.approx(1.0)
    assert (out / "trajectories" / "two_room" / "episode.gif").exists()
    calls = [json.loads(l) for l in (out / "calls.jsonl").read_text().splitlines()]
    assert calls[0]["runs"] == 4 and calls[0]["smoke"] is True
    # Resume: a second call trains nothing.
    r2 = run_script("experiments.py", *args, env=env)
    assert r2.returncode == 0, r2.stderr
    assert "0 runs to train" in r2.stdout
    # The figures read the result files.
    r3 = run_script("study_figures.py", "--out", str(out), "--only", "map_sharing,baselines,trajectories")
    assert r3.returncode == 0, r3.stderr
    for name in ("map_sharing", "baselines"):
        for f in ("figure.png", "figure.svg", "curves.png", "curves.svg"):
            assert (out / name / f).stat().st_size > 0


@needs_binary
def test_a_deadline_starts_no_run_that_would_end_after_it_and_the_call_still_writes_its_tables(tmp_path):
    # A deadline shorter than any run's expected time: nothing starts, the cells are the next
    # call's (rc 0, as with --max-runs), the tables name them, no calls.jsonl line (nothing ran).
    out = tmp_path / "studies"
    args = ["--smoke", "--only", "map_sharing", "--seeds", "1", "--parallel", "1", "--binary", str(BINARY),
            "--out", str(out), "--deadline", "1e-9"]
    r = run_script("experiments.py", *args, env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 runs not started before the deadline" in r.stdout, r.stdout
    doc = json.loads((out / "map_sharing" / "table.json").read_text())
    assert sorted(doc["missing"]) == ["map_sharing/centralized seed 1 (not run)",
                                      "map_sharing/decentralized seed 1 (not run)"]
    assert not (out / "calls.jsonl").exists()
    assert not (out / "map_sharing" / "runs").exists() or not any((out / "map_sharing" / "runs").iterdir())


@pytest.mark.skipif(not (SMOKE_RESULTS / "baselines" / "results.jsonl").exists(),
                    reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_runs_trained_outside_the_suite_fill_only_the_cells_of_their_exact_configuration(tmp_path):
    # The committed smoke runs stand for sweeps trained elsewhere: baselines/ holds two_room
    # and four_room, comm_range/ the open_room config (rho = 20 is the file's value). They
    # were trained before the configs gained keys (action_mask, ...), so as committed they
    # match nothing; `fresh` is a copy whose config.yaml says the current configs' values.
    stale = ",".join(str(SMOKE_RESULTS / s) for s in ("baselines", "comm_range"))
    fresh = tmp_path / "src"
    for s in ("baselines", "comm_range"):
        shutil.copytree(SMOKE_RESULTS / s, fresh / s)
    st = experiments.BY_NAME["baselines"]
    for cfg in fresh.glob("*/runs/*/config.yaml"):
        doc = yaml.safe_load(cfg.read_text())
        c = next(c for c in st.configurations if c.label == doc["env"]["map"])
        for k, v in json.loads(experiments.config_key(c, experiments.SMOKE_SETS)).items():
            if k not in doc["env"] and k not in doc["train"]:
                doc["train"][k] = v
        cfg.write_text(yaml.safe_dump(doc))
    # Weights stay behind, but for the policy.pt that the trajectories study renders.
    for name in ("policy.pt", "checkpoint.pt"):
        (fresh / "comm_range" / "runs" / "rho20__s1" / name).write_bytes(b"weights")
    sources = ",".join(str(fresh / s) for s in ("baselines", "comm_range"))
    out = tmp_path / "studies"
    base = ["--smoke", "--only", "baselines", "--seeds", "1,2", "--out", str(out), "--estimate"]
    r = run_script("experiments.py", *base, "--import-runs", stale)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 runs imported" in r.stdout and "6 runs to train here" in r.stdout
    r = run_script("experiments.py", *base, "--import-runs", sources)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "6 runs imported" in r.stdout and "0 runs to train here" in r.stdout
    rows = {(x["variant"], x["seed"]): x for x in experiments.sweep.load_rows(out / "baselines" / "results.jsonl")}
    assert set(rows) == {(m, s) for m in ("open_room", "two_room", "four_room") for s in (1, 2)}
    assert rows[("open_room", 1)]["donor"].endswith("comm_range/rho20")
    assert rows[("two_room", 2)]["donor"].startswith("import:")
    run = out / "baselines" / "runs" / "open_room__s1"
    assert (run / "config.yaml").exists() and (run / "evals.csv").exists()
    assert [p.name for p in run.glob("*.pt")] == ["policy.pt"]
    assert not list((out / "baselines" / "runs" / "two_room__s1").glob("*.pt"))
    assert rows[("open_room", 1)]["run_dir"] == str(run)
    # Importing again changes nothing; a different --set matches none of the runs.
    r = run_script("experiments.py", *base, "--import-runs", sources)
    assert "0 runs imported" in r.stdout and "0 runs to train here" in r.stdout
    r = run_script("experiments.py", *base[:-2], str(tmp_path / "other"), "--estimate", "--set", "lr=0.001",
                   "--import-runs", sources)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 runs imported" in r.stdout and "6 runs to train here" in r.stdout
    r = run_script("experiments.py", *base, "--import-runs", str(tmp_path / "nowhere"))
    assert r.returncode != 0 and "no results.jsonl" in r.stderr


def committed_tables():
    return sorted(SMOKE_RESULTS.glob("*/table.json"))


@pytest.mark.skipif(not committed_tables(), reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_the_committed_smoke_results_hold_every_cell_of_their_grids():
    names = {p.parent.name for p in committed_tables()}
    assert names == set(experiments.BY_NAME)
    for p in committed_tables():
        assert_complete_table(p)


def assert_complete_table(p: Path) -> dict:
    """A committed table.json misses nothing, and (but for trajectories, which has no grid) its
    JSON and CSV rows are every cell of its study's grid at its seeds. Returns the table."""
    doc = json.loads(p.read_text())
    assert doc["missing"] == [], p
    if doc["study"] != "trajectories":
        assert experiments.check_table(p) == [], p
        with open(p.parent / "table.csv") as f:
            assert len(list(csv.DictReader(f))) == len(doc["rows"]) == len(
                experiments.grid_cells(experiments.BY_NAME[doc["study"]], doc["seeds"])), p
    return doc


GPU_SUITE = ROOT / "docs" / "results" / "studies_30m"
TRAJECTORIES = ROOT / "docs" / "results" / "studies_solo15"


@pytest.mark.skipif(not (GPU_SUITE / "team" / "table.json").exists(), reason=f"no committed suite under {GPU_SUITE}")
def test_the_committed_gpu_suite_holds_every_cell_at_three_seeds_and_docs_report_is_its_output(tmp_path):
    # Studies 1-6 at the recipe's budget (docs/results/studies_30m), study 7 from studies_solo15:
    # every table holds its whole grid at seeds 1-3, and docs/REPORT.md is, byte for byte, what
    # the generator writes from these files (nothing in it was edited by hand or left stale).
    for st in experiments.STUDIES:
        p = (TRAJECTORIES if st.name == "trajectories" else GPU_SUITE) / st.name / "table.json"
        doc = assert_complete_table(p)
        assert st.name == "trajectories" or doc["seeds"] == [1, 2, 3], p
    # The generator writes paths relative to the report: build it beside a link to docs/results.
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "results").symlink_to(ROOT / "docs" / "results")
    report = load("report")
    results = tmp_path / "docs" / "results"
    text = report.build(results / "studies_30m", tmp_path / "docs" / "REPORT.md",
                        froms={"trajectories": results / "studies_solo15"})
    assert text + "\n" == (ROOT / "docs" / "REPORT.md").read_text()


def test_check_table_names_the_missing_cell(tmp_path):
    st = experiments.BY_NAME["sensing_range"]
    rows = [{"configuration": c, "seed": s, "policy": p, "r_avg": -1.0} for c, s, p in experiments.grid_cells(st, [1, 2])]
    doc = {"study": st.name, "seeds": [1, 2], "rows": rows}
    (tmp_path / "table.json").write_text(json.dumps(doc))
    assert experiments.check_table(tmp_path / "table.json") == []
    doc["rows"] = [r for r in rows if (r["configuration"], r["seed"], r["policy"]) != ("l6", 2, "rsec")]
    doc["rows"].append({"configuration": "l5", "seed": 9, "policy": "gs", "r_avg": -1.0})  # off the grid
    (tmp_path / "table.json").write_text(json.dumps(doc))
    assert experiments.check_table(tmp_path / "table.json") == ["sensing_range/l6 seed 2 rsec"]
    doc["rows"] = rows[:-1] + [dict(rows[-1], r_avg=float("nan"))]
    (tmp_path / "table.json").write_text(json.dumps(doc))
    last = rows[-1]
    assert experiments.check_table(tmp_path / "table.json") == [
        f"sensing_range/{last['configuration']} seed {last['seed']} {last['policy']}"]


def test_pooled_statistics_over_seeds_and_episodes():
    # Two seeds of 4 episodes: means -10 and -20, stds 2 and 4 -> pooled mean -15,
    # pooled std sqrt(mean(4 + 25, 16 + 25)) = sqrt(35); SE: between seeds 5, episodes sqrt(35 / 8).
    rows = [{"r": -10.0, "s": 2.0, "episodes": 4}, {"r": -20.0, "s": 4.0, "episodes": 4}]
    a = experiments.pooled(rows, "r", "s")
    assert a.mean == pytest.approx(-15) and a.std == pytest.approx(35 ** 0.5)
    assert a.se == pytest.approx(5.0) and (a.seeds, a.episodes) == (2, 8)
    same = experiments.pooled([{"r": -10.0, "s": 2.0, "episodes": 4}] * 2, "r", "s")
    assert same.se == pytest.approx(2.0 / 8 ** 0.5)  # equal seeds (a baseline): the episode SE


# ---- the report -----------------------------------------------------------------------------

@pytest.mark.skipif(not committed_tables(), reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_the_report_is_built_from_complete_results_and_fails_naming_a_missing_one(tmp_path):
    out = tmp_path / "studies"
    shutil.copytree(SMOKE_RESULTS, out)
    report = tmp_path / "REPORT.md"
    r = run_script("report.py", "--out", str(out), "--report", str(report))
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    for i, st in enumerate(experiments.STUDIES, 1):
        assert f"## {i}. {st.title}" in text
    assert text.count("**Finding:**") == 7 and "CPU SMOKE TEST" in text
    assert "R_avg (" in text  # the sentences carry the changes with their standard errors
    report.unlink()
    # A study without its table, a cell off another's grid, a figure gone: each is named.
    (out / "sensing_range" / "table.json").unlink()
    doc = json.loads((out / "team" / "table.json").read_text())
    doc["rows"] = [x for x in doc["rows"] if not (x["configuration"] == "N3K2" and x["policy"] == "gs")]
    (out / "team" / "table.json").write_text(json.dumps(doc))
    (out / "comm_range" / "figure.png").unlink()
    r = run_script("report.py", "--out", str(out), "--report", str(report))
    assert r.returncode == 1
    assert "sensing_range/table.json" in r.stderr
    assert "team/N3K2 seed 1 gs" in r.stderr
    assert "comm_range/figure.png" in r.stderr
    assert not report.exists()


@pytest.mark.skipif(not committed_tables(), reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_a_partial_report_holds_only_the_named_studies_and_still_fails_on_their_gaps(tmp_path):
    out = tmp_path / "studies"
    shutil.copytree(SMOKE_RESULTS / "baselines", out / "baselines")
    report = tmp_path / "REPORT.md"
    r = run_script("report.py", "--out", str(out), "--report", str(report))
    assert r.returncode == 1 and "comm_range/table.json" in r.stderr  # the full report wants all seven
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--only", "baselines")
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    assert "## 6. GALOPP against RS, RSEC and GS" in text and text.count("**Finding:**") == 1
    assert "Partial report: only baselines" in text and "## 1." not in text
    (out / "baselines" / "figure.png").unlink()
    report.unlink()
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--only", "baselines")
    assert r.returncode == 1 and "baselines/figure.png" in r.stderr and not report.exists()
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--only", "nosuch")
    assert r.returncode == 1 and "no such study" in r.stderr


def team_half_through_seed_2(tmp_path):
    """The committed smoke suite (seeds 1-2) copied under tmp_path with team's N3K2 seed 2 not
    run: (results folder, report path, team's table.json, its table)."""
    out = tmp_path / "studies"
    shutil.copytree(SMOKE_RESULTS, out)
    tj = out / "team" / "table.json"
    doc = json.loads(tj.read_text())
    assert doc["seeds"] == [1, 2]
    doc["rows"] = [x for x in doc["rows"] if not (x["configuration"] == "N3K2" and x["seed"] == 2)]
    doc["missing"] = ["team/N3K2 seed 2 (not run)"]
    tj.write_text(json.dumps(doc))
    return out, tmp_path / "REPORT.md", tj, doc


@pytest.mark.skipif(not committed_tables(), reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_a_report_of_the_complete_seeds_leaves_a_half_trained_seed_out_and_still_fails_on_its_own(tmp_path):
    # A suite half-way through seed 2: a cell of seed 2 not run yet fails the whole report;
    # --seeds 1 reports seed 1 alone (tables, figures, verdicts), and a gap in seed 1 still fails.
    out, report, tj, doc = team_half_through_seed_2(tmp_path)
    r = run_script("report.py", "--out", str(out), "--report", str(report))
    assert r.returncode == 1 and "team/N3K2 seed 2" in r.stderr and not report.exists()
    r = run_script("study_figures.py", "--out", str(out), "--only", "team", "--seeds", "1")
    assert r.returncode == 0, r.stderr
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--seeds", "1")
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    assert "**Seed 1 only** (`--seeds`)" in text and "--seeds 1`" in text
    assert text.count("- One training per cell:") == 6  # the six studies that train; not at two seeds
    r = run_script("report.py", "--out", str(out), "--report", str(tmp_path / "two.md"), "--only", "comm_range")
    assert r.returncode == 0 and "One training per cell" not in (tmp_path / "two.md").read_text()
    assert text.count("- Seeds: 1;") == 7 and "- Seeds: 1, 2;" not in text
    # The team table's N3K2 argmax cell is seed 1's own R_avg, not a pool with seed 2.
    one = next(x for x in doc["rows"] if x["configuration"] == "N3K2" and x["seed"] == 1 and x["policy"] == "galopp")
    line = next(l for l in text.splitlines() if l.startswith("| N3K2 |"))
    assert f"{one['r_avg']:,.0f}" in line.split("|")[2]
    doc["rows"] = [x for x in doc["rows"] if not (x["configuration"] == "N2K1" and x["seed"] == 1)]
    tj.write_text(json.dumps(doc))
    report.unlink()
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--seeds", "1")
    assert r.returncode == 1 and "team/N2K1 seed 1" in r.stderr and "seed 2" not in r.stderr
    assert run_script("report.py", "--out", str(out), "--seeds", "1 x").returncode == 2


@pytest.mark.skipif(not committed_tables(), reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_a_report_takes_each_studys_complete_seeds_where_one_study_lags(tmp_path):
    # Seed 2 of team half-trained, every other study complete at seeds 1-2: --seeds 1,2 fails on
    # team alone; --seeds 1,2 --seeds team=1 reports team at seed 1 and the others at seeds 1-2.
    out, report, tj, doc = team_half_through_seed_2(tmp_path)
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--seeds", "1,2")
    assert r.returncode == 1 and not report.exists()
    assert {l.split(":")[0].strip() for l in r.stderr.splitlines()[1:]} == {"team"}, r.stderr
    r = run_script("study_figures.py", "--out", str(out), "--only", "team", "--seeds", "1,2", "--seeds", "team=1")
    assert r.returncode == 0, r.stderr
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--seeds", "1,2", "--seeds", "team=1")
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    assert "**Seeds 1, 2 (team: seed 1) only** (`--seeds`)" in text
    assert "--seeds 1,2 --seeds team=1`" in text
    team = text.split("## 3. ")[1].split("\n## ")[0]
    assert "- Seeds: 1;" in team and "- One training per cell:" in team
    assert text.count("- Seeds: 1, 2;") == 5 and text.count("- One training per cell:") == 1  # the other five that train
    # the team table is seed 1's: its N2K1 argmax cell is seed 1's own R_avg
    one = next(x for x in doc["rows"] if x["configuration"] == "N2K1" and x["seed"] == 1 and x["policy"] == "galopp")
    line = next(l for l in team.splitlines() if l.startswith("| N2K1 |"))
    assert f"{one['r_avg']:,.0f}" in line.split("|")[2]
    # a study that is not one is refused at the command line, naming the studies
    r = run_script("report.py", "--out", str(out), "--seeds", "teams=1")
    assert r.returncode == 2 and "no such study 'teams'" in r.stderr and "obstacle_density" in r.stderr


@pytest.mark.skipif(not committed_tables(), reason=f"no committed smoke results under {SMOKE_RESULTS}")
def test_a_report_takes_a_study_from_another_folder_and_names_it(tmp_path):
    # Study 6 of another budget lives in its own folder: --from baselines=DIR takes it from
    # there; the section names the folder, and a gap there is named with the folder's path.
    out, other = tmp_path / "studies", tmp_path / "studies_30m"
    shutil.copytree(SMOKE_RESULTS, out)
    shutil.move(str(out / "baselines"), str(other / "baselines"))
    report = tmp_path / "REPORT.md"
    r = run_script("report.py", "--out", str(out), "--report", str(report))
    assert r.returncode == 1 and "studies/baselines/table.json" in r.stderr
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--from", f"baselines={other}")
    assert r.returncode == 0, r.stderr
    text = report.read_text()
    assert text.count("**Finding:**") == 7
    assert "--from baselines=studies_30m" in text
    sec6 = text[text.index("## 6."):text.index("## 7.")]
    assert "results: `studies_30m/baselines/`" in sec6 and "(studies_30m/baselines/figure.png)" in sec6
    assert "results: `studies/comm_range/`" in text
    # The other folder's calls for studies this report does not take from it are not its compute.
    n = len((out / "calls.jsonl").read_text().splitlines())
    assert f"Compute: {n} call{'s' if n > 1 else ''} of" in text and "`studies_30m/`)" not in text
    call = {"card": "X", "studies": ["comm_range", "team"], "wall_seconds": 600.0}
    (other / "calls.jsonl").write_text(json.dumps(call) + "\n")
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--from", f"baselines={other}")
    assert r.returncode == 0 and f"Compute: {n} call" in report.read_text()
    (other / "calls.jsonl").write_text(json.dumps(dict(call, studies=["baselines"])) + "\n")
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--from", f"baselines={other}")
    assert r.returncode == 0 and f"Compute: {n + 1} calls of" in report.read_text()
    assert "`studies_30m/`)" in report.read_text()
    report.unlink()
    (other / "baselines" / "figure.png").unlink()
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--from", f"baselines={other}")
    assert r.returncode == 1 and "studies_30m/baselines/figure.png" in r.stderr and not report.exists()
    r = run_script("report.py", "--out", str(out), "--report", str(report), "--from", "nosuch=x")
    assert r.returncode == 1 and "no such study" in r.stderr


# ---- the render -----------------------------------------------------------------------------

def close(pixel, rgb, tol=14):
    return all(abs(int(p) - int(c)) <= tol for p, c in zip(pixel, rgb))


def to255(c):
    return tuple(round(255 * x) for x in c[:3])


def test_a_render_has_its_size_and_colours_at_known_pixels(tmp_path):
    render = galopp_module()
    cfg = render.load_config(str(ROOT / "configs" / "two_room.yaml"), [])
    ep = render.record_episode(cfg, "gs", steps=20, seed=0)
    assert ep.positions.shape == (21, 3, 2) and ep.is_anchor.tolist() == [True, False, False]
    # two_room: columns 10-19 of rows 0-9 are a wall block, column 0 is free.
    assert ep.obstacles[0, 15] and not ep.obstacles[0, 0] and ep.obstacles.sum() == 2 * 10 * 10 + 6 * 2
    drawer = render.FrameDrawer(ep, trail=30, dpi=100, size_in=(6.4, 6.2))
    # A frame with a link whose midpoint lies at least 2 cells from every agent.
    best = None
    for t in range(ep.steps + 1):
        p = ep.positions[t].astype(float)
        for i in range(3):
            for j in range(i + 1, 3):
                if ep.adjacency[t, i, j]:
                    mid = (p[i] + p[j]) / 2
                    gap = np.min(np.linalg.norm(p - mid, axis=1))
                    if gap >= 2 and (best is None or gap > best[0]):
                        best = (gap, t, mid)
    assert best is not None, "no link in the first 20 steps of GS on two_room"
    _, t, mid = best
    img = drawer.pixels(t)
    assert img.shape == (620, 640, 3)
    png = tmp_path / "frame.png"
    drawer.save(t, png)
    from PIL import Image
    assert Image.open(png).size == (640, 620)
    black = drawer.cell_to_pixel(0, 15)
    assert close(img[black], (0, 0, 0), 2)
    a = ep.positions[t, 0]
    assert close(img[drawer.cell_to_pixel(*a)], to255(render.ANCHOR_COLOR))
    for k in (1, 2):
        if ep.localized[t, k]:
            assert close(img[drawer.cell_to_pixel(*ep.positions[t, k])], to255(render.AUXILIARY_COLOR))
    assert close(img[drawer.cell_to_pixel(*mid)], to255(render.LINK_COLOR))
    # GIF: one frame per drawn step.
    gif = render.write_animation(ep, tmp_path / "episode.gif", every=5, dpi=50)
    im = Image.open(gif)
    assert im.n_frames == 5 and im.size == (320, 310)


def test_an_unlocalized_auxiliary_is_drawn_hollow():
    render = galopp_module()
    cfg = render.load_config(str(ROOT / "configs" / "open_room.yaml"), ["comm_range=3"])
    ep = render.record_episode(cfg, "rs", steps=30, seed=0)
    aux = [(t, k) for t in range(ep.steps + 1) for k in (2, 3) if not ep.localized[t, k]
           and np.min(np.linalg.norm(np.delete(ep.positions[t], k, 0) - ep.positions[t, k], axis=1)) >= 2]
    assert aux, "RS at rho = 3 kept every auxiliary localized"
    t, k = aux[0]
    drawer = render.FrameDrawer(ep, dpi=100)
    img = drawer.pixels(t)
    centre = img[drawer.cell_to_pixel(*ep.positions[t, k])]
    assert not close(centre, to255(render.AUXILIARY_COLOR), 40)  # the map shows through


def test_the_render_cli_writes_gif_frames_trajectory_and_summary(tmp_path):
    galopp_module()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    r = subprocess.run([sys.executable, "-m", "galopp.render", "--config", str(ROOT / "configs" / "two_room.yaml"),
                        "--policy", "gs", "--steps", "12", "--every", "4", "--frames", "0,12", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    for f in ("episode.gif", "frame_0000.png", "frame_0012.png", "trajectory.png", "trajectory.svg", "episode.json"):
        assert (tmp_path / f).stat().st_size > 0, f
    s = json.loads((tmp_path / "episode.json").read_text())
    assert s["policy"] == "gs" and s["steps"] == 12 and [a["role"] for a in s["agents"]] == [
        "anchor", "auxiliary", "auxiliary"]
    assert set(s["agents"][0]["regions"]) == {"left room", "right room", "corridor"}
    bad = subprocess.run([sys.executable, "-m", "galopp.render", "--config", str(ROOT / "configs" / "two_room.yaml"),
                          "--steps", "1000", "--out", str(tmp_path)], capture_output=True, text=True, env=env)
    assert bad.returncode != 0 and "0..999" in bad.stderr
