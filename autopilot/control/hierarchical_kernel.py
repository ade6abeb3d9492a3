"""``HierarchicalLaw.update`` compiled with numba: the LESO- and FTDO-hierarchical laws' one
compiled form, :func:`update`, which the scalar law runs and :func:`batch_update` (the batched
law, :mod:`autopilot.control.batch_law`) calls for each run.

:func:`update` is :meth:`autopilot.control.hierarchical.HierarchicalLaw.update_reference`
(outer loop, thrust vector, desired attitude, the flatness feedforward or none, inner loop, the
exact allocation, the known dynamics and one estimator step) for one vehicle in registers,
expression by expression in the order of the Python code, without fastmath, so that its floats
are the same bits (``tests/twins/test_hierarchical_kernel.py``). The estimator is chosen by the
gains row (:data:`GAIN_FIELDS` ``estimator``): the LESO's two zero-order-hold chains
(:class:`autopilot.control.observer.ZohObserver`, rows summed in its order) or the FTDO's six
Levant steps (:func:`autopilot.control.levant.levant_step`: ``abs(e) ** (2/3)`` is the C
library's ``pow``, the one CPython's float power calls for a finite positive base, and
``math.copysign`` is exact). The flatness feedforward is
:func:`autopilot.control.flatness_kernel.flat_state`, the allocation
:func:`autopilot.control.controller_kernel._allocate`. Sines and cosines of the measured angles,
which the Python code evaluates once per helper, are evaluated once here: the same function of
the same float, the same bits. Python's ``min``/``max`` are ``controller_kernel._pymin``/``_pymax``.

Where the Python code raises (``math.sin``/``cos``/``tan``/``fmod`` of an infinite angle, the
flatness map's ValueError) :func:`update` returns ``ok = False``; the scalar law then runs the
reference, which raises with its message. A division by zero raises ZeroDivisionError in both.

The estimator state is always 18 floats here: the FTDO's 18, or the LESO's 15 and three zeros.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from autopilot.control import controller_kernel, flatness_kernel
from glmav import angle_kernel, jit

#: vehicle_row layout: controller_kernel.VEHICLE_FIELDS (the allocation reads 9..20), then the
#: law's minimum vertical thrust thrust_min_ratio m g (N)
VEHICLE_FIELDS = controller_kernel.VEHICLE_FIELDS + ("fz_min",)
#: gains_row layout, then the estimator's constants (:data:`ESTIMATOR_FIELDS`)
GAIN_FIELDS = ("estimator", "flatness", "k1", "k2", "ka", "kr", "kya", "kyr", "tan_tiltmax")
_NG = len(GAIN_FIELDS)
#: the estimators the kernel has (the ``kernel_form`` of the estimator classes) and their
#: constants after the gains: the LESO's position then rate ZohObserver coefficients (``_k``,
#: 15 + 8), the FTDO's (k2, k1, k0) on v, on w, and dt (7)
ESTIMATOR_FORMS = ("leso", "ftdo")
ESTIMATOR_FIELDS = {"leso": 23, "ftdo": 7}
#: the longest gains row (the LESO's)
GAINS_LEN = _NG + max(ESTIMATOR_FIELDS.values())
#: the state vector's length per form
STATE_SIZE = {"leso": 15, "ftdo": 18}


def why_not(gains, estimator) -> str | None:
    """None when :func:`update` implements this law (exact allocation, an estimator of
    :data:`ESTIMATOR_FORMS`), else the reason it does not."""
    if gains.allocation != "exact":
        return "the compiled update covers the exact allocation only"
    if getattr(estimator, "kernel_form", None) not in ESTIMATOR_FORMS:
        return f"the estimator {type(estimator).__name__} has no compiled form"
    if gains.feedforward not in ("flatness", "none"):
        return f"feedforward {gains.feedforward!r} has no compiled form"
    return None


def vehicle_row(allocator, m: float, g: float, j: tuple, fz_min: float) -> np.ndarray:
    """The constants of one nominal vehicle (:data:`VEHICLE_FIELDS`): the allocator's and the
    law's own floats (det_hover, unused here, is 0)."""
    head = controller_kernel.vehicle_row(allocator, m, g, j, 0.0)
    return np.concatenate([head, np.array([fz_min], dtype=np.float64)])


