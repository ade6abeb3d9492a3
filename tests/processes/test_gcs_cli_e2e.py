"""glmav-gcs against the real processes (glmav-sitl + glmav-autopilot on loopback, ground start).

Each vehicle uses a random instance K in 30..90 whose UDP ports are free (sysid 1 + K, scripts
on udpin:127.0.0.1:14540+K); the CLI runs as its own process, as a user runs it. The vehicle's
state afterwards is read with plain pymavlink, independently of gcs_tools.vehicle.client.
"""

from __future__ import annotations

import contextlib
import math
import random
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from tests.procs import ROOT, Proc, free_instance, free_port

pytestmark = pytest.mark.processes
M = mavutil.mavlink
GOLDEN = ROOT / "tests" / "golden"
_LIVE: set[int] = set()  # instances of the vehicles up now (the module's realtime one, say)


def _instance() -> int:
    ks = list(range(30, 91))
    random.shuffle(ks)
    k = free_instance(ks, _LIVE)
    if k is None:
        pytest.skip("no free vehicle instance in 30..90")
    return k


@contextlib.contextmanager
def vehicle(speed: float):
    """sitl + autopilot (robust preset, ground scenario); yields (spec, sysid)."""
    k, port = _instance(), free_port()
    _LIVE.add(k)
    sitl = Proc("sitl.server", "--scenario", "ground", "--speed", str(speed), "--port",
                str(port))
    ap = None
    try:
        assert sitl.wait_for("listening", 20), sitl.text()
        ap = Proc("autopilot.server", "--scenario", "ground", "--preset", "robust",
                  "--sim-port", str(port), "--instance", str(k))
        assert ap.wait_for("connected to the simulator", 20), ap.text()
        yield f"udpin:127.0.0.1:{14540 + k}", 1 + k
    finally:
        for p in (ap, sitl):
            if p is not None:
                p.terminate()
        _LIVE.discard(k)


def gcs(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs_tools.cli", *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def ok(cp: subprocess.CompletedProcess) -> str:
    assert cp.returncode == 0, cp.stdout + cp.stderr
    return cp.stdout


def vehicle_state(spec: str, sysid: int, seconds: float = 3.0) -> dict:
    """The last HEARTBEAT, EXTENDED_SYS_STATE and LOCAL_POSITION_NED heard (plain pymavlink)."""
    conn = mavutil.mavlink_connection(spec, source_system=254, source_component=191)
    got: dict = {}
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and len(got) < 3:
            m = conn.recv_match(type=["HEARTBEAT", "EXTENDED_SYS_STATE", "LOCAL_POSITION_NED"],
                                blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == sysid:
                got[m.get_type()] = m
    finally:
        conn.close()
    return got


@pytest.fixture(scope="module")
def realtime_vehicle():
    with vehicle(speed=1.0) as v:
        yield v


def test_param_set_out_of_range_exits_1_and_the_vehicle_keeps_its_value(realtime_vehicle):
    spec, _ = realtime_vehicle
    cp = gcs("param", "set", "WP_SPEED_M_S", "50", "--connect", spec)
    assert cp.returncode == 1, cp.stdout + cp.stderr
    assert cp.stderr.startswith("glmav-gcs: WP_SPEED_M_S = 50 refused, vehicle kept 1 (")
    assert "<= 20 m/s" in cp.stderr and cp.stderr.count("\n") == 1
    assert ok(gcs("param", "get", "WP_SPEED_M_S", "--connect", spec)).strip() == "1"
    assert ok(gcs("param", "set", "wp_speed_m_s", "1.25", "--connect", spec)).strip() \
        == "WP_SPEED_M_S = 1.25"
    listing = ok(gcs("param", "list", "--connect", spec)).splitlines()
    values = dict(line.split() for line in listing)
    assert values["WP_SPEED_M_S"] == "1.25" and len(values) > 30
    ok(gcs("param", "set", "WP_SPEED_M_S", "1", "--connect", spec))


@pytest.mark.parametrize("name", ["gcs_roundtrip_local.plan", "gcs_roundtrip_global.plan"])
def test_download_writes_the_plan_that_was_uploaded(realtime_vehicle, tmp_path, name):
    """Golden: upload a .plan, download it from the vehicle: the same file, byte for byte."""
    spec, sysid = realtime_vehicle
    golden = GOLDEN / name
    out = ok(gcs("upload", str(golden), "--connect", spec))
    assert out.strip().endswith("MISSION_ACK ACCEPTED") and f"system {sysid}" in out
    back = tmp_path / name
    ok(gcs("download", str(back), "--connect", spec))
    assert back.read_text() == golden.read_text()
    ok(gcs("clear", "--connect", spec))
    empty = ok(gcs("download", "-", "--connect", spec))
    assert '"items": []' in empty


def test_setpoint_reaches_a_point(realtime_vehicle):
    spec, sysid = realtime_vehicle
    ok(gcs("arm", "--connect", spec))
    out = ok(gcs("takeoff", "2", "--connect", spec, "--max-time", "60"))
    assert "at 2 m" in out
    target = (1.0, -1.0, -2.5)
    out = ok(gcs("setpoint", *map(str, target), "--yaw", "45", "--hold", "1", "--connect", spec,
                 "--max-time", "60"))
    assert "mode OFFBOARD" in out and "reached (1, -1, -2.5) within 0.3 m" in out
    assert out.strip().endswith("mode HOLD")
    st = vehicle_state(spec, sysid)
    lp, hb = st["LOCAL_POSITION_NED"], st["HEARTBEAT"]
    assert math.dist((lp.x, lp.y, lp.z), target) < 0.3
    assert hb.custom_mode == (4 << 16) | (3 << 24) and hb.base_mode & 128  # HOLD, armed
    out = ok(gcs("land", "--connect", spec, "--max-time", "60"))
    assert "landed and disarmed" in out


@pytest.mark.slow
def test_fly_a_five_item_mission_ends_landed_and_disarmed(tmp_path):
    mission = tmp_path / "square.csv"
    mission.write_text("command,x_m,y_m,z_m,hold_s\nTAKEOFF,0,0,-2.5,0\nWAYPOINT,2,0,-2.5,0\n"
                       "WAYPOINT,2,2,-2.5,1\nWAYPOINT,0,2,-2.5,0\nLAND,0,2,0,0\n")
    with vehicle(speed=3.0) as (spec, sysid):
        cp = gcs("fly", str(mission), "--connect", spec, "--max-time", "120", timeout=240)
        assert cp.returncode == 0, cp.stdout + cp.stderr
        lines = cp.stdout.splitlines()
        reached = [ln for ln in lines if " reached (" in ln]
        assert [ln.split(" item ")[1].split()[0] for ln in reached] == ["0", "1", "2", "3", "4"]
        assert lines[0].endswith("uploaded 5 items") and lines[-1].endswith("landed and disarmed")
        st = vehicle_state(spec, sysid)
        hb, ess, lp = st["HEARTBEAT"], st["EXTENDED_SYS_STATE"], st["LOCAL_POSITION_NED"]
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert ess.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        assert math.dist((lp.x, lp.y), (0.0, 2.0)) < 0.5 and lp.z > -0.3
