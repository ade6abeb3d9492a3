"""Minimum-snap polynomials: waypoints, continuity, optimality, yaw unwrap, mission helper."""

import math

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

from autopilot.navigation.minsnap import (
    PiecewisePolynomial,
    Waypoint,
    min_snap_constraints,
    min_snap_trajectory,
    smoothstep9,
    snap_cost,
    solve_min_snap,
    waypoint_trajectory,
)
from glmav.frames import wrap_pi

CASES = {
    "three": [Waypoint(0.0, (0.0, 0.0, -10.0), 0.0), Waypoint(2.0, (3.0, 1.0, -11.0), 0.5),
              Waypoint(6.0, (5.0, 5.0, -10.0), -0.5)],
    "fixed_velocity": [Waypoint(1.0, (0.0, 0.0, 0.0), 0.0),
                       Waypoint(3.0, (2.0, 0.0, 0.0), 1.0, (1.0, 0.5, 0.0)),
                       Waypoint(4.5, (3.0, 2.0, -1.0), 2.0),
                       Waypoint(8.0, (0.0, 4.0, -1.0), 3.0, (-1.0, 0.0, 0.2)),
                       Waypoint(10.0, (0.0, 0.0, 0.0), -3.0)],
    "uneven_times": [Waypoint(0.0, (0.0, 0.0, 0.0), 0.0), Waypoint(0.5, (0.2, 0.1, 0.0), 0.1),
                     Waypoint(20.0, (10.0, -3.0, 2.0), 0.2),
                     Waypoint(21.0, (10.5, -3.0, 2.0), 0.3)],
}
DEGREES = [7, 9, 11]


def _stack(waypoints, pos=True):
    wps = [Waypoint(*w) for w in waypoints]
    dur = np.diff([w.t_s for w in wps])
    vals = np.array([w.p_ned_m for w in wps]) if pos else np.array([[w.psi_rad] for w in wps])
    vel = [None if (w.v_ned_m_s is None or not pos) else np.array(w.v_ned_m_s) for w in wps]
    return dur, vals, vel


def _quadrature_cost(traj: PiecewisePolynomial) -> float:
    """sum int |p^(4)|^2 dt by 12-point Gauss-Legendre per segment (exact for degree <= 12)."""
    x, w = np.polynomial.legendre.leggauss(12)
    total = 0.0
    for i, (a, b) in enumerate(zip(traj.knots_s[:-1], traj.knots_s[1:], strict=True)):
        for xi, wi in zip(x, w, strict=True):
            snap = np.array(traj.evaluate(i, a + (b - a) * (xi + 1) / 2).p[4])
            total += wi * (b - a) / 2 * float(snap @ snap)
    return total


@pytest.mark.parametrize("degree", DEGREES)
@pytest.mark.parametrize("case", CASES)
def test_waypoints_are_hit_exactly_at_their_times(case, degree):
    wps = CASES[case]
    tr = min_snap_trajectory(wps, degree)
    for w in wps:
        r = tr.sample(w.t_s)
        assert_allclose(r.p[0], w.p_ned_m, rtol=0, atol=1e-10)
        assert_allclose(wrap_pi(r.psi[0] - w.psi_rad), 0.0, atol=1e-10)
        if w.v_ned_m_s is not None:
            assert_allclose(r.p[1], w.v_ned_m_s, rtol=0, atol=1e-9)


@pytest.mark.parametrize("degree", DEGREES)
@pytest.mark.parametrize("case", CASES)
def test_derivatives_0_to_4_continuous_at_interior_waypoints(case, degree):
    """Left limit (segment i-1 at t_i) == right limit (segment i at t_i), p .. p^(4), psi..psi''."""
    tr = min_snap_trajectory(CASES[case], degree)
    for i in range(1, tr.segment_count):
        t = tr.knots_s[i]
        left, right = tr.evaluate(i - 1, t), tr.evaluate(i, t)
        scale = 1.0 + np.abs(np.array(left.p[1:])).max()
        assert_allclose(np.array(left.p), np.array(right.p), rtol=0, atol=1e-8 * scale)
        assert_allclose(wrap_pi(left.psi[0] - right.psi[0]), 0.0, atol=1e-10)
        assert_allclose(left.psi[1:], right.psi[1:], rtol=0, atol=1e-8 * scale)


@pytest.mark.parametrize("degree,rest_order", [(7, 3), (9, 4), (11, 4)])
def test_rest_at_both_ends_then_hold(degree, rest_order):
    wps = CASES["three"]
    tr = min_snap_trajectory(wps, degree)
    for t, w, seg in ((wps[0].t_s, wps[0], 0), (wps[-1].t_s, wps[-1], tr.segment_count - 1)):
        r = tr.evaluate(seg, t)
        assert_allclose(np.array(r.p[1:rest_order + 1]), 0.0, atol=1e-9)
        assert_allclose(r.psi[1:], 0.0, atol=1e-9)
        for dt in (-3.0, 3.0):  # the hold outside the knots
            if (dt < 0) == (seg == 0):
                h = tr.sample(t + dt)
                assert_allclose(h.p[0], w.p_ned_m, atol=1e-10)
                assert_allclose(np.array(h.p[1:]), 0.0, atol=0)


