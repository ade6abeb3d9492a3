"""The autopilot's local origin from the simulator's first fix (autopilot.navigation.origin):
known geodetic offsets, the check of a given ``--home``, and AutopilotCore flying a world that
only the simulator was told about."""

from __future__ import annotations

import dataclasses
import math

import pytest
from numpy.testing import assert_allclose

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.navigation.origin import (
    HOME_MATCH_M,
    HomeMismatch,
    distance_m,
    origin_of_fix,
    resolve_origin,
)
from autopilot.runtime import AutopilotCore
from experiments.closed_loop import make_cores
from glmav.frames import EARTH_RADIUS_M, geodetic_to_ned_xyz
from glmav.mav import hil
from glmav.mav.codec import StreamParser
from glmav.mav.units import rad_from_degE7
from glmav.params import load_vehicle
from sitl.scenario import load_scenario
from sitl.wire import SimWire

R = math.radians
ZURICH = (R(47.397742), R(8.545594), 488.0)  # the scenarios' home (PX4 SITL's)
SEVILLA = (R(37.3891), R(-5.9845), 12.0)  # tests/golden/takeoff_here.waypoints' home
ONE_MDEG_M = EARTH_RADIUS_M * R(0.001)  # 0.001 deg of latitude on the project's sphere


def test_a_fix_at_home_keeps_the_configured_home_exactly():
    o = resolve_origin(ZURICH, (0.0, 0.0, 0.0), ZURICH, given=True)
    assert o.home == ZURICH and o.source == "configured" and o.offset_m == 0.0


def test_an_airborne_start_is_its_reference_anchor_above_the_origin():
    fix = (ZURICH[0], ZURICH[1], ZURICH[2] + 100.0)  # the paper's p0: 100 m up
    assert origin_of_fix(fix, (0.0, 0.0, -100.0)) == ZURICH
    o = resolve_origin(fix, (0.0, 0.0, -100.0), ZURICH, given=False)
    assert o.home == ZURICH and o.source == "configured"


def test_a_start_point_off_the_origin_moves_it_back():
    fix = (R(47.4), R(8.5), 500.0)
    o = origin_of_fix(fix, (50.0, -30.0, -2.0))
    n, e, d = geodetic_to_ned_xyz(*fix, o)  # the fix about the origin: the start point
    assert_allclose((n, e, d), (50.0, -30.0, -2.0), atol=1e-9)
    assert_allclose(distance_m(fix, o), math.sqrt(50.0**2 + 30.0**2 + 2.0**2), rtol=1e-9)


def test_the_wire_quantisation_keeps_the_configured_home():
    # the fix as HIL_STATE_QUATERNION carries it: degE7 and mm
    q = tuple(rad_from_degE7(round(math.degrees(a) * 1e7)) for a in ZURICH[:2])
    fix = (*q, round(ZURICH[2] * 1e3) * 1e-3 + 10.0)
    o = resolve_origin(fix, (0.0, 0.0, -10.0), ZURICH, given=True)
    assert o.home == ZURICH and 0.0 <= o.offset_m < 0.01  # one step: 1.1 cm / 2 per axis


@pytest.mark.parametrize("given", [False, True])
def test_a_fix_beyond_the_tolerance_is_another_place(given):
    fix = (ZURICH[0] + R(0.001), ZURICH[1], ZURICH[2])  # 111.19 m north
    assert_allclose(distance_m(ZURICH, fix), ONE_MDEG_M, rtol=1e-9)
    assert ONE_MDEG_M > HOME_MATCH_M
    if given:
        with pytest.raises(HomeMismatch, match=r"^--home 47\.3977420,8\.5455940,488\.000 is "
                                               r"111\.2 m from home as the simulator's first fix "
                                               r"puts it \(47\.3987420,8\.5455940,488\.000\)"):
            resolve_origin(fix, (0.0, 0.0, 0.0), ZURICH, given=True)
    else:
        o = resolve_origin(fix, (0.0, 0.0, 0.0), ZURICH, given=False)
        assert o.home == fix and o.source == "fix"
        assert_allclose(o.offset_m, ONE_MDEG_M, rtol=1e-9)


def test_within_the_tolerance_a_given_home_is_the_override():
    fix = (ZURICH[0] + (HOME_MATCH_M - 0.5) / EARTH_RADIUS_M, ZURICH[1], ZURICH[2])  # 4.5 m N
    o = resolve_origin(fix, (0.0, 0.0, 0.0), ZURICH, given=True)
    assert o.home == ZURICH and o.source == "configured"
    assert_allclose(o.offset_m, HOME_MATCH_M - 0.5, rtol=1e-9)


def test_sevilla_is_reported_in_km():
    with pytest.raises(HomeMismatch, match=" is 1627 km from home "):
        resolve_origin(SEVILLA, (0.0, 0.0, 0.0), ZURICH, given=True)


def _fly(home_given: bool, steps: int = 400):
    """hover: the simulator at Sevilla, the autopilot with the scenario's (Zurich) home."""
    scenario = load_scenario("hover")
    scenario = dataclasses.replace(scenario, home=dataclasses.replace(
        scenario.home, lat_deg=37.3891, lon_deg=-5.9845, alt_m=12.0))
    plan = load_flight_plan("hover")
    sim, ap0 = make_cores(scenario, plan, load_gains("robust"), load_vehicle(),
                          load_vehicle(nominal=True))
    seen = []
    ap = AutopilotCore(ap0.vehicle, ap0.controller, ap0.flight, plan.home.geodetic_rad(),
                       start_ned_m=plan.start_ned_m, home_given=home_given,
                       on_origin=seen.append)
    wire = SimWire(sim.vehicle, sim.home)
    to_ap, to_sim = StreamParser(), StreamParser()
    worst = 0.0
    for _ in range(steps):
        for f in to_sim.feed(ap.handle(to_ap.feed(wire.sensor_frames(sim.sensors())))):
            if f.msgid == hil.MSG_ID_HIL_ACTUATOR_CONTROLS:
                sim.u = wire.actuator_command([f])
        worst = max(worst, math.dist(ap.meas.p_ned_m, sim.x[0:3]))
        sim.step()
    return sim, ap, seen, worst


def test_the_core_flies_where_only_the_simulator_was_told():
    sim, ap, seen, worst = _fly(home_given=False)
    assert len(seen) == 1 and seen[0].source == "fix" and ap.home == seen[0].home
    assert_allclose(distance_m(ap.home, SEVILLA), 0.0, atol=0.01)  # within the wire's step
    assert worst < 0.02  # the measured position is the simulator's, about its home
    assert_allclose(sim.x[0:3], (0.0, 0.0, -10.0), atol=0.05)  # still hovering at 10 m


def test_the_core_refuses_a_given_home_the_fix_contradicts():
    with pytest.raises(HomeMismatch, match=" is 1627 km from home "):
        _fly(home_given=True, steps=1)