def gains_row(gains, estimator) -> np.ndarray:
    """The shared constants (:data:`GAIN_FIELDS`, ``tan(tiltmax)`` as the Python
    ``thrust_vector`` computes it) and the estimator's (:data:`ESTIMATOR_FIELDS`)."""
    g = gains
    form = estimator.kernel_form
    head = [float(ESTIMATOR_FORMS.index(form)), float(g.feedforward == "flatness"),
            g.k1_per_s2, g.k2_per_s, g.katt_per_s2, g.krate_per_s, g.kyaw_per_s2,
            g.kyawrate_per_s, math.tan(g.tiltmax_rad)]
    block = tuple(float(x) for x in estimator.kernel_constants())
    if len(block) != ESTIMATOR_FIELDS[form]:
        raise ValueError(f"{form} estimator: {len(block)} kernel constants, expected "
                         f"{ESTIMATOR_FIELDS[form]}")
    return np.array(head + list(block), dtype=np.float64)


def _levant(z0, z1, z2, y, u, k2, k1, k0, dt):
    """``levant.levant_step``; the sign of e2 as the float the Python int product gives."""
    e0 = z0 - y
    nu0 = z1 - k2 * math.copysign(abs(e0) ** (2.0 / 3.0), e0)
    e1 = z1 - nu0
    nu1 = z2 - k1 * math.copysign(math.sqrt(abs(e1)), e1)
    e2 = z2 - nu1
    sg = (1.0 if e2 > 0.0 else 0.0) - (1.0 if e2 < 0.0 else 0.0)
    return (z0 + dt * (nu0 + u) + 0.5 * dt * dt * z2, z1 + dt * nu1, z2 - dt * k0 * sg)


def _zoh3(gk, o, x0, x1, x2, y, c):
    """``ZohObserver._step3`` on one axis, its coefficients at gk[o:o + 15]."""
    return (gk[o] * y + gk[o + 1] * c + gk[o + 2] * x0 + gk[o + 3] * x1 + gk[o + 4] * x2,
            gk[o + 5] * y + gk[o + 6] * c + gk[o + 7] * x0 + gk[o + 8] * x1 + gk[o + 9] * x2,
            gk[o + 10] * y + gk[o + 11] * c + gk[o + 12] * x0 + gk[o + 13] * x1
            + gk[o + 14] * x2)


def _zoh2(gk, o, x0, x1, y, c):
    """``ZohObserver._step2`` on one axis, its coefficients at gk[o:o + 8]."""
    return (gk[o] * y + gk[o + 1] * c + gk[o + 2] * x0 + gk[o + 3] * x1,
            gk[o + 4] * y + gk[o + 5] * c + gk[o + 6] * x0 + gk[o + 7] * x1)


def thrust_vector(accel, m, g, tan_tiltmax, fz_min):
    """``hierarchical.thrust_vector`` (T_z, desired body z axis, limited), with
    ``tan(tiltmax)`` given (the float the reference computes): every compiled law's."""
    fx, fy, fz = m * accel[0], m * accel[1], m * (accel[2] - g)
    limited = False
    if -fz < fz_min:
        fz, limited = -fz_min, True
    fh = math.sqrt(fx * fx + fy * fy)
    hmax = -fz * tan_tiltmax
    if fh > hmax:
        s = hmax / fh
        fx, fy, limited = fx * s, fy * s, True
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    return -n, (-fx / n, -fy / n, -fz / n), limited


def attitude_from_axis(b3, psi):
    """``hierarchical.attitude_from_axis``: (phi, theta) putting body z on ``b3`` at yaw psi."""
    cp, sp = math.cos(psi), math.sin(psi)
    a = cp * b3[0] + sp * b3[1]
    b = -sp * b3[0] + cp * b3[1]
    return (math.asin(controller_kernel._pymax(-1.0, controller_kernel._pymin(1.0, -b))),
            math.atan2(a, b3[2]))


