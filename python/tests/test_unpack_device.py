"""scripts/unpack_device.py: a device call's archives into docs/results, without what the tree
does not keep (policies, TensorBoard events, metrics.jsonl, GIFs)."""
import importlib.util
import io
import os
import subprocess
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


BINARY = ROOT / "build" / "galopp"
TINY = ["total_env_steps=400", "num_envs=8", "rollout_steps=25", "epochs=1", "minibatches=2", "episode_length=50",
        "eval_episodes=4", "eval_every=200", "eval_mark_episodes=2", "validation_episodes=2",
        "checkpoint_every_episodes=0", "num_threads=1"]


def module_built() -> bool:
    return any((ROOT / "build" / "python" / "galopp").glob("_galopp*.so"))


@pytest.mark.skipif(not BINARY.exists() or not module_built(), reason="build/galopp and the Python module not built")
def test_render_draws_here_the_episode_a_call_without_the_python_module_could_not(tmp_path):
    # A real (tiny) run, packed as scripts/gpu_first_call.sh packs the main job's, and a report
    # without render_cuda/, as CARRY=1 writes it.
    run = tmp_path / "device" / "runs" / "main_cuda"
    args = [a for kv in TINY + [f"run_dir={run}"] for a in ("--set", kv)]
    r = subprocess.run([str(BINARY), "train", "--config", str(ROOT / "configs" / "quick.yaml"), *args],
                       capture_output=True, text=True, timeout=300, env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr[-2000:]
    files_at = tmp_path / "files_at"
    files_at.mkdir()
    with tarfile.open(files_at / "main_cuda_run.tar.gz", "w:gz") as tar:
        tar.add(run, arcname="runs/main_cuda")
    archive(files_at / "report.tar.gz", {"report/report_cuda.md": b"# galopp report\n"})
    results = tmp_path / "results"
    written = unpack_device.unpack(files_at, "h100_s33", results, top=True, render_build=ROOT / "build")
    report = results / "main_cuda_h100_s33" / "report"
    drawn = {p.name for p in written["render drawn here"]}
    assert {"trajectory.png", "episode.json"} <= drawn and any(n.startswith("frame_") for n in drawn)
    assert not list((report / "render_cuda").glob("*.gif"))
    md = (report / "report_cuda.md").read_text()
    assert md.startswith("# galopp report\n") and "## Render" in md and unpack_device.RENDER_NOTE in md
    frame = md.split("![last frame](render_cuda/")[1].split(")")[0]
    assert (report / "render_cuda" / frame).exists()
    # --top carries the render to the main job's place, and the weights stay out of the tree.
    assert (results / "render_cuda" / "trajectory.png").exists()
    assert (results / "report_cuda.md").read_text() == md
    assert not list(results.rglob("*.pt"))
    # A second unpack writes the same report (the archive's report again, with the render drawn again).
    unpack_device.unpack(files_at, "h100_s33", results, render_build=ROOT / "build")
    assert (report / "report_cuda.md").read_text() == md


def test_render_leaves_a_report_that_has_its_render(tmp_path):
    results = tmp_path / "results"
    files_at = device_call(tmp_path)
    md = b"# report\n\n![last frame](render_cuda/frame_0000.png)\n"
    archive(files_at / "report.tar.gz", {"report/report_cuda.md": md, "report/render_cuda/frame_0000.png": b"png"})
    written = unpack_device.unpack(files_at, "h100_s33", results, render_build=tmp_path / "no_build")
    assert "render drawn here" not in written
    assert (results / "main_cuda_h100_s33" / "report" / "report_cuda.md").read_bytes() == md


def test_a_failed_render_warns_and_the_rest_is_unpacked(tmp_path, capsys):
    files_at = device_call(tmp_path)  # its policy.pt is not a policy
    archive(files_at / "report.tar.gz", {"report/report_cuda.md": b"# report\n"})
    results = tmp_path / "results"
    written = unpack_device.unpack(files_at, "h100_s33", results, render_build=tmp_path / "no_build")
    assert "render drawn here" not in written and "the render failed" in capsys.readouterr().err
    assert (results / "main_cuda_h100_s33" / "main_job.log").exists() and "studies" in written
    assert (results / "main_cuda_h100_s33" / "report" / "report_cuda.md").read_text() == "# report\n"


def test_a_name_given_as_the_main_jobs_folder_is_read_as_its_suffix(tmp_path, capsys):
    # 'unpack_device.py FILES main_cuda_h100_session35' once wrote main_cuda_main_cuda_h100_session35/.
    results = tmp_path / "results"
    assert unpack_device.main([str(device_call(tmp_path)), "main_cuda_h100_s35", "--results", str(results)]) == 0
    assert (results / "main_cuda_h100_s35" / "runs/main_cuda/progress.csv").exists()
    assert (results / "h100_s35" / "solo_two_room" / "results.jsonl").exists()
    assert not (results / "main_cuda_main_cuda_h100_s35").exists()
    assert "read as h100_s35" in capsys.readouterr().out
