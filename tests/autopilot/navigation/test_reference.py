"""Trajectories: protocol, derivative chains, analytic shapes, paper stand-in, registry."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.navigation.reference import (
    PAPER_PLAN,
    Circle,
    FigureEight,
    Hover,
    Trajectory,
    Waypoint,
    build_trajectory,
    helix,
    min_snap_trajectory,
    paper_trajectory,
    trajectory_fields,
    waypoint_trajectory,
)
from glmav.frames import wrap_pi
from glmav.signals import Reference

P0 = (0.0, 0.0, -100.0)
WPS = [
    Waypoint(0.0, (0.0, 0.0, -100.0), 0.0),
    Waypoint(3.0, (2.0, 1.0, -101.0), 1.0),
    Waypoint(5.0, (3.0, -1.0, -100.5), 2.8, (0.5, -0.5, 0.0)),
    Waypoint(9.0, (0.0, 0.0, -100.0), -2.9),
]

FACTORIES = {
    "paper": lambda: paper_trajectory(),
    "hover": lambda: build_trajectory("hover", P0, 0.4, offset_ned_m=(1.0, 2.0, -3.0)),
    "circle_tangent": lambda: build_trajectory("circle", P0, 0.3, ramp_s=4.0, period_s=12.0),
    "circle_ccw_fixed": lambda: build_trajectory("circle", P0, -2.0, clockwise=False,
                                                 yaw="fixed", ramp_s=3.0),
    "helix": lambda: build_trajectory("helix", P0, 1.0, climb_rate_m_s=0.7, ramp_s=3.0),
    "gerono": lambda: build_trajectory("figure8", P0, 0.5, yaw="tangent", ramp_s=4.0),
    "bernoulli": lambda: build_trajectory("figure8", P0, -1.0, lemniscate="bernoulli",
                                          yaw="tangent", ramp_s=4.0, period_s=20.0),
    "minsnap7": lambda: min_snap_trajectory(WPS, degree=7),
    "minsnap9": lambda: min_snap_trajectory(WPS, degree=9),
    "waypoints": lambda: waypoint_trajectory(1.0, P0, 0.0, [((4.0, 0.0, -101.0), 1.5),
                                                            ((4.0, 4.0, -101.0), None)],
                                             2.0, 0.0),
    "waypoints_hold": lambda: waypoint_trajectory(1.0, P0, 3.0, [((4.0, 0.0, -101.0), -3.0),
                                                                 ((4.0, 4.0, -101.0), None)],
                                                  2.0, 2.0),
}


def ref_array(r: Reference) -> tuple[np.ndarray, np.ndarray]:
    return np.array(r.p), np.array(r.psi)


@pytest.mark.parametrize("name", FACTORIES)
def test_every_trajectory_meets_the_protocol(name):
    traj = FACTORIES[name]()
    assert isinstance(traj, Trajectory)
    assert traj.duration_s >= 0.0
    for t in (traj.start_s - 1.0, traj.start_s + 0.37, traj.start_s + 7.3, 1e3):
        r = traj.sample(t)
        assert isinstance(r, Reference)
        assert len(r.p) == 5 and all(len(v) == 3 for v in r.p) and len(r.psi) == 3
        assert all(type(c) is float for v in r.p for c in v)
        assert all(type(c) is float for c in r.psi)
        assert -math.pi < r.psi[0] <= math.pi


def _breaks(traj):
    """Where a trajectory is only C4: its knots and the ends of its ramp."""
    out = list(getattr(traj, "knots_s", ()))
    ramp = getattr(traj, "ramp_s", None)
    if ramp:
        out += [traj.start_s, traj.start_s + ramp]
    return out


H_FD = 1e-5


def _fd_times(traj):
    """A grid (minus points whose stencil would straddle a break) plus t = break +- 2h."""
    t0 = traj.start_s
    span = min(traj.duration_s, 30.0) if traj.duration_s > 0 else 5.0
    breaks = _breaks(traj)
    grid = [t for t in np.linspace(t0 - 0.5, t0 + span + 0.5, 60)
            if all(abs(t - b) > 3 * H_FD for b in breaks)]
    return grid + [b + s * 2 * H_FD for b in breaks for s in (-1, 1)]


@pytest.mark.parametrize("name", FACTORIES)
def test_derivatives_match_central_differences(name):
    """p^(k+1)(t) == (p^(k)(t+h) - p^(k)(t-h)) / 2h, k = 0..3 (psi: k = 0..1), on a grid and
    on both sides of every knot, hold and ramp end (stencils do not straddle them; continuity
    there is the next test). h = 1e-5 s: truncation h^2/6 |p^(k+3)| < 1e-7 and rounding
    1e-12 / h < 1e-7, far below the tolerance of 1e-6 (relative to the largest derivative)."""
    traj = FACTORIES[name]()
    h = H_FD
    for t in _fd_times(traj):
        p_m, psi_m = ref_array(traj.sample(t - h))
        p_p, psi_p = ref_array(traj.sample(t + h))
        p_c, psi_c = ref_array(traj.sample(t))
        scale = 1.0 + np.abs(p_c[1:]).max()
        assert_allclose((p_p[:4] - p_m[:4]) / (2 * h), p_c[1:], rtol=0, atol=1e-6 * scale,
                        err_msg=f"{name} t={t}")
        dpsi = np.array([wrap_pi(psi_p[0] - psi_m[0]), psi_p[1] - psi_m[1]]) / (2 * h)
        assert_allclose(dpsi, psi_c[1:], rtol=0, atol=1e-6 * (1.0 + np.abs(psi_c).max()),
                        err_msg=f"{name} t={t}")


@pytest.mark.parametrize("name", ["circle_tangent", "helix", "gerono", "bernoulli", "paper",
                                  "minsnap9", "waypoints_hold"])
def test_derivatives_up_to_snap_are_continuous_everywhere(name):
    """Left and right limits agree at every knot and at the ramp's ends (C4)."""
    traj = FACTORIES[name]()
    eps = 1e-9
    for t in _breaks(traj) + [traj.start_s]:
        p_l, psi_l = ref_array(traj.sample(t - eps))
        p_r, psi_r = ref_array(traj.sample(t + eps))
        assert_allclose(p_l, p_r, rtol=0, atol=1e-6, err_msg=f"{name} t={t}")
        assert_allclose([wrap_pi(psi_r[0] - psi_l[0]), *(psi_r[1:] - psi_l[1:])], 0.0,
                        atol=1e-6)


