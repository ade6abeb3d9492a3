"""The paper's controller (Eq. 15-46, ERRATA) for N vehicles at once, over a leading batch axis.

:class:`BatchController` is :class:`autopilot.control.controller.Controller` vectorised: the
same discrete update (the law Eq. 33 / 45, the singularity guard and safe command, the exact
allocation Eq. 14 of :mod:`autopilot.control.batch_allocation`, chi Eq. 37, the T_z / T_z'
integration with anti-windup and the zero-order-hold observers Eq. 38 with the matrices of
:class:`autopilot.control.observer.ZohObserver`), every expression in the scalar code's order so
the two agree to round-off (``tests/test_batch_equality.py``; the default numba form runs the
scalar controller's own compiled body, :func:`autopilot.control.batch_kernels.step`, and gives
its bits). Each run has its own NOMINAL vehicle (mass, inertia, rotor coefficients as ``(N,)``
arrays); the gains are shared.

Measurements are :class:`glmav.signals.Measurement` whose fields hold ``(N,)`` arrays; the
reference is one :class:`glmav.signals.Reference` of floats shared by every run. The state is a
:class:`BatchState` of arrays. Supported presets: output feedback (Eq. 45-46) with the exact
allocation, paper or extended observer, with or without the yaw observer, tanh or sgn, either
Theta_p bound; :func:`supports` says whether a preset is one of them (otherwise the caller flies
the scalar controller).

The start-up rate check (:func:`autopilot.control.gains.check_rate`) depends on the nominal mass
and inertia; it runs once per distinct (mass, inertia) up to ``rate_checks`` vehicles and then on
the batch's extremes only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from autopilot.control import batch_kernels
from autopilot.control.allocation import Allocator
from autopilot.control.batch_allocation import BatchAllocator
from autopilot.control.controller import det_c_eq35
from autopilot.control.gains import Gains, check_rate
from autopilot.control.observer import ZohObserver
from glmav import jit
from glmav.params import VehicleParams
from glmav.signals import Measurement, Reference


def supports(gains: Gains) -> bool:
    """True when :class:`BatchController` implements this preset."""
    return gains.feedback == "output" and gains.allocation == "exact"


class BatchState(NamedTuple):
    """The controller states of N runs: T_z, T_z' (N,), observer (3 n, N) axis-major as in
    ``ControllerState.obs_p``, yaw observer (2, N)."""

    t_z_N: np.ndarray
    t_z_dot_N_s: np.ndarray
    obs_p: np.ndarray
    obs_psi: np.ndarray


class BatchOutput(NamedTuple):
    """One update's result for N runs."""

    command: np.ndarray  # (4, N) Omega1, Omega2, delta_cx, delta_cy
    t_z_N: np.ndarray  # allocated thrust
    saturated: np.ndarray  # bool (N,): any allocation limit active
    singular: np.ndarray  # bool (N,): the guard tripped, safe command


