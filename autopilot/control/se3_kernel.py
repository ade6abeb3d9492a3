"""``Se3Law.update`` compiled with numba: the SE(3) law's one compiled form, :func:`update`, which
the scalar law runs and :func:`batch_update` (the batched loop,
:class:`autopilot.control.batch_law.KernelBatchLaw`) calls for each run.

:func:`update` is ``Se3Law.update_reference`` (:mod:`autopilot.control.se3`, which stays the
reference and holds the equations one function each) written for one vehicle in registers,
expression by expression in the order of the Python code, without fastmath, so that its floats
are the same bits (``tests/twins/test_se3_kernel.py``; the batched loop run by run:
``tests/twins/test_batch_se3.py``): the still-air drag (:func:`still_air_drag_ned`, with the
vehicle's downwash model), the limited thrust vector (:func:`thrust_vector`), the desired
attitude from the thrust axis when it is limited (:func:`attitude_from_thrust_axis`) or else the
flatness map (:func:`autopilot.control.flatness_kernel.flat_state`), Lee's moment
(:func:`attitude_moment`) and the exact allocation (:func:`autopilot.control.controller_kernel.
_allocate`).

``x ** 0.5``. The reference's two ``** 0.5`` (the downwash speed and the airspeed's norm) are
Python's float power, the C library's ``pow(x, 0.5)``, which is not always ``sqrt(x)``: it
differs in the last bit for ~1 in 1200 arguments. numba lowers a CONSTANT exponent of 0.5 to the
sqrt instruction (LLVM's pow(x, 0.5) -> |sqrt(x)|, no fastmath needed), so the kernel raises to
the power ``half``, a runtime 0.5 taken from the gains row (:data:`GAIN_FIELDS`): then it calls
the same ``pow`` as CPython and gets its bits.

Where the Python update raises (``math.sin``/``cos`` of an infinite angle, the flatness map's
ValueError, a roll of 90 deg in ``attitude_from_thrust_axis``), the kernel returns ``ok = False``
and the scalar law runs the reference, which raises with its message; a division by zero
raises ZeroDivisionError in both (numba's Python error model). Arguments: the measurement's four
3-vectors, the reference's ``p`` (5 x 3) and ``psi`` (3), a vehicle row (:func:`vehicle_row`)
and a gains row (:func:`gains_row`). The law is stateless: its state vector has no entries, so
:func:`batch_update`'s ``x`` and ``new_x`` are (0, N) arrays, never read nor written.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from autopilot.control import controller_kernel, hierarchical_kernel
from autopilot.control.flatness_kernel import _cross, _dot, flat_state
from glmav import jit

#: vehicle_row layout: controller_kernel.VEHICLE_FIELDS (m, g, J, the allocation's 9..20), then
#: the weight m g, F_d's vertical floor, the drag factors rho/2 S C, rho, S_prop and the downwash
#: model (1.0 momentum, 0.0 none)
VEHICLE_FIELDS = controller_kernel.VEHICLE_FIELDS + ("weight", "fz_min", "kdx", "kdy", "kdz",
                                                     "rho", "sprop", "momentum")
#: gains_row layout ("half" is 0.5: the exponent of the reference's ``** 0.5``, module doc)
GAIN_FIELDS = ("kx", "kv", "kr", "kw", "kr_yaw", "kw_yaw", "tiltmax", "half")
_NV0 = len(controller_kernel.VEHICLE_FIELDS)
NV = len(VEHICLE_FIELDS)
NG = len(GAIN_FIELDS)


def covers(gains) -> bool:
    """True when :func:`update` implements this preset (the exact allocation)."""
    return gains.allocation == "exact"


def vehicle_row(vehicle, allocator, thrust_min_ratio: float) -> np.ndarray:
    """The constants of one nominal vehicle (:data:`VEHICLE_FIELDS`), the floats ``Se3Law`` and
    ``still_air_drag_ned`` compute from it."""
    v = vehicle
    j = (v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2)
    head = controller_kernel.vehicle_row(allocator, v.mass_kg, v.gravity_m_s2, j, 0.0)
    hr = 0.5 * v.air_density_kg_m3
    tail = [v.weight_N, thrust_min_ratio * v.weight_N,
            hr * v.cylinder_area_sc_m2 * v.cx_drag, hr * v.cylinder_area_sc_m2 * v.cy_drag,
            hr * v.half_sphere_area_ss_m2 * v.cz_drag, v.air_density_kg_m3,
            v.rotor_disc_area_sprop_m2, float(v.downwash_model == "momentum")]
    return np.concatenate([head, np.array(tail, dtype=np.float64)])


def gains_row(gains) -> np.ndarray:
    """The shared constants (:data:`GAIN_FIELDS`)."""
    g = gains
    return np.array([g.kx_per_s2, g.kv_per_s, g.kr_per_s2, g.kw_per_s, g.kr_yaw_per_s2,
                     g.kw_yaw_per_s, g.tiltmax_rad, 0.5], dtype=np.float64)


def _mv(a, v):
    return (a[0] * v[0] + a[1] * v[1] + a[2] * v[2], a[3] * v[0] + a[4] * v[1] + a[5] * v[2],
            a[6] * v[0] + a[7] * v[1] + a[8] * v[2])


def still_air_drag_ned(r, v, t_z, veh, half):
    """``se3.still_air_drag_ned`` (the nominal body drag in still air, NED), the vehicle's
    constants from its row, ``half`` = 0.5 (module doc)."""
    kx, ky, kz = veh[_NV0 + 2], veh[_NV0 + 3], veh[_NV0 + 4]
    vr = 0.0
    if veh[_NV0 + 7] != 0.0:  # downwash_model == "momentum"
        vr = (abs(t_z) / (2.0 * veh[_NV0 + 5] * veh[_NV0 + 6])) ** half
    ax = -(r[0] * v[0] + r[3] * v[1] + r[6] * v[2])
    ay = -(r[1] * v[0] + r[4] * v[1] + r[7] * v[2])
    az = vr - (r[2] * v[0] + r[5] * v[1] + r[8] * v[2])
    n = (ax * ax + ay * ay + az * az) ** half
    return _mv(r, (kx * ax * n, ky * ay * n, kz * (az * n - vr * vr)))


def attitude_from_thrust_axis(z_b, psi):
    """``flatness.attitude_from_thrust_axis`` as (ok, R row-major): ok False where the
    reference raises (z_b along the heading's y axis)."""
    y_c = (-math.sin(psi), math.cos(psi), 0.0)
    x = _cross(y_c, z_b)
    n = math.sqrt(_dot(x, x))
    if not n > 1e-9:
        return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    xb = (x[0] / n, x[1] / n, x[2] / n)
    yb = _cross(z_b, xb)
    return True, (xb[0], yb[0], z_b[0], xb[1], yb[1], z_b[1], xb[2], yb[2], z_b[2])


def attitude_moment(r, w, r_d, w_d, dw_d, j, kr, kw):
    """``se3.attitude_moment``: (tau, e_W), Lee Eq. 16 (module doc of :mod:`.se3`)."""
    # _mtm(r, r_d): R^T R_d
    a = (r[0] * r_d[0] + r[3] * r_d[3] + r[6] * r_d[6],
         r[0] * r_d[1] + r[3] * r_d[4] + r[6] * r_d[7],
         r[0] * r_d[2] + r[3] * r_d[5] + r[6] * r_d[8],
         r[1] * r_d[0] + r[4] * r_d[3] + r[7] * r_d[6],
         r[1] * r_d[1] + r[4] * r_d[4] + r[7] * r_d[7],
         r[1] * r_d[2] + r[4] * r_d[5] + r[7] * r_d[8],
         r[2] * r_d[0] + r[5] * r_d[3] + r[8] * r_d[6],
         r[2] * r_d[1] + r[5] * r_d[4] + r[8] * r_d[7],
         r[2] * r_d[2] + r[5] * r_d[5] + r[8] * r_d[8])
    er0, er1, er2 = 0.5 * (a[5] - a[7]), 0.5 * (a[6] - a[2]), 0.5 * (a[1] - a[3])
    x, y, z = w_d
    b0, b1, b2 = a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z, \
        a[6] * x + a[7] * y + a[8] * z
    x, y, z = dw_d
    c0, c1, c2 = a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z, \
        a[6] * x + a[7] * y + a[8] * z
    p, q, rr = w
    jx, jy, jz = j
    ew = (p - b0, q - b1, rr - b2)
    tau = (-jx * (kr[0] * er0 + kw[0] * ew[0]) + (jz - jy) * q * rr - jx * (q * b2 - rr * b1 - c0),
           -jy * (kr[1] * er1 + kw[1] * ew[1]) + (jx - jz) * rr * p - jy * (rr * b0 - p * b2 - c1),
           -jz * (kr[2] * er2 + kw[2] * ew[2]) + (jy - jx) * p * q - jz * (p * b1 - q * b0 - c2))
    return tau, ew


def update(p, v, eta, w, refp, refpsi, veh, gk):
    """One ``Se3Law.update`` (module doc). Returns (ok, command (Omega1, Omega2, delta_cx,
    delta_cy), achieved T_z, achieved (L, M, N), saturation flags (thrust, yaw, omega, delta),
    tau, e_v, e_W's yaw component)."""
    m, g = veh[0], veh[1]
    kx, kv, half = gk[0], gk[1], gk[7]
    z3 = (0.0, 0.0, 0.0)
    phi, theta, psi = eta[0], eta[1], eta[2]
    if math.isinf(phi) or math.isinf(theta) or math.isinf(psi):
        # Python's math.cos / math.sin raise ValueError here: the caller runs Python
        return (False, (0.0, 0.0, 0.0, 0.0), 0.0, z3, (False, False, False, False), z3, z3, 0.0)
    pd0, pd1, pd2 = refp[0], refp[1], refp[2]
    ev = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
    # rotation_rows
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    r = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
         ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
         -st, sf * ct, cf * ct)
    drag = still_air_drag_ned(r, v, veh[_NV0], veh, half)
    acc = (pd2[0] - kx * (p[0] - pd0[0]) - kv * ev[0] - drag[0] / m,
           pd2[1] - kx * (p[1] - pd0[1]) - kv * ev[1] - drag[1] / m,
           pd2[2] - kx * (p[2] - pd0[2]) - kv * ev[2] - drag[2] / m)
    tz_d, b3d, limited = hierarchical_kernel.thrust_vector(acc, m, g, math.tan(gk[6]),
                                                           veh[_NV0 + 1])
    if limited:  # the limited F_d has no known derivatives
        ok, r_d = attitude_from_thrust_axis(b3d, refpsi[0])
        w_d, dw_d = z3, z3
    else:
        fs = flat_state(acc, refp[3], refp[4], refpsi, m, g)
        ok, r_d, w_d, dw_d = fs[0], fs[4], fs[6], fs[7]
    if not ok:
        return (False, (0.0, 0.0, 0.0, 0.0), 0.0, z3, (False, False, False, False), z3, z3, 0.0)
    tz = tz_d * (b3d[0] * r[2] + b3d[1] * r[5] + b3d[2] * r[8])
    tau, ew = attitude_moment(r, w, r_d, w_d, dw_d, (veh[2], veh[3], veh[4]),
                              (gk[2], gk[2], gk[4]), (gk[3], gk[3], gk[5]))
    cmd, ach, sat = controller_kernel._allocate(tz, tau[0], tau[1], tau[2], veh)
    return (True, cmd, ach[0], (ach[1], ach[2], ach[3]), sat, tau, ev, ew[2])


