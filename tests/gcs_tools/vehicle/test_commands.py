"""gcs_tools.vehicle.commands (glmav-gcs arm | disarm | takeoff | land | mode, and what every
vehicle subcommand shares) against the autopilot's real FlightManager + GcsSurface in memory
(the flying_client fixture): exit codes, the progress lines, the vehicle's state afterwards, and
bad usage that exits 2 before any link is opened."""

from __future__ import annotations

import argparse

import pytest

from autopilot.commander.modes import Mode
from gcs_tools.vehicle import commands as cm

SPEC = "udpin:127.0.0.1:45999"  # never opened: connect is the in-memory vehicle here


@pytest.fixture
def vehicle(flying_client, monkeypatch):
    """The in-memory vehicle behind every subcommand's ``connect``; records the calls."""
    c, link, fm = flying_client
    calls = []

    def connect(spec, timeout, *, target_system=None):
        calls.append((spec, timeout, target_system))
        return c

    monkeypatch.setattr(cm, "connect", connect)
    return c, fm, calls


def _out(capsys):
    cap = capsys.readouterr()
    return cap.out.splitlines(), cap.err


def test_arm_takeoff_land_disarm_as_a_user_runs_them(vehicle, capsys):
    c, fm, calls = vehicle
    assert cm.arm_main(["--connect", SPEC, "--timeout", "2"]) == 0
    assert _out(capsys) == (["system 1: armed"], "")
    assert fm.armed() and calls == [(SPEC, 2.0, None)]
    assert cm.takeoff_main(["3", "--connect", SPEC]) == 0
    assert _out(capsys)[0] == ["system 1: taking off to 3 m", "system 1: at 3 m"]
    lp = c.latest("LOCAL_POSITION_NED")
    assert abs(-lp.z - 3.0) <= cm.TAKEOFF_TOLERANCE_M
    assert cm.mode_main(["hold", "--connect", SPEC]) == 0
    assert _out(capsys)[0] == ["system 1: mode HOLD"] and fm.mode is Mode.HOLD
    assert cm.land_main(["--connect", SPEC, "--max-time", "60"]) == 0
    assert _out(capsys)[0] == ["system 1: landing", "system 1: landed and disarmed"]
    assert not fm.armed()
    assert cm.disarm_main(["--connect", SPEC]) == 0  # already disarmed: accepted
    assert _out(capsys)[0] == ["system 1: disarmed"]


def test_takeoff_no_wait_returns_after_the_ack(vehicle, capsys):
    c, fm, _ = vehicle
    assert cm.arm_main(["--connect", SPEC]) == 0
    assert cm.takeoff_main(["5", "--no-wait", "--connect", SPEC]) == 0
    assert _out(capsys)[0] == ["system 1: armed", "system 1: taking off to 5 m"]
    assert fm.mode is Mode.TAKEOFF


def test_a_goal_not_reached_in_time_exits_1_with_one_line(vehicle, capsys):
    assert cm.arm_main(["--connect", SPEC]) == 0
    capsys.readouterr()
    assert cm.takeoff_main(["50", "--max-time", "1", "--connect", SPEC]) == 1
    out, err = _out(capsys)
    assert out == ["system 1: taking off to 50 m"]
    assert err == "glmav-gcs: altitude 50 m not reached within 1 s\n"


def test_a_refused_command_exits_1_naming_the_reason(vehicle, capsys):
    _, fm, _ = vehicle
    assert cm.takeoff_main(["3", "--connect", SPEC]) == 1  # disarmed
    out, err = _out(capsys)
    assert out == [] and err.startswith("glmav-gcs: takeoff refused") and "disarmed" in err
    assert err.count("\n") == 1 and not fm.armed()


@pytest.mark.parametrize("main, argv, message", [
    (cm.takeoff_main, ["0"], "argument ALT: must be a finite number > 0, got '0'"),
    (cm.takeoff_main, ["nan"], "argument ALT: must be a finite number > 0, got 'nan'"),
    (cm.takeoff_main, ["3", "--max-time", "-1"], "argument --max-time: must be a finite"),
    (cm.arm_main, ["--timeout", "x"], "argument --timeout: not a number: 'x'"),
    (cm.arm_main, ["--target-system", "0"], "--target-system: must be 1-255, got 0"),
    (cm.arm_main, ["--connect", "tcp::1"], "expected tcp:HOST:PORT"),
    (cm.mode_main, ["FLIP"], "unknown mode 'FLIP'"),
    (cm.land_main, ["now"], "unrecognized arguments: now"),
])
def test_bad_usage_exits_2_with_one_line_and_opens_nothing(vehicle, capsys, main, argv, message):
    _, _, calls = vehicle
    assert main(argv) == 2
    out, err = _out(capsys)
    assert out == [] and err.startswith("glmav-gcs: ") and message in err, err
    assert err.count("\n") == 1
    assert calls == []  # nothing opened, nothing sent


def test_number_arguments():
    assert cm.positive("2.5") == 2.5 and cm.finite("-3") == -3.0
    for bad, why in (("0", "> 0"), ("-1", "> 0"), ("inf", "> 0"), ("x", "not a number")):
        with pytest.raises(argparse.ArgumentTypeError, match=why):
            cm.positive(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="must be finite, got 'nan'"):
        cm.finite("nan")


def test_link_options_and_their_defaults():
    a = cm.link_parser("arm", "test").parse_args([])
    assert (a.connect, a.timeout, a.target_system) == ("udpin:127.0.0.1:14540", 5.0, None)
    a = cm.link_parser("arm", "test").parse_args(["--connect", SPEC, "--target-system", "7"])
    assert (a.connect, a.target_system) == (SPEC, 7)
