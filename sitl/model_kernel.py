"""The model's step compiled with numba, bit for bit :mod:`sitl.model`.

:mod:`sitl.model` is the reference: plain Python floats, one function per equation of the paper
(``_prepare`` with ``clip_command``, Eq. 5 / Eq. 10 from :mod:`glmav.rotor`, the downwash and its
drag; ``_stage``; ``_rk4``; ``specific_force_frd``). This module is the same arithmetic,
expression by expression in the reference's order (no fastmath, so no reassociation and no fused
multiply-add; ``math.sin``/``cos``/``sqrt`` are the C library's, as in CPython), compiled: a
1 kHz step costs ~2.5 us instead of ~20. ``tests/twins/test_model_kernel.py`` holds the two equal
float for float (``repr``), over drawn states, commands, loads and winds, with and without rotor
lag and downwash, on and off the ground, and over whole flights.

:func:`step` (the RK4 step of a command held with an Environment) and :func:`specific_force`
(the accelerometer's) are the Python entries (``sitl.model.compiled_step`` and
``compiled_specific_force`` call them); the vehicle's constants come as one tuple
(:func:`constants`), the state as a tuple of 15 floats. The batched world steps each of its
vehicles with the same compiled ``_step`` (``sitl.batch.rk4_step``). Ground contact
(:mod:`sitl.ground`) and the launch's ballistic phases stay in Python.
"""

from __future__ import annotations

import math

from glmav import jit

_ZERO3 = (0.0, 0.0, 0.0)
_ZERO_COLS = (_ZERO3, _ZERO3, _ZERO3, _ZERO3)


def _rotation(w, x, y, z):
    """``glmav.frames.quat_rotation_rows``: body -> NED of a (not necessarily unit) quaternion,
    row-major."""
    s = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = s * x * x, s * y * y, s * z * z
    xy, xz, yz = s * x * y, s * x * z, s * y * z
    wx, wy, wz = s * w * x, s * w * y, s * w * z
    return (1.0 - yy - zz, xy - wz, xz + wy,
            xy + wz, 1.0 - xx - zz, yz - wx,
            xz - wy, yz + wx, 1.0 - xx - yy)


def _derivative(x, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                wind, has_w):
    """``sitl.model._stage`` (Eq. 1, Eq. 3 in quaternion form, forces Eq. 5-9, moments Eq. 10-11)
    with its prepared inputs unpacked; ``k`` = the constants of :func:`constants`."""
    kx, ky, kz, dk, mg, im, ex, ey, ez = k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8]
    ijx, ijy, ijz, itau = k[9], k[10], k[11], k[12]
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
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(qw, qx, qy, qz)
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


def _axpy(x, h, d):
    """The stage input x + h d, component by component (``sitl.model._rk4``'s comprehension)."""
    return (x[0] + h * d[0], x[1] + h * d[1], x[2] + h * d[2], x[3] + h * d[3],
            x[4] + h * d[4], x[5] + h * d[5], x[6] + h * d[6], x[7] + h * d[7],
            x[8] + h * d[8], x[9] + h * d[9], x[10] + h * d[10], x[11] + h * d[11],
            x[12] + h * d[12], x[13] + h * d[13], x[14] + h * d[14])


def _rk4(x, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f, wind,
         has_w, dt):
    """``sitl.model._rk4``: the four stages, the weighted sum, the quaternion renormalised, and
    without rotor lag the rotor entries set to the clipped command."""
    h = 0.5 * dt
    k1 = _derivative(x, k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f,
                     wind, has_w)
    k2 = _derivative(_axpy(x, h, k1), k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext,
                     f_ext, has_f, wind, has_w)
    k3 = _derivative(_axpy(x, h, k2), k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols, m_ext,
                     f_ext, has_f, wind, has_w)
    k4 = _derivative(_axpy(x, dt, k3), k, lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols,
                     m_ext, f_ext, has_f, wind, has_w)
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


