"""glmav.rotor: Eq. 5 thrust and Eq. 10 moments against values worked by hand, the ERRATA
identities T_x = -M/d and T_y = L/d, and hover (Table 1 vehicle): T_z = -m g and no moments."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from glmav.params import load_vehicle
from glmav.rotor import rotor_moments_eq10, rotor_thrust_eq5

P = load_vehicle()


def test_level_swashplate_gives_axial_thrust_and_yaw_only():
    w1, w2 = 300.0, 250.0
    t = rotor_thrust_eq5(w1, w2, 0.0, 0.0, P)
    tau = rotor_moments_eq10(w1, w2, 0.0, 0.0, P)
    s, a, b = P.sigma_efficiency, P.alpha_N_s2_per_rad2, P.beta_N_s2_per_rad2
    assert t[0] == 0.0 and t[1] == 0.0
    assert t[2] == pytest.approx(s * (a * w1 ** 2 + b * w2 ** 2), rel=1e-15)
    assert t[2] < 0.0  # alpha, beta < 0: up
    assert tau[:2] == (0.0, 0.0)
    assert tau[2] == pytest.approx(P.gamma1_Nm_s2_per_rad2 * w1 ** 2
                                   + P.gamma2_Nm_s2_per_rad2 * w2 ** 2, rel=1e-15)


def test_tilted_swashplate_by_hand():
    """delta_cx = 0.1, delta_cy = -0.05 rad, Omega = (280, 260) rad/s, Eq. 5 and 10 written out."""
    w1, w2, dx, dy = 280.0, 260.0, 0.1, -0.05
    s, a, b, d = (P.sigma_efficiency, P.alpha_N_s2_per_rad2, P.beta_N_s2_per_rad2,
                  P.rotor2_offset_d_m)
    W1, W2 = w1 * w1, w2 * w2
    want_t = (-b * math.sin(dy) * math.cos(dx) * W2, -b * math.sin(dx) * W2,
              s * a * W1 + s * b * math.cos(dx) * math.cos(dy) * W2)
    want_tau = (-d * b * math.sin(dx) * W2, d * b * math.sin(dy) * math.cos(dx) * W2,
                P.gamma1_Nm_s2_per_rad2 * W1 + P.gamma2_Nm_s2_per_rad2 * W2)
    assert_allclose(rotor_thrust_eq5(w1, w2, dx, dy, P), want_t, rtol=1e-14)
    assert_allclose(rotor_moments_eq10(w1, w2, dx, dy, P), want_tau, rtol=1e-14)
    # the signs: b < 0, so a positive delta_cx gives T_y > 0 and L > 0 (T_y = L/d)
    t, tau = rotor_thrust_eq5(w1, w2, dx, dy, P), rotor_moments_eq10(w1, w2, dx, dy, P)
    assert t[1] > 0.0 and tau[0] > 0.0


def test_errata_lateral_thrust_is_the_moment_over_d():
    rng = np.random.default_rng(5)
    d = P.rotor2_offset_d_m
    for w1, w2, dx, dy in rng.uniform((0, 0, -0.3, -0.3), (600, 600, 0.3, 0.3), (50, 4)):
        t = rotor_thrust_eq5(w1, w2, dx, dy, P)
        tau = rotor_moments_eq10(w1, w2, dx, dy, P)
        assert t[0] == pytest.approx(-tau[1] / d, rel=1e-12, abs=1e-15)
        assert t[1] == pytest.approx(tau[0] / d, rel=1e-12, abs=1e-15)


def test_hover_speeds_hold_the_weight_without_moments():
    w1, w2 = P.hover_omegas()
    t = rotor_thrust_eq5(w1, w2, 0.0, 0.0, P)
    tau = rotor_moments_eq10(w1, w2, 0.0, 0.0, P)
    assert t[2] == pytest.approx(-P.weight_N, rel=1e-12)
    assert tau[2] == pytest.approx(0.0, abs=1e-12 * P.weight_N)
