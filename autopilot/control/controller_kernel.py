"""``Controller.update`` compiled with numba: the controller update's one compiled form,
:func:`update`, which the single-vehicle controller runs and the batched controller's loop
(:mod:`autopilot.control.batch`) calls for each run.

:func:`update` is ``Controller.update_reference`` with ``Allocator.allocate`` (exact mode,
output feedback: the configurations :func:`covers` accepts) written for one vehicle in registers,
expression by expression in the order of the Python code (:mod:`autopilot.control.controller`,
which stays the reference and holds the paper's equations one function each), without fastmath,
so that its floats are the same bits: ``tests/twins/test_controller_kernel.py`` holds it to the
reference update with exact equality, ``tests/twins/test_batch_equality.py`` the batched controller
to it run by run.
Python's ``min``/``max`` are spelt out (:func:`_pymin`, :func:`_pymax`: the same choice on NaN)
and every division the Python allocation guards with ``except ZeroDivisionError`` is tested
before it is made.

Where the Python code would raise (``math.sin``/``cos``/``fmod`` of an infinite angle) the
kernel returns ``ok = False`` and the caller runs the Python update, which raises (a division by
zero raises ZeroDivisionError in both). Arguments: the measurement's four 3-vectors, T_z, T_z',
the observer states (a sequence of 3 n values, n = 3 or 4, and of 2), the reference's ``p``
(5 x 3) and ``psi`` (3), a vehicle row (:func:`vehicle_row`) and a gains row
(:func:`gains_row`); tuples of floats from both callers (the batched loop makes them from each
run's column; :func:`update` is inlined there). The tuple returned boxes to Python floats and
bools, cheaply (the controller's per-call cost is numba's argument dispatch, ~1 us).

:func:`update` is a sequence of stages, each its own inlined function: the libm calls on the
attitude (:func:`_angles`), the errors and the guard (:func:`_errors`), the robust terms
(:func:`_robusts`: tanh), the law (:func:`_law`), the allocation (:func:`_allocate`: its
exact inverse's arithmetic :func:`_inverse_pre`, its libm calls :func:`_inverse_angles`, the
limits :func:`_in_box`, the saturating search), the integration and observers
(:func:`_post`). The batched controller runs the same stages as separate passes over the runs,
the libm ones scalar and the others in vector instructions (:mod:`autopilot.control.batch`).
"""

from __future__ import annotations

import math

import numpy as np

from glmav import angle_kernel, jit

#: vehicle_row layout (nominal vehicle; the allocation's constants from Allocator)
VEHICLE_FIELDS = ("m", "g", "jx", "jy", "jz", "m3", "det_hover", "tz_lo", "tz_hi", "s", "a",
                  "b", "g1", "g2", "d", "w1lo", "w1hi", "w2lo", "w2hi", "dmax", "sdmax")
#: gains_row layout, then the observers' ZOH matrices (ad n x n, bd n x 2, yaw ad 2 x 2, bd 2 x 2)
GAIN_FIELDS = ("kp0", "kp1", "kp2", "kpsi0", "cp", "cpsi", "mbar", "f2bar", "epsp", "epspsi",
               "tzmin", "tiltmax", "detmin", "safe_katt", "safe_krate", "dt", "tanh",
               "scalar_bound", "yaw_observer")
_NG = len(GAIN_FIELDS)


def covers(gains) -> bool:
    """True when :func:`update` implements this preset (output feedback, exact allocation)."""
    return gains.feedback == "output" and gains.allocation == "exact"


def vehicle_row(allocator, m: float, g: float, j: tuple, det_hover: float) -> np.ndarray:
    """The constants of one nominal vehicle (:data:`VEHICLE_FIELDS`), the floats the Python
    controller uses: ``m ** 3`` as ``det_c_eq35`` computes it, the allocator's own."""
    al = allocator
    lo, hi = al.thrust_range()
    return np.array([m, g, j[0], j[1], j[2], m ** 3, det_hover, lo, hi, al._s, al._a, al._b,
                     al._g1, al._g2, al._d, al._w1lo, al._w1hi, al._w2lo, al._w2hi, al._dmax,
                     al._sdmax], dtype=np.float64)


