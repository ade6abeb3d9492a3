"""Allocation (ERRATA Eq. 14): round trips against the forward maps Eq. 5/10, limits, priority."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.control.allocation import (
    Allocator,
    forward_exact,
    forward_small_angle,
    inverse_exact,
    inverse_small_angle,
    lateral_thrust,
)
from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand

VP = load_vehicle(nominal=True)
W = VP.weight_N
# (T_z, L, M, N) demands inside the actuator box
FEASIBLE = [
    (-W, 0.0, 0.0, 0.0),
    (-W, 1e-3, -2e-3, 0.0),
    (-1.3 * W, 5e-3, 4e-3, 2e-4),
    (-0.6 * W, -3e-3, 1e-3, -1e-4),
    (-2.0 * W, 1.2e-2, -8e-3, 5e-4),
]
SCALE = np.array([W, 1e-2, 1e-2, 1e-3])  # magnitudes for the 1e-12 relative round trip


@pytest.mark.parametrize("demand", FEASIBLE)
@pytest.mark.parametrize("mode", ["exact", "small_angle"])
def test_round_trip_within_1e12(demand, mode):
    fwd = forward_exact if mode == "exact" else forward_small_angle
    out = Allocator(VP, mode).allocate(*demand)
    assert not out.saturation.any
    assert_allclose(np.array(fwd(VP, out.command)) / SCALE, np.array(demand) / SCALE,
                    rtol=0, atol=1e-12)
    assert_allclose(out.achieved, demand, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("demand", FEASIBLE)
def test_inverse_functions_match_forward_maps(demand):
    w1, w2, dcx, dcy = inverse_exact(VP, *demand)
    u = ActuatorCommand(math.sqrt(w1), math.sqrt(w2), dcx, dcy)
    assert_allclose(np.array(forward_exact(VP, u)) / SCALE, np.array(demand) / SCALE, atol=1e-13)
    w1, w2, dcx, dcy = inverse_small_angle(VP, *demand)
    u = ActuatorCommand(math.sqrt(w1), math.sqrt(w2), dcx, dcy)
    assert_allclose(np.array(forward_small_angle(VP, u)) / SCALE, np.array(demand) / SCALE,
                    atol=1e-13)


def test_hover_speeds_are_the_errata_values():
    cmd = Allocator(VP).allocate(-W, 0.0, 0.0, 0.0).command
    assert_allclose((cmd.omega1_rad_s, cmd.omega2_rad_s), (225.84, 238.25), atol=0.01)
    assert_allclose((cmd.delta_cx_rad, cmd.delta_cy_rad), (0.0, 0.0), atol=1e-15)


@pytest.mark.parametrize("axis", [1, 2])
def test_small_angle_and_exact_differ_as_errata_says_at_6_deg(axis):
    # L or M giving delta ~ 6 deg at hover: ERRATA, <= 0.7 rad/s and <= 0.02 deg
    w2 = VP.hover_omegas()[1] ** 2
    k = -VP.rotor2_offset_d_m * VP.beta_N_s2_per_rad2 * w2 * math.radians(6.0)
    demand = [-W, 0.0, 0.0, 0.0]
    demand[axis] = k
    a = Allocator(VP, "exact").allocate(*demand).command
    b = Allocator(VP, "small_angle").allocate(*demand).command
    dw = max(abs(a.omega1_rad_s - b.omega1_rad_s), abs(a.omega2_rad_s - b.omega2_rad_s))
    dd = max(abs(a.delta_cx_rad - b.delta_cx_rad), abs(a.delta_cy_rad - b.delta_cy_rad))
    assert 0.05 < dw <= 0.7
    assert 0.0 < math.degrees(dd) <= 0.02


def test_lateral_thrust_is_minus_m_over_d_and_l_over_d():
    out = Allocator(VP).allocate(-W, 4e-3, -3e-3, 0.0)
    tx, ty = lateral_thrust(VP, out.command)
    d = VP.rotor2_offset_d_m
    assert_allclose((tx, ty), (3e-3 / d, 4e-3 / d), rtol=1e-12)


def _within_limits(cmd):
    eps = 1e-9
    return (VP.omega1_min_rad_s - eps <= cmd.omega1_rad_s <= VP.omega1_max_rad_s + eps
            and VP.omega2_min_rad_s - eps <= cmd.omega2_rad_s <= VP.omega2_max_rad_s + eps
            and abs(cmd.delta_cx_rad) <= VP.delta_max_rad + eps
            and abs(cmd.delta_cy_rad) <= VP.delta_max_rad + eps)


@pytest.mark.parametrize("mode", ["exact", "small_angle"])
@pytest.mark.parametrize("seed", range(4))
def test_limits_enforced_on_random_demands(mode, seed):
    rng = np.random.default_rng(seed)
    alloc = Allocator(VP, mode)
    for _ in range(200):
        d = (-abs(rng.normal(0, 3 * W)), rng.normal(0, 0.05), rng.normal(0, 0.05),
             rng.normal(0, 5e-3))
        out = alloc.allocate(*d)
        assert _within_limits(out.command)
        assert_allclose(out.achieved, (forward_exact if mode == "exact" else forward_small_angle)(
            VP, out.command), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("mode", ["exact", "small_angle"])
@pytest.mark.parametrize("n_req", [0.5, -0.5])
def test_yaw_is_given_up_first(mode, n_req):
    alloc = Allocator(VP, mode)
    demand = (-1.2 * W, 2e-3, -1e-3, n_req)
    out = alloc.allocate(*demand)
    assert out.saturation.yaw and not out.saturation.thrust and not out.saturation.delta
    tz, el, em, en = out.achieved
    assert_allclose((tz, el, em), demand[:3], rtol=1e-9)  # thrust, roll, pitch kept
    assert 0.0 < en / n_req < 1.0  # yaw relaxed toward the feasible range
    # and it is the largest feasible |N|: a rotor is at a limit, or the lower rotor is as slow
    # as the roll/pitch demand allows (a swashplate angle at delta_max)
    c = out.command
    w1, w2 = c.omega1_rad_s, c.omega2_rad_s
    at_limit = [abs(w1 - VP.omega1_max_rad_s), abs(w1 - VP.omega1_min_rad_s),
                abs(w2 - VP.omega2_max_rad_s), abs(w2 - VP.omega2_min_rad_s),
                VP.delta_max_rad - max(abs(c.delta_cx_rad), abs(c.delta_cy_rad))]
    assert min(at_limit) < 1e-6


@pytest.mark.parametrize("mode", ["exact", "small_angle"])
def test_thrust_clamped_to_rotor_box(mode):
    alloc = Allocator(VP, mode)
    out = alloc.allocate(-10 * W, 0.0, 0.0, 0.0)
    assert out.saturation.thrust
    lo, _ = alloc.thrust_range()
    assert_allclose(out.achieved[0], lo, rtol=1e-12)
    assert_allclose((out.command.omega1_rad_s, out.command.omega2_rad_s),
                    (VP.omega1_max_rad_s, VP.omega2_max_rad_s), rtol=1e-12)


@pytest.mark.parametrize("mode", ["exact", "small_angle"])
def test_swashplate_clipped(mode):
    out = Allocator(VP, mode).allocate(-W, 0.2, 0.0, 0.0)
    assert out.saturation.delta
    assert_allclose(abs(out.command.delta_cx_rad), VP.delta_max_rad, rtol=1e-12)
    # the achieved roll moment has the requested sign
    assert out.achieved[1] > 0.0


def test_bad_mode_rejected():
    with pytest.raises(ValueError, match="allocation mode"):
        Allocator(VP, "linear")
