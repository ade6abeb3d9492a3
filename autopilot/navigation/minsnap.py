"""Minimum-snap piecewise polynomials through timed waypoints, and their fast evaluation.

Each segment i (knots t_i .. t_{i+1}, duration T_i) is a polynomial in the normalised time
tau = (t - t_i) / T_i in [0, 1], one per channel (N, E, D, psi). The solver minimises the total
snap cost  sum_i int |p^(4)(t)|^2 dt  subject to

- the waypoint positions at their times (both sides of every interior knot);
- rest at both ends: derivatives 1..3 vanish (degree 7) or 1..4 vanish (degree >= 9, so that the
  snap is also continuous into the hold before and after the trajectory);
- continuity of derivatives 1..6 at every interior knot (1..5 with degree 7 at a knot whose
  velocity is fixed, where the optimum has a free 6th derivative), so p^(4) is continuous;
- an optional fixed velocity at interior waypoints.

With degree 7 and no fixed velocity the constraints determine the polynomial (the Euler-Lagrange
optimum of the snap cost is piecewise 7th degree, C6 at the knots); higher degrees leave freedom
that the equality-constrained QP (solved once, by its KKT system) removes. Yaw is solved the same
way, after unwrapping the waypoint yaws so that every turn takes the short way.

Sampling is plain-float Horner evaluation of precomputed derivative coefficients (time scaling
folded in) after a bisect for the segment; before the first and after the last knot it holds.
Two forms of the evaluation: :meth:`PiecewisePolynomial.evaluate_reference` (the Python loop)
and its compiled twin :mod:`autopilot.navigation.horner_kernel` (the same bits), which
``evaluate`` runs; ``PiecewisePolynomial(..., kernel="auto" | "compiled" | "reference")``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from itertools import pairwise
from typing import NamedTuple

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from autopilot.navigation import horner_kernel
from glmav import jit
from glmav.frames import wrap_pi
from glmav.signals import Reference, Vec3

_new = tuple.__new__  # a NamedTuple without its Python-level __new__ (hot path)
N_POS_DERIVS = 5  # p .. p^(4)
N_YAW_DERIVS = 3  # psi .. psi''
CONTINUITY_ORDER = 6


class Waypoint(NamedTuple):
    """A timed waypoint: time (s), NED position (m), yaw (rad) and an optional fixed velocity."""

    t_s: float
    p_ned_m: Vec3
    psi_rad: float
    v_ned_m_s: Vec3 | None = None


def _deriv_row(degree: int, k: int, tau: float) -> np.ndarray:
    """d^k/dtau^k of [1, tau, ..., tau^degree] at tau."""
    row = np.zeros(degree + 1)
    for j in range(k, degree + 1):
        row[j] = math.perm(j, k) * tau ** (j - k)
    return row


def snap_cost_matrix(degree: int) -> np.ndarray:
    """H with c^T H c = int_0^1 (d^4/dtau^4 sum_j c_j tau^j)^2 dtau."""
    h = np.zeros((degree + 1, degree + 1))
    for j in range(4, degree + 1):
        for m in range(4, degree + 1):
            h[j, m] = math.perm(j, 4) * math.perm(m, 4) / (j + m - 7)
    return h


def _end_order(degree: int) -> int:
    return 4 if degree >= 9 else 3


def min_snap_constraints(
    durations_s: Sequence[float],
    values: np.ndarray,
    velocities: Sequence[np.ndarray | None],
    degree: int = 9,
) -> tuple[scipy.sparse.csr_matrix, np.ndarray]:
    """Equality constraints A x = b on the stacked tau-coefficients x (segments * (degree+1),
    channels) of the min-snap problem (see module doc); A is sparse (CSR), rows equilibrated.

    ``values`` is (segments + 1, channels): the waypoint values; ``velocities[m]`` fixes the
    velocity (channels,) at interior waypoint m, or is None. Rest at both ends.
    """
    if degree < 7:
        raise ValueError(f"degree must be >= 7 for a continuous snap, got {degree}")
    dur = np.asarray(durations_s, dtype=float)
    n_seg = len(dur)
    values = np.asarray(values, dtype=float)
    if n_seg < 1 or values.shape[0] != n_seg + 1:
        raise ValueError("need at least two waypoints and one duration per segment")
    if np.any(~np.isfinite(dur)) or np.any(dur <= 0.0):
        raise ValueError("segment durations must be finite and > 0")
    if velocities[0] is not None or velocities[-1] is not None:
        raise ValueError("the first and last waypoints are at rest; do not fix their velocity")
    n_c = degree + 1
    n_ch = values.shape[1]
    ri: list[int] = []
    ci: list[int] = []
    vals: list[float] = []
    rhs: list[np.ndarray] = []
    zero = np.zeros(n_ch)

    def add(seg: int, k: int, tau: float, scale: float, value: np.ndarray,
            seg2: int | None = None, tau2: float = 0.0, scale2: float = 1.0) -> None:
        row = len(rhs)
        entries = [(seg, _deriv_row(degree, k, tau) * scale)]
        if seg2 is not None:
            entries.append((seg2, -_deriv_row(degree, k, tau2) * scale2))
        norm = max(float(np.max(np.abs(e))) for _, e in entries)  # equilibrate the row
        for sg, e in entries:
            for j in np.flatnonzero(e):
                ri.append(row)
                ci.append(sg * n_c + int(j))
                vals.append(float(e[j]) / norm)
        rhs.append(np.asarray(value, dtype=float) / norm)

    e = _end_order(degree)
    add(0, 0, 0.0, 1.0, values[0])
    add(n_seg - 1, 0, 1.0, 1.0, values[-1])
    for k in range(1, e + 1):
        add(0, k, 0.0, 1.0, zero)
        add(n_seg - 1, k, 1.0, 1.0, zero)
    for m in range(1, n_seg):
        a, b = m - 1, m
        add(a, 0, 1.0, 1.0, values[m])
        add(b, 0, 0.0, 1.0, values[m])
        ts = min(dur[a], dur[b])  # row scaling for conditioning: derivatives in units of ts
        v = velocities[m]
        first = 1
        top = min(CONTINUITY_ORDER, degree - 1)
        if v is not None:
            v = np.asarray(v, dtype=float)
            add(a, 1, 1.0, ts / dur[a], v * ts)
            add(b, 1, 0.0, ts / dur[b], v * ts)
            first = 2
            top = min(CONTINUITY_ORDER, degree - 2)
        for k in range(first, top + 1):
            add(a, k, 1.0, (ts / dur[a]) ** k, zero, b, 0.0, (ts / dur[b]) ** k)
    a_mat = scipy.sparse.csr_matrix((vals, (ri, ci)), shape=(len(rhs), n_seg * n_c))
    b_mat = np.array(rhs)
    return a_mat, b_mat


def snap_cost(durations_s: Sequence[float], x: np.ndarray, degree: int) -> float:
    """Total snap cost sum_i int |p^(4)|^2 dt of stacked tau-coefficients x (all channels)."""
    n_c = degree + 1
    h = snap_cost_matrix(degree)
    return float(sum(np.einsum("jc,jk,kc->", x[i * n_c:(i + 1) * n_c], h,
                               x[i * n_c:(i + 1) * n_c]) / d**7
                     for i, d in enumerate(durations_s)))


def solve_min_snap(
    durations_s: Sequence[float],
    values: np.ndarray,
    velocities: Sequence[np.ndarray | None],
    degree: int = 9,
) -> np.ndarray:
    """Coefficients (segments, channels, degree + 1) in tau of the min-snap polynomial.

    Arguments as :func:`min_snap_constraints`; solved through the sparse KKT system
    [[Q, A^T], [A, 0]] (Q: block-diagonal snap cost), with iterative refinement.
    """
    a_mat, b_mat = min_snap_constraints(durations_s, values, velocities, degree)
    dur = np.asarray(durations_s, dtype=float)
    n_seg, n_ch = len(dur), b_mat.shape[1]
    n_c = degree + 1
    n_x = n_seg * n_c
    h = snap_cost_matrix(degree)
    t_ref = float(np.mean(dur))
    q = scipy.sparse.block_diag([h * (t_ref / d) ** 7 for d in dur], format="csc")
    q = q / abs(q).max()  # balance against the equilibrated constraint rows
    a_sp = a_mat.tocsc()
    kkt = scipy.sparse.bmat([[q, a_sp.T], [a_sp, None]], format="csc")
    try:
        lu = scipy.sparse.linalg.splu(kkt)  # block-banded: linear in the number of segments
    except RuntimeError as exc:  # singular: constraints dependent or contradictory
        raise ValueError(f"min-snap problem is singular: {exc}") from None
    rhs = np.vstack([np.zeros((n_x, n_ch)), b_mat])
    sol = lu.solve(rhs)
    for _ in range(3):  # iterative refinement against the rounding of the ill-scaled basis
        sol = sol + lu.solve(rhs - kkt @ sol)
    x = sol[:n_x]
    resid = np.max(np.abs(a_mat @ x - b_mat), initial=0.0)
    if resid > 1e-9 * max(1.0, float(np.max(np.abs(b_mat), initial=0.0))):
        raise ValueError(f"min-snap constraints are inconsistent (residual {resid:.3g})")
    return x.reshape(n_seg, n_c, n_ch).transpose(0, 2, 1)


def _horner_rows(coeffs: np.ndarray, duration_s: float) -> tuple[tuple, tuple]:
    """Horner tables (highest power first) of d^k/dt^k in tau, time scaling folded in.

    Position: for k = 0..4 a tuple of (cN, cE, cD) triples; yaw: for k = 0..2 a tuple of floats.
    """
    def table(c: np.ndarray, k: int) -> list:
        if k >= c.shape[-1]:
            return [np.zeros(c.shape[:-1])]
        d = [math.perm(j, k) * c[..., j] / duration_s**k for j in range(k, c.shape[-1])]
        return list(reversed(d))

    pos = tuple(tuple(tuple(float(v) for v in col) for col in table(coeffs[:3], k))
                for k in range(N_POS_DERIVS))
    yaw = tuple(tuple(float(v) for v in table(coeffs[3], k)) for k in range(N_YAW_DERIVS))
    return pos, yaw


class SampleTables(NamedTuple):
    """:meth:`PiecewisePolynomial.sample_tables`."""

    knots_s: np.ndarray
    inv_s: np.ndarray
    kind: np.ndarray
    rows: np.ndarray
    pos: np.ndarray
    yaw: np.ndarray
    refs: tuple


def reference_row(ref: Reference) -> list[float]:
    """A Reference's 18 floats: the five position rows (p and its four derivatives, N, E, D
    each), then psi and its two derivatives."""
    return [x for r in ref.p for x in r] + list(ref.psi)


class PiecewisePolynomial:
    """A Trajectory made of polynomial segments in normalised time (see module doc).

    ``coeffs[i]`` is an array (4, n_i + 1): channels N, E, D (m) and psi (rad), ascending powers
    of tau = (t - knots[i]) / (knots[i+1] - knots[i]); segments may have different degrees.
    The yaw channel is continuous (unwrapped); ``sample`` reports psi wrapped to (-pi, pi].
    ``kernel``: the evaluation's form (module doc; :func:`glmav.jit.choose`).
    """

    def __init__(self, knots_s: Sequence[float], coeffs: Sequence[np.ndarray], *,
                 kernel: str = "auto") -> None:
        knots = [float(t) for t in knots_s]
        if len(knots) != len(coeffs) + 1 or len(coeffs) < 1:
            raise ValueError("need one more knot than segments, and at least one segment")
        if any(b <= a for a, b in pairwise(knots)):
            raise ValueError("knot times must be strictly increasing")
        self.knots_s = tuple(knots)
        self.coeffs = tuple(np.array(c, dtype=float) for c in coeffs)
        if any(c.ndim != 2 or c.shape[0] != 4 for c in self.coeffs):
            raise ValueError("each segment needs a (4, degree + 1) coefficient array")
        self._inv = tuple(1.0 / (b - a) for a, b in pairwise(knots))
        self._rows = tuple(_horner_rows(c, b - a)
                           for c, (a, b) in zip(self.coeffs, pairwise(knots), strict=True))
        self._first = self._hold(self.coeffs[0][:, 0])
        self._last = self._hold(self.coeffs[-1].sum(axis=1))
        # a degree-0 segment (a hold) evaluates to the same Reference at every t inside it
        # (0.0 * x + c with x >= 0 does not depend on x), so it is evaluated once, here
        self._held = tuple(self.evaluate_reference(i, a) if c.shape[1] == 1 else None
                           for i, (c, a) in enumerate(zip(self.coeffs, knots, strict=False)))
        # the other segments through the compiled Horner loop (same bits), loaded now rather
        # than at a control step
        self.kernel = jit.choose(kernel)
        self._tables = tuple(None if h is not None else horner_kernel.tables(*rows)
                             for h, rows in zip(self._held, self._rows, strict=True))
        self._compiled = None
        if self.kernel == "compiled" and any(tb is not None for tb in self._tables):
            self._compiled = horner_kernel.load()

    @staticmethod
    def _hold(v: np.ndarray) -> Reference:
        return Reference.hold((float(v[0]), float(v[1]), float(v[2])), wrap_pi(float(v[3])))

    @property
    def start_s(self) -> float:
        return self.knots_s[0]

    @property
    def duration_s(self) -> float:
        return self.knots_s[-1] - self.knots_s[0]

    @property
    def segment_count(self) -> int:
        return len(self.coeffs)

    def evaluate(self, segment: int, t: float) -> Reference:
        """Segment ``segment``'s polynomial at time t, without clamping (one-sided limits):
        :meth:`evaluate_reference`, through autopilot.navigation.horner_kernel when compiled."""
        kernel, tb = self._compiled, self._tables[segment]
        if kernel is None or tb is None:
            return self.evaluate_reference(segment, t)
        x = (t - self.knots_s[segment]) * self._inv[segment]
        ok, p, psi = kernel(x, tb[0], tb[1])
        if not ok:  # an infinite yaw: wrap_pi raises, as the Python loop's does
            return self.evaluate_reference(segment, t)
        return _new(Reference, (p, psi))

    def evaluate_reference(self, segment: int, t: float) -> Reference:
        """:meth:`evaluate` in Python: Horner's rule per derivative (the reference)."""
        x = (t - self.knots_s[segment]) * self._inv[segment]
        pos_rows, yaw_rows = self._rows[segment]
        p = []
        for row in pos_rows:
            pn = pe = pd = 0.0
            for cn, ce, cd in row:
                pn = pn * x + cn
                pe = pe * x + ce
                pd = pd * x + cd
            p.append((pn, pe, pd))
        psi = []
        for row in yaw_rows:
            acc = 0.0
            for c in row:
                acc = acc * x + c
            psi.append(acc)
        return _new(Reference, (tuple(p), (wrap_pi(psi[0]), psi[1], psi[2])))

    def sample(self, t: float) -> Reference:
        """The reference at time t (s); holds the end values outside the knots."""
        knots = self.knots_s
        if t <= knots[0]:
            return self._first
        if t >= knots[-1]:
            return self._last
        i = bisect.bisect_right(knots, t) - 1
        held = self._held[i]
        return self.evaluate(i, t) if held is None else held

    def sample_tables(self) -> SampleTables | None:
        """:meth:`sample` as arrays, for a compiled loop that samples without Python
        (``autopilot.lockstep_loop``, whose ``sample`` is held to :meth:`sample` bit for bit):
        the knots, their inverse spans, per segment 1 for a held one (its Reference in
        ``rows``) or 0 (evaluated from ``pos`` / ``yaw``: the segments' Horner tables, each
        padded to the widest with leading zeros, which is exact: the horner_kernel doc), and
        ``rows`` (segment count + 2, 18): the held segments' floats, then the start's and the
        end's holds; ``refs`` the Reference objects those rows are (the same objects
        :meth:`sample` returns). None when the segments are not evaluated compiled."""
        if self._compiled is None:
            return None
        k = len(self.coeffs)
        width = max(tb[0].shape[1] for tb in self._tables if tb is not None)
        pos, yaw = np.zeros((k, 5, width, 3)), np.zeros((k, 3, width))
        kind = np.zeros(k, np.int64)
        rows = np.zeros((k + 2, 18))
        for i, (held, tb) in enumerate(zip(self._held, self._tables, strict=True)):
            if held is not None:
                kind[i] = 1
                rows[i] = reference_row(held)
            else:
                w = tb[0].shape[1]
                pos[i, :, width - w:, :], yaw[i, :, width - w:] = tb
        rows[k], rows[k + 1] = reference_row(self._first), reference_row(self._last)
        return SampleTables(np.array(self.knots_s), np.array(self._inv), kind, rows, pos, yaw,
                            (*self._held, self._first, self._last))

    def peak_rates(self, n_per_segment: int = 400) -> tuple[float, float, float]:
        """Peak speed (m/s), acceleration norm (m/s^2) and |yaw rate| (rad/s), dense sampling."""
        tau = np.linspace(0.0, 1.0, n_per_segment)
        v_pk = a_pk = r_pk = 0.0
        for c, (a, b) in zip(self.coeffs, pairwise(self.knots_s), strict=True):
            dur = b - a
            deg = c.shape[1] - 1
            if deg < 1:
                continue
            d1 = np.array([_deriv_row(deg, 1, x) for x in tau]) @ c.T / dur
            d2 = np.array([_deriv_row(deg, 2, x) for x in tau]) @ c.T / dur**2
            v_pk = max(v_pk, float(np.max(np.linalg.norm(d1[:, :3], axis=1))))
            a_pk = max(a_pk, float(np.max(np.linalg.norm(d2[:, :3], axis=1))))
            r_pk = max(r_pk, float(np.max(np.abs(d1[:, 3]))))
        return v_pk, a_pk, r_pk


