"""The batched controller update compiled with numba: one loop over the runs, each run's update
in registers (the numpy form in :mod:`autopilot.control.batch` issues ~250 array operations a
step).

:func:`update` is :meth:`autopilot.control.batch.BatchController.update` (and so
``Controller.update`` with ``Allocator.allocate``, exact mode) written per run, expression by
expression in the scalar code's order, without fastmath; ``tests/test_batch_equality.py`` holds
it to the scalar controller (it runs whichever form is active) and ``tests/test_batch_world.py``
to the numpy form. ``available()`` is False without numba; the numpy form is used then.
"""

from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover
    numba = None


def available() -> bool:
    return numba is not None


def _allocate(tz, el, em, en, s, a, b, g1, g2, d, w1lo, w1hi, w2lo, w2hi, dm, sdm):
    """``Allocator.allocate`` (exact): (Omega1, Omega2, delta_cx, delta_cy, achieved T_z, L, M,
    N, saturated), scalars in and out (a cheap call)."""
    ok = True
    w1 = -1.0
    w2 = -1.0
    dcx = 0.0
    dcy = 0.0
    # inverse_exact (ERRATA); a failure (math error or a validity condition) leaves w1 = -1
    rho2 = (el * el + em * em) / (d * d)
    a0 = a * en / g1 - tz / s
    a1 = -a * g2 / g1
    aa = b * b - a1 * a1
    bb = -2.0 * a0 * a1
    disc = bb * bb + 4.0 * aa * (a0 * a0 + rho2)
    if disc < 0.0 or aa == 0.0:
        ok = False
    else:
        v2 = (-bb + math.sqrt(disc)) / (2.0 * aa)
        if a0 + a1 * v2 < 0.0 or abs(b) * v2 < math.sqrt(rho2) or v2 <= 0.0:
            ok = False
        else:
            v1 = (en - g2 * v2) / g1
            ax = -el / (d * b * v2)
            if abs(ax) > 1.0:
                ok = False
            else:
                vcx = math.asin(ax)
                ay = em / (d * b * v2 * math.cos(vcx))
                if abs(ay) > 1.0:
                    ok = False
                else:
                    w1, w2, dcx, dcy = v1, v2, vcx, math.asin(ay)
    if ok and w1lo <= w1 <= w1hi and w2lo <= w2 <= w2hi and -dm <= dcx <= dm \
            and -dm <= dcy <= dm:
        return math.sqrt(w1), math.sqrt(w2), dcx, dcy, tz, el, em, en, False
    k = math.cos(dcx) * math.cos(dcy) if w1 >= 0.0 else 1.0
    w2_roll = max(abs(el), abs(em) / math.cos(dm)) / (d * abs(b) * sdm)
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
        w2a = max(w2lo, (w1hi - c0) / c1)
        w2b = min(w2hi, (w1lo - c0) / c1)
        if w2a > w2b:
            w2a = w2b = 0.5 * (w2a + w2b)
        w2a = min(max(w2a, w2_roll), w2b)
        n0, n1 = g1 * c0, g1 * c1 + g2
        w2 = (en - n0) / n1
        sat_n = False
        if w2 < w2a:
            w2, sat_n = w2a, True
        elif w2 > w2b:
            w2, sat_n = w2b, True
        w1 = c0 + c1 * w2
        w1 = min(max(w1, w1lo), w1hi)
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
    o1 = math.sqrt(max(w1, 0.0))
    o2 = math.sqrt(max(w2, 0.0))
    q1, q2 = o1 * o1, o2 * o2
    cx, sx_ = math.cos(dcx), math.sin(dcx)
    cy, sy_ = math.cos(dcy), math.sin(dcy)
    return (o1, o2, dcx, dcy, s * a * q1 + s * b * cx * cy * q2, -d * b * sx_ * q2,
            d * b * sy_ * cx * q2, g1 * q1 + g2 * q2, sat_t or sat_n or sat_w or sat_d)


