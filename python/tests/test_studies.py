"""The paper's studies (galopp.studies, galopp.figures, galopp.report) and the episode render
(galopp.render), on the CPU with tiny budgets, and the curated results in docs/results/studies.

The tests that train need the galopp binary (GALOPP_BIN, default build/galopp); the ones that
render need the extension (PYTHONPATH=build/python). Each skips with its reason. The report's
tests run on a suite of made-up tables (fake_suite): they test the report, not the training.
"""
import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from galopp import figures, report, studies

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("GALOPP_BIN", ROOT / "build" / "galopp"))
CURATED = ROOT / "docs" / "results" / "studies"
needs_binary = pytest.mark.skipif(not BINARY.exists(), reason=f"{BINARY} not built")


def galopp_module():
    try:
        from galopp import _galopp, render  # noqa: F401
    except ImportError as e:
        pytest.skip(f"galopp extension not importable (PYTHONPATH=build/python): {e}")
    return render


def run_module(name, *args):
    """python -m galopp.<name> ARGS with this process's sys.path (the package, and the extension
    where the test run has it)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    return subprocess.run([sys.executable, "-m", f"galopp.{name}", *args], capture_output=True, text=True,
                          timeout=900, env=env)


# ---- the studies as data --------------------------------------------------------------------

def test_the_studies_have_the_issues_grids():
    by = studies.BY_NAME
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
    keys = {studies.config_key(c, []) for s, lab in [("comm_range", "rho20"), ("sensing_range", "l7"),
                                                     ("team", "N4K2"), ("map_sharing", "decentralized"),
                                                     ("baselines", "open_room")]
            for c in by[s].configurations if c.label == lab}
    assert len(keys) == 1
    assert studies.config_key(by["map_sharing"].configurations[0], []) not in keys  # centralized
    # 33 configurations, 29 distinct trainings per seed.
    owners, followers, _ = studies.plan([s for s in studies.STUDIES if s.configurations], [1, 2, 3], [],
                                        Path("/nonexistent"))
    assert (len(owners), len(followers)) == (87, 12)


def test_the_estimate_says_whether_the_suite_fits_a_budget():
    runs = [(c, s) for (_, s), (_, c) in studies.plan(
        [st for st in studies.STUDIES if st.configurations], [1, 2, 3], [], Path("/nonexistent"))[0].items()]
    text = studies.estimate(runs, [], 8, budget_s=1800)
    assert "87 training runs" in text and "does NOT fit the budget of 1800 s" in text
    assert "runs of the command with --deadline 1800" in text
    one = studies.estimate([r for r in runs if r[1] == 1], [], 8, budget_s=1800)
    assert "29 training runs" in one and "fits the budget of 1800 s" in one
    assert "budget" not in studies.estimate(runs, [], 8)  # no --budget-s: no verdict
    # The H200's measured rate: the same runs take less time there.
    minutes = lambda t: float(t.split(" at a time under MPS on ")[1].split(": ")[1].split(" min")[0])  # noqa: E731
    assert minutes(studies.estimate(runs, [], 8, card="H200")) < minutes(studies.estimate(runs, [], 8))


def test_a_wave_is_expected_to_take_longer_with_bigger_teams_and_less_on_an_h200():
    team = next(st for st in studies.STUDIES if st.name == "team")
    by_label = {c.label: c for c in team.configurations}
    five = [studies.work_of(by_label[f"N5K{k}"], []) for k in (1, 2, 3, 4, 5, 1, 2, 3, 4)]
    two = [studies.work_of(by_label[f"N2K{k}"], []) for k in (1, 2, 1, 2, 1, 2, 1, 2, 1)]
    h100 = studies.card_rate("NVIDIA H100 80GB HBM3")
    assert h100 == studies.AGGREGATE_STEPS_PER_S == studies.card_rate("some other card")
    assert studies.card_rate("NVIDIA H200") > h100
    # 9 runs of 5 agents on an H100: counted as runs of 4 they would be expected in
    # 9 x 30M / 664k = 407 s and started under a deadline of 425 s, but such runs take ~455 s
    # (an H100 wave of 11 with 5 of them: 517 s).
    wave = studies.wave_seconds(five, 9, h100)
    assert wave > 425 and 9 * 30e6 / h100 < 425
    assert studies.wave_seconds(two, 9, h100) < 9 * 30e6 / h100 < wave
    assert studies.wave_seconds(five, 9, studies.card_rate("NVIDIA H200")) < wave
    # Fewer runs than the width: the wave is the runs in flight, but never less than one alone.
    assert studies.wave_seconds(five[:4], 9, h100) < wave
    assert studies.wave_seconds(five[:1], 9, h100) >= studies.SOLO_SECONDS_PER_30M + studies.SOLO_EVAL_SECONDS
    # Fewer than 8 in flight do not fill the card: H100 waves of 5 and 4 runs of 5 agents took
    # 286 s and 234 s, where the full card's rate would say 253 s and 202 s.
    assert 270 < studies.wave_seconds(five[:5], 5, h100) < 300
    assert 225 < studies.wave_seconds(five[:4], 4, h100) < 245
    assert studies.fill(1) < studies.fill(4) < studies.fill(7) < studies.fill(8) == studies.fill(12) == 1
    # 8 runs of 4 agents (the measured width) keep the measured rate: 8 x 30M / 664k.
    four = [studies.work_of(by_label["N4K2"], [])] * 8
    assert studies.wave_seconds(four, 8, h100) == pytest.approx(8 * 30e6 / h100, rel=1e-3)


# ---- result files ---------------------------------------------------------------------------

@needs_binary
def test_a_smoke_suite_writes_every_cell_and_resumes(tmp_path):
    galopp_module()  # the trajectories study renders
    out = tmp_path / "studies"
    args = ["--smoke", "--only", "map_sharing,baselines,trajectories", "--seeds", "1", "--parallel", "2",
            "--galopp", str(BINARY), "--out", str(out), "--render-every", "10"]
    r = run_module("studies", *args)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 runs to train" in r.stdout  # 5 cells, open_room shared by map_sharing and baselines
    for name in ("map_sharing", "baselines"):
        table = out / name / "table.json"
        assert studies.check_table(table) == []
        doc = json.loads(table.read_text())
        assert doc["missing"] == [] and doc["smoke"] is True
        assert doc["command"].startswith("python3 -m galopp.studies --smoke")
        with open(out / name / "table.csv") as f:
            rows = list(csv.DictReader(f))
        assert {(r["configuration"], r["seed"], r["policy"]) for r in rows} == {
            (c, "1", p) for c, _, p in studies.grid_cells(studies.BY_NAME[name], [1])}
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
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert log[0]["runs"] == 4 and log[0]["smoke"] is True and log[0]["card"] and log[0]["commit"]
    # Resume: running it again trains nothing.
    r2 = run_module("studies", *args)
    assert r2.returncode == 0, r2.stderr
    assert "0 runs to train" in r2.stdout
    # The figures read the result files.
    r3 = run_module("figures", "studies", "--out", str(out), "--only", "map_sharing,baselines,trajectories")
    assert r3.returncode == 0, r3.stderr
    for name in ("map_sharing", "baselines"):
        for f in ("figure.png", "curves.png"):
            assert (out / name / f).stat().st_size > 0
        assert not (out / name / "figure.svg").exists()  # SVGs only with --svg


@needs_binary
def test_a_deadline_starts_no_run_that_would_end_after_it_and_still_writes_the_tables(tmp_path):
    # A deadline shorter than any run's expected time: nothing starts, the cells are left for
    # the same command again (rc 0, as with --max-runs), the tables name them, no log line.
    out = tmp_path / "studies"
    r = run_module("studies", "--smoke", "--only", "map_sharing", "--seeds", "1", "--parallel", "1",
                   "--galopp", str(BINARY), "--out", str(out), "--deadline", "1e-9")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 runs not started before the deadline" in r.stdout, r.stdout
    doc = json.loads((out / "map_sharing" / "table.json").read_text())
    assert sorted(doc["missing"]) == ["map_sharing/centralized seed 1 (not run)",
                                      "map_sharing/decentralized seed 1 (not run)"]
    assert not (out / "log.jsonl").exists()
    assert not (out / "map_sharing" / "runs").exists() or not any((out / "map_sharing" / "runs").iterdir())


def fake_sweep(root: Path, configurations, seeds, sets, drop_key: str | None = None) -> Path:
    """A galopp.sweep folder whose runs are these configurations as trained (config.yaml holds
    their config_key's values; drop_key left out, as a run of an older config would be)."""
    (root / "runs").mkdir(parents=True)
    rows = []
    for c in configurations:
        for seed in seeds:
            run = root / "runs" / f"{c.label}__s{seed}"
            run.mkdir()
            keys = json.loads(studies.config_key(c, sets))
            keys.pop(drop_key, None)
            (run / "config.yaml").write_text(yaml.safe_dump({"env": {}, "train": keys}))
            (run / "evals.csv").write_text("env_steps,policy,r_avg\n0,gs,-10\n")
            for name in ("policy.pt", "checkpoint.pt"):
                (run / name).write_bytes(b"weights")
            rows.append({"variant": c.label, "seed": seed, "status": "ok", "run_dir": str(run), "galopp_r_avg": -1.0})
    (root / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return root


def test_runs_trained_outside_the_suite_fill_only_the_cells_of_their_exact_configuration(tmp_path):
    st = studies.BY_NAME["baselines"]
    sets = studies.SMOKE_SETS
    fresh = fake_sweep(tmp_path / "src", st.configurations, [1, 2], sets)
    stale = fake_sweep(tmp_path / "stale", st.configurations, [1, 2], sets, drop_key="action_mask")
    out = tmp_path / "studies"
    base = ["--smoke", "--only", "baselines", "--seeds", "1,2", "--out", str(out), "--estimate"]
    r = run_module("studies", *base, "--import-runs", str(stale))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 runs imported" in r.stdout and "6 runs to train here" in r.stdout
    r = run_module("studies", *base, "--import-runs", str(fresh))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "6 runs imported" in r.stdout and "0 runs to train here" in r.stdout
    from galopp import sweep
    rows = {(x["variant"], x["seed"]): x for x in sweep.load_rows(out / "baselines" / "results.jsonl")}
    assert set(rows) == {(m, s) for m in ("open_room", "two_room", "four_room") for s in (1, 2)}
    assert rows[("two_room", 2)]["donor"] == f"import:{fresh}/two_room"
    run = out / "baselines" / "runs" / "open_room__s1"
    assert (run / "config.yaml").exists() and (run / "evals.csv").exists()
    # Weights stay behind, but for the policy.pt that the trajectories study renders.
    assert [p.name for p in run.glob("*.pt")] == ["policy.pt"]
    assert rows[("open_room", 1)]["run_dir"] == str(run)
    # Importing again changes nothing; a different --set matches none of the runs.
    r = run_module("studies", *base, "--import-runs", str(fresh))
    assert "0 runs imported" in r.stdout and "0 runs to train here" in r.stdout
    r = run_module("studies", *base[:-2], str(tmp_path / "other"), "--estimate", "--set", "lr=0.001",
                   "--import-runs", str(fresh))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 runs imported" in r.stdout and "6 runs to train here" in r.stdout
    r = run_module("studies", *base, "--import-runs", str(tmp_path / "nowhere"))
    assert r.returncode != 0 and "no results.jsonl" in r.stderr


def test_check_table_names_the_missing_cell(tmp_path):
    st = studies.BY_NAME["sensing_range"]
    rows = [{"configuration": c, "seed": s, "policy": p, "r_avg": -1.0} for c, s, p in studies.grid_cells(st, [1, 2])]
    doc = {"study": st.name, "seeds": [1, 2], "rows": rows}
    (tmp_path / "table.json").write_text(json.dumps(doc))
    assert studies.check_table(tmp_path / "table.json") == []
    doc["rows"] = [r for r in rows if (r["configuration"], r["seed"], r["policy"]) != ("l6", 2, "rsec")]
    doc["rows"].append({"configuration": "l5", "seed": 9, "policy": "gs", "r_avg": -1.0})  # off the grid
    (tmp_path / "table.json").write_text(json.dumps(doc))
    assert studies.check_table(tmp_path / "table.json") == ["sensing_range/l6 seed 2 rsec"]
    doc["rows"] = rows[:-1] + [dict(rows[-1], r_avg=float("nan"))]
    (tmp_path / "table.json").write_text(json.dumps(doc))
    last = rows[-1]
    assert studies.check_table(tmp_path / "table.json") == [
        f"sensing_range/{last['configuration']} seed {last['seed']} {last['policy']}"]


def test_pooled_statistics_over_seeds_and_episodes():
    # Two seeds of 4 episodes: means -10 and -20, stds 2 and 4 -> pooled mean -15,
    # pooled std sqrt(mean(4 + 25, 16 + 25)) = sqrt(35); SE: between seeds 5, episodes sqrt(35 / 8).
    rows = [{"r": -10.0, "s": 2.0, "episodes": 4}, {"r": -20.0, "s": 4.0, "episodes": 4}]
    a = studies.pooled(rows, "r", "s")
    assert a.mean == pytest.approx(-15) and a.std == pytest.approx(35 ** 0.5)
    assert a.se == pytest.approx(5.0) and (a.seeds, a.episodes) == (2, 8)
    same = studies.pooled([{"r": -10.0, "s": 2.0, "episodes": 4}] * 2, "r", "s")
    assert same.se == pytest.approx(2.0 / 8 ** 0.5)  # equal seeds (a baseline): the episode SE


# ---- the curated results --------------------------------------------------------------------

def assert_complete_table(p: Path) -> dict:
    """A table.json misses nothing, and (but for trajectories, which has no grid) its JSON and
    CSV rows are every cell of its study's grid at its seeds. Returns the table."""
    doc = json.loads(p.read_text())
    assert doc["missing"] == [], p
    if doc["study"] != "trajectories":
        assert studies.check_table(p) == [], p
        with open(p.parent / "table.csv") as f:
            assert len(list(csv.DictReader(f))) == len(doc["rows"]) == len(
                studies.grid_cells(studies.BY_NAME[doc["study"]], doc["seeds"])), p
    return doc


def test_the_curated_suite_holds_every_cell_at_three_seeds_and_the_report_and_readmes_are_its_output(monkeypatch):
    # Every table holds its whole grid at seeds 1-3, and docs/REPORT.md and each study's
    # README.md are, byte for byte, what the generator writes from these files (nothing in
    # them was edited by hand or left stale).
    for st in studies.STUDIES:
        doc = assert_complete_table(CURATED / st.name / "table.json")
        assert st.name == "trajectories" or doc["seeds"] == [1, 2, 3], st.name
    monkeypatch.chdir(ROOT)  # the report's command line names --out relative to the root
    text, readmes = report.build_all(Path("docs/results/studies"), Path("docs/REPORT.md"),
                                     generalist=Path("docs/results/generalist"))
    assert text + "\n" == (ROOT / "docs" / "REPORT.md").read_text()
    assert sorted(readmes) == sorted(Path("docs/results/studies") / st.name / "README.md" for st in studies.STUDIES)
    for path, body in readmes.items():
        assert body == (ROOT / path).read_text(), path


# ---- the report, on made-up tables ----------------------------------------------------------

def fake_suite(out: Path, seeds=(1, 2)) -> Path:
    """Every study's table.json with made-up numbers at these seeds (a smoke table's fields),
    each run's evals.csv, the trajectories table and every figure the report links."""
    for st in studies.STUDIES:
        d = out / st.name
        d.mkdir(parents=True)
        if not st.configurations:
            continue
        rows = []
        for i, c in enumerate(st.configurations):
            for seed in seeds:
                run = f"{st.name}/runs/{c.label}__s{seed}"
                (out / run).mkdir(parents=True)
                (out / run / "evals.csv").write_text(
                    "env_steps,policy,r_avg\n0,gs,-900\n200,galopp,-1000\n200,galopp-sampled,-1100\n")
                for j, p in enumerate(studies.POLICIES):
                    rows.append({"study": st.name, "configuration": c.label, "config": c.config,
                                 "overrides": " ".join(c.overrides), **c.params, "seed": seed, "policy": p,
                                 "episodes": 4, "r_avg": -1000.0 - 50 * i - 10 * j - seed, "r_std": 5.0,
                                 "worst_return": -1100.0, "disconnection_pct": 1.0 + i, "mean_staleness": 2.0,
                                 "fresh_fraction": 0.5, "worst_staleness": 9.0, "run": run, "donor": ""})
        params = list(dict.fromkeys(k for c in st.configurations for k in c.params))
        doc = {"study": st.name, "title": st.title, "setting": st.setting, "paper_finding": st.finding,
               "x": st.x, "x_label": st.x_label, "params": params, "command": f"python3 -m galopp.studies --smoke",
               "sets": studies.SMOKE_SETS, "seeds": list(seeds), "smoke": True, "policies": list(studies.POLICIES),
               "configurations": [{"label": c.label, "config": c.config, "overrides": c.overrides,
                                   "params": c.params} for c in st.configurations],
               "rows": rows, "missing": []}
        (d / "table.json").write_text(json.dumps(doc))
    regions = {"open_room": ["north-west", "north-east"], "two_room": ["left room", "right room", "corridor"],
               "four_room": ["north-west", "south-east"]}
    roles = {"two_room": [("anchor", "corridor"), ("auxiliary", "left room"), ("auxiliary", "right room")]}
    rows = []
    for m, names in regions.items():
        for i, (role, top) in enumerate(roles.get(m, [("anchor", names[0]), ("auxiliary", names[1])])):
            rows.append({"study": "trajectories", "map": m, "seed": 1, "agent": i, "role": role,
                         **{n: (1.0 if n == top else 0.0) for n in names}, "top_region": top, "steps": 49})
        (out / "trajectories" / m).mkdir()
        (out / "trajectories" / m / "trajectory.png").write_bytes(b"png")
    st = studies.BY_NAME["trajectories"]
    (out / "trajectories" / "table.json").write_text(json.dumps({
        "study": "trajectories", "title": st.title, "setting": st.setting, "paper_finding": st.finding, "seeds": [1],
        "smoke": True, "maps": [{"map": m, "regions": r} for m, r in regions.items()], "rows": rows, "missing": [],
        "command": "", "x": st.x, "x_label": st.x_label, "params": ["map"], "configurations": []}))
    figures.studies_figures(out, [s.name for s in studies.STUDIES], None)
    return out


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    return fake_suite(tmp_path_factory.mktemp("suite") / "studies")


def copy_suite(suite, tmp_path) -> Path:
    out = tmp_path / "studies"
    shutil.copytree(suite, out)
    return out


def test_the_report_is_built_from_complete_results_and_fails_naming_a_missing_one(suite, tmp_path):
    out = copy_suite(suite, tmp_path)
    rep = tmp_path / "REPORT.md"
    r = run_module("report", "--out", str(out), "--report", str(rep), "--readmes")
    assert r.returncode == 0, r.stderr
    text = rep.read_text()
    for i, st in enumerate(studies.STUDIES, 1):
        assert f"## {i}. {st.title}" in text
        readme = (out / st.name / "README.md").read_text()
        assert readme.startswith(f"# Study {i}: {st.title}") and "**Finding:**" in readme
    assert "](figure.png)" in (out / "comm_range" / "README.md").read_text()  # links relative to the folder
    assert text.count("**Finding:**") == 7 and "CPU SMOKE TEST" in text
    assert "R_avg (" in text  # the sentences carry the changes with their standard errors
    rep.unlink()
    # A study without its table, a cell off another's grid, a figure gone: each is named.
    (out / "sensing_range" / "table.json").unlink()
    doc = json.loads((out / "team" / "table.json").read_text())
    doc["rows"] = [x for x in doc["rows"] if not (x["configuration"] == "N3K2" and x["policy"] == "gs")]
    (out / "team" / "table.json").write_text(json.dumps(doc))
    (out / "comm_range" / "figure.png").unlink()
    (out / "trajectories" / "two_room" / "trajectory.png").unlink()
    r = run_module("report", "--out", str(out), "--report", str(rep))
    assert r.returncode == 1
    assert "sensing_range/table.json" in r.stderr
    assert "team/N3K2 seed 1 gs" in r.stderr
    assert "comm_range/figure.png" in r.stderr
    assert "trajectories/two_room/trajectory.png" in r.stderr
    assert not rep.exists()


def test_a_partial_report_holds_only_the_named_studies_and_still_fails_on_their_gaps(suite, tmp_path):
    out = tmp_path / "studies"
    shutil.copytree(suite / "baselines", out / "baselines")
    rep = tmp_path / "REPORT.md"
    r = run_module("report", "--out", str(out), "--report", str(rep))
    assert r.returncode == 1 and "comm_range/table.json" in r.stderr  # the full report wants all seven
    r = run_module("report", "--out", str(out), "--report", str(rep), "--only", "baselines")
    assert r.returncode == 0, r.stderr
    text = rep.read_text()
    assert "## 6. GALOPP against RS, RSEC and GS" in text and text.count("**Finding:**") == 1
    assert "Partial report: only baselines" in text and "## 1." not in text
    (out / "baselines" / "figure.png").unlink()
    rep.unlink()
    r = run_module("report", "--out", str(out), "--report", str(rep), "--only", "baselines")
    assert r.returncode == 1 and "baselines/figure.png" in r.stderr and not rep.exists()
    r = run_module("report", "--out", str(out), "--report", str(rep), "--only", "nosuch")
    assert r.returncode == 1 and "no such study" in r.stderr


def team_half_through_seed_2(suite, tmp_path):
    """The made-up suite (seeds 1-2) with team's N3K2 seed 2 not run: (results folder, report
    path, team's table.json, its table)."""
    out = copy_suite(suite, tmp_path)
    tj = out / "team" / "table.json"
    doc = json.loads(tj.read_text())
    assert doc["seeds"] == [1, 2]
    doc["rows"] = [x for x in doc["rows"] if not (x["configuration"] == "N3K2" and x["seed"] == 2)]
    doc["missing"] = ["team/N3K2 seed 2 (not run)"]
    tj.write_text(json.dumps(doc))
    return out, tmp_path / "REPORT.md", tj, doc


def test_a_report_of_the_complete_seeds_leaves_a_half_trained_seed_out_and_still_fails_on_its_own(suite, tmp_path):
    # A suite half-way through seed 2: a cell of seed 2 not run yet fails the whole report;
    # --seeds 1 reports seed 1 alone (tables, figures, verdicts), and a gap in seed 1 still fails.
    out, rep, tj, doc = team_half_through_seed_2(suite, tmp_path)
    r = run_module("report", "--out", str(out), "--report", str(rep))
    assert r.returncode == 1 and "team/N3K2 seed 2" in r.stderr and not rep.exists()
    r = run_module("figures", "studies", "--out", str(out), "--only", "team", "--seeds", "1")
    assert r.returncode == 0, r.stderr
    r = run_module("report", "--out", str(out), "--report", str(rep), "--seeds", "1")
    assert r.returncode == 0, r.stderr
    text = rep.read_text()
    assert "**Seed 1 only** (`--seeds`)" in text and "--seeds 1`" in text
    assert text.count("- One training per cell:") == 6  # the six studies that train; not at two seeds
    r = run_module("report", "--out", str(out), "--report", str(tmp_path / "two.md"), "--only", "comm_range")
    assert r.returncode == 0 and "One training per cell" not in (tmp_path / "two.md").read_text()
    assert text.count("- Seeds: 1;") == 7 and "- Seeds: 1, 2;" not in text
    # The team table's N3K2 argmax cell is seed 1's own R_avg, not a pool with seed 2.
    one = next(x for x in doc["rows"] if x["configuration"] == "N3K2" and x["seed"] == 1 and x["policy"] == "galopp")
    line = next(line for line in text.splitlines() if line.startswith("| N3K2 |"))
    assert f"{one['r_avg']:,.0f}" in line.split("|")[2]
    doc["rows"] = [x for x in doc["rows"] if not (x["configuration"] == "N2K1" and x["seed"] == 1)]
    tj.write_text(json.dumps(doc))
    rep.unlink()
    r = run_module("report", "--out", str(out), "--report", str(rep), "--seeds", "1")
    assert r.returncode == 1 and "team/N2K1 seed 1" in r.stderr and "seed 2" not in r.stderr
    assert run_module("report", "--out", str(out), "--seeds", "1 x").returncode == 2


def test_a_report_takes_each_studys_complete_seeds_where_one_study_lags(suite, tmp_path):
    # Seed 2 of team half-trained, every other study complete at seeds 1-2: --seeds 1,2 fails on
    # team alone; --seeds 1,2 --seeds team=1 reports team at seed 1 and the others at seeds 1-2.
    out, rep, tj, doc = team_half_through_seed_2(suite, tmp_path)
    r = run_module("report", "--out", str(out), "--report", str(rep), "--seeds", "1,2")
    assert r.returncode == 1 and not rep.exists()
    assert {line.split(":")[0].strip() for line in r.stderr.splitlines()[1:]} == {"team"}, r.stderr
    r = run_module("figures", "studies", "--out", str(out), "--only", "team", "--seeds", "1,2", "--seeds", "team=1")
    assert r.returncode == 0, r.stderr
    r = run_module("report", "--out", str(out), "--report", str(rep), "--seeds", "1,2", "--seeds", "team=1")
    assert r.returncode == 0, r.stderr
    text = rep.read_text()
    assert "**Seeds 1, 2 (team: seed 1) only** (`--seeds`)" in text
    assert "--seeds 1,2 --seeds team=1`" in text
    team = text.split("## 3. ")[1].split("\n## ")[0]
    assert "- Seeds: 1;" in team and "- One training per cell:" in team
    assert text.count("- Seeds: 1, 2;") == 5 and text.count("- One training per cell:") == 1
    one = next(x for x in doc["rows"] if x["configuration"] == "N2K1" and x["seed"] == 1 and x["policy"] == "galopp")
    line = next(line for line in team.splitlines() if line.startswith("| N2K1 |"))
    assert f"{one['r_avg']:,.0f}" in line.split("|")[2]
    # a study that is not one is refused at the command line, naming the studies
    r = run_module("report", "--out", str(out), "--seeds", "teams=1")
    assert r.returncode == 2 and "no such study 'teams'" in r.stderr and "obstacle_density" in r.stderr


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


# ---- the generalist's section ---------------------------------------------------------------

def fake_generalist(folder: Path) -> Path:
    """Two galopp.generalist outputs of two policies (seeds 1, 2): maps/ (open_room with its
    specialist and the planner, plan rooms_0000 with the planner) and plans/ (rooms_0000 and
    rooms_0001 without it). Seed 1 passes everywhere; seed 2 loses to GS on rooms_0001."""
    env = {"num_agents": "4", "num_anchors": "2", "sensing_range": "7", "comm_range": "20",
           "episode_length": "1000", "map": "rooms", "random_height": "30", "random_width": "30"}
    pols = [{"path": f"gen/seed{s}/policy.pt", "env": env, "train_seed": s} for s in (1, 2)]

    def row(policy, target, kind, r_avg, planner=False, spec=False):
        gs = -100.0
        x = {"policy": policy, "target": target, "kind": kind, "episodes": 10, "gs_r_avg": gs, "gs_r_se": 1.0,
             "specialist_r_avg": None, "specialist_r_se": None, "plan_r_avg": None, "plan_r_se": None,
             "plan_gain_vs_gs_pct": None, "plan_worst_staleness": None}
        for p in ("argmax", "sampled"):
            x[f"{p}_r_avg"], x[f"{p}_r_se"] = r_avg, 1.0
            x[f"{p}_z_vs_gs"] = (r_avg - gs) / 2 ** 0.5
            x[f"{p}_gain_vs_gs_pct"] = 100 * (1 - r_avg / gs)
            x[f"{p}_beats_gs"] = x[f"{p}_z_vs_gs"] >= 3
        if spec:
            x["specialist_r_avg"], x["specialist_r_se"] = -82.0, 1.0
        if planner:
            x["plan_r_avg"], x["plan_r_se"], x["plan_gain_vs_gs_pct"], x["plan_worst_staleness"] = -75.0, 1.0, 25.0, 50
        beats = x["argmax_beats_gs"] and x["sampled_beats_gs"]
        x["passes"] = beats and (abs(r_avg + 82.0) <= 8.2 if spec else True)
        return x

    head = {"card": "none (CPU)", "cpu": "test", "date": "2026-12-24", "commit": "abc", "seed": 0, "episodes": 10,
            "plan_episodes": 10, "plan_seed": 1000, "maps": ["open_room"], "policies": pols}
    maps = {**head, "plans": 1, "planner": True, "planner_plans": 1,
            "rows": [row(p["path"], "open_room", "map", -80.0, True, True) for p in pols]
            + [row(p["path"], "rooms_0000", "plan", -80.0, True) for p in pols]}
    plans = {**head, "maps": [], "plans": 2, "planner": False, "planner_plans": 0,
             "rows": [row(p["path"], "rooms_0000", "plan", -80.0) for p in pols]
             + [row("gen/seed1/policy.pt", "rooms_0001", "plan", -80.0), row("gen/seed2/policy.pt", "rooms_0001", "plan", -99.0)]}
    for name, doc in (("maps", maps), ("plans", plans)):
        (folder / name).mkdir(parents=True)
        (folder / name / "generalist.json").write_text(json.dumps(doc))
    return folder


def test_the_generalist_section_merges_its_results_and_names_what_fails(suite, tmp_path):
    from galopp import generalist
    folder = fake_generalist(tmp_path / "generalist")
    header, rows = generalist.read_results(folder)
    assert len(rows) == 6 and header["plans"] == 2 and header["planner_plans"] == 1
    merged = next(r for r in rows if r["target"] == "rooms_0000" and r["policy"] == "gen/seed2/policy.pt")
    assert merged["plan_r_avg"] == -75.0  # from maps/, the row otherwise plans/'
    verdict, lines = generalist.report_section(folder, lambda p: os.path.relpath(p, tmp_path))
    text = "\n".join(lines)
    assert verdict == "partly met"
    assert "5 of 6 (seed, target) pairs pass; not: seed 2 on rooms_0001." in text
    assert "| open_room | -100 | +25.0% | +18.0% | +20.0% (14.1) | +20.0% (14.1) |" in text
    assert "| 2 | 1/2 | 1/2 | 1/2 | 0.7 / 0.7 | +10.5% / +10.5% |" in text
    assert "The planner on 1 of the plans: mean gain over GS +25.0%; the generalist's argmax on the same plans +20.0%" in text

    # The report: a last section once the figure is there; without it, the report fails.
    out = copy_suite(suite, tmp_path)
    with pytest.raises(report.Missing, match="figure.png"):
        report.build_all(out, tmp_path / "REPORT.md", generalist=folder)
    assert folder / "figure.png" in figures.generalist_figure(folder, folder / "figure")
    text = report.build(out, tmp_path / "REPORT.md", generalist=folder)
    n = len(studies.STUDIES) + 1
    assert f"| {n}. {report.GENERALIST_TITLE} | target partly met |" in text
    assert f"## {n}. {report.GENERALIST_TITLE}" in text and "![generalist](generalist/figure.png)" in text
    assert report.GENERALIST_TITLE not in report.build(out, tmp_path / "REPORT.md", generalist=tmp_path / "none")