def rotation_rows(phi, theta, psi) -> tuple:
    """``glmav.frames.rotation_rows`` over arrays, plus (cos phi, sin phi, cos theta, sin theta)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    rot = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
           ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
           -st, sf * ct, cf * ct)
    return rot, cf, sf, ct, st


def wrap_pi(a):
    """``glmav.frames.wrap_pi`` element-wise."""
    r = np.fmod(a + math.pi, 2.0 * math.pi)
    return np.where(r <= 0.0, r + 2.0 * math.pi, r) - math.pi


class BatchController:
    """N copies of the paper's discrete controller (see module doc)."""

    def __init__(self, vehicles: Sequence[VehicleParams], gains: Gains,
                 rate_hz: float | None = None, rate_checks: int = 8,
                 kernel: str = "auto") -> None:
        if not supports(gains):
            raise ValueError("BatchController: output feedback with exact allocation only")
        rate = gains.rate_hz if rate_hz is None else float(rate_hz)
        self._check_rates(vehicles, gains, rate, rate_checks)
        self.gains, self.rate_hz, self.dt = gains, rate, 1.0 / rate
        g = gains

        def arr(name: str) -> np.ndarray:
            return np.array([getattr(v, name) for v in vehicles], dtype=float)

        self.n_runs = len(vehicles)
        self._m, self._g = arr("mass_kg"), arr("gravity_m_s2")
        self._jx, self._jy, self._jz = arr("jxx_kg_m2"), arr("jyy_kg_m2"), arr("jzz_kg_m2")
        self._kp = (g.kp0_per_s3, g.kp1_per_s2, g.kp2_per_s)
        self._tanh = g.robust_fn == "tanh"
        self._scalar = g.theta_p_bound == "scalar"
        self._n = 4 if g.extended else 3
        hs = (g.h1_per_s, g.h2_per_s2, g.h3_per_s3) + ((g.h4_per_s4,) if g.extended else ())
        self.observer = ZohObserver(hs, self.dt, chi_row=2)
        self.yaw_observer = (ZohObserver((g.lpsi1_per_s, g.lpsi2_per_s2), self.dt, chi_row=0,
                                         axes=1) if g.yaw_observer else None)
        self.allocator = BatchAllocator(vehicles)
        self._tz_lo, self._tz_hi = self.allocator.thrust_range()
        m, jx, jy, jz = self._m, self._jx, self._jy, self._jz
        weight = m * self._g
        self._m3 = np.array([v.mass_kg ** 3 for v in vehicles])
        self._det_hover = np.abs(-weight * weight * 1.0 / (self._m3 * jx * jy * jz * 1.0))
        self.kernel = jit.choose(kernel, "numba", "numpy", available=batch_kernels.available())
        # the kernel's constants: each vehicle's as the scalar Controller has them (one row of
        # batch_kernels.vehicle_row per run), the gains and observer matrices once
        rows = [batch_kernels.vehicle_row(
            Allocator(v, "exact"), v.mass_kg, v.gravity_m_s2,
            (v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2),
            abs(det_c_eq35(v.weight_N, 0.0, 0.0, v.mass_kg, v.jxx_kg_m2, v.jyy_kg_m2,
                           v.jzz_kg_m2))) for v in vehicles]
        self._kernel_args = {
            "veh": np.array(rows),  # (N, 21)
            "gk": batch_kernels.gains_row(g, self.dt, self.observer, self.yaw_observer),
        }

    @staticmethod
    def _check_rates(vehicles, gains, rate, limit) -> None:
        keys = {}
        for v in vehicles:
            keys.setdefault((v.mass_kg, v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2), v)
        vs = list(keys.values())
        if len(vs) > limit:
            ms = np.array([k[0] for k in keys])
            js = np.array([min(k[1], k[2]) for k in keys])
            pick = {int(np.argmin(ms)), int(np.argmax(ms)), int(np.argmin(js)),
                    int(np.argmax(js))}
            vs = [vs[i] for i in sorted(pick)]
        for v in vs:
            check_rate(v, gains, rate)

    # -- helpers -----------------------------------------------------------------------------

    def _tracking(self, p, v, tz, tzd, rot, w, ref_p):
        """``tracking_errors_eq15_18``: (d0, d1, d2, d3), each a 3-tuple of (N,) arrays."""
        pd0, pd1, pd2, pd3 = ref_p[0], ref_p[1], ref_p[2], ref_p[3]
        wx, wy = w[0], w[1]
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
        m = self._m
        k = tz / m
        kd = tzd / m
        d0 = (p[0] - pd0[0], p[1] - pd0[1], p[2] - pd0[2])
        d1 = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
        d2 = (k * r02 - pd2[0], k * r12 - pd2[1], k * r22 + self._g - pd2[2])
        d3 = (kd * r02 + k * (r00 * wy - r01 * wx) - pd3[0],
              kd * r12 + k * (r10 * wy - r11 * wx) - pd3[1],
              kd * r22 + k * (r20 * wy - r21 * wx) - pd3[2])
        return d0, d1, d2, d3

    def _model_observer(self, tz, tzd, meas: Measurement, ref: Reference, rot, cf, sf, ct):
        """Observer states consistent with the model (``Controller._model_observer_state``)."""
        _, d1, d2, d3 = self._tracking(meas.p_ned_m, meas.v_ned_m_s, tz, tzd, rot,
                                       meas.omega_frd_rad_s, ref.p)
        rows = []
        zero = np.zeros(self.n_runs)
        for i in range(3):
            rows += [d1[i], d2[i], d3[i]] + ([zero] if self._n == 4 else [])
        w = meas.omega_frd_rad_s
        dpsi1 = (sf * w[1] + cf * w[2]) / ct - ref.psi[1]
        return np.array(rows), np.array([dpsi1, zero])

    def initial_state(self, meas: Measurement, ref: Reference) -> BatchState:
        """T_z = -m g, T_z' = 0, observers at the model's values (``Controller.initial_state``)."""
        tz = -self._m * self._g
        tzd = np.zeros(self.n_runs)
        rot, cf, sf, ct, _ = rotation_rows(*meas.eta_rad)
        obs_p, obs_psi = self._model_observer(tz, tzd, meas, ref, rot, cf, sf, ct)
        return BatchState(tz, tzd, obs_p, obs_psi)

    @staticmethod
    def _zoh(obs: ZohObserver, x: np.ndarray, y, chi) -> np.ndarray:
        """``ZohObserver.step`` for every axis and run at once: x (axes n, N) axis-major, y and
        chi one (N,) array per axis; the scalar sums in the scalar order (elementwise, so a
        run's numbers do not depend on the batch it is in)."""
        n = obs.n
        ad, bd = obs.ad.tolist(), obs.bd.tolist()  # the ZOH matrices as floats
        axes = len(y)
        xs = x.reshape(axes, n, -1)
        ys, cs = np.array(y), np.array(chi)
        out = np.empty_like(xs)
        for r in range(n):
            row = ad[r]
            acc = bd[r][0] * ys + bd[r][1] * cs
            for c in range(n):
                acc += row[c] * xs[:, c]
            out[:, r] = acc
        return out.reshape(x.shape)

    # -- one discrete step -------------------------------------------------------------------

    def update(self, state: BatchState, meas: Measurement, ref: Reference
               ) -> tuple[BatchState, BatchOutput]:
        """``Controller.update`` for every run (law, guard, allocation, chi, integration).
        Runs whose guard trips may produce inf/nan in the unused law branch: ignored."""
        if self.kernel == "numba":
            st, out = batch_kernels.update(self, state, meas, ref)
            return BatchState(*st), BatchOutput(*out)
        with np.errstate(all="ignore"):
            return self._update(state, meas, ref)

    def _update(self, state: BatchState, meas: Measurement, ref: Reference
                ) -> tuple[BatchState, BatchOutput]:
        g = self.gains
        m, jx, jy, jz = self._m, self._jx, self._jy, self._jz
        kp0, kp1, kp2 = self._kp
        n = self._n
        tz, tzd = state.t_z_N, state.t_z_dot_N_s
        so = state.obs_p
        eta, w = meas.eta_rad, meas.omega_frd_rad_s
        phi, theta = eta[0], eta[1]
        rot, cf, sf, ct, st = rotation_rows(phi, theta, eta[2])
        d0, d1, _, _ = self._tracking(meas.p_ned_m, meas.v_ned_m_s, tz, tzd, rot, w, ref.p)
        d2 = (so[1], so[n + 1], so[2 * n + 1])
        d3 = (so[2], so[n + 2], so[2 * n + 2])
        zero = np.zeros(self.n_runs)
        phi_hat = (so[3], so[7], so[11]) if n == 4 else (zero, zero, zero)
        r = tuple(kp0 * d0[i] + kp1 * d1[i] + kp2 * d2[i] + d3[i] for i in range(3))
        dpsi0 = wrap_pi(eta[2] - ref.psi[0])
        dpsi1 = (sf * w[1] + cf * w[2]) / ct - ref.psi[1]
        rpsi = g.kpsi0_per_s * dpsi0 + dpsi1
        det = -tz * tz * cf / (self._m3 * jx * jy * jz * ct)
        tmax = g.tiltmax_rad
        sing = ((np.abs(tz) < g.tzmin_N) | (np.abs(phi) > tmax) | (np.abs(theta) > tmax)
                | (np.abs(det) < g.detmin_ratio * self._det_hover))
        wx, wy, wz = w
        # Eq. 20 snap drift
        gx = (jz - jy) * wy * wz / jx
        gy = (jx - jz) * wz * wx / jy
        b0 = (2.0 * tzd * wy + tz * (wz * wx - gy)) / m
        b1 = (-2.0 * tzd * wx + tz * (wz * wy + gx)) / m
        b2 = -tz * (wx * wx + wy * wy) / m
        R = rot
        drift = (R[0] * b0 + R[1] * b1 + R[2] * b2, R[3] * b0 + R[4] * b1 + R[5] * b2,
                 R[6] * b0 + R[7] * b1 + R[8] * b2)
        # Eq. 26 yaw drift
        phid = wx + (sf * wy + cf * wz) * st / ct
        thd = cf * wy - sf * wz
        ict2 = 1.0 / (ct * ct)
        qd = ((cf * phid * ct + sf * st * thd) * wy
              + (-sf * phid * ct + cf * st * thd) * wz) * ict2
        gyy = (jx - jz) * wz * wx / jy
        gzz = (jy - jx) * wx * wy / jz
        ydrift = qd - (sf * gyy + cf * gzz) / ct
        # Theta_p (ERRATA 2)
        a = np.abs(tz) * g.mbar_Nm
        f2 = g.f2bar_N_per_s2
        if self._scalar:
            s_ = (a / np.minimum(jx, jy) + f2) / m
            thp = (s_, s_, s_)
        else:
            ix, iy = 1.0 / jx, 1.0 / jy
            thp = ((a * (np.abs(R[1]) * ix + np.abs(R[0]) * iy) + f2) / m,
                   (a * (np.abs(R[4]) * ix + np.abs(R[3]) * iy) + f2) / m,
                   (a * (np.abs(R[7]) * ix + np.abs(R[6]) * iy) + f2) / m)
        eps = g.epsp_m_s3
        if self._tanh:
            rob = tuple(np.tanh(r[i] / eps) for i in range(3))
            rob_psi = np.tanh(rpsi / g.epspsi_rad_s)
        else:
            rob = tuple(np.sign(r[i]) for i in range(3))
            rob_psi = np.sign(rpsi)
        cp = g.cp_per_s
        pd4 = ref.p[4]
        x1 = tuple(-drift[i] - rob[i] * thp[i] - cp * r[i]
                   - (kp0 * d1[i] + kp1 * d2[i] + kp2 * d3[i]) + pd4[i] - phi_hat[i]
                   for i in range(3))
        thpsi = g.mbar_Nm * (np.abs(sf) / jy + np.abs(cf) / jz) / ct
        phi_psi_hat = state.obs_psi[1] if self.yaw_observer is not None else zero
        x2 = (-ydrift - rob_psi * thpsi - g.cpsi_per_s * rpsi - g.kpsi0_per_s * dpsi1
              + ref.psi[2] - phi_psi_hat)
        # Eq. 33 solved in closed form
        y0 = m * (R[0] * x1[0] + R[3] * x1[1] + R[6] * x1[2])
        y1 = m * (R[1] * x1[0] + R[4] * x1[1] + R[7] * x1[2])
        tzdd = m * (R[2] * x1[0] + R[5] * x1[1] + R[8] * x1[2])
        uy = y0 / tz
        ux = -y1 / tz
        uz = (x2 * ct - sf * uy) / cf
        tau = (jx * ux, jy * uy, jz * uz)
        any_sing = bool(np.any(sing))
        if any_sing:  # safe command for the guarded runs: level attitude, zero rates
            ka, kr = g.safe_katt_s2, g.safe_krate_s
            tz_h = -m * self._g
            safe = (-jx * (ka * phi + kr * w[0]), -jy * (ka * theta + kr * w[1]), -jz * kr * w[2])
            tz_in = np.where(sing, tz_h, tz)
            tau = tuple(np.where(sing, safe[i], tau[i]) for i in range(3))
            tzdd = np.where(sing, 0.0, tzdd)
        else:
            tz_in = tz
        alloc = self.allocator.allocate(tz_in, tau[0], tau[1], tau[2])
        ach = alloc.achieved
        tau_a = (ach[1], ach[2], ach[3])
        dt = self.dt
        tz1 = tz + dt * tzd + 0.5 * dt * dt * tzdd
        tzd1 = tzd + dt * tzdd
        lo, hi = self._tz_lo, self._tz_hi
        tzd1 = np.where(tz1 < lo, np.maximum(tzd1, 0.0),
                        np.where(tz1 > hi, np.minimum(tzd1, 0.0), tzd1))
        tz1 = np.where(tz1 < lo, lo, np.where(tz1 > hi, hi, tz1))
        cb0 = tz * tau_a[1] / (jy * m)
        cb1 = -tz * tau_a[0] / (jx * m)
        cb2 = tzdd / m
        chi = tuple(R[3 * i] * cb0 + R[3 * i + 1] * cb1 + R[3 * i + 2] * cb2 + drift[i]
                    - pd4[i] for i in range(3))
        obs_p = self._zoh(self.observer, so, d1, chi)
        obs_psi = state.obs_psi
        if self.yaw_observer is not None:
            chi_psi = ydrift + (sf * tau_a[1] / jy + cf * tau_a[2] / jz) / ct - ref.psi[2]
            obs_psi = self._zoh(self.yaw_observer, obs_psi, (dpsi1,), (chi_psi,))
        if any_sing:
            ob_s, oy_s = self._model_observer(tz_h, zero, meas, ref, rot, cf, sf, ct)
            tz1 = np.where(sing, tz_h, tz1)
            tzd1 = np.where(sing, 0.0, tzd1)
            obs_p = np.where(sing, ob_s, obs_p)
            obs_psi = np.where(sing, oy_s, obs_psi)
        new = BatchState(tz1, tzd1, obs_p, obs_psi)
        return new, BatchOutput(alloc.command, ach[0], alloc.saturated, sing)
