"""Differential flatness of the vehicle's translational model: reference -> thrust, attitude, rates.

The translational model of the paper (Eq. 1 with the force of Eq. 9 reduced to the rotor thrust
along body z and gravity, ERRATA sign convention T_z < 0 upward), NED / FRD / Euler ZYX:

    p'' = (T_z / m) R e3 + g e3                                                       (F1)

is differentially flat in (p, psi) (Mellinger and Kumar, ICRA 2011; Faessler, Franchi,
Scaramuzza, IEEE RA-L 3(2), 2018, whose ZYX yaw construction is used here). Given the wanted
acceleration a_w = p_d'' (or a feedback-corrected one), the jerk j = p_d''', the snap s = p_d''''
and psi_d, psi_d', psi_d'', with a = a_w - g e3 and c = |a| the mass-normalised thrust (> 0):

    T_z = -m c,  z_b = R e3 = -a / c                                                 (F2)
    y_c = (-s psi, c psi, 0),  x_c = (c psi, s psi, 0)
    x_b = y_c x z_b / |y_c x z_b|,  y_b = z_b x x_b,  R = [x_b y_b z_b]                (F3)

(F3) puts x_b in the vertical plane of heading psi, so the ZYX yaw of R is psi_d (Faessler
et al. Eq. 22-24; Mellinger's x_c-based form would give the ZXY yaw instead). Differentiating
(F2) with z_b' = R (w x e3) = w_y x_b - w_x y_b:

    c' = -z_b . j,   w_x = y_b . j / c,   w_y = -x_b . j / c                            (F4)

and the constraint x_b . y_c = 0 with x_b' = w_z y_b - w_y z_b, y_c' = -psi' x_c:

    w_z = (psi' x_b . x_c + w_y z_b . y_c) / (y_b . y_c)                                 (F5)

Once more, with y_b' = -w_z x_b + w_x z_b:

    c'' = -z_b . s + c (w_x^2 + w_y^2)                                                  (F6)
    w_x' = (y_b . s - 2 c' w_x) / c + w_y w_z,  w_y' = (-x_b . s - 2 c' w_y) / c - w_x w_z
    w_z' = [psi'' x_b . x_c + psi' (x_b' . x_c + psi' x_b . y_c) + w_y' z_b . y_c     (F7)
            + w_y (z_b' . y_c - psi' z_b . x_c) - w_z (y_b' . y_c - psi' y_b . x_c)] / (y_b . y_c)

The Euler angles are those of R (ZYX: phi = atan2(R32, R33), theta = -asin(R31), psi =
atan2(R21, R11)); their rates eta' = Q(eta) w (paper Eq. 3) and eta'' = Q w' + Q'(eta, eta') w
(:func:`euler_rates`). (F4)-(F7) are singular at c = 0 (free fall) and at y_b . y_c = cos phi = 0.
Plain floats and ``math``: the hierarchical laws call :func:`flat_state` at the control rate.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from glmav.signals import Vec3

__all__ = ["FlatState", "NotFinite", "attitude_from_thrust_axis", "euler_from_rotation",
           "euler_rates", "flat_state", "flat_state_from_reference"]


class NotFinite(ValueError, FloatingPointError):
    """The wanted acceleration is not finite: the loop that asked for it has diverged (a
    ValueError as the map's other refusals, and a FloatingPointError so that a campaign files
    the run as diverged)."""


class FlatState(NamedTuple):
    """The vehicle state a flat output implies (module doc, F2-F7)."""

    t_z_N: float  # T_z = -m c (< 0 up)
    t_z_dot_N_s: float  # T_z' = -m c'
    t_z_ddot_N_s2: float  # T_z'' = -m c''
    rotation: tuple[float, ...]  # R, body FRD -> NED, row-major 9-tuple
    eta_rad: Vec3  # ZYX Euler angles of R (psi = psi_d wrapped)
    omega_frd_rad_s: Vec3  # body rates w
    omega_dot_frd_rad_s2: Vec3  # body angular accelerations w'
    eta_dot_rad_s: Vec3  # Euler-angle rates Q(eta) w
    eta_ddot_rad_s2: Vec3  # Euler-angle accelerations


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def attitude_from_thrust_axis(z_b: Vec3, psi: float) -> tuple[Vec3, Vec3, Vec3]:
    """(x_b, y_b, z_b): the body axes (in NED) with body z on the unit vector ``z_b`` and ZYX yaw
    ``psi`` (F3). Raises ValueError when z_b is parallel to y_c (roll of +-90 deg)."""
    y_c = (-math.sin(psi), math.cos(psi), 0.0)
    x = _cross(y_c, z_b)
    n = math.sqrt(_dot(x, x))
    if not n > 1e-9:
        raise ValueError("flatness: thrust axis along the heading's y axis (roll of 90 deg)")
    x_b = (x[0] / n, x[1] / n, x[2] / n)
    return x_b, _cross(z_b, x_b), z_b


def euler_from_rotation(r: tuple[float, ...]) -> Vec3:
    """ZYX (phi, theta, psi) of a row-major rotation (glmav.frames.rotation_rows inverted)."""
    return (math.atan2(r[7], r[8]), -math.asin(max(-1.0, min(1.0, r[6]))),
            math.atan2(r[3], r[0]))


def euler_rates(eta: Vec3, w: Vec3, w_dot: Vec3) -> tuple[Vec3, Vec3]:
    """(eta', eta'') for body rates w and accelerations w' at attitude eta.

    eta' = Q(eta) w (paper Eq. 3; Q = [[1, s ph t th, c ph t th], [0, c ph, -s ph],
    [0, s ph / c th, c ph / c th]]) and eta'' = Q w' + Q'(eta, eta') w, with Q' the elementwise
    time derivative of Q along eta' (glmav.frames.euler_rate_matrix_dot, in plain floats).
    """
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    tt, sec = st / ct, 1.0 / ct
    p, q, r = w
    dph = p + (sf * q + cf * r) * tt
    dth = cf * q - sf * r
    dps = (sf * q + cf * r) * sec
    pd, qd, rd = w_dot
    sec2 = sec * sec
    # Q' rows (frames.euler_rate_matrix_dot)
    q01 = cf * dph * tt + sf * sec2 * dth
    q02 = -sf * dph * tt + cf * sec2 * dth
    q21 = (cf * dph * ct + sf * st * dth) * sec2
    q22 = (-sf * dph * ct + cf * st * dth) * sec2
    ddph = pd + (sf * qd + cf * rd) * tt + q01 * q + q02 * r
    ddth = cf * qd - sf * rd - sf * dph * q - cf * dph * r
    ddps = (sf * qd + cf * rd) * sec + q21 * q + q22 * r
    return (dph, dth, dps), (ddph, ddth, ddps)


def flat_state(accel: Vec3, jerk: Vec3, snap: Vec3, psi: tuple[float, float, float], m: float,
               g: float) -> FlatState:
    """The thrust, attitude, body rates and angular accelerations that fly ``accel`` (NED m/s^2,
    the wanted p''), ``jerk`` and ``snap`` at yaw ``psi`` = (psi_d, psi_d', psi_d'') (F2-F7).

    Raises ValueError at free fall (c = 0), for a non-finite ``accel`` (a diverged loop, named
    as such rather than as free fall) or a roll of 90 deg.
    """
    a = (accel[0], accel[1], accel[2] - g)
    c = math.sqrt(_dot(a, a))
    if not math.isfinite(c):
        raise NotFinite(f"flatness: the wanted acceleration is not finite ({accel!r})")
    if not c > 1e-9:
        raise ValueError("flatness: no thrust direction at free fall (p'' = g e3)")
    z_b = (-a[0] / c, -a[1] / c, -a[2] / c)  # F2
    x_b, y_b, _ = attitude_from_thrust_axis(z_b, psi[0])  # F3
    ps, dps, ddps = psi
    cp, sp = math.cos(ps), math.sin(ps)
    x_c, y_c = (cp, sp, 0.0), (-sp, cp, 0.0)
    # F4
    dc = -_dot(z_b, jerk)
    wx = _dot(y_b, jerk) / c
    wy = -_dot(x_b, jerk) / c
    # F5
    xbxc, zbyc, ybyc = _dot(x_b, x_c), _dot(z_b, y_c), _dot(y_b, y_c)
    wz = (dps * xbxc + wy * zbyc) / ybyc
    # F6
    ddc = -_dot(z_b, snap) + c * (wx * wx + wy * wy)
    dwx = (_dot(y_b, snap) - 2.0 * dc * wx) / c + wy * wz
    dwy = (-_dot(x_b, snap) - 2.0 * dc * wy) / c - wx * wz
    # F7, with the axes' derivatives x_b' = w_z y_b - w_y z_b, y_b' = -w_z x_b + w_x z_b,
    # z_b' = w_y x_b - w_x y_b
    # (the dot products with x_c, y_c expanded: x_b' . x_c = w_z y_b . x_c - w_y z_b . x_c, ...)
    xbyc, ybxc, zbxc = _dot(x_b, y_c), _dot(y_b, x_c), _dot(z_b, x_c)
    dxb_xc = wz * ybxc - wy * zbxc
    dyb_yc = -wz * xbyc + wx * zbyc
    dzb_yc = wy * xbyc - wx * ybyc
    dwz = (ddps * xbxc + dps * (dxb_xc + dps * xbyc) + dwy * zbyc
           + wy * (dzb_yc - dps * zbxc) - wz * (dyb_yc - dps * ybxc)) / ybyc
    rot = (x_b[0], y_b[0], z_b[0], x_b[1], y_b[1], z_b[1], x_b[2], y_b[2], z_b[2])
    eta = euler_from_rotation(rot)
    w, dw = (wx, wy, wz), (dwx, dwy, dwz)
    deta, ddeta = euler_rates(eta, w, dw)
    return FlatState(-m * c, -m * dc, -m * ddc, rot, eta, w, dw, deta, ddeta)


def flat_state_from_reference(ref_p: tuple, ref_psi: tuple[float, float, float], m: float,
                              g: float) -> FlatState:
    """:func:`flat_state` of a reference (glmav.signals.Reference's ``p`` and ``psi``)."""
    return flat_state(ref_p[2], ref_p[3], ref_p[4], ref_psi, m, g)
