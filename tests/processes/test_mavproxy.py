"""A real client: MAVProxy in non-interactive mode on the vehicle's ground-station link
(udpin 14550+K of a free instance) while a pymavlink script (tests/e2e_vehicle.Vehicle, on the
script link) flies: MAVProxy fetches every parameter (its saved .parm file has them, with the
values the vehicle reports) and changes the mode to RTL (PX4 AUTO_RTL, custom_mode 4/5), which
the vehicle then flies: it climbs, returns, lands and disarms. Waits are in vehicle time.

The mode change is ``long DO_SET_MODE 1 4 5`` (cmdlong module): MAVProxy 1.8.75's ``mode NAME``
hands PX4's (base, main, sub) tuple to pymavlink's set_mode as one number and fails with
"required argument is not a float" against any PX4 vehicle, this one included."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.commander.config import FlightConfig
from tests.e2e_vehicle import M, Vehicle

pytestmark = pytest.mark.processes
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")
RTL_MODE = (4 << 16) | (5 << 24)


def mavproxy(v: Vehicle, tmp_path: Path, commands: str) -> subprocess.Popen:
    cmd = [sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{14550 + v.k}",
           "--non-interactive", f"--state-basedir={tmp_path}",
           f"--logfile={tmp_path / 'mav.tlog'}", "--default-modules=", f"--cmd={commands}"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, text=True, cwd=tmp_path)


def read_parm(path: Path) -> dict[str, float]:
    out = {}
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and not line.startswith("#"):
            out[parts[0]] = float(parts[1])
    return out


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed (test extra)")
def test_mavproxy_fetches_parameters_and_switches_to_rtl(vehicle, tmp_path):
    v = vehicle
    assert v.ready() is not None, v.logs()
    ack = v.set_param("RTL_RETURN_ALT_M", 4.0)
    assert ack is not None and ack.param_value == 4.0
    assert v.climb_to(2.0, 60.0), v.logs()
    # the commands run at start, before the link is up; "repeat" (misc module) re-sends the
    # mode change every 2 s (a repeated DO_SET_MODE RTL keeps the return going)
    proc = mavproxy(v, tmp_path, "module load param; module load cmdlong; module load misc; "
                    "param fetch; repeat add 2 long DO_SET_MODE 1 4 5")
    try:
        hb = v.wait("HEARTBEAT", lambda m: m.custom_mode == RTL_MODE, 60.0)
        if hb is None:
            proc.terminate()
            pytest.fail(f"no RTL: {proc.communicate(timeout=20)[0][-3000:]}{v.logs()}")
        t0 = v.t_vehicle
        up = v.wait("LOCAL_POSITION_NED", lambda m: m.z < -3.9, 60.0)
        assert up is not None and v.t_vehicle - t0 < 5.0  # climbs 2 m at up to 3 m/s
        down = v.wait("HEARTBEAT", lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED,
                      180.0)
        assert down is not None, v.logs()  # landed and disarmed
        x, y, z = v.position()
        assert math.hypot(x, y) < 0.2 and abs(z) < 0.2
        parm = next(tmp_path.rglob("*.parm"), None)
        assert parm is not None, proc.stdout
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
    params = read_parm(parm)
    assert "Received" in out and "parameters" in out, out
    defaults = FlightConfig()
    assert params["TAKEOFF_ALT_M"] == pytest.approx(defaults.takeoff_alt_m)
    assert params["MAX_SPEED_M_S"] == pytest.approx(defaults.max_speed_m_s)
    assert params["RTL_RETURN_ALT_M"] == pytest.approx(4.0)
    assert "RTL: land" in " ".join(t for _, t in v.texts)
