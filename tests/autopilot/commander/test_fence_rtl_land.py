"""A geofence breach during RTL or LAND does not interrupt them (PX4: the return or landing
under way already is the safe action); only GF_ACTION 4 (terminate) still stops the motors.

The RTL's path home runs through an uploaded exclusion circle (centre 10 m north, radius 3 m):
the vehicle returns from 20 m north at the return altitude (6 m) straight through it. The LAND
gets a circle uploaded around the vehicle while it descends. Perfect tracking (the measurement
is the last reference)."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import Mode
from glmav.fence import FenceArea
from tests.autopilot.commander.test_px4_parity import hovering
from tests.gcs_surface import fly, meas, step

CIRCLE = FenceArea("circle", False, center=(10.0, 0.0), radius_m=3.0)


def fly_logged(fm, t, p, seconds, dt=0.02):
    """(t, p, mode, event texts) of every step until disarmed or ``seconds`` later."""
    log, v = [], (0.0, 0.0, 0.0)
    for k in range(int(round(seconds / dt))):
        tk = t + (k + 1) * dt
        ref = step(fm, meas(tk, p, v))
        if ref is not None:
            p, v = ref.p[0], ref.p[1]
        log.append((tk, p, fm.mode, [e.text for e in fm.pop_events()]))
        if not fm.armed():
            break
    return log


def rtl_through_the_circle(action):
    cfg = FlightConfig(rtl_return_alt_m=6.0, fence_action=action)
    fm, t, p = hovering(5.0, cfg)
    assert fm.reposition(t, (20.0, 0.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 25.0, p0=p)
    fm.set_fence_areas([CIRCLE])
    assert fm.return_to_launch(t).ok
    fm.pop_events()
    return fm, fly_logged(fm, t, p, 90.0)


@pytest.mark.parametrize("action", [2.0, 3.0, 5.0])  # hold, return, land
def test_rtl_through_an_exclusion_circle_goes_on_home_and_lands(action):
    fm, log = rtl_through_the_circle(action)
    texts = [x for _, _, _, e in log for x in e]
    breach = [x for x in texts if x.startswith("Geofence:")]
    # the breach is reported once, where the path enters the circle (13 m north)
    assert breach == ["Geofence: 0.0 m inside fence exclusion circle 0"]
    t_in, p_in = next((t, p) for t, p, _, e in log if breach[0] in e)
    assert 13.0 - 0.1 <= p_in[0] <= 13.0 and abs(p_in[1]) < 1e-9
    assert not any(x.startswith("Failsafe: geofence") for x in texts)
    # RTL all the way through the circle and home: never another mode while armed
    assert {m for _, _, m, _ in log[:-1]} == {Mode.RTL}
    assert [x for x in texts if x.startswith("RTL:")] == ["RTL: home", "RTL: descend",
                                                         "RTL: land"]
    assert "Disarmed: landed" in texts and not fm.armed()
    assert_allclose(log[-1][1][:2], (0.0, 0.0), atol=1e-6)  # landed at home
    inside = [p for _, p, _, _ in log if math.hypot(p[0] - 10.0, p[1]) < 3.0]
    assert inside and min(p[0] for p in inside) < 7.1  # crossed the whole circle


def test_rtl_through_an_exclusion_circle_with_terminate_stops_the_motors():
    fm, log = rtl_through_the_circle(4.0)
    texts = [x for _, _, _, e in log for x in e]
    assert "Failsafe: geofence, terminating" in texts and not fm.armed()
    assert 10.0 <= log[-1][1][0] <= 13.0  # at the circle's edge


@pytest.mark.parametrize("action", [2.0, 3.0])  # hold, return
def test_land_goes_on_when_a_fence_appears_around_the_vehicle(action):
    fm, t, p = hovering(5.0, FlightConfig(rtl_return_alt_m=6.0, fence_action=action))
    assert fm.reposition(t, (10.0, 0.0, -5.0), None).ok
    t, p, _, _ = fly(fm, t + 0.02, t + 20.0, p0=p)
    assert fm.land(t).ok
    log = fly_logged(fm, t, p, 2.0)
    fm.set_fence_areas([CIRCLE])  # the vehicle is at its centre, 3 m inside
    log = fly_logged(fm, log[-1][0], log[-1][1], 30.0)
    texts = [x for _, _, _, e in log for x in e]
    assert texts[0] == "Geofence: 3.0 m inside fence exclusion circle 0"
    assert {m for _, _, m, _ in log[:-1]} == {Mode.LAND}
    assert not any(x.startswith("Failsafe: geofence") for x in texts)
    assert "Disarmed: landed" in texts
    assert_allclose(log[-1][1][:2], (10.0, 0.0), atol=1e-6)  # straight down