@pytest.mark.parametrize("dist,dur", [(1.0, 1.0), (-4.0, 3.0), (10.0, 7.5)])
def test_single_degree9_segment_is_the_smoothstep(dist, dur):
    """Rest to rest with derivatives 1..4 zero at both ends and degree 9: the constraints fix the
    polynomial, which is the 9th-degree smoothstep (known answer)."""
    tr = min_snap_trajectory([Waypoint(0.0, (1.0, 0.0, 0.0), 0.0),
                              Waypoint(dur, (1.0 + dist, 0.0, 0.0), 0.0)], degree=9)
    for t in np.linspace(0.0, dur, 11):
        assert_allclose(tr.sample(t).p[0][0], 1.0 + dist * smoothstep9(t / dur), atol=1e-12)


@pytest.mark.parametrize("case", CASES)
def test_cost_formula_matches_quadrature(case):
    tr = min_snap_trajectory(CASES[case], 9)
    dur, vals, vel = _stack(CASES[case])
    x = solve_min_snap(dur, vals, vel, 9)  # (seg, ch, coeff)
    stacked = x.transpose(0, 2, 1).reshape(-1, 3)
    assert_allclose(snap_cost(dur, stacked, 9), _quadrature_cost(tr), rtol=1e-9)


@pytest.mark.parametrize("degree", [9, 11])
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("case", CASES)
def test_perturbations_that_keep_the_constraints_cost_more(case, seed, degree):
    """x* +- eps Z y (Z: null space of the constraints) is feasible and costs more for both
    signs, and the cost change is quadratic (the first-order term, i.e. the gradient on the
    feasible set, is < 5 % of the second-order one): x* is the constrained minimum."""
    rng = np.random.default_rng(seed)
    dur, vals, vel = _stack(CASES[case])
    a, b = min_snap_constraints(dur, vals, vel, degree)
    a = a.toarray()
    x = solve_min_snap(dur, vals, vel, degree).transpose(0, 2, 1).reshape(-1, 3)
    z = scipy.linalg.null_space(a)
    assert z.shape[1] > 0
    best = snap_cost(dur, x, degree)
    y = z @ rng.normal(size=(z.shape[1], 3))
    y *= np.abs(x).max() / np.abs(y).max()
    for eps in (1e-2, 1e-1):
        plus, minus = x + eps * y, x - eps * y
        assert_allclose(a @ plus, b, atol=1e-8)
        c_p, c_m = snap_cost(dur, plus, degree), snap_cost(dur, minus, degree)
        assert c_p > best and c_m > best
        assert abs(c_p - c_m) < 0.05 * (c_p + c_m - 2 * best)


@pytest.mark.parametrize("case", CASES)
def test_min_snap_beats_stop_and_go_and_higher_degree_never_costs_more(case):
    """Stopping at every waypoint (v = 0 fixed) is feasible for the same problem: it costs more.
    Degree 11 contains every degree-9 candidate: its optimum costs no more than degree 9's."""
    wps = CASES[case]
    free = _quadrature_cost(min_snap_trajectory(wps, 9))
    stop = [w._replace(v_ned_m_s=(0.0, 0.0, 0.0)) if 0 < i < len(wps) - 1 else w
            for i, w in enumerate(wps)]
    assert _quadrature_cost(min_snap_trajectory(stop, 9)) > free
    assert _quadrature_cost(min_snap_trajectory(wps, 11)) <= free * (1 + 1e-9)


@pytest.mark.parametrize("psi_a,psi_b", [(3.0, -3.0), (-3.0, 3.0), (0.1, -0.1), (2.0, -1.5)])
def test_yaw_takes_the_short_way(psi_a, psi_b):
    tr = min_snap_trajectory([Waypoint(0.0, (0, 0, 0), psi_a), Waypoint(4.0, (0, 0, 0), psi_b)])
    short = wrap_pi(psi_b - psi_a)
    ts = np.linspace(0.0, 4.0, 81)
    travelled = sum(wrap_pi(tr.sample(b).psi[0] - tr.sample(a).psi[0])
                    for a, b in zip(ts[:-1], ts[1:], strict=True))
    assert_allclose(travelled, short, atol=1e-9)
    assert all(np.sign(tr.sample(t).psi[1]) in (0.0, np.sign(short)) for t in ts)


