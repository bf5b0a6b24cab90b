#!/usr/bin/env python3
"""Unpacks what a device-tool call brought back (its files_at folder) into docs/results, keeping
what the repository keeps and dropping what it does not (the tree the device tool carries must
stay under ~64 MB): policies (*.pt), TensorBoard events, the per-update metrics.jsonl (the
columns of progress.csv) and episode GIFs.

    python3 scripts/unpack_device.py FILES_AT NAME [--top] [--render [BUILD]] [--results docs/results]

NAME is a suffix, e.g. h100_session35 (a NAME given as main_cuda_h100_session35 is read so).

What it finds in FILES_AT (scripts/gpu_first_call.sh, gpu_sweep.sh, gpu_studies.sh pack them):
  main_cuda_run.tar.gz, report.tar.gz, logs.tar.gz -> RESULTS/main_cuda_NAME/ (runs/main_cuda/,
      report/, the logs); --top also copies the report's files to RESULTS (report_cuda.md,
      learning_curve_cuda.*, render_cuda/, the *_cuda.json), the latest main job's place;
      --render draws the report's episode here (scripts/render_section.sh, BUILD's Python module)
      when the call could not (CARRY=1 carries no Python module) and appends its section;
  sweep_<sweep>.tar.gz -> RESULTS/NAME/<sweep>/ (the sweep folder and its log);
  studies.tar.gz -> RESULTS/ (its top folder, e.g. studies/, merges over the one here: the
      device trained from this checkout's copy, so its folder is this one plus the new runs),
      with the policy.pt files it holds (the baselines study's, which the trajectories study
      renders).
It prints what it wrote, and for the sweeps the command of scripts/targets_table.py and
scripts/plot_marks.py to run on them. Nothing is overwritten outside those folders.
"""
import argparse
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RENDER_NOTE = ("Rendered after the call on this machine's CPU backend from the returned policy.pt (the call "
               "carried its binaries without the Python module: scripts/gpu_carry.sh).")

DROPPED_SUFFIXES = (".pt", ".gif")
DROPPED_NAMES = ("metrics.jsonl", "metrics.jsonl.gz", "checkpoint.pt")
REPORT_TOP = ("report_cuda.md", "learning_curve_cuda.png", "learning_curve_cuda.svg", "galopp_eval_cuda.json",
              "baselines_open_room_cuda.json", "baselines_two_room_cuda.json", "baselines_four_room_cuda.json")


def kept(name: str, weights: bool = False) -> bool:
    base = Path(name).name
    if weights and base == "policy.pt":
        return True
    return not (base.endswith(DROPPED_SUFFIXES) or base in DROPPED_NAMES or base.startswith("events.out.tfevents"))


def extract(archive: Path, dest: Path, weights: bool = False) -> list[Path]:
    """Extracts the kept regular files of archive under dest; weights: its policy.pt files too."""
    out = []
    with tarfile.open(archive) as tar:
        for m in tar.getmembers():
            if not m.isfile() or not kept(m.name, weights):
                continue
            rel = Path(m.name)
            if rel.is_absolute() or ".." in rel.parts:
                raise SystemExit(f"unpack_device: {archive.name} holds an unsafe path {m.name!r}")
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            with tar.extractfile(m) as src, open(target, "wb") as dst:
                shutil.copyfileobj(src, dst)
            out.append(target)
    return out


def render_here(files_at: Path, report: Path, build: Path) -> list[Path]:
    """The main job's render, drawn here from the run archive's policy.pt, when the report shows none."""
    md = report / "report_cuda.md"
    if not md.exists() or "](render_cuda/" in md.read_text():
        return []
    with tempfile.TemporaryDirectory() as tmp:
        extract(files_at / "main_cuda_run.tar.gz", Path(tmp), weights=True)
        run_dir = Path(tmp) / "runs" / "main_cuda"
        # A failed render (a run cut off before its policy, no module built) warns, and the rest of
        # the call (its logs, sweeps, studies) is unpacked all the same.
        if not (run_dir / "policy.pt").exists():
            print("unpack_device: --render: main_cuda_run.tar.gz holds no runs/main_cuda/policy.pt: no render",
                  file=sys.stderr)
            return []
        r = subprocess.run(["bash", str(ROOT / "scripts" / "render_section.sh"), str(run_dir), str(report.resolve()),
                            "render_cuda", str(build.resolve()), RENDER_NOTE], capture_output=True, text=True)
        if r.returncode != 0:
            print(f"unpack_device: --render: the render failed (is {build}/python built?): {r.stderr[-800:]}",
                  file=sys.stderr)
            return []
    for f in (report / "render_cuda").glob("*.gif"):  # as the call's own renders: no GIF in the tree
        f.unlink()
    with open(md, "a") as f:
        f.write("\n## Render\n\n" + r.stdout + "\n")
    return sorted((report / "render_cuda").iterdir())


