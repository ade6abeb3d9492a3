"""Recovery controller (autopilot.control.recovery): Table 1 margins, the reduced-attitude error
and rate profile against hand values, and closed-loop recovery on the true sitl.model vehicle
(RK4, 1 kHz, rotor lag of the launch file, allocation in the loop): from upside down, from
theta = 90 deg with the shaft spinning and the rotors at rest, and through the whole launch."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control import recovery as R
from autopilot.control.allocation import Allocator, forward_exact
from glmav import frames
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand, Measurement
from sitl import launch as L
from sitl import model

NOMINAL = load_vehicle(nominal=True)
WORLD = L.load_world()
TRUE = WORLD.vehicle  # the true vehicle with the launch file's rotor lag (rotors spin up)
CTL = R.RecoveryController(NOMINAL)
DT = 1e-3
M, G = NOMINAL.mass_kg, NOMINAL.gravity_m_s2


def meas(t, x):
    return R.RecoveryMeasurement(t, tuple(x[0:3]), tuple(x[3:6]), tuple(x[6:10]),
                                 tuple(x[10:13]))


def tilt_deg(x):
    return math.degrees(math.acos(min(1.0, frames.quat_rotation_rows(*x[6:10])[8])))


STOP = R.RecoveryReference()


def recover(x, duration, ref=STOP):
    """Closed loop on sitl.model: (times, states, outputs) with one row per 1 kHz step."""
    t, st = 0.0, CTL.initial_state(meas(0.0, x))
    ts, xs, outs = [], [], []
    for i in range(int(round(duration / DT))):
        st, out = CTL.update(st, meas(t, x), ref)
        ts.append(t)
        xs.append(x)
        outs.append(out)
        x = model.rk4_step(t, x, out.command, TRUE)
        t = (i + 1) * DT
    ts.append(t)
    xs.append(x)
    return np.array(ts), np.array(xs), outs


def stabilised_from(ts, xs):
    """First time from which R.stabilised holds to the end (inf if it does not at the end)."""
    ok = np.array([R.stabilised(meas(t, x)) for t, x in zip(ts, xs, strict=True)])
    if not ok[-1]:
        return math.inf
    bad = np.flatnonzero(~ok)
    return ts[bad[-1] + 1] if bad.size else ts[0]


def assert_within_limits(outs, p=NOMINAL):
    lm_w2 = p.rotor2_offset_d_m * abs(p.beta_N_s2_per_rad2) * math.sin(p.delta_max_rad)
    for out in outs:
        c = out.command
        assert p.omega1_min_rad_s <= c.omega1_rad_s <= p.omega1_max_rad_s
        assert p.omega2_min_rad_s <= c.omega2_rad_s <= p.omega2_max_rad_s
        assert abs(c.delta_cx_rad) <= p.delta_max_rad + 1e-15
        assert abs(c.delta_cy_rad) <= p.delta_max_rad + 1e-15
        el, em, en = out.tau_achieved_Nm
        w2 = c.omega2_rad_s ** 2
        assert abs(el) <= lm_w2 * w2 * (1 + 1e-12) and abs(em) <= lm_w2 * w2 * (1 + 1e-12)
        assert_allclose((out.t_z_N, el, em, en), forward_exact(p, c), rtol=1e-12, atol=1e-15)


# --- margins and pure pieces -------------------------------------------------------------------


def test_authority_of_table_1():
    a = R.authority(NOMINAL)
    # rotor limits are 2 x hover (rounded to 0.01 rad/s in the file): 4 x the hover thrust
    assert_allclose(a.thrust_to_weight, 4.0, rtol=1e-4)
    w2h = NOMINAL.hover_omegas()[1] ** 2
    d, b = NOMINAL.rotor2_offset_d_m, abs(NOMINAL.beta_N_s2_per_rad2)
    assert_allclose(a.roll_pitch_torque_at_hover_Nm, d * b * w2h * math.sin(math.radians(15.0)),
                    rtol=1e-12)
    assert_allclose(a.roll_pitch_torque_max_Nm, 4.0 * a.roll_pitch_torque_at_hover_Nm, rtol=1e-4)
    assert_allclose(a.roll_pitch_accel_at_hover_rad_s2,
                    a.roll_pitch_torque_at_hover_Nm / NOMINAL.jxx_kg_m2, rtol=1e-12)
    # bang-bang rest to rest over pi/2: t = 2 sqrt(pi/2 / alpha)
    assert_allclose(a.flip_90_deg_at_hover_s,
                    2.0 * math.sqrt(0.5 * math.pi / a.roll_pitch_accel_at_hover_rad_s2),
                    rtol=1e-12)
    lo, hi = a.yaw_torque_range_at_hover_Nm
    # ends of the hover thrust line: upper rotor alone (W1 = mg / |s alpha|) and lower alone
    assert_allclose(hi, NOMINAL.gamma1_Nm_s2_per_rad2 * NOMINAL.weight_N
                    / abs(NOMINAL.alpha_N_s2_per_rad2), rtol=1e-12)
    assert_allclose(lo, NOMINAL.gamma2_Nm_s2_per_rad2 * NOMINAL.weight_N / b, rtol=1e-12)


def test_tilt_error_is_the_rotation_taking_the_shaft_to_the_thrust_axis():
    up = (0.0, 0.0, 1.0)
    for phi in (0.3, 1.2, math.pi / 2, 3.0):
        rot = frames.rotation_rows(phi, 0.0, 0.7)
        angle, axis = R.tilt_error(rot, up, (0.0, 0.0, 0.0))
        assert_allclose(angle, phi, rtol=1e-12)
        assert_allclose(axis, (-1.0, 0.0, 0.0), atol=1e-12)  # roll back about body x
    # shaft horizontal at theta = -90 deg (gimbal lock): a quarter turn about body y
    rot = frames.quat_rotation_rows(*frames.quat_from_euler((0.0, -math.pi / 2, 0.0)))
    angle, axis = R.tilt_error(rot, up, (0.0, 0.0, 5.0))
    assert_allclose((angle, *axis), (math.pi / 2, 0.0, 1.0, 0.0), atol=1e-12)
    # upside down: angle pi; the axis continues the current turn, else body y
    rot = frames.rotation_rows(math.pi, 0.0, 0.0)
    angle, axis = R.tilt_error(rot, up, (0.0, 0.0, 0.0))
    assert_allclose((angle, *axis), (math.pi, 0.0, 1.0, 0.0), atol=1e-12)
    assert_allclose(R.tilt_error(rot, up, (0.3, -0.4, 9.0))[1], (0.6, -0.8, 0.0), atol=1e-12)


def test_rate_profile_is_continuous_and_stops_at_the_braking_rate():
    k, alpha, wmax = 10.0, 10.0, 8.0
    a0 = alpha / k ** 2
    eps = 1e-7
    lo, hi = R.rate_profile(a0 - eps, k, alpha, wmax), R.rate_profile(a0 + eps, k, alpha, wmax)
    assert abs(hi - lo) <= 2.0 * eps * k * 1.001  # no jump: only the slope over 2 eps
    slope = (R.rate_profile(a0 + 2 * eps, k, alpha, wmax) - hi) / eps
    assert_allclose(slope, k, rtol=1e-4)
    # far from the target w^2 / (2 alpha) = a - a0/2: braking at alpha reaches a0/2 ...
    a = 1.5
    w = R.rate_profile(a, k, alpha, 100.0)
    assert_allclose(w * w / (2 * alpha), a - 0.5 * a0, rtol=1e-12)
    assert R.rate_profile(3.0, k, alpha, 5.0) == 5.0 < R.rate_profile(3.0, k, alpha, wmax)


def test_feasible_moments_keep_yaw_where_the_bare_allocation_gives_it_up():
    tz = -M * G
    huge = (1.0, -1.0, 0.0)
    bare = Allocator(NOMINAL).allocate(tz, *huge)
    assert bare.saturation.yaw  # all thrust to the lower rotor: unbalanced rotor torque
    assert abs(bare.achieved[3]) > 0.05  # N m: 180 rad/s^2 about Jzz
    tau = CTL.feasible_moments(tz, huge)
    assert_allclose(np.arctan2(tau[1], tau[0]), np.arctan2(huge[1], huge[0]), rtol=1e-12)
    alloc = Allocator(NOMINAL).allocate(tz, *tau)
    assert not alloc.saturation.any
    assert_allclose(alloc.achieved, (tz, *tau), rtol=1e-9, atol=1e-12)
    # at hover thrust with N = 0 the cap is lateral_margin x the hover roll/pitch torque
    # (small-angle thrust line; the exact allocation's cos(delta) costs the few % left)
    cap = CTL.gains.lateral_margin * R.authority(NOMINAL).roll_pitch_torque_at_hover_Nm
    assert_allclose(math.hypot(tau[0], tau[1]), cap, rtol=1e-9)


def test_update_is_pure_and_returns_plain_floats():
    x = model.initial_state((0.0, 0.0, -20.0), (3.0, 0.0, 1.0), (0.4, -1.5, 0.2),
                            (1.0, 0.5, 4.0), TRUE)
    st = CTL.initial_state(meas(2.0, x))
    a = CTL.update(st, meas(2.1, x), R.RecoveryReference())
    b = CTL.update(st, meas(2.1, x), R.RecoveryReference())
    assert a == b and a[0] == st
    assert all(type(v) is float for v in a[1].command)


def test_bad_gains_are_refused():
    with pytest.raises(ValueError, match="a_down_max_m_s2"):
        R.RecoveryController(NOMINAL, R.RecoveryGains(a_down_max_m_s2=G))
    with pytest.raises(ValueError, match="thrust_floor_ratio"):
        R.RecoveryController(NOMINAL, R.RecoveryGains(thrust_floor_ratio=4.5))
    with pytest.raises(ValueError, match="yaw_share"):
        R.RecoveryController(NOMINAL, R.RecoveryGains(yaw_share=1.5))


def test_measurement_from_euler():
    m = Measurement(1.0, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (0.1, -0.2, 0.3), (0.0, 0.1, 0.2))
    r = R.measurement_from_euler(m)
    assert_allclose(r.q_wxyz, frames.quat_from_euler(m.eta_rad), rtol=1e-15)
    assert r.omega_frd_rad_s == m.omega_frd_rad_s and r.t_s == 1.0


# --- closed loop on the true model --------------------------------------------------------------


def test_recovers_from_upside_down_hover():
    x = model.initial_state((0.0, 0.0, -50.0), (0.0, 0.0, 0.0), (math.pi, 0.0, 0.0),
                            (0.0, 0.0, 0.0), TRUE)
    ts, xs, outs = recover(x, 5.0)
    # measured: stabilised (tilt < 5 deg, |v| < 0.5 m/s, |omega| < 0.5 rad/s) from 2.5 s,
    # upright after 0.8 s, 8.7 m lost while the floor thrust pushes down
    assert stabilised_from(ts, xs) <= 3.0
    assert tilt_deg(xs[-1]) < 0.5 and np.linalg.norm(xs[-1, 10:13]) < 0.02
    assert xs[:, 2].max() - x[2] < 10.0
    assert_within_limits(outs)


def test_recovers_from_theta_90_spinning_with_rotors_at_rest():
    q = frames.quat_from_euler((0.0, -math.pi / 2, 0.0))  # exactly the Euler singularity
    x = (0.0, 0.0, -100.0, 11.0, 0.0, 0.0, *q, 0.5, -0.5, 6.0, 0.0, 0.0)
    ts, xs, outs = recover(x, 6.0)
    # measured: stabilised from 3.1 s, 3.4 m lost, rates peak at the initial 6 rad/s spin
    assert stabilised_from(ts, xs) <= 3.6
    assert xs[:, 2].max() - x[2] < 5.0
    assert np.abs(xs[:, 10:13]).max() <= 6.5
    assert_allclose(xs[-1, 3:6], (0.0, 0.0, 0.0), atol=0.05)
    assert_within_limits(outs)


def test_recovers_from_a_hard_tumble():
    # pitch 115 deg from hover, 3 / 4 rad/s cross rates, 12 rad/s spin, 22 m/s
    x = (0.0, 0.0, -100.0, 20.0, 10.0, 3.0, *frames.quat_from_euler((0.3, -2.0, 1.0)),
         3.0, -4.0, 12.0, 0.0, 0.0)
    ts, xs, outs = recover(x, 6.0)
    # measured: stabilised from 3.7 s, 9.0 m lost
    assert stabilised_from(ts, xs) <= 4.2
    assert xs[:, 2].max() - x[2] < 12.0
    assert_within_limits(outs)


def test_heading_hold_once_upright():
    x = model.initial_state((0.0, 0.0, -10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), TRUE)
    ts, xs, _ = recover(x, 4.0, R.RecoveryReference(psi_rad=1.0))
    psi = frames.euler_from_quat(xs[-1, 6:10])[2]
    # first-order heading loop at k_yaw = 2 /s: e^-8 of the 1 rad error is left after 4 s
    assert_allclose(psi, 1.0, atol=2e-3)


def test_whole_launch_from_the_gun_to_hover():
    """Default shot (60 m/s, 75 deg, timer deployment near the peak); the recovery law flies
    from the start of the deployment."""
    x, mode, t = L.initial_state(WORLD), L.initial_mode(), 0.0
    u = ActuatorCommand(0.0, 0.0, 0.0, 0.0)
    st = t_dep = z_dep = None
    ok_since, z_max, outs = None, -math.inf, []
    for i in range(int(12.0 / DT)):
        if mode.phase >= L.Phase.DEPLOYING:
            if st is None:
                st, t_dep, z_dep = CTL.initial_state(meas(t, x)), t, x[2]
            st, out = CTL.update(st, meas(t, x), R.RecoveryReference())
            u = out.command
            outs.append(out)
        x, mode = L.step(t, x, mode, u, WORLD)
        t = (i + 1) * DT
        if st is not None:
            z_max = max(z_max, x[2])
            ok = R.stabilised(meas(t, x))
            ok_since = (ok_since or t) if ok else None
    assert mode.phase is L.Phase.FLYING
    # measured: deployment at 5.50 s (4.5 s after firing), ~121 m up, tilt 65 deg;
    # stabilised 2.9 s later with 1.1 m lost; hover within 8 s of firing
    assert_allclose(t_dep, WORLD.launch.fire_time_s + WORLD.launch.deploy_timer_s + DT, atol=1e-9)
    assert ok_since is not None and ok_since - t_dep <= 3.5
    assert z_max - z_dep < 2.0
    assert -x[2] > 100.0
    assert_within_limits(outs)

