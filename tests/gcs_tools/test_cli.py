"""glmav-gcs vehicle subcommands without a vehicle: exit codes, one-line errors, nothing sent for
bad input; the setpoint CSV loader and its interpolation."""

from __future__ import annotations

import math
import select
import socket

import pytest

from gcs_tools import cli
from gcs_tools.plans.files import PlanError
from gcs_tools.vehicle.setpoint import Setpoint, load_setpoints_csv, sample
from tests.procs import free_port


@pytest.fixture
def listener():
    """A UDP socket the CLI is pointed at (``udp:127.0.0.1:PORT``): it sees anything sent."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s, f"udp:127.0.0.1:{s.getsockname()[1]}"
    s.close()


def nothing_received(sock, wait_s=0.3) -> bool:
    r, _, _ = select.select([sock], [], [], wait_s)
    return not r


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


@pytest.mark.parametrize("sub", ["upload", "fly"])
def test_bad_mission_file_exits_2_naming_file_line_field_and_sends_nothing(
        sub, tmp_path, listener, capsys):
    sock, spec = listener
    bad = tmp_path / "m.csv"
    bad.write_text("command,x_m,y_m,z_m\nTAKEOFF,0,0,-3\nWAYPOINT,1,nan,-3\n")
    assert cli.main([sub, str(bad), "--connect", spec, "--timeout", "1"]) == 2
    assert one_error_line(capsys) == f"glmav-gcs: {bad}:3: y_m: NaN not allowed here"
    plan = tmp_path / "m.plan"
    plan.write_text('{"fileType": "Plan", "mission": {"items": [\n'
                    '{"type": "SimpleItem", "command": 22, "frame": 1, "doJumpId": 1,\n'
                    ' "params": [0, 0, 0, null, 0, 0, -3]},\n'
                    '{"type": "SimpleItem", "command": 16, "frame": 1, "doJumpId": 1,\n'
                    ' "params": [0, 0, 0, null, 1, 0, -3]}]}}\n')
    assert cli.main([sub, str(plan), "--connect", spec]) == 2
    assert one_error_line(capsys) == (f"glmav-gcs: {plan}:4: seq: duplicate sequence number 1 "
                                      "(first on line 2)")
    assert cli.main([sub, str(tmp_path / "missing.plan"), "--connect", spec]) == 2
    assert "missing.plan:0: file: not found" in one_error_line(capsys)
    assert nothing_received(sock)


def test_bad_setpoint_csv_exits_2_and_sends_nothing(tmp_path, listener, capsys):
    sock, spec = listener
    bad = tmp_path / "sp.csv"
    bad.write_text("t_s,x_m,y_m,z_m\n0,0,0,-2\n# a comment\n\n1,1,0,-2\n1,2,0,-2\n")
    assert cli.main(["setpoint", "--csv", str(bad), "--connect", spec]) == 2
    assert one_error_line(capsys) == f"glmav-gcs: {bad}:6: t_s: not increasing (1 after 1)"
    assert nothing_received(sock)


@pytest.mark.parametrize("argv, fragment", [
    (["mode", "FOO"], "unknown mode 'FOO' (one of HOLD, TAKEOFF, LAND, MISSION, OFFBOARD"),
    (["takeoff", "-3"], "ALT"),
    (["takeoff", "nan"], "must be a finite number > 0"),
    (["param", "set", "WP_SPEED_M_S"], "usage: param set NAME VALUE"),
    (["param", "set", "WP_SPEED_M_S", "inf"], "VALUE: must be finite"),
    (["param", "get", "A_NAME_LONGER_THAN_16"], "1-16 ASCII characters"),
    (["param", "frob"], "invalid choice"),
    (["setpoint", "1", "2"], "expected X Y Z"),
    (["setpoint", "0", "0", "5"], "altitude -5 m above home is outside [0, 500] m"),
    (["setpoint", "0", "0", "-5", "--rate", "1000"], "--rate: must be in [1, 100] Hz"),
    (["download", "out.txt"], "out.txt: the output must be a .plan or .waypoints file"),
    (["arm", "--connect", "udpin:127.0.0.1"], "expected udpin:HOST:PORT"),
    (["arm", "--timeout", "0"], "--timeout"),
    (["arm", "--target-system", "300"], "--target-system: must be 1-255"),
])
def test_bad_usage_exits_2_with_one_line(argv, fragment, listener, capsys):
    sock, spec = listener
    if "--connect" not in argv:
        argv = argv + ["--connect", spec]
    assert cli.main(argv) == 2
    line = one_error_line(capsys)
    assert line.startswith("glmav-gcs") and fragment in line
    assert nothing_received(sock, 0.05)


def test_download_refuses_to_overwrite(tmp_path, listener, capsys):
    out = tmp_path / "m.plan"
    out.write_text("keep")
    assert cli.main(["download", str(out), "--connect", listener[1]]) == 2
    assert "exists (use --overwrite)" in one_error_line(capsys)
    assert out.read_text() == "keep"


@pytest.mark.parametrize("argv", [["arm"], ["param", "list"], ["setpoint", "1", "0", "-2"]])
def test_no_vehicle_exits_1_with_the_timeout_message(argv, capsys):
    spec = f"udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}"
    assert cli.main(argv + ["--connect", spec, "--timeout", "1"]) == 1
    assert one_error_line(capsys) == f"glmav-gcs: no heartbeat on {spec} within 1 s"


def test_dispatcher_lists_and_rejects(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for sub in ("upload", "download", "clear", "arm", "disarm", "takeoff", "land", "mode",
                "param", "setpoint", "fly"):
        assert sub in cli.SUBCOMMANDS and f" {sub}" in out
    assert cli.main(["frobnicate"]) == 2
    assert "unknown subcommand 'frobnicate'" in one_error_line(capsys)


# --- setpoint CSV ------------------------------------------------------------------------------


def test_setpoint_csv_loads_and_interpolates(tmp_path):
    f = tmp_path / "sp.csv"
    f.write_text("# timed setpoints\nt_s,x_m,y_m,z_m,yaw_deg\n0,0,0,-2,170\n2,4,0,-2,-170\n"
                 "4,4,2,-4,-170\n")
    sps = load_setpoints_csv(f)
    assert [s.t_s for s in sps] == [0, 2, 4] and sps[1].p_ned == (4, 0, -2)
    assert sample(sps, -1.0).p_ned == (0, 0, -2)  # before the first row: the first row
    mid = sample(sps, 1.0)
    assert mid.p_ned == pytest.approx((2, 0, -2))
    # 170 deg -> -170 deg the short way: through 180, not through 0
    assert abs(mid.yaw_rad) == pytest.approx(math.pi)
    assert math.degrees(sample(sps, 0.5).yaw_rad) == pytest.approx(175.0)
    assert sample(sps, 3.0).p_ned == pytest.approx((4, 1, -3))
    assert sample(sps, 99.0).p_ned == (4, 2, -4)
    no_yaw = [Setpoint(0.0, (0, 0, -1), None), Setpoint(1.0, (1, 0, -1), None)]
    assert sample(no_yaw, 0.25) == Setpoint(0.25, (0.25, 0.0, -1.0), None)


@pytest.mark.parametrize("text, where", [
    ("t_s,x_m,y_m\n0,0,0\n", ":1: z_m: missing column"),
    ("t_s,x_m,y_m,z_m,speed\n", ":1: speed: unknown column"),
    ("t_s,x_m,y_m,z_m\n1,0,0,-1\n0.5,0,0,-1\n", ":3: t_s: not increasing (0.5 after 1)"),
    ("t_s,x_m,y_m,z_m\n-1,0,0,-1\n", ":2: t_s: must be >= 0"),
    ("t_s,x_m,y_m,z_m\n0,0,0,inf\n", ":2: z_m: must be finite"),
    ("t_s,x_m,y_m,z_m\n0,0,0,-600\n", ":2: z_m: altitude 600 m above home is outside"),
    ("t_s,x_m,y_m,z_m,yaw_deg\n0,0,0,-1,\n", ":2: yaw_deg: missing"),
    ("t_s,x_m,y_m,z_m\n0,0,0\n", ":2: row: expected 4 fields, got 3"),
    ("t_s,x_m,y_m,z_m\n", ":1: rows: no setpoints"),
])
def test_setpoint_csv_errors_name_file_line_field(tmp_path, text, where):
    f = tmp_path / "sp.csv"
    f.write_text(text)
    with pytest.raises(PlanError) as exc:
        load_setpoints_csv(f)
    assert str(exc.value).startswith(str(f) + where)
