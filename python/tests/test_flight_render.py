"""A flight log renders like a simulated episode (galopp.render --flight-log): galopp-fly flies
three simulated Crazyflies (galopp-cfsim) with GS for 30 grid steps, the CSV flight log is
rendered by `python3 -m galopp.render --flight-log`, and the PNG frames show the anchor and the
auxiliaries at the cells they flew to.

Skips (with the reason) when the galopp module is not importable (PYTHONPATH=build/python:python)
or galopp-cfsim / galopp-fly are not built (GALOPP_CFSIM, GALOPP_FLY, else build/...).
"""
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import ports  # python/tests/ports.py

ROOT = Path(__file__).resolve().parents[2]
CFSIM = Path(os.environ.get("GALOPP_CFSIM", ROOT / "build" / "galopp-cfsim"))
FLY = Path(os.environ.get("GALOPP_FLY", ROOT / "build" / "galopp-fly"))
TEAM = ["--set", "num_agents=3", "--set", "num_anchors=1"]


def galopp_render():
    try:
        import galopp  # noqa: F401
        from galopp import render
    except ImportError as e:
        pytest.skip(f"galopp Python module not importable (PYTHONPATH=build/python:python): {e}")
    return render


def free_port_block(n):
    """A base port with n free UDP ports above it (away from the C++ tests' 19850..19949)."""
    return ports.free_port_block(n, 39850, 49850)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """(flight.csv, summary.json) of a 30-step GS flight of 1 anchor + 2 auxiliaries, seed 0."""
    for binary in (CFSIM, FLY):
        if not binary.exists():
            pytest.skip(f"{binary} is not built")
    d = tmp_path_factory.mktemp("flight")
    port = free_port_block(3)
    sim = subprocess.Popen([str(CFSIM), "--drones", "3", "--port", str(port)], stderr=subprocess.DEVNULL)
    try:
        time.sleep(0.3)
        uris = ",".join(f"udp://127.0.0.1:{port + i}" for i in range(3))
        # The C++ flight tests' limits: fast legs, a watchdog for a loaded 2-core machine.
        r = subprocess.run([str(FLY), "--policy", "gs", *TEAM, "--steps", "30", "--uris", uris,
                            "--flight-log", str(d / "flight.csv"), "--summary", str(d / "summary.json"),
                            "--max-speed", "1", "--min-leg", "0.5", "--takeoff-duration", "1", "--land-duration", "1",
                            "--arrival-timeout", "1", "--watchdog", "2", "--quiet"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
    finally:
        sim.terminate()
        sim.wait(timeout=5)
    return d / "flight.csv", d / "summary.json"


def close(pixel, rgb, tol=14):
    return all(abs(int(p) - int(c)) <= tol for p, c in zip(pixel, rgb))


def to255(c):
    return tuple(round(255 * x) for x in c[:3])


def test_a_flight_log_renders_with_the_drones_at_their_flown_cells(flight, tmp_path):
    render = galopp_render()
    csv_path, summary_path = flight
    summary = json.loads(summary_path.read_text())
    assert summary["completed"] and len(summary["legs"]) == 4  # legs at grid steps 0, 10, 20, 30
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 * 3
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = tmp_path / "render"
    r = subprocess.run([sys.executable, "-m", "galopp.render", "--flight-log", str(csv_path), "--policy", "gs", *TEAM,
                        "--frames", "0,3", "--out", str(out)], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    for f in ("episode.gif", "frame_0000.png", "frame_0003.png", "trajectory.png", "episode.json"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "episode.json").read_text())
    assert s["policy"] == "gs flight" and s["steps"] == 3 and s["grid_steps"] == [0, 10, 20, 30]
    from PIL import Image
    assert Image.open(out / "episode.gif").n_frames == 4
    # The PNG of the last leg: each drone's marker at the cell of its CSV row, the obstacle
    # cell black. The pixel positions come from a drawer with the CLI's PNG settings.
    cfg = render.load_config(None, [TEAM[1], TEAM[3]])
    ep = render.flight_episode(csv_path, cfg, "gs")
    drawer = render.FrameDrawer(ep)
    img = np.asarray(Image.open(out / "frame_0003.png").convert("RGB"))
    last = {int(row["drone"]): (int(row["flown_r"]), int(row["flown_c"])) for row in rows if row["leg"] == "3"}
    assert (ep.positions[3] == np.array([last[i] for i in range(3)])).all()
    assert close(img[drawer.cell_to_pixel(*last[0])], to255(render.ANCHOR_COLOR))
    for k in (1, 2):
        if ep.localized[3, k] and last[k] != last[0]:
            assert close(img[drawer.cell_to_pixel(*last[k])], to255(render.AUXILIARY_COLOR)), k
    assert ep.localized[3, 1:].any()
    assert close(img[drawer.cell_to_pixel(14, 14)], (0, 0, 0), 2)  # open_room's central block
    # A cell no drone ever stood on, far from them: not a drone's colour.
    far = (29, 0)
    assert min(np.abs(ep.positions - np.array(far)).sum(-1).min(axis=1)) > 5
    assert not close(img[drawer.cell_to_pixel(*far)], to255(render.ANCHOR_COLOR), 40)
    assert not close(img[drawer.cell_to_pixel(*far)], to255(render.AUXILIARY_COLOR), 40)


def test_a_flight_log_needs_the_flights_seed_and_team(flight, tmp_path):
    galopp_render()
    csv_path, _ = flight
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    other_seed = subprocess.run([sys.executable, "-m", "galopp.render", "--flight-log", str(csv_path), "--policy", "gs",
                                 *TEAM, "--seed", "1", "--out", str(tmp_path)], capture_output=True, text=True, env=env)
    assert other_seed.returncode != 0 and "leg 0 (grid step 0) predicted cells" in other_seed.stderr
    other_team = subprocess.run([sys.executable, "-m", "galopp.render", "--flight-log", str(csv_path), "--policy", "gs",
                                 "--set", "num_agents=3", "--set", "num_anchors=2", "--out", str(tmp_path)],
                                capture_output=True, text=True, env=env)
    assert other_team.returncode != 0 and "pass the flight's config" in other_team.stderr