# --- analytic shapes against closed forms ---------------------------------------------------


@pytest.mark.parametrize("radius,period,clockwise", [(5.0, 20.0, True), (2.0, 7.0, False),
                                                     (10.0, 31.0, True)])
def test_circle_closed_forms_after_the_ramp(radius, period, clockwise):
    c = Circle((3.0, -4.0, -50.0), radius, period, phase0_rad=0.7, clockwise=clockwise,
               ramp_s=2.0, start_s=1.0)
    w = 2.0 * math.pi / period
    for t in np.linspace(3.0, 3.0 + 2 * period, 37):
        p, psi = ref_array(c.sample(t))
        assert_allclose(np.hypot(*(p[0, :2] - c.centre_ned[:2])), radius, rtol=1e-12)
        assert p[0, 2] == -50.0
        # |p^(k)| = r w^k on a uniform circle
        for k in range(1, 5):
            assert_allclose(np.linalg.norm(p[k]), radius * w**k, rtol=1e-10)
        assert_allclose(p[2], -w**2 * np.append(p[0, :2] - c.centre_ned[:2], 0.0), atol=1e-10)
        assert_allclose(ref_array(c.sample(t + period))[0], p, atol=1e-9)  # period
        # tangent yaw: heading of the velocity, rate +-w
        assert_allclose(wrap_pi(psi[0] - math.atan2(p[1, 1], p[1, 0])), 0.0, atol=1e-12)
        assert_allclose(psi[1:], [w if clockwise else -w, 0.0], atol=1e-12)


def test_circle_phase_follows_the_ramped_clock():
    """Phase advanced by w (t - start - ramp/2) after the ramp (the smoothstep's mean is 1/2)."""
    r, period, ramp, start = 4.0, 10.0, 3.0, 2.0
    c = Circle((0.0, 0.0, -10.0), r, period, phase0_rad=0.0, ramp_s=ramp, start_s=start)
    for t in (6.0, 9.5, 20.0):
        ang = 2 * math.pi / period * (t - start - ramp / 2)
        assert_allclose(c.sample(t).p[0][:2], (r * math.cos(ang), r * math.sin(ang)), atol=1e-12)