def update(p, v, eta, w, est, refp, refpsi, veh, gk):
    """One ``HierarchicalLaw.update`` (module doc). ``est``: the estimator state, 18 floats.
    Returns (ok, command, achieved T_z, tau, achieved (L, M, N), v - p_d', w_z - psi_d',
    new estimator state (18 floats), saturation flags)."""
    z3 = (0.0, 0.0, 0.0)
    m, g, jx, jy, jz, fz_min = veh[0], veh[1], veh[2], veh[3], veh[4], veh[21]
    ftdo, flat = gk[0] != 0.0, gk[1] != 0.0
    k1, k2, ka, kr, kya, kyr, tant = gk[2], gk[3], gk[4], gk[5], gk[6], gk[7], gk[8]
    phi, theta, psi = eta[0], eta[1], eta[2]
    psid = refpsi[0]
    wrap_arg = psi - psid + math.pi
    if (math.isinf(phi) or math.isinf(theta) or math.isinf(psi) or math.isinf(psid)
            or math.isinf(wrap_arg)):
        # Python's math.sin / cos / tan / fmod raise ValueError here: the caller runs Python
        return (False, (0.0, 0.0, 0.0, 0.0), 0.0, z3, z3, z3, 0.0, (0.0,) * 18,
                (False, False, False, False))
    # the estimator's (d_p-hat, d_w-hat)
    if ftdo:
        dpx, dpy, dpz, dwx, dwy, dwz = est[1], est[4], est[7], est[10], est[13], est[16]
    else:
        dpx, dpy, dpz, dwx, dwy, dwz = est[2], est[5], est[8], est[10], est[12], est[14]
    # outer_loop_accel
    pd0, pd1, pd2 = refp[0], refp[1], refp[2]
    mu = (pd2[0] - k1 * (p[0] - pd0[0]) - k2 * (v[0] - pd1[0]) - dpx,
          pd2[1] - k1 * (p[1] - pd0[1]) - k2 * (v[1] - pd1[1]) - dpy,
          pd2[2] - k1 * (p[2] - pd0[2]) - k2 * (v[2] - pd1[2]) - dpz)
    tz, b3, limited = thrust_vector(mu, m, g, tant, fz_min)
    b30, b31, b32 = b3
    phi_d, theta_d = attitude_from_axis(b3, psid)
    # inner_loop_moments (sin / cos of phi, theta shared with the helpers it calls)
    sf, cf, ct = math.sin(phi), math.cos(phi), math.cos(theta)
    st = math.sin(theta)
    wx, wy, wz = w[0], w[1], w[2]
    dphi = wx + (sf * wy + cf * wz) * math.tan(theta)
    dth = cf * wy - sf * wz
    dpsi = (sf * wy + cf * wz) / ct
    a_ = angle_kernel.fmod_two_pi(wrap_arg)  # wrap_pi; exact, as math.fmod
    if a_ <= 0.0:
        a_ += 2.0 * math.pi
    epsi = a_ - math.pi
    if flat:
        if limited:  # the limited thrust vector has no known derivatives: yaw only
            de_d = (0.0, 0.0, refpsi[1])
            dde_d = (0.0, 0.0, refpsi[2])
        else:
            fs = flatness_kernel.flat_state(mu, refp[3], refp[4], refpsi, m, g)
            if not fs[0]:  # Python's flat_state raises ValueError: the caller runs Python
                return (False, (0.0, 0.0, 0.0, 0.0), 0.0, z3, z3, z3, 0.0, (0.0,) * 18,
                        (False, False, False, False))
            de_d, dde_d = fs[8], fs[9]
        dd0 = dde_d[0] - ka * (phi - phi_d) - kr * (dphi - de_d[0])
        dd1 = dde_d[1] - ka * (theta - theta_d) - kr * (dth - de_d[1])
        dd2 = dde_d[2] - kya * epsi - kyr * (dpsi - de_d[2])
        # body_rates_from_euler_rates + euler_rate_map_dot
        a00 = dd0 - st * dd2
        a01 = cf * dd1 + sf * ct * dd2
        a02 = -sf * dd1 + cf * ct * dd2
        a10 = -ct * dth * dpsi
        a11 = -sf * dphi * dth + (cf * ct * dphi - sf * st * dth) * dpsi
        a12 = -cf * dphi * dth - (sf * ct * dphi + cf * st * dth) * dpsi
        ax, ay, az = a00 + a10, a01 + a11, a02 + a12
    else:
        dd0 = -ka * (phi - phi_d) - kr * dphi
        dd1 = -ka * (theta - theta_d) - kr * dth
        dd2 = refpsi[2] - kya * epsi - kyr * (dpsi - refpsi[1])
        ax = dd0 - st * dd2
        ay = cf * dd1 + sf * ct * dd2
        az = -sf * dd1 + cf * ct * dd2
    # gyroscopic
    gx, gy, gz = (jz - jy) * wy * wz, (jx - jz) * wz * wx, (jy - jx) * wx * wy
    tau = (jx * (ax - dwx) + gx, jy * (ay - dwy) + gy, jz * (az - dwz) + gz)
    cmd, ach, sat = controller_kernel._allocate(tz, tau[0], tau[1], tau[2], veh)
    tz_a, el, em, en = ach[0], ach[1], ach[2], ach[3]
    # rotation_rows (its third column), the known dynamics
    cps, sps = math.cos(psi), math.sin(psi)
    r2 = cf * st * cps + sf * sps
    r5 = cf * st * sps - sf * cps
    r8 = cf * ct
    k = tz_a / m
    acc = (k * r2, k * r5, k * r8 + g)
    alpha = ((el - gx) / jx, (em - gy) / jy, (en - gz) / jz)
    o = _NG
    if ftdo:
        a2, a1, a0, c2, c1, c0, dt = (gk[o], gk[o + 1], gk[o + 2], gk[o + 3], gk[o + 4],
                                      gk[o + 5], gk[o + 6])
        s0 = _levant(est[0], est[1], est[2], v[0], acc[0], a2, a1, a0, dt)
        s1 = _levant(est[3], est[4], est[5], v[1], acc[1], a2, a1, a0, dt)
        s2 = _levant(est[6], est[7], est[8], v[2], acc[2], a2, a1, a0, dt)
        s3 = _levant(est[9], est[10], est[11], wx, alpha[0], c2, c1, c0, dt)
        s4 = _levant(est[12], est[13], est[14], wy, alpha[1], c2, c1, c0, dt)
        s5 = _levant(est[15], est[16], est[17], wz, alpha[2], c2, c1, c0, dt)
        new = (s0[0], s0[1], s0[2], s1[0], s1[1], s1[2], s2[0], s2[1], s2[2],
               s3[0], s3[1], s3[2], s4[0], s4[1], s4[2], s5[0], s5[1], s5[2])
    else:
        q0 = _zoh3(gk, o, est[0], est[1], est[2], p[0], acc[0])
        q1 = _zoh3(gk, o, est[3], est[4], est[5], p[1], acc[1])
        q2 = _zoh3(gk, o, est[6], est[7], est[8], p[2], acc[2])
        u0 = _zoh2(gk, o + 15, est[9], est[10], wx, alpha[0])
        u1 = _zoh2(gk, o + 15, est[11], est[12], wy, alpha[1])
        u2 = _zoh2(gk, o + 15, est[13], est[14], wz, alpha[2])
        new = (q0[0], q0[1], q0[2], q1[0], q1[1], q1[2], q2[0], q2[1], q2[2],
               u0[0], u0[1], u1[0], u1[1], u2[0], u2[1], 0.0, 0.0, 0.0)
    ev = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
    return (True, cmd, tz_a, tau, (el, em, en), ev, wz - refpsi[1], new, sat)


