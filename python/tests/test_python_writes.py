"""Every file the Python modules write goes through galopp.files: atomic (a temporary beside
the file, fsync'ed, renamed), appends of whole lines, a failure raised naming the path and the
reason, and each module's main ending on it with one line on stderr and exit status 2.

Faults: GALOPP_FAIL_WRITES (the C++ side's hook: writes to paths containing its text fail as
on a full disk), a read-only folder (skipped as root, which ignores permissions), and faults
the OS raises for root too: /dev/full, a parent that is a file, a directory in the file's place.
The modules run end to end on small fixtures; the sweep and the studies drive a stand-in
galopp binary (fake_galopp) that writes a run's files at once.
"""
import csv
import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from galopp import files, sweep

ROOT = Path(__file__).resolve().parents[2]
FULL = "No space left on device"
as_root = os.geteuid() == 0


def env_with(**extra):
    """This process's environment and sys.path (the package, the extension where the test
    run has it) for a module run as `python -m`, without an inherited GALOPP_FAIL_WRITES."""
    env = {k: v for k, v in os.environ.items() if k != files.FAIL_WRITES}
    return dict(env, PYTHONPATH=os.pathsep.join(sys.path), **extra)


def run_module(name, *args, cwd=None, **extra):
    return subprocess.run([sys.executable, "-m", f"galopp.{name}", *map(str, args)], capture_output=True,
                          text=True, timeout=600, cwd=cwd, env=env_with(**extra))


def assert_one_line_naming(r, prog, path, reason=FULL):
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.splitlines() == [f"{prog}: cannot write {path}: {reason}"], r.stderr


