"""Desired trajectories for the controller: p_d .. p_d^(4) (NED, m) and psi_d, psi_d', psi_d''.

Every trajectory meets the :class:`Trajectory` protocol: ``sample(t) -> glmav.signals.Reference``
plus ``start_s`` and ``duration_s`` (after ``start_s + duration_s`` it holds; ``math.inf`` for the
periodic shapes). ``Reference.psi[0]`` is always wrapped to (-pi, pi]; its rates are continuous.

- :class:`autopilot.navigation.minsnap.PiecewisePolynomial`: minimum-snap polynomials through timed
  waypoints (:func:`min_snap_trajectory`), missions (:func:`waypoint_trajectory`) and the paper
stand-in.
- Analytic shapes with exact derivatives: :class:`Hover`, :class:`Circle` (and helix),
  :class:`FigureEight` (lemniscate of Gerono or Bernoulli). Their phase clock starts from rest with
  a C4 ramp: tau' = s9((t - start) / ramp) with s9 the 9th-degree smoothstep, so tau .. tau^(5)
  and hence p_d .. p_d^(4) are continuous. With ramp_s = 0 the velocity steps at the start.
- :func:`paper_trajectory`: the documented stand-in for the paper's piecewise hover trajectory.
- :func:`build_trajectory`: the registry scenario files use.
- The prefilter for step / streamed setpoints lives in :mod:`autopilot.navigation.prefilter`.

The shapes compute derivatives exactly by truncated Taylor arithmetic ("jets"): the curve's
Taylor coefficients in its parameter theta are composed with those of theta(t) (Faa di Bruno).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from autopilot.navigation.minsnap import (
    SMOOTHSTEP9_COEFFS,
    PiecewisePolynomial,
    SampleTables,
    Waypoint,
    min_snap_trajectory,
    reference_row,
    waypoint_trajectory,
)
from glmav.config import from_table
from glmav.frames import wrap_pi
from glmav.signals import Reference, Vec3

__all__ = [
    "Circle", "FigureEight", "Hover", "PiecewisePolynomial", "Trajectory", "Waypoint",
    "build_trajectory", "helix", "min_snap_trajectory", "paper_trajectory",
    "waypoint_trajectory", "TRAJECTORY_KINDS",
]


@runtime_checkable
class Trajectory(Protocol):
    """What the controller consumes: a reference at any time t (s)."""

    @property
    def start_s(self) -> float: ...

    @property
    def duration_s(self) -> float: ...

    def sample(self, t: float) -> Reference: ...


# --- truncated Taylor series ("jets"), order 4: a[k] = f^(k) / k! ---------------------------

ORDER = 4
_FACT = tuple(float(math.factorial(k)) for k in range(ORDER + 1))
Jet = list[float]


def _jconst(c: float) -> Jet:
    return [c] + [0.0] * ORDER


def _jmul(a: Jet, b: Jet) -> Jet:
    return [sum(a[j] * b[k - j] for j in range(k + 1)) for k in range(ORDER + 1)]


def _jdiv(a: Jet, b: Jet) -> Jet:
    w: Jet = []
    for k in range(ORDER + 1):
        w.append((a[k] - sum(b[j] * w[k - j] for j in range(1, k + 1))) / b[0])
    return w


def _jsincos(u: Jet) -> tuple[Jet, Jet]:
    s, c = [math.sin(u[0])], [math.cos(u[0])]
    for k in range(1, ORDER + 1):
        s.append(sum(j * u[j] * c[k - j] for j in range(1, k + 1)) / k)
        c.append(-sum(j * u[j] * s[k - j] for j in range(1, k + 1)) / k)
    return s, c


def _compose(p: Jet, d: Sequence[float]) -> Jet:
    """Taylor coefficients in h of sum_k p_k delta(h)^k, delta = d1 h + d2 h^2 + ... (d[0]=0)."""
    d1, d2, d3, d4 = d[1], d[2], d[3], d[4]
    return [
        p[0],
        p[1] * d1,
        p[1] * d2 + p[2] * d1 * d1,
        p[1] * d3 + 2.0 * p[2] * d1 * d2 + p[3] * d1**3,
        p[1] * d4 + p[2] * (d2 * d2 + 2.0 * d1 * d3) + 3.0 * p[3] * d1 * d1 * d2
        + p[4] * d1**4,
    ]


def _atan2_rates(x: Jet, y: Jet) -> tuple[float, float, float]:
    """angle, rate and acceleration of atan2(y, x) from the jets of x(t) and y(t)."""
    d = x[0] * x[0] + y[0] * y[0]
    n0 = x[0] * y[1] - y[0] * x[1]
    n1 = 2.0 * (x[0] * y[2] - y[0] * x[2])
    d1 = 2.0 * (x[0] * x[1] + y[0] * y[1])
    return math.atan2(y[0], x[0]), n0 / d, (n1 * d - n0 * d1) / (d * d)


# --- the C4 ramped phase clock ---------------------------------------------------------------

_S9 = np.polynomial.Polynomial(SMOOTHSTEP9_COEFFS)
_RAMP_POLYS = tuple(
    tuple(float(c) for c in reversed(p.coef))
    for p in (_S9.integ(), _S9, _S9.deriv(1), _S9.deriv(2), _S9.deriv(3))
)


def _horner(c: tuple[float, ...], x: float) -> float:
    acc = 0.0
    for a in c:
        acc = acc * x + a
    return acc


def ramp_clock(t: float, start_s: float, ramp_s: float) -> Jet:
    """Taylor jet of tau(t): 0 before start, tau' = s9((t - start)/ramp) ramps 0 -> 1."""
    dt = t - start_s
    if dt <= 0.0:
        return _jconst(0.0)
    if dt >= ramp_s:
        return [dt - 0.5 * ramp_s, 1.0, 0.0, 0.0, 0.0]
    x = dt / ramp_s
    vals = [_horner(c, x) for c in _RAMP_POLYS]
    return [ramp_s * vals[0]] + [vals[k] / ramp_s ** (k - 1) / _FACT[k] for k in range(1, 5)]


