"""``autopilot.control.flatness.flat_state`` compiled with numba: the flatness map's one compiled
form, which the compiled baselines (``*_kernel`` modules of this package) call per vehicle.

:func:`flat_state` mirrors :func:`autopilot.control.flatness.flat_state` (F2-F7 of that module)
expression by expression, without fastmath, so its floats are the same bits
(``tests/twins/test_flatness_kernel.py``). Where the reference raises ValueError (a non-finite
wanted acceleration, free fall, a roll of 90 deg) it returns ``ok = False`` and zeros; the
caller then raises (the scalar law runs the reference, which raises with its message).

Returns ``(ok, t_z, t_z', t_z'', rotation (9, row-major), eta, w, w', eta', eta'')``.
"""

from __future__ import annotations

import math

from glmav import jit


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def euler_rates(eta, w, w_dot):
    """``flatness.euler_rates``: (eta', eta'')."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    tt, sec = st / ct, 1.0 / ct
    p, q, r = w[0], w[1], w[2]
    dph = p + (sf * q + cf * r) * tt
    dth = cf * q - sf * r
    dps = (sf * q + cf * r) * sec
    pd, qd, rd = w_dot[0], w_dot[1], w_dot[2]
    sec2 = sec * sec
    q01 = cf * dph * tt + sf * sec2 * dth
    q02 = -sf * dph * tt + cf * sec2 * dth
    q21 = (cf * dph * ct + sf * st * dth) * sec2
    q22 = (-sf * dph * ct + cf * st * dth) * sec2
    ddph = pd + (sf * qd + cf * rd) * tt + q01 * q + q02 * r
    ddth = cf * qd - sf * rd - sf * dph * q - cf * dph * r
    ddps = (sf * qd + cf * rd) * sec + q21 * q + q22 * r
    return (dph, dth, dps), (ddph, ddth, ddps)


def flat_state(accel, jerk, snap, psi, m, g):
    """``flatness.flat_state`` (module doc): (ok, T_z, T_z', T_z'', R, eta, w, w', eta', eta'')."""
    z3 = (0.0, 0.0, 0.0)
    bad = (False, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), z3, z3, z3, z3,
           z3)
    a = (accel[0], accel[1], accel[2] - g)
    c = math.sqrt(_dot(a, a))
    if not math.isfinite(c):
        return bad
    if not c > 1e-9:
        return bad
    z_b = (-a[0] / c, -a[1] / c, -a[2] / c)
    # attitude_from_thrust_axis (F3)
    y_c0 = (-math.sin(psi[0]), math.cos(psi[0]), 0.0)
    x = _cross(y_c0, z_b)
    nx = math.sqrt(_dot(x, x))
    if not nx > 1e-9:
        return bad
    x_b = (x[0] / nx, x[1] / nx, x[2] / nx)
    y_b = _cross(z_b, x_b)
    ps, dps, ddps = psi[0], psi[1], psi[2]
    cp, sp = math.cos(ps), math.sin(ps)
    x_c, y_c = (cp, sp, 0.0), (-sp, cp, 0.0)
    dc = -_dot(z_b, jerk)
    wx = _dot(y_b, jerk) / c
    wy = -_dot(x_b, jerk) / c
    xbxc, zbyc, ybyc = _dot(x_b, x_c), _dot(z_b, y_c), _dot(y_b, y_c)
    wz = (dps * xbxc + wy * zbyc) / ybyc
    ddc = -_dot(z_b, snap) + c * (wx * wx + wy * wy)
    dwx = (_dot(y_b, snap) - 2.0 * dc * wx) / c + wy * wz
    dwy = (-_dot(x_b, snap) - 2.0 * dc * wy) / c - wx * wz
    xbyc, ybxc, zbxc = _dot(x_b, y_c), _dot(y_b, x_c), _dot(z_b, x_c)
    dxb_xc = wz * ybxc - wy * zbxc
    dyb_yc = -wz * xbyc + wx * zbyc
    dzb_yc = wy * xbyc - wx * ybyc
    dwz = (ddps * xbxc + dps * (dxb_xc + dps * xbyc) + dwy * zbyc
           + wy * (dzb_yc - dps * zbxc) - wz * (dyb_yc - dps * ybxc)) / ybyc
    rot = (x_b[0], y_b[0], z_b[0], x_b[1], y_b[1], z_b[1], x_b[2], y_b[2], z_b[2])
    # euler_from_rotation
    r6 = rot[6] if rot[6] < 1.0 else 1.0  # max(-1.0, min(1.0, r6)), NaN included
    r6c = r6 if r6 > -1.0 else -1.0
    eta = (math.atan2(rot[7], rot[8]), -math.asin(r6c), math.atan2(rot[3], rot[0]))
    w, dw = (wx, wy, wz), (dwx, dwy, dwz)
    deta, ddeta = euler_rates(eta, w, dw)
    return (True, -m * c, -m * dc, -m * ddc, rot, eta, w, dw, deta, ddeta)


_dot = jit.njit(_dot, inline="always")
_cross = jit.njit(_cross, inline="always")
euler_rates = jit.njit(euler_rates, inline="always")
flat_state = jit.njit(flat_state, inline="always")
