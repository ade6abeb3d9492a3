"""Launch world (sitl.launch): strict parameters, the tube in closed form, the drag-free ballistic
phase against the parabola, energy decrease with drag, weathercock moment, deployment hand-overs
(continuity at both ends, angular momentum through the unfolding), triggers, accelerometer."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from glmav import frames
from glmav.config import ConfigError, dump_toml, to_table
from glmav.signals import ActuatorCommand
from sitl import launch as L
from sitl import model

WORLD = L.load_world()
LP = WORLD.launch
G = WORLD.g
ZERO_U = ActuatorCommand(0.0, 0.0, 0.0, 0.0)
DT = 1e-3


def world(**changes):
    return L.LaunchWorld.build(dataclasses.replace(LP, **changes), WORLD.vehicle)


def fly(w, t_end, u=ZERO_U, deploy=lambda t: False, dt=DT):
    """Run step() from rest in the tube; returns times, states, phases (one row per step)."""
    x, mode, t = L.initial_state(w), L.initial_mode(), 0.0
    ts, xs, ph = [t], [x], [mode.phase]
    n = int(round(t_end / dt))
    for i in range(n):
        x, mode = L.step(t, x, mode, u, w, deploy(t), dt=dt)
        t = (i + 1) * dt
        ts.append(t)
        xs.append(x)
        ph.append(mode.phase)
    return np.array(ts), np.array(xs), np.array(ph)


# --- parameters -----------------------------------------------------------------------------------


def test_packaged_file_loads_with_the_issue_ranges():
    assert 45.0 <= LP.exit_speed_m_s <= 80.0 and 30.0 <= LP.elevation_deg <= 90.0
    assert_allclose(LP.reference_area_m2, math.pi * 0.04 ** 2, rtol=1e-12)  # 8 cm envelope
    # the launch file's rotor lag replaces the vehicle file's (0: instantaneous)
    assert WORLD.vehicle.rotor_time_constant_s == LP.rotor_time_constant_s > 0.0


@pytest.mark.parametrize("key, value, message", [
    ("elevation_deg", 95.0, "elevation_deg"),
    ("exit_speed_m_s", 0.0, "exit_speed_m_s"),
    ("deploy_trigger", "radio", "deploy_trigger"),
    ("deploy_timer_s", 0.01, "deploy_timer_s"),
    ("jzz_folded_kg_m2", 1.0, "triangle"),
    ("drag_coefficient", -0.1, "drag_coefficient"),
])
def test_bad_values_are_refused_naming_the_key(tmp_path, key, value, message):
    table = to_table(LP)
    table[key] = value
    path = tmp_path / "launch.toml"
    path.write_text(dump_toml(table))
    with pytest.raises(ConfigError, match=message):
        L.load_launch(path)


def test_unknown_and_missing_keys_are_refused(tmp_path):
    table = to_table(LP)
    path = tmp_path / "launch.toml"
    path.write_text(dump_toml({**table, "exit_speed_kmh": 200.0}))
    with pytest.raises(ConfigError, match="unknown key 'exit_speed_kmh'"):
        L.load_launch(path)
    del table["spin_rate_rad_s"]
    path.write_text(dump_toml(table))
    with pytest.raises(ConfigError, match="spin_rate_rad_s.*missing"):
        L.load_launch(path)


# --- tube ---------------------------------------------------------------------------------------


def test_muzzle_state_is_exit_speed_along_the_line_of_fire_in_hover_orientation_at_90_deg():
    w = world(elevation_deg=90.0, azimuth_deg=30.0)
    x = L.tube_state(w.t_exit_s, w)
    assert_allclose(x[0:3], (0.0, 0.0, -LP.muzzle_height_m), atol=1e-12)
    assert_allclose(x[3:6], (0.0, 0.0, -LP.exit_speed_m_s), atol=1e-12)
    assert_allclose(x[10:13], (0.0, 0.0, LP.spin_rate_rad_s), atol=1e-12)
    # fired upright the shaft is vertical: hover attitude, only the heading turns
    rot = frames.quat_rotation_rows(*x[6:10])
    assert_allclose(rot[8], 1.0, atol=1e-12)
    # the nose (-z_body) points along the line of fire for any elevation
    w = world(elevation_deg=40.0, azimuth_deg=-120.0)
    x = L.tube_state(w.t_exit_s, w)
    r = frames.quat_rotation_rows(*x[6:10])
    assert_allclose((-r[2], -r[5], -r[8]), np.array(x[3:6]) / LP.exit_speed_m_s, atol=1e-12)


def test_tube_derivative_matches_the_closed_form_by_finite_differences():
    h = 1e-6
    for t in (0.3, LP.fire_time_s + 0.3 * LP.tube_time_s, LP.fire_time_s + 0.9 * LP.tube_time_s):
        x = L.tube_state(t, WORLD)
        fd = (np.array(L.tube_state(t + h, WORLD)) - np.array(L.tube_state(t - h, WORLD))) / (2 * h)
        # central difference of a quadratic in t: exact up to rounding
        assert_allclose(L.tube_derivative(t, x, WORLD), fd, atol=2e-6)


# --- ballistic ------------------------------------------------------------------------------------


def test_drag_free_flight_is_the_closed_form_parabola_with_a_free_spin():
    w = world(drag_coefficient=0.0, deploy_timer_s=20.0)
    ts, xs, ph = fly(w, 8.0)
    x0 = L.tube_state(w.t_exit_s, w)
    free = ts >= w.t_exit_s
    assert np.all(ph[free] == L.Phase.BALLISTIC) and np.all(ph[~free] == L.Phase.TUBE)
    tau = ts[free] - w.t_exit_s
    p = np.array(x0[0:3]) + np.outer(tau, x0[3:6]) + 0.5 * np.outer(tau * tau, (0.0, 0.0, G))
    # RK4 integrates a quadratic exactly: the error is rounding over 7000 steps
    assert_allclose(xs[free, 0:3], p, rtol=0.0, atol=1e-9)
    assert_allclose(xs[free, 5], x0[5] + G * tau, rtol=0.0, atol=1e-9)
    # torque-free axisymmetric body spinning about its axis: constant rate, q = q0 * qz(w tau)
    wz = LP.spin_rate_rad_s
    assert_allclose(xs[free, 10:13], np.tile((0.0, 0.0, wz), (free.sum(), 1)), atol=1e-12)
    half = 0.5 * wz * tau
    q_expected = np.array([frames.quat_multiply(x0[6:10], (math.cos(a), 0.0, 0.0, math.sin(a)))
                           for a in half])
    assert_allclose(xs[free, 6:10], q_expected, atol=1e-9)
    assert np.all(xs[free, 13:15] == 0.0)  # rotors folded


def mechanical_energy(x, w):
    v, om = np.asarray(x[3:6]), np.asarray(x[10:13])
    return (0.5 * w.mass * v @ v + 0.5 * np.asarray(w.j_folded) @ (om * om)
            - w.mass * G * x[2])


def test_with_drag_mechanical_energy_decreases_monotonically_at_the_drag_power():
    w = world(deploy_timer_s=20.0)
    ts, xs, _ = fly(w, 10.0)
    free = ts > w.t_exit_s + DT  # whole steps after the muzzle
    e = np.array([mechanical_energy(x, w) for x in xs[free]])
    de = np.diff(e)
    assert np.all(de < 0.0)
    # dE/dt = F . V_cp (the drag acts at the point whose air velocity it opposes): trapezoid rule
    power = []
    for x in xs[free]:
        f, mom, rot = L.projectile_aero(x, w)
        r = np.array(rot).reshape(3, 3)
        power.append(f @ (r.T @ x[3:6]) + mom @ x[10:13])
    power = np.array(power)
    assert_allclose(de / DT, 0.5 * (power[1:] + power[:-1]), rtol=1e-4)
    assert e[0] - e[-1] > 0.1 * e[0]  # drag matters: >10 % of the energy is lost


def test_centre_of_pressure_moment_turns_the_nose_into_the_flow():
    # body air velocity V (sin a, 0, -cos a): flying nose first with the body moving along +x
    a, speed = math.radians(10.0), 40.0
    v_ned = (speed * math.sin(a), 0.0, -speed * math.cos(a))  # level attitude: R = I
    x = (0.0, 0.0, -50.0, *v_ned, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    xd = L.ballistic_derivative(0.0, x, WORLD)
    c, k = LP.centre_of_pressure_offset_m, WORLD.k_drag
    # M_y = c F_x = -c k V^2 sin a: the nose (-z) rotates towards +x, into the velocity
    assert_allclose(xd[11], -c * k * speed ** 2 * math.sin(a) / LP.jyy_folded_kg_m2, rtol=1e-12)
    assert xd[10] == 0.0 and xd[12] == 0.0
    assert_allclose(xd[3:6], (-k * speed * v_ned[0] / WORLD.mass, 0.0,
                              G - k * speed * v_ned[2] / WORLD.mass), rtol=1e-12)


def test_accelerometer_reads_tube_reaction_kick_and_free_fall():
    w = world(drag_coefficient=0.0)
    rest = L.initial_state(w)
    f = L.specific_force_frd(0.0, rest, ZERO_U, w, L.initial_mode())
    assert_allclose(np.linalg.norm(f), G, rtol=1e-12)
    r = np.array(frames.quat_rotation_rows(*rest[6:10])).reshape(3, 3)
    assert_allclose(f, r.T @ (0.0, 0.0, -G), atol=1e-12)
    t = LP.fire_time_s + 0.5 * LP.tube_time_s
    x = L.tube_state(t, w)
    f = L.specific_force_frd(t, x, ZERO_U, w, L.initial_mode())
    r = np.array(frames.quat_rotation_rows(*x[6:10])).reshape(3, 3)  # spun in the rifling
    assert_allclose(f, r.T @ (np.array(w.direction_ned) * w.accel_m_s2 - (0.0, 0.0, G)),
                    atol=1e-9)
    assert f[2] < -300.0 * G  # ~300 g along the shaft, towards the tail
    x = L.tube_state(w.t_exit_s, w)
    f = L.specific_force_frd(w.t_exit_s, x, ZERO_U, w, L.LaunchMode(L.Phase.BALLISTIC))
    assert_allclose(f, (0.0, 0.0, 0.0), atol=1e-12)


# --- deployment -----------------------------------------------------------------------------------

BUSY = (3.0, -2.0, -80.0, 9.0, 1.5, -1.0, *frames.quat_from_euler((0.4, -1.2, 2.0)),
        0.7, -1.1, 6.0, 150.0, 170.0)
BUSY_U = ActuatorCommand(300.0, 320.0, 0.1, -0.12)


def test_deploying_starts_as_the_ballistic_body_and_ends_as_the_eq_1_11_vehicle():
    t0 = 7.0
    mode = L.LaunchMode(L.Phase.DEPLOYING, t0)
    env = model.Environment((0.2, -0.1, 0.3), (0.001, 0.0, -0.002), (2.0, 1.0, 0.0))
    start = L.deploying_derivative(t0, BUSY, BUSY_U, WORLD, mode, env)
    ball = L.ballistic_derivative(t0, BUSY, WORLD, env)
    assert_allclose(start[:13], ball[:13], rtol=1e-12, atol=1e-12)
    # rotors: the lag towards the command from the first instant
    tau = LP.rotor_time_constant_s
    assert_allclose(start[13:], ((300.0 - 150.0) / tau, (320.0 - 170.0) / tau), rtol=1e-12)
    t1 = t0 + LP.deploy_duration_s
    end = L.deploying_derivative(t1, BUSY, BUSY_U, WORLD, mode, env)
    fly_ = model.derivative(t1, BUSY, BUSY_U, WORLD.vehicle, env)
    assert_allclose(end, fly_, rtol=1e-10, atol=1e-10)
    assert_allclose(L.derivative(t1, BUSY, BUSY_U, WORLD, L.LaunchMode(L.Phase.FLYING, t0), env),
                    fly_, rtol=0.0, atol=0.0)
    # smoothstep: s and ds/dt continuous, zero slope at both ends
    s_mid, sd_mid = L.deploy_fraction(t0 + 0.5 * LP.deploy_duration_s, mode, WORLD)
    assert_allclose((s_mid, sd_mid), (0.5, 1.5 / LP.deploy_duration_s), rtol=1e-12)
    assert L.deploy_fraction(t0, mode, WORLD) == (0.0, 0.0)
    assert_allclose(L.deploy_fraction(t1, mode, WORLD), (1.0, 0.0), atol=1e-12)


def test_flying_step_is_the_vehicle_models_rk4_step():
    mode = L.LaunchMode(L.Phase.FLYING, 1.0)
    x, m2 = L.step(5.0, BUSY, mode, BUSY_U, WORLD)
    assert m2 == mode
    assert x == model.rk4_step(5.0, BUSY, BUSY_U, WORLD.vehicle)


def test_unfolding_conserves_angular_momentum_so_the_spin_slows():
    # no drag, rotors commanded off (no rotor moment): torque-free but J grows
    w = world(drag_coefficient=0.0)
    x = (0.0, 0.0, -100.0, 5.0, 0.0, 0.0, *frames.quat_from_euler((0.0, -1.4, 0.3)),
         0.3, -0.2, 12.0, 0.0, 0.0)
    mode = L.LaunchMode(L.Phase.DEPLOYING, 0.0)

    def inertial_h(x, j):
        r = np.array(frames.quat_rotation_rows(*x[6:10])).reshape(3, 3)
        return r @ (np.asarray(j) * np.asarray(x[10:13]))

    h0 = inertial_h(x, w.j_folded)
    t = 0.0
    while mode.phase is L.Phase.DEPLOYING:
        x, mode = L.step(t, x, mode, ZERO_U, w)
        t += DT
    assert_allclose(t, LP.deploy_duration_s, atol=DT)
    assert_allclose(inertial_h(x, w.j_deployed), h0, rtol=1e-9, atol=1e-12)
    # the axial component alone: Jzz omega_z; the spin falls by Jzz_folded / Jzz_deployed
    assert_allclose(x[12], 12.0 * LP.jzz_folded_kg_m2 / w.j_deployed[2], rtol=1e-3)


def test_hand_over_to_flying_changes_nothing_on_the_trajectory():
    # continuing in DEPLOYING (s held at 1) and switching to FLYING give the same states
    mode_d = L.LaunchMode(L.Phase.DEPLOYING, 0.0)
    x_d = x_f = BUSY
    t = LP.deploy_duration_s
    for i in range(300):
        x_d = L.rk4_step(t + i * DT, x_d, BUSY_U, WORLD, mode_d)
        x_f, mf = L.step(t + i * DT, x_f, L.LaunchMode(L.Phase.FLYING, 0.0), BUSY_U, WORLD)
    assert_allclose(x_d, x_f, rtol=1e-9, atol=1e-9)


def test_timer_trigger_deploys_at_the_stated_time_and_flies_after_the_duration():
    ts, xs, ph = fly(WORLD, LP.fire_time_s + LP.deploy_timer_s + 0.5)
    t_dep = ts[np.argmax(ph == L.Phase.DEPLOYING)]  # first row in DEPLOYING: state after the step
    assert_allclose(t_dep, LP.fire_time_s + LP.deploy_timer_s + DT, atol=1e-9)
    t_fly = ts[np.argmax(ph == L.Phase.FLYING)]
    assert_allclose(t_fly - t_dep, LP.deploy_duration_s, atol=1.01 * DT)
    # the tube exit is exact even though it falls inside a step
    i_exit = np.argmax(ph == L.Phase.BALLISTIC)
    assert ts[i_exit - 1] < WORLD.t_exit_s <= ts[i_exit]
    assert np.all(np.diff(ph) >= 0)  # phases only move forward
    # rotors rest until deployment, then spin up through the lag (towards a zero command here)
    assert np.all(xs[ph < L.Phase.DEPLOYING, 13:15] == 0.0)


def test_command_trigger_is_channel_4_ignored_in_the_tube_and_latched():
    assert L.DEPLOY_CHANNEL == 4
    controls = [0.5, 0.5, 0.0, 0.0] + [0.0] * 12
    assert not L.deploy_requested(controls)
    controls[4] = 0.51
    assert L.deploy_requested(controls)
    assert not L.deploy_requested(controls[:4])
    w = world(deploy_trigger="command")
    t_cmd = 3.0
    ts, _, ph = fly(w, 4.0, deploy=lambda t: t >= t_cmd - 1e-9 or t < LP.fire_time_s + 0.005)
    # the request while still in the tube changed nothing; the one at 3 s started deployment
    t_dep = ts[np.argmax(ph == L.Phase.DEPLOYING)]
    assert_allclose(t_dep, t_cmd + DT, atol=1e-9)
    mode = L.advance(5.0, L.LaunchMode(L.Phase.DEPLOYING, 3.0), False, w)
    assert mode == L.LaunchMode(L.Phase.DEPLOYING, 3.0)  # no request can undo it
    # without a command, the timer of the command-mode file never fires
    _, _, ph = fly(w, LP.fire_time_s + LP.deploy_timer_s + 0.2)
    assert np.all(ph <= L.Phase.BALLISTIC)


def test_tube_phase_is_not_integrated_by_rk4():
    with pytest.raises(ValueError, match="closed form"):
        L.rk4_step(0.0, L.initial_state(WORLD), ZERO_U, WORLD, L.initial_mode())
