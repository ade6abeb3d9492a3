"""glmav-gcs as a user runs it (python -m gcs_tools.cli in its own process) without a vehicle."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from tests.procs import ROOT, free_port

pytestmark = pytest.mark.processes


@pytest.mark.processes
def test_console_script_no_vehicle(tmp_path):
    """The installed entry point, as a user runs it: exit 1, one line, no traceback."""
    spec = f"udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}"
    plan = tmp_path / "m.csv"
    plan.write_text("command,x_m,y_m,z_m\nTAKEOFF,0,0,-3\nLAND,0,0,0\n")
    cp = subprocess.run([sys.executable, "-m", "gcs_tools.cli", "fly", str(plan), "--connect",
                         spec, "--timeout", "1"], cwd=ROOT, capture_output=True, text=True,
                        timeout=60)
    assert cp.returncode == 1
    assert cp.stderr == f"glmav-gcs: no heartbeat on {spec} within 1 s\n"
    assert cp.stdout == ""
