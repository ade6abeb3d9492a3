"""The model's RK4 step and derivative stage compiled with numba, bit for bit :mod:`sitl.model`.

:func:`sitl.model._stage` and :func:`sitl.model._rk4` are the reference: plain Python floats,
one function per equation of the paper. This module is the same arithmetic, expression by
expression in the reference's order (no fastmath, so no reassociation and no fused multiply-add),
written as one function numba compiles: a 1 kHz step costs a few microseconds instead of ~25.
``tests/test_model_kernel.py`` holds the two equal with ``==`` on every float, over drawn states,
commands, loads and winds, with and without rotor lag, and over a whole flight.

What stays in Python: the per-step preparation (:func:`sitl.model._prepare`: the clipped command,
Eq. 5 and Eq. 10, the downwash and its drag, memoised per command), ground contact
(:mod:`sitl.ground`) and the launch phases. The kernel takes that preparation and the vehicle's
constants as tuples of floats and returns the next state as a tuple; :func:`stage` and
:func:`rk4` are the thin Python entries. ``available()`` is False when numba cannot be imported;
:mod:`sitl.model` then steps with the reference itself.
"""

from __future__ import annotations

import math

from glmav import jit

_ZERO3 = (0.0, 0.0, 0.0)
_ZERO_COLS = (_ZERO3, _ZERO3, _ZERO3, _ZERO3)


def available() -> bool:
    return jit.available()


def _derivative(x, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                wind, has_w):
    """``sitl.model._stage`` (Eq. 1, Eq. 3 in quaternion form, forces Eq. 5-9, moments Eq. 10-11)
    with its prepared inputs unpacked; ``k`` = the constants of :func:`constants`."""
    kx, ky, kz, dk, mg, im, ex, ey, ez, ijx, ijy, ijz, itau = k
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wp, wq, wr = x[10], x[11], x[12]
    if lag:
        o1, o2 = x[13], x[14]
        w1, w2 = o1 * o1, o2 * o2
        a1, a2, b1, b2 = cols
        tx = a1[0] * w1 + a2[0] * w2
        ty = a1[1] * w1 + a2[1] * w2
        tz = a1[2] * w1 + a2[2] * w2
        gl = (b1[0] * w1 + b2[0] * w2) + m_ext[0]
        gm = (b1[1] * w1 + b2[1] * w2) + m_ext[1]
        gn = (b1[2] * w1 + b2[2] * w2) + m_ext[2]
        vrx = vry = vrz = 0.0
        if dk:
            vrz = math.sqrt(abs(tz) * dk)
        n = math.sqrt(vrx * vrx + vry * vry + vrz * vrz)
        fwrx, fwry, fwrz = kx * vrx * n, ky * vry * n, kz * vrz * n
        do1 = (cmd1 - o1) * itau
        do2 = (cmd2 - o2) * itau
    else:
        tx, ty, tz = thrust
        gl, gm, gn = gamma
        vrx, vry, vrz = v_r
        fwrx, fwry, fwrz = f_wr
        do1 = do2 = 0.0
    # glmav.frames.quat_rotation_rows
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
    xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
    wx_, wy_, wz_ = s * qw * qx, s * qw * qy, s * qw * qz
    r00, r01, r02 = 1.0 - yy - zz, xy - wz_, xz + wy_
    r10, r11, r12 = xy + wz_, 1.0 - xx - zz, yz - wx_
    r20, r21, r22 = xz - wy_, yz + wx_, 1.0 - xx - yy
    vbx = r00 * vx + r10 * vy + r20 * vz
    vby = r01 * vx + r11 * vy + r21 * vz
    vbz = r02 * vx + r12 * vy + r22 * vz
    if has_w:
        nx, ny, nz = wind
        vwx = r00 * nx + r10 * ny + r20 * nz
        vwy = r01 * nx + r11 * ny + r21 * nz
        vwz = r02 * nx + r12 * ny + r22 * nz
    else:
        vwx = vwy = vwz = 0.0
    # air velocity (Eq. 6) and drag (Eq. 7)
    ax = vrx - vbx + vwx
    ay = vry - vby + vwy
    az = vrz - vbz + vwz
    n = math.sqrt(ax * ax + ay * ay + az * az)
    fwx, fwy, fwz = kx * ax * n, ky * ay * n, kz * az * n
    if has_f:
        nx, ny, nz = f_ext
        fex = fwx - fwrx + r00 * nx + r10 * ny + r20 * nz
        fey = fwy - fwry + r01 * nx + r11 * ny + r21 * nz
        fez = fwz - fwrz + r02 * nx + r12 * ny + r22 * nz
    else:
        fex, fey, fez = fwx - fwrx, fwy - fwry, fwz - fwrz
    # gravity (Eq. 8) and the total force (Eq. 9)
    sg = 2.0 * mg / (qw * qw + qx * qx + qy * qy + qz * qz)
    fx = tx + sg * (qx * qz - qw * qy) + fex
    fy = ty + sg * (qy * qz + qw * qx) + fey
    fz = tz + (mg - sg * (qx * qx + qy * qy)) + fez
    return (
        vx, vy, vz,
        (r00 * fx + r01 * fy + r02 * fz) * im,
        (r10 * fx + r11 * fy + r12 * fz) * im,
        (r20 * fx + r21 * fy + r22 * fz) * im,
        0.5 * (-qx * wp - qy * wq - qz * wr),
        0.5 * (qw * wp + qy * wr - qz * wq),
        0.5 * (qw * wq - qx * wr + qz * wp),
        0.5 * (qw * wr + qx * wq - qy * wp),
        ex * wq * wr + gl * ijx,
        ey * wr * wp + gm * ijy,
        ez * wp * wq + gn * ijz,
        do1, do2,
    )


