"""Control allocation (ERRATA Eq. 14, exact inversion) over a leading batch axis.

The same rule as :class:`autopilot.control.allocation.Allocator` with ``mode="exact"`` (module
doc there: thrust first, then roll/pitch, yaw given up first), vectorised: every run's nominal
vehicle may differ, so the coefficients are ``(N,)`` arrays. The unconstrained exact inversion is
evaluated for every run; the saturating branch (four passes of relax + angles) only for the runs
whose inversion failed or left the actuator box. Every expression keeps the scalar code's order
so the two agree to round-off (``tests/test_batch_equality.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from glmav.params import VehicleParams


class BatchAllocation(NamedTuple):
    """Result of :meth:`BatchAllocator.allocate`: commands (4, N), achieved (T_z, L, M, N)
    (4, N) and the saturation flag of every run (any limit active)."""

    command: np.ndarray
    achieved: np.ndarray
    saturated: np.ndarray


class BatchAllocator:
    """Exact allocation with the actuator limits of N nominal vehicles."""

    def __init__(self, vehicles: Sequence[VehicleParams]) -> None:
        def arr(name: str) -> np.ndarray:
            return np.array([getattr(v, name) for v in vehicles], dtype=float)

        self.s, self.a, self.b = (arr("sigma_efficiency"), arr("alpha_N_s2_per_rad2"),
                                  arr("beta_N_s2_per_rad2"))
        self.g1, self.g2 = arr("gamma1_Nm_s2_per_rad2"), arr("gamma2_Nm_s2_per_rad2")
        self.d = arr("rotor2_offset_d_m")
        self.w1lo, self.w1hi = arr("omega1_min_rad_s") ** 2, arr("omega1_max_rad_s") ** 2
        self.w2lo, self.w2hi = arr("omega2_min_rad_s") ** 2, arr("omega2_max_rad_s") ** 2
        self.dmax = arr("delta_max_rad")
        self.sdmax = np.sin(self.dmax)

    def thrust_range(self, k=1.0, idx=None) -> tuple[np.ndarray, np.ndarray]:
        """(most negative, least negative) T_z of the rotor box (``Allocator.thrust_range``)."""
        s, a, b = self._take(idx, self.s, self.a, self.b)
        w1lo, w1hi, w2lo, w2hi = self._take(idx, self.w1lo, self.w1hi, self.w2lo, self.w2hi)
        return s * a * w1hi + s * b * k * w2hi, s * a * w1lo + s * b * k * w2lo

    @staticmethod
    def _take(idx, *arrays):
        return arrays if idx is None else tuple(x[idx] for x in arrays)

    def _relax(self, idx, tz, en, k, w2_roll):
        s, a, b, g1, g2 = self._take(idx, self.s, self.a, self.b, self.g1, self.g2)
        w1lo, w1hi, w2lo, w2hi = self._take(idx, self.w1lo, self.w1hi, self.w2lo, self.w2hi)
        bk = b * k
        lo, hi = self.thrust_range(k, idx)
        sat_t = (tz < lo) | (tz > hi)
        tz = np.where(tz < lo, lo, np.where(tz > hi, hi, tz))
        c0, c1 = tz / (s * a), -bk / a
        w2a = np.maximum(w2lo, (w1hi - c0) / c1)
        w2b = np.minimum(w2hi, (w1lo - c0) / c1)
        empty = w2a > w2b
        mid = 0.5 * (w2a + w2b)
        w2a = np.where(empty, mid, w2a)
        w2b = np.where(empty, mid, w2b)
        w2a = np.minimum(np.maximum(w2a, w2_roll), w2b)
        n0, n1 = g1 * c0, g1 * c1 + g2
        w2 = (en - n0) / n1
        sat_n = (w2 < w2a) | (w2 > w2b)
        w2 = np.where(w2 < w2a, w2a, np.where(w2 > w2b, w2b, w2))
        w1 = c0 + c1 * w2
        w1 = np.minimum(np.maximum(w1, w1lo), w1hi)
        return w1, w2, sat_t, sat_n

    def _angles(self, idx, el, em, w2):
        d, b, sdmax = self._take(idx, self.d, self.b, self.sdmax)
        db = d * b * w2
        zero = db == 0.0
        sx = -el / db
        sat = (sx > sdmax) | (sx < -sdmax)
        sx = np.where(sx > sdmax, sdmax, np.where(sx < -sdmax, -sdmax, sx))
        dcx = np.arcsin(sx)
        sy = em / (db * np.cos(dcx))
        sat |= (sy > sdmax) | (sy < -sdmax)
        sy = np.where(sy > sdmax, sdmax, np.where(sy < -sdmax, -sdmax, sy))
        dcy = np.arcsin(sy)
        dcx = np.where(zero, 0.0, dcx)
        dcy = np.where(zero, 0.0, dcy)
        sat = np.where(zero, (el != 0.0) | (em != 0.0), sat)
        return dcx, dcy, sat

    def _saturating(self, idx, tz, el, em, en, k):
        """Steps 1-3 of the rule (``Allocator.allocate`` after the box test) on runs ``idx``."""
        d, b, sdmax, dm = self._take(idx, self.d, self.b, self.sdmax, self.dmax)
        w2_roll = np.maximum(np.abs(el), np.abs(em) / np.cos(dm)) / (d * np.abs(b) * sdmax)
        for _ in range(4):
            w1, w2, sat_t, sat_n = self._relax(idx, tz, en, k, w2_roll)
            dcx, dcy, sat_d = self._angles(idx, el, em, w2)
            k = np.cos(dcx) * np.cos(dcy)
        w1lo, w1hi, w2lo, w2hi = self._take(idx, self.w1lo, self.w1hi, self.w2lo, self.w2hi)
        sat_w = (w1 <= w1lo) | (w1 >= w1hi) | (w2 <= w2lo) | (w2 >= w2hi)
        o1 = np.sqrt(np.maximum(w1, 0.0))
        o2 = np.sqrt(np.maximum(w2, 0.0))
        # forward_exact of the command
        s, a, g1, g2 = self._take(idx, self.s, self.a, self.g1, self.g2)
        q1, q2 = o1 * o1, o2 * o2
        cx, sx = np.cos(dcx), np.sin(dcx)
        cy, sy = np.cos(dcy), np.sin(dcy)
        ach = np.array([s * a * q1 + s * b * cx * cy * q2, -d * b * sx * q2,
                        d * b * sy * cx * q2, g1 * q1 + g2 * q2])
        return np.array([o1, o2, dcx, dcy]), ach, sat_t | sat_n | sat_w | sat_d

    def allocate(self, tz, el, em, en) -> BatchAllocation:
        """Commands for (T_z, L, M, N), each (N,), with limits and the priority rule (runs with
        no exact solution produce nan/inf in the discarded branch: floating-point warnings are
        off inside)."""
        with np.errstate(all="ignore"):
            return self._allocate(tz, el, em, en)

    def _allocate(self, tz, el, em, en) -> BatchAllocation:
        s, a, b, g1, g2, d = self.s, self.a, self.b, self.g1, self.g2, self.d
        # inverse_exact (ERRATA)
        rho2 = (el * el + em * em) / (d * d)
        a0 = a * en / g1 - tz / s
        a1 = -a * g2 / g1
        aa = b * b - a1 * a1
        bb = -2.0 * a0 * a1
        w2 = (-bb + np.sqrt(bb * bb + 4.0 * aa * (a0 * a0 + rho2))) / (2.0 * aa)
        ok = ~((a0 + a1 * w2 < 0.0) | (np.abs(b) * w2 < np.sqrt(rho2)) | (w2 <= 0.0))
        ok &= np.isfinite(w2)
        w1 = (en - g2 * w2) / g1
        ax = -el / (d * b * w2)
        ok &= np.abs(ax) <= 1.0
        dcx = np.arcsin(ax)
        ay = em / (d * b * w2 * np.cos(dcx))
        ok &= np.abs(ay) <= 1.0
        dcy = np.arcsin(ay)
        dm = self.dmax
        inside = (ok & (self.w1lo <= w1) & (w1 <= self.w1hi) & (self.w2lo <= w2)
                  & (w2 <= self.w2hi) & (-dm <= dcx) & (dcx <= dm) & (-dm <= dcy) & (dcy <= dm))
        cmd = np.array([np.sqrt(w1), np.sqrt(w2), dcx, dcy])
        ach = np.array([tz, el, em, en], dtype=float)
        sat = np.zeros(tz.shape, dtype=bool)
        out = np.flatnonzero(~inside)
        if out.size:
            good = ok[out] & (w1[out] >= 0.0)
            k = np.where(good, np.cos(np.where(good, dcx[out], 0.0))
                         * np.cos(np.where(good, dcy[out], 0.0)), 1.0)
            c2, a2, s2 = self._saturating(out, tz[out], el[out], em[out], en[out], k)
            cmd[:, out] = c2
            ach[:, out] = a2
            sat[out] = s2
        return BatchAllocation(cmd, ach, sat)