def _update(p, v, eta, w, tz_a, tzd_a, obs, obs_psi, refp, refpsi, veh, gk, flags, al,
            tzlim, ad, bd, yad, ybd, new_tz, new_tzd, new_obs, new_psi, cmd, ach, sat, sing):
    """Every run's ``Controller.update`` (see the module doc); writes the new state and the
    output arrays."""
    nr = p.shape[1]
    n = ad.shape[0]
    use_tanh, scalar_bound, yaw_obs = flags[0], flags[1], flags[2]
    kp0, kp1, kp2, kpsi0, cp, cpsi = gk[0], gk[1], gk[2], gk[3], gk[4], gk[5]
    mbar, f2, eps, epspsi, tzmin, tmax = gk[6], gk[7], gk[8], gk[9], gk[10], gk[11]
    detmin, ka, kr, dt = gk[12], gk[13], gk[14], gk[15]
    r_ = np.empty(3)
    d1 = np.empty(3)
    d2 = np.empty(3)
    d3 = np.empty(3)
    ph = np.empty(3)
    drift = np.empty(3)
    x1 = np.empty(3)
    chi = np.empty(3)
    for i in range(nr):
        m, g, jx, jy, jz, m3, deth = veh[0, i], veh[1, i], veh[2, i], veh[3, i], veh[4, i], \
            veh[5, i], veh[6, i]
        tz, tzd = tz_a[i], tzd_a[i]
        phi, theta, psi = eta[0, i], eta[1, i], eta[2, i]
        wx, wy, wz = w[0, i], w[1, i], w[2, i]
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cps, sps = math.cos(psi), math.sin(psi)
        R0, R1, R2 = ct * cps, sf * st * cps - cf * sps, cf * st * cps + sf * sps
        R3, R4, R5 = ct * sps, sf * st * sps + cf * cps, cf * st * sps - sf * cps
        R6, R7, R8 = -st, sf * ct, cf * ct
        for ax in range(3):
            d1[ax] = v[ax, i] - refp[1, ax]
            d2[ax] = obs[ax * n + 1, i]
            d3[ax] = obs[ax * n + 2, i]
            ph[ax] = obs[ax * n + 3, i] if n == 4 else 0.0
            r_[ax] = kp0 * (p[ax, i] - refp[0, ax]) + kp1 * d1[ax] + kp2 * d2[ax] + d3[ax]
        dpsi0 = np.fmod((psi - refpsi[0]) + math.pi, 2.0 * math.pi)  # glmav.frames.wrap_pi
        if dpsi0 <= 0.0:
            dpsi0 += 2.0 * math.pi
        dpsi0 -= math.pi
        dpsi1 = (sf * wy + cf * wz) / ct - refpsi[1]
        rpsi = kpsi0 * dpsi0 + dpsi1
        det = -tz * tz * cf / (m3 * jx * jy * jz * ct)
        singular = (abs(tz) < tzmin or abs(phi) > tmax or abs(theta) > tmax
                    or abs(det) < detmin * deth)
        if singular:
            tz_in = -m * g
            tau0 = -jx * (ka * phi + kr * wx)
            tau1 = -jy * (ka * theta + kr * wy)
            tau2 = -jz * kr * wz
            tzdd = 0.0
        else:
            gx = (jz - jy) * wy * wz / jx
            gy = (jx - jz) * wz * wx / jy
            b0 = (2.0 * tzd * wy + tz * (wz * wx - gy)) / m
            b1 = (-2.0 * tzd * wx + tz * (wz * wy + gx)) / m
            b2 = -tz * (wx * wx + wy * wy) / m
            drift[0] = R0 * b0 + R1 * b1 + R2 * b2
            drift[1] = R3 * b0 + R4 * b1 + R5 * b2
            drift[2] = R6 * b0 + R7 * b1 + R8 * b2
            phid = wx + (sf * wy + cf * wz) * st / ct
            thd = cf * wy - sf * wz
            ict2 = 1.0 / (ct * ct)
            qd = ((cf * phid * ct + sf * st * thd) * wy
                  + (-sf * phid * ct + cf * st * thd) * wz) * ict2
            gyy = (jx - jz) * wz * wx / jy
            gzz = (jy - jx) * wx * wy / jz
            ydrift = qd - (sf * gyy + cf * gzz) / ct
            a = abs(tz) * mbar
            for ax in range(3):
                if scalar_bound:
                    thp = (a / min(jx, jy) + f2) / m
                else:
                    ra, rb = (R1, R0) if ax == 0 else ((R4, R3) if ax == 1 else (R7, R6))
                    thp = (a * (abs(ra) * (1.0 / jx) + abs(rb) * (1.0 / jy)) + f2) / m
                if use_tanh:
                    rob = math.tanh(r_[ax] / eps)
                else:
                    rob = 1.0 if r_[ax] > 0.0 else (-1.0 if r_[ax] < 0.0 else 0.0)
                x1[ax] = (-drift[ax] - rob * thp - cp * r_[ax]
                          - (kp0 * d1[ax] + kp1 * d2[ax] + kp2 * d3[ax]) + refp[4, ax] - ph[ax])
            thpsi = mbar * (abs(sf) / jy + abs(cf) / jz) / ct
            if use_tanh:
                rob_psi = math.tanh(rpsi / epspsi)
            else:
                rob_psi = 1.0 if rpsi > 0.0 else (-1.0 if rpsi < 0.0 else 0.0)
            php = obs_psi[1, i] if yaw_obs else 0.0
            x2 = -ydrift - rob_psi * thpsi - cpsi * rpsi - kpsi0 * dpsi1 + refpsi[2] - php
            y0 = m * (R0 * x1[0] + R3 * x1[1] + R6 * x1[2])
            y1 = m * (R1 * x1[0] + R4 * x1[1] + R7 * x1[2])
            tzdd = m * (R2 * x1[0] + R5 * x1[1] + R8 * x1[2])
            uy = y0 / tz
            ux = -y1 / tz
            uz = (x2 * ct - sf * uy) / cf
            tau0, tau1, tau2 = jx * ux, jy * uy, jz * uz
            tz_in = tz
        (cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i], ach[0, i], ach[1, i], ach[2, i], ach[3, i],
         sat[i]) = _allocate(tz_in, tau0, tau1, tau2, al[0, i], al[1, i], al[2, i], al[3, i],
                             al[4, i], al[5, i], al[6, i], al[7, i], al[8, i], al[9, i],
                             al[10, i], al[11, i])
        sing[i] = singular
        if singular:
            tzh = -m * g
            new_tz[i] = tzh
            new_tzd[i] = 0.0
            k2 = tzh / m
            for ax in range(3):
                rc = (R2, R5, R8)[ax]
                base = ax * n
                new_obs[base, i] = d1[ax]
                if ax == 2:
                    new_obs[base + 1, i] = k2 * rc + g - refp[2, ax]
                else:
                    new_obs[base + 1, i] = k2 * rc - refp[2, ax]
                new_obs[base + 2, i] = (0.0 / m) * rc + k2 * (
                    (R0 * wy - R1 * wx) if ax == 0 else
                    ((R3 * wy - R4 * wx) if ax == 1 else (R6 * wy - R7 * wx))) - refp[3, ax]
                if n == 4:
                    new_obs[base + 3, i] = 0.0
            new_psi[0, i] = dpsi1
            new_psi[1, i] = 0.0
            continue
        t_a1, t_a2, t_a3 = ach[1, i], ach[2, i], ach[3, i]
        tz1 = tz + dt * tzd + 0.5 * dt * dt * tzdd
        tzd1 = tzd + dt * tzdd
        lo, hi = tzlim[0, i], tzlim[1, i]
        if tz1 < lo:
            tz1, tzd1 = lo, max(tzd1, 0.0)
        elif tz1 > hi:
            tz1, tzd1 = hi, min(tzd1, 0.0)
        new_tz[i] = tz1
        new_tzd[i] = tzd1
        cb0 = tz * t_a2 / (jy * m)
        cb1 = -tz * t_a1 / (jx * m)
        cb2 = tzdd / m
        chi[0] = R0 * cb0 + R1 * cb1 + R2 * cb2 + drift[0] - refp[4, 0]
        chi[1] = R3 * cb0 + R4 * cb1 + R5 * cb2 + drift[1] - refp[4, 1]
        chi[2] = R6 * cb0 + R7 * cb1 + R8 * cb2 + drift[2] - refp[4, 2]
        for ax in range(3):
            base = ax * n
            for r in range(n):
                acc = bd[r, 0] * d1[ax] + bd[r, 1] * chi[ax]
                for c in range(n):
                    acc += ad[r, c] * obs[base + c, i]
                new_obs[base + r, i] = acc
        if yaw_obs:
            chi_psi = ydrift + (sf * t_a2 / jy + cf * t_a3 / jz) / ct - refpsi[2]
            for r in range(2):
                acc = ybd[r, 0] * dpsi1 + ybd[r, 1] * chi_psi
                for c in range(2):
                    acc += yad[r, c] * obs_psi[c, i]
                new_psi[r, i] = acc
        else:
            new_psi[0, i] = obs_psi[0, i]
            new_psi[1, i] = obs_psi[1, i]