def unpack(files_at: Path, name: str, results: Path, top: bool = False,
           render_build: Path | None = None) -> dict[str, list[Path]]:
    if not files_at.is_dir():
        raise SystemExit(f"unpack_device: {files_at} is not a folder")
    written: dict[str, list[Path]] = {}
    main = results / f"main_cuda_{name}"
    if (files_at / "main_cuda_run.tar.gz").exists():
        written["main job run"] = extract(files_at / "main_cuda_run.tar.gz", main)
    if (files_at / "report.tar.gz").exists():
        written["main job report"] = extract(files_at / "report.tar.gz", main)
        if render_build is not None and (files_at / "main_cuda_run.tar.gz").exists():
            drawn = render_here(files_at, main / "report", render_build)
            if drawn:
                written["render drawn here"] = drawn
        if top:
            report = main / "report"
            copied = []
            for f in REPORT_TOP:
                if (report / f).exists():
                    shutil.copy2(report / f, results / f)
                    copied.append(results / f)
            if (report / "render_cuda").is_dir():
                shutil.rmtree(results / "render_cuda", ignore_errors=True)
                shutil.copytree(report / "render_cuda", results / "render_cuda")
                copied.append(results / "render_cuda")
            written["top-level report"] = copied
    if (files_at / "logs.tar.gz").exists():
        written["logs"] = extract(files_at / "logs.tar.gz", main)
    for archive in sorted(files_at.glob("sweep_*.tar.gz")):
        written["sweep " + archive.name[len("sweep_"):-len(".tar.gz")]] = extract(archive, results / name)
    if (files_at / "studies.tar.gz").exists():
        # Its policy.pt files are there on purpose: the baselines study's, which the trajectories
        # study renders (scripts/gpu_studies.sh packs no other weights).
        written["studies"] = extract(files_at / "studies.tar.gz", results, weights=True)
    for f in sorted(files_at.glob("*.log")):  # loose logs of a call without logs.tar.gz
        target = (main if main.exists() else results / name) / f.name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, target)
        written.setdefault("loose logs", []).append(target)
    if not written:
        raise SystemExit(f"unpack_device: nothing to unpack in {files_at}")
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files_at", type=Path)
    ap.add_argument("name", help="the results' folder suffix, e.g. h100_session33")
    ap.add_argument("--top", action="store_true", help="also make this main job docs/results' report_cuda.md")
    ap.add_argument("--results", type=Path, default=Path("docs/results"))
    ap.add_argument("--render", nargs="?", const=ROOT / "build", type=Path, metavar="BUILD",
                    help="draw the main job's render here when the call made none (BUILD: the build with "
                         "the Python module, default build)")
    a = ap.parse_args(argv)
    if a.name.startswith("main_cuda_"):  # the main job's folder named whole: its suffix is meant
        print(f"unpack_device: NAME is the folder's suffix: {a.name} read as {a.name.removeprefix('main_cuda_')}")
        a.name = a.name.removeprefix("main_cuda_")
    written = unpack(a.files_at, a.name, a.results, a.top, a.render)
    for what, paths in written.items():
        print(f"unpack_device: {what}: {len(paths)} files")
    sweeps = [k[len("sweep "):] for k in written if k.startswith("sweep ")]
    if sweeps:
        d = a.results / a.name
        args = " ".join(f"{s.removeprefix('solo_')}={d / s}" for s in sweeps)
        print(f"next: python3 scripts/targets_table.py --limit-s 120 {args}")
        print(f"      python3 scripts/plot_marks.py {' '.join(str(d / s) for s in sweeps)} --out {d / 'curves'}")
    if "studies" in written:
        print("next: scripts/study_figures.py and scripts/report.py as in docs/results/studies/README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
