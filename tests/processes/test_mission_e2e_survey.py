"""A QGroundControl survey flown end to end through the processes, where it was drawn:
``glmav-gcs fly --home-from-plan`` gives the plan's home, glmav-sitl and glmav-autopilot start
there (``--home``, a free vehicle instance), ``glmav-gcs fly`` uploads the mission, fence and
rally points and flies it: every item reached (the survey's stored waypoints in order), the
camera items reported as passed over, the closing NAV_RETURN_TO_LAUNCH lands at home; then
``glmav-gcs download`` to .plan and .waypoints gives back what was uploaded, item by item. A plan
drawn elsewhere is refused before anything is sent, with the --home to use."""

from __future__ import annotations

import math

import pytest

from gcs_tools.plans.files import (
    fence_to_mavlink,
    items_to_mavlink,
    load_plan_file,
    rally_to_mavlink,
)
from tests.gcs_tools.plans.test_formats import fields, same
from tests.processes.test_gcs_cli_e2e import GOLDEN, _instance, gcs, ok, vehicle_state
from tests.procs import Proc, free_port

pytestmark = [pytest.mark.processes, pytest.mark.slow]
SURVEY = GOLDEN / "survey_camera.plan"


def test_survey_flies_at_its_own_home_every_item_reached(tmp_path):
    home = ok(gcs("fly", "--home-from-plan", str(SURVEY))).strip()
    assert home == "46.5191000,6.5668000,375.000"
    k, port = _instance(), free_port()
    sitl = Proc("sitl.server", "--scenario", "ground", "--home", home, "--speed", "4",
                "--port", str(port))
    ap = None
    try:
        assert sitl.wait_for("listening", 20), sitl.text()
        ap = Proc("autopilot.server", "--scenario", "ground", "--home", home, "--preset",
                  "robust", "--sim-port", str(port), "--instance", str(k))
        assert ap.wait_for("connected to the simulator", 20), ap.text()
        spec, sysid = f"udpin:127.0.0.1:{14540 + k}", 1 + k
        # drawn in Sevilla: refused before anything is sent, with the --home to use
        cp = gcs("fly", str(GOLDEN / "takeoff_here.waypoints"), "--connect", spec)
        assert cp.returncode == 2, cp.stdout + cp.stderr
        assert "glmav-sitl --home 37.3891000,-5.9845000,12.000" in cp.stderr
        cp = gcs("fly", str(SURVEY), "--connect", spec, "--max-time", "300", timeout=900)
        out = cp.stdout
        assert cp.returncode == 0, out + cp.stderr + ap.text()[-3000:]
        reached = [int(ln.split(" item ")[1].split()[0]) for ln in out.splitlines()
                   if " reached (" in ln]
        assert reached == list(range(14)), out
        # the camera and gimbal items, each reported as passed over
        for name in ("SET_CAMERA_MODE", "DO_GIMBAL_MANAGER_PITCHYAW", "DO_SET_CAM_TRIGG_DIST",
                     "IMAGE_START_CAPTURE"):
            assert f"vehicle: {name} skipped: no camera" in out, out
        assert "uploaded 5 fence items" in out and "uploaded 2 rally items" in out  # 4 + 1
        assert out.splitlines()[-1].endswith("landed and disarmed")
        st = vehicle_state(spec, sysid)
        lp = st["LOCAL_POSITION_NED"]
        assert math.hypot(lp.x, lp.y) < 0.5 and lp.z > -0.3  # home, on the ground
        assert not st["HEARTBEAT"].base_mode & 128
        # download in both formats: what was uploaded, item by item (mission, fence, rally)
        sent = load_plan_file(SURVEY)
        for name in ("back.plan", "back.waypoints"):
            ok(gcs("download", str(tmp_path / name), "--connect", spec))
            back = load_plan_file(tmp_path / name)
            pairs = [(items_to_mavlink(sent.items, 1, 1), items_to_mavlink(back.items, 1, 1))]
            if name.endswith(".plan"):
                pairs += [(fence_to_mavlink(sent.fence, 1, 1), fence_to_mavlink(back.fence, 1, 1)),
                          (rally_to_mavlink(sent.rally, 1, 1), rally_to_mavlink(back.rally, 1, 1))]
                assert back.home == sent.home
            for a_list, b_list in pairs:
                assert len(a_list) == len(b_list) > 0
                for a, b in zip(a_list, b_list, strict=True):
                    assert same(a, b), (name, fields(a), fields(b))
    finally:
        for p in (ap, sitl):
            if p is not None:
                p.terminate()