def unwrap_yaws(psis: Sequence[float]) -> list[float]:
    """Yaw waypoints made continuous so that each turn takes the short way (<= pi)."""
    out = [float(psis[0])]
    for p in psis[1:]:
        out.append(out[-1] + wrap_pi(float(p) - out[-1]))
    return out


def min_snap_trajectory(waypoints: Sequence[Waypoint], degree: int = 9) -> PiecewisePolynomial:
    """The minimum-snap Trajectory through timed waypoints (rest at the first and last)."""
    wps = [Waypoint(*w) for w in waypoints]
    if len(wps) < 2:
        raise ValueError("need at least two waypoints")
    times = [float(w.t_s) for w in wps]
    dur = np.diff(times)
    if np.any(dur <= 0.0):
        raise ValueError("waypoint times must be strictly increasing")
    pos = np.array([w.p_ned_m for w in wps], dtype=float)
    psi = np.array(unwrap_yaws([w.psi_rad for w in wps]))[:, None]
    vel = [None if w.v_ned_m_s is None else np.asarray(w.v_ned_m_s, dtype=float) for w in wps]
    c_pos = solve_min_snap(dur, pos, vel, degree)
    c_psi = solve_min_snap(dur, psi, [None] * len(wps), degree)
    return PiecewisePolynomial(times, list(np.concatenate([c_pos, c_psi], axis=1)))


