"""galopp-cfsim against a client no one here wrote: cflib from PyPI (tested with cflib
0.1.34) over its udp:// driver. Connects (protocol version, log TOC, memory list, param TOC
and values), reads the version and the log TOC, takes off, flies a go_to and lands through
cflib's HighLevelCommander, and checks the simulated positions streamed back through
cflib's own log blocks.

Skips (with the reason) when cflib is not importable or galopp-cfsim is not built; set
GALOPP_CFSIM to the binary, else build/galopp-cfsim is used.
"""
import json
import os
import pathlib
import subprocess
import time

import pytest

import ports  # python/tests/ports.py

cflib = pytest.importorskip("cflib", reason="cflib is not installed (python3 -m pip install cflib==0.1.34)")
import cflib.crtp  # noqa: E402
from cflib.crazyflie import Crazyflie  # noqa: E402
from cflib.crazyflie.log import LogConfig  # noqa: E402
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
CFSIM = pathlib.Path(os.environ.get("GALOPP_CFSIM", ROOT / "build" / "galopp-cfsim"))


def free_port_block(n):
    """A base port with n free UDP ports above it (not 19850: CI may run things there)."""
    return ports.free_port_block(n, 29850, 39850)


@pytest.fixture
def cfsim(tmp_path):
    if not CFSIM.exists():
        pytest.skip(f"galopp-cfsim is not built ({CFSIM}); build it or set GALOPP_CFSIM")
    port = free_port_block(2)
    log = tmp_path / "commands.jsonl"
    proc = subprocess.Popen([str(CFSIM), "--drones", "2", "--port", str(port), "--start", "1.0,1.0;2.0,1.0",
                             "--noise", "0", "--command-log", str(log)], stderr=subprocess.PIPE)
    time.sleep(0.3)
    yield port, log
    proc.terminate()
    proc.wait(timeout=5)


def positions_of(scf, seconds=0.4):
    """Latest stateEstimate.x/y/z and pm.vbat through a cflib log block."""
    latest = {}
    conf = LogConfig(name="pos", period_in_ms=20)
    for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z", "pm.vbat"):
        conf.add_variable(v, "float")
    conf.data_received_cb.add_callback(lambda ts, data, lc: latest.update(data))
    scf.cf.log.add_config(conf)
    conf.start()
    time.sleep(seconds)
    conf.stop()
    conf.delete()
    assert latest, "no log data came through cflib"
    return latest


def test_cflib_connects_flies_and_lands(cfsim):
    port, log = cfsim
    cflib.crtp.init_drivers()
    uri = f"udp://127.0.0.1:{port + 1}"
    with SyncCrazyflie(uri, cf=Crazyflie(rw_cache=None)) as scf:
        scf.wait_for_params()  # the whole connection sequence, params included
        cf = scf.cf
        assert cf.platform.get_protocol_version() == 10
        toc = cf.log.toc.toc
        for group, name in (("stateEstimate", "x"), ("stateEstimate", "y"), ("stateEstimate", "z"), ("pm", "vbat")):
            assert name in toc[group], f"{group}.{name} missing from the log TOC cflib read"
        assert cf.param.get_value("commander.enHighLevel") == "1"

        p = positions_of(scf)
        assert p["stateEstimate.x"] == pytest.approx(2.0, abs=1e-3)  # drone 1's --start
        assert p["stateEstimate.z"] == pytest.approx(0.0, abs=1e-3)
        assert 3.0 < p["pm.vbat"] < 4.3

        hlc = cf.high_level_commander
        hlc.takeoff(0.8, 1.0)
        time.sleep(1.4)
        p = positions_of(scf, 0.2)
        assert p["stateEstimate.z"] == pytest.approx(0.8, abs=0.03)

        hlc.go_to(2.5, 1.5, 0.8, 0.0, 1.5)
        time.sleep(1.9)
        p = positions_of(scf, 0.2)
        assert p["stateEstimate.x"] == pytest.approx(2.5, abs=0.03)
        assert p["stateEstimate.y"] == pytest.approx(1.5, abs=0.03)

        hlc.land(0.0, 1.0)
        time.sleep(1.5)
        p = positions_of(scf, 0.2)
        assert p["stateEstimate.z"] == pytest.approx(0.0, abs=0.02)
        assert p["stateEstimate.x"] == pytest.approx(2.5, abs=0.03)

    events = [json.loads(line) for line in log.read_text().splitlines()]
    mine = [e for e in events if e["drone"] == 1]
    assert [e["event"] for e in mine] == ["takeoff", "go_to", "land", "landed"]
    go = mine[1]
    assert go["command"] == 12  # protocol 10: cflib sent GO_TO_2, as galopp's codec would
    assert (go["x"], go["y"], go["z"], go["duration"]) == pytest.approx((2.5, 1.5, 0.8, 1.5))
    assert all(e["drone"] == 1 for e in events)  # drone 0 was never addressed


def test_cflib_old_protocol_gets_go_to_v1(tmp_path):
    """A firmware reporting protocol 7: cflib falls back to GO_TO (4), which cfsim flies."""
    if not CFSIM.exists():
        pytest.skip(f"galopp-cfsim is not built ({CFSIM})")
    port = free_port_block(1)
    log = tmp_path / "c.jsonl"
    proc = subprocess.Popen([str(CFSIM), "--drones", "1", "--port", str(port), "--protocol", "7", "--noise", "0",
                             "--command-log", str(log)], stderr=subprocess.PIPE)
    try:
        time.sleep(0.3)
        cflib.crtp.init_drivers()
        with SyncCrazyflie(f"udp://127.0.0.1:{port}", cf=Crazyflie(rw_cache=None)) as scf:
            assert scf.cf.platform.get_protocol_version() == 7
            hlc = scf.cf.high_level_commander
            hlc.takeoff(0.5, 0.5)
            time.sleep(0.8)
            hlc.go_to(1.0, 1.0, 0.5, 0.0, 1.0)
            time.sleep(1.4)
            p = positions_of(scf, 0.2)
            assert p["stateEstimate.x"] == pytest.approx(1.0, abs=0.03)
            assert p["stateEstimate.y"] == pytest.approx(1.0, abs=0.03)
            hlc.land(0.0, 0.5)
            time.sleep(0.8)
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    commands = [json.loads(line)["command"] for line in log.read_text().splitlines() if "command" in line]
    assert commands == [7, 4, 8]
