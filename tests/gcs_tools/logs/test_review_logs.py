"""Review of PX4-style and ArduPilot-style tlogs, a PX4 ULog and this project's launch flight,
against the known flights of tests/review_fixtures.py and the recorded logs in
tests/gcs_tools/logs/data/."""

import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pymavlink import mavutil

from gcs_tools.logs.review import main, review
from tests import review_fixtures as F

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    d = tmp_path_factory.mktemp("flights")
    out = {}
    for ap in ("px4", "ardupilot"):
        F.write_flight(d / f"{ap}.tlog", ap)
        out[ap] = d / f"{ap}.tlog"
    return out


def _segments(res):
    return {s.name: m for s, m in res.segment_metrics[1]}


def test_px4_tlog_modes_events_and_segment_metrics(flights, tmp_path):
    res = review(flights["px4"], tmp_path, figures=False)
    log = res.logs[1]
    assert log.autopilot == "PX4"
    changes = [(0.0 if t == F.T_START else t, n) for t, n in log.modes]
    assert changes == [(0.0, "POSCTL"), (2.0, "AUTO_TAKEOFF"), (8.0, "OFFBOARD"),
                       (28.0, "AUTO_LAND")]
    # the vehicle clock, though the wall stamps run 4x faster
    for t, text in F.EVENTS.items():
        hit = [te for te, x in log.events if x.endswith(text)]
        assert_allclose(hit, [t], rtol=0, atol=1e-9)
    assert (2.0, True) in log.armed and (34.0, False) in log.armed
    seg = _segments(res)
    for mode, key in (("AUTO_TAKEOFF", "takeoff"), ("OFFBOARD", "circle"),
                      ("AUTO_LAND", "land")):
        e = float(np.linalg.norm(F.OFFSETS[key]))
        assert_allclose([seg[mode]["rms_position_error_m"], seg[mode]["max_position_error_m"]],
                        e, atol=2e-6)
    assert "POSCTL" not in seg  # no reference on the ground
    m = res.metrics[1]
    assert_allclose(m["rms_roll_error_rad"], F.ROLL_RAD, atol=1e-6)
    assert_allclose(m["rms_yaw_error_rad"], 0.0, atol=1e-6)
    # the whole flight, not only the referenced part
    pos = log.tracks["position"]
    assert pos.t[0] == F.T_START and pos.t[-1] == F.T_END
    html = res.html.read_text()
    for name in ("AUTO_TAKEOFF", "OFFBOARD", "AUTO_LAND", "Takeoff detected"):
        assert name in html
    assert "no battery" not in html and "no actuator outputs" in html


def test_ardupilot_tlog_global_setpoint_nav_errors_params(flights, tmp_path):
    res = review(flights["ardupilot"], tmp_path, figures=False)
    log = res.logs[1]
    assert log.autopilot == "ArduPilot"
    assert [n for _, n in log.modes] == ["STABILIZE", "GUIDED", "LAND"]
    assert [t for t, _ in log.modes][1:] == [2.0, 28.0]
    for t, text in F.EVENTS.items():
        assert_allclose([te for te, x in log.events if x.endswith(text)], [t], atol=1e-9)
    seg = _segments(res)
    n_take, n_circle = 6 * 20, 20 * 20  # samples of each phase in GUIDED
    expect = math.sqrt((n_take * 0.2**2 + n_circle * 0.1**2) / (n_take + n_circle))
    # lat/lon in 1e-7 deg: ~1 cm quantisation
    assert_allclose(seg["GUIDED"]["rms_position_error_m"], expect, atol=5e-3)
    assert "LAND" not in seg  # ArduCopter's LAND sends no target here
    m = res.metrics[1]
    assert_allclose(m["rms_alt_error_m"], math.sqrt(n_take * 0.04 / (n_take + n_circle)),
                    rtol=1e-6)
    assert_allclose(m["rms_xtrack_error_m"], math.sqrt(n_circle * 0.01 / (n_take + n_circle)),
                    rtol=1e-6)
    assert log.params == pytest.approx(F.PARAMS, rel=1e-6)
    assert log.actuator_unit.startswith("PWM") and len(log.tracks["actuators"].cols) == 4
    assert log.has("gps") and log.has("battery")
    html = res.html.read_text()
    assert "WPNAV_SPEED" in html and "ArduCopter V4.5.1" in html


def test_px4_ulog(tmp_path):
    res = review(DATA / "px4_sample_cut.ulg", tmp_path, figures=False, write_json=True)
    log = res.logs[1]
    assert log.source == "ulog" and log.autopilot == "PX4"
    names = [n for _, n in log.modes]
    assert {"AUTO_LOITER", "AUTO_TAKEOFF", "AUTO_RTL"} <= set(names)
    assert any("Takeoff detected" in x for _, x in log.events)  # a PX4 event, decoded offline
    assert len(log.params) == 875
    m = res.metrics[1]
    assert m["samples"] > 100 and 0.0 < m["rms_position_error_m"] < 1.0
    # event times are the ULog's own timestamps
    ts = [t for t, x in log.events if "Takeoff detected" in x][0]
    assert log.time_span()[0] <= ts <= log.time_span()[1]
    assert (tmp_path / "metrics.json").exists()


def _expected_event_times(path):
    """Independent of the review: pymavlink's parser, the last time_boot_ms before each
    STATUSTEXT from the vehicle."""
    mlog = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    last, out = None, []
    while (msg := mlog.recv_match()) is not None:
        if hasattr(msg, "time_boot_ms"):
            last = msg.time_boot_ms * 1e-3
        elif msg.get_type() == "STATUSTEXT":
            out.append((last, msg.text))
    return out


