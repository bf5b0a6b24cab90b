"""The package without the extension: the experiment modules import and run their --help with
neither torch nor galopp._galopp, and a C++ name asked of galopp says what is missing. Nothing
in the package, the scripts or the tests loads a module from a file path."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODULES = ("sweep", "studies", "report", "figures", "targets")
# PYTHONPATH=python alone: the source tree's package, which holds no compiled extension.
SOURCE_ONLY = dict(os.environ, PYTHONPATH=str(ROOT / "python"))


def python(*args, **kw):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, env=SOURCE_ONLY, **kw)


def test_the_experiment_modules_import_without_torch_or_the_extension():
    code = ("import sys\n"
            f"import {', '.join('galopp.' + m for m in MODULES)}\n"
            "print(sorted(m for m in ('torch', 'galopp._galopp') if m in sys.modules))\n"
            "import galopp\n"
            "try:\n"
            "    galopp.VecEnv\n"
            "except ImportError as e:\n"
            "    print('ImportError:', e)\n")
    r = python("-c", code, cwd=str(ROOT / "python"))
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.splitlines()[:2]
    assert first == "[]"
    assert second.startswith("ImportError: galopp's C++ extension (galopp._galopp) cannot be imported")
    assert "galopp.sweep, galopp.studies, galopp.report and galopp.figures work without it" in second


def test_every_module_has_its_help():
    for m in MODULES:
        r = python("-m", f"galopp.{m}", "--help")
        assert r.returncode == 0, (m, r.stderr)
        assert r.stdout.startswith(f"usage: python -m galopp.{m}"), (m, r.stdout[:80])


def test_no_module_is_loaded_from_a_file_path():
    needle = "spec_from_" + "file_location"  # spelled apart, so this file is no hit
    hits = subprocess.run(["git", "grep", "--untracked", "-l", needle, "--", "python", "scripts"], cwd=ROOT,
                          capture_output=True, text=True).stdout.split()
    assert hits == [], hits
