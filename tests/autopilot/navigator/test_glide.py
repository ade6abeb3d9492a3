"""autopilot.navigator.glide: the prefilter modes' reference. Round trip of a reference through a
prefilter state, what is held, the speed limits of each prefilter, and the OFFBOARD setpoint's
per-axis override, acceleration-only integration and yaw rate."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.failsafe import Setpoint
from autopilot.navigation.prefilter import Prefilter
from autopilot.navigator.glide import Glide, hold_state, state_from_reference
from glmav.signals import Measurement, Reference

CFG = FlightConfig()
DT = 0.02
NAN3 = (math.nan, math.nan, math.nan)


def _meas(t=0.0, p=(0.0, 0.0, 0.0), psi=0.0):
    return Measurement(t, p, (0.0, 0.0, 0.0), (0.0, 0.0, psi), (0.0, 0.0, 0.0))


def _fly(g, t0, seconds, setpoint=None):
    refs = []
    for k in range(1, int(round(seconds / DT)) + 1):
        sp = None if setpoint is None else setpoint._replace(t_s=t0 + k * DT)
        refs.append(g.step(t0 + k * DT, None, None, sp))
    return refs


def test_a_reference_survives_the_round_trip_through_a_prefilter_state():
    ref = Reference(((1.0, -2.0, -3.0), (0.1, 0.2, -0.3), (0.01, 0.0, 0.02), (0.0, 1e-3, 0.0),
                     (2e-4, 0.0, -1e-4)), (0.7, 0.05, -0.01))
    state = state_from_reference(ref)
    assert state.z[5] == (0.1, 0.2, -0.3, 0.05)  # the command row: u = v
    back = Prefilter(3.0, 3.0).reference(state)
    assert back.p == ref.p
    assert_allclose(back.psi, ref.psi, rtol=0.0, atol=4e-16)  # psi wrapped to (-pi, pi]


def test_hold_state_prefers_the_measurement():
    ref = Reference.hold((1.0, 2.0, -3.0), 0.4)
    assert hold_state(ref, _meas(p=(5.0, 6.0, -7.0), psi=-0.2)) == ((5.0, 6.0, -7.0), -0.2)
    assert hold_state(ref, None) == ((1.0, 2.0, -3.0), 0.4)
    assert hold_state(None, None) is None


def test_without_a_state_it_starts_at_rest_at_the_measurement():
    g = Glide(CFG)
    assert g.step(0.0, None, None) is None  # nothing to start from
    first = g.step(1.0, None, _meas(1.0, (2.0, 3.0, -4.0), 0.5))
    assert first == Reference.hold((2.0, 3.0, -4.0), 0.5)  # same time: no step taken yet
    assert g.kind == "main" and g.target[:2] == ((2.0, 3.0, -4.0), 0.5)


def test_glide_runs_the_prefilter_of_its_kind_toward_its_target():
    """The same floats as the prefilter built from the configuration, stepped by hand."""
    g = Glide(CFG)
    g.start(0.0, "climb", ((0.0, 0.0, -3.0), 0.0), None, _meas())
    pf = Prefilter(CFG.climb_speed_m_s, max_accel_m_s2=CFG.max_accel_m_s2,
                   bandwidth_rad_s=CFG.bandwidth_rad_s, max_yaw_rate_rad_s=CFG.yaw_rate_rad_s,
                   max_yaw_accel_rad_s2=CFG.yaw_acc_rad_s2)
    assert g.prefilter == pf
    s = pf.initial_state((0.0, 0.0, 0.0), 0.0)
    for ref in _fly(g, 0.0, 2.0):
        s, want = pf.update(s, (0.0, 0.0, -3.0), 0.0, DT)
        assert ref == want


@pytest.mark.parametrize("kind, target, vmax", [
    ("main", (12.0, 9.0, 0.0), CFG.max_speed_m_s),  # 15 m horizontally
    ("main", (0.0, 0.0, -12.0), CFG.max_climb_m_s),
    ("main", (0.0, 0.0, 12.0), CFG.max_descent_m_s),
    ("climb", (0.0, 0.0, -6.0), CFG.climb_speed_m_s),
    ("land", (0.0, 0.0, 4.0), CFG.land_speed_m_s),
])
def test_each_prefilter_keeps_its_speed_limit_and_arrives(kind, target, vmax):
    g = Glide(CFG)
    g.start(0.0, kind, (target, 0.0), None, _meas())
    refs = _fly(g, 0.0, 30.0)
    speeds = [math.hypot(*r.p[1]) for r in refs]
    assert max(speeds) <= vmax + 1e-9
    assert max(speeds) == pytest.approx(vmax, rel=1e-3)  # long enough to reach it
    assert_allclose(refs[-1].p[0], target, atol=1e-3)
    assert_allclose(refs[-1].p[1], (0.0, 0.0, 0.0), atol=1e-3)


def test_offboard_setpoint_overrides_per_axis_and_nan_axes_hold():
    g = Glide(CFG)
    g.start(0.0, "main", ((0.0, 0.0, -2.0), 0.0), None, _meas(p=(0.0, 0.0, -2.0)))
    sp = Setpoint(0.0, (3.0, math.nan, math.nan), None, None, 0.3, None)
    ref = _fly(g, 0.0, 10.0, sp)[-1]
    assert_allclose(ref.p[0], (3.0, 0.0, -2.0), atol=1e-3)  # E and D held where they were
    assert ref.psi[0] == pytest.approx(0.3, abs=1e-3)


def test_acceleration_only_setpoint_accelerates_up_to_the_speed_limit():
    g = Glide(CFG)
    g.start(0.0, "main", ((0.0, 0.0, -2.0), 0.0), None, _meas(p=(0.0, 0.0, -2.0)))
    sp = Setpoint(0.0, None, None, (0.5, 0.0, math.nan), None, None)
    refs = _fly(g, 0.0, 12.0, sp)
    # the velocity feed-forward integrates 0.5 m/s^2 (the NaN axis is 0): 1 m/s after 2 s ...
    assert refs[99].p[1][0] == pytest.approx(1.0, abs=0.1)
    # ... until the speed limit, which it never exceeds; no vertical drift
    vn = [r.p[1][0] for r in refs]
    assert max(vn) <= CFG.max_speed_m_s + 1e-9 and vn[-1] == pytest.approx(3.0, abs=1e-3)
    assert max(abs(r.p[0][2] + 2.0) for r in refs) < 1e-9


def test_yaw_rate_without_yaw_turns_at_that_rate():
    g = Glide(CFG)
    g.start(0.0, "main", ((0.0, 0.0, -2.0), 0.0), None, _meas(p=(0.0, 0.0, -2.0)))
    sp = Setpoint(0.0, (0.0, 0.0, -2.0), None, None, None, 0.2)
    refs = _fly(g, 0.0, 8.0, sp)
    assert refs[-1].psi[1] == pytest.approx(0.2, abs=1e-3)
    assert max(r.psi[1] for r in refs) <= CFG.yaw_rate_rad_s + 1e-9
