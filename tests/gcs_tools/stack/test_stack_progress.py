"""glmav-stack up's progress line: the pure formatting, the .tlog tail it reads the vehicles'
clock and mode from, the refresh policy (in place on a terminal, plain lines otherwise), and a
real run printing it."""

from __future__ import annotations

import io
import math
import subprocess
import sys

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.logs.tlog import TlogWriter
from gcs_tools.stack.stack import ProgressLine, TlogTail, VehicleStatus, format_progress
from glmav.px4_modes import custom_mode
from tests.procs import ROOT, free_instance

NAN = math.nan


@pytest.mark.parametrize("wall, vehicles, rtf, line", [
    (3.04, {}, NAN, "glmav-stack:    3.0 s wall, waiting for telemetry"),
    (3.0, {1: VehicleStatus(NAN, "HOLD")}, NAN, "glmav-stack:    3.0 s wall, waiting for "
                                               "telemetry"),
    (12.25, {1: VehicleStatus(120.04, "TRAJECTORY")}, 9.84,
     "glmav-stack:   12.2 s wall, t =   120.0 s simulated,   9.8x real time | "
     "sysid 1 TRAJECTORY"),
    (60.0, {3: VehicleStatus(30.0, "LAND"), 2: VehicleStatus(31.5, "")}, NAN,
     "glmav-stack:   60.0 s wall, t =    30.0 s simulated,     ?x real time | "
     "sysid 2 ?, sysid 3 LAND"),  # the slowest vehicle's time; sysids in order
])
def test_format_progress(wall, vehicles, rtf, line):
    assert format_progress(wall, vehicles, rtf) == line


def _frames(sysid: int, t_ms: int, mode: str) -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    return [
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                          0, custom_mode(mode), 4, 3).pack(mav),
        mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                          0, 0, 0, 3).pack(gcs),  # a ground station: not counted
        mavlink.MAVLink_local_position_ned_message(t_ms, 1.0, 2.0, -3.0, 0, 0, 0).pack(mav),
        mavlink.MAVLink_attitude_message(t_ms - 5, 0, 0, 0, 0, 0, 0).pack(mav),  # older: kept
    ]


def test_the_tail_reads_clock_and_mode_as_the_log_grows(tmp_path):
    path = tmp_path / "flight.tlog"
    tail = TlogTail(path)
    assert tail.poll() == {}  # not written yet
    with TlogWriter(path) as w:
        for f in _frames(1, 12_500, "HOLD"):
            w.write(f)
        assert tail.poll() == {1: VehicleStatus(12.5, "HOLD")}
        for f in _frames(2, 3_000, "MISSION") + _frames(1, 14_000, "LAND"):
            w.write(f)
        assert tail.poll() == {1: VehicleStatus(14.0, "LAND"), 2: VehicleStatus(3.0, "MISSION")}


def test_a_record_cut_in_two_waits_for_its_rest(tmp_path):
    path = tmp_path / "flight.tlog"
    with TlogWriter(path) as w:
        for f in _frames(1, 7_000, "RTL"):
            w.write(f)
    data = path.read_bytes()
    tail = TlogTail(path)
    for cut in (5, 17, len(data) - 3):  # inside a timestamp, a header, the last CRC
        tail = TlogTail(path)
        tail.feed(data[:cut])
        tail.feed(data[cut:])
        assert tail.vehicles == {1: VehicleStatus(7.0, "RTL")}, cut


class _Tail:
    def __init__(self, samples):
        self.samples = iter(samples)

    def poll(self):
        return next(self.samples)


def test_plain_lines_every_interval_and_the_real_time_factor():
    now = [100.0]
    out = io.StringIO()
    st = [{1: VehicleStatus(t, "HOLD")} for t in (10.0, 60.0, 70.0)]
    p = ProgressLine(_Tail(st), out, tty=False, plain_s=10.0, clock=lambda: now[0])
    for t in (100.0, 105.0, 109.9):  # nothing before the first interval
        now[0] = t
        p.tick()
    assert out.getvalue() == ""
    now[0] = 110.0
    p.tick()
    now[0] = 120.0
    p.tick()  # 50 s simulated in 10 s of wall time
    now[0] = 122.0
    p.close()  # the last line, always
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in out.getvalue()
    # the first line's factor is over the run so far (10 s simulated in 10 s), then per interval
    assert "  1.0x real time" in lines[0] and "  5.0x real time" in lines[1], lines
    assert lines[2].startswith("glmav-stack:   22.0 s wall, t =    70.0 s simulated,   5.0x")


def test_a_terminal_line_is_refreshed_in_place():
    now = [0.0]
    out = io.StringIO()
    st = [{1: VehicleStatus(t, "TRAJECTORY")} for t in (0.5, 1.0)]
    p = ProgressLine(_Tail(st), out, tty=True, clock=lambda: now[0])
    p.tick()
    now[0] = 0.2
    p.tick()  # within 0.5 s: not redrawn
    now[0] = 0.6
    p.close()
    text = out.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and text.count("\n") == 1
    assert "t =     1.0 s simulated,   0.8x real time" in text  # 0.5 s simulated in 0.6 s


@pytest.mark.processes
def test_a_run_prints_its_progress(tmp_path):
    k = free_instance(range(161, 181))
    assert k is not None, "no free vehicle instance in 161..180"
    cp = subprocess.run([sys.executable, "-m", "gcs_tools.stack.stack", "up", "--scenario",
                         "circle", "--preset", "paper", "--duration", "4", "--first-instance",
                         str(k), "--run-dir", str(tmp_path / "run")],
                        cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert cp.returncode == 0, cp.stdout + cp.stderr
    lines = [ln for ln in cp.stdout.splitlines() if " s wall, t = " in ln]
    assert lines, cp.stdout
    last = lines[-1]  # the closing line: the whole flight, in TRAJECTORY
    assert f"| sysid {k + 1} TRAJECTORY" in last, cp.stdout
    t = float(last.split(" t = ")[1].split(" s simulated")[0])
    assert 3.0 <= t <= 4.0, last