# --- analytic shapes -------------------------------------------------------------------------


class Hover:
    """Hold a point (NED, m) and a yaw (rad)."""

    def __init__(self, p_ned_m: Vec3, psi_rad: float = 0.0, start_s: float = 0.0) -> None:
        self._ref = Reference.hold(p_ned_m, wrap_pi(float(psi_rad)))
        self.start_s = float(start_s)
        self.duration_s = 0.0

    def sample(self, t: float) -> Reference:
        return self._ref

    def sample_tables(self) -> SampleTables:
        """:meth:`sample` as ``PiecewisePolynomial.sample_tables`` gives it: no segment, the
        held reference as the end's hold from minus infinity on (every time samples the same
        row, as :meth:`sample` returns the same object)."""
        row = reference_row(self._ref)
        return SampleTables(np.array([-math.inf]), np.zeros(0), np.zeros(0, np.int64),
                            np.array([row, row]), np.zeros((0, 5, 1, 3)), np.zeros((0, 3, 1)),
                            (self._ref, self._ref))


Curve = Callable[[Jet], tuple[Jet, Jet]]


class _PlanarShape:
    """centre + R(rotation) curve(theta), theta = theta0 + dir omega tau(t); D = d0 - climb tau."""

    def __init__(self, curve: Curve, centre_ned: Vec3, theta0: float, period_s: float,
                 clockwise: bool, rotation_rad: float, climb_rate_m_s: float,
                 yaw_mode: Literal["fixed", "tangent"], psi_rad: float, ramp_s: float,
                 start_s: float) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        if ramp_s < 0.0:
            raise ValueError(f"ramp_s must be >= 0, got {ramp_s!r}")
        if yaw_mode not in ("fixed", "tangent"):
            raise ValueError(f"yaw mode must be 'fixed' or 'tangent', got {yaw_mode!r}")
        self._curve = curve
        self.centre_ned = tuple(float(c) for c in centre_ned)
        self.theta0 = float(theta0)
        self.period_s = float(period_s)
        self._rate = (1.0 if clockwise else -1.0) * 2.0 * math.pi / period_s
        self._cr, self._sr = math.cos(rotation_rad), math.sin(rotation_rad)
        self.rotation_rad = float(rotation_rad)
        self.climb_rate_m_s = float(climb_rate_m_s)
        self.yaw_mode = yaw_mode
        self.psi_rad = float(psi_rad)
        self.ramp_s = float(ramp_s)
        self.start_s = float(start_s)
        self.duration_s = math.inf

    def tangent_heading(self, theta: float) -> float:
        """Heading (rad) of the direction of travel at parameter theta."""
        n, e = self._curve([theta, 1.0, 0.0, 0.0, 0.0])
        sgn = 1.0 if self._rate > 0.0 else -1.0
        return wrap_pi(self.rotation_rad + math.atan2(sgn * e[1], sgn * n[1]))

    def sample(self, t: float) -> Reference:
        tau = ramp_clock(t, self.start_s, self.ramp_s)
        theta = self.theta0 + self._rate * tau[0]
        delta = [0.0] + [self._rate * c for c in tau[1:]]
        n_th, e_th = self._curve([theta, 1.0, 0.0, 0.0, 0.0])  # Taylor in theta
        n, e = _compose(n_th, delta), _compose(e_th, delta)
        cr, sr = self._cr, self._sr
        d0 = self.centre_ned[2]
        p = []
        for k in range(ORDER + 1):
            f = _FACT[k]
            dn = cr * n[k] - sr * e[k]
            de = sr * n[k] + cr * e[k]
            dd = -self.climb_rate_m_s * tau[k]
            if k == 0:
                p.append((self.centre_ned[0] + dn, self.centre_ned[1] + de, d0 + dd))
            else:
                p.append((f * dn, f * de, f * dd))
        if self.yaw_mode == "fixed":
            psi = (wrap_pi(self.psi_rad), 0.0, 0.0)
        else:
            sgn = 1.0 if self._rate > 0.0 else -1.0
            # tangent d/dtheta of the curve, as a jet in t (to order 2)
            tn = _compose([sgn * (k + 1) * n_th[k + 1] for k in range(ORDER)] + [0.0], delta)
            te = _compose([sgn * (k + 1) * e_th[k + 1] for k in range(ORDER)] + [0.0], delta)
            ang, rate, acc = _atan2_rates(tn, te)
            psi = (wrap_pi(ang + self.rotation_rad), rate, acc)
        return Reference(tuple(p), psi)