def gains_row(gains, dt: float, observer, yaw_observer) -> np.ndarray:
    """The shared constants (:data:`GAIN_FIELDS`) and the observers' ZOH matrices."""
    g = gains
    head = [g.kp0_per_s3, g.kp1_per_s2, g.kp2_per_s, g.kpsi0_per_s, g.cp_per_s, g.cpsi_per_s,
            g.mbar_Nm, g.f2bar_N_per_s2, g.epsp_m_s3, g.epspsi_rad_s, g.tzmin_N, g.tiltmax_rad,
            g.detmin_ratio, g.safe_katt_s2, g.safe_krate_s, dt,
            float(g.robust_fn == "tanh"), float(g.theta_p_bound == "scalar"),
            float(yaw_observer is not None)]
    yad = yaw_observer.ad if yaw_observer is not None else np.zeros((2, 2))
    ybd = yaw_observer.bd if yaw_observer is not None else np.zeros((2, 2))
    return np.concatenate([np.array(head, dtype=np.float64), observer.ad.ravel(),
                           observer.bd.ravel(), yad.ravel(), ybd.ravel()])


def _pymax(a, b):
    """Python's ``max(a, b)``: a unless b > a."""
    return b if b > a else a


def _pymin(a, b):
    """Python's ``min(a, b)``: a unless b < a."""
    return b if b < a else a


def reference_tuples(rp):
    """The reference's ``p`` (5 x 3 tuple) from its (5, 3) array: a batched loop's iteration
    makes it (numba's parallel loops take arrays, the updates are written on tuples)."""
    return ((rp[0, 0], rp[0, 1], rp[0, 2]), (rp[1, 0], rp[1, 1], rp[1, 2]),
            (rp[2, 0], rp[2, 1], rp[2, 2]), (rp[3, 0], rp[3, 1], rp[3, 2]),
            (rp[4, 0], rp[4, 1], rp[4, 2]))


def _inverse_pre(tz, el, em, en, veh):
    """``inverse_exact`` (ERRATA) up to its first libm call: (ok, Omega1^2, Omega2^2, the sine
    of delta_cx); ok is False where Python raises (ValueError, ZeroDivisionError) or the
    solution is not admissible."""
    s, a, b, g1, g2, d = veh[9], veh[10], veh[11], veh[12], veh[13], veh[14]
    if d * d == 0.0 or g1 == 0.0 or s == 0.0:
        return False, -1.0, -1.0, 0.0
    rho2 = (el * el + em * em) / (d * d)
    a0 = a * en / g1 - tz / s
    a1 = -a * g2 / g1
    aa = b * b - a1 * a1
    bb = -2.0 * a0 * a1
    disc = bb * bb + 4.0 * aa * (a0 * a0 + rho2)
    if disc < 0.0 or 2.0 * aa == 0.0:
        return False, -1.0, -1.0, 0.0
    v2 = (-bb + math.sqrt(disc)) / (2.0 * aa)
    if a0 + a1 * v2 < 0.0 or abs(b) * v2 < math.sqrt(rho2) or v2 <= 0.0:
        return False, -1.0, -1.0, 0.0
    v1 = (en - g2 * v2) / g1
    dbv = d * b * v2
    if dbv == 0.0:
        return False, -1.0, -1.0, 0.0
    ax = -el / dbv
    if abs(ax) > 1.0:
        return False, -1.0, -1.0, 0.0
    return True, v1, v2, ax


def _inverse_angles(v2, ax, em, veh):
    """The rest of ``inverse_exact``, its libm calls: (ok, delta_cx, delta_cy)."""
    b, d = veh[11], veh[14]
    vcx = math.asin(ax)
    dby = d * b * v2 * math.cos(vcx)
    if dby == 0.0:
        return False, 0.0, 0.0
    ay = em / dby
    if abs(ay) > 1.0:
        return False, 0.0, 0.0
    return True, vcx, math.asin(ay)


def _in_box(w1, w2, dcx, dcy, veh):
    """The exact solution within the actuator limits (the allocation keeps it as it is)."""
    w1lo, w1hi, w2lo, w2hi, dm = veh[15], veh[16], veh[17], veh[18], veh[19]
    return w1lo <= w1 <= w1hi and w2lo <= w2 <= w2hi and -dm <= dcx <= dm and -dm <= dcy <= dm


