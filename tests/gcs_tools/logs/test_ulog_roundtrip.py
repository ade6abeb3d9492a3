"""The ULog the logger writes beside its tlog: PX4 topics that pyulog reads back with the same
series as the tlog; and the logger writing it when recording ends."""

import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pyulog import ULog

from gcs_tools.logs import logger
from gcs_tools.logs.mavlog import read_mavlink_log
from gcs_tools.logs.review import review
from gcs_tools.logs.tlog import read_tlog
from gcs_tools.logs.ulog_read import read_ulog
from gcs_tools.logs.ulog_write import quat_from_euler, ulogs_beside
from tests import review_fixtures as F
from tests.procs import free_port


@pytest.fixture(scope="module")
def px4_tlog(tmp_path_factory):
    p = tmp_path_factory.mktemp("ulog") / "flight.tlog"
    F.write_flight(p, "px4")
    return p


def test_pyulog_reads_px4_topics_with_the_tlog_series(px4_tlog):
    (ulg,) = ulogs_beside(px4_tlog)
    assert ulg.name == "flight.ulg"
    (tl,), _ = read_mavlink_log(px4_tlog)
    u = ULog(str(ulg))  # pyulog itself, field by field
    assert not u.file_corruption
    d = {x.name: x.data for x in u.data_list}
    lp = d["vehicle_local_position"]
    pos = tl.tracks["position"]
    assert_allclose(lp["timestamp"] * 1e-6, pos.t, rtol=0, atol=1e-9)
    for k in ("x", "y", "z", "vx", "vy", "vz"):
        np.testing.assert_array_equal(lp[k], pos[k].astype(np.float32))
    att = tl.tracks["attitude"]
    q = np.column_stack([d["vehicle_attitude"][f"q[{k}]"] for k in range(4)])
    assert_allclose(q, quat_from_euler(att.stack("roll", "pitch", "yaw")), atol=1e-7)
    sp = tl.tracks["position_setpoint"]
    ts = d["trajectory_setpoint"]
    for k, ax in enumerate("xyz"):
        np.testing.assert_array_equal(ts[f"position[{k}]"], sp[ax].astype(np.float32))
    assert np.isnan(ts["velocity[0]"]).all()
    navs = d["vehicle_status"]["nav_state"]
    assert set(navs.tolist()) == {2, 17, 14, 18}  # POSCTL, AUTO_TAKEOFF, OFFBOARD, AUTO_LAND
    msgs = {m.message: m.timestamp * 1e-6 for m in u.logged_messages}
    for t, text in F.EVENTS.items():
        assert_allclose(msgs[text], t, atol=1e-9)
    # and our reader, through pyulog: the same FlightLog
    (ul,) = read_ulog(ulg)
    assert ul.modes == tl.modes and ul.armed == tl.armed
    assert [(round(t, 6), x) for t, x in ul.events] == [(round(t, 6), x) for t, x in tl.events]
    for name, tr in tl.tracks.items():
        other = ul.tracks[name]
        assert_allclose(other.t, tr.t, atol=1e-9)
        for k, v in tr.cols.items():
            assert_allclose(other[k], v, atol=2e-7 if name.startswith("attitude") else 0,
                            err_msg=f"{name}.{k}")


def test_review_of_the_ulog_equals_the_review_of_the_tlog(px4_tlog, tmp_path):
    (ulg,) = ulogs_beside(px4_tlog)
    a = review(px4_tlog, tmp_path / "t", figures=False)
    b = review(ulg, tmp_path / "u", figures=False)
    for k, v in a.metrics[1].items():
        assert b.metrics[1][k] == pytest.approx(v, abs=1e-6, nan_ok=True), k
    assert [s.name for s, _ in a.segment_metrics[1]] == [s.name for s, _ in b.segment_metrics[1]]


def _ulog_info() -> str | None:
    beside = Path(sys.executable).parent / "ulog_info"  # the venv's console script
    return str(beside) if beside.exists() else shutil.which("ulog_info")


@pytest.mark.processes  # runs pyulog's ulog_info
@pytest.mark.skipif(_ulog_info() is None, reason="pyulog's ulog_info not installed")
def test_pyulog_tools_open_it(px4_tlog):
    (ulg,) = ulogs_beside(px4_tlog)
    out = subprocess.run([_ulog_info(), str(ulg)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "vehicle_local_position" in out.stdout and "trajectory_setpoint" in out.stdout


def test_the_logger_writes_the_ulog_when_recording_ends(px4_tlog, tmp_path):
    port = free_port(socket.SOCK_DGRAM)
    frames = [r.frame for r in read_tlog(px4_tlog)[0]]
    out = tmp_path / "rec.tlog"

    def send():
        time.sleep(0.5)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for k, fr in enumerate(frames):
                s.sendto(fr, ("127.0.0.1", port))
                if k % 200 == 0:
                    time.sleep(0.005)

    th = threading.Thread(target=send)
    th.start()
    rc = logger.main(["--connect", f"udpin:127.0.0.1:{port}", "--out", str(out),
                      "--idle-exit", "1.5", "--duration", "60"])
    th.join()
    assert rc == 0
    ulg = tmp_path / "rec.ulg"
    (ul,) = read_ulog(ulg)
    (tl,), _ = read_mavlink_log(out)
    assert ul.modes == tl.modes
    assert len(ul.tracks["position"]) == len(tl.tracks["position"]) > 0