def test_launch_flight_whole_path_and_phases(tmp_path):
    path = DATA / "launch_flight.tlog"
    res = review(path, tmp_path, figures=False)
    (sysid,) = res.sysids
    log = res.logs[sysid]
    names = [n for _, n in log.modes]
    assert names[:3] == ["AUTO_READY (LAUNCH)", "AUTO_VTOL_TAKEOFF (RECOVER)",
                         "AUTO_LOITER (HOLD)"]
    pos = log.tracks["position"]
    assert pos.t[0] == 0.0 and -pos["z"].max() < 1.0 and -pos["z"].min() > 100.0  # the arc
    got = [(t, x.split("] ", 1)[1]) for t, x in log.events if x.startswith("[")]
    for t, text in _expected_event_times(path):
        assert any(abs(t - tg) < 1e-9 and xg == text for tg, xg in got), (t, text)
    # metrics only where the reference is (after the hand-over), the page shows it all
    s = res.series[sysid]
    assert s.t_boot_s[0] > [t for t, n in log.modes if "HOLD" in n][0] - 0.5
    html = res.html.read_text()
    assert "AUTO_READY (LAUNCH)" in html and "Launch detected" in html


def test_compare_two_flights(flights, tmp_path):
    res = review(flights["px4"], tmp_path, figures=False, compare=flights["ardupilot"])
    a, b = res.metrics[1], res.compare.metrics[1]
    html = res.html.read_text()
    assert "ardupilot.tlog - px4.tlog" in html
    delta = b["rms_position_error_m"] - a["rms_position_error_m"]
    assert f"{delta:.4g}" in html
    assert "shifted by +0.000 s" in html  # both references start at 2 s


def test_compare_aligns_a_late_flight(flights, tmp_path):
    """The same flight recorded with a vehicle clock 100 s later lines up at +/-100 s."""
    from gcs_tools.logs.tlog import read_tlog, write_records

    recs, _ = read_tlog(flights["px4"])
    late = tmp_path / "late.tlog"
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for r in recs:
        msg = mav.decode(bytearray(r.frame))
        if hasattr(msg, "time_boot_ms"):
            msg.time_boot_ms += 100_000
        out.append((r.t_us, msg.pack(mav)))
    write_records(late, out)
    res = review(flights["px4"], tmp_path / "o", figures=False, compare=late)
    assert "shifted by -100.000 s" in res.html.read_text()
    assert res.compare.metrics[1]["rms_position_error_m"] == pytest.approx(
        res.metrics[1]["rms_position_error_m"], rel=1e-9)


def test_cli_compare_and_no_reference(flights, tmp_path, capsys):
    assert main([str(flights["px4"]), "-o", str(tmp_path / "c"), "--compare",
                 str(flights["ardupilot"]), "--no-png"]) == 0
    out = capsys.readouterr().out
    assert "compare (system 1): rms position error" in out
    # a log without any reference still reviews, and says so
    from gcs_tools.logs.tlog import read_tlog, write_records

    recs, _ = read_tlog(flights["px4"])
    noref = tmp_path / "noref.tlog"
    write_records(noref, [r for r in recs if r.msgid not in (
        mavutil.mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
        mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET)])
    assert main([str(noref), "-o", str(tmp_path / "n"), "--no-png"]) == 0
    assert "no position reference in the log: no tracking metrics" in capsys.readouterr().out
    html = (tmp_path / "n" / "report.html").read_text()
    assert "No reference in the log: no tracking metrics." in html
    assert "no position setpoint" in html


def test_another_components_heartbeat_does_not_flip_the_modes(flights, tmp_path):
    """A companion computer (component 191) sending HEARTBEATs with its own custom_mode in the
    same system: the timeline stays the autopilot's."""
    from gcs_tools.logs.tlog import read_tlog, write_records

    recs, _ = read_tlog(flights["px4"])
    comp = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    out = []
    for r in recs:
        out.append((r.t_us, r.frame))
        if r.msgid == mavutil.mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            out.append((r.t_us, comp.heartbeat_encode(18, 12, 1, 7 << 16, 4).pack(comp)))
    two = tmp_path / "two.tlog"
    write_records(two, out)
    ref = review(flights["px4"], tmp_path / "a", figures=False).logs[1]
    got = review(two, tmp_path / "b", figures=False).logs[1]
    assert got.modes == ref.modes and got.armed == ref.armed


def test_a_log_spanning_a_reboot_reviews_the_last_boot(flights, tmp_path):
    """Two boots of the vehicle in one tlog (time_boot_ms starts again): the last one is
    reviewed, whole, and the page says so."""
    from gcs_tools.logs.tlog import read_tlog, write_records

    recs, _ = read_tlog(flights["px4"])
    early = [(r.t_us - 10**9, r.frame) for r in recs[: len(recs) // 3]]  # a first, short boot
    both = tmp_path / "both.tlog"
    write_records(both, early + [(r.t_us, r.frame) for r in recs])
    ref = review(flights["px4"], tmp_path / "a", figures=False)
    got = review(both, tmp_path / "b", figures=False)
    assert got.logs[1].modes == ref.logs[1].modes
    assert got.metrics[1] == pytest.approx(ref.metrics[1], nan_ok=True)
    (note,) = [n for n in got.logs[1].notes if "restarted" in n]
    assert f"from log record {len(early)}" in note
