"""The batched world's RK4 step compiled with numba: one loop over the vehicles, every vehicle's
four stages in registers (``bench/bench_campaign.py``: ~17x the numpy form of the model step).

:func:`rk4_step` is :meth:`sitl.batch.BatchRK4.step` (and so ``sitl.model._rk4`` of
:func:`sitl.model._stage`) written per vehicle, expression by expression in the scalar code's
order, without fastmath: the numbers are those of the numpy form (``tests/test_batch_world.py``
checks the two against each other, ``tests/test_batch_equality.py`` the engine against the
scalar path). ``available()`` is False when numba cannot be imported; :mod:`sitl.batch` then uses
its numpy form.
"""

from __future__ import annotations

import math

import numpy as np

from glmav import jit


def available() -> bool:
    return jit.available()


def _rk4(x0, dt, w1c, w2c, cmd1, cmd2, lag, inv_tau, tx2, ty2, tz2, l2, m2, sa, g1, g2, dk,
         kx, ky, kz, mg, im, ex, ey, ez, ijx, ijy, ijz, mext, fext, wind, xn):
    """RK4 of every vehicle (``BatchRK4.step`` of ``sitl.batch.derivative``) into xn (15, N):
    per vehicle, the four stages in one loop over registers (no call per stage)."""
    n = x0.shape[1]
    k = np.empty((4, 15))
    x = np.empty(15)
    st = np.empty(15)
    h = 0.5 * dt
    h6 = dt / 6.0
    for i in range(n):
        for j in range(15):
            x[j] = x0[j, i]
        is_lag = lag[i]
        c1, c2, itau = cmd1[i], cmd2[i], inv_tau[i]
        ctx2, cty2, ctz2, cl2, cm2 = tx2[i], ty2[i], tz2[i], l2[i], m2[i]
        csa, cg1, cg2, cdk = sa[i], g1[i], g2[i], dk[i]
        ckx, cky, ckz, m_g, inv_m = kx[i], ky[i], kz[i], mg[i], im[i]
        cex, cey, cez, cjx, cjy, cjz = ex[i], ey[i], ez[i], ijx[i], ijy[i], ijz[i]
        mx, my, mz = mext[0, i], mext[1, i], mext[2, i]
        fn, fe, fd = fext[0, i], fext[1, i], fext[2, i]
        wn, we, wd = wind[0, i], wind[1, i], wind[2, i]
        for stage in range(4):
            if stage == 0:
                for j in range(15):
                    st[j] = x[j]
            elif stage == 3:
                for j in range(15):
                    st[j] = k[2, j] * dt + x[j]
            else:
                for j in range(15):
                    st[j] = k[stage - 1, j] * h + x[j]
            out = k[stage]
            vx, vy, vz = st[3], st[4], st[5]
            qw, qx, qy, qz = st[6], st[7], st[8], st[9]
            wp, wq, wr = st[10], st[11], st[12]
            if is_lag:
                o1, o2 = st[13], st[14]
                w1, w2 = o1 * o1, o2 * o2
                out[13] = (c1 - o1) * itau
                out[14] = (c2 - o2) * itau
            else:
                w1, w2 = w1c[i], w2c[i]
                out[13] = 0.0
                out[14] = 0.0
            tx = ctx2 * w2
            ty = cty2 * w2
            tz = csa * w1 + ctz2 * w2
            gl = cl2 * w2 + mx
            gm = cm2 * w2 + my
            gn = (cg1 * w1 + cg2 * w2) + mz
            vi = math.sqrt(abs(tz) * cdk)
            fwr_z = ckz * vi * math.sqrt(vi * vi)
            s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
            xx, yy, zz = s * qx * qx, s * qy * qy, s * qz * qz
            xy, xz, yz = s * qx * qy, s * qx * qz, s * qy * qz
            wx_, wy_, wz_ = s * qw * qx, s * qw * qy, s * qw * qz
            r00, r01, r02 = 1.0 - yy - zz, xy - wz_, xz + wy_
            r10, r11, r12 = xy + wz_, 1.0 - xx - zz, yz - wx_
            r20, r21, r22 = xz - wy_, yz + wx_, 1.0 - xx - yy
            ax = (0.0 - (r00 * vx + r10 * vy + r20 * vz)) + (r00 * wn + r10 * we + r20 * wd)
            ay = (0.0 - (r01 * vx + r11 * vy + r21 * vz)) + (r01 * wn + r11 * we + r21 * wd)
            az = (vi - (r02 * vx + r12 * vy + r22 * vz)) + (r02 * wn + r12 * we + r22 * wd)
            nrm = math.sqrt(ax * ax + ay * ay + az * az)
            fbx = (ckx * ax * nrm - 0.0) + r00 * fn + r10 * fe + r20 * fd
            fby = (cky * ay * nrm - 0.0) + r01 * fn + r11 * fe + r21 * fd
            fbz = (ckz * az * nrm - fwr_z) + r02 * fn + r12 * fe + r22 * fd
            sg = 2.0 * m_g / (qw * qw + qx * qx + qy * qy + qz * qz)
            fx = (tx + sg * (qx * qz - qw * qy)) + fbx
            fy = (ty + sg * (qy * qz + qw * qx)) + fby
            fz = (tz + (m_g - sg * (qx * qx + qy * qy))) + fbz
            out[0], out[1], out[2] = vx, vy, vz
            out[3] = (r00 * fx + r01 * fy + r02 * fz) * inv_m
            out[4] = (r10 * fx + r11 * fy + r12 * fz) * inv_m
            out[5] = (r20 * fx + r21 * fy + r22 * fz) * inv_m
            out[6] = 0.5 * (-qx * wp - qy * wq - qz * wr)
            out[7] = 0.5 * (qw * wp + qy * wr - qz * wq)
            out[8] = 0.5 * (qw * wq - qx * wr + qz * wp)
            out[9] = 0.5 * (qw * wr + qx * wq - qy * wp)
            out[10] = cex * wq * wr + gl * cjx
            out[11] = cey * wr * wp + gm * cjy
            out[12] = cez * wp * wq + gn * cjz
        for j in range(15):
            xn[j, i] = x[j] + ((2.0 * (k[1, j] + k[2, j]) + k[0, j]) + k[3, j]) * h6
        qn = 1.0 / math.sqrt(xn[6, i] * xn[6, i] + xn[7, i] * xn[7, i] + xn[8, i] * xn[8, i]
                             + xn[9, i] * xn[9, i])
        for j in range(6, 10):
            xn[j, i] = xn[j, i] * qn
        if not is_lag:
            xn[13, i] = c1
            xn[14, i] = c2


_rk4 = jit.njit(_rk4)


def rk4_step(x: np.ndarray, c, pre, dt: float, zero3: np.ndarray) -> np.ndarray:
    """The next state (15, N) of every vehicle; ``c`` a BatchConstants, ``pre`` its prepared
    step, ``zero3`` a (3, N) array of zeros standing for an absent load or wind."""
    xn = np.empty_like(x)
    _rk4(x, dt, pre.w1c, pre.w2c, pre.cmd1, pre.cmd2, c.lag, c.inv_tau, pre.tx2, pre.ty2,
         pre.tz2, pre.l2, pre.m2, c.sigma_alpha, c.gamma1, c.gamma2, c.downwash_k, c.kx, c.ky,
         c.kz, c.weight, c.inv_mass, c.ex, c.ey, c.ez, c.inv_jxx, c.inv_jyy, c.inv_jzz,
         zero3 if pre.m_ext is None else pre.m_ext, zero3 if pre.f_ext is None else pre.f_ext,
         zero3 if pre.wind is None else pre.wind, xn)
    return xn
