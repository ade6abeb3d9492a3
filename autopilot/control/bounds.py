"""The robust terms' bounds of the paper law: Theta_p (after Eq. 29) and Theta_psi (after Eq. 32).

Both with the corrections of ERRATA 2-3; used by the law (:mod:`autopilot.control.controller`,
at the current T_z and attitude) and by the start-up rate check (:mod:`autopilot.control.gains`,
at hover). Plain floats.
"""

from __future__ import annotations

import math

from glmav.signals import Vec3

__all__ = ["HOVER_ROTATION", "theta_p_errata2", "theta_psi_errata3"]

#: R at level attitude (row-major 9-tuple): the hover linearization point.
HOVER_ROTATION = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def theta_p_errata2(tz: float, rot: tuple[float, ...], mbar: float, f2bar: float, m: float,
                    jxx: float, jyy: float, scalar: bool) -> Vec3:
    """Theta_p (after Eq. 29, ERRATA 2): element-wise bound of |Phi_p|.

    (1/m)(|T_z| |R e3~ J^-1| 1 M_bar + F2_bar 1); |R e3~ J^-1| row i sums to
    |R_i1|/Jxx + |R_i0|/Jyy. ``scalar``: (|T_z| M_bar / min(Jxx, Jyy) + F2_bar)/m on each axis.
    """
    a = abs(tz) * mbar
    if scalar:
        s = (a / min(jxx, jyy) + f2bar) / m
        return s, s, s
    ix, iy = 1.0 / jxx, 1.0 / jyy
    return ((a * (abs(rot[1]) * ix + abs(rot[0]) * iy) + f2bar) / m,
            (a * (abs(rot[4]) * ix + abs(rot[3]) * iy) + f2bar) / m,
            (a * (abs(rot[7]) * ix + abs(rot[6]) * iy) + f2bar) / m)


def theta_psi_errata3(phi: float, theta: float, mbar: float, jyy: float, jzz: float) -> float:
    """Theta_psi = M_bar (|s phi|/Jyy + |c phi|/Jzz) / c theta (after Eq. 32, ERRATA 3)."""
    return mbar * (abs(math.sin(phi)) / jyy + abs(math.cos(phi)) / jzz) / math.cos(theta)
