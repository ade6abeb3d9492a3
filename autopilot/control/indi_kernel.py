"""``IndiLaw.update`` compiled with numba: the INDI update's one compiled form, :func:`update`,
which the scalar law runs (:meth:`autopilot.control.indi.IndiLaw.update`) and the batched loop
:func:`batch_update` calls for each run (:mod:`autopilot.control.batch_law`).

:func:`update` is ``IndiLaw.update_reference`` (:mod:`autopilot.control.indi`, which stays the
reference and holds the law's equations one function each) written for one vehicle in
registers, expression by expression in the order of the Python code, without fastmath, so its
floats are the same bits (``tests/twins/test_indi_kernel.py``): the rotation of the measured
attitude (``glmav.frames.rotation_rows``), the nominal rotor lag, the forward map
(``allocation.forward_exact``: Eq. 5 and Eq. 10), the four second-order filters
(``SecondOrderFilter.step3``: its ZOH matrices are in the gains row), ``thrust_vector``, the
shared flatness map (:func:`autopilot.control.flatness_kernel.flat_state`), the SO(3) attitude
error, ``incremental_moment``, ``IndiLaw._limit_roll_pitch``, ``actuator_increment`` (its
closed-form block-triangular inverse: plain floats in the reference as here, no linear-algebra
library) and, for an increment outside the actuator box, the shared exact allocation
(:func:`autopilot.control.controller_kernel._allocate`, ``Allocator.allocate`` bit for bit).
Python's ``max`` is :func:`controller_kernel._pymax`.

Where the Python update raises, :func:`update` returns ``ok = False`` and the scalar law runs
the reference, which raises with its message: ``math.sin``/``cos`` of an infinite measured
attitude, swashplate angle of the last command or reference yaw (ValueError), the flatness
map's free fall, non-finite wanted acceleration and roll of 90 deg (ValueError), and a zero
lower-rotor effectiveness ``d b W2`` of the last command (ZeroDivisionError; tested before the
division). Arguments: the measurement's four 3-vectors, the state's fields (:class:`IndiState`
order: eight filter 3-vectors, the last command, the rotor speeds), the reference's ``p``
(5 x 3) and ``psi`` (3), a vehicle row (:func:`vehicle_row`) and a gains row
(:func:`gains_row`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from autopilot.control import controller_kernel, flatness_kernel, hierarchical_kernel
from glmav import jit

#: vehicle_row layout: controller_kernel.vehicle_row's 21 fields (9..20 the allocation's; the
#: paper law's det_hover, tz_lo, tz_hi unused here), then the INDI law's vehicle constants
VEHICLE_FIELDS = controller_kernel.VEHICLE_FIELDS + ("fz_min", "lag", "det", "dabsb")
#: gains_row layout: the loop gains, the tilt limit, SecondOrderFilter's phi (2 x 2) and gamma
GAIN_FIELDS = ("k1", "k2", "katt", "krate", "kyaw", "kyawrate", "tan_tiltmax", "p00", "p01",
               "p10", "p11", "g0", "g1")
#: the state vector (IndiLaw.state_vector): IndiState's fields flattened
STATE_SIZE = 30


def covers(gains) -> bool:
    """True when :func:`update` implements this preset (the exact fallback allocation)."""
    return gains.allocation == "exact"


def vehicle_row(law) -> np.ndarray:
    """The constants of the law's nominal vehicle (:data:`VEHICLE_FIELDS`): the floats the
    Python law uses (its allocator's, and the ones its constructor computes)."""
    head = controller_kernel.vehicle_row(law.allocator, law._m, law._g, law._j, 0.0)
    tail = np.array([law._fz_min, law._lag, law._det, law._cap[5]], dtype=np.float64)
    return np.concatenate([head, tail])


def gains_row(law) -> np.ndarray:
    """The shared constants (:data:`GAIN_FIELDS`); ``math.tan(tiltmax)``, which
    ``thrust_vector`` computes each period, once (the same float)."""
    g, f = law.gains, law.filter
    (p00, p01), (p10, p11) = f.phi
    return np.array([g.k1_per_s2, g.k2_per_s, g.katt_per_s2, g.krate_per_s, g.kyaw_per_s2,
                     g.kyawrate_per_s, math.tan(g.tiltmax_rad), p00, p01, p10, p11, f.gamma[0],
                     f.gamma[1]], dtype=np.float64)


def _forward(o1, o2, sx, cx, sy, cy, veh):
    """``allocation.forward_exact`` at swashplate angles whose sines and cosines are ``sx``,
    ``cx``, ``sy``, ``cy``: (T_z of Eq. 5, L, M, N of Eq. 10). (The last command's angles
    serve two forward maps: their sines and cosines are taken once, the same floats.)"""
    s, a, b, g1, g2, d = veh[9], veh[10], veh[11], veh[12], veh[13], veh[14]
    # rotor_moments_eq10
    w1, w2 = o1 * o1, o2 * o2
    db = d * b
    el, em, en = -db * sx * w2, db * sy * cx * w2, g1 * w1 + g2 * w2
    # rotor_thrust_eq5's T_z
    return s * a * w1 + s * b * cx * cy * w2, el, em, en


def _step3(y, yd, u, gk):
    """``SecondOrderFilter.step3``: (y, y') after one period."""
    p00, p01, p10, p11, g0, g1 = gk[7], gk[8], gk[9], gk[10], gk[11], gk[12]
    return ((p00 * y[0] + p01 * yd[0] + g0 * u[0], p00 * y[1] + p01 * yd[1] + g0 * u[1],
             p00 * y[2] + p01 * yd[2] + g0 * u[2]),
            (p10 * y[0] + p11 * yd[0] + g1 * u[0], p10 * y[1] + p11 * yd[1] + g1 * u[1],
             p10 * y[2] + p11 * yd[2] + g1 * u[2]))


def _rt_times(a, b):
    """``indi._rt_times``: A^T B of two row-major 3x3."""
    return (a[0] * b[0] + a[3] * b[3] + a[6] * b[6], a[0] * b[1] + a[3] * b[4] + a[6] * b[7],
            a[0] * b[2] + a[3] * b[5] + a[6] * b[8], a[1] * b[0] + a[4] * b[3] + a[7] * b[6],
            a[1] * b[1] + a[4] * b[4] + a[7] * b[7], a[1] * b[2] + a[4] * b[5] + a[7] * b[8],
            a[2] * b[0] + a[5] * b[3] + a[8] * b[6], a[2] * b[1] + a[5] * b[4] + a[8] * b[7],
            a[2] * b[2] + a[5] * b[5] + a[8] * b[8])


def _rt_apply(e, x):
    """``indi._rt_apply``: E^T x."""
    return (e[0] * x[0] + e[3] * x[1] + e[6] * x[2], e[1] * x[0] + e[4] * x[1] + e[7] * x[2],
            e[2] * x[0] + e[5] * x[1] + e[8] * x[2])


def update(p, v, eta, w, v_f0, a_f0, w_f0, dw_f0, t_f0, dt_f0, k_f0, dk_f0, u, rotor, refp,
           refpsi, veh, gk):
    """One ``IndiLaw.update_reference`` (module doc). Returns (ok, the new state's fields
    v_f, a_f, w_f, dw_f, t_f, dt_f, k_f, dk_f, command, rotor speeds, then the achieved
    (T_z, L, M, N), tau, the saturation flags (thrust, yaw, omega, delta), F-hat/m, M_z-hat/J_z,
    the velocity error)."""
    z3 = (0.0, 0.0, 0.0)
    bad = (False, z3, z3, z3, z3, z3, z3, z3, z3, (0.0, 0.0, 0.0, 0.0), (0.0, 0.0),
           (0.0, 0.0, 0.0, 0.0), z3, (False, False, False, False), z3, 0.0, z3)
    m, grav, jx, jy, jz = veh[0], veh[1], veh[2], veh[3], veh[4]
    s, a, b, g1, g2, d = veh[9], veh[10], veh[11], veh[12], veh[13], veh[14]
    lo1, hi1, lo2, hi2, dmax, sdmax = veh[15], veh[16], veh[17], veh[18], veh[19], veh[20]
    fz_min, lag, det, dabsb = veh[21], veh[22], veh[23], veh[24]
    k1, k2, ka, kr, kya, kyr, tan_tilt = gk[0], gk[1], gk[2], gk[3], gk[4], gk[5], gk[6]
    if det == 0.0:
        return bad  # every division by det raises ZeroDivisionError in Python
    if (math.isinf(eta[0]) or math.isinf(eta[1]) or math.isinf(eta[2]) or math.isinf(u[2])
            or math.isinf(u[3])):
        return bad  # Python's math.cos / math.sin raise ValueError here
    # rotation_rows
    cf, sf = math.cos(eta[0]), math.sin(eta[0])
    ct, st = math.cos(eta[1]), math.sin(eta[1])
    cp, sp = math.cos(eta[2]), math.sin(eta[2])
    rot = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
           ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
           -st, sf * ct, cf * ct)
    # the actuator state over the last period: the last command through the nominal rotor lag
    o1, o2 = rotor[0], rotor[1]
    o1, o2 = o1 + lag * (u[0] - o1), o2 + lag * (u[1] - o2)
    usx, ucx = math.sin(u[2]), math.cos(u[2])
    usy, ucy = math.sin(u[3]), math.cos(u[3])
    tz0, l0, m0, n0 = _forward(o1, o2, usx, ucx, usy, ucy, veh)
    # gyroscopic
    gx, gy, gz = (jz - jy) * w[1] * w[2], (jx - jz) * w[2] * w[0], (jy - jx) * w[0] * w[1]
    # the same filter on the measurements and on the actuator side
    v_f, a_f = _step3(v_f0, a_f0, v, gk)
    w_f, dw_f = _step3(w_f0, dw_f0, w, gk)
    t_f, dt_f = _step3(t_f0, dt_f0, (tz0 * rot[2], tz0 * rot[5], tz0 * rot[8]), gk)
    k_f, dk_f = _step3(k_f0, dk_f0, (l0 - gx, m0 - gy, n0 - gz), gk)
    # translation: a_c = p_d'' + PD, T_c = T_f + m (a_c - a_f) (incremental_thrust_vector)
    pd0, pd1, pd2, pd3, pd4 = refp[0], refp[1], refp[2], refp[3], refp[4]
    a_c = (pd2[0] + k1 * (pd0[0] - p[0]) + k2 * (pd1[0] - v[0]),
           pd2[1] + k1 * (pd0[1] - p[1]) + k2 * (pd1[1] - v[1]),
           pd2[2] + k1 * (pd0[2] - p[2]) + k2 * (pd1[2] - v[2]))
    tc = (t_f[0] + m * (a_c[0] - a_f[0]), t_f[1] + m * (a_c[1] - a_f[1]),
          t_f[2] + m * (a_c[2] - a_f[2]))
    # thrust_vector((tc / m) + g e3, m, g, tiltmax, fz_min)
    tz, b3, _ = hierarchical_kernel.thrust_vector(
        (tc[0] / m, tc[1] / m, tc[2] / m + grav), m, grav, tan_tilt, fz_min)
    k = tz / m
    # the flat map of the thrust per mass k b3 (flatness.flat_state)
    fs = flatness_kernel.flat_state((k * b3[0], k * b3[1], k * b3[2] + grav), pd3, pd4, refpsi,
                                    m, grav)
    if not fs[0]:
        return bad  # Python's flat_state raises ValueError
    # attitude: SO(3) error, desired rates in the body frame
    e = _rt_times(fs[4], rot)
    e_r = (0.5 * (e[7] - e[5]), 0.5 * (e[2] - e[6]), 0.5 * (e[3] - e[1]))
    wd = _rt_apply(e, fs[6])
    awd = _rt_apply(e, fs[7])
    nu = (awd[0] - ka * e_r[0] - kr * (w[0] - wd[0]),
          awd[1] - ka * e_r[1] - kr * (w[1] - wd[1]),
          awd[2] - kya * e_r[2] - kyr * (w[2] - wd[2]))
    # incremental_moment (w x J w once more, as gyroscopic computes it)
    hx, hy, hz = (jz - jy) * w[1] * w[2], (jx - jz) * w[2] * w[0], (jy - jx) * w[0] * w[1]
    tau = (k_f[0] + jx * (nu[0] - dw_f[0]) + hx, k_f[1] + jy * (nu[1] - dw_f[1]) + hy,
           k_f[2] + jz * (nu[2] - dw_f[2]) + hz)
    # IndiLaw._limit_roll_pitch
    w2c = (s * a * tau[2] - g1 * tz) / det
    w2c = lo2 if w2c < lo2 else (hi2 if w2c > hi2 else w2c)
    el, em = tau[0], tau[1]
    cap = dabsb * w2c * sdmax
    kl = 1.0
    if abs(el) > cap:
        kl = cap / abs(el)
    if w2c > 0.0:
        dbw = dabsb * w2c
        if dbw == 0.0:
            return bad  # ZeroDivisionError in Python
        sx = kl * el / dbw
    else:
        sx = 0.0
    cap_m = cap * math.sqrt(controller_kernel._pymax(0.0, 1.0 - sx * sx))
    if abs(kl * em) > cap_m:
        kl = cap_m / abs(em)
    limited = not kl >= 1.0
    if limited:
        tau = (el * kl, em * kl, tau[2])
    # actuators: one Newton step from the last command (actuator_increment)
    w1, w2 = u[0] * u[0], u[1] * u[1]
    tzu, lu, mu, nuz = _forward(u[0], u[1], usx, ucx, usy, ucy, veh)
    dtz, dl, dm, dn = tz - tzu, tau[0] - lu, tau[1] - mu, tau[2] - nuz
    dw1 = (g2 * dtz - s * b * dn) / det
    dw2 = (s * a * dn - g1 * dtz) / det
    db = d * b
    dbw2 = db * w2
    inside = dbw2 != 0.0  # no swashplate authority to linearise: the allocation
    nw1 = nw2 = dcx = dcy = 0.0
    if inside:
        d2 = -(dl + db * u[2] * dw2) / dbw2
        d3 = (dm - db * u[3] * dw2) / dbw2
        nw1, nw2 = w1 + dw1, w2 + dw2
        dcx, dcy = u[2] + d2, u[3] + d3
        inside = lo1 <= nw1 <= hi1 and lo2 <= nw2 <= hi2 and -dmax <= dcx <= dmax \
            and -dmax <= dcy <= dmax and w2 > 0.0
    if inside:
        cmd = (math.sqrt(nw1), math.sqrt(nw2), dcx, dcy)
        ach = _forward(cmd[0], cmd[1], math.sin(dcx), math.cos(dcx), math.sin(dcy),
                       math.cos(dcy), veh)
        sat = (False, False, False, False)
    else:
        cmd, ach, sat = controller_kernel._allocate(tz, tau[0], tau[1], tau[2], veh)
    if limited:
        sat = (sat[0], sat[1], sat[2], True)
    f_hat = (a_f[0] - t_f[0] / m, a_f[1] - t_f[1] / m, a_f[2] - t_f[2] / m - grav)
    m_hat_z = dw_f[2] - k_f[2] / jz
    ev = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
    return (True, v_f, a_f, w_f, dw_f, t_f, dt_f, k_f, dk_f, cmd, (o1, o2), ach, tau, sat, f_hat,
            m_hat_z, ev)