def _rotor_sc(o1, o2, sx, cx, sy, cy, k):
    """Rotor thrust (Eq. 5) and moments (Eq. 10) in FRD: ``glmav.rotor.rotor_thrust_eq5`` and
    ``rotor_moments_eq10`` of the vehicle in ``k``, from the swashplate angles' sines and
    cosines (sx, cx of delta_cx, sy, cy of delta_cy; the callers take them, so that a batched
    loop can take them in a pass of its own)."""
    s, b, alpha, d, g1, g2 = k[14], k[16], k[15], k[17], k[18], k[19]
    w1, w2 = o1 * o1, o2 * o2
    thrust = (-b * sy * cx * w2, -b * sx * w2, s * alpha * w1 + s * b * cx * cy * w2)
    db = d * b
    return thrust, (-db * sx * w2, db * sy * cx * w2, g1 * w1 + g2 * w2)


def _drag_of(vx, vy, vz, k):
    """``sitl.model.aerodynamic_force`` (Eq. 7)."""
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    return (k[0] * vx * n, k[1] * vy * n, k[2] * vz * n)


def _clipped(o1, o2, dx, dy, k):
    """``sitl.model.clip_command``: the command within the actuator limits of ``k``."""
    lo1, hi1, lo2, hi2, dm = k[20], k[21], k[22], k[23], k[24]
    o1 = lo1 if o1 < lo1 else (hi1 if o1 > hi1 else o1)
    o2 = lo2 if o2 < lo2 else (hi2 if o2 > hi2 else o2)
    dx = -dm if dx < -dm else (dm if dx > dm else dx)
    dy = -dm if dy < -dm else (dm if dy > dm else dy)
    return o1, o2, dx, dy


def _prepared(o1, o2, dx, dy, m_ext, k):
    """``sitl.model._prepare``'s command part (``_prepare_command``: the command clipped to the
    actuator limits, Eq. 5 / Eq. 10, downwash and its drag) and the total moment (Eq. 11):
    (lag, cmd1, cmd2, thrust, gamma, v_r, f_wr, cols)."""
    o1, o2, dx, dy = _clipped(o1, o2, dx, dy, k)
    return _prepared_sc(o1, o2, math.sin(dx), math.cos(dx), math.sin(dy), math.cos(dy), m_ext,
                        k, k[25] > 0.0)


def _prepared_sc(o1, o2, sx, cx, sy, cy, m_ext, k, lag):
    """:func:`_prepared` of the clipped command with its angles' sines and cosines, ``lag``
    the vehicle's ``k[25] > 0`` (a batched loop passes it as a constant of the loop)."""
    if lag:  # rotor lag: Eq. 5 / Eq. 10 on unit squared speeds, scaled in each stage
        a1, b1 = _rotor_sc(1.0, 0.0, sx, cx, sy, cy, k)
        a2, b2 = _rotor_sc(0.0, 1.0, sx, cx, sy, cy, k)
        return True, o1, o2, _ZERO3, _ZERO3, _ZERO3, _ZERO3, (a1, a2, b1, b2)
    thrust, tau = _rotor_sc(o1, o2, sx, cx, sy, cy, k)
    vz = math.sqrt(abs(thrust[2]) * k[3]) if k[3] else 0.0
    v_r = (0.0, 0.0, vz)
    gamma = (tau[0] + m_ext[0], tau[1] + m_ext[1], tau[2] + m_ext[2])
    return False, o1, o2, thrust, gamma, v_r, _drag_of(0.0, 0.0, vz, k), _ZERO_COLS


def _step(x, k, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w, dt):
    """``sitl.model._rk4(x, c, sitl.model._prepare(u, c, env), dt)``."""
    lag, c1, c2, thrust, gamma, v_r, f_wr, cols = _prepared(o1, o2, dx, dy, m_ext, k)
    return _rk4(x, k, lag, c1, c2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext, has_f, wind,
                has_w, dt)


