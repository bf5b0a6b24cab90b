"""galopp.generalist: a tiny policy trained on 15 x 15 floor plans (the CLI, CPU), evaluated
zero-shot on small_room (15 x 15, the plans' size) and on plans of an unseen seed, with a
specialist trained on small_room; the rows checked against evaluate and recomputed; the
refusals (exit 2) of a missing policy, a bad --set and a plan seed that is the training seed.

Needs the galopp binary (GALOPP_BIN, default build/galopp) with galopp-maps beside it, and the
extension (PYTHONPATH=build/python); each test skips with its reason.
"""
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("GALOPP_BIN", ROOT / "build" / "galopp"))
MAPS_TOOL = BINARY.with_name("galopp-maps")
needs_binary = pytest.mark.skipif(not (BINARY.exists() and MAPS_TOOL.exists()),
                                  reason=f"{BINARY} or {MAPS_TOOL} not built")

# Plans of 15 x 15: rooms of sides 2..5 off a corridor of 1 (the generator needs sides >=
# 2 room_side_min + corridor_width + 2 = 7); the team of 2 with l = 5 (the ConvNet's least).
PLAN_KEYS = ["random_height=15", "random_width=15", "room_side_min=2", "room_side_max=5", "door_width=1",
             "corridor_width=1"]
TEAM = ["num_agents=2", "num_anchors=1", "sensing_range=5", "comm_range=8", "episode_length=20"]
TINY_TRAIN = ["num_envs=4", "rollout_steps=10", "total_env_steps=160", "hidden1=16", "hidden2=16", "device=cpu",
              "num_threads=1", "eval_every=0", "keep_best=false", "tensorboard=off", "checkpoint_every_episodes=0"]


def extension():
    try:
        import galopp
        galopp.EnvConfig  # noqa: B018 (imports the extension)
    except ImportError as e:
        pytest.skip(f"galopp extension not importable (PYTHONPATH=build/python): {e}")
    return galopp


def train(run_dir: Path, sets: list[str]) -> Path:
    cmd = [str(BINARY), "train", "--quiet", "--no-eval"]
    for kv in sets + TINY_TRAIN + [f"run_dir={run_dir}"]:
        cmd += ["--set", kv]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr
    return run_dir / "policy.pt"


def generalist(*args):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), GALOPP_BIN=str(BINARY), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "galopp.generalist", "--threads", "1", "--quiet", *args],
                          capture_output=True, text=True, timeout=300, env=env)


@pytest.fixture(scope="module")
def policies(tmp_path_factory):
    if not (BINARY.exists() and MAPS_TOOL.exists()):
        pytest.skip(f"{BINARY} or {MAPS_TOOL} not built")
    extension()
    root = tmp_path_factory.mktemp("generalist")
    # The plans differ in free cells: the default reward scale (1 / free cells) is refused.
    gen = train(root / "gen", ["map=rooms", *PLAN_KEYS, *TEAM, "reward_scale=0.006"])
    spec = train(root / "spec", ["map=small_room", *TEAM])
    return root, gen, spec


def z_of(a_avg, a_se, b_avg, b_se):
    se = math.hypot(a_se, b_se)
    d = a_avg - b_avg
    return d / se if se > 0 else (math.inf if d > 0 else -math.inf if d < 0 else 0.0)


