"""galopp.sweep: a grid of tiny CPU runs, one row per run, resume, a failing run alone."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("GALOPP_BIN", ROOT / "build" / "galopp"))
# The package from the source tree: galopp.sweep needs neither torch nor the extension.
PACKAGE_ENV = dict(os.environ, PYTHONPATH=str(ROOT / "python"))
needs_binary = pytest.mark.skipif(not BINARY.exists(), reason=f"{BINARY} not built")

TINY = ["--set", "total_env_steps=3200", "--set", "num_envs=32", "--set", "rollout_steps=50",
        "--set", "eval_episodes=4", "--set", "eval_every=1600", "--set", "eval_mark_episodes=2",
        "--set", "num_threads=1", "--set", "checkpoint_every_episodes=0"]


def sweep(out, *args):
    cmd = [sys.executable, "-m", "galopp.sweep", "--config", str(ROOT / "configs" / "quick.yaml"),
           "--out", str(out), "--galopp", str(BINARY), "--quiet", *TINY, *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=PACKAGE_ENV)


def rows(out):
    return [json.loads(l) for l in (out / "results.jsonl").read_text().splitlines() if l.strip()]


@needs_binary
def test_grid_writes_every_row_and_resume_skips_finished_runs(tmp_path):
    out = tmp_path / "sw"
    r = sweep(out, "--grid", "epochs=1,2", "--grid", "minibatches=1,2", "--parallel", "2")
    assert r.returncode == 0, r.stderr
    got = rows(out)
    assert sorted(x["variant"] for x in got) == ["epochs1_minibatches1", "epochs1_minibatches2",
                                                 "epochs2_minibatches1", "epochs2_minibatches2"]
    for x in got:
        assert x["status"] == "ok"
        assert x["env_steps"] == 3200
        assert "epochs=" in x["overrides"] and "minibatches=" in x["overrides"]
        for p in ("galopp", "galopp-sampled", "gs", "rs", "rsec"):
            assert x[f"{p}_r_avg"] < 0
        # The marks: GS once, then argmax and sampled at 1600 and 3200 env-steps.
        with open(Path(x["run_dir"]) / "evals.csv") as f:
            marks = list(csv.DictReader(f))
        assert [(m["env_steps"], m["policy"]) for m in marks] == [
            ("0", "gs"), ("1600", "galopp"), ("1600", "galopp-sampled"), ("3200", "galopp"), ("3200", "galopp-sampled")]
        cfg = (Path(x["run_dir"]) / "config.yaml").read_text()
        assert f"seed: {x['seed']}" in cfg
    with open(out / "results.csv") as f:
        assert len(list(csv.DictReader(f))) == 4
    assert "epochs2_minibatches2" in (out / "summary.md").read_text()
    # Resume: nothing is run again, the rows stay.
    stamps = {x["variant"]: (Path(x["run_dir"]) / "eval.json").stat().st_mtime_ns for x in got}
    r2 = sweep(out, "--grid", "epochs=1,2", "--grid", "minibatches=1,2", "--parallel", "2")
    assert r2.returncode == 0, r2.stderr
    assert len(rows(out)) == 4
    for x in rows(out):
        assert (Path(x["run_dir"]) / "eval.json").stat().st_mtime_ns == stamps[x["variant"]]


@needs_binary
def test_an_invalid_config_fails_alone_with_its_message(tmp_path):
    out = tmp_path / "sw"
    r = sweep(out, "--variant", "good=epochs=1", "--variant", "bad=epochs=0", "--seeds", "1,2", "--parallel", "2")
    assert r.returncode == 1  # some run failed
    got = {(x["variant"], x["seed"]): x for x in rows(out)}
    assert set(got) == {("good", 1), ("good", 2), ("bad", 1), ("bad", 2)}
    for seed in (1, 2):
        assert got[("good", seed)]["status"] == "ok"
        assert got[("bad", seed)]["status"] == "failed"
        assert "epochs" in got[("bad", seed)]["error"] and "0" in got[("bad", seed)]["error"]
    # Other seeds give other runs.
    assert got[("good", 1)]["galopp-sampled_r_avg"] != got[("good", 2)]["galopp-sampled_r_avg"]


@needs_binary
def test_worst_episodes_reads_the_evaluations_episodes(tmp_path):
    """galopp.worst_episodes replays the evaluation's episodes: its mean R_avg and worst
    staleness per policy are the run's eval.json's (argmax, sampled and GS)."""
    run = tmp_path / "run"
    train = [str(BINARY), "train", "--config", str(ROOT / "configs" / "quick.yaml"), "--quiet",
             *TINY, "--set", "eval_every=0", "--set", "keep_best=false", "--set", "tensorboard=off",
             "--set", f"run_dir={run}"]  # the last --set wins
    r = subprocess.run(train, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    evals = {x["policy"]: x for x in json.loads((run / "eval.json").read_text())["results"]}
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))  # the extension, as this test process has it
    try:
        from galopp import _galopp  # noqa: F401
    except ImportError as e:
        pytest.skip(f"the galopp extension is not importable (PYTHONPATH=build/python): {e}")
    for sampled, name in ((False, "galopp"), (True, "galopp-sampled")):
        cmd = [sys.executable, "-m", "galopp.worst_episodes", str(run), "--episodes", "4", "--staleness"]
        r = subprocess.run(cmd + (["--sampled"] if sampled else []), capture_output=True, text=True, timeout=600,
                           env=env)
        assert r.returncode == 0, r.stderr
        blocks = r.stdout.split("galopp: ")
        assert len(blocks) == 2, r.stdout
        for block, policy in ((blocks[0], "gs"), (blocks[1], name)):
            mean = float(block.split("mean R_avg ")[1].split(";")[0])
            worst = float(block.split("worst staleness over episodes: ")[1].split(";")[0])
            assert mean == pytest.approx(evals[policy]["episode_return"]["mean"], rel=1e-5), (policy, r.stdout)
            assert worst == evals[policy]["worst_staleness_max"], (policy, r.stdout)


@needs_binary
def test_seeds_take_commas_or_spaces_and_anything_else_fails_with_the_form(tmp_path):
    # '--seeds "2 3"' once died on a traceback: now read as 2,3, and a bad list is refused before
    # a run starts, with the form it takes.
    bad = sweep(tmp_path / "bad", "--seeds", "2,x")
    assert bad.returncode == 2 and "seeds are comma-separated integers, e.g. 1,2,3 (got '2,x')" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "bad").exists()
    empty = sweep(tmp_path / "empty", "--seeds", ",")
    assert empty.returncode == 2 and "no seed in ','" in empty.stderr
    spaced = sweep(tmp_path / "spaced", "--seeds", "2 3")
    assert spaced.returncode == 0, spaced.stderr
    assert sorted(r["seed"] for r in rows(tmp_path / "spaced")) == [2, 3]


def test_the_binary_is_the_option_else_galopp_bin_else_the_build_and_a_missing_one_is_named(tmp_path, monkeypatch):
    from galopp import sweep as sweep_mod
    fake = tmp_path / "galopp"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    monkeypatch.setenv("GALOPP_BIN", str(tmp_path / "nowhere"))
    assert sweep_mod.find_binary(str(fake)) == str(fake)
    with pytest.raises(SystemExit, match="GALOPP_BIN=.*nowhere: no such file"):
        sweep_mod.find_binary()
    monkeypatch.setenv("GALOPP_BIN", str(fake))
    assert sweep_mod.find_binary() == str(fake)
    with pytest.raises(SystemExit, match="--galopp .*absent: no such file"):
        sweep_mod.find_binary(str(tmp_path / "absent"))
    monkeypatch.delenv("GALOPP_BIN")
    monkeypatch.setattr(sweep_mod, "ROOT", tmp_path / "repo")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(SystemExit, match="no galopp binary.*repo/build/galopp"):
        sweep_mod.find_binary()
    (tmp_path / "build").mkdir()
    fake.rename(tmp_path / "build" / "galopp")
    assert sweep_mod.find_binary() == str(tmp_path / "build" / "galopp")  # the working directory's build


@needs_binary
def test_stack_seeds_trains_a_variants_seeds_in_one_process_with_a_row_each(tmp_path):
    out = tmp_path / "st"
    r = sweep(out, "--variant", "base=", "--variant", "e1=epochs=1", "--seeds", "1,2", "--stack-seeds")
    assert r.returncode == 0, r.stderr
    got = rows(out)
    assert sorted((x["variant"], x["seed"]) for x in got) == [("base", 1), ("base", 2), ("e1", 1), ("e1", 2)]
    for x in got:
        assert x["status"] == "ok", x
        assert x["env_steps"] == 3200
        assert f"seed: {x['seed']}" in (Path(x["run_dir"]) / "config.yaml").read_text()
    # One process per variant: its stderr, in the first seed's run dir, names both runs.
    err = (out / "runs" / "base__s1" / "stderr.txt").read_text()
    assert "train: 2 runs done" in err, err
    assert not (out / "runs" / "base__s2" / "stderr.txt").exists()
    # The seeds learn apart: their policies differ.
    a = (out / "runs" / "base__s1" / "policy.pt").read_bytes()
    assert a != (out / "runs" / "base__s2" / "policy.pt").read_bytes()
