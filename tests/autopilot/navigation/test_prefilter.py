"""Reference prefilter: step responses, limits, derivative chain, yaw wrap, feedforward."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.navigation.prefilter import Prefilter
from glmav.frames import wrap_pi


def run(filt, p0, psi0, setpoint, psi_sp, t_end, dt, ff=None):
    """Reference history: arrays p (n, 5, 3) and psi (n, 3), times (n,), starting at rest."""
    state = filt.initial_state(p0, psi0)
    ps, psis = [np.array(filt.reference(state).p)], [np.array(filt.reference(state).psi)]
    for k in range(int(round(t_end / dt))):
        t = k * dt  # the setpoint received at the start of the step
        sp, v_ff, a_ff = setpoint(t) if callable(setpoint) else (setpoint, None, None)
        state, ref = filt.update(state, sp, psi_sp, dt, v_ff, a_ff)
        ps.append(np.array(ref.p))
        psis.append(np.array(ref.psi))
    return np.arange(len(ps)) * dt, np.array(ps), np.array(psis)


STEPS = [  # (step NED m, v_max, a_max, bandwidth, dt)
    ((0.3, 0.0, 0.0), 2.0, 1.0, 1.0, 0.005),
    ((10.0, 5.0, -2.0), 2.0, 1.0, 1.0, 0.005),
    ((30.0, -40.0, 0.0), 5.0, 2.0, 2.0, 0.002),
    ((2.0, 2.0, 2.0), 3.0, 0.3, 0.5, 0.005),
    ((0.0, 0.0, -8.0), 1.0, 2.0, 1.5, 0.001),
]


@pytest.mark.parametrize("step,v_max,a_max,bw,dt", STEPS)
def test_step_response_reaches_the_setpoint_within_the_limits(step, v_max, a_max, bw, dt):
    filt = Prefilter(v_max, a_max, bw)
    p0 = np.array((1.0, -2.0, -50.0))
    sp = p0 + step
    dist = np.linalg.norm(step)
    t_end = 4.0 * dist / v_max + 4.0 * math.sqrt(dist / a_max) + 12.0 / bw
    _, p, _ = run(filt, p0, 0.0, tuple(sp), 0.0, t_end, dt)
    speed = np.linalg.norm(p[:, 1], axis=1)
    accel = np.linalg.norm(p[:, 2], axis=1)
    assert speed.max() <= v_max * (1 + 1e-9)
    assert accel.max() <= a_max * (1 + 1e-9)
    assert_allclose(p[-1, 0], sp, rtol=0, atol=1e-3 * max(1.0, dist))
    assert_allclose(p[-1, 1:], 0.0, atol=1e-3)
    # overshoot along the step direction is small (braking law leaves room for the lag)
    along = (p[:, 0] - p0) @ (np.array(step) / dist)
    assert along.max() <= dist * 1.01
    # documented bounds on jerk and snap: 0.448 lambda a_max and 0.375 lambda^2 a_max
    lam = filt.smoother_pole_rad_s
    assert np.linalg.norm(p[:, 3], axis=1).max() <= 0.449 * lam * a_max
    assert np.linalg.norm(p[:, 4], axis=1).max() <= 0.376 * lam**2 * a_max


@pytest.mark.parametrize("v_max,a_max", [(2.0, 1.0), (5.0, 3.0)])
def test_large_steps_reach_the_speed_limit(v_max, a_max):
    """A 40 m step cruises at the speed limit; the acceleration reaches (nearly) its limit."""
    filt = Prefilter(v_max, a_max)
    _, p, _ = run(filt, (0.0, 0.0, 0.0), 0.0, (40.0, 0.0, 0.0), 0.0, 40.0, 0.005)
    speed = np.linalg.norm(p[:, 1], axis=1)
    assert_allclose(speed.max(), v_max, rtol=1e-4)
    assert 0.95 * a_max <= np.linalg.norm(p[:, 2], axis=1).max() <= a_max * (1 + 1e-9)


def _simpson_cumulative(f, dt):
    """int_0^t_{2m} f for every m (composite Simpson on pairs of steps)."""
    pair = dt / 3.0 * (f[0:-2:2] + 4.0 * f[1:-1:2] + f[2::2])
    return np.concatenate([np.zeros((1,) + f.shape[1:]), np.cumsum(pair, axis=0)])


@pytest.mark.parametrize("dt,tol", [(0.001, 1e-8), (0.004, 1e-6)])
def test_each_derivative_is_the_integral_of_the_next(dt, tol):
    """p^(k)(t) - p^(k)(0) == int_0^t p^(k+1) at every even step, k = 0..3, and the same for
    psi (k = 0..1), through steps, a stream of jumps and a feedforward ramp. Simpson's rule:
    the error is O(dt^4) between input changes and O(dt^3) at the few steps where the rate
    command r switches (the discrete step itself is exact), below tol."""
    filt = Prefilter(2.0, 1.0, 1.5, 0.8, 1.0)

    def setpoint(t):
        if t < 3.0:
            return (5.0, -3.0, 1.0), None, None
        if t < 6.0:
            return (math.floor(t * 4) / 4, 0.0, -1.0), None, None
        return (t - 6.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)

    _, p, psi = run(filt, (0.0, 0.0, 0.0), 3.0, setpoint, -3.0, 10.0, dt)
    for k in range(4):
        integral = _simpson_cumulative(p[:, k + 1], dt)
        assert_allclose(p[::2, k][: len(integral)] - p[0, k], integral, rtol=0,
                        atol=tol * (1.0 + np.abs(p[:, k]).max()), err_msg=f"k={k}")
    yaw = np.column_stack([np.unwrap(psi[:, 0]), psi[:, 1], psi[:, 2]])
    for k in range(2):
        integral = _simpson_cumulative(yaw[:, k + 1], dt)
        assert_allclose(yaw[::2, k][: len(integral)] - yaw[0, k], integral, rtol=0,
                        atol=tol * (1.0 + np.abs(yaw[:, k]).max()), err_msg=f"psi k={k}")


@pytest.mark.parametrize("psi0,psi_sp", [(3.0, -3.0), (-3.0, 3.0), (0.5, -2.0), (-1.0, 2.5)])
def test_yaw_takes_the_short_way_within_its_limits(psi0, psi_sp):
    rate_max, acc_max = 0.6, 1.2
    filt = Prefilter(1.0, 1.0, 1.0, rate_max, acc_max)
    _, _, psi = run(filt, (0, 0, 0), psi0, (0, 0, 0), psi_sp, 20.0, 0.005)
    short = wrap_pi(psi_sp - psi0)
    assert_allclose(np.unwrap(psi[:, 0])[-1] - psi0, short, atol=1e-4)
    travelled = (np.unwrap(psi[:, 0]) - psi0) * np.sign(short)
    assert travelled.min() >= -1e-9 and travelled.max() <= abs(short) * 1.01  # the short way
    assert np.abs(psi[:, 1]).max() <= rate_max * (1 + 1e-9)
    assert np.abs(psi[:, 2]).max() <= acc_max * (1 + 1e-9)
    assert np.all((psi[:, 0] > -math.pi) & (psi[:, 0] <= math.pi))


def test_feedforward_removes_the_ramp_lag():
    """A setpoint moving at 1 m/s: with velocity and acceleration feedforward the reference
    converges onto it; without, it trails by a steady lag."""
    filt = Prefilter(3.0, 2.0, 1.0)
    speed = 1.0

    def with_ff(t):
        return (speed * t, 0.0, 0.0), (speed, 0.0, 0.0), (0.0, 0.0, 0.0)

    def without(t):
        return (speed * t, 0.0, 0.0), None, None

    t, p_ff, _ = run(filt, (0, 0, 0), 0.0, with_ff, 0.0, 20.0, 0.005)
    _, p_no, _ = run(filt, (0, 0, 0), 0.0, without, 0.0, 20.0, 0.005)
    assert_allclose(p_ff[-1, 0, 0], speed * t[-1], atol=1e-3)
    assert_allclose(p_ff[-1, 1, 0], speed, atol=1e-4)
    assert abs(p_no[-1, 0, 0] - speed * t[-1]) > 0.1


def test_update_is_pure():
    filt = Prefilter(2.0, 1.0)
    s0 = filt.initial_state((1.0, 2.0, 3.0), 0.5)
    a = filt.update(s0, (5.0, 0.0, 0.0), 1.0, 0.01)
    b = filt.update(s0, (5.0, 0.0, 0.0), 1.0, 0.01)
    assert a == b
    assert s0 == filt.initial_state((1.0, 2.0, 3.0), 0.5)
    assert filt.reference(s0).p[0] == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("kwargs", [{"max_speed_m_s": 0.0}, {"max_accel_m_s2": -1.0},
                                    {"bandwidth_rad_s": math.inf}, {"max_yaw_rate_rad_s": 0.0}])
def test_invalid_parameters_are_rejected(kwargs):
    args = {"max_speed_m_s": 1.0, "max_accel_m_s2": 1.0, **kwargs}
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        Prefilter(**args)


def test_non_positive_dt_is_rejected():
    filt = Prefilter(1.0, 1.0)
    with pytest.raises(ValueError, match="dt"):
        filt.update(filt.initial_state((0, 0, 0), 0.0), (1, 0, 0), 0.0, 0.0)