@pytest.mark.parametrize("psi0,clockwise", [(0.0, True), (1.2, False), (-2.5, True)])
def test_registry_circle_starts_at_rest_at_p0_heading_psi0(psi0, clockwise):
    traj = build_trajectory("circle", (1.0, 2.0, -30.0), psi0, clockwise=clockwise)
    p, psi = ref_array(traj.sample(0.0))
    assert_allclose(p[0], (1.0, 2.0, -30.0), atol=1e-12)
    assert_allclose(p[1:], 0.0, atol=1e-12)
    assert_allclose(psi, (wrap_pi(psi0), 0.0, 0.0), atol=1e-12)
    v = np.array(traj.sample(0.05).p[1])  # still on the start tangent
    assert_allclose(wrap_pi(math.atan2(v[1], v[0]) - psi0), 0.0, atol=1e-9)
    assert_allclose(np.linalg.norm(traj.centre_ned[:2] - p[0, :2]), 5.0, rtol=1e-12)


def test_helix_climbs_at_its_rate_and_keeps_the_circle():
    climb = 0.8
    tr = helix((0.0, 0.0, -20.0), 3.0, 12.0, climb, ramp_s=2.0)
    for t in (2.0, 5.0, 17.0):
        p = np.array(tr.sample(t).p)
        assert_allclose(p[1, 2], -climb, rtol=1e-12)
        assert_allclose(p[0, 2], -20.0 - climb * (t - 1.0), rtol=1e-12)  # ramp/2 = 1 s late
        assert_allclose(np.linalg.norm(p[0, :2]), 3.0, rtol=1e-12)


@pytest.mark.parametrize("lemniscate", ["gerono", "bernoulli"])
@pytest.mark.parametrize("rotation", [0.0, 0.9])
def test_figure_eight_lies_on_its_lemniscate(lemniscate, rotation):
    a = 4.0
    tr = FigureEight((1.0, -1.0, -15.0), a, 16.0, lemniscate=lemniscate, rotation_rad=rotation,
                     ramp_s=3.0, start_s=0.5)
    cr, sr = math.cos(rotation), math.sin(rotation)
    for t in np.linspace(0.0, 40.0, 41):
        p = np.array(tr.sample(t).p[0])
        dn, de = p[0] - 1.0, p[1] + 1.0
        x, y = cr * dn + sr * de, -sr * dn + cr * de  # back into the shape's own axes
        if lemniscate == "gerono":
            assert_allclose(x**4, a * a * (x * x - y * y), atol=1e-9)  # x^4 = a^2 (x^2 - y^2)
        else:
            assert_allclose((x * x + y * y) ** 2, a * a * (x * x - y * y), atol=1e-9)
        assert p[2] == -15.0
    assert_allclose(tr.sample(30.0).p, tr.sample(46.0).p, atol=1e-9)  # period 16 s


@pytest.mark.parametrize("lemniscate", ["gerono", "bernoulli"])
def test_registry_figure8_starts_at_p0_towards_psi0(lemniscate):
    tr = build_trajectory("figure8", (5.0, 0.0, -40.0), 2.0, lemniscate=lemniscate,
                          yaw="tangent")
    assert_allclose(tr.sample(-1.0).p[0], (5.0, 0.0, -40.0), atol=1e-12)
    assert_allclose(tr.sample(0.0).psi, (2.0, 0.0, 0.0), atol=1e-12)
    v = np.array(tr.sample(0.05).p[1])
    assert_allclose(wrap_pi(math.atan2(v[1], v[0]) - 2.0), 0.0, atol=1e-9)
    for t in (2.0, 7.0, 13.0):  # tangent yaw is the direction of travel
        r = tr.sample(t)
        assert_allclose(wrap_pi(r.psi[0] - math.atan2(r.p[1][1], r.p[1][0])), 0.0, atol=1e-9)


def test_hover_holds():
    h = Hover((1.0, 2.0, -3.0), 4.0)
    for t in (-5.0, 0.0, 1e4):
        assert h.sample(t) == Reference.hold((1.0, 2.0, -3.0), wrap_pi(4.0))


