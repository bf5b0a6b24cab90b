"""scripts/source_commit.sh: the commit the result files record. The jobs write their results
under runs/, so those must not make the sources "-dirty"; a changed tracked file must."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "source_commit.sh"


def commit_of(tree: Path, **env) -> str:
    environ = {k: v for k, v in os.environ.items() if k != "GALOPP_COMMIT"}
    environ.update(env)
    return subprocess.run(["bash", str(tree / "scripts" / "source_commit.sh")], env=environ,
                          check=True, capture_output=True, text=True).stdout.strip()


def git(tree: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(tree), *args], check=True, capture_output=True,
                          text=True).stdout.strip()


def mini_tree(tmp_path: Path) -> Path:
    tree = tmp_path / "tree"
    (tree / "scripts").mkdir(parents=True)
    (tree / "docs").mkdir()
    (tree / "runs").mkdir()
    shutil.copy(SCRIPT, tree / "scripts" / "source_commit.sh")
    (tree / "src.cpp").write_text("int main() {}\n")
    (tree / "docs" / "REPORT.md").write_text("# old report\n")
    (tree / "runs" / "progress.csv").write_text("update\n")
    git(tree, "init", "-q")
    git(tree, "-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    git(tree, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "mini")
    return tree


def test_the_jobs_own_outputs_leave_the_commit_clean_and_a_changed_source_marks_it(tmp_path):
    tree = mini_tree(tmp_path)
    head = git(tree, "rev-parse", "--short", "HEAD")
    assert commit_of(tree) == head
    (tree / "runs" / "progress.csv").write_text("update\n1\n")
    (tree / "runs" / "report_cpu.md").write_text("# the job's report\n")
    assert commit_of(tree) == head
    (tree / "docs" / "REPORT.md").write_text("# edited\n")
    assert commit_of(tree) == head + "-dirty"
    git(tree, "checkout", "docs/REPORT.md")
    (tree / "src.cpp").write_text("int main() { return 1; }\n")
    assert commit_of(tree) == head + "-dirty"


def test_galopp_commit_wins_and_a_tree_without_git_reads_galopp_commit(tmp_path):
    tree = mini_tree(tmp_path)
    assert commit_of(tree, GALOPP_COMMIT="0123456789abcdef") == "0123456789abcdef"
    shutil.rmtree(tree / ".git")
    assert commit_of(tree) == "unknown"
    (tree / ".galopp_commit").write_text("34fdbd098fb3dfad45c6423e5eca15ed8c39e904\n")
    assert commit_of(tree) == "34fdbd0"


# ---- galopp's own record: apps/galopp.cpp git_commit() runs scripts/source_commit.sh ----------

# This tree's own build: galopp asks the source tree compiled into it, so a binary built from
# another checkout (GALOPP_BINARY) would record that checkout's commit.
BINARY = ROOT / "build" / "galopp"


@pytest.mark.skipif(not BINARY.exists(), reason=f"{BINARY} not built")
def test_galopp_records_the_commit_by_the_scripts_rule(tmp_path):
    # A `galopp eval` (or train) run by hand records what the main job's script would: the
    # sources' commit, "-dirty" only for changed sources, not for changed results.
    def recorded(**env):
        environ = {k: v for k, v in os.environ.items() if k != "GALOPP_COMMIT"}
        environ.update(env)
        out = tmp_path / "eval.json"
        subprocess.run([str(BINARY), "eval", "--policy", "rs", "--episodes", "1", "--quiet",
                        "--set", "episode_length=10", "--json", str(out)], env=environ, check=True,
                       capture_output=True, timeout=300)
        return json.loads(out.read_text())["commit"]

    assert recorded() == commit_of(ROOT)
    assert recorded(GALOPP_COMMIT="abc1234") == "abc1234"


# ---- scripts/gpu.sh, without a GPU -----------------------------------------------------------

GPU_SH = ROOT / "scripts" / "gpu.sh"


def gpu_sh(tmp_path: Path, *args: str, stub: bool = True):
    """scripts/gpu.sh with PATH holding only a stub nvidia-smi (or none) beside the tools it needs."""
    bindir = tmp_path / "bin"
    bindir.mkdir(exist_ok=True)
    for tool in ("bash", "git", "tar", "gzip", "date", "dirname", "head", "tr", "tee", "cut", "du", "sed", "cat",
                 "mkdir", "printf", "basename", "grep", "env", "nproc"):
        found = shutil.which(tool)
        if found and not (bindir / tool).exists():
            (bindir / tool).symlink_to(found)
    smi = bindir / "nvidia-smi"
    if stub:
        smi.write_text('#!/bin/sh\ncase "$*" in *compute_cap*) echo 9.0 ;; *) echo "Stub GPU, 80 GB, 1.0" ;; esac\n')
        smi.chmod(0o755)
    elif smi.exists():
        smi.unlink()
    env = {"PATH": str(bindir), "HOME": str(tmp_path)}
    return subprocess.run([str(bindir / "bash"), str(GPU_SH), *args], env=env, capture_output=True, text=True,
                          timeout=120)


def test_gpu_sh_names_its_stages_and_refuses_a_machine_without_a_gpu(tmp_path):
    r = gpu_sh(tmp_path, "--help")
    assert r.returncode == 0
    for stage in ("build", "test", "bench", "train CONFIG", "sweep ARGS", "studies ARGS", "main", "all", "--out DIR"):
        assert stage in r.stdout, stage
    assert gpu_sh(tmp_path, "nosuchstage").returncode == 2
    r = gpu_sh(tmp_path, "--out", str(tmp_path / "o"), "build", stub=False)
    assert r.returncode == 1 and "no nvidia-smi" in r.stderr


def test_gpu_sh_writes_its_summary_and_one_archive_into_the_out_folder(tmp_path):
    out = tmp_path / "results"
    r = gpu_sh(tmp_path, "--out", str(out), "train", "configs/nosuch.yaml")
    assert r.returncode == 2 and "train configs/nosuch.yaml: no such config" in r.stderr
    summary = (out / "summary.txt").read_text()
    assert summary.startswith("card: Stub GPU, 80 GB, 1.0; commit ") and "arch 9.0" in summary
    archives = list(out.glob("galopp_gpu_train_*.tar.gz"))
    assert len(archives) == 1 and "== summary" in r.stdout
    listing = subprocess.run(["tar", "-tzf", str(archives[0])], capture_output=True, text=True, check=True).stdout
    assert "./summary.txt" in listing.split()