def _allocate(tz, el, em, en, veh):
    """``Allocator.allocate`` (exact): ((Omega1, Omega2, delta_cx, delta_cy), achieved
    (T_z, L, M, N), (thrust, yaw, omega, delta) saturation flags)."""
    s, a, b, g1, g2, d = veh[9], veh[10], veh[11], veh[12], veh[13], veh[14]
    w1lo, w1hi, w2lo, w2hi, dm, sdm = veh[15], veh[16], veh[17], veh[18], veh[19], veh[20]
    w1 = -1.0
    w2 = -1.0
    dcx = 0.0
    dcy = 0.0
    ok, v1, v2, ax = _inverse_pre(tz, el, em, en, veh)
    if ok:
        ok, vcx, vcy = _inverse_angles(v2, ax, em, veh)
        if ok:
            w1, w2, dcx, dcy = v1, v2, vcx, vcy
    if _in_box(w1, w2, dcx, dcy, veh):
        return ((math.sqrt(w1), math.sqrt(w2), dcx, dcy), (tz, el, em, en),
                (False, False, False, False))
    k = math.cos(dcx) * math.cos(dcy) if w1 >= 0.0 else 1.0
    w2_roll = _pymax(abs(el), abs(em) / math.cos(dm)) / (d * abs(b) * sdm)
    sat_t = sat_n = sat_d = False
    for _ in range(4):
        # _relax
        bk = b * k
        lo = s * a * w1hi + s * b * k * w2hi
        hi = s * a * w1lo + s * b * k * w2lo
        tzc = tz
        sat_t = False
        if tzc < lo:
            tzc, sat_t = lo, True
        elif tzc > hi:
            tzc, sat_t = hi, True
        c0, c1 = tzc / (s * a), -bk / a
        w2a = _pymax(w2lo, (w1hi - c0) / c1)
        w2b = _pymin(w2hi, (w1lo - c0) / c1)
        if w2a > w2b:
            w2a = w2b = 0.5 * (w2a + w2b)
        w2a = _pymin(_pymax(w2a, w2_roll), w2b)
        n0, n1 = g1 * c0, g1 * c1 + g2
        w2 = (en - n0) / n1
        sat_n = False
        if w2 < w2a:
            w2, sat_n = w2a, True
        elif w2 > w2b:
            w2, sat_n = w2b, True
        w1 = c0 + c1 * w2
        w1 = _pymin(_pymax(w1, w1lo), w1hi)
        # _angles
        db = d * b * w2
        if db == 0.0:
            dcx, dcy, sat_d = 0.0, 0.0, el != 0.0 or em != 0.0
        else:
            sat_d = False
            sx = -el / db
            if sx > sdm:
                sx, sat_d = sdm, True
            elif sx < -sdm:
                sx, sat_d = -sdm, True
            dcx = math.asin(sx)
            sy = em / (db * math.cos(dcx))
            if sy > sdm:
                sy, sat_d = sdm, True
            elif sy < -sdm:
                sy, sat_d = -sdm, True
            dcy = math.asin(sy)
        k = math.cos(dcx) * math.cos(dcy)
    sat_w = w1 <= w1lo or w1 >= w1hi or w2 <= w2lo or w2 >= w2hi
    o1 = math.sqrt(_pymax(w1, 0.0))
    o2 = math.sqrt(_pymax(w2, 0.0))
    # forward_exact: rotor_thrust_eq5 [2], rotor_moments_eq10
    q1, q2 = o1 * o1, o2 * o2
    sx_, cx = math.sin(dcx), math.cos(dcx)
    sy_, cy = math.sin(dcy), math.cos(dcy)
    db = d * b
    return ((o1, o2, dcx, dcy),
            (s * a * q1 + s * b * cx * cy * q2, -db * sx_ * q2, db * sy_ * cx * q2,
             g1 * q1 + g2 * q2),
            (sat_t, sat_n, sat_w, sat_d))