def _rk4(x, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f, wind,
         has_w, dt):
    """``sitl.model._rk4``: the four stages, the weighted sum, the quaternion renormalised, and
    without rotor lag the rotor entries set to the clipped command."""
    h = 0.5 * dt
    k1 = _derivative(x, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                     wind, has_w)
    x2 = (x[0] + h * k1[0], x[1] + h * k1[1], x[2] + h * k1[2], x[3] + h * k1[3],
          x[4] + h * k1[4], x[5] + h * k1[5], x[6] + h * k1[6], x[7] + h * k1[7],
          x[8] + h * k1[8], x[9] + h * k1[9], x[10] + h * k1[10], x[11] + h * k1[11],
          x[12] + h * k1[12], x[13] + h * k1[13], x[14] + h * k1[14])
    k2 = _derivative(x2, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                     wind, has_w)
    x3 = (x[0] + h * k2[0], x[1] + h * k2[1], x[2] + h * k2[2], x[3] + h * k2[3],
          x[4] + h * k2[4], x[5] + h * k2[5], x[6] + h * k2[6], x[7] + h * k2[7],
          x[8] + h * k2[8], x[9] + h * k2[9], x[10] + h * k2[10], x[11] + h * k2[11],
          x[12] + h * k2[12], x[13] + h * k2[13], x[14] + h * k2[14])
    k3 = _derivative(x3, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                     wind, has_w)
    x4 = (x[0] + dt * k3[0], x[1] + dt * k3[1], x[2] + dt * k3[2], x[3] + dt * k3[3],
          x[4] + dt * k3[4], x[5] + dt * k3[5], x[6] + dt * k3[6], x[7] + dt * k3[7],
          x[8] + dt * k3[8], x[9] + dt * k3[9], x[10] + dt * k3[10], x[11] + dt * k3[11],
          x[12] + dt * k3[12], x[13] + dt * k3[13], x[14] + dt * k3[14])
    k4 = _derivative(x4, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                     wind, has_w)
    h = dt / 6.0
    qw = x[6] + h * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6])
    qx = x[7] + h * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7])
    qy = x[8] + h * (k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8])
    qz = x[9] + h * (k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9])
    nq = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if lag:
        o1 = x[13] + h * (k1[13] + 2.0 * (k2[13] + k3[13]) + k4[13])
        o2 = x[14] + h * (k1[14] + 2.0 * (k2[14] + k3[14]) + k4[14])
    else:
        o1, o2 = cmd1, cmd2
    return (x[0] + h * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            x[1] + h * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            x[2] + h * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            x[3] + h * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
            x[4] + h * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
            x[5] + h * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
            qw * nq, qx * nq, qy * nq, qz * nq,
            x[10] + h * (k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10]),
            x[11] + h * (k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11]),
            x[12] + h * (k1[12] + 2.0 * (k2[12] + k3[12]) + k4[12]),
            float(o1), float(o2))


_derivative = jit.njit(_derivative)
_rk4 = jit.njit(_rk4)


def constants(c) -> tuple[float, ...]:
    """The kernel's constants of a :class:`sitl.model.ModelConstants` (a tuple of floats)."""
    return (c.kx, c.ky, c.kz, c.downwash_k, c.weight, c.inv_mass, c.ex, c.ey, c.ez, c.inv_jxx,
            c.inv_jyy, c.inv_jzz, c.inv_tau)


def _args(pre: tuple) -> tuple:
    """The kernel's arguments for ``sitl.model._prepare``'s tuple ``pre`` (absent parts as
    zeros with a flag, so every call has the same types)."""
    cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, wind = pre
    if cols is None:
        return (False, cmd1, cmd2, thrust, gamma, v_r, f_wr, _ZERO_COLS, m_ext,
                _ZERO3 if f_ext is None else f_ext, f_ext is not None,
                _ZERO3 if wind is None else wind, wind is not None)
    return (True, cmd1, cmd2, _ZERO3, _ZERO3, _ZERO3, _ZERO3, cols, m_ext,
            _ZERO3 if f_ext is None else f_ext, f_ext is not None,
            _ZERO3 if wind is None else wind, wind is not None)


def stage(x: tuple, k: tuple, pre: tuple) -> tuple[float, ...]:
    """``sitl.model._stage(x, c, pre)`` compiled; ``k`` = :func:`constants` of ``c``."""
    return _derivative(x, k, *_args(pre))


def rk4(x: tuple, k: tuple, pre: tuple, dt: float) -> tuple[float, ...]:
    """``sitl.model._rk4(x, c, pre, dt)`` compiled; ``k`` = :func:`constants` of ``c``."""
    return _rk4(x, k, *_args(pre), dt)