def batch_update(p, v, eta, w, x, refp, refpsi, veh, gk, new_x, cmd, tz, sat, sing):
    """:func:`update` for every run (columns of the measurement and state arrays, rows of
    ``veh``; the reference, (5, 3) and (3,) arrays, and the gains shared): writes ``new_x``,
    ``cmd``, ``tz``, ``sat`` (any allocation limit) and ``sing`` (False: the law has no guard);
    returns -1, or the first run the kernel cannot take (its scalar law raises). A parallel loop
    of :func:`_run` (batch_law's contract); the flags are scanned after it."""
    nr = p.shape[1]
    ok = np.empty(nr, dtype=np.bool_)
    span = jit.SPAN_RUNS
    for s in prange((nr + span - 1) // span):
        _run_span(s * span, min(nr, (s + 1) * span), p, v, eta, w, x, refp, refpsi, veh, gk,
                  new_x, cmd, tz, sat, sing, ok)
    for i in range(nr):
        if not ok[i]:
            return i
    return -1


def _gains_tuple(gk):
    """The gains row as a tuple of :data:`GAINS_LEN` floats, zeros past its end (a tuple the
    inlined update holds in registers)."""
    g = np.zeros(GAINS_LEN)
    g[:gk.shape[0]] = gk
    return (g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8], g[9], g[10], g[11], g[12], g[13],
            g[14], g[15], g[16], g[17], g[18], g[19], g[20], g[21], g[22], g[23], g[24], g[25],
            g[26], g[27], g[28], g[29], g[30], g[31])