@pytest.mark.parametrize("bad,msg", [
    ([Waypoint(0, (0, 0, 0), 0)], "two waypoints"),
    ([Waypoint(0, (0, 0, 0), 0), Waypoint(0, (1, 0, 0), 0)], "increasing"),
    ([Waypoint(0, (0, 0, 0), 0, (1, 0, 0)), Waypoint(1, (1, 0, 0), 0)], "rest"),
])
def test_min_snap_input_errors(bad, msg):
    with pytest.raises(ValueError, match=msg):
        min_snap_trajectory(bad)
    with pytest.raises(ValueError, match="degree"):
        min_snap_trajectory(CASES["three"], degree=5)


# --- the mission helper ---------------------------------------------------------------------

MISSION = [((10.0, 0.0, -20.0), 0.0), ((10.0, 10.0, -25.0), math.pi / 2),
           ((0.0, 10.0, -20.0), None), ((0.5, 0.0, -20.0), -math.pi / 2)]


def _peaks(tr, dt=0.005):
    ts = np.arange(tr.start_s, tr.start_s + tr.duration_s, dt)
    refs = [tr.sample(t) for t in ts]
    return (max(np.linalg.norm(r.p[1]) for r in refs), max(np.linalg.norm(r.p[2]) for r in refs),
            max(abs(r.psi[1]) for r in refs))


@pytest.mark.parametrize("speed,accel,hold", [(2.0, 1.0, 0.0), (5.0, 1.0, 0.0), (1.0, 2.0, 3.0),
                                              (4.0, 0.5, 1.0)])
def test_waypoint_trajectory_respects_and_meets_its_limits(speed, accel, hold):
    yaw_rate = 0.5
    tr = waypoint_trajectory(2.0, (0.0, 0.0, -20.0), 0.0, MISSION, speed, hold,
                             max_accel_m_s2=accel, max_yaw_rate_rad_s=yaw_rate)
    v, a, r = _peaks(tr)
    assert v <= speed * (1 + 1e-4) and a <= accel * (1 + 1e-4) and r <= yaw_rate * (1 + 1e-4)
    # the binding limit is met (each leg is rescaled onto it)
    assert max(v / speed, a / accel, r / yaw_rate) > 0.999
    assert tr.start_s == 2.0
    assert_allclose(tr.sample(2.0).p[0], (0.0, 0.0, -20.0), atol=1e-12)


@pytest.mark.parametrize("hold", [0.0, 2.5])
def test_waypoint_trajectory_passes_through_or_holds_at_waypoints(hold):
    tr = waypoint_trajectory(0.0, (0.0, 0.0, -20.0), 0.3, MISSION, 3.0, hold)
    hit = []
    for p, _ in MISSION:
        d = [np.linalg.norm(np.subtract(tr.sample(t).p[0], p)) for t in tr.knots_s]
        hit.append(min(d))
    assert_allclose(hit, 0.0, atol=1e-9)
    if hold > 0.0:  # a hold segment after every waypoint: constant, at rest
        for i in range(1, tr.segment_count, 2):
            a, b = tr.knots_s[i], tr.knots_s[i + 1]
            assert_allclose(b - a, hold)
            mid = tr.sample(0.5 * (a + b))
            assert_allclose(mid.p[0], tr.sample(a).p[0], atol=1e-12)
            assert_allclose(np.array(mid.p[1:]), 0.0, atol=0)
    # None keeps the previous yaw: third waypoint has the second's yaw
    t3 = [t for t in tr.knots_s if np.allclose(tr.sample(t).p[0], MISSION[2][0])][0]
    assert_allclose(tr.sample(t3).psi[0], math.pi / 2, atol=1e-9)


@pytest.mark.parametrize("kwargs,msg", [({"cruise_speed_m_s": 0.0}, "cruise_speed_m_s"),
                                        ({"hold_s": -1.0}, "hold_s"),
                                        ({"max_accel_m_s2": -1.0}, "max_accel_m_s2")])
def test_waypoint_trajectory_errors(kwargs, msg):
    args = {"cruise_speed_m_s": 1.0, "hold_s": 0.0, **kwargs}
    with pytest.raises(ValueError, match=msg):
        waypoint_trajectory(0.0, (0, 0, 0), 0.0, MISSION, **args)


@pytest.mark.parametrize("dpsi", [1.0, -2.5, 3.0])
def test_waypoint_trajectory_turn_on_the_spot_is_yaw_rate_limited(dpsi):
    """No distance, only a turn: the yaw rate is the binding limit and is met exactly."""
    rate = 0.4
    tr = waypoint_trajectory(0.0, (1.0, 1.0, -5.0), 0.0, [((1.0, 1.0, -5.0), dpsi)], 1.0, 0.0,
                             max_yaw_rate_rad_s=rate)
    v, a, r = _peaks(tr, dt=0.002)
    assert v == 0.0 and a == 0.0
    assert_allclose(r, rate, rtol=1e-4)
    assert_allclose(tr.sample(tr.start_s + tr.duration_s).psi[0], wrap_pi(dpsi), atol=1e-12)