def _zoh_row(gk, r, n, y, c, x0, x1, x2, x3):
    """Row r of ``ZohObserver.step`` on one axis: bd0 y + bd1 c + ad0 x0 + ... (n terms),
    left to right. The matrices follow the gains in ``gk``: ad (n x n), then bd (n x 2)."""
    ia = _NG + r * n
    ib = _NG + n * n + 2 * r
    acc = gk[ib] * y + gk[ib + 1] * c + gk[ia] * x0 + gk[ia + 1] * x1
    if n > 2:
        acc += gk[ia + 2] * x2
    if n > 3:
        acc += gk[ia + 3] * x3
    return acc


def _robust(r, eps, use_tanh):
    """``robust_eq43``: tanh(r/eps) or sgn(r) (as a float: the same products)."""
    if use_tanh:
        return math.tanh(r / eps)
    return 1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0)


def _declined():
    """The update's answer where the kernel cannot take a step (``ok`` False)."""
    z3 = (0.0, 0.0, 0.0)
    return (False, False, (0.0, 0.0, 0.0, 0.0), 0.0, z3, (False, False, False, False), 0.0,
            0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0),
            0.0, z3, z3, 0.0, z3, z3, z3, 0.0)


def _angles(eta, psi_d):
    """The update's libm calls on the attitude: (ok, (cos phi, sin phi, cos theta, sin theta,
    cos psi, sin psi, fmod(psi - psi_d + pi, 2 pi))); ok is False where Python's math.cos /
    math.fmod raise ValueError (an infinite angle): the caller runs Python."""
    phi, theta, psi = eta[0], eta[1], eta[2]
    wrap_arg = psi - psi_d + math.pi
    if math.isinf(phi) or math.isinf(theta) or math.isinf(psi) or math.isinf(wrap_arg):
        return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cps, sps = math.cos(psi), math.sin(psi)
    return True, (cf, sf, ct, st, cps, sps, angle_kernel.fmod_two_pi(wrap_arg))  # as math.fmod


def _errors(tr, p, v, eta, w, tz, obs, refp, refpsi, veh, gk):
    """The tracking errors from the attitude's sines and cosines ``tr`` (:func:`_angles`):
    (singular, rotation rows (9), d0, d1, d2, d3, Phi_p-hat, r_p (3-tuples), dpsi1, r_psi)."""
    m3, deth = veh[5], veh[6]
    jx, jy, jz = veh[2], veh[3], veh[4]
    kp0, kp1, kp2, kpsi0 = gk[0], gk[1], gk[2], gk[3]
    tzmin, tmax, detmin = gk[10], gk[11], gk[12]
    n = len(obs) // 3
    phi, theta = eta[0], eta[1]
    wy, wz = w[1], w[2]
    cf, sf, ct, st, cps, sps, a_ = tr
    # rotation_rows
    r0, r1, r2 = ct * cps, sf * st * cps - cf * sps, cf * st * cps + sf * sps
    r3, r4, r5 = ct * sps, sf * st * sps + cf * cps, cf * st * sps - sf * cps
    r6, r7, r8 = -st, sf * ct, cf * ct
    # tracking_errors_eq15_18 (d0, d1); d2, d3 (and Phi_p) from the observer (Eq. 45)
    d0x, d0y, d0z = p[0] - refp[0][0], p[1] - refp[0][1], p[2] - refp[0][2]
    d1x, d1y, d1z = v[0] - refp[1][0], v[1] - refp[1][1], v[2] - refp[1][2]
    d2x, d2y, d2z = obs[1], obs[n + 1], obs[2 * n + 1]
    d3x, d3y, d3z = obs[2], obs[n + 2], obs[2 * n + 2]
    if n == 4:
        phx, phy, phz = obs[n - 1], obs[2 * n - 1], obs[3 * n - 1]
    else:
        phx, phy, phz = 0.0, 0.0, 0.0
    # filtered_error_eq16
    rx = kp0 * d0x + kp1 * d1x + kp2 * d2x + d3x
    ry = kp0 * d0y + kp1 * d1y + kp2 * d2y + d3y
    rz = kp0 * d0z + kp1 * d1z + kp2 * d2z + d3z
    # yaw_errors_eq22_25 (wrap_pi), filtered_yaw_error_eq23, det_c_eq35
    if a_ <= 0.0:
        a_ += 2.0 * math.pi
    dpsi0 = a_ - math.pi
    dpsi1 = (sf * wy + cf * wz) / ct - refpsi[1]
    rpsi = kpsi0 * dpsi0 + dpsi1
    det = -tz * tz * cf / (m3 * jx * jy * jz * ct)
    singular = (abs(tz) < tzmin or abs(phi) > tmax or abs(theta) > tmax
                or abs(det) < detmin * deth)
    return (singular, (r0, r1, r2, r3, r4, r5, r6, r7, r8), (d0x, d0y, d0z), (d1x, d1y, d1z),
            (d2x, d2y, d2z), (d3x, d3y, d3z), (phx, phy, phz), (rx, ry, rz), dpsi1, rpsi)