def _run_span(lo, hi, p, v, eta, w, x, rp, rpsi, veh, gk, new_x, cmd, tz, sat, sing, ok):
    """Runs ``lo`` to ``hi`` - 1 of :func:`batch_update`, each reading and writing its own
    column only (the LESO's 15 states padded to 18). The shared rows are made tuples once a
    span and each run's vehicle row a tuple: an array handed to the inlined update would have
    its reference count raised and dropped (atomic instructions) at every run."""
    ns = x.shape[0]
    refp = controller_kernel.reference_tuples(rp)
    rps = (rpsi[0], rpsi[1], rpsi[2])
    gt = _gains_tuple(gk)
    for i in range(lo, hi):
        if ns == 18:
            est = (x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i], x[6, i], x[7, i],
                   x[8, i], x[9, i], x[10, i], x[11, i], x[12, i], x[13, i], x[14, i],
                   x[15, i], x[16, i], x[17, i])
        else:
            est = (x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i], x[6, i], x[7, i],
                   x[8, i], x[9, i], x[10, i], x[11, i], x[12, i], x[13, i], x[14, i],
                   0.0, 0.0, 0.0)
        vrow = (veh[i, 0], veh[i, 1], veh[i, 2], veh[i, 3], veh[i, 4], veh[i, 5], veh[i, 6],
                veh[i, 7], veh[i, 8], veh[i, 9], veh[i, 10], veh[i, 11], veh[i, 12], veh[i, 13],
                veh[i, 14], veh[i, 15], veh[i, 16], veh[i, 17], veh[i, 18], veh[i, 19], veh[i, 20],
                veh[i, 21])
        res = update((p[0, i], p[1, i], p[2, i]), (v[0, i], v[1, i], v[2, i]),
                     (eta[0, i], eta[1, i], eta[2, i]), (w[0, i], w[1, i], w[2, i]), est,
                     refp, rps, vrow, gt)
        ok[i] = res[0]
        c, st, new = res[1], res[8], res[7]
        cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = c[0], c[1], c[2], c[3]
        tz[i] = res[2]
        sat[i] = st[0] or st[1] or st[2] or st[3]
        sing[i] = False
        for k in range(ns):
            new_x[k, i] = new[k]


_levant = jit.njit(_levant, inline="always")
thrust_vector = jit.njit(thrust_vector, inline="always")
attitude_from_axis = jit.njit(attitude_from_axis, inline="always")
_zoh3 = jit.njit(_zoh3, inline="always")
_zoh2 = jit.njit(_zoh2, inline="always")
update = jit.njit(update, inline="always")
_gains_tuple = jit.njit(_gains_tuple, inline="always")
_run_span = jit.njit(_run_span)
batch_update = jit.batch_loop(batch_update)
