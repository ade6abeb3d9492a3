"""autopilot.commander.arming: the pre-arm refusals in their order of precedence and the armed
idle timer (PX4 COM_DISARM_PRFLT) at its boundaries."""

from __future__ import annotations

import math

import pytest

from autopilot.commander.arming import Arming, prearm_refusal
from glmav.signals import Measurement

GOOD = Measurement(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.3), (0.0, 0.0, 0.0))
OK = dict(singular=False, link_healthy=True, may_fly=True)


def test_a_good_measurement_on_the_ground_may_arm():
    assert prearm_refusal(GOOD, **OK) == ""


@pytest.mark.parametrize("field, k", [("t_s", None), ("p_ned_m", 2), ("v_ned_m_s", 0),
                                      ("eta_rad", 1), ("omega_frd_rad_s", 2)])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_any_non_finite_field_refuses(field, k, bad):
    if k is None:
        meas = GOOD._replace(t_s=bad)
    else:
        v = list(getattr(GOOD, field))
        v[k] = bad
        meas = GOOD._replace(**{field: tuple(v)})
    assert prearm_refusal(meas, **OK) == "measurement not finite"


@pytest.mark.parametrize("meas, flags, why", [
    (None, dict(singular=True, link_healthy=False, may_fly=False), "no measurement"),
    (GOOD._replace(t_s=math.nan), dict(singular=True, link_healthy=False, may_fly=False),
     "measurement not finite"),
    (GOOD, dict(singular=True, link_healthy=False, may_fly=False), "controller singular"),
    (GOOD, dict(singular=False, link_healthy=False, may_fly=False), "sim link unhealthy"),
    (GOOD, dict(singular=False, link_healthy=True, may_fly=False), "not on the ground"),
])
def test_the_first_failing_check_is_the_reason(meas, flags, why):
    assert prearm_refusal(meas, **flags) == why


def test_idle_timer_expires_after_the_timeout_and_restarts_when_idling_stops():
    a = Arming()
    assert not a.armed
    a.arm(10.0)
    assert a.armed
    assert not a.idle_expired(10.0, True, 2.0)
    assert not a.idle_expired(11.999, True, 2.0)
    assert a.idle_expired(12.0, True, 2.0)  # idle since the arming, >= timeout
    assert not a.idle_expired(12.5, False, 2.0)  # took off: the timer stops
    assert not a.idle_expired(13.0, True, 2.0)  # idle again: counted from here
    assert not a.idle_expired(14.9, True, 2.0)
    assert a.idle_expired(15.0, True, 2.0)
    a.disarm()
    assert not a.armed


def test_idle_timeout_zero_never_expires():
    a = Arming(armed=True)
    assert a.armed
    assert not any(a.idle_expired(t, True, 0.0) for t in (0.0, 1.0, 1e6))
