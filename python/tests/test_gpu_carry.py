"""scripts/gpu_carry.sh: carried CUDA binaries run only with the sources they were built from."""
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def carry(tree: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(tree / "scripts" / "gpu_carry.sh"), *args], capture_output=True, text=True)


def make_tree(tmp_path: Path) -> Path:
    tree = tmp_path / "tree"
    (tree / "scripts").mkdir(parents=True)
    shutil.copy(ROOT / "scripts" / "gpu_carry.sh", tree / "scripts")
    for d in ("kernels", "vecenv", "train", "apps", "tests", "hw", "bindings"):
        (tree / d).mkdir()
    (tree / "CMakeLists.txt").write_text("project(x)\n")
    (tree / "kernels" / "rules.h").write_text("int a;\n")
    (tree / "train" / "mappo.cpp").write_text("int b;\n")
    (tree / "tests" / "notes.md").write_text("not a source\n")
    return tree


def test_check_passes_only_for_the_sources_the_binaries_were_built_from(tmp_path):
    tree = make_tree(tmp_path)
    out = tree / "build-carry" / "out"
    out.mkdir(parents=True)
    no_stamp = carry(tree, "check")
    assert no_stamp.returncode == 1 and "rebuild them" in no_stamp.stderr
    h = carry(tree, "hash")
    assert h.returncode == 0 and len(h.stdout.strip()) == 40
    (out / "SOURCES").write_text(h.stdout)
    assert carry(tree, "check").returncode == 0
    assert carry(tree, "run", "true").returncode == 0
    # A file that is not a source (the device's copy of the tree has what git keeps) changes nothing.
    (tree / "tests" / "notes.md").write_text("edited\n")
    assert carry(tree, "check").returncode == 0
    # A changed source: check and run refuse, and run does not start the command.
    (tree / "train" / "mappo.cpp").write_text("int c;\n")
    marker = tmp_path / "ran"
    stale = carry(tree, "run", "touch", str(marker))
    assert stale.returncode == 1 and "not of these sources" in stale.stderr
    assert not marker.exists()
    assert carry(tree, "check").returncode == 1


BUILD = ROOT / "build"


@pytest.mark.skipif(not (BUILD / "galopp").exists() or not (BUILD / "tests" / "test_train").exists(),
                    reason="build/galopp and build/tests/test_train not built")
def test_short_call_reports_the_tests_and_both_learning_phases(tmp_path):
    # scripts/gpu_short_call.sh on a mini tree whose "carried" binaries are this machine's CPU build.
    tree = make_tree(tmp_path)
    shutil.copy(ROOT / "scripts" / "gpu_short_call.sh", tree / "scripts")
    (tree / "maps").symlink_to(ROOT / "maps")
    out = tree / "build-carry" / "out"
    (out / "tests").mkdir(parents=True)
    (out / "galopp").symlink_to(BUILD / "galopp")
    (out / "tests" / "test_train").symlink_to(BUILD / "tests" / "test_train")
    (out / "SOURCES").write_text(carry(tree, "hash").stdout)
    results = tmp_path / "results"
    results.mkdir()
    env = dict(os.environ, OUT=str(results), CONFIG=str(ROOT / "configs" / "quick.yaml"), STOP="8000",
               DEVICE="cpu", OMP_NUM_THREADS="1")
    r = subprocess.run(["bash", str(tree / "scripts" / "gpu_short_call.sh")], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    summary = (results / "summary.txt").read_text()
    assert "test_train rc=0" in summary and "SKIPPED" in summary  # no GPU here: the CUDA tests skip
    for name in ("def", "cga"):
        assert re.search(rf"^{name} rc=0 \d+ s learn_s mean \d+\.\d+ s over \d+ updates$", summary, re.M), summary
        assert (results / f"progress_{name}.csv").read_text().startswith("update,")
    # A changed source: the script stops before any test or training.
    (tree / "train" / "mappo.cpp").write_text("int c;\n")
    shutil.rmtree(results)
    results.mkdir()
    r = subprocess.run(["bash", str(tree / "scripts" / "gpu_short_call.sh")], env=env, capture_output=True, text=True)
    assert r.returncode != 0 and not (results / "summary.txt").exists()