@needs_binary
def test_rows_per_target_match_evaluate_and_their_flags_their_numbers(policies):
    root, gen, spec = policies
    out = root / "eval"
    r = generalist("--policy", str(gen), "--specialist", f"small_room={spec}", "--out", str(out),
                   "--maps", "small_room", "--plans", "3", "--plan-seed", "1000", "--episodes", "2",
                   "--plan-episodes", "2")
    assert r.returncode == 0, r.stderr
    with open(out / "generalist.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    doc = json.loads((out / "generalist.json").read_text())
    assert [x["target"] for x in rows] == ["small_room", "rooms_0000", "rooms_0001", "rooms_0002"]
    assert [x["target"] for x in doc["rows"]] == [x["target"] for x in rows]
    assert [x["kind"] for x in rows] == ["map", "plan", "plan", "plan"]
    for key in ("card", "cpu", "date", "commit"):
        assert doc[key], key
    assert doc["policies"][0]["train_seed"] == 1 and doc["policies"][0]["plans_in_training_pool"] == 0

    for x in doc["rows"]:
        assert (x["height"], x["width"]) == (15, 15)
        assert x["episodes"] == 2
        for p in ("gs", "argmax", "sampled"):
            assert math.isfinite(x[f"{p}_r_avg"]) and x[f"{p}_r_avg"] < 0, (x["target"], p)
            assert math.isfinite(x[f"{p}_r_se"]) and x[f"{p}_r_se"] >= 0, (x["target"], p)
            assert 0 <= x[f"{p}_worst_staleness"] <= 400
        for p in ("argmax", "sampled"):
            z = z_of(x[f"{p}_r_avg"], x[f"{p}_r_se"], x["gs_r_avg"], x["gs_r_se"])
            assert x[f"{p}_z_vs_gs"] == pytest.approx(z), (x["target"], p)
            assert x[f"{p}_beats_gs"] == (z >= 3)
            assert x[f"{p}_gain_vs_gs_pct"] == pytest.approx(100 * (1 - x[f"{p}_r_avg"] / x["gs_r_avg"]))
        both = x["argmax_beats_gs"] and x["sampled_beats_gs"]
        if x["kind"] == "plan":
            assert x["specialist_r_avg"] is None and x["argmax_within_specialist"] is None
            assert x["passes"] == both
        else:
            s = x["specialist_r_avg"]
            assert math.isfinite(s) and x["specialist"] == str(spec)
            for p in ("argmax", "sampled"):
                assert x[f"{p}_within_specialist"] == (abs(x[f"{p}_r_avg"] - s) <= 0.10 * abs(s))
            assert x["passes"] == (both and x["argmax_within_specialist"] and x["sampled_within_specialist"])
    # The CSV holds the JSON's numbers.
    for c, j in zip(rows, doc["rows"]):
        assert float(c["argmax_z_vs_gs"]) == pytest.approx(j["argmax_z_vs_gs"])
        assert c["passes"] == str(j["passes"])

    # The team is the policy's record, the map the target's: GS, argmax and the specialist are
    # evaluate's on the same episodes (env seed 0).
    galopp = extension()
    cfg = galopp.EnvConfig.from_dict(dict(kv.split("=") for kv in ["map=small_room", *TEAM]))
    small = doc["rows"][0]
    assert galopp.evaluate(cfg, "gs", episodes=2, seed=0, num_threads=1)["episode_return"][0] == small["gs_r_avg"]
    argmax = galopp.evaluate(cfg, galopp.load_policy(str(gen)), episodes=2, seed=0, num_threads=1,
                             allow_config_mismatch=True)
    assert argmax["episode_return"][0] == small["argmax_r_avg"]
    assert argmax["episode_return"][1] / math.sqrt(2) == pytest.approx(small["argmax_r_se"])
    specialist = galopp.evaluate(cfg, galopp.load_policy(str(spec)), episodes=2, seed=0, num_threads=1)
    assert specialist["episode_return"][0] == small["specialist_r_avg"]

    # The plans: written, 15 x 15, all different, and not the training seed's plans.
    texts = [(out / "plans" / f"rooms_{i:04d}.txt").read_text() for i in range(3)]
    assert len(set(texts)) == 3
    for t in texts:
        lines = t.splitlines()
        assert len(lines) == 15 and all(len(ln) == 15 and set(ln) <= {"#", "."} for ln in lines)
        assert "#" in t
    train_pool = root / "train_pool"
    cmd = [str(MAPS_TOOL), "--seed", "1", "--count", "3", "--out", str(train_pool), "--set", "map=rooms"]
    for kv in PLAN_KEYS:
        cmd += ["--set", kv]
    subprocess.run(cmd, check=True, capture_output=True)
    assert not set(texts) & {(train_pool / f"rooms_{i:04d}.txt").read_text() for i in range(3)}

    summary = (out / "summary.md").read_text()
    passing = sum(1 for x in doc["rows"] if x["kind"] == "plan" and x["passes"])
    assert str(gen) in summary and "| 3 | " in summary and f"| {passing}/3 |" in summary
    assert "| small_room |" in summary


@needs_binary
def test_the_planner_plays_the_maps_and_the_first_plans_on_the_same_episodes(policies):
    root, gen, _ = policies
    out = root / "eval_planner"
    r = generalist("--policy", str(gen), "--out", str(out), "--maps", "small_room", "--plans", "3",
                   "--episodes", "2", "--plan-episodes", "2", "--planner", "--planner-plans", "1")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "generalist.json").read_text())
    assert doc["planner"] is True and doc["planner_plans"] == 1
    planned = [x["target"] for x in doc["rows"] if x["plan_r_avg"] is not None]
    assert planned == ["small_room", "rooms_0000"]
    galopp = extension()
    cfg = galopp.EnvConfig.from_dict(dict(kv.split("=") for kv in ["map=small_room", *TEAM]))
    plan = galopp.evaluate(cfg, "plan", episodes=2, seed=0, num_threads=1)
    small = doc["rows"][0]
    assert plan["episode_return"][0] == small["plan_r_avg"]
    assert small["plan_gain_vs_gs_pct"] == pytest.approx(100 * (1 - small["plan_r_avg"] / small["gs_r_avg"]))
    summary = (out / "summary.md").read_text()
    assert "planner R_avg (se)" in summary and "The planner on the first 1 plans" in summary