def listing(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


# ---- the helpers ----------------------------------------------------------------------------

def write_with_path(path, text):
    with files.atomic_path(path) as tmp:
        tmp.write_text(text)


WRITERS = {  # name -> write(path, text): the whole file becomes text, or a line is appended
    "atomic_write_text": files.atomic_write_text,
    "atomic_write_bytes": lambda path, text: files.atomic_write_bytes(path, text.encode()),
    "atomic_path": write_with_path,
    "append_line": lambda path, text: files.append_line(path, text.rstrip("\n")),
}


@pytest.fixture
def no_hook(monkeypatch):
    monkeypatch.delenv(files.FAIL_WRITES, raising=False)


def test_each_helper_writes_its_file_and_leaves_no_temporary(tmp_path, no_hook):
    for name, write in WRITERS.items():
        path = tmp_path / f"{name}.txt"
        write(path, "first\n")
        write(path, "second\n")
        expected = "first\nsecond\n" if name == "append_line" else "second\n"
        assert path.read_text() == expected, name
    assert listing(tmp_path) == {f"{name}.txt" for name in WRITERS}


@pytest.mark.parametrize("name", WRITERS)
def test_an_injected_failure_names_the_path_and_keeps_the_last_good_file(tmp_path, monkeypatch, name):
    path = tmp_path / "results.json"
    other = tmp_path / "other.json"
    path.write_text("old\n")
    monkeypatch.setenv(files.FAIL_WRITES, "results.json")
    with pytest.raises(files.WriteError) as e:
        WRITERS[name](path, "new\n")
    assert str(e.value) == f"cannot write {path}: {FULL}"
    assert e.value.filename == str(path) and e.value.strerror == FULL
    assert path.read_text() == "old\n"
    WRITERS[name](other, "new\n")  # a path without the text is written
    assert other.read_text() == "new\n"
    assert listing(tmp_path) == {"results.json", "other.json"}


@pytest.mark.skipif(as_root, reason="root writes into a read-only folder")
@pytest.mark.parametrize("name", WRITERS)
def test_a_read_only_folder_names_the_path_and_the_reason(tmp_path, no_hook, name):
    # A whole file is replaced through a temporary, which a read-only folder refuses; an append
    # goes to the file itself, which the folder does not protect: a new log in it is refused.
    folder = tmp_path / "ro"
    folder.mkdir()
    path = folder / "table.csv"
    if name != "append_line":
        path.write_text("old\n")
    before = listing(folder)
    folder.chmod(0o555)
    try:
        with pytest.raises(files.WriteError, match=f"^cannot write {path}: Permission denied$"):
            WRITERS[name](path, "new\n")
        assert listing(folder) == before
        assert name == "append_line" or path.read_text() == "old\n"
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("name", WRITERS)
def test_a_parent_that_is_a_file_is_named_with_the_os_reason(tmp_path, no_hook, name):
    (tmp_path / "run").write_text("a file, not a folder")
    path = tmp_path / "run" / "table.csv"
    with pytest.raises(files.WriteError, match=f"^cannot write {path}: Not a directory$"):
        WRITERS[name](path, "new\n")
    assert listing(tmp_path) == {"run"}


def test_an_append_to_a_full_disk_names_the_path():
    with pytest.raises(files.WriteError, match=f"^cannot write /dev/full: {FULL}$"):
        files.append_line("/dev/full", "a line")


@pytest.mark.parametrize("name", ["atomic_write_text", "atomic_write_bytes", "atomic_path"])
def test_a_failed_rename_names_the_path_and_leaves_no_temporary(tmp_path, no_hook, name):
    path = tmp_path / "figure.png"
    path.mkdir()  # a folder where the file goes: the rename fails
    (path / "kept").write_text("x")
    with pytest.raises(files.WriteError, match=f"^cannot rename .* to {path}: Is a directory$"):
        WRITERS[name](path, "new\n")
    assert listing(tmp_path) == {"figure.png"} and listing(path) == {"kept"}


def test_atomic_path_turns_a_writers_oserror_into_a_write_error_and_lets_other_errors_through(tmp_path, no_hook):
    path = tmp_path / "episode.gif"
    path.write_bytes(b"old")
    cases = [(OSError(28, FULL), files.WriteError, f"^cannot write {path}: {FULL}$"),
             (OSError("encoder error -2"), files.WriteError, f"^cannot write {path}: encoder error -2$"),  # Pillow's
             (ValueError("a bug"), ValueError, "^a bug$")]  # not a write error: raised as it is
    for error, kind, message in cases:
        with pytest.raises(kind, match=message):
            with files.atomic_path(path) as tmp:
                tmp.write_bytes(b"half")
                raise error
        assert path.read_bytes() == b"old" and listing(tmp_path) == {"episode.gif"}, error
    with pytest.raises(files.WriteError, match=f"^cannot write {path}: the writer left no file"):
        with files.atomic_path(path):
            pass
    with files.atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".gif"  # the writers choose the format by it
        tmp.write_bytes(b"new")
    assert path.read_bytes() == b"new" and listing(tmp_path) == {"episode.gif"}


def test_appended_lines_never_tear(tmp_path, no_hook):
    path = tmp_path / "results.jsonl"
    lines = {w: json.dumps({"writer": w, "pad": str(w) * 65536}) for w in range(4)}

    def append(w):
        for _ in range(50):
            files.append_line(path, lines[w])

    threads = [threading.Thread(target=append, args=(w,)) for w in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    got = path.read_text().split("\n")
    assert got[-1] == "" and len(got) == 201
    assert all(line in lines.values() for line in got[:-1])
    with pytest.raises(ValueError, match="holds a newline"):
        files.append_line(path, "two\nlines")


def test_copy_tree_is_whole_or_absent(tmp_path, monkeypatch):
    src = tmp_path / "src"
    (src / "sub").mkdir(parents=True)
    (src / "evals.csv").write_text("a\n")
    (src / "sub" / "policy.pt").write_bytes(b"w")
    (src / "checkpoint.pt").write_bytes(b"c")
    dest = tmp_path / "runs" / "run__s1"
    monkeypatch.setenv(files.FAIL_WRITES, "run__s1")
    with pytest.raises(files.WriteError, match=f"^cannot write {dest}: {FULL}$"):
        files.copy_tree(src, dest)
    assert listing(tmp_path / "runs") == set()
    monkeypatch.delenv(files.FAIL_WRITES)
    files.copy_tree(src, dest, ignore=lambda _, names: [n for n in names if n == "checkpoint.pt"])
    assert listing(dest) == {"evals.csv", "sub"} and (dest / "sub" / "policy.pt").read_bytes() == b"w"
    assert listing(tmp_path / "runs") == {"run__s1"}


def test_a_childs_log_file_and_a_folder_fail_naming_the_path(tmp_path, monkeypatch):
    log = tmp_path / "stdout.txt"
    with files.log_file(log) as f:
        subprocess.run([sys.executable, "-c", "print('trained')"], stdout=f, check=True)
    assert log.read_text() == "trained\n"
    monkeypatch.setenv(files.FAIL_WRITES, "stderr.txt")
    with pytest.raises(files.WriteError, match=f"^cannot write {tmp_path / 'stderr.txt'}: {FULL}$"):
        with files.log_file(tmp_path / "stderr.txt"):
            pass
    assert listing(tmp_path) == {"stdout.txt"}
    with pytest.raises(files.WriteError, match=f"^cannot create directory {log / 'runs'}: Not a directory$"):
        files.make_directories(log / "runs")


# ---- the modules, end to end -----------------------------------------------------------------

def curated_copy(tmp_path) -> Path:
    """A working directory holding docs/results/studies and docs/REPORT.md as the repository does."""
    shutil.copytree(ROOT / "docs" / "results" / "studies", tmp_path / "docs" / "results" / "studies")
    shutil.copy(ROOT / "docs" / "REPORT.md", tmp_path / "docs" / "REPORT.md")
    return tmp_path


def test_the_report_writes_the_curated_bytes_and_a_failed_write_exits_2_naming_the_file(tmp_path):
    cwd = curated_copy(tmp_path)
    args = ["--out", "docs/results/studies", "--report", "docs/REPORT.md", "--readmes"]
    readmes = sorted((cwd / "docs" / "results" / "studies").glob("*/README.md"))
    assert len(readmes) == 7
    for p in [cwd / "docs" / "REPORT.md"] + readmes:
        p.write_text("old\n")
    r = run_module("report", *args, cwd=cwd, GALOPP_FAIL_WRITES="REPORT.md")
    assert_one_line_naming(r, "report", "docs/REPORT.md")
    assert (cwd / "docs" / "REPORT.md").read_text() == "old\n"
    assert listing(cwd / "docs") == {"REPORT.md", "results"}
    r = run_module("report", *args, cwd=cwd, GALOPP_FAIL_WRITES="team/README.md")
    assert_one_line_naming(r, "report", "docs/results/studies/team/README.md")
    assert (cwd / "docs/results/studies/team/README.md").read_text() == "old\n"
    assert listing(cwd / "docs/results/studies/team") == listing(ROOT / "docs/results/studies/team")
    r = run_module("report", *args, cwd=cwd)
    assert r.returncode == 0, r.stderr
    assert (cwd / "docs" / "REPORT.md").read_bytes() == (ROOT / "docs" / "REPORT.md").read_bytes()
    for p in readmes:
        assert p.read_bytes() == (ROOT / p.relative_to(cwd)).read_bytes(), p
    assert listing(cwd / "docs") == {"REPORT.md", "results"}


@pytest.mark.skipif(as_root, reason="root writes into a read-only folder")
def test_a_report_into_a_read_only_folder_exits_2_naming_the_file(tmp_path):
    cwd = curated_copy(tmp_path)
    (cwd / "docs").chmod(0o555)
    try:
        r = run_module("report", "--out", "docs/results/studies", "--report", "docs/REPORT.md", cwd=cwd)
        assert_one_line_naming(r, "report", "docs/REPORT.md", "Permission denied")
        assert (cwd / "docs" / "REPORT.md").read_bytes() == (ROOT / "docs" / "REPORT.md").read_bytes()
    finally:
        (cwd / "docs").chmod(0o755)


EVALS = ("env_steps,train_seconds,policy,episodes,r_avg,r_std,worst_staleness_max,disconnection_pct,eval_seconds\n"
         "0,0,gs,50,-3e6,2e5,317,3,0.1\n"
         "2500000,25,galopp,50,-2.5e6,1e5,200,1,0.1\n2500000,25,galopp-sampled,50,-2.6e6,1e5,210,1,0.1\n"
         "5000000,50,galopp,50,-2e6,1e5,150,0,0.1\n5000000,50,galopp-sampled,50,-2.1e6,1e5,160,0,0.1\n")


def marks_sweep(root: Path) -> Path:
    for seed in (1, 2):
        d = root / "runs" / f"base__s{seed}"
        d.mkdir(parents=True)
        (d / "evals.csv").write_text(EVALS)
    return root


def test_figures_exit_2_naming_the_figure_and_keep_the_last_good_one(tmp_path):
    src = marks_sweep(tmp_path / "sw")
    out = tmp_path / "fig"
    (tmp_path / "fig.png").write_bytes(b"old")
    r = run_module("figures", "curves", src, "--out", out, "--svg", GALOPP_FAIL_WRITES="fig.svg")
    assert_one_line_naming(r, "figures", tmp_path / "fig.svg")
    assert listing(tmp_path) == {"sw", "fig.png"}  # the PNG went first, then the SVG failed
    assert (tmp_path / "fig.png").read_bytes() != b"old"
    (tmp_path / "fig.png").write_bytes(b"old")
    r = run_module("figures", "curves", src, "--out", out, GALOPP_FAIL_WRITES="fig.png")
    assert_one_line_naming(r, "figures", tmp_path / "fig.png")
    assert (tmp_path / "fig.png").read_bytes() == b"old" and listing(tmp_path) == {"sw", "fig.png"}


def test_figures_through_the_checked_path_are_the_bytes_savefig_writes(tmp_path, monkeypatch, no_hook):
    import matplotlib
    from galopp import figures
    src = marks_sweep(tmp_path / "sw")
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")  # the SVG's date
    monkeypatch.setitem(matplotlib.rcParams, "svg.hashsalt", "galopp")  # its ids, random otherwise
    assert figures.main(["curves", str(src), "--out", str(tmp_path / "checked"), "--svg"]) == 0

    class Plain:  # savefig straight to the file
        def __init__(self, path):
            self.path = Path(path)

        def __enter__(self):
            return self.path

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(files, "atomic_path", Plain)
    assert figures.main(["curves", str(src), "--out", str(tmp_path / "plain"), "--svg"]) == 0
    for ext in ("png", "svg"):
        checked, plain = (tmp_path / f"checked.{ext}").read_bytes(), (tmp_path / f"plain.{ext}").read_bytes()
        assert len(checked) > 1000 and checked == plain, ext


FAKE_GALOPP = r'''#!{python}
"""A stand-in for `galopp train`: writes a run's logs, eval.json and evals.csv at once."""
import json, sys, time
from pathlib import Path
args = sys.argv[1:]
sets = dict(args[i + 1].split("=", 1) for i, a in enumerate(args) if a == "--set")
run = Path(sets["run_dir"])
(run / "argv.json").write_text(json.dumps(args))
seed = int(sets["seed"])
policies = {{"galopp": -1000.0, "galopp-sampled": -1010.0, "rs": -9000.0, "rsec": -8000.0, "gs": -1200.0}}
stat = lambda m: {{"mean": m, "std": 0.5}}
results = [{{"policy": p, "episodes": 4, "episode_return": {{"mean": r - seed, "std": 10.0}}, "worst_staleness_max": 9,
             "episode_return_min": r - 50, "disconnection_pct": stat(1.0), "mean_staleness": stat(2.0),
             "fresh_fraction": stat(0.5), "worst_staleness": stat(8.0)}} for p, r in policies.items()]
(run / "eval.json").write_text(json.dumps({{"env_steps": 400, "train_seconds": 1.25, "results": results}}))
(run / "evals.csv").write_text("env_steps,train_seconds,policy,r_avg\n0,0,gs,-1200\n400,1,galopp,-1000\n")
(run / "progress.csv").write_text("update,env_steps\n1,400\n")
(run / "metrics.jsonl").write_text(json.dumps({{"update": 1, "env_steps": 400}}) + "\n")
print("trained")
'''


@pytest.fixture
def fake_galopp(tmp_path) -> Path:
    path = tmp_path / "bin" / "galopp"
    path.parent.mkdir()
    path.write_text(FAKE_GALOPP.format(python=sys.executable))
    path.chmod(0o755)
    return path


def test_a_sweep_whose_row_cannot_be_written_exits_2_and_starts_no_other_run(tmp_path, fake_galopp):
    out = tmp_path / "sw"
    base = ["--config", ROOT / "configs" / "quick.yaml", "--out", out, "--galopp", fake_galopp, "--quiet"]
    r = run_module("sweep", *base, "--seeds", "1,2,3", "--parallel", "1", GALOPP_FAIL_WRITES="results.jsonl")
    assert_one_line_naming(r, "sweep", out / "results.jsonl")
    assert listing(out) == {"runs"} and listing(out / "runs") == {"default__s1"}  # seeds 2 and 3 never started
    r = run_module("sweep", *base, "--seeds", "1,2,3", "--parallel", "2")
    assert r.returncode == 0, r.stderr
    argv = json.loads((out / "runs" / "default__s1" / "argv.json").read_text())
    assert "--overwrite" in argv and "--resume" not in argv  # seed 1's files of the first attempt
    assert "--overwrite" not in json.loads((out / "runs" / "default__s2" / "argv.json").read_text())
    # results.csv: the bytes csv.DictWriter writes into a file opened with newline="".
    rows = sweep.load_rows(out / "results.jsonl")
    assert len(rows) == 3
    with open(tmp_path / "expected.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=sweep.CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(sorted(rows, key=lambda r: (r["variant"], r["seed"])))
    assert (out / "results.csv").read_bytes() == (tmp_path / "expected.csv").read_bytes()
    assert listing(out) == {"runs", "results.jsonl", "results.csv", "summary.md"}
    summary = (out / "summary.md").read_bytes()
    r = run_module("sweep", *base, "--seeds", "1,2,3", GALOPP_FAIL_WRITES="summary.md")
    assert_one_line_naming(r, "sweep", out / "summary.md")
    assert (out / "summary.md").read_bytes() == summary
    assert listing(out) == {"runs", "results.jsonl", "results.csv", "summary.md"}


@pytest.mark.parametrize("present, flags", [
    ((), []),
    (("stdout.txt", "stderr.txt", "config.yaml"), []),  # the sweep's own logs, a config: no run yet
    (("progress.csv",), ["--overwrite"]),
    (("metrics.jsonl",), ["--overwrite"]),
    (("policy.pt", "progress.csv", "metrics.jsonl", "eval.json"), ["--overwrite"]),
    (("checkpoint.pt",), ["--resume"]),
    (("checkpoint.pt", "policy.pt", "progress.csv"), ["--resume"]),
])
def test_a_run_dir_with_a_previous_attempt_is_resumed_or_overwritten(tmp_path, present, flags):
    sw = sweep.Sweep("configs/quick.yaml", tmp_path / "sw", [("base", [])], [1], [], "galopp")
    run_dir = tmp_path / "sw" / "runs" / "base__s1"
    run_dir.mkdir()
    for name in present:
        (run_dir / name).write_text("x")
    cmd = sw.command([], 1, run_dir)
    assert [a for a in cmd if a in ("--resume", "--overwrite")] == flags


BINARY = Path(os.environ.get("GALOPP_BIN", ROOT / "build" / "galopp"))


@pytest.mark.skipif(not BINARY.exists(), reason=f"{BINARY} not built")
def test_a_sweep_trains_again_into_a_run_dir_its_lost_row_left_behind(tmp_path):
    # A run whose row and checkpoint are gone (its policy and logs left): `galopp train` refuses
    # its run_dir without --overwrite, and the sweep passes it.
    out = tmp_path / "sw"
    tiny = [f"--set={kv}" for kv in ("total_env_steps=800", "num_envs=8", "rollout_steps=50", "eval_episodes=2",
                                      "eval_every=0", "keep_best=false", "num_threads=1")]
    args = ["--config", ROOT / "configs" / "quick.yaml", "--out", out, "--galopp", BINARY, "--quiet", *tiny]
    r = run_module("sweep", *args)
    assert r.returncode == 0, r.stderr
    run_dir = out / "runs" / "default__s1"
    (run_dir / "checkpoint.pt").unlink()
    (out / "results.jsonl").unlink()
    r = run_module("sweep", *args)
    assert r.returncode == 0, r.stderr + (run_dir / "stderr.txt").read_text()
    assert [x["status"] for x in sweep.load_rows(out / "results.jsonl")] == ["ok"]
    assert "--overwrite: removed the run in" in (run_dir / "stderr.txt").read_text()


def test_studies_write_their_tables_as_before_and_exit_2_naming_one_that_cannot_be(tmp_path, fake_galopp):
    out = tmp_path / "studies"
    args = ["--smoke", "--only", "map_sharing", "--seeds", "1", "--parallel", "1", "--galopp", fake_galopp,
            "--out", out, "--quiet"]
    r = run_module("studies", *args)
    assert r.returncode == 0, r.stdout + r.stderr
    d = out / "map_sharing"
    doc = json.loads((d / "table.json").read_text())
    assert doc["missing"] == [] and len(doc["rows"]) == 2 * 5
    with open(tmp_path / "expected.csv", "w", newline="") as f:
        fields = ["study", "configuration", "config", "overrides", *doc["params"], "seed", "policy", "episodes",
                  "r_avg", "r_std", "worst_return", "disconnection_pct", "mean_staleness", "fresh_fraction",
                  "worst_staleness", "worst_staleness_mean", "disconnection_pct_std", "mean_staleness_std",
                  "fresh_fraction_std", "env_steps", "train_seconds", "run", "donor"]
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(doc["rows"])
    table = (d / "table.csv").read_bytes()
    assert table == (tmp_path / "expected.csv").read_bytes()
    assert len(files_in(out / "log.jsonl")) == 1
    before = listing(d)
    r = run_module("studies", *args, GALOPP_FAIL_WRITES="table.csv")
    assert_one_line_naming(r, "studies", d / "table.csv")
    assert (d / "table.csv").read_bytes() == table and listing(d) == before
    # The suite's log line of a run that trains: a whole line, or the error.
    shutil.rmtree(out)
    r = run_module("studies", *args, GALOPP_FAIL_WRITES="log.jsonl")
    assert_one_line_naming(r, "studies", out / "log.jsonl")
    assert not (out / "log.jsonl").exists() and (out / "map_sharing" / "results.jsonl").exists()


def files_in(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if line.strip()]


def test_the_tensorboard_follower_exits_2_naming_its_event_file(tmp_path):
    pytest.importorskip("tensorboard", reason="tensorboard is not installed (scripts/install_deps.sh installs it)")
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"update": 1, "env_steps": 40, "entropy": 1.0}) + "\n")
    r = run_module("tensorboard", tmp_path, "--once", GALOPP_FAIL_WRITES="tfevents")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"galopp.tensorboard: cannot write {tmp_path}/events.out.tfevents.")
    assert lines[0].endswith(f".galopp: {FULL}"), lines


def test_the_render_exits_2_naming_the_animation_and_leaves_no_temporary(tmp_path, monkeypatch, capsys):
    try:
        from galopp import _galopp, render  # noqa: F401
    except ImportError as e:
        pytest.skip(f"galopp extension not importable (PYTHONPATH=build/python): {e}")
    args = ["--config", str(ROOT / "configs" / "two_room.yaml"), "--policy", "gs", "--steps", "4", "--frames", "0,4",
            "--out", str(tmp_path), "--quiet"]
    monkeypatch.setenv(files.FAIL_WRITES, "episode.gif")
    with pytest.raises(SystemExit) as e:
        render.main(args)
    assert e.value.code == 2
    assert capsys.readouterr().err.splitlines() == [f"render: cannot write {tmp_path / 'episode.gif'}: {FULL}"]
    assert listing(tmp_path) == set()
    monkeypatch.delenv(files.FAIL_WRITES)
    render.main(args)
    assert listing(tmp_path) == {"episode.gif", "frame_0000.png", "frame_0004.png", "trajectory.png",
                                 "trajectory.svg", "episode.json"}