def _singular(e, eta, w, refp, veh, gk, n):
    """The update where the guard trips (``safe_moments``, allocation at -m g, observers at the
    model's values); ``e`` = :func:`_errors`, ``n`` the observer's states per axis."""
    m, g, jx, jy, jz = veh[0], veh[1], veh[2], veh[3], veh[4]
    ka, kr = gk[13], gk[14]
    phi, theta = eta[0], eta[1]
    wx, wy, wz = w[0], w[1], w[2]
    z3 = (0.0, 0.0, 0.0)
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = e[1]
    d1x, d1y, d1z = e[3]
    dpsi1 = e[8]
    tzh = -m * g
    tau = (-jx * (ka * phi + kr * wx), -jy * (ka * theta + kr * wy), -jz * kr * wz)
    cmd, ach, sat = _allocate(tzh, tau[0], tau[1], tau[2], veh)
    k = tzh / m
    kd = 0.0 / m
    e2x, e2y, e2z = k * r2 - refp[2][0], k * r5 - refp[2][1], k * r8 + g - refp[2][2]
    e3x = kd * r2 + k * (r0 * wy - r1 * wx) - refp[3][0]
    e3y = kd * r5 + k * (r3 * wy - r4 * wx) - refp[3][1]
    e3z = kd * r8 + k * (r6 * wy - r7 * wx) - refp[3][2]
    if n == 4:
        ob = (d1x, e2x, e3x, 0.0, d1y, e2y, e3y, 0.0, d1z, e2z, e3z, 0.0)
    else:
        ob = (d1x, e2x, e3x, d1y, e2y, e3y, d1z, e2z, e3z, 0.0, 0.0, 0.0)
    return (True, True, cmd, ach[0], (ach[1], ach[2], ach[3]), sat, tzh, 0.0, ob,
            (dpsi1, 0.0), 0.0, tau, e[7], e[9], z3, z3, z3, 0.0)


def _robusts(r, rpsi, gk):
    """``robust_eq43`` of the three filtered errors and the yaw's (libm's tanh, or sgn)."""
    eps, epspsi, use_tanh = gk[8], gk[9], gk[16] != 0.0
    return (_robust(r[0], eps, use_tanh), _robust(r[1], eps, use_tanh),
            _robust(r[2], eps, use_tanh), _robust(rpsi, epspsi, use_tanh))


