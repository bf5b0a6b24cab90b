"""scripts/marks_budget.py: issue 15's targets 1 and 2 read off each evaluation mark."""
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("marks_budget", ROOT / "scripts" / "marks_budget.py")
marks_budget = importlib.util.module_from_spec(spec)
spec.loader.exec_module(marks_budget)

HEADER = "env_steps,train_seconds,policy,episodes,r_avg,r_std,worst_staleness_max,disconnection_pct,eval_seconds\n"


def run(root: Path, name: str, marks):
    """marks: [(env_steps, seconds, argmax (r_avg, staleness), sampled (r_avg, staleness))]; GS -100 +- 10, 49."""
    d = root / "runs" / name
    d.mkdir(parents=True)
    lines = ["0,0,gs,50,-100,10,49,0,0.1\n"]
    for steps, secs, (ra, wa), (rs, ws) in marks:
        lines.append(f"{int(steps)},{secs},galopp,50,{ra},10,{wa},0,0.1\n")
        lines.append(f"{int(steps)},{secs},galopp-sampled,50,{rs},10,{ws},0,0.1\n")
    (d / "evals.csv").write_text(HEADER + "".join(lines))


def rows(text):
    return [[c.strip() for c in x.split("|")[1:-1]] for x in text.splitlines() if x.startswith("| m ")]


def test_each_mark_counts_the_runs_that_meet_targets_1_and_2(tmp_path):
    # SE of the difference: sqrt(2 * 100 / 50) = 2, so z >= 3 needs a gain of 6.
    run(tmp_path, "v__s1", [(1e6, 5, (-95, 40), (-80, 40)), (2e6, 10, (-80, 40), (-80, 40))])
    run(tmp_path, "v__s2", [(1e6, 7, (-80, 50), (-80, 40)), (2e6, 12, (-80, 49), (-95, 40))])
    run(tmp_path, "w__s1", [(1e6, 9, (-200, 400), (-200, 400))])  # another variant: left out
    first, second = rows(marks_budget.table([f"m={tmp_path}"], "v"))
    assert first[1:8] == ["1M", "6", "2", "1/2", "2/2", "1/2", "0/2"]  # s1 argmax z 2.5; s2 staleness 50 > 49
    assert second[1:8] == ["2M", "11", "2", "2/2", "1/2", "2/2", "1/2"]  # s2 sampled z 2.5
    assert first[8] == "+5.0..+20.0"


def test_a_mark_missing_from_one_run_is_left_out_and_no_run_fails_by_name(tmp_path):
    run(tmp_path, "v__s1", [(1000, 5, (-80, 40), (-80, 40)), (2000, 10, (-80, 40), (-80, 40))])
    run(tmp_path, "v__s2", [(1000, 5, (-80, 40), (-80, 40))])
    assert len(rows(marks_budget.table([f"m={tmp_path}"]))) == 1
    with pytest.raises(SystemExit, match="no runs with evals.csv"):
        marks_budget.table([f"m={tmp_path}"], "absent")