if numba is not None:
    _allocate = numba.njit(cache=True)(_allocate)
    _update = numba.njit(cache=True)(_update)


def update(ctrl, state, meas, ref):
    """Run the kernel for a BatchController ``ctrl``: (new state arrays, output arrays)."""
    nr = ctrl.n_runs
    obs_p = np.ascontiguousarray(state.obs_p)
    new_tz, new_tzd = np.empty(nr), np.empty(nr)
    new_obs, new_psi = np.empty_like(obs_p), np.empty((2, nr))
    cmd, ach = np.empty((4, nr)), np.empty((4, nr))
    sat, sing = np.empty(nr, dtype=np.bool_), np.empty(nr, dtype=np.bool_)
    k = ctrl._kernel_args
    _update(np.array(meas.p_ned_m), np.array(meas.v_ned_m_s), np.array(meas.eta_rad),
            np.array(meas.omega_frd_rad_s), np.ascontiguousarray(state.t_z_N),
            np.ascontiguousarray(state.t_z_dot_N_s), obs_p,
            np.ascontiguousarray(state.obs_psi), np.array(ref.p, dtype=float),
            np.array(ref.psi, dtype=float), k["veh"], k["gk"], k["flags"], k["al"], k["tzlim"],
            k["ad"], k["bd"], k["yad"], k["ybd"], new_tz, new_tzd, new_obs, new_psi, cmd, ach,
            sat, sing)
    return (new_tz, new_tzd, new_obs, new_psi), (cmd, ach[0], sat, sing)