def _law(tr, e, rb, w, tz, tzd, obs_psi, refp, refpsi, veh, gk):
    """The law from the errors ``e`` (:func:`_errors`) and the robust terms ``rb``
    (:func:`_robusts`): (tau (3), T_z'', the snap drift (3), the yaw drift)."""
    m, jx, jy, jz = veh[0], veh[2], veh[3], veh[4]
    kp0, kp1, kp2, kpsi0, cp, cpsi = gk[0], gk[1], gk[2], gk[3], gk[4], gk[5]
    mbar, f2 = gk[6], gk[7]
    scalar_bound, yaw_obs = gk[17] != 0.0, gk[18] != 0.0
    wx, wy, wz = w[0], w[1], w[2]
    cf, sf, ct, st = tr[0], tr[1], tr[2], tr[3]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = e[1]
    d1x, d1y, d1z = e[3]
    d2x, d2y, d2z = e[4]
    d3x, d3y, d3z = e[5]
    phx, phy, phz = e[6]
    rx, ry, rz = e[7]
    dpsi1, rpsi = e[8], e[9]
    # snap_drift_eq20
    gx = (jz - jy) * wy * wz / jx
    gy = (jx - jz) * wz * wx / jy
    b0 = (2.0 * tzd * wy + tz * (wz * wx - gy)) / m
    b1 = (-2.0 * tzd * wx + tz * (wz * wy + gx)) / m
    b2 = -tz * (wx * wx + wy * wy) / m
    drx = r0 * b0 + r1 * b1 + r2 * b2
    dry = r3 * b0 + r4 * b1 + r5 * b2
    drz = r6 * b0 + r7 * b1 + r8 * b2
    # yaw_drift_eq26
    phid = wx + (sf * wy + cf * wz) * st / ct
    thd = cf * wy - sf * wz
    ict2 = 1.0 / (ct * ct)
    qd = ((cf * phid * ct + sf * st * thd) * wy + (-sf * phid * ct + cf * st * thd) * wz) * ict2
    gy2 = (jx - jz) * wz * wx / jy
    gz2 = (jy - jx) * wx * wy / jz
    ydrift = qd - (sf * gy2 + cf * gz2) / ct
    # theta_p_errata2
    a = abs(tz) * mbar
    if scalar_bound:
        thx = (a / _pymin(jx, jy) + f2) / m
        thy = thx
        thz = thx
    else:
        ix, iy = 1.0 / jx, 1.0 / jy
        thx = (a * (abs(r1) * ix + abs(r0) * iy) + f2) / m
        thy = (a * (abs(r4) * ix + abs(r3) * iy) + f2) / m
        thz = (a * (abs(r7) * ix + abs(r6) * iy) + f2) / m
    # x1_eq34_46 with robust_eq43
    robx, roby, robz, robpsi = rb
    pd4 = refp[4]
    x1x = (-drx - robx * thx - cp * rx - (kp0 * d1x + kp1 * d2x + kp2 * d3x) + pd4[0] - phx)
    x1y = (-dry - roby * thy - cp * ry - (kp0 * d1y + kp1 * d2y + kp2 * d3y) + pd4[1] - phy)
    x1z = (-drz - robz * thz - cp * rz - (kp0 * d1z + kp1 * d2z + kp2 * d3z) + pd4[2] - phz)
    # theta_psi_errata3, x2_eq34_46
    thpsi = mbar * (abs(sf) / jy + abs(cf) / jz) / ct
    php = obs_psi[1] if yaw_obs else 0.0
    x2 = (-ydrift - robpsi * thpsi - cpsi * rpsi - kpsi0 * dpsi1 + refpsi[2] - php)
    # solve_eq33
    y0 = m * (r0 * x1x + r3 * x1y + r6 * x1z)
    y1 = m * (r1 * x1x + r4 * x1y + r7 * x1z)
    tzdd = m * (r2 * x1x + r5 * x1y + r8 * x1z)
    uy = y0 / tz
    ux = -y1 / tz
    uz = (x2 * ct - sf * uy) / cf
    return (jx * ux, jy * uy, jz * uz), tzdd, (drx, dry, drz), ydrift


