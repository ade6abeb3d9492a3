"""The navigator alone and the commander's mode tables: the parameter contract FlightConfig
meets, the references of hold / takeoff / land from known starting points, and the tables that
say which modes a user may select."""

from __future__ import annotations

import dataclasses
import typing

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import ENTRIES, MODE_REQUESTS, REFERENCES, FlightManager, Mode
from autopilot.navigator.navigator import Navigator
from autopilot.navigator.params import NavigatorParams
from glmav.signals import Measurement


def at(t, p=(0.0, 0.0, -5.0)):
    return Measurement(t, p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_flight_config_meets_the_navigator_parameter_contract():
    wanted = typing.get_type_hints(NavigatorParams)
    fields = {f.name: f.type for f in dataclasses.fields(FlightConfig)}
    for name in wanted:
        assert name in fields, name
        assert isinstance(getattr(FlightConfig(), name), float), name


def test_hold_from_rest_stays_at_the_point_and_idles_on_the_ground():
    nav = Navigator(FlightConfig())
    nav.enter_hold(0.0, at(0.0), armed=True)
    for k in range(1, 50):
        ref = nav.hold_reference(0.02 * k, at(0.02 * k), grounded=False)
    assert_allclose(ref.p[0], (0.0, 0.0, -5.0), atol=1e-12)
    assert_allclose(ref.p[1], (0.0, 0.0, 0.0), atol=1e-12)
    assert nav.hold_reference(1.0, at(1.0), grounded=True) is None
    assert nav.last_reference is None


@pytest.mark.parametrize("kind, speed", [("takeoff", "climb_speed_m_s"),
                                         ("land", "land_speed_m_s")])
def test_takeoff_and_land_move_vertically_at_their_speed_limit(kind, speed):
    """From rest at 5 m: a takeoff to 15 m climbs, a landing descends, each at most at its
    prefilter's speed, N and E unchanged; the takeoff is reached within the acceptance radius."""
    c = FlightConfig()
    nav = Navigator(c)
    m = at(0.0)
    if kind == "takeoff":
        nav.enter_takeoff(0.0, m, True, ((0.0, 0.0, -15.0), 0.0))
    else:
        nav.enter_land(0.0, m, True)
    vz = []
    for k in range(1, 1500):
        ref = nav.glide_reference(0.02 * k, m)
        m = at(0.02 * k, ref.p[0])
        vz.append(ref.p[1][2])
        if kind == "takeoff" and nav.takeoff_reached(m) is not None:
            break
    assert_allclose(ref.p[0][:2], (0.0, 0.0), atol=1e-12)
    assert max(abs(v) for v in vz) <= getattr(c, speed) + 1e-9
    assert max(abs(v) for v in vz) >= getattr(c, speed) - 1e-3  # and reaches it
    if kind == "takeoff":
        assert abs(m.p_ned_m[2] + 15.0) <= c.accept_radius_m
    else:
        assert m.p_ned_m[2] > 0.0  # the landing target lies below the ground


def test_mode_tables_cover_the_modes():
    """Every mode has a reference; LAUNCH and RECOVER are not requestable; the modes with a
    request of their own are entered through it."""
    assert set(REFERENCES) == set(Mode)
    assert set(MODE_REQUESTS) == set(Mode) - {Mode.LAUNCH, Mode.RECOVER}
    assert set(ENTRIES) == {Mode.HOLD, Mode.TAKEOFF, Mode.LAND, Mode.OFFBOARD, Mode.MISSION,
                            Mode.RTL}
    fm = FlightManager()
    fm.reference(at(0.0, (0.0, 0.0, 0.0)))
    for mode in (Mode.LAUNCH, Mode.RECOVER):
        res = fm.set_mode(mode, 0.0)
        assert not res.ok and res.reason == f"{mode.value} rejected: launch sequence"
    res = fm.set_mode(Mode.TAKEOFF, 0.0)  # the takeoff request's own check
    assert not res.ok and res.reason == "Takeoff denied: disarmed"