def _scaled(traj: PiecewisePolynomial, t0: float, factor: float) -> PiecewisePolynomial:
    """The same curve with every segment duration multiplied by ``factor``, starting at t0."""
    knots = t0 + (np.asarray(traj.knots_s) - traj.knots_s[0]) * factor
    return PiecewisePolynomial(knots, traj.coeffs)


def waypoint_trajectory(
    t0: float,
    start_p: Vec3,
    start_psi: float,
    waypoints: Sequence[tuple[Vec3, float | None]],
    cruise_speed_m_s: float,
    hold_s: float,
    *,
    max_accel_m_s2: float = 1.0,
    max_yaw_rate_rad_s: float = 0.5,
    min_segment_s: float = 1.0,
    degree: int = 9,
) -> PiecewisePolynomial:
    """A min-snap Trajectory from (start_p, start_psi) at t0 through ``waypoints``.

    ``waypoints`` are (p_ned, psi) pairs; psi None keeps the previous yaw. With hold_s > 0 the
    vehicle stops at every waypoint and holds it for hold_s (each leg is rest to rest); with
    hold_s == 0 it flies through them in one min-snap curve. Segment times start from the
    rest-to-rest 9th-degree profile (distance / cruise speed, acceleration and yaw-rate limits)
    and every leg is then rescaled uniformly in time (which keeps it min-snap) so that its peak
    speed, acceleration and yaw rate meet the binding limit, no segment shorter than
    min_segment_s.
    """
    for name, val in (("cruise_speed_m_s", cruise_speed_m_s), ("max_accel_m_s2", max_accel_m_s2),
                      ("max_yaw_rate_rad_s", max_yaw_rate_rad_s)):
        if not val > 0.0:
            raise ValueError(f"{name} must be > 0, got {val!r}")
    if hold_s < 0.0:
        raise ValueError(f"hold_s must be >= 0, got {hold_s!r}")
    if not waypoints:
        raise ValueError("need at least one waypoint")
    pts = [np.asarray(start_p, dtype=float)]
    psis = [float(start_psi)]
    for wp in waypoints:
        p, psi = wp
        pts.append(np.asarray(p, dtype=float))
        psis.append(psis[-1] if psi is None else float(psi))
    psis = unwrap_yaws(psis)
    legs = ([[i, i + 1] for i in range(len(pts) - 1)] if hold_s > 0.0
            else [list(range(len(pts)))])
    knots = [float(t0)]
    coeffs: list[np.ndarray] = []
    for leg in legs:
        dur = []
        for a, b in pairwise(leg):
            d = float(np.linalg.norm(pts[b] - pts[a]))
            dpsi = abs(psis[b] - psis[a])
            dur.append(max(min_segment_s, SMOOTHSTEP_PEAK_RATE * d / cruise_speed_m_s,
                           math.sqrt(SMOOTHSTEP_PEAK_ACCEL * d / max_accel_m_s2),
                           SMOOTHSTEP_PEAK_RATE * dpsi / max_yaw_rate_rad_s))
        times = np.concatenate([[0.0], np.cumsum(dur)])
        wps = [Waypoint(times[i], tuple(pts[j]), psis[j]) for i, j in enumerate(leg)]
        piece = min_snap_trajectory(wps, degree)
        v_pk, a_pk, r_pk = piece.peak_rates()
        factor = max(v_pk / cruise_speed_m_s, math.sqrt(a_pk / max_accel_m_s2),
                     r_pk / max_yaw_rate_rad_s)
        factor = max(factor, min_segment_s / min(dur))
        piece = _scaled(piece, knots[-1], factor)
        knots.extend(piece.knots_s[1:])
        coeffs.extend(piece.coeffs)
        if hold_s > 0.0:
            knots.append(knots[-1] + hold_s)
            end = piece.coeffs[-1].sum(axis=1)
            coeffs.append(end[:, None])
    return PiecewisePolynomial(knots, coeffs)


def smoothstep9(x: float) -> float:
    """The 9th-degree smoothstep: 0 -> 1 on [0, 1], derivatives 1..4 vanish at both ends."""
    return x**5 * (126.0 + x * (-420.0 + x * (540.0 + x * (-315.0 + 70.0 * x))))


SMOOTHSTEP9_COEFFS = (0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0)


def _smoothstep_peaks() -> tuple[float, float]:
    c = np.polynomial.Polynomial(SMOOTHSTEP9_COEFFS)
    x = np.linspace(0.0, 1.0, 20001)
    return float(np.max(np.abs(c.deriv(1)(x)))), float(np.max(np.abs(c.deriv(2)(x))))


# peak |s'| (= 630/256) and |s''| of the 9th-degree smoothstep
SMOOTHSTEP_PEAK_RATE, SMOOTHSTEP_PEAK_ACCEL = _smoothstep_peaks()