def _step_outlined(x, k, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w, dt):
    """:func:`_step` compiled as a function of its own (``_step`` is inlined into its compiled
    callers): what ``SimCore.step`` calls, and the fused lockstep step
    (``sitl.lockstep_kernel``) with the same argument types, so that the two share one
    compile."""
    return _step(x, k, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w, dt)


def _specific_force(x, k, o1, o2, dx, dy, m_ext, f_ext, has_f, wind, has_w, on_ground):
    """``sitl.model.specific_force_frd``'s reference body: R^T (a - g e3), or -g R^T e3 on the
    ground."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(x[6], x[7], x[8], x[9])
    if on_ground:
        ax = ay = az = 0.0
    else:
        lag, c1, c2, thrust, gamma, v_r, f_wr, cols = _prepared(o1, o2, dx, dy, m_ext, k)
        xdot = _derivative(x, k, lag, c1, c2, thrust, gamma, v_r, f_wr, cols, m_ext, f_ext,
                           has_f, wind, has_w)
        ax, ay, az = xdot[3], xdot[4], xdot[5]
    az -= k[13]
    return (r00 * ax + r10 * ay + r20 * az, r01 * ax + r11 * ay + r21 * az,
            r02 * ax + r12 * ay + r22 * az)


_rotation = jit.njit(_rotation, inline="always")
_derivative = jit.njit(_derivative, inline="always")
_axpy = jit.njit(_axpy, inline="always")
_rk4 = jit.njit(_rk4, inline="always")
_drag_of = jit.njit(_drag_of, inline="always")
_rotor_sc = jit.njit(_rotor_sc, inline="always")
_clipped = jit.njit(_clipped, inline="always")
_prepared_sc = jit.njit(_prepared_sc, inline="always")
_prepared = jit.njit(_prepared, inline="always")
_step = jit.njit(_step, inline="always")
step_outlined = jit.njit(_step_outlined)
_specific_force = jit.njit(_specific_force)


def constants(c) -> tuple[float, ...]:
    """The kernel's constants of a :class:`sitl.model.ModelConstants` (a tuple of floats)."""
    p = c.params
    return (c.kx, c.ky, c.kz, c.downwash_k, c.weight, c.inv_mass, c.ex, c.ey, c.ez, c.inv_jxx,
            c.inv_jyy, c.inv_jzz, c.inv_tau, c.g, p.sigma_efficiency, p.alpha_N_s2_per_rad2,
            p.beta_N_s2_per_rad2, p.rotor2_offset_d_m, p.gamma1_Nm_s2_per_rad2,
            p.gamma2_Nm_s2_per_rad2, c.o1_min, c.o1_max, c.o2_min, c.o2_max, c.delta_max,
            c.tau_s)


def _env(env) -> tuple:
    f, w = env.force_ned, env.wind_ned
    has_f, has_w = any(f), any(w)  # sitl.model._prepare: an all-zero load or wind is absent
    return (env.moment_frd, f if has_f else _ZERO3, has_f, w if has_w else _ZERO3, has_w)


def step(x: tuple, k: tuple, u, env, dt: float) -> tuple[float, ...]:
    """``sitl.model._rk4(x, c, _prepare(u, c, env), dt)`` compiled; ``k`` = :func:`constants`
    of ``c``, ``u`` the actuator command, ``env`` the step's Environment."""
    o1, o2, dx, dy = u
    return step_outlined(x, k, float(o1), float(o2), float(dx), float(dy), *_env(env), dt)


def specific_force(x: tuple, k: tuple, u, env, on_ground: bool) -> tuple[float, float, float]:
    """``sitl.model.specific_force_frd``'s reference compiled (``k`` as for :func:`step`)."""
    o1, o2, dx, dy = u
    return _specific_force(x, k, float(o1), float(o2), float(dx), float(dy), *_env(env),
                           bool(on_ground))
