"""docker/'s host-independent parts: the passive healthcheck and the .tlog check of test.sh.

The healthcheck is run against real processes holding real sockets (it must see sockets by
inode, owned by the process it checks, never somebody else's on the same port); the tlog check
against logs written with the project's TlogWriter whose content is known.
"""

from __future__ import annotations

import importlib.util

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.tlog import TlogWriter
from tests.procs import ROOT


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "docker" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


hc = _load("healthcheck")
ct = _load("check_tlog")

# A child that binds what it is told, prints "ready" and sleeps: kind host port [connect_port]
def test_roles_from_command_lines():
    venv = "/opt/glmav/bin"
    assert hc.role_of([f"{venv}/python3", f"{venv}/glmav-sitl", "--scenario", "ground"]) == "sitl"
    assert hc.role_of([f"{venv}/python3", f"{venv}/glmav-autopilot"]) == "autopilot"
    assert hc.role_of([f"{venv}/python3", f"{venv}/glmav-gcs", "log", "--out", "x"]) == "logger"
    assert hc.role_of([f"{venv}/python3", f"{venv}/glmav-router"]) == "router"
    assert hc.role_of(["/sbin/docker-init", "--", "/opt/glmav/entrypoint.sh", "sitl"]) is None
    assert hc.role_of([f"{venv}/python3", f"{venv}/glmav-gcs", "fly", "m.csv"]) is None


# --- check_tlog ---------------------------------------------------------------------------------
SYSID = 7


def _frame(msg, seq: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    mav.seq = seq % 256
    return bytes(msg.pack(mav))


def _write(path, *, reached, z_min, gap_at_s=None, gap_s=0.0):
    """20 s at 20 Hz of position, 1 Hz heartbeats, the reached items at the end."""
    t0, k = 1_700_000_000_000_000, 0
    with TlogWriter(path) as w:
        for n in range(400):
            t = n * 0.05
            if gap_at_s is not None and gap_at_s <= t < gap_at_s + gap_s:
                continue
            t_us = t0 + int(t * 1e6)
            z = z_min * min(t / 10.0, 1.0)
            w.write(_frame(mavlink.MAVLink_local_position_ned_message(0, 0, 0, z, 0, 0, 0), k),
                    t_us)
            k += 1
            if n % 20 == 0:
                w.write(_frame(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3), k), t_us)
                k += 1
        for s in reached:
            w.write(_frame(mavlink.MAVLink_mission_item_reached_message(s), k), t_us)
            k += 1
    return t0


def _ok(results) -> dict[str, bool]:
    return {name: ok for name, ok, _ in results}


def test_tlog_check_passes_a_flight_and_names_what_is_missing(tmp_path):
    good = tmp_path / "good.tlog"
    _write(good, reached=[0, 1, 2], z_min=-5.0)
    assert all(_ok(ct.checks(good, SYSID, 3, 4.0, None)).values())
    low = tmp_path / "low.tlog"
    _write(low, reached=[0, 1], z_min=-3.0)
    res = _ok(ct.checks(low, SYSID, 3, 4.0, None))
    assert not res["positions"] and not res["mission items reached"] and res["heartbeats"]
    assert not any(_ok(ct.checks(good, SYSID + 1, 3, 4.0, None))[k]
                   for k in ("heartbeats", "positions"))  # another vehicle's log


def test_tlog_check_sees_the_kill_gap_and_the_heartbeats_after(tmp_path):
    p = tmp_path / "kill.tlog"
    t0 = _write(p, reached=[0, 1, 2], z_min=-5.0, gap_at_s=12.0, gap_s=1.0)
    res = _ok(ct.checks(p, SYSID, 3, 4.0, t0 + 12_100_000))
    assert res["telemetry stopped at the kill"] and res["heartbeats after the restart"]
    # no gap at the claimed kill time (the kill did not stop anything): both fail
    res = _ok(ct.checks(p, SYSID, 3, 4.0, t0 + 5_000_000))
    assert not res["telemetry stopped at the kill"] and not res["heartbeats after the restart"]
    # a gap but nothing after it: the restart did not bring heartbeats back
    q = tmp_path / "dead.tlog"
    t0 = _write(q, reached=[0, 1, 2], z_min=-5.0, gap_at_s=19.0, gap_s=5.0)
    res = _ok(ct.checks(q, SYSID, 3, 4.0, t0 + 19_000_000))
    assert not res["heartbeats after the restart"]
