"""glmav.mission (the one mission item and its validation) and the mission executor seen through
its explicit interface (autopilot.navigation.mission.MissionHost), without a FlightManager."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.navigation.mission import LegLimits, MissionExecutor
from gcs_tools.plans import table
from glmav.frames import EARTH_RADIUS_M
from glmav.mission import ItemError, MissionStep, make_item
from glmav.signals import Measurement


@pytest.mark.parametrize("args, field, problem", [
    (("LOCAL_NED", "NAV_LAND", (1.0, 2.0, 0.0), None, 3.0, 0.0), "hold_s",
     "NAV_LAND has no such parameter (must be 0)"),
    (("LOCAL_NED", "NAV_WAYPOINT", (1.0, math.inf, -2.0), None, 0.0, 0.0), "y_m",
     "must be finite, got inf"),
    (("GLOBAL_RELATIVE_ALT", "NAV_TAKEOFF", (47.0, 8.0, 0.0), None, 0.0, 0.0), "alt_m",
     "takeoff altitude must be above home"),
    (("GLOBAL_RELATIVE_ALT", "NAV_WAYPOINT", (91.0, 8.0, 5.0), None, 0.0, 0.0), "lat_deg",
     "outside [-90, 90]: 91.0"),
    (("LOCAL_NED", "DO_JUMP", (0.0, 0.0, -1.0), None, 0.0, 0.0), "command", "unsupported DO_JUMP"),
])
def test_one_validation_for_files_and_the_wire(args, field, problem):
    # the vehicle sees the field (-> MISSION_ACK code), a file the same field at its line
    with pytest.raises(ItemError) as bare:
        make_item(7, *args)
    assert (bare.value.field, bare.value.problem) == (field, problem)
    with pytest.raises(table.PlanError) as in_file:
        table.make_item("m.csv", 12, 7, *args)
    assert str(in_file.value) == f"m.csv:12: {field}: {problem}"


def test_step_resolves_a_global_item_about_home():
    home = (math.radians(47.0), math.radians(8.0), 400.0)
    it = make_item(0, "GLOBAL_RELATIVE_ALT", "NAV_WAYPOINT", (47.001, 8.0, 12.0), 90.0, 2.0, 0.5)
    st = it.step(home)
    # due north on the sphere: N = R * dlat exactly, E = 0, D = -(altitude above home)
    assert_allclose(st.p_ned_m, (EARTH_RADIUS_M * math.radians(0.001), 0.0, -12.0),
                    rtol=1e-9, atol=1e-6)
    assert (st.command, st.hold_s, st.acceptance_radius_m) == ("WAYPOINT", 2.0, 0.5)
    assert_allclose(st.yaw_rad, math.pi / 2, rtol=1e-15)


def test_step_of_a_local_item_and_a_land_at_zero():
    it = make_item(0, "LOCAL_NED", "NAV_TAKEOFF", (1.0, 2.0, -3.0), None, 0.0, 0.0)
    st = it.step()
    assert st.command == "TAKEOFF" and st.p_ned_m == (1.0, 2.0, -3.0) and math.isnan(st.yaw_rad)
    land = make_item(1, "GLOBAL_RELATIVE_ALT", "NAV_LAND", (0.0, 0.0, 0.0), None, 0.0, 0.0)
    n, e, d = land.step((0.8, 0.1, 400.0)).p_ned_m
    assert math.isnan(n) and math.isnan(e) and d == 0.0  # land where you are
    with pytest.raises(ValueError, match="needs home"):
        make_item(0, "GLOBAL_RELATIVE_ALT", "NAV_WAYPOINT", (47.0, 8.0, 5.0), None, 0.0,
                  0.0).step()


class Host:
    """Records what the executor asks for (a MissionHost)."""

    def __init__(self):
        self.calls = []

    def note(self, t_s, text, reached_seq=None):
        self.calls.append(("note", text, reached_seq))

    def glide_to(self, t_s, kind, target):
        self.calls.append(("glide", kind, target))

    def taking_off(self):
        self.calls.append(("taking_off",))

    def airborne(self):
        self.calls.append(("airborne",))

    def landing(self):
        self.calls.append(("landing",))

    def finished(self, t_s):
        self.calls.append(("finished",))

    def set_home(self, t_s, p_ned):
        pass  # the executor keeps home_ned itself; a host without a home of its own

    def return_to_launch(self, t_s):
        return False  # no RTL mode: the executor flies home and lands


def _at(t, p):
    return Measurement(t, p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_executor_flies_through_its_host():
    ex = MissionExecutor(LegLimits(1.0, 1.0, 0.5, 0.5))
    assert ex.start_refusal(grounded=True) == "no mission"
    ex.load([MissionStep("WAYPOINT", (1.0, 0.0, -2.0))])
    assert ex.start_refusal(grounded=True) == ""  # PX4: climbs first (MIS_TKO_LAND_REQ 0)
    ex.load([MissionStep("LAND", (1.0, 0.0, 0.0))])
    assert ex.start_refusal(grounded=True) == "no item to take off to"
    assert ex.start_refusal(grounded=False) == ""
    ex.load([MissionStep("TAKEOFF", (5.0, 5.0, -2.0)), MissionStep("LAND", (3.0, 0.0, 0.0))])
    host = Host()
    ex.begin(0.0, None, _at(0.0, (0.0, 0.0, 0.0)), host)
    assert host.calls == [("taking_off",), ("note", "Mission item 0: TAKEOFF", None)]
    # a takeoff climbs where it is: the leg ends at N, E of the start, D of the item
    end = ex.leg.start_s + ex.leg.duration_s
    assert_allclose(ex.leg_reference(end).p[0], (0.0, 0.0, -2.0), atol=1e-9)
    host.calls.clear()
    ex.progress(_at(end, (0.0, 0.0, -1.6)), None, host)  # 0.4 m off: inside 0.5 m
    assert host.calls[:3] == [("airborne",), ("note", "Mission item 0 reached", 0),
                              ("note", "Mission item 1: LAND", None)]
    assert ex.current == 1 and not ex.descending
    end = ex.leg.start_s + ex.leg.duration_s
    host.calls.clear()
    ex.progress(_at(end, (3.0, 0.0, -1.6)), None, host)
    assert ex.descending and ex.leg_reference(end) is None
    assert [c[0] for c in host.calls] == ["glide", "landing"] and host.calls[0][1] == "land"
    assert_allclose(host.calls[0][2][0], (3.0, 0.0, 1.0))  # descend below the ground
    host.calls.clear()
    ex.touched_down(_at(end + 5.0, (3.0, 0.0, 0.0)), None, host)
    assert host.calls == [("note", "Mission item 1 reached", 1), ("note", "Mission finished", None),
                          ("finished",)]
    assert ex.done and ex.start_refusal(grounded=False) == "mission complete"
