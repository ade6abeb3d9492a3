"""Closed-loop bounds per law: loads, a constant load's steady offset, saturation, anti-windup.

Each law flies the full model (sitl.runtime.SimCore) directly (tests/law_flight.py), a few
seconds of simulated flight per case:

- Scenario 2's Eq. 47 loads (1 N + 0.2 sin(0.5 t) N per NED axis, 1.5 + 0.3 sin mN m per FRD
  axis) switched on at t = 0 while holding the start point: the disturbance-observer laws bring
  the error back within a bound; a law without an estimate (the estimates zeroed, or se3, which
  has none) sits at the load's offset |F| / (m K1) ~ 2.1 m, far outside the observers' bounds.
- A constant load (force and moment): the laws that claim rejection (observers: robust, leso,
  ftdo; integrators: pid) leave no steady offset; the observer laws within 1 mm in 8 s, the PID
  (its velocity integrator's slow pole, ~0.15 1/s at the tuned gains) decaying.
- Every registered law started tumbling (0.6 rad roll, 2 rad/s, 7.8 m/s) toward a 23 m step:
  the allocation saturates, the error stays bounded by the step and recovers.
- The PID's anti-windup (known answer: while the thrust vector is limited or the swashplate
  saturates, the integrators do not move; they do move otherwise).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control import registry
from glmav.signals import Measurement, Reference
from tests.law_flight import (
    START_NED,
    VEHICLE_NOMINAL,
    constant_loads,
    error_norm,
    fly,
    scenario_with_loads,
)

pytestmark = pytest.mark.slow

HOLD = Reference.hold(START_NED)

# (max |e| over 3-6 s, |e| at 6 s), m: measured 0.18 / 0.053 (leso), 0.057 / 0.015 (ftdo),
# 0.047 / 0.012 (robust); a law without disturbance estimate: 2.4 m
EQ47_BOUNDS = {"robust": (0.07, 0.02), "leso": (0.25, 0.08), "ftdo": (0.09, 0.025)}


@pytest.mark.parametrize("name", sorted(EQ47_BOUNDS))
def test_observer_laws_hold_position_under_the_eq47_loads(name):
    f = fly(registry.build(name, VEHICLE_NOMINAL), scenario_with_loads(), HOLD, 6.0)
    e = error_norm(f)
    peak, end = EQ47_BOUNDS[name]
    assert f.finite and not f.saturated.any()
    assert e[f.t >= 3.0].max() < peak
    assert e[-1] < end


def test_pid_integrators_pull_back_under_the_eq47_loads():
    """The PID rejects the loads only through its integrators: the error peaks near the
    proportional offset and is falling by 6 s (measured: 1.99 m peak, 1.24 m at 6 s; without
    integrators it would stay at |F| / (m K_p K_vp) ~ 2.4 m)."""
    f = fly(registry.build("pid", VEHICLE_NOMINAL), scenario_with_loads(), HOLD, 6.0)
    e = error_norm(f)
    assert f.finite and e.max() < 2.6
    assert e[-1] < 0.75 * e.max()
    assert np.all(np.diff(e[f.t >= 4.0]) < 0.0)


def test_se3_sits_at_the_linear_offset_of_the_eq47_force():
    """se3 has no disturbance estimate (docs/baselines.md): under the loads it settles near
    the linear offset F_ext / (m kx) per axis (1.03 N at t = 6 s: 2.17 m in norm; the Eq. 47
    moment's attitude offset adds ~10 %), bounded and without saturation."""
    law = registry.build("se3", VEHICLE_NOMINAL)
    f = fly(law, scenario_with_loads(), HOLD, 6.0)
    force = 1.0 + 0.2 * np.sin(0.5 * 6.0)
    offset = np.sqrt(3.0) * force / (VEHICLE_NOMINAL.mass_kg * law.gains.kx_per_s2)
    assert f.finite and not f.saturated.any()
    assert_allclose(error_norm(f)[-1], offset, rtol=0.15)


CONSTANT = constant_loads((0.5, -0.3, 0.4), (1e-3, -1e-3, 5e-4))


@pytest.mark.parametrize("name", ["robust", "leso", "ftdo"])
def test_observer_laws_leave_no_steady_offset_under_a_constant_load(name):
    """Measured at 8 s: 1.4e-5 m (robust), 2.7e-4 (leso), 1.1e-4 (ftdo); peaks 6-28 cm."""
    f = fly(registry.build(name, VEHICLE_NOMINAL), scenario_with_loads(CONSTANT), HOLD, 8.0)
    e = error_norm(f)
    assert e.max() > 0.03  # the load did push
    assert e[-1] < 1e-3


def test_pid_offset_under_a_constant_load_decays_to_zero():
    """The integrators remove the constant load's offset: at the velocity integrator's slow
    pole the error falls by more than 10x from its peak in 20 s (measured 0.71 m -> 0.046 m)
    and keeps falling; a P-only loop would hold its offset."""
    f = fly(registry.build("pid", VEHICLE_NOMINAL), scenario_with_loads(CONSTANT), HOLD, 20.0)
    e = error_norm(f)
    assert e[-1] < 0.1 * e.max()
    tail = e[f.t >= 10.0]
    assert np.all(np.diff(tail) < 0.0)


TUMBLING = dataclasses.replace(
    scenario_with_loads(base="scenario1").initial, velocity_ned_m_s=(4.0, -3.0, 6.0),
    euler_rad=(0.6, -0.5, 0.3), omega_frd_rad_s=(2.0, -2.0, 1.0))
STEP = Reference.hold((START_NED[0] + 8.0, START_NED[1] - 8.0, START_NED[2] - 20.0), 1.0)
# |e| after 12 s, m (measured: paper 0.088, pid 0.203, the others <= 1.2e-4)
RECOVERED = {"paper": 0.15, "pid": 0.25}


@pytest.mark.parametrize("name", registry.names())
def test_every_law_saturates_stays_bounded_and_recovers(name):
    sc = dataclasses.replace(scenario_with_loads(base="scenario1"), initial=TUMBLING)
    f = fly(registry.build(name, VEHICLE_NOMINAL), sc, STEP, 12.0)
    e = error_norm(f)
    assert f.finite
    assert f.saturated.any()  # the case does drive the allocation into its limits
    assert e.max() < 1.15 * e[0]
    assert f.tilt.max() < 0.9
    assert not f.saturated[f.t >= 11.0].any()
    assert e[-1] < RECOVERED.get(name, 1e-3)


def _meas(p, eta=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> Measurement:
    return Measurement(0.0, p, (0.0, 0.0, 0.0), eta, w)


def test_pid_integrators_freeze_while_limited_and_move_otherwise():
    law = registry.build("pid", VEHICLE_NOMINAL)
    ref = HOLD
    # 30 m above and 20 m north of the reference: the thrust vector is tilt-limited, the velocity
    # integrator must not move; a 0.5 rad roll error saturates the swashplate: nor the rate one.
    # Both states past the start-up hold (hold_s = 0: the integrator engaged), so that only the
    # limits can freeze it
    far = _meas((START_NED[0] + 20.0, START_NED[1], START_NED[2] - 30.0), eta=(0.5, 0.0, 0.0))
    s = law.initial_state(far, ref)._replace(hold_s=0.0)
    for _ in range(200):
        s, out = law.update(s, far, ref)
        assert out.saturation.delta
    assert s.vel_int == (0.0, 0.0, 0.0)
    assert s.rate_int[:2] == (0.0, 0.0)
    # a small error, no limit: both integrators move
    near = _meas((START_NED[0] + 0.1, START_NED[1], START_NED[2] + 0.1), eta=(0.01, 0.0, 0.0))
    s = law.initial_state(near, ref)._replace(hold_s=0.0)
    for _ in range(200):
        s, out = law.update(s, near, ref)
        assert not out.saturation.any
    assert abs(s.vel_int[0]) > 1e-3 and abs(s.vel_int[2]) > 1e-3
    assert abs(s.rate_int[0]) > 1e-3
