"""Connection-string options of the processes: bad strings exit 2 with one line, an
unreachable zenoh router exits 1 with one line (no traceback), mixed old/new options refused."""

from __future__ import annotations

import pytest

from autopilot import server as ap_server
from gcs_tools.logs import logger
from sitl import server as sitl_server
from tests.procs import free_port


def _one_line(capsys, prefix: str) -> str:
    cap = capsys.readouterr()
    err = cap.err + cap.out
    assert err.startswith(prefix), err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("argv, fragment", [
    (["--link", "zenoh:?bogus=1"], "unknown zenoh option 'bogus'"),
    (["--link", "tcp:127.0.0.1:4560"], "the simulator's link is tcpin:HOST:PORT or zenoh:"),
    (["--link", "udpin:127.0.0.1:0"], "the simulator's link is tcpin:HOST:PORT or zenoh:"),
    (["--link", "zenoh:?mode=peer&connect=127.0.0.1:7447"], "bad zenoh endpoint"),
    (["--link", "zenoh:?sysid=9"], "sysid=9 in the connection string, but this vehicle's sysid"),
    (["--link", "tcpin:127.0.0.1:4560", "--port", "4561"], "--link replaces --host/--port"),
    (["--port", "70000"], "--port: must be in [0, 65535]"),
])
def test_sitl_bad_link_exits_2(argv, fragment, capsys):
    assert sitl_server.main(["--scenario", "hover", *argv]) == 2
    assert fragment in _one_line(capsys, "glmav-sitl: ")


@pytest.mark.parametrize("argv, fragment", [
    (["--sim", "tcpin:127.0.0.1:4560"], "the autopilot's sim link is tcp:HOST:PORT or zenoh:"),
    (["--sim", "zenoh:?queue=0"], "bad queue='0'"),
    (["--sim", "tcp:127.0.0.1:4560", "--sim-port", "4561"], "--sim replaces --sim-host"),
    (["--gcs", "tcp:127.0.0.1:5760"], "a ground-station link is udp:, udpin: or zenoh:"),
    (["--gcs", "udp:127.0.0.1:0"], "port 0 is only allowed for listening"),
    (["--gcs", "zenoh:?sysid=3"], "sysid=3, but this vehicle's sysid is 1"),
    (["--gcs", "udp:127.0.0.1:14550", "--gcs-host", "0.0.0.0"], "--gcs replaces --gcs-host"),
    (["--gcs", "udp:127.0.0.1:14550", "--no-gcs"], "--gcs and --no-gcs"),
])
def test_autopilot_bad_links_exit_2(argv, fragment, capsys):
    assert ap_server.main(["--scenario", "hover", *argv]) == 2
    assert fragment in _one_line(capsys, "glmav-autopilot: ")


def test_no_router_is_a_runtime_failure(capsys, tmp_path):
    """zenoh clients need a router: nobody listens on the port -> exit 1, one line."""
    bus = f"zenoh:?mode=client&connect=tcp/127.0.0.1:{free_port()}"
    assert ap_server.main(["--scenario", "hover", "--sim", bus, "--no-gcs"]) == 1
    assert "did not open" in _one_line(capsys, "glmav-autopilot: ")
    assert sitl_server.main(["--scenario", "hover", "--link", bus]) == 1
    assert "did not open" in _one_line(capsys, "glmav-sitl: ")
    assert logger.main(["--connect", bus, "--out", str(tmp_path / "x.tlog")]) == 1
    assert "did not open" in _one_line(capsys, "glmav-gcs log: ")


@pytest.mark.parametrize("spec, fragment", [
    ("zenoh:?mode=sideways", "bad mode='sideways'"),
    ("udp:127.0.0.1:14550", "expected udpin:HOST:PORT or zenoh:"),
])
def test_logger_bad_connect_exits_2(spec, fragment, capsys, tmp_path):
    assert logger.main(["--connect", spec, "--out", str(tmp_path / "x.tlog")]) == 2
    assert fragment in _one_line(capsys, "glmav-gcs log: ")