def batch_update(p, v, eta, w, x, refp, refpsi, veh, gk, new_x, cmd, tz, sat, sing):
    """:func:`update` for every run (columns of the measurement arrays, rows of ``veh``; the
    reference, (5, 3) and (3,) arrays, and the gains are shared): writes cmd (4, N), tz, sat (any
    limit active) and sing (never: the law has no guard); ``x``/``new_x`` (0, N), the empty state.
    Returns -1, or the first run the kernel cannot take (batch_law's contract). A parallel loop
    of :func:`_run`; the flags are scanned after it."""
    nr = p.shape[1]
    ok = np.empty(nr, dtype=np.bool_)
    span = jit.SPAN_RUNS
    for s in prange((nr + span - 1) // span):
        _run_span(s * span, min(nr, (s + 1) * span), p, v, eta, w, refp, refpsi, veh, gk, cmd,
                  tz, sat, sing, ok)
    for i in range(nr):
        if not ok[i]:
            return i
    return -1


def _run_span(lo, hi, p, v, eta, w, rp, rpsi, veh, gk, cmd, tz, sat, sing, ok):
    """Runs ``lo`` to ``hi`` - 1 of :func:`batch_update`, each its own column only. The rows
    the update reads are tuples (the shared ones made once a span): an array handed to the
    inlined update would have its reference count raised and dropped at every run
    (``glmav.jit.SPAN_RUNS``)."""
    refp = controller_kernel.reference_tuples(rp)
    refpsi = (rpsi[0], rpsi[1], rpsi[2])
    gt = (gk[0], gk[1], gk[2], gk[3], gk[4], gk[5], gk[6], gk[7])
    for i in range(lo, hi):
        vrow = (veh[i, 0], veh[i, 1], veh[i, 2], veh[i, 3], veh[i, 4], veh[i, 5], veh[i, 6],
                veh[i, 7], veh[i, 8], veh[i, 9], veh[i, 10], veh[i, 11], veh[i, 12], veh[i, 13],
                veh[i, 14], veh[i, 15], veh[i, 16], veh[i, 17], veh[i, 18], veh[i, 19], veh[i, 20],
                veh[i, 21], veh[i, 22], veh[i, 23], veh[i, 24], veh[i, 25], veh[i, 26], veh[i, 27],
                veh[i, 28])
        res = update((p[0, i], p[1, i], p[2, i]), (v[0, i], v[1, i], v[2, i]),
                     (eta[0, i], eta[1, i], eta[2, i]), (w[0, i], w[1, i], w[2, i]),
                     refp, refpsi, vrow, gt)
        ok[i] = res[0]
        c = res[1]
        cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = c[0], c[1], c[2], c[3]
        tz[i] = res[2]
        st = res[4]
        sat[i] = st[0] or st[1] or st[2] or st[3]
        sing[i] = False


_mv = jit.njit(_mv, inline="always")
still_air_drag_ned = jit.njit(still_air_drag_ned, inline="always")
attitude_from_thrust_axis = jit.njit(attitude_from_thrust_axis, inline="always")
attitude_moment = jit.njit(attitude_moment, inline="always")
update = jit.njit(update, inline="always")
_run_span = jit.njit(_run_span)
batch_update = jit.batch_loop(batch_update)
