"""RTL_TYPE (PX4 v1.14 codes): 0 home or a rally point (PX4's default), 1 a rally point or the
mission landing (home only if neither), 3 the closest of home, the rally points and the mission
landing; 2 (the mission path) is refused as a parameter. Known answers: the destination by
horizontal distance, a return that lands on the mission's NAV_LAND point, the PARAM_SET answers."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.navigator.rtl import destination, mission_landing
from glmav.mission import MissionStep
from tests.autopilot.commander.test_fence_rtl_land import fly_logged
from tests.autopilot.commander.test_px4_parity import hovering
from tests.autopilot.mavlink.test_params import param_set
from tests.gcs_surface import Link, M, fly, make, of_type

NAN = math.nan
HOME = (0.0, 0.0, 0.0)
LANDING = (18.0, 0.0, 0.0)
RALLY = ((-30.0, 0.0, -8.0), (10.0, 5.0, -8.0))


@pytest.mark.parametrize("rtl_type, p, rally, landing, name", [
    (0.0, (20.0, 0.0), (), LANDING, "home"),  # type 0 ignores the mission landing
    (0.0, (9.0, 4.0), RALLY, LANDING, "rally point 1"),
    (1.0, (1.0, 0.0), (), LANDING, "mission landing"),  # not home, though nearer
    (1.0, (-20.0, 0.0), RALLY, LANDING, "rally point 0"),
    (1.0, (1.0, 0.0), (), None, "home"),  # neither: home
    (3.0, (1.0, 0.0), RALLY, LANDING, "home"),
    (3.0, (15.0, 0.0), RALLY, LANDING, "mission landing"),
    (3.0, (9.0, 4.0), RALLY, LANDING, "rally point 1"),
    (3.0, (9.0, 0.0), (), LANDING, "home"),  # a tie: the earlier candidate
])
def test_destination_is_the_nearest_candidate_of_the_type(rtl_type, p, rally, landing, name):
    got, where = destination((*p, -8.0), HOME, rally, rtl_type, landing)
    assert got == name
    want = {"home": HOME, "mission landing": landing}.get(name)
    if name.startswith("rally point"):
        want = rally[int(name.split()[-1])]
    assert where == want


def test_mission_landing_is_the_last_land_item_with_a_position():
    wp = MissionStep("WAYPOINT", (5.0, 5.0, -5.0))
    assert mission_landing([wp]) is None
    assert mission_landing([wp, MissionStep("LAND", (3.0, -4.0, 0.0)), wp,
                            MissionStep("LAND", (7.0, 2.0, 0.0))]) == (7.0, 2.0, 0.0)
    assert mission_landing([MissionStep("LAND", (3.0, -4.0, 0.0)),
                            MissionStep("LAND", (NAN, NAN, 0.0))]) is None  # "land here"


def test_rtl_type_1_lands_on_the_missions_landing_point():
    """Hovering at (5, 0) with a mission whose NAV_LAND is at (15, 10): the return goes there
    (not home, 5 m away), climbs to the return altitude, flies, descends, lands, disarms."""
    cfg = FlightConfig(rtl_type=1.0, rtl_return_alt_m=6.0)
    fm, t, p = hovering(5.0, cfg)
    assert fm.set_mission([MissionStep("WAYPOINT", (15.0, 0.0, -5.0)),
                           MissionStep("LAND", (15.0, 10.0, 0.0))], t).ok
    assert fm.reposition(t, (5.0, 0.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 15.0, p0=p)
    fm.pop_events()
    assert fm.return_to_launch(t).ok
    log = fly_logged(fm, t, p, 90.0)
    texts = [x for _, _, _, e in log for x in e]
    assert texts[:2] == ["RTL: to mission landing", "Mode RTL"]
    assert "Disarmed: landed" in texts and not fm.armed()
    assert_allclose(log[-1][1][:2], (15.0, 10.0), atol=1e-6)
    assert min(p[2] for _, p, _, _ in log) <= -6.0 + 1e-6  # at the return altitude


@pytest.mark.parametrize("value, ok", [(0.0, True), (1.0, True), (3.0, True), (2.0, False),
                                       (4.0, False), (0.5, False)])
def test_rtl_type_parameter_accepts_the_implemented_codes_only(value, ok):
    s, fm = make()
    msgs = param_set(Link(), s, "RTL_TYPE", value)
    v = of_type(msgs, "PARAM_VALUE")[0]
    assert v.param_id == "RTL_TYPE"
    assert v.param_value == (value if ok else 0.0) == fm.config.rtl_type
    text = "".join(m.text for m in of_type(msgs, "STATUSTEXT"))
    if ok:
        assert text == ""
    else:
        assert text.startswith("Param refused: RTL_TYPE: must be one of [0.0, 1.0, 3.0]")
        assert ("not implemented" in text) == (value == 2.0)
    assert M.MAV_PARAM_TYPE_REAL32 == v.param_type
