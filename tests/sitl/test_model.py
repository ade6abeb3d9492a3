"""6-DOF model (sitl.model): Eq. 5-11 values, hover, free fall, torque-free rotation, RK4 order,
drag and downwash, energy rate and kinematics by finite differences, rotor lag, specific force."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from glmav import frames
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand
from sitl import model as m

P = load_vehicle()
G = P.gravity_m_s2


def no_drag(p=P):
    return dataclasses.replace(p, downwash_model="none", cx_drag=0.0, cy_drag=0.0, cz_drag=0.0)


def run(x, u, params, env=m.ZERO_ENV, dt=m.DT_S, n=1000):
    for i in range(n):
        x = m.rk4_step(i * dt, x, u, params, env, dt)
    return x


def kinetic_energy(x, params):
    v, w = np.asarray(x[3:6]), np.asarray(x[10:13])
    j = np.array([params.jxx_kg_m2, params.jyy_kg_m2, params.jzz_kg_m2])
    return 0.5 * params.mass_kg * v @ v + 0.5 * j @ (w * w)


# --- Eq. 5 and Eq. 10 ---------------------------------------------------------------------------

# Round numbers so that the expected values below follow by hand.
ROUND = dataclasses.replace(P, alpha_N_s2_per_rad2=-4e-5, beta_N_s2_per_rad2=-2e-5,
                            sigma_efficiency=0.9, rotor2_offset_d_m=0.1,
                            gamma1_Nm_s2_per_rad2=1e-6, gamma2_Nm_s2_per_rad2=-2e-6)


def test_eq5_eq10_against_hand_computed_values():
    # Omega1^2 = 1e4, Omega2^2 = 4e4; sin(pi/6) = 1/2, cos(pi/6) = sqrt(3)/2,
    # sin(pi/4) = cos(pi/4) = 1/sqrt(2)
    args = (100.0, 200.0, math.pi / 6, math.pi / 4, ROUND)
    s6 = math.sqrt(6.0)
    # T_x = -beta s_cy c_cx W2 = 2e-5 (sqrt6/4) 4e4; T_y = 2e-5 (1/2) 4e4;
    # T_z = 0.9 (-4e-5) 1e4 + 0.9 (-2e-5) (sqrt6/4) 4e4
    assert_allclose(m.rotor_thrust(*args), (0.2 * s6, 0.4, -0.36 - 0.18 * s6), rtol=1e-14)
    # L = -d beta s_cx W2 = 0.1 2e-5 (1/2) 4e4; M = d beta s_cy c_cx W2; N = 1e-6 1e4 - 2e-6 4e4
    assert_allclose(m.rotor_moments(*args), (0.04, -0.02 * s6, -0.07), rtol=1e-14)


def test_hover_thrust_is_weight_and_yaw_moment_zero():
    w1, w2 = P.hover_omegas()
    assert_allclose((w1, w2), (225.84, 238.25), atol=0.01)  # ERRATA
    assert_allclose(m.rotor_thrust(w1, w2, 0.0, 0.0, P), (0.0, 0.0, -P.weight_N), rtol=1e-13)
    assert_allclose(m.rotor_moments(w1, w2, 0.0, 0.0, P), (0.0, 0.0, 0.0), atol=1e-16)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 500.0), st.floats(0.0, 500.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_lateral_thrust_equals_moment_over_d(o1, o2, dcx, dcy):
    tx, ty, _ = m.rotor_thrust(o1, o2, dcx, dcy, P)
    big_l, big_m, _ = m.rotor_moments(o1, o2, dcx, dcy, P)
    d = P.rotor2_offset_d_m
    assert_allclose((tx, ty), (-big_m / d, big_l / d), rtol=1e-12, atol=1e-15)  # ERRATA


@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.3, -0.2, 1.0), (-1.0, 0.7, -2.5),
                                 (0.1, 1.4, 3.0)])
def test_gravity_body_matches_eq8_euler_form(eta):
    ph, th, _ = eta
    expected = P.weight_N * np.array([-math.sin(th), math.cos(th) * math.sin(ph),
                                      math.cos(th) * math.cos(ph)])
    q = np.asarray(frames.quat_from_euler(eta))
    assert_allclose(m.gravity_body(q, P), expected, atol=1e-14)
    assert_allclose(m.gravity_body(3.0 * q, P), expected, atol=1e-14)  # norm-independent


@pytest.mark.parametrize(
    "u,expected",
    [((100.0, 200.0, 0.1, -0.1), (100.0, 200.0, 0.1, -0.1)),
     ((-5.0, 1e4, 1.0, -1.0), (P.omega1_min_rad_s, P.omega2_max_rad_s, P.delta_max_rad,
                               -P.delta_max_rad)),
     ((1e4, -1.0, -0.3, 0.3), (P.omega1_max_rad_s, P.omega2_min_rad_s, -P.delta_max_rad,
                               P.delta_max_rad))])
def test_clip_command(u, expected):
    assert_allclose(m.clip_command(ActuatorCommand(*u), P), expected, rtol=0, atol=0)


# --- integration: hover, free fall, rotation -------------------------------------------------


@pytest.mark.parametrize("downwash", ["momentum", "none"])
@pytest.mark.parametrize("psi", [0.0, 2.0])
def test_hover_holds_state_for_10_s(downwash, psi):
    params = dataclasses.replace(P, downwash_model=downwash)
    x0 = m.initial_state((1.0, -2.0, -100.0), (0, 0, 0), (0.0, 0.0, psi), (0, 0, 0), params)
    x = run(x0, m.hover_command(params), params, n=10_000)
    assert_allclose(x[0:3], x0[0:3], rtol=0, atol=1e-6)
    assert_allclose(x[3:13], x0[3:13], rtol=0, atol=1e-9)


@pytest.mark.parametrize("v0", [(0.0, 0.0, 0.0), (3.0, -1.0, -5.0)])
@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.5, -0.3, 1.0)])
def test_free_fall_without_drag_is_g_t2_over_2(v0, eta):
    params = no_drag()
    p0 = np.array([10.0, 20.0, -500.0])
    x0 = m.initial_state(p0, v0, eta, (0, 0, 0), params, hover_rotors=False)
    t = 3.0
    x = run(x0, ActuatorCommand(0.0, 0.0, 0.1, -0.1), params, n=3000)
    g_vec = np.array([0.0, 0.0, G])
    # RK4 integrates a constant acceleration exactly: only rounding remains
    assert_allclose(x[0:3], p0 + np.asarray(v0) * t + 0.5 * g_vec * t * t, rtol=0, atol=1e-9)
    assert_allclose(x[3:6], np.asarray(v0) + g_vec * t, rtol=0, atol=1e-11)
    assert_allclose(m.euler(x), eta, atol=1e-14)


ASYM = dataclasses.replace(P, jyy_kg_m2=2.0e-3)  # a triaxial body for non-trivial Euler motion


def inertial_angular_momentum(x, params):
    j = np.array([params.jxx_kg_m2, params.jyy_kg_m2, params.jzz_kg_m2])
    return np.asarray(frames.quat_to_rotmat(x[6:10])) @ (j * np.asarray(x[10:13]))


@pytest.mark.parametrize("params", [P, ASYM], ids=["table1", "triaxial"])
@pytest.mark.parametrize("w0", [(3.0, -2.0, 10.0), (0.5, 8.0, 0.2)])
def test_torque_free_rotation_conserves_momentum_and_energy(params, w0):
    x0 = m.initial_state((0, 0, -100.0), (0, 0, 0), (0.2, 0.1, -0.4), w0, params,
                         hover_rotors=False)
    u = ActuatorCommand(0.0, 0.0, 0.0, 0.0)
    h0, e0 = inertial_angular_momentum(x0, params), kinetic_energy(x0[:3] + (0, 0, 0) + x0[6:],
                                                                    params)
    x = run(x0, u, params, n=2000)
    e1 = kinetic_energy(x[:3] + (0, 0, 0) + x[6:], params)
    assert_allclose(inertial_angular_momentum(x, params), h0, rtol=0,
                    atol=1e-9 * np.linalg.norm(h0))
    assert_allclose(e1, e0, rtol=1e-9)


def test_quaternion_stays_unit_under_fast_coarse_spin():
    x = m.initial_state((0, 0, 0), (0, 0, 0), (0.2, 0.1, -0.4), (30.0, -20.0, 50.0), ASYM,
                        hover_rotors=False)
    x = run(x, ActuatorCommand(0.0, 0.0, 0.0, 0.0), ASYM, dt=0.005, n=1000)
    assert_allclose(np.linalg.norm(x[6:10]), 1.0, rtol=0, atol=1e-15)


def _rotation_error(params, dt, t_end, x0, u, env, ref):
    x = run(x0, u, params, env, dt, n=round(t_end / dt))
    return np.linalg.norm(np.asarray(x[6:13]) - ref[6:13])


@pytest.mark.parametrize("case", ["torque_free", "full_manoeuvre"])
def test_rk4_is_fourth_order(case):
    if case == "torque_free":
        params, u, env = ASYM, ActuatorCommand(0.0, 0.0, 0.0, 0.0), m.ZERO_ENV
        x0 = m.initial_state((0, 0, 0), (0, 0, 0), (0.2, 0.1, -0.4), (3.0, -2.0, 10.0), params,
                             hover_rotors=False)
    else:  # everything on: rotor lag, swashplate, wind, loads, moving and turning
        params = dataclasses.replace(ASYM, rotor_time_constant_s=0.05)
        w1, w2 = params.hover_omegas()
        u = ActuatorCommand(1.1 * w1, 0.9 * w2, 0.1, -0.05)
        env = m.Environment((0.3, -0.2, 0.1), (1e-3, -2e-3, 5e-4), (6.0, -3.0, 1.0))
        x0 = m.initial_state((0, 0, 0), (2.0, 1.0, -1.0), (0.2, 0.1, -0.4), (1.0, -2.0, 4.0),
                             params)
    t_end = 0.4
    ref = np.asarray(run(x0, u, params, env, 1e-4, n=4000))
    e1 = _rotation_error(params, 0.01, t_end, x0, u, env, ref)
    e2 = _rotation_error(params, 0.005, t_end, x0, u, env, ref)
    print(f"RK4 {case}: errors {e1:.3e} {e2:.3e}, ratio {e1 / e2:.2f}")
    assert 12.0 < e1 / e2 < 20.0, (e1, e2)


# --- drag, wind and downwash -------------------------------------------------------------------


def body_drag(v_body, params):
    """Eq. 7 written out independently of the model, for the expected values."""
    h = 0.5 * params.air_density_kg_m3
    k = np.array([h * params.cylinder_area_sc_m2 * params.cx_drag,
                  h * params.cylinder_area_sc_m2 * params.cy_drag,
                  h * params.half_sphere_area_ss_m2 * params.cz_drag])
    v = np.asarray(v_body, dtype=float)
    return k * v * np.linalg.norm(v)


@pytest.mark.parametrize("psi", [0.0, 0.7, -2.0])
@pytest.mark.parametrize("wind", [(0.0, 5.0, 0.0), (3.0, -4.0, 0.0), (-6.0, 0.0, 0.0),
                                  (0.0, 0.0, -3.0)])
def test_drag_in_wind_without_downwash(psi, wind):
    params = dataclasses.replace(P, downwash_model="none")
    x = m.initial_state((0, 0, -50.0), (0, 0, 0), (0.0, 0.0, psi), (0, 0, 0), params)
    xdot = m.derivative(0.0, x, m.hover_command(params), params, m.Environment(wind_ned=wind))
    r = np.asarray(frames.rotation_matrix((0.0, 0.0, psi)))
    expected = r @ body_drag(r.T @ np.asarray(wind), params) / params.mass_kg
    assert_allclose(xdot[3:6], expected, rtol=1e-12, atol=1e-15)
    # C_x = C_y in Table 1: the force on a level vehicle is along the wind, magnitude k |w|^2 / m
    a = np.asarray(xdot[3:6])
    assert a @ np.asarray(wind) > 0.0
    assert_allclose(np.cross(a, wind), 0.0, atol=1e-15)


@pytest.mark.parametrize("w", [1.0, 5.0, 20.0])
def test_downwash_raises_lateral_drag(w):
    params = P  # downwash "momentum"
    v_i = math.sqrt(params.weight_N / (2 * params.air_density_kg_m3
                                       * params.rotor_disc_area_sprop_m2))
    x = m.initial_state((0, 0, -50.0), (0, 0, 0), (0, 0, 0), (0, 0, 0), params)
    env = m.Environment(wind_ned=(0.0, w, 0.0))
    a = m.derivative(0.0, x, m.hover_command(params), params, env)[3:6]
    expected = (body_drag((0.0, w, v_i), params) - body_drag((0.0, 0.0, v_i), params)) / P.mass_kg
    assert_allclose(a, expected, rtol=1e-12, atol=1e-15)
    a_none = m.derivative(0.0, x, m.hover_command(params),
                          dataclasses.replace(params, downwash_model="none"), env)[3:6]
    assert a[1] > a_none[1] > 0.0  # the rotor wash raises ||V||, hence the side force
    assert a[2] > 0.0  # and the wind adds to the download


@pytest.mark.parametrize("downwash", ["momentum", "none"])
@pytest.mark.parametrize("v", [(4.0, 0.0, 0.0), (-1.0, 2.0, 3.0)])
def test_moving_in_still_air_equals_wind_on_a_still_vehicle(downwash, v):
    params = dataclasses.replace(P, downwash_model=downwash)
    eta = (0.2, -0.1, 0.5)
    u = ActuatorCommand(220.0, 240.0, 0.05, 0.02)
    moving = m.initial_state((0, 0, -50.0), v, eta, (0, 0, 0), params)
    still = m.initial_state((0, 0, -50.0), (0, 0, 0), eta, (0, 0, 0), params)
    a1 = m.derivative(0.0, moving, u, params)[3:6]
    a2 = m.derivative(0.0, still, u, params, m.Environment(wind_ned=tuple(-c for c in v)))[3:6]
    assert_allclose(a1, a2, rtol=1e-13, atol=1e-15)
    a0 = m.derivative(0.0, still, u, params)[3:6]
    assert (np.asarray(a1) - a0) @ np.asarray(v) < 0.0  # drag opposes the motion


# --- finite-difference checks of the derivative --------------------------------------------------

LAGGED = dataclasses.replace(P, rotor_time_constant_s=0.04)
BUSY_U = ActuatorCommand(250.0, 210.0, 0.12, -0.08)
BUSY_ENV = m.Environment((0.4, -0.3, 0.2), (2e-3, -1e-3, 3e-4), (5.0, -2.0, 0.5))


def busy_state(params, seed):
    rng = np.random.default_rng(seed)
    x = m.initial_state(rng.uniform(-10, 10, 3), rng.uniform(-4, 4, 3),
                        (rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-3, 3)),
                        rng.uniform(-3, 3, 3), params)
    return x[:13] + (rng.uniform(150, 300), rng.uniform(150, 300))


@pytest.mark.parametrize("params", [P, LAGGED], ids=["no_lag", "lag"])
@pytest.mark.parametrize("seed", range(4))
def test_energy_rate_equals_power_of_non_gravitational_forces(params, seed):
    x = busy_state(params, seed)
    xdot = np.asarray(m.derivative(0.0, x, BUSY_U, params, BUSY_ENV))

    def energy(s):
        return kinetic_energy(s, params) - params.mass_kg * params.gravity_m_s2 * s[2]

    h = 1e-6
    xa = np.asarray(x)
    fd = (energy(tuple(xa + h * xdot)) - energy(tuple(xa - h * xdot))) / (2 * h)
    # power from the equation functions: rotors at the state's speeds (lag) or the command
    o1, o2 = (x[13], x[14]) if params.rotor_time_constant_s > 0 else BUSY_U[:2]
    thrust = m.rotor_thrust(o1, o2, BUSY_U[2], BUSY_U[3], params)
    gamma = m.total_moment(m.rotor_moments(o1, o2, BUSY_U[2], BUSY_U[3], params),
                           BUSY_ENV.moment_frd)
    r = np.asarray(frames.quat_to_rotmat(x[6:10]))
    v_r = m.downwash_velocity(thrust[2], params)
    v_air = m.air_velocity(v_r, r.T @ np.asarray(x[3:6]), r.T @ np.asarray(BUSY_ENV.wind_ned))
    f_w = np.asarray(m.aerodynamic_force(v_air, params)) - m.aerodynamic_force(v_r, params)
    force_ned = r @ (np.asarray(thrust) + f_w) + BUSY_ENV.force_ned
    power = np.asarray(x[3:6]) @ force_ned + np.asarray(x[10:13]) @ gamma
    assert_allclose(fd, power, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_quaternion_kinematics_match_eq3(seed):
    x = busy_state(P, seed)
    xdot = np.asarray(m.derivative(0.0, x, BUSY_U, P, BUSY_ENV))
    h = 1e-6
    fd = (np.asarray(m.euler(tuple(np.asarray(x) + h * xdot)))
          - m.euler(tuple(np.asarray(x) - h * xdot))) / (2 * h)
    eta = m.euler(x)
    q_eta = np.asarray(frames.euler_rate_matrix(eta))
    assert_allclose(fd, q_eta @ np.asarray(x[10:13]), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_euler_equation_with_gyroscopic_term(seed):
    x = busy_state(ASYM, seed)
    xdot = m.derivative(0.0, x, BUSY_U, ASYM, BUSY_ENV)
    j = np.diag([ASYM.jxx_kg_m2, ASYM.jyy_kg_m2, ASYM.jzz_kg_m2])
    w = np.asarray(x[10:13])
    gamma = np.add(m.rotor_moments(*BUSY_U, ASYM), BUSY_ENV.moment_frd)
    assert_allclose(xdot[10:13], np.linalg.solve(j, -np.cross(w, j @ w) + gamma), rtol=1e-12)


# --- rotor lag --------------------------------------------------------------------------------


@pytest.mark.parametrize("tau", [0.02, 0.1])
def test_rotor_lag_is_first_order(tau):
    params = dataclasses.replace(P, rotor_time_constant_s=tau)
    x0 = m.initial_state((0, 0, -100.0), (0, 0, 0), (0, 0, 0), (0, 0, 0), params)
    u = ActuatorCommand(300.0, 280.0, 0.0, 0.0)
    t = 0.25
    x = run(x0, u, params, n=250)
    decay = math.exp(-t / tau)
    expected = [c + (s - c) * decay for c, s in zip(u[:2], x0[13:15], strict=True)]
    assert_allclose(x[13:15], expected, rtol=1e-9)


def test_rotor_lag_rejects_a_step_too_long():
    params = dataclasses.replace(P, rotor_time_constant_s=1e-4)
    x0 = m.initial_state((0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), params)
    with pytest.raises(ValueError, match="too long"):
        m.rk4_step(0.0, x0, m.hover_command(params), params)


def test_without_lag_rotor_state_is_the_clipped_command():
    x0 = m.initial_state((0, 0, -100.0), (0, 0, 0), (0, 0, 0), (0, 0, 0), P, hover_rotors=False)
    over = ActuatorCommand(1e4, 1e4, 1.0, -1.0)
    at_limit = m.clip_command(over, P)
    x = m.rk4_step(0.0, x0, over, P)
    assert_allclose(x[13:15], (P.omega1_max_rad_s, P.omega2_max_rad_s), rtol=0, atol=0)
    assert_allclose(m.derivative(0.0, x0, over, P), m.derivative(0.0, x0, at_limit, P),
                    rtol=0, atol=0)


# --- specific force and helpers -----------------------------------------------------------------


@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.3, -0.4, 2.0)])
def test_specific_force_in_hover_free_fall_and_under_loads(eta):
    x = m.initial_state((0, 0, -50.0), (0, 0, 0), eta, (0, 0, 0), P)
    assert_allclose(m.specific_force_frd(x, m.hover_command(P), P), (0.0, 0.0, -G), atol=1e-14)
    params = no_drag()
    xs = m.initial_state((0, 0, -50.0), (1.0, 2.0, 3.0), eta, (0.5, 0.1, 0.0), params,
                         hover_rotors=False)
    stop = ActuatorCommand(0.0, 0.0, 0.0, 0.0)
    assert_allclose(m.specific_force_frd(xs, stop, params), (0.0, 0.0, 0.0), atol=1e-15)
    f = np.array([0.3, -0.5, 1.0])
    sf = m.specific_force_frd(xs, stop, params, m.Environment(force_ned=tuple(f)))
    r = np.asarray(frames.rotation_matrix(eta))
    assert_allclose(sf, r.T @ f / params.mass_kg, atol=1e-14)
    on_ground = m.specific_force_frd(x, stop, P, on_ground=True)
    assert_allclose(on_ground, -G * r.T @ [0.0, 0.0, 1.0], atol=1e-14)


@pytest.mark.parametrize("eta", [(0.0, 0.0, 0.0), (0.3, -0.4, 2.0), (-1.0, 1.2, -3.0)])
def test_initial_state_unpack_and_euler_round_trip(eta):
    p, v, w = (1.0, 2.0, -3.0), (0.1, -0.2, 0.3), (0.01, 0.02, -0.03)
    x = m.initial_state(p, v, eta, w, P)
    assert len(x) == m.STATE_SIZE and all(isinstance(a, float) for a in x)
    pp, vv, q, ww, rotors = m.unpack(x)
    assert_allclose(pp + vv + ww, p + v + w, rtol=0, atol=0)
    assert_allclose(q, frames.quat_from_euler(eta), atol=1e-16)
    assert_allclose(rotors, P.hover_omegas(), rtol=0, atol=0)
    assert_allclose(m.euler(x), eta, atol=1e-12)
    _, _, _, _, idle = m.unpack(m.initial_state(p, v, eta, w, P, hover_rotors=False))
    assert_allclose(idle, (P.omega1_min_rad_s, P.omega2_min_rad_s), rtol=0, atol=0)
