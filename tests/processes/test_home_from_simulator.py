"""Only the simulator is told where the world is (PX4_HOME_LAT/LON/ALT): a mission drawn in
Sevilla, 1627 km from the scenarios' home, flies with ``glmav-sitl --home`` alone; a plain
``glmav-autopilot`` takes its origin and home from the simulator's first fix. An autopilot
``--home`` the fix contradicts is a one-line error at start, exit 2."""

from __future__ import annotations

import pytest

from tests.processes.test_gcs_cli_e2e import GOLDEN, _instance, gcs, ok
from tests.procs import Proc, free_port

pytestmark = [pytest.mark.processes, pytest.mark.slow]
PLAN = GOLDEN / "takeoff_here.waypoints"  # drawn in Sevilla


def test_a_mission_drawn_far_away_flies_with_only_the_simulator_given_its_home():
    home = ok(gcs("fly", "--home-from-plan", str(PLAN))).strip()
    assert home == "37.3891000,-5.9845000,12.000"
    k, port = _instance(), free_port()
    sitl = Proc("sitl.server", "--scenario", "ground", "--home", home, "--speed", "4",
                "--port", str(port))
    ap = None
    try:
        assert sitl.wait_for("listening", 20), sitl.text()
        ap = Proc("autopilot.server", "--scenario", "ground", "--preset", "robust",
                  "--sim-port", str(port), "--instance", str(k))
        assert ap.wait_for("from the simulator's first fix (1627 km from the scenario's)", 30), \
            ap.text()
        assert f"home {home} from the simulator's first fix" in ap.text()
        cp = gcs("fly", str(PLAN), "--connect", f"udpin:127.0.0.1:{14540 + k}",
                 "--max-time", "200", timeout=600)
        out = cp.stdout
        assert cp.returncode == 0, out + cp.stderr + ap.text()[-3000:]
        reached = [int(ln.split(" item ")[1].split()[0]) for ln in out.splitlines()
                   if " reached (" in ln]
        assert reached[:3] == [0, 1, 2], out  # takeoff, then the two waypoints drawn there
        assert out.splitlines()[-1].endswith("landed and disarmed"), out
    finally:
        for p in (ap, sitl):
            if p is not None:
                p.terminate()


def test_an_autopilot_home_the_first_fix_contradicts_is_an_error_at_start():
    k, port = _instance(), free_port()
    sitl = Proc("sitl.server", "--scenario", "ground", "--home", "37.3891,-5.9845,12",
                "--speed", "4", "--port", str(port))
    ap = None
    try:
        assert sitl.wait_for("listening", 20), sitl.text()
        ap = Proc("autopilot.server", "--scenario", "ground", "--home", "47.397742,8.545594,488",
                  "--sim-port", str(port), "--instance", str(k), "--no-gcs")
        assert ap.wait(60) == 2, ap.text()
        last = ap.text().splitlines()[-1]
        assert last == ("glmav-autopilot: --home 47.3977420,8.5455940,488.000 is 1627 km from "
                        "home as the simulator's first fix puts it "
                        "(37.3891000,-5.9845000,12.000): give glmav-sitl the same --home, or "
                        "drop the autopilot's"), ap.text()
        assert "Failsafe" not in ap.text() and "sensor messages" not in ap.text()
    finally:
        for p in (ap, sitl):
            if p is not None:
                p.terminate()
