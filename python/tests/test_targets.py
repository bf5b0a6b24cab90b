"""galopp.targets: issue 15's targets per run from sweep result rows (table), and targets 1
and 2 read off each evaluation mark (marks)."""
import json
from pathlib import Path

import pytest

from galopp import targets

def row(seed, za=10.0, zs=10.0, worst_return=-120.0, worst_staleness=40.0, variant="def", train_seconds=100.0):
    return {"variant": variant, "seed": seed, "status": "ok", "train_seconds": train_seconds,
            "galopp_z_vs_gs": za, "galopp-sampled_z_vs_gs": zs, "galopp_gain_vs_gs_pct": 20.0,
            "galopp-sampled_gain_vs_gs_pct": 19.0, "gs_r_avg": -100.0, "galopp_worst_return": worst_return,
            "galopp_worst_staleness": worst_staleness, "gs_worst_staleness": 49.0,
            "galopp_pass_gs_env_steps": 64000, "galopp_pass_gs_train_seconds": 30.0,
            "galopp-sampled_pass_gs_env_steps": None, "galopp-sampled_pass_gs_train_seconds": None}


def write(tmp_path, rows):
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return tmp_path


def test_each_target_is_checked_per_run(tmp_path):
    sweep = write(tmp_path, [row(1), row(2, zs=2.9), row(3, worst_return=-151.0), row(4, worst_staleness=50.0),
                             row(5, train_seconds=301.0), row(6, variant="other", za=0.0)])
    text, misses = targets.table([f"quick={sweep}:def"], limit_s=300)
    lines = [x for x in text.splitlines() if x.startswith("| quick")]
    assert [x.split(" | ")[1] for x in lines] == ["1", "2", "3", "4", "5"]  # variant "other" left out
    assert "**no**" not in lines[0] and "(over)" not in lines[0]
    assert lines[1].split(" | ")[4] == "**no**"          # sampled z 2.9 < 3: target 1
    assert lines[2].split(" | ")[7] == "**no**"          # an episode worse than 1.5 x GS: target 2
    assert lines[3].split(" | ")[7] == "**no**"          # staleness 50 > GS's 49: target 2
    assert "(over)" in lines[4]
    assert misses == 4
    assert "64000" not in text and "0.06M, 30 s" in lines[0] and lines[0].endswith("| - |")


def test_a_resumed_run_counts_once(tmp_path):
    failed = dict(row(1), status="failed")
    sweep = write(tmp_path, [failed, row(1, zs=2.0), row(1)])
    text, misses = targets.table([f"q={sweep}"], None)
    assert len([x for x in text.splitlines() if x.startswith("| q")]) == 1 and misses == 0


def test_a_missing_sweep_or_variant_fails_with_its_name(tmp_path):
    with pytest.raises(SystemExit, match="nowhere"):
        targets.table([f"x={tmp_path / 'nowhere'}"], None)
    sweep = write(tmp_path, [row(1)])
    with pytest.raises(SystemExit, match="no finished run of absent"):
        targets.table([f"x={sweep}:absent"], None)


HEADER = "env_steps,train_seconds,policy,episodes,r_avg,r_std,worst_staleness_max,disconnection_pct,eval_seconds\n"


def marks_run(root: Path, name: str, marks):
    """marks: [(env_steps, seconds, argmax (r_avg, staleness), sampled (r_avg, staleness))]; GS -100 +- 10, 49."""
    d = root / "runs" / name
    d.mkdir(parents=True)
    lines = ["0,0,gs,50,-100,10,49,0,0.1\n"]
    for steps, secs, (ra, wa), (rs, ws) in marks:
        lines.append(f"{int(steps)},{secs},galopp,50,{ra},10,{wa},0,0.1\n")
        lines.append(f"{int(steps)},{secs},galopp-sampled,50,{rs},10,{ws},0,0.1\n")
    (d / "evals.csv").write_text(HEADER + "".join(lines))


def mark_rows(text):
    return [[c.strip() for c in x.split("|")[1:-1]] for x in text.splitlines() if x.startswith("| m ")]


def test_each_mark_counts_the_runs_that_meet_targets_1_and_2(tmp_path):
    # SE of the difference: sqrt(2 * 100 / 50) = 2, so z >= 3 needs a gain of 6.
    marks_run(tmp_path, "v__s1", [(1e6, 5, (-95, 40), (-80, 40)), (2e6, 10, (-80, 40), (-80, 40))])
    marks_run(tmp_path, "v__s2", [(1e6, 7, (-80, 50), (-80, 40)), (2e6, 12, (-80, 49), (-95, 40))])
    marks_run(tmp_path, "w__s1", [(1e6, 9, (-200, 400), (-200, 400))])  # another variant: left out
    first, second = mark_rows(targets.marks_table([f"m={tmp_path}"], "v"))
    assert first[1:8] == ["1M", "6", "2", "1/2", "2/2", "1/2", "0/2"]  # s1 argmax z 2.5; s2 staleness 50 > 49
    assert second[1:8] == ["2M", "11", "2", "2/2", "1/2", "2/2", "1/2"]  # s2 sampled z 2.5
    assert first[8] == "+5.0..+20.0"


def test_a_mark_missing_from_one_run_is_left_out_and_no_run_fails_by_name(tmp_path):
    marks_run(tmp_path, "v__s1", [(1000, 5, (-80, 40), (-80, 40)), (2000, 10, (-80, 40), (-80, 40))])
    marks_run(tmp_path, "v__s2", [(1000, 5, (-80, 40), (-80, 40))])
    assert len(mark_rows(targets.marks_table([f"m={tmp_path}"]))) == 1
    with pytest.raises(SystemExit, match="no runs with evals.csv"):
        targets.marks_table([f"m={tmp_path}"], "absent")
