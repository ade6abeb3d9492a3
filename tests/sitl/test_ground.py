"""Ground contact (sitl.ground.step): rest, lift-off threshold, take-off, landing without bounce or
penetration, the on_ground flag and the accelerometer on the ground."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from glmav import frames
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand
from sitl import model as m
from sitl.ground import resting_state, step

P = load_vehicle()
G = P.gravity_m_s2
NO_DRAG = dataclasses.replace(P, downwash_model="none", cx_drag=0.0, cy_drag=0.0, cz_drag=0.0)
DT = m.DT_S


def thrust_command(params, factor, dcx=0.0, dcy=0.0):
    """Rotor speeds giving T_z = -factor m g with N = 0 (both Omega_i^2 scale with T_z)."""
    w1, w2 = params.hover_omegas()
    s = math.sqrt(factor)
    return ActuatorCommand(s * w1, s * w2, dcx, dcy)


def fly(x, u, params, n, env=m.ZERO_ENV, ground_z=0.0):
    """Run n steps; return the states (after each step) and the on_ground flags."""
    xs, flags = [], []
    for i in range(n):
        x, on_ground = step(i * DT, x, u, params, env, DT, ground_z)
        xs.append(x)
        flags.append(on_ground)
    return np.array(xs), np.array(flags)


@pytest.mark.parametrize("ground_z", [0.0, -12.5, 3.0])
@pytest.mark.parametrize("psi", [0.0, 2.5])
@pytest.mark.parametrize("factor,env", [
    (0.0, m.ZERO_ENV),  # rotors idle
    (0.9, m.Environment(wind_ned=(4.0, -3.0, 0.0))),  # 90 % thrust in a side wind
    (0.5, m.Environment(force_ned=(0.2, 0.1, 1.0), moment_frd=(1e-3, 0.0, 0.0))),
])
def test_resting_vehicle_stays_put(ground_z, psi, factor, env):
    x0 = m.initial_state((1.0, 2.0, ground_z), (0, 0, 0), (0.0, 0.0, psi), (0, 0, 0), P,
                         hover_rotors=False)
    u = thrust_command(P, factor, 0.05, -0.05)
    xs, flags = fly(x0, u, P, 500, env, ground_z)
    assert flags.all()
    assert_allclose(xs[:, 0:13], np.tile(np.asarray(x0[0:13]), (500, 1)), rtol=0, atol=1e-15)
    acc = m.specific_force_frd(tuple(xs[-1]), u, P, env, on_ground=True)
    assert_allclose(acc, (0.0, 0.0, -G), atol=1e-15)


@pytest.mark.parametrize("factor,lifts", [(0.9999, False), (1.0001, True), (1.2, True),
                                          (0.5, False)])
def test_lift_off_threshold_is_the_weight(factor, lifts):
    x0 = m.initial_state((0, 0, 0.0), (0, 0, 0), (0, 0, 0), (0, 0, 0), P, hover_rotors=False)
    u = thrust_command(P, factor)  # T_z = -factor m g
    xs, flags = fly(x0, u, P, 50)
    assert not flags.any() if lifts else flags.all()
    assert (xs[-1, 2] < 0.0) == lifts


def test_an_upward_external_force_lifts_it():
    x0 = m.initial_state((0, 0, 0.0), (0, 0, 0), (0, 0, 0), (0, 0, 0), P, hover_rotors=False)
    u = thrust_command(P, 0.9)  # net without load: +0.1 m g = 0.40 N down
    up = m.Environment(force_ned=(0.0, 0.0, -0.5))
    down = m.Environment(force_ned=(0.0, 0.0, -0.3))
    assert not step(0.0, x0, u, P, up).on_ground
    assert step(0.0, x0, u, P, down).on_ground


@pytest.mark.parametrize("ground_z", [0.0, -7.0])
@pytest.mark.parametrize("factor", [1.2, 2.0])
def test_take_off_follows_the_net_force(ground_z, factor):
    x0 = m.initial_state((0, 0, ground_z), (0, 0, 0), (0, 0, 0), (0, 0, 0), NO_DRAG,
                         hover_rotors=False)
    xs, flags = fly(x0, thrust_command(NO_DRAG, factor), NO_DRAG, 1000, ground_z=ground_z)
    assert not flags.any()
    t = DT * np.arange(1, 1001)
    a_up = (factor - 1.0) * G
    assert_allclose(xs[:, 2], ground_z - 0.5 * a_up * t * t, rtol=0, atol=1e-9)
    # with drag on it still climbs, monotonically
    xs_d, flags_d = fly(x0, thrust_command(P, factor), P, 1000, ground_z=ground_z)
    assert not flags_d.any() and (np.diff(xs_d[:, 2]) < 0.0).all()


@pytest.mark.parametrize("ground_z", [0.0, 4.0])
def test_landing_time_without_bounce_or_penetration(ground_z):
    factor, height = 0.8, 2.0
    x0 = m.initial_state((0, 0, ground_z - height), (0, 0, 0), (0.0, 0.0, 1.2), (0, 0, 0),
                         NO_DRAG)
    xs, flags = fly(x0, thrust_command(NO_DRAG, factor), NO_DRAG, 2500, ground_z=ground_z)
    t_contact = math.sqrt(2.0 * height / ((1.0 - factor) * G))  # 1.428 s
    first = int(np.argmax(flags))
    assert first == math.ceil(t_contact / DT) - 1  # the step that ends past t_contact
    assert flags[first:].all() and not flags[:first].any()
    assert (xs[:, 2] <= ground_z).all()
    assert_allclose(xs[first:, 2], ground_z, rtol=0, atol=0)
    assert_allclose(xs[first:, 3:6], 0.0, rtol=0, atol=0)
    assert_allclose(m.euler(tuple(xs[-1])), (0.0, 0.0, 1.2), atol=1e-14)


@pytest.mark.parametrize("eta", [(0.05, 0.0, 1.2), (0.1, -0.2, -2.0)])
@pytest.mark.parametrize("w0", [(0.0, 0.0, 0.0), (0.3, -0.2, 0.5)])
def test_tilted_landing_rests_level_with_yaw_kept(eta, w0):
    x0 = m.initial_state((0, 0, -1.0), (0.5, 0, 1.0), eta, w0, P)
    u = thrust_command(P, 0.7)
    xs, flags = fly(x0, u, P, 1500)
    first = int(np.argmax(flags))
    assert flags.any() and flags[first:].all() and not flags[:first].any()
    assert (xs[:, 2] <= 0.0).all()
    # from touchdown on the state is frozen: on the plane, still, level, same x, y and yaw
    assert_allclose(xs[first:, :13], np.tile(xs[first, :13], (len(xs) - first, 1)), rtol=0, atol=0)
    assert_allclose(xs[first, 2:6], 0.0, rtol=0, atol=0)
    phi, theta, psi = m.euler(tuple(xs[first]))
    assert_allclose((phi, theta), 0.0, atol=1e-15)
    # x, y and yaw are those of the touchdown step: within one step of motion of the last flight
    prev = tuple(xs[first - 1])
    speed = np.linalg.norm(prev[3:5])
    assert_allclose(xs[first, :2], prev[:2], rtol=0, atol=1.1 * speed * DT)
    rate = np.linalg.norm(prev[10:13])
    assert abs(frames.wrap_pi(psi - m.euler(prev)[2])) <= 2.0 * rate * DT + 1e-12
    acc = m.specific_force_frd(tuple(xs[-1]), u, P, on_ground=True)
    assert_allclose(acc, (0.0, 0.0, -G), atol=1e-14)


def test_hard_landing_with_thrust_above_weight_is_clamped_then_climbs():
    x0 = m.initial_state((0, 0, -0.01), (0, 0, 3.0), (0, 0, 0), (0, 0, 0), NO_DRAG)
    xs, flags = fly(x0, thrust_command(NO_DRAG, 1.5), NO_DRAG, 300)
    assert not flags.any()
    assert (xs[:, 2] <= 0.0).all()
    hit = int(np.argmax(xs[:, 2] == 0.0))
    assert xs[hit, 5] == 0.0 and hit < 10  # downward speed removed at the plane, no bounce
    t = DT * np.arange(1, 300 - hit)
    # from rest on the plane it climbs at (1.5 - 1) g
    assert_allclose(xs[hit + 1:, 2], -0.25 * G * t * t, rtol=0, atol=1e-9)


@pytest.mark.parametrize("eta", [(0.3, -0.2, 0.7), (-0.5, 0.4, -3.0)])
def test_resting_state_levels_roll_and_pitch(eta):
    x = m.initial_state((1.0, 2.0, 0.5), (1, 2, 3), eta, (1, 2, 3), P)
    r = resting_state(x, 0.0)
    assert_allclose(r[:6], (1.0, 2.0, 0.0, 0.0, 0.0, 0.0), rtol=0, atol=0)
    assert_allclose(m.euler(r), (0.0, 0.0, eta[2]), atol=1e-14)
    assert_allclose(np.linalg.norm(r[6:10]), 1.0, atol=1e-16)
    assert_allclose(r[10:], (0.0, 0.0, 0.0) + x[13:], rtol=0, atol=0)
    assert_allclose(np.asarray(frames.quat_to_rotmat(r[6:10]))[2], (0.0, 0.0, 1.0), atol=1e-16)