def batch_update(p, v, eta, w, x, refp, refpsi, veh, gk, new_x, cmd, tz, sat, sing):
    """:func:`update` for every run (``autopilot.control.batch_law``'s contract): column i of
    the measurement and state arrays, row i of ``veh``; writes column i of ``new_x``, ``cmd``,
    ``tz``, ``sat``, ``sing``. Returns -1, or the first run the kernel cannot take. Each
    iteration (:func:`_run`) reads and writes its own column only; the flags are scanned after the
    loop; the reference comes as (5, 3) and (3,) arrays."""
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


def _run_span(lo, hi, p, v, eta, w, x, rp, rpsi, veh, gk, new_x, cmd, tz, sat, sing, ok):
    """Runs ``lo`` to ``hi`` - 1 of :func:`batch_update`, each its own column only. The rows
    the update reads are tuples (the shared ones made once a span): an array handed to the
    inlined update would have its reference count raised and dropped at every run
    (``glmav.jit.SPAN_RUNS``)."""
    refp = controller_kernel.reference_tuples(rp)
    refpsi = (rpsi[0], rpsi[1], rpsi[2])
    gt = (gk[0], gk[1], gk[2], gk[3], gk[4], gk[5], gk[6], gk[7], gk[8], gk[9], gk[10], gk[11],
          gk[12])
    for i in range(lo, hi):
        vrow = (veh[i, 0], veh[i, 1], veh[i, 2], veh[i, 3], veh[i, 4], veh[i, 5], veh[i, 6],
                veh[i, 7], veh[i, 8], veh[i, 9], veh[i, 10], veh[i, 11], veh[i, 12], veh[i, 13],
                veh[i, 14], veh[i, 15], veh[i, 16], veh[i, 17], veh[i, 18], veh[i, 19], veh[i, 20],
                veh[i, 21], veh[i, 22], veh[i, 23], veh[i, 24])
        res = update((p[0, i], p[1, i], p[2, i]), (v[0, i], v[1, i], v[2, i]),
                     (eta[0, i], eta[1, i], eta[2, i]), (w[0, i], w[1, i], w[2, i]),
                     (x[0, i], x[1, i], x[2, i]), (x[3, i], x[4, i], x[5, i]),
                     (x[6, i], x[7, i], x[8, i]), (x[9, i], x[10, i], x[11, i]),
                     (x[12, i], x[13, i], x[14, i]), (x[15, i], x[16, i], x[17, i]),
                     (x[18, i], x[19, i], x[20, i]), (x[21, i], x[22, i], x[23, i]),
                     (x[24, i], x[25, i], x[26, i], x[27, i]), (x[28, i], x[29, i]), refp,
                     refpsi, vrow, gt)
        ok[i] = res[0]
        new_x[0, i], new_x[1, i], new_x[2, i] = res[1][0], res[1][1], res[1][2]
        new_x[3, i], new_x[4, i], new_x[5, i] = res[2][0], res[2][1], res[2][2]
        new_x[6, i], new_x[7, i], new_x[8, i] = res[3][0], res[3][1], res[3][2]
        new_x[9, i], new_x[10, i], new_x[11, i] = res[4][0], res[4][1], res[4][2]
        new_x[12, i], new_x[13, i], new_x[14, i] = res[5][0], res[5][1], res[5][2]
        new_x[15, i], new_x[16, i], new_x[17, i] = res[6][0], res[6][1], res[6][2]
        new_x[18, i], new_x[19, i], new_x[20, i] = res[7][0], res[7][1], res[7][2]
        new_x[21, i], new_x[22, i], new_x[23, i] = res[8][0], res[8][1], res[8][2]
        cm = res[9]
        new_x[24, i], new_x[25, i], new_x[26, i], new_x[27, i] = cm[0], cm[1], cm[2], cm[3]
        new_x[28, i], new_x[29, i] = res[10][0], res[10][1]
        cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = cm[0], cm[1], cm[2], cm[3]
        tz[i] = res[11][0]
        st = res[13]
        sat[i] = st[0] or st[1] or st[2] or st[3]
        sing[i] = False


_forward = jit.njit(_forward, inline="always")
_step3 = jit.njit(_step3, inline="always")
_rt_times = jit.njit(_rt_times, inline="always")
_rt_apply = jit.njit(_rt_apply, inline="always")
update = jit.njit(update, inline="always")
_run_span = jit.njit(_run_span)
batch_update = jit.batch_loop(batch_update)