def _circle_curve(radius: float) -> Curve:
    def curve(th: Jet) -> tuple[Jet, Jet]:
        s, c = _jsincos(th)
        return [radius * v for v in c], [radius * v for v in s]
    return curve


def _gerono_curve(a: float) -> Curve:
    def curve(th: Jet) -> tuple[Jet, Jet]:
        s, c = _jsincos(th)
        return [a * v for v in s], [a * v for v in _jmul(s, c)]
    return curve


def _bernoulli_curve(a: float) -> Curve:
    def curve(th: Jet) -> tuple[Jet, Jet]:
        s, c = _jsincos(th)
        den = _jmul(s, s)
        den[0] += 1.0
        return [a * v for v in _jdiv(c, den)], [a * v for v in _jdiv(_jmul(s, c), den)]
    return curve


class Circle(_PlanarShape):
    """Circle of radius_m about centre_ned (its D is the altitude, -D = height), one lap per
    period_s after the ramp. phase0_rad is the start point's bearing from the centre (from N
    toward E); clockwise seen from above (N -> E). yaw 'tangent' faces the direction of travel,
    'fixed' holds psi_rad. climb_rate_m_s > 0 climbs (a helix), through the same ramp."""

    def __init__(self, centre_ned: Vec3, radius_m: float, period_s: float, *,
                 phase0_rad: float = 0.0, clockwise: bool = True,
                 yaw_mode: Literal["fixed", "tangent"] = "tangent", psi_rad: float = 0.0,
                 climb_rate_m_s: float = 0.0, ramp_s: float = 5.0,
                 start_s: float = 0.0) -> None:
        if not radius_m > 0.0:
            raise ValueError(f"radius_m must be > 0, got {radius_m!r}")
        self.radius_m = float(radius_m)
        super().__init__(_circle_curve(radius_m), centre_ned, phase0_rad, period_s, clockwise,
                         0.0, climb_rate_m_s, yaw_mode, psi_rad, ramp_s, start_s)


class FigureEight(_PlanarShape):
    """Figure eight of half-length size_m centred (crossing point) at centre_ned.

    Gerono: (N, E) = a (sin th, sin th cos th); Bernoulli: a (cos th, sin th cos th) /
    (1 + sin^2 th); both rotated by rotation_rad and starting at the crossing point (th0 = 0 or
    pi/2), one loop per period_s after the ramp."""

    def __init__(self, centre_ned: Vec3, size_m: float, period_s: float, *,
                 lemniscate: Literal["gerono", "bernoulli"] = "gerono",
                 rotation_rad: float = 0.0, yaw_mode: Literal["fixed", "tangent"] = "fixed",
                 psi_rad: float = 0.0, ramp_s: float = 5.0, start_s: float = 0.0) -> None:
        if not size_m > 0.0:
            raise ValueError(f"size_m must be > 0, got {size_m!r}")
        if lemniscate == "gerono":
            curve, th0 = _gerono_curve(size_m), 0.0
        elif lemniscate == "bernoulli":
            curve, th0 = _bernoulli_curve(size_m), 0.5 * math.pi
        else:
            raise ValueError(f"lemniscate must be 'gerono' or 'bernoulli', got {lemniscate!r}")
        self.size_m = float(size_m)
        self.lemniscate = lemniscate
        super().__init__(curve, centre_ned, th0, period_s, True, rotation_rad, 0.0,
                         yaw_mode, psi_rad, ramp_s, start_s)


