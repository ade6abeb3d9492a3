"""``PidLaw.update`` compiled with numba: the cascaded PID's one compiled form, :func:`update`,
which the scalar law runs (:meth:`autopilot.control.pid.PidLaw.update`) and :func:`batch_update`
calls for each run of a batch (:class:`autopilot.control.batch_law.KernelBatchLaw`).

:func:`update` is ``PidLaw.update_reference`` (:mod:`autopilot.control.pid`, which stays the
reference) written for one vehicle in registers, expression by expression in the order of the
Python code, without fastmath, so that its floats are the same bits
(``tests/twins/test_pid_kernel.py`` holds it to the reference with exact equality,
``tests/twins/test_batch_pid.py`` the batch to the scalar law run by run). It inlines
``hierarchical.thrust_vector``, ``attitude_from_axis``, ``body_rates_from_euler_rates``,
``glmav.frames.rotation_rows`` and ``wrap_pi`` (``np.fmod``: exact, as ``math.fmod``),
``se3.still_air_drag_ned`` and calls the compiled flatness map
(:func:`autopilot.control.flatness_kernel.flat_state`) and the compiled exact allocation
(:func:`autopilot.control.controller_kernel._allocate`). Python's ``min``/``max`` are spelt
:func:`~autopilot.control.controller_kernel._pymin` / ``_pymax``.

Where the Python code raises (``math.sin``/``cos``/``fmod`` of an infinite angle; the flatness
map's ValueError) :func:`update` returns ``ok = False`` and the scalar law runs the reference,
which raises with its message; a division by zero raises ZeroDivisionError in both.

Rows: the vehicle row is :func:`autopilot.control.controller_kernel.vehicle_row` (21 fields,
the allocation's at 9..20) followed by :data:`VEHICLE_EXTRA`; the gains row is
:data:`GAIN_FIELDS`; the state vector :data:`STATE_FIELDS` (``PidState`` flattened).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from autopilot.control import controller_kernel as ck
from autopilot.control import flatness_kernel as fk
from autopilot.control import hierarchical_kernel as hk
from glmav import angle_kernel, jit

#: appended to controller_kernel.vehicle_row: min thrust (N), the drag constants of
#: se3.still_air_drag_ned (rho/2 S C per body axis) and its downwash speed V_r at hover thrust
VEHICLE_EXTRA = ("fz_min", "kdx", "kdy", "kdz", "v_r")
GAIN_FIELDS = ("kp", "kvp", "kvd", "vmax", "vlim", "kvi", "engage", "ka", "ky", "rmax", "ymax",
               "rp", "rd", "yp", "rlim", "kri", "kyi", "lp", "dt", "tiltmax", "flat", "drag")
STATE_FIELDS = ("vi0", "vi1", "vi2", "ri0", "ri1", "ri2", "vp0", "vp1", "vp2", "af0", "af1",
                "af2", "wp0", "wp1", "wp2", "dwf0", "dwf1", "dwf2", "hold")
NV = 21 + len(VEHICLE_EXTRA)
NG = len(GAIN_FIELDS)
NS = len(STATE_FIELDS)


def _clamp(x, lim):
    """``pid._clamp``."""
    return lim if x > lim else (-lim if x < -lim else x)


def update(p, v, eta, w, x, refp, refpsi, veh, gk):
    """One ``PidLaw.update`` (module doc); ``x`` the state vector (:data:`STATE_FIELDS`).
    Returns (ok, command, achieved (T_z, L, M, N), saturation (thrust, yaw, omega, delta),
    tau, e_v, e_w_z, new vel_int, new rate_int, new v_prev, acc_f, w_prev, dw_f, hold)."""
    z3 = (0.0, 0.0, 0.0)
    m, g, jx, jy, jz = veh[0], veh[1], veh[2], veh[3], veh[4]
    fz_min, kdx, kdy, kdz, v_r = veh[21], veh[22], veh[23], veh[24], veh[25]
    kp, kvp, kvd, vmax, vlim, kvi, engage = gk[0], gk[1], gk[2], gk[3], gk[4], gk[5], gk[6]
    ka, ky, rmax, ymax, rp, rd, yp = gk[7], gk[8], gk[9], gk[10], gk[11], gk[12], gk[13]
    rlim, kri, kyi, lp, dt, tiltmax = gk[14], gk[15], gk[16], gk[17], gk[18], gk[19]
    flat, drag = gk[20] != 0.0, gk[21] != 0.0
    bad = (False, (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (False, False, False, False), z3,
           z3, 0.0, z3, z3, z3, z3, z3, z3, 0.0)
    pd0, pd1, pd2 = refp[0], refp[1], refp[2]
    psi_ref0 = refpsi[0]
    wrap_arg = psi_ref0 - eta[2] + math.pi
    if math.isinf(eta[0]) or math.isinf(eta[1]) or math.isinf(psi_ref0) \
            or math.isinf(wrap_arg) or (drag and math.isinf(eta[2])):
        return bad  # math.sin / cos / fmod raise ValueError in the reference
    inv_dt = 1.0 / dt
    if flat:
        vr0, vr1, vr2 = v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2]
    else:
        vr0, vr1, vr2 = v[0], v[1], v[2]
    af0 = x[9] + lp * ((vr0 - x[6]) * inv_dt - x[9])
    af1 = x[10] + lp * ((vr1 - x[7]) * inv_dt - x[10])
    af2 = x[11] + lp * ((vr2 - x[8]) * inv_dt - x[11])
    ev0 = pd1[0] + _clamp(kp * (pd0[0] - p[0]), vmax) - v[0]
    ev1 = pd1[1] + _clamp(kp * (pd0[1] - p[1]), vmax) - v[1]
    ev2 = pd1[2] + _clamp(kp * (pd0[2] - p[2]), vmax) - v[2]
    vi0, vi1, vi2 = x[0], x[1], x[2]
    if drag:
        # rotation_rows
        cf, sf = math.cos(eta[0]), math.sin(eta[0])
        ct, st = math.cos(eta[1]), math.sin(eta[1])
        cps, sps = math.cos(eta[2]), math.sin(eta[2])
        r0, r1, r2 = ct * cps, sf * st * cps - cf * sps, cf * st * cps + sf * sps
        r3, r4, r5 = ct * sps, sf * st * sps + cf * cps, cf * st * sps - sf * cps
        r6, r7, r8 = -st, sf * ct, cf * ct
        # still_air_drag_ned at p_d'
        ax = -(r0 * pd1[0] + r3 * pd1[1] + r6 * pd1[2])
        ay = -(r1 * pd1[0] + r4 * pd1[1] + r7 * pd1[2])
        az = v_r - (r2 * pd1[0] + r5 * pd1[1] + r8 * pd1[2])
        nn = (ax * ax + ay * ay + az * az) ** 0.5
        bx, by, bz = kdx * ax * nn, kdy * ay * nn, kdz * (az * nn - v_r * v_r)
        dr0 = r0 * bx + r1 * by + r2 * bz
        dr1 = r3 * bx + r4 * by + r5 * bz
        dr2 = r6 * bx + r7 * by + r8 * bz
        a0 = pd2[0] + kvp * ev0 + vi0 - kvd * af0 - dr0 / m
        a1 = pd2[1] + kvp * ev1 + vi1 - kvd * af1 - dr1 / m
        a2 = pd2[2] + kvp * ev2 + vi2 - kvd * af2 - dr2 / m
    else:
        a0 = pd2[0] + kvp * ev0 + vi0 - kvd * af0
        a1 = pd2[1] + kvp * ev1 + vi1 - kvd * af1
        a2 = pd2[2] + kvp * ev2 + vi2 - kvd * af2
    tz, b3, limited = hk.thrust_vector((a0, a1, a2), m, g, math.tan(tiltmax), fz_min)
    b30, b31, b32 = b3
    phi_d, theta_d = hk.attitude_from_axis(b3, psi_ref0)
    de0, de1, de2 = 0.0, 0.0, refpsi[1]
    dwd0, dwd1, dwd2 = 0.0, 0.0, 0.0
    wd0, wd1, wd2 = 0.0, 0.0, 0.0
    if flat and not limited:  # the limited thrust vector has no known derivatives
        fs = fk.flat_state((a0, a1, a2), refp[3], refp[4], refpsi, m, g)
        if not fs[0]:
            return bad  # flat_state raises ValueError in the reference
        de0, de1, de2 = fs[8][0], fs[8][1], fs[8][2]
        dwd0, dwd1, dwd2 = fs[7][0], fs[7][1], fs[7][2]
        wd0, wd1, wd2 = fs[6][0], fs[6][1], fs[6][2]
    # wrap_pi(psi_d - psi)
    wa = angle_kernel.fmod_two_pi(wrap_arg)
    if wa <= 0.0:
        wa += 2.0 * math.pi
    dpsi = wa - math.pi
    d0 = ka * (phi_d - eta[0]) + de0
    d1 = ka * (theta_d - eta[1]) + de1
    d2 = ky * dpsi + de2
    # body_rates_from_euler_rates
    sf2, cf2 = math.sin(eta[0]), math.cos(eta[0])
    st2, ct2 = math.sin(eta[1]), math.cos(eta[1])
    ws0 = _clamp(d0 - st2 * d2, rmax)
    ws1 = _clamp(cf2 * d1 + sf2 * ct2 * d2, rmax)
    ws2 = _clamp(-sf2 * d1 + cf2 * ct2 * d2, ymax)
    wr0, wr1, wr2 = w[0] - wd0, w[1] - wd1, w[2] - wd2
    dwf0 = x[15] + lp * ((wr0 - x[12]) * inv_dt - x[15])
    dwf1 = x[16] + lp * ((wr1 - x[13]) * inv_dt - x[16])
    dwf2 = x[17] + lp * ((wr2 - x[14]) * inv_dt - x[17])
    ew0, ew1, ew2 = ws0 - w[0], ws1 - w[1], ws2 - w[2]
    ri0, ri1, ri2 = x[3], x[4], x[5]
    t0 = jx * (rp * ew0 + ri0 - rd * dwf0 + dwd0)
    t1 = jy * (rp * ew1 + ri1 - rd * dwf1 + dwd1)
    t2 = jz * (yp * ew2 + ri2 + dwd2)
    cmd, ach, sat = ck._allocate(tz, t0, t1, t2, veh)
    # integrators: anti-windup, and the velocity integrator's hold at the start
    hold = x[18]
    if hold > 0.0:
        e0, e1, e2 = pd0[0] - p[0], pd0[1] - p[1], pd0[2] - p[2]
        if e0 * e0 + e1 * e1 + e2 * e2 <= engage * engage:
            hold = 0.0
        else:
            hold = hold - dt
    if limited or sat[0] or hold > 0.0:
        nvi = (vi0, vi1, vi2)
    else:
        nvi = (_clamp(vi0 + kvi * ev0 * dt, vlim), _clamp(vi1 + kvi * ev1 * dt, vlim),
               _clamp(vi2 + kvi * ev2 * dt, vlim))
    if sat[3] or sat[1]:
        nri = (ri0, ri1, ri2)
    else:
        nri = (_clamp(ri0 + kri * ew0 * dt, rlim), _clamp(ri1 + kri * ew1 * dt, rlim),
               _clamp(ri2 + kyi * ew2 * dt, rlim))
    return (True, cmd, ach, sat, (t0, t1, t2), (ev0, ev1, ev2), ew2, nvi, nri,
            (vr0, vr1, vr2), (af0, af1, af2), (wr0, wr1, wr2), (dwf0, dwf1, dwf2), hold)


def batch_update(p, v, eta, w, x, refp, refpsi, veh, gk, new_x, cmd, tz, sat, sing):
    """:func:`update` for each run (column) of a batch (autopilot.control.batch_law): -1, or
    the first run whose update the kernel cannot take. Each iteration reads and writes only
    its own column; a parallel loop over spans of ``glmav.jit.SPAN_RUNS`` runs
    (:func:`_run_span`); the first bad run is found after the loop."""
    nr = p.shape[1]
    okf = np.empty(nr, dtype=np.bool_)
    span = jit.SPAN_RUNS
    for s in prange((nr + span - 1) // span):
        _run_span(s * span, min(nr, (s + 1) * span), p, v, eta, w, x, refp, refpsi, veh, gk,
                  new_x, cmd, tz, sat, sing, okf)
    for i in range(nr):
        if not okf[i]:
            return i
    return -1


def _run_span(lo, hi, p, v, eta, w, x, rp, rpsi, veh, gk, new_x, cmd, tz, sat, sing, okf):
    """Runs ``lo`` to ``hi`` - 1 of :func:`batch_update`, each its own column only. The rows
    the update reads are tuples (the shared ones made once a span): an array handed to the
    inlined update would have its reference count raised and dropped at every run
    (``glmav.jit.SPAN_RUNS``)."""
    refp = ck.reference_tuples(rp)
    refpsi = (rpsi[0], rpsi[1], rpsi[2])
    gt = (gk[0], gk[1], gk[2], gk[3], gk[4], gk[5], gk[6], gk[7], gk[8], gk[9], gk[10], gk[11],
          gk[12], gk[13], gk[14], gk[15], gk[16], gk[17], gk[18], gk[19], gk[20], gk[21])
    for i in range(lo, hi):
        vrow = (veh[i, 0], veh[i, 1], veh[i, 2], veh[i, 3], veh[i, 4], veh[i, 5], veh[i, 6],
                veh[i, 7], veh[i, 8], veh[i, 9], veh[i, 10], veh[i, 11], veh[i, 12], veh[i, 13],
                veh[i, 14], veh[i, 15], veh[i, 16], veh[i, 17], veh[i, 18], veh[i, 19], veh[i, 20],
                veh[i, 21], veh[i, 22], veh[i, 23], veh[i, 24], veh[i, 25])
        xi = (x[0, i], x[1, i], x[2, i], x[3, i], x[4, i], x[5, i], x[6, i], x[7, i], x[8, i],
              x[9, i], x[10, i], x[11, i], x[12, i], x[13, i], x[14, i], x[15, i], x[16, i],
              x[17, i], x[18, i])
        r = update((p[0, i], p[1, i], p[2, i]), (v[0, i], v[1, i], v[2, i]),
                   (eta[0, i], eta[1, i], eta[2, i]), (w[0, i], w[1, i], w[2, i]), xi, refp,
                   refpsi, vrow, gt)
        okf[i] = r[0]
        c, s = r[1], r[3]
        cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = c[0], c[1], c[2], c[3]
        tz[i] = r[2][0]
        sat[i] = s[0] or s[1] or s[2] or s[3]
        sing[i] = False
        for k in range(3):
            new_x[k, i] = r[7][k]
            new_x[3 + k, i] = r[8][k]
            new_x[6 + k, i] = r[9][k]
            new_x[9 + k, i] = r[10][k]
            new_x[12 + k, i] = r[11][k]
            new_x[15 + k, i] = r[12][k]
        new_x[18, i] = r[13]


_clamp = jit.njit(_clamp, inline="always")
update = jit.njit(update, inline="always")
_run_span = jit.njit(_run_span)
batch_update = jit.batch_loop(batch_update)