@needs_binary
def test_specialists_of_a_run_table_are_their_mean_and_judge_the_map(policies):
    root, gen, _ = policies
    table = root / "runs.csv"
    table.write_text("sweep,map,variant,seed,status,argmax_r_avg,argmax_r_std,argmax_worst_staleness\n"
                     "s,small_room,def,1,ok,-1000,30,12\ns,small_room,def,2,ok,-1200,40,15\n"
                     "s,small_room,def,3,failed,-1,1,1\ns,other,def,1,ok,-5,1,1\n")
    out = root / "eval_runs"
    r = generalist("--policy", str(gen), "--specialist-runs", f"small_room={table}", "--out", str(out),
                   "--maps", "small_room", "--plans", "0", "--episodes", "2")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "generalist.json").read_text())
    row = doc["rows"][0]
    assert row["specialist_r_avg"] == -1100 and row["specialist_worst_staleness"] == 15
    assert row["specialist_r_se"] == pytest.approx(math.sqrt((30 ** 2 + 40 ** 2) / 2) / 2)
    for p in ("argmax", "sampled"):
        assert row[f"{p}_within_specialist"] == (abs(row[f"{p}_r_avg"] + 1100) <= 110)
    assert doc["specialists"]["small_room"]["r_avg"] == -1100
    r = generalist("--policy", str(gen), "--specialist-runs", f"nosuch={table}", "--out", str(out), "--plans", "0")
    assert r.returncode == 2 and "not one of --maps" in r.stderr


@needs_binary
def test_a_missing_policy_a_bad_set_and_the_training_seed_are_refused(policies, tmp_path, capsys, monkeypatch):
    root, gen, _ = policies
    missing = tmp_path / "no_run" / "policy.pt"
    r = generalist("--policy", str(gen), "--policy", str(missing), "--out", str(tmp_path / "a"), "--plans", "1")
    assert r.returncode == 2 and str(missing) in r.stderr, r.stderr
    assert not (tmp_path / "a").exists()  # refused before anything is written

    # The others in this process (the extension is loaded once).
    from galopp import generalist as module
    monkeypatch.setenv("GALOPP_BIN", str(BINARY))

    def refused(*args) -> str:
        capsys.readouterr()
        assert module.main(["--threads", "1", "--quiet", "--policy", str(gen), *args]) == 2
        return capsys.readouterr().err

    err = refused("--out", str(tmp_path / "b"), "--maps", "small_room", "--plans", "0", "--set", "sensing_radius=5")
    assert "'sensing_radius' is not an env key" in err, err
    err = refused("--out", str(tmp_path / "c"), "--maps", "small_room", "--plans", "0", "--set", "num_agents=many")
    assert "num_agents" in err and "many" in err, err
    # Seed 1 is the policy's training seed (its run's config.yaml): its plans are the training pool's.
    err = refused("--out", str(tmp_path / "d"), "--maps", "", "--plans", "2", "--plan-seed", "1")
    assert "training seed" in err and str(gen) in err, err
    assert not (tmp_path / "d").exists()
    # A specialist of another map.
    err = refused("--out", str(tmp_path / "e"), "--maps", "small_room", "--plans", "0",
                  "--specialist", f"small_room={gen}")
    assert "trained on map rooms, not small_room" in err, err
