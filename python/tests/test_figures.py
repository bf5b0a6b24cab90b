"""galopp.figures: the learning curves of sweeps and runs (curves) and the staleness guard's
figure (guard) from a sweep's result files."""
import json
from pathlib import Path

import pytest

from galopp import figures

EVALS = "env_steps,train_seconds,policy,episodes,r_avg,r_std,worst_staleness_max,disconnection_pct,eval_seconds\n"
VALIDATION = "env_steps,policy,episodes,r_avg,r_se,worst_return,worst_staleness_max,passed\n"


def run(root: Path, name: str, marks, kept):
    """marks: [(env_steps, validation staleness, marks staleness)]; GS's worst staleness 323 / 317."""
    d = root / "runs" / name
    d.mkdir(parents=True)
    (d / "evals.csv").write_text(EVALS + "0,0,gs,50,-3e6,2e5,317,3,0.1\n" + "".join(
        f"{s},{s / 1e5},galopp,50,-2e6,1e5,{m},0,0.1\n{s},{s / 1e5},galopp-sampled,50,-2e6,1e5,{m},0,0.1\n"
        for s, _, m in marks))
    (d / "validation.csv").write_text(VALIDATION + "0,gs,100,-3e6,2e4,-3.6e6,323,1\n" + "".join(
        f"{s},galopp,100,-2e6,1e4,-2.5e6,{v},{int(v <= 323)}\n" for s, v, _ in marks))
    (d / "best.json").write_text(json.dumps({"env_steps": kept, "validation_seed": 1}) + "\n")


def test_one_panel_per_seed_written_as_png_and_svg(tmp_path):
    run(tmp_path, "guard__s1", [(2_500_000, 400, 400), (5_000_000, 117, 119), (7_500_000, 400, 400)], 5_000_000)
    run(tmp_path, "guard__s2", [(2_500_000, 150, 140), (5_000_000, 100, 90), (7_500_000, 95, 93)], 7_500_000)
    run(tmp_path, "other__s1", [(2_500_000, 400, 400)], 2_500_000)
    out = tmp_path / "fig"
    assert figures.main(["guard", str(tmp_path), "--out", str(out), "--variant", "guard", "--svg"]) == 0
    for ext in ("png", "svg"):
        assert (tmp_path / f"fig.{ext}").stat().st_size > 1000
    svg = (tmp_path / "fig.svg").read_text()
    assert "guard__s1" in svg and "guard__s2" in svg and "other__s1" not in svg


def test_a_sweep_without_validation_rows_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no such folder"):
        figures.main(["guard", str(tmp_path), "--out", str(tmp_path / "fig")])
    (tmp_path / "runs" / "base__s1").mkdir(parents=True)
    (tmp_path / "runs" / "cut__s1").mkdir(parents=True)  # validation rows, but cut before keep_best chose
    (tmp_path / "runs" / "cut__s1" / "validation.csv").write_text(VALIDATION)
    with pytest.raises(SystemExit, match="no run with a validation.csv and a best.json"):
        figures.main(["guard", str(tmp_path), "--out", str(tmp_path / "fig")])


def test_curves_draw_one_panel_per_sweep_and_refuse_a_folder_without_marks(tmp_path):
    for sweep in ("a", "b"):
        for seed in (1, 2):
            run(tmp_path / sweep, f"def__s{seed}", [(2_500_000, 150, 140), (5_000_000, 100, 90)], 5_000_000)
    assert figures.main(["curves", str(tmp_path / "a"), str(tmp_path / "b" / "runs" / "def__s1"),
                         "--out", str(tmp_path / "curves"), "--svg"]) == 0
    svg = (tmp_path / "curves.svg").read_text()
    assert (tmp_path / "curves.png").stat().st_size > 1000
    assert "seed 1 argmax" in svg and "seed 2 sampled" in svg and "def__s1" in svg  # b's run dir: its own panel
    assert figures.main(["curves", str(tmp_path / "a"), "--out", str(tmp_path / "png_only")]) == 0
    assert (tmp_path / "png_only.png").exists() and not (tmp_path / "png_only.svg").exists()
    with pytest.raises(SystemExit, match="no runs with evals.csv under .*nowhere"):
        figures.main(["curves", str(tmp_path / "nowhere"), "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit, match="of variant absent"):
        figures.main(["curves", str(tmp_path / "a"), "--out", str(tmp_path / "x"), "--variant", "absent"])