def _post(tr, e, lw, cmd, ach, sat, tz, tzd, obs, obs_psi, refp, refpsi, veh, gk):
    """The update after the allocation: T_z, T_z' over one period with anti-windup, chi
    (Eq. 37) with the achieved moments, the observers (Eq. 38): the update's answer."""
    m, jx, jy, jz = veh[0], veh[2], veh[3], veh[4]
    dt, yaw_obs = gk[15], gk[18] != 0.0
    n = len(obs) // 3
    cf, sf, ct = tr[0], tr[1], tr[2]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = e[1]
    d1x, d1y, d1z = e[3]
    dpsi1 = e[8]
    tau, tzdd, dr, ydrift = lw
    drx, dry, drz = dr
    pd4 = refp[4]
    ta0, ta1, ta2 = ach[1], ach[2], ach[3]
    # T_z, T_z' over one period, anti-windup
    tz1 = tz + dt * tzd + 0.5 * dt * dt * tzdd
    tzd1 = tzd + dt * tzdd
    if tz1 < veh[7]:
        tz1, tzd1 = veh[7], _pymax(tzd1, 0.0)
    elif tz1 > veh[8]:
        tz1, tzd1 = veh[8], _pymin(tzd1, 0.0)
    # chi_eq37 with the achieved moments, then ZohObserver.step
    cb0 = tz * ta1 / (jy * m)
    cb1 = -tz * ta0 / (jx * m)
    cb2 = tzdd / m
    chx = r0 * cb0 + r1 * cb1 + r2 * cb2 + drx - pd4[0]
    chy = r3 * cb0 + r4 * cb1 + r5 * cb2 + dry - pd4[1]
    chz = r6 * cb0 + r7 * cb1 + r8 * cb2 + drz - pd4[2]
    ox = (obs[0], obs[1], obs[2], obs[n - 1] if n == 4 else 0.0)
    oy = (obs[n], obs[n + 1], obs[n + 2], obs[2 * n - 1] if n == 4 else 0.0)
    oz = (obs[2 * n], obs[2 * n + 1], obs[2 * n + 2], obs[3 * n - 1] if n == 4 else 0.0)
    nx = (_zoh_row(gk, 0, n, d1x, chx, ox[0], ox[1], ox[2], ox[3]),
          _zoh_row(gk, 1, n, d1x, chx, ox[0], ox[1], ox[2], ox[3]),
          _zoh_row(gk, 2, n, d1x, chx, ox[0], ox[1], ox[2], ox[3]),
          _zoh_row(gk, 3, n, d1x, chx, ox[0], ox[1], ox[2], ox[3]) if n == 4 else 0.0)
    ny = (_zoh_row(gk, 0, n, d1y, chy, oy[0], oy[1], oy[2], oy[3]),
          _zoh_row(gk, 1, n, d1y, chy, oy[0], oy[1], oy[2], oy[3]),
          _zoh_row(gk, 2, n, d1y, chy, oy[0], oy[1], oy[2], oy[3]),
          _zoh_row(gk, 3, n, d1y, chy, oy[0], oy[1], oy[2], oy[3]) if n == 4 else 0.0)
    nz = (_zoh_row(gk, 0, n, d1z, chz, oz[0], oz[1], oz[2], oz[3]),
          _zoh_row(gk, 1, n, d1z, chz, oz[0], oz[1], oz[2], oz[3]),
          _zoh_row(gk, 2, n, d1z, chz, oz[0], oz[1], oz[2], oz[3]),
          _zoh_row(gk, 3, n, d1z, chz, oz[0], oz[1], oz[2], oz[3]) if n == 4 else 0.0)
    if n == 4:
        ob = (nx[0], nx[1], nx[2], nx[3], ny[0], ny[1], ny[2], ny[3], nz[0], nz[1], nz[2], nz[3])
    else:
        ob = (nx[0], nx[1], nx[2], ny[0], ny[1], ny[2], nz[0], nz[1], nz[2], 0.0, 0.0, 0.0)
    if yaw_obs:
        # yaw_chi_eq26, then the yaw observer (2 states, chi on row 0)
        chi_psi = ydrift + (sf * ta1 / jy + cf * ta2 / jz) / ct - refpsi[2]
        o0, o1 = obs_psi[0], obs_psi[1]
        ib = _NG + n * n + 2 * n + 4
        ia = _NG + n * n + 2 * n
        psi_new = (gk[ib] * dpsi1 + gk[ib + 1] * chi_psi + gk[ia] * o0 + gk[ia + 1] * o1,
                   gk[ib + 2] * dpsi1 + gk[ib + 3] * chi_psi + gk[ia + 2] * o0
                   + gk[ia + 3] * o1)
    else:
        psi_new = (obs_psi[0], obs_psi[1])
    return (True, False, cmd, ach[0], (ta0, ta1, ta2), sat, tz1, tzd1, ob, psi_new, tzdd,
            tau, e[7], e[9], e[4], e[5], e[6], obs_psi[1])