def helix(centre_ned: Vec3, radius_m: float, period_s: float, climb_rate_m_s: float,
          **circle_kwargs: Any) -> Circle:
    """A circle that climbs at climb_rate_m_s (m/s, > 0 up) once the ramp is over."""
    return Circle(centre_ned, radius_m, period_s, climb_rate_m_s=climb_rate_m_s,
                  **circle_kwargs)


# --- the paper's piecewise hover trajectory (stand-in) ---------------------------------------

# (move start s, move duration s, hover point offset from p0 NED m, yaw offset from psi0 rad).
# The first entry is held from t = 0 (the vehicle starts at p0, so the controller first has to
# converge onto it); each later move is a 9th-degree smoothstep (C4 at both ends).
PAPER_PLAN = (
    (0.0, 0.0, (1.0, 1.0, -1.0), math.pi / 6.0),
    (10.0, 8.0, (5.0, 1.0, -1.0), math.pi / 6.0),
    (20.0, 8.0, (5.0, 5.0, -3.0), math.pi / 2.0),
    (30.0, 8.0, (1.0, 5.0, -3.0), math.pi / 2.0),
    (40.0, 8.0, (1.0, 1.0, -1.0), math.pi / 6.0),
)
PAPER_END_S = 50.0


def paper_trajectory(p0_ned: Vec3 = (0.0, 0.0, -100.0), psi0: float = 0.0) -> PiecewisePolynomial:
    """Stand-in for the paper's "piecewise continuous desired trajectory" in hover (§4, [2]).

    The paper gives only p0 = [0 0 100] (NED z0 = -100). Design (PAPER_PLAN): from t = 0 hold
    p0 + (1, 1, -1) m at psi0 + 30 deg for 10 s, so the initial convergence and settling are
    visible; then four 8 s smoothstep moves, each followed by a 2 s hold, around a 4 m x 4 m
    square with a 2 m climb and descent and yaw changes of 60 deg; last hold until 50 s.
    Peak acceleration 0.65 m/s^2 (tilt < 4 deg), peak speed 1.4 m/s, peak yaw rate 0.32 rad/s.
    """
    p0 = np.asarray(p0_ned, dtype=float)
    ss = np.asarray(SMOOTHSTEP9_COEFFS)
    knots = [0.0]
    coeffs: list[np.ndarray] = []
    prev = np.append(p0 + PAPER_PLAN[0][2], psi0 + PAPER_PLAN[0][3])
    for t_move, dur, off, dpsi in PAPER_PLAN[1:]:
        knots.append(t_move)
        coeffs.append(prev[:, None])
        nxt = np.append(p0 + off, psi0 + dpsi)
        c = np.outer(nxt - prev, ss)
        c[:, 0] += prev
        knots.append(t_move + dur)
        coeffs.append(c)
        prev = nxt
    knots.append(PAPER_END_S)
    coeffs.append(prev[:, None])
    return PiecewisePolynomial(knots, coeffs)


# --- registry ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class PaperFields:
    """kind "paper": no fields (see paper_trajectory)."""


@dataclass(frozen=True)
class HoverFields:
    """kind "hover": hold p0 + offset_ned_m at psi_rad (default psi0)."""

    offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    psi_rad: float | None = None


@dataclass(frozen=True)
class CircleFields:
    """kind "circle": starts at p0 (altitude_m overrides its height) heading psi0 and turns
    clockwise (seen from above) or not; yaw "tangent" or "fixed" (at psi0)."""

    radius_m: float = 5.0
    period_s: float = 20.0
    altitude_m: float | None = None
    yaw: Literal["fixed", "tangent"] = "tangent"
    clockwise: bool = True
    ramp_s: float = 5.0
    start_s: float = 0.0


@dataclass(frozen=True)
class HelixFields(CircleFields):
    """kind "helix": a circle climbing at climb_rate_m_s (m/s, > 0 up)."""

    climb_rate_m_s: float = 0.5


