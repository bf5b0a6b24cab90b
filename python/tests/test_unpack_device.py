"""scripts/unpack_device.py: a device call's archives into docs/results, without what the tree
does not keep (policies, TensorBoard events, metrics.jsonl, GIFs)."""
import importlib.util
import io
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("unpack_device", ROOT / "scripts" / "unpack_device.py")
unpack_device = importlib.util.module_from_spec(spec)
spec.loader.exec_module(unpack_device)


def archive(path: Path, files: dict[str, bytes]):
    with tarfile.open(path, "w:gz") as tar:
        for name, data in files.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


def device_call(tmp_path: Path) -> Path:
    files_at = tmp_path / "files_at"
    files_at.mkdir()
    archive(files_at / "main_cuda_run.tar.gz", {
        "runs/main_cuda/progress.csv": b"update\n1\n", "runs/main_cuda/policy.pt": b"w",
        "runs/main_cuda/policy_best.pt": b"w", "runs/main_cuda/metrics.jsonl": b"{}\n",
        "runs/main_cuda/events.out.tfevents.1.vm": b"e", "runs/main_cuda/validation.csv": b"env_steps\n"})
    archive(files_at / "report.tar.gz", {
        "report/report_cuda.md": b"# report\n", "report/learning_curve_cuda.png": b"png",
        "report/render_cuda/episode.gif": b"gif", "report/render_cuda/frame_0000.png": b"png"})
    archive(files_at / "logs.tar.gz", {"main_job.log": b"log\n", "build.log": b"log\n"})
    archive(files_at / "sweep_solo_two_room.tar.gz", {
        "solo_two_room/results.jsonl": b"{}\n", "solo_two_room/runs/def__s1/policy.pt": b"w",
        "solo_two_room/runs/def__s1/evals.csv": b"env_steps\n", "solo_two_room.log": b"log\n"})
    archive(files_at / "studies.tar.gz", {"studies/team/results.jsonl": b"{}\n",
                                          "studies/baselines/runs/open_room__s1/policy.pt": b"w",
                                          "studies/baselines/runs/open_room__s1/metrics.jsonl": b"{}\n"})
    return files_at


def test_keeps_what_the_tree_keeps_and_drops_the_rest(tmp_path):
    results = tmp_path / "results"
    (results / "studies" / "team").mkdir(parents=True)
    (results / "studies" / "team" / "table.csv").write_text("old table\n")  # merged over, not removed
    written = unpack_device.unpack(device_call(tmp_path), "h100_s33", results)
    main = results / "main_cuda_h100_s33"
    assert (main / "runs/main_cuda/progress.csv").read_text() == "update\n1\n"
    assert (main / "runs/main_cuda/validation.csv").exists()
    for dropped in ("policy.pt", "policy_best.pt", "metrics.jsonl", "events.out.tfevents.1.vm"):
        assert not (main / "runs/main_cuda" / dropped).exists(), dropped
    assert (main / "report/report_cuda.md").exists() and (main / "report/render_cuda/frame_0000.png").exists()
    assert not (main / "report/render_cuda/episode.gif").exists()
    assert (main / "main_job.log").exists() and (main / "build.log").exists()
    sweep = results / "h100_s33" / "solo_two_room"
    assert (sweep / "results.jsonl").exists() and (sweep / "runs/def__s1/evals.csv").exists()
    assert not (sweep / "runs/def__s1/policy.pt").exists()
    assert (results / "h100_s33" / "solo_two_room.log").exists()
    assert (results / "studies/team/results.jsonl").exists()
    # The studies' archive holds only the weights the trajectories study renders: kept.
    assert (results / "studies/baselines/runs/open_room__s1/policy.pt").exists()
    assert not (results / "studies/baselines/runs/open_room__s1/metrics.jsonl").exists()
    assert (results / "studies/team/table.csv").read_text() == "old table\n"
    assert "sweep solo_two_room" in written
    assert not (results / "report_cuda.md").exists()  # only with top


def test_top_makes_it_the_latest_main_job(tmp_path):
    results = tmp_path / "results"
    (results / "render_cuda").mkdir(parents=True)
    (results / "render_cuda" / "frame_0999.png").write_text("the last main job's frame")
    unpack_device.unpack(device_call(tmp_path), "x", results, top=True)
    assert (results / "report_cuda.md").read_text() == "# report\n"
    assert (results / "learning_curve_cuda.png").exists()
    assert (results / "render_cuda" / "frame_0000.png").exists()
    assert not (results / "render_cuda" / "frame_0999.png").exists()  # replaced, not mixed
    assert not (results / "render_cuda" / "episode.gif").exists()


def test_refuses_unsafe_paths_and_an_empty_call(tmp_path):
    files_at = tmp_path / "files_at"
    files_at.mkdir()
    with pytest.raises(SystemExit, match="nothing to unpack"):
        unpack_device.unpack(files_at, "x", tmp_path / "results")
    archive(files_at / "studies.tar.gz", {"../outside.txt": b"x"})
    with pytest.raises(SystemExit, match="unsafe path"):
        unpack_device.unpack(files_at, "x", tmp_path / "results")
    assert not (tmp_path / "outside.txt").exists()