def update(p, v, eta, w, tz, tzd, obs, obs_psi, refp, refpsi, veh, gk):
    """One ``Controller.update`` (see the module doc). Returns (ok, singular, command,
    achieved T_z, achieved (L, M, N), saturation flags, new T_z, new T_z', new observer state
    (12 values, the first 3 n used), new yaw observer state, T_z'', tau, r_p, r_psi, and the
    output's delta_p2-hat, delta_p3-hat, Phi_p-hat, Phi_psi-hat). Its stages (:func:`_angles`,
    :func:`_errors`, :func:`_robusts`, :func:`_law`, :func:`_allocate`, :func:`_post`) are
    the ones the batched controller runs as separate passes over the runs."""
    ok, tr = _angles(eta, refpsi[0])
    if not ok:
        return _declined()
    e = _errors(tr, p, v, eta, w, tz, obs, refp, refpsi, veh, gk)
    if e[0]:
        return _singular(e, eta, w, refp, veh, gk, len(obs) // 3)
    lw = _law(tr, e, _robusts(e[7], e[9], gk), w, tz, tzd, obs_psi, refp, refpsi, veh, gk)
    tau = lw[0]
    cmd, ach, sat = _allocate(tz, tau[0], tau[1], tau[2], veh)
    return _post(tr, e, lw, cmd, ach, sat, tz, tzd, obs, obs_psi, refp, refpsi, veh, gk)


def _hold(res, held):
    """The new state of an update's answer ``res`` (T_z, T_z', the observer's first
    ``len(held) - 4`` values, the yaw observer's 2) into ``held``, where the next
    :func:`update_held` takes it from."""
    no = held.shape[0] - 4
    held[0] = res[6]
    held[1] = res[7]
    ob = res[8]
    for i in range(no):
        held[2 + i] = ob[i]
    held[2 + no] = res[9][0]
    held[3 + no] = res[9][1]


def update_into(p, v, eta, w, tz, tzd, obs, obs_psi, refp, refpsi, veh, gk, held):
    """:func:`update`, and its new state (when ``ok``) written into ``held`` (float64,
    2 + len(obs) + 2: T_z, T_z', the observer, the yaw observer) for :func:`update_held`."""
    res = update(p, v, eta, w, tz, tzd, obs, obs_psi, refp, refpsi, veh, gk)
    if res[0]:
        _hold(res, held)
    return res


def update_held9(p, v, eta, w, refp, refpsi, held, veh, gk):
    """:func:`update_into` from the state in ``held`` (13 values: the observer's 9, n = 3):
    the single-vehicle controller's step while its state stays the one the last step
    returned, which then crosses into the kernel as one array instead of four tuples."""
    obs = (held[2], held[3], held[4], held[5], held[6], held[7], held[8], held[9], held[10])
    res = update(p, v, eta, w, held[0], held[1], obs, (held[11], held[12]), refp, refpsi, veh,
                 gk)
    if res[0]:
        _hold(res, held)
    return res


def update_held12(p, v, eta, w, refp, refpsi, held, veh, gk):
    """:func:`update_held9` for the extended observer (16 values: the observer's 12, n = 4)."""
    obs = (held[2], held[3], held[4], held[5], held[6], held[7], held[8], held[9], held[10],
           held[11], held[12], held[13])
    res = update(p, v, eta, w, held[0], held[1], obs, (held[14], held[15]), refp, refpsi, veh,
                 gk)
    if res[0]:
        _hold(res, held)
    return res


reference_tuples = jit.njit(reference_tuples, inline="always")
_inverse_pre = jit.njit(_inverse_pre, inline="always")
_inverse_angles = jit.njit(_inverse_angles, inline="always")
_in_box = jit.njit(_in_box, inline="always")
_allocate = jit.njit(_allocate)
_pymax = jit.njit(_pymax, inline="always")
_pymin = jit.njit(_pymin, inline="always")
_zoh_row = jit.njit(_zoh_row, inline="always")
_robust = jit.njit(_robust, inline="always")
_declined = jit.njit(_declined, inline="always")
_angles = jit.njit(_angles, inline="always")
_errors = jit.njit(_errors, inline="always")
_singular = jit.njit(_singular, inline="always")
_robusts = jit.njit(_robusts, inline="always")
_law = jit.njit(_law, inline="always")
_post = jit.njit(_post, inline="always")
update = jit.njit(update, inline="always")
_hold = jit.njit(_hold, inline="always")
update_into = jit.njit(update_into)
update_held9 = jit.njit(update_held9)
update_held12 = jit.njit(update_held12)
