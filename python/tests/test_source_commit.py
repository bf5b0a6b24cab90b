"""scripts/source_commit.sh: the commit the result files record. The main job writes its
results into the tree (docs/results/, runs/), so those must not make the sources "-dirty";
a changed source must."""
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
    (tree / "docs" / "results").mkdir(parents=True)
    (tree / "runs").mkdir()
    shutil.copy(SCRIPT, tree / "scripts" / "source_commit.sh")
    (tree / "src.cpp").write_text("int main() {}\n")
    (tree / "docs" / "results" / "report_cpu.md").write_text("# old report\n")
    (tree / "runs" / "progress.csv").write_text("update\n")
    git(tree, "init", "-q")
    git(tree, "-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    git(tree, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "mini")
    return tree


def test_the_jobs_own_outputs_leave_the_commit_clean_and_a_changed_source_marks_it(tmp_path):
    tree = mini_tree(tmp_path)
    head = git(tree, "rev-parse", "--short", "HEAD")
    assert commit_of(tree) == head
    (tree / "docs" / "results" / "report_cpu.md").write_text("# the job's new report\n")
    (tree / "runs" / "progress.csv").write_text("update\n1\n")
    assert commit_of(tree) == head
    (tree / "src.cpp").write_text("int main() { return 1; }\n")
    assert commit_of(tree) == head + "-dirty"


def test_galopp_commit_wins_and_a_tree_without_git_reads_galopp_commit(tmp_path):
    tree = mini_tree(tmp_path)
    assert commit_of(tree, GALOPP_COMMIT="0123456789abcdef") == "0123456789abcdef"
    shutil.rmtree(tree / ".git")
    assert commit_of(tree) == "unknown"
    (tree / ".galopp_commit").write_text("34fdbd098fb3dfad45c6423e5eca15ed8c39e904\n")
    assert commit_of(tree) == "34fdbd0"


# ---- the device scripts: scripts/gpu_env.sh ---------------------------------------------------

DEVICE_SCRIPTS = sorted(p for p in (ROOT / "scripts").glob("gpu_*.sh") if p.name not in ("gpu_env.sh", "gpu_carry.sh"))


def sourced_env(tree: Path, **env) -> dict:
    environ = {k: v for k, v in os.environ.items() if k not in ("GALOPP_COMMIT", "TORCH_CUDA_ARCH_LIST")}
    environ.update(env)
    out = subprocess.run(["bash", "-c", 'set -uo pipefail; . scripts/gpu_env.sh; echo "${GALOPP_COMMIT-<unset>}"; '
                          'echo "$TORCH_CUDA_ARCH_LIST"; bash -c \'echo "${GALOPP_COMMIT-<unset>}"\''],
                         cwd=tree, env=environ, check=True, capture_output=True, text=True).stdout.split("\n")
    return {"commit": out[0], "arch": out[1], "child": out[2]}


def test_the_device_scripts_take_the_commit_from_the_trees_record_unless_it_is_given(tmp_path):
    (tmp_path / "scripts").mkdir()
    shutil.copy(ROOT / "scripts" / "gpu_env.sh", tmp_path / "scripts" / "gpu_env.sh")
    assert sourced_env(tmp_path) == {"commit": "<unset>", "arch": "9.0", "child": "<unset>"}
    full = "4bd3660e2feeb89a6d0d6d9cf6d2f7470623c3f4"
    (tmp_path / ".galopp_commit").write_text(full + "\n")
    # the whole hash, exported to what the script starts (galopp, experiments.py)
    assert sourced_env(tmp_path) == {"commit": full, "arch": "9.0", "child": full}
    assert sourced_env(tmp_path, GALOPP_COMMIT="abc1234")["child"] == "abc1234"


def test_every_device_script_sets_its_environment_in_the_one_place():
    assert len(DEVICE_SCRIPTS) >= 7, DEVICE_SCRIPTS
    for p in DEVICE_SCRIPTS:
        text = p.read_text()
        assert "\n. scripts/gpu_env.sh" in text, f"{p.name} does not source scripts/gpu_env.sh"
        assert text.index('cd "$(dirname "$0")/.."') < text.index("\n. scripts/gpu_env.sh"), p.name
        assert ".galopp_commit" not in text.replace(". scripts/gpu_env.sh  # TORCH_CUDA_ARCH_LIST, GALOPP_COMMIT from .galopp_commit", ""), \
            f"{p.name} reads .galopp_commit itself"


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