# --- the paper stand-in ---------------------------------------------------------------------


@pytest.mark.parametrize("p0,psi0", [((0.0, 0.0, -100.0), 0.0), ((3.0, -2.0, -60.0), 2.9)])
def test_paper_trajectory_holds_then_visits_its_hover_points(p0, psi0):
    tr = paper_trajectory(p0, psi0)
    first = PAPER_PLAN[0]
    for t in (-1.0, 0.0, 5.0, 10.0):
        assert_allclose(tr.sample(t).p[0], np.add(p0, first[2]), atol=1e-12)
        assert_allclose(tr.sample(t).psi[0], wrap_pi(psi0 + first[3]), atol=1e-12)
    for t_move, dur, off, dpsi in PAPER_PLAN[1:]:
        for t in (t_move + dur, t_move + dur + 1.0):
            r = tr.sample(t)
            assert_allclose(r.p[0], np.add(p0, off), atol=1e-9)
            assert_allclose(np.array(r.p[1:]), 0.0, atol=1e-9)  # at rest between moves
            assert_allclose(wrap_pi(r.psi[0] - psi0 - dpsi), 0.0, atol=1e-9)
    assert tr.duration_s == pytest.approx(50.0)


def test_paper_trajectory_keeps_the_tilt_small():
    """Peak acceleration 0.65 m/s^2 (< 2 m/s^2: tilt atan(a/g) < 4 deg), as documented."""
    tr = paper_trajectory()
    ts = np.arange(0.0, 50.0, 0.01)
    acc = np.array([np.linalg.norm(tr.sample(t).p[2]) for t in ts])
    spd = np.array([np.linalg.norm(tr.sample(t).p[1]) for t in ts])
    rate = np.array([abs(tr.sample(t).psi[1]) for t in ts])
    assert acc.max() < 2.0
    assert_allclose([acc.max(), spd.max(), rate.max()], [0.65, 1.38, 0.32], rtol=0.02)
    assert math.degrees(math.atan(acc.max() / 9.81)) < 4.0


# --- registry -------------------------------------------------------------------------------


@pytest.mark.parametrize("kind,fields,needle", [
    ("spiral", {}, "spiral"),
    ("circle", {"radius": 3.0}, "radius"),
    ("hover", {"offset_m": (1, 2, 3)}, "offset_m"),
    ("paper", {"speed": 1.0}, "speed"),
    ("circle", {"radius_m": -1.0}, "radius_m"),
    ("figure8", {"lemniscate": "rose"}, "lemniscate"),
    ("helix", {"climb_rate_m_s": "fast"}, "climb_rate_m_s"),
    ("circle", {"yaw": "spin"}, "yaw"),
])
def test_registry_errors_name_the_culprit(kind, fields, needle):
    with pytest.raises(ValueError, match=needle):
        build_trajectory(kind, P0, 0.0, **fields)


@pytest.mark.parametrize("kind", ["paper", "hover", "circle", "helix", "figure8"])
def test_registry_kinds_start_where_documented(kind):
    tr = build_trajectory(kind, P0, 0.2)
    start = tr.sample(0.0)
    expected = np.add(P0, PAPER_PLAN[0][2]) if kind == "paper" else P0
    assert_allclose(start.p[0], expected, atol=1e-12)
    assert_allclose(np.array(start.p[1:]), 0.0, atol=1e-12)
    assert isinstance(trajectory_fields(kind), dict)


def test_registry_altitude_field_sets_the_height():
    tr = build_trajectory("circle", P0, 0.0, altitude_m=30.0)
    assert tr.sample(7.0).p[0][2] == -30.0
    assert trajectory_fields("helix")["climb_rate_m_s"] == 0.5


def test_zero_ramp_starts_at_full_speed_as_documented():
    c = Circle((0.0, 0.0, -10.0), 2.0, 8.0, ramp_s=0.0, start_s=1.0)
    assert_allclose(np.array(c.sample(1.0).p[1:]), 0.0, atol=0)  # at rest up to the start
    assert_allclose(np.linalg.norm(c.sample(1.0 + 1e-9).p[1]), 2.0 * 2 * math.pi / 8.0,
                    rtol=1e-9)  # then the velocity steps to r w
