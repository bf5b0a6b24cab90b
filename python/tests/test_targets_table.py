"""scripts/targets_table.py: issue 15's targets per run, from sweep result rows."""
import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("targets_table", ROOT / "scripts" / "targets_table.py")
targets_table = importlib.util.module_from_spec(spec)
spec.loader.exec_module(targets_table)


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
    text, misses = targets_table.table([f"quick={sweep}:def"], limit_s=300)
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
    text, misses = targets_table.table([f"q={sweep}"], None)
    assert len([x for x in text.splitlines() if x.startswith("| q")]) == 1 and misses == 0


def test_a_missing_sweep_or_variant_fails_with_its_name(tmp_path):
    with pytest.raises(SystemExit, match="nowhere"):
        targets_table.table([f"x={tmp_path / 'nowhere'}"], None)
    sweep = write(tmp_path, [row(1)])
    with pytest.raises(SystemExit, match="no finished run of absent"):
        targets_table.table([f"x={sweep}:absent"], None)
