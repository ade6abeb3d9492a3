"""The INDI law (autopilot.control.indi) against known answers.

- the incremental moment is the model's inverse: given a known angular-acceleration error and the
  effectiveness B of the nominal Eq. 14 model at an actuator state, the increment Delta u
  reproduces J Delta alpha through B to rounding, and through the nominal model itself where that
  model is linear in the increment (roll/pitch at any state; yaw at a centred swashplate); B is
  the model's Jacobian (central differences);
- the filter H(s) = w^2/(s^2 + 2 zeta w s + w^2): DC gain 1, |H| = 1/sqrt(2) at the cut-off
  (Butterworth), the derivative state is the filtered derivative (a ramp's slope), and the
  stepped filter has the transfer function it reports;
- a constant unknown external force and moment are rejected with zero steady-state offset on the
  nominal model (Eq. 13 plant with the lateral rotor force, no noise), and the law's estimates
  converge to them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control import registry
from autopilot.control.allocation import forward_small_angle
from autopilot.control.indi import (
    SecondOrderFilter,
    actuator_increment,
    effectiveness_eq14,
    incremental_moment,
)
from autopilot.vehicle import load_nominal_vehicle
from glmav.signals import ActuatorCommand, Reference
from tests.plant_eq13 import hover_state, simulate_discrete

VEHICLE = load_nominal_vehicle()
J = np.array([VEHICLE.jxx_kg_m2, VEHICLE.jyy_kg_m2, VEHICLE.jzz_kg_m2])
# an actuator state away from hover: rotors 5 % apart from it, swashplate tilted
W_HOVER = VEHICLE.hover_omegas()
U0 = (1.05 * W_HOVER[0] ** 2, 0.97 * W_HOVER[1] ** 2, 0.04, -0.07)


def _small_angle(w1, w2, dcx, dcy):
    return np.array(forward_small_angle(VEHICLE, ActuatorCommand(math.sqrt(w1), math.sqrt(w2),
                                                                 dcx, dcy)))


def test_effectiveness_is_the_jacobian_of_the_nominal_model():
    b = np.array(effectiveness_eq14(VEHICLE, *U0))
    fd = np.empty((4, 4))
    for k in range(4):
        h = 1e-3 * abs(U0[k])
        up, dn = list(U0), list(U0)
        up[k] += h
        dn[k] -= h
        fd[:, k] = (_small_angle(*up) - _small_angle(*dn)) / (2.0 * h)
    assert_allclose(b, fd, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("dalpha", [(3.0, 0.0, 0.0), (0.0, -2.0, 0.0), (1.5, 2.5, 0.0),
                                    (0.0, 0.0, 4.0), (-1.0, 0.5, -3.0)])
def test_increment_reproduces_the_angular_acceleration_error_through_the_effectiveness(dalpha):
    dnu = np.array((0.0, *(J * np.array(dalpha))))
    du = np.array(actuator_increment(VEHICLE, *U0, tuple(dnu)))
    b = np.array(effectiveness_eq14(VEHICLE, *U0))
    scale = np.max(np.abs(dnu))
    assert_allclose(b @ du, dnu, rtol=1e-12, atol=1e-14 * scale)
    assert_allclose(du, np.linalg.solve(b, dnu), rtol=1e-10, atol=1e-14 * np.max(np.abs(du)))


@pytest.mark.parametrize("dalpha", [(3.0, 0.0, 0.0), (0.0, -2.0, 0.0), (1.5, 2.5, 0.0)])
def test_roll_pitch_increment_is_the_nominal_models_inverse(dalpha):
    """A roll/pitch step leaves T_z and N, hence W, unchanged: the small-angle model is then
    linear in the swashplate increment and returns J Delta alpha to rounding."""
    dnu = (0.0, *(J * np.array(dalpha)))
    du = actuator_increment(VEHICLE, *U0, dnu)
    assert du[0] == 0.0 and du[1] == 0.0
    got = _small_angle(*(np.array(U0) + np.array(du))) - _small_angle(*U0)
    # rounding: of the difference of two moments of ~ d b W2 delta ~ 3e-3 N m
    assert_allclose(got, dnu, rtol=1e-9, atol=1e-16)


def test_yaw_increment_at_a_centred_swashplate_is_the_nominal_models_inverse():
    u0 = (U0[0], U0[1], 0.0, 0.0)
    dnu = (0.0, 0.0, 0.0, J[2] * 4.0)
    du = actuator_increment(VEHICLE, *u0, dnu)
    got = _small_angle(*(np.array(u0) + np.array(du))) - _small_angle(*u0)
    assert_allclose(got, dnu, rtol=1e-10, atol=1e-15)


def test_incremental_moment_adds_the_inertia_times_the_missing_acceleration():
    k_f, dw_f, nu, w = (1e-3, -2e-3, 5e-4), (0.5, -0.2, 1.0), (2.0, 1.0, -1.0), (0.3, -0.4, 2.0)
    tau = np.array(incremental_moment(k_f, dw_f, nu, w, tuple(J)))
    gyro = np.cross(w, J * np.array(w))
    assert_allclose(tau, np.array(k_f) + J * (np.array(nu) - np.array(dw_f)) + gyro,
                    rtol=1e-14, atol=1e-18)


# --- the filter --------------------------------------------------------------------------------


@pytest.mark.parametrize("cutoff_hz", [5.0, 8.0, 20.0])
def test_filter_dc_gain_and_cutoff(cutoff_hz):
    f = SecondOrderFilter(cutoff_hz, 1.0 / math.sqrt(2.0), 1e-3)
    wc = 2.0 * math.pi * cutoff_hz
    assert_allclose(f.frequency_response(0.0)[0], 1.0, rtol=1e-12)
    # ZOH-discretised Butterworth: |H| at the cut-off is 1/sqrt(2) up to O((w dt)^2)
    assert_allclose(abs(f.frequency_response(wc)[0]), 1.0 / math.sqrt(2.0),
                    rtol=2.0 * (wc * 1e-3) ** 2)
    assert abs(f.frequency_response(10.0 * wc)[0]) < 0.0105  # -40 dB/decade


def test_filter_step_ramp_and_sine_through_step():
    f = SecondOrderFilter(8.0, 1.0 / math.sqrt(2.0), 1e-3)
    y = yd = 0.0
    for _ in range(3000):
        y, yd = f.step(y, yd, 1.0)
    assert_allclose((y, yd), (1.0, 0.0), atol=1e-12)
    y = yd = 0.0
    for k in range(3000):  # ramp of slope 2: the derivative state tends to the slope
        y, yd = f.step(y, yd, 2.0 * k * 1e-3)
    # the held samples are a staircase, not the ramp: O((w dt)^2) below the slope at the samples
    assert_allclose(yd, 2.0, rtol=0.25 * (2.0 * math.pi * 8.0 * 1e-3) ** 2)
    w = 2.0 * math.pi * 8.0
    y = yd = 0.0
    out = []
    for k in range(6000):
        y, yd = f.step(y, yd, math.sin(w * k * 1e-3))
        out.append(y)
    tail = np.array(out[3000:])
    h = f.frequency_response(w)[0]
    # the stepped filter output is the sine through the reported transfer function
    t = np.arange(3001, 6001) * 1e-3
    want = abs(h) * np.sin(w * t + np.angle(h))
    assert_allclose(tail, want, atol=1e-9)


# --- closed loop: constant unknown loads ---------------------------------------------------------


@pytest.mark.parametrize("lateral", [False, True])
def test_constant_force_and_moment_are_rejected_with_zero_offset(lateral):
    """Nominal Eq. 13 plant (with and without the rotor's lateral force), no noise, a constant
    unknown force and moment from t = 0: after 20 s the position and yaw offsets are zero
    (< 1e-7 m, rad). Without the lateral force the law's estimates are the loads exactly
    (phi_p_hat = F/m, phi_psi_hat = M_z/J_z); with it they also hold the lateral rotor force,
    which the thrust command cannot produce and the estimate therefore takes as unknown."""
    law = registry.build("indi", VEHICLE)
    f_ext, m_ext = (0.6, -0.4, 0.8), (1.5e-3, -1.0e-3, 0.5e-3)
    hold = (0.0, 0.0, -100.0)
    ref = Reference.hold(hold, 0.2)
    outs = []
    res = simulate_discrete(law, hover_state(hold, 0.2), 20.0, lambda t: ref,
                            loads=lambda t: (f_ext, m_ext), lateral=lateral,
                            record=lambda t, x, o: outs.append(o))
    x = res["x"]
    assert_allclose(x[-1, 0:3], hold, atol=1e-7)
    assert abs(x[-1, 8] - 0.2) < 1e-7
    assert_allclose(x[-1, 3:6], 0.0, atol=1e-7)
    assert_allclose(x[-1, 9:12], 0.0, atol=1e-7)
    # the loads do move the vehicle (F/m ~ 2.4 m/s^2): the offset is rejected, not absent
    assert np.max(np.abs(x[:, 0:3] - hold)) > 1e-2
    if not lateral:
        assert_allclose(outs[-1].phi_p_hat, np.array(f_ext) / VEHICLE.mass_kg, rtol=1e-6)
        assert_allclose(outs[-1].phi_psi_hat, m_ext[2] / VEHICLE.jzz_kg_m2, rtol=1e-6)


def test_saturating_step_goes_through_the_shared_allocation_and_recovers():
    """A 10 m step (north and down) from hover saturates the actuators: the increment leaves the
    box, the shared allocation's priority rule takes over (saturation reported), nothing blows
    up (no wind-up: the estimates are of the loads, not integrators) and the vehicle settles on
    the new point with no offset."""
    law = registry.build("indi", VEHICLE)
    start, goal = (0.0, 0.0, -100.0), (10.0, 0.0, -95.0)
    ref = Reference.hold(goal)
    res = simulate_discrete(law, hover_state(start), 25.0, lambda t: ref, lateral=True)
    assert np.any(res["sat"][:2000])
    assert np.all(np.isfinite(res["x"]))
    assert_allclose(res["x"][-1, 0:3], goal, atol=1e-4)
    assert np.max(np.abs(res["x"][:, 6:8])) < 0.7  # the 35 deg tilt limit, plus the transient