@dataclass(frozen=True)
class Figure8Fields:
    """kind "figure8": centred on p0 (crossing point), initial direction of travel psi0."""

    lemniscate: Literal["gerono", "bernoulli"] = "gerono"
    size_m: float = 5.0
    period_s: float = 30.0
    altitude_m: float | None = None
    yaw: Literal["fixed", "tangent"] = "fixed"
    ramp_s: float = 5.0
    start_s: float = 0.0


def _start_point(p0: Vec3, altitude_m: float | None) -> tuple[float, float, float]:
    d = float(p0[2]) if altitude_m is None else -float(altitude_m)
    return float(p0[0]), float(p0[1]), d


def _build_paper(p0: Vec3, psi0: float, f: PaperFields) -> Trajectory:
    return paper_trajectory(p0, psi0)


def _build_hover(p0: Vec3, psi0: float, f: HoverFields) -> Trajectory:
    p = tuple(float(a) + float(b) for a, b in zip(p0, f.offset_ned_m, strict=True))
    return Hover(p, psi0 if f.psi_rad is None else f.psi_rad)


def _build_circle(p0: Vec3, psi0: float, f: CircleFields) -> Trajectory:
    start = _start_point(p0, f.altitude_m)
    sgn = 1.0 if f.clockwise else -1.0
    phase0 = psi0 - sgn * 0.5 * math.pi  # tangent at the start point along psi0
    centre = (start[0] - f.radius_m * math.cos(phase0),
              start[1] - f.radius_m * math.sin(phase0), start[2])
    climb = f.climb_rate_m_s if isinstance(f, HelixFields) else 0.0
    return Circle(centre, f.radius_m, f.period_s, phase0_rad=phase0, clockwise=f.clockwise,
                  yaw_mode=f.yaw, psi_rad=psi0, climb_rate_m_s=climb, ramp_s=f.ramp_s,
                  start_s=f.start_s)


def _build_figure8(p0: Vec3, psi0: float, f: Figure8Fields) -> Trajectory:
    centre = _start_point(p0, f.altitude_m)
    probe = FigureEight(centre, f.size_m, f.period_s, lemniscate=f.lemniscate)
    rotation = psi0 - probe.tangent_heading(probe.theta0)
    return FigureEight(centre, f.size_m, f.period_s, lemniscate=f.lemniscate,
                       rotation_rad=rotation, yaw_mode=f.yaw, psi_rad=psi0, ramp_s=f.ramp_s,
                       start_s=f.start_s)


TRAJECTORY_KINDS: dict[str, tuple[type, Callable[..., Trajectory]]] = {
    "paper": (PaperFields, _build_paper),
    "hover": (HoverFields, _build_hover),
    "circle": (CircleFields, _build_circle),
    "helix": (HelixFields, _build_circle),
    "figure8": (Figure8Fields, _build_figure8),
}


def _validate_fields(kind: str, f: Any) -> None:
    for name in ("radius_m", "period_s", "size_m"):
        if hasattr(f, name) and not getattr(f, name) > 0.0:
            raise ValueError(f"trajectory {kind!r}: field {name!r} must be > 0")
    if hasattr(f, "ramp_s") and f.ramp_s < 0.0:
        raise ValueError(f"trajectory {kind!r}: field 'ramp_s' must be >= 0")


def build_trajectory(kind: str, p0_ned: Vec3, psi0: float, **shape_fields: Any) -> Trajectory:
    """A trajectory of ``kind`` starting from (p0_ned, psi0); fields as in the *Fields classes.

    Kinds and their fields (defaults): "paper" (none); "hover" (offset_ned_m=(0,0,0),
    psi_rad=psi0); "circle" (radius_m=5, period_s=20, altitude_m=p0's, yaw="tangent",
    clockwise=True, ramp_s=5, start_s=0); "helix" (circle's + climb_rate_m_s=0.5);
    "figure8" (lemniscate="gerono", size_m=5, period_s=30, altitude_m=p0's, yaw="fixed",
    ramp_s=5, start_s=0). An unknown kind or field, or a bad value, is a ValueError naming it.
    """
    if kind not in TRAJECTORY_KINDS:
        raise ValueError(f"unknown trajectory kind {kind!r} (known: {', '.join(TRAJECTORY_KINDS)})")
    cls, builder = TRAJECTORY_KINDS[kind]
    table = {k: list(v) if isinstance(v, tuple) else v for k, v in shape_fields.items()}
    fields = from_table(cls, table, f"trajectory {kind!r}")
    _validate_fields(kind, fields)
    return builder(tuple(float(c) for c in p0_ned), float(psi0), fields)
