"""Control allocation: (T_z, L, M, N) -> (Omega1, Omega2, delta_cx, delta_cy), ERRATA Eq. 14.

The paper's Eq. 14 is garbled; ERRATA gives the small-angle inversion and the exact one of the
thrust and moment maps Eq. 5 and Eq. 10 (``glmav.rotor``, shared with the simulator; both
inversions are implemented here, together with the forward maps for round trips). Plain floats
and ``math`` only: this runs inside the 1 kHz controller update.

Saturation rule (priority: thrust, then roll/pitch, then yaw):

1. T_z is clamped to the range the rotor-speed box can produce (|T_z| largest at both rotors'
   maximum, smallest at both minima), with the current swashplate tilt.
2. With T_z fixed, the squared speeds lie on the thrust line sigma alpha W1 + sigma beta k W2 = T_z
   (k = cos delta_cx cos delta_cy); N is relaxed to the range that line spans inside the box,
   i.e. yaw is given up first.
3. The swashplate angles follow from L, M and the resulting W2 and are clipped to delta_max
   (roll/pitch are lost only once yaw authority is exhausted or the tilt limit is reached).

The achieved (T_z, L, M, N) come back through the forward map so the controller can use them
(observer input, anti-windup).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from glmav.params import VehicleParams
from glmav.rotor import rotor_moments_eq10, rotor_thrust_eq5
from glmav.signals import ActuatorCommand


class Saturation(NamedTuple):
    """Which limits were active in one allocation."""

    thrust: bool  # T_z clamped (step 1)
    yaw: bool  # N relaxed (step 2)
    omega: bool  # a rotor speed at a limit
    delta: bool  # a swashplate angle clipped (step 3)

    @property
    def any(self) -> bool:
        return self.thrust or self.yaw or self.omega or self.delta


class Allocation(NamedTuple):
    """Result of :meth:`Allocator.allocate`."""

    command: ActuatorCommand
    achieved: tuple[float, float, float, float]  # (T_z, L, M, N) of the command, forward map
    saturation: Saturation


def _coeffs(p: VehicleParams) -> tuple[float, float, float, float]:
    """(sigma, alpha, beta, d) of a vehicle."""
    return p.sigma_efficiency, p.alpha_N_s2_per_rad2, p.beta_N_s2_per_rad2, p.rotor2_offset_d_m


def forward_exact(p: VehicleParams, u: ActuatorCommand) -> tuple[float, float, float, float]:
    """(T_z, L, M, N) of an actuator command: T_z of Eq. 5 and tau of Eq. 10 (glmav.rotor)."""
    o1, o2, dcx, dcy = u
    el, em, en = rotor_moments_eq10(o1, o2, dcx, dcy, p)
    return rotor_thrust_eq5(o1, o2, dcx, dcy, p)[2], el, em, en


def lateral_thrust(p: VehicleParams, u: ActuatorCommand) -> tuple[float, float]:
    """(T_x, T_y) of Eq. 5, the lateral rotor force Eq. 13 neglects (= (-M/d, L/d))."""
    tx, ty, _ = rotor_thrust_eq5(u[0], u[1], u[2], u[3], p)
    return tx, ty


def forward_small_angle(p: VehicleParams, u: ActuatorCommand) -> tuple[float, float, float, float]:
    """Eq. 5 and Eq. 10 with sin(delta) ~ delta, cos(delta) ~ 1 (the model behind Eq. 14)."""
    w1 = u.omega1_rad_s * u.omega1_rad_s
    w2 = u.omega2_rad_s * u.omega2_rad_s
    s, a, b, d = _coeffs(p)
    return (s * a * w1 + s * b * w2, -d * b * u.delta_cx_rad * w2, d * b * u.delta_cy_rad * w2,
            p.gamma1_Nm_s2_per_rad2 * w1 + p.gamma2_Nm_s2_per_rad2 * w2)


def inverse_small_angle(p: VehicleParams, tz: float, el: float, em: float, en: float
                        ) -> tuple[float, float, float, float]:
    """ERRATA Eq. 14 (small angle): (W1, W2, delta_cx, delta_cy), W_i = Omega_i^2, no limits."""
    s, a, b, d = _coeffs(p)
    g1, g2 = p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2
    det = s * (a * g2 - b * g1)
    w1 = (g2 * tz - s * b * en) / det
    w2 = (s * a * en - g1 * tz) / det
    return w1, w2, -el / (d * b * w2), em / (d * b * w2)


def inverse_exact(p: VehicleParams, tz: float, el: float, em: float, en: float
                  ) -> tuple[float, float, float, float]:
    """ERRATA exact inversion of Eq. 5 / Eq. 10: (W1, W2, delta_cx, delta_cy), no limits.

    Raises ValueError when (T_z, L, M, N) has no solution with W2 > 0 and a downward-pointing
    lower-rotor thrust (validity conditions of ERRATA).
    """
    s, a, b, d = _coeffs(p)
    g1, g2 = p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2
    rho2 = (el * el + em * em) / (d * d)
    a0 = a * en / g1 - tz / s
    a1 = -a * g2 / g1
    aa = b * b - a1 * a1
    bb = -2.0 * a0 * a1
    w2 = (-bb + math.sqrt(bb * bb + 4.0 * aa * (a0 * a0 + rho2))) / (2.0 * aa)
    if a0 + a1 * w2 < 0.0 or abs(b) * w2 < math.sqrt(rho2) or w2 <= 0.0:
        raise ValueError("exact allocation has no valid solution")
    w1 = (en - g2 * w2) / g1
    dcx = math.asin(-el / (d * b * w2))
    dcy = math.asin(em / (d * b * w2 * math.cos(dcx)))
    return w1, w2, dcx, dcy


class Allocator:
    """Allocation with the actuator limits of a VehicleParams (see the module doc for the rule).

    ``mode`` is ``"exact"`` (ERRATA exact inversion) or ``"small_angle"`` (ERRATA Eq. 14).
    """

    def __init__(self, params: VehicleParams, mode: str = "exact") -> None:
        if mode not in ("exact", "small_angle"):
            raise ValueError(f"allocation mode must be 'exact' or 'small_angle', got {mode!r}")
        p = params
        self.params = p
        self.exact = mode == "exact"
        self._s, self._a, self._b = p.sigma_efficiency, p.alpha_N_s2_per_rad2, p.beta_N_s2_per_rad2
        self._g1, self._g2, self._d = p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2, \
            p.rotor2_offset_d_m
        self._w1lo, self._w1hi = p.omega1_min_rad_s ** 2, p.omega1_max_rad_s ** 2
        self._w2lo, self._w2hi = p.omega2_min_rad_s ** 2, p.omega2_max_rad_s ** 2
        self._dmax = p.delta_max_rad
        self._sdmax = math.sin(p.delta_max_rad)

    def thrust_range(self, k: float = 1.0) -> tuple[float, float]:
        """(most negative, least negative) T_z of the rotor box with vertical factor k."""
        s, a, b = self._s, self._a, self._b
        return (s * a * self._w1hi + s * b * k * self._w2hi,
                s * a * self._w1lo + s * b * k * self._w2lo)

    def _relax(self, tz: float, en: float, k: float, w2_roll: float
               ) -> tuple[float, float, bool, bool]:
        """Steps 1-2 of the rule: (W1, W2, thrust clamped, yaw relaxed) for vertical factor k.

        ``w2_roll`` is the smallest W2 that still gives the requested L, M within delta_max:
        relaxing N never takes W2 below it (roll/pitch before yaw) unless thrust requires it.
        """
        s, a, bk, g1, g2 = self._s, self._a, self._b * k, self._g1, self._g2
        lo, hi = self.thrust_range(k)
        sat_t = False
        if tz < lo:
            tz, sat_t = lo, True
        elif tz > hi:
            tz, sat_t = hi, True
        # thrust line: W1 = (tz - s bk W2) / (s a); W1 in box -> W2 interval
        c0, c1 = tz / (s * a), -bk / a  # W1 = c0 + c1 W2, c1 < 0
        w2a = max(self._w2lo, (self._w1hi - c0) / c1)
        w2b = min(self._w2hi, (self._w1lo - c0) / c1)
        if w2a > w2b:  # numerically empty: take the midpoint
            w2a = w2b = 0.5 * (w2a + w2b)
        w2a = min(max(w2a, w2_roll), w2b)
        # N = g1 (c0 + c1 W2) + g2 W2 = n0 + n1 W2
        n0, n1 = g1 * c0, g1 * c1 + g2
        w2 = (en - n0) / n1
        sat_n = False
        if w2 < w2a:
            w2, sat_n = w2a, True
        elif w2 > w2b:
            w2, sat_n = w2b, True
        w1 = c0 + c1 * w2
        w1 = min(max(w1, self._w1lo), self._w1hi)
        return w1, w2, sat_t, sat_n

    def _angles(self, el: float, em: float, w2: float) -> tuple[float, float, bool]:
        """Step 3: swashplate angles for (L, M) at W2, clipped to delta_max."""
        db = self._d * self._b * w2
        if db == 0.0:
            return 0.0, 0.0, el != 0.0 or em != 0.0
        sat = False
        if self.exact:
            sx = -el / db
            if sx > self._sdmax:
                sx, sat = self._sdmax, True
            elif sx < -self._sdmax:
                sx, sat = -self._sdmax, True
            dcx = math.asin(sx)
            sy = em / (db * math.cos(dcx))
            if sy > self._sdmax:
                sy, sat = self._sdmax, True
            elif sy < -self._sdmax:
                sy, sat = -self._sdmax, True
            return dcx, math.asin(sy), sat
        dcx, dcy = -el / db, em / db
        dm = self._dmax
        if dcx > dm:
            dcx, sat = dm, True
        elif dcx < -dm:
            dcx, sat = -dm, True
        if dcy > dm:
            dcy, sat = dm, True
        elif dcy < -dm:
            dcy, sat = -dm, True
        return dcx, dcy, sat

    def allocate(self, tz: float, el: float, em: float, en: float) -> Allocation:
        """Actuator command for (T_z, L, M, N), with limits and the priority rule."""
        w1 = w2 = -1.0
        dcx = dcy = 0.0
        try:
            if self.exact:
                w1, w2, dcx, dcy = inverse_exact(self.params, tz, el, em, en)
            else:
                w1, w2, dcx, dcy = inverse_small_angle(self.params, tz, el, em, en)
        except (ValueError, ZeroDivisionError):
            w1 = -1.0
        dm = self._dmax
        inside = (self._w1lo <= w1 <= self._w1hi and self._w2lo <= w2 <= self._w2hi
                  and -dm <= dcx <= dm and -dm <= dcy <= dm)
        if inside:
            cmd = ActuatorCommand(math.sqrt(w1), math.sqrt(w2), dcx, dcy)
            return Allocation(cmd, (tz, el, em, en), Saturation(False, False, False, False))
        k = math.cos(dcx) * math.cos(dcy) if (self.exact and w1 >= 0.0) else 1.0
        sat_t = sat_n = sat_d = False
        if self.exact:
            w2_roll = max(abs(el), abs(em) / math.cos(dm)) / (self._d * abs(self._b) * self._sdmax)
        else:
            w2_roll = max(abs(el), abs(em)) / (self._d * abs(self._b) * dm)
        for _ in range(4 if self.exact else 1):
            w1, w2, sat_t, sat_n = self._relax(tz, en, k, w2_roll)
            dcx, dcy, sat_d = self._angles(el, em, w2)
            if self.exact:
                k = math.cos(dcx) * math.cos(dcy)
        sat_w = (w1 <= self._w1lo or w1 >= self._w1hi or w2 <= self._w2lo or w2 >= self._w2hi)
        cmd = ActuatorCommand(math.sqrt(max(w1, 0.0)), math.sqrt(max(w2, 0.0)), dcx, dcy)
        fwd = forward_exact if self.exact else forward_small_angle
        return Allocation(cmd, fwd(self.params, cmd), Saturation(sat_t, sat_n, sat_w, sat_d))
