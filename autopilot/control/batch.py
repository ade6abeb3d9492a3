"""The paper's controller (Eq. 15-46, ERRATA) for N vehicles at once, over a leading batch axis.

:class:`BatchController` is :class:`autopilot.control.controller.Controller` over runs: one
compiled loop that calls, for each run, the scalar controller's own compiled update
(:func:`autopilot.control.controller_kernel.update`: the law Eq. 33 / 45, the singularity guard
and safe command, the exact allocation Eq. 14, chi Eq. 37, the T_z / T_z' integration with
anti-windup and the zero-order-hold observers Eq. 38), so each run gets the bits of
``Controller.update_reference`` (``tests/twins/test_batch_equality.py``). Each run has its own
NOMINAL vehicle (mass, inertia, rotor coefficients); the gains are shared.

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

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import prange

from autopilot.control import controller_kernel
from autopilot.control.allocation import Allocator
from autopilot.control.batch_law import BatchOutput, KernelDeclined
from autopilot.control.controller import det_c_eq35
from autopilot.control.gains import Gains, check_rate
from autopilot.control.observer import ZohObserver
from glmav import jit
from glmav.params import VehicleParams
from glmav.signals import Measurement, Reference


def supports(gains: Gains) -> bool:
    """True when :class:`BatchController` implements this preset (the compiled update's)."""
    return controller_kernel.covers(gains)


class BatchState(NamedTuple):
    """The controller states of N runs: T_z, T_z' (N,), observer (3 n, N) axis-major as in
    ``ControllerState.obs_p``, yaw observer (2, N)."""

    t_z_N: np.ndarray
    t_z_dot_N_s: np.ndarray
    obs_p: np.ndarray
    obs_psi: np.ndarray


def rotation_rows(phi, theta, psi) -> tuple:
    """``glmav.frames.rotation_rows`` over arrays, plus (cos phi, sin phi, cos theta, sin theta)."""
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    rot = (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp,
           ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp,
           -st, sf * ct, cf * ct)
    return rot, cf, sf, ct, st


def _update(p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz, new_tzd,
            new_obs, new_psi, cmd, ach, sat, sing, ok):
    """``controller_kernel.update`` for every run (columns of the state and measurement
    arrays, rows of ``veh``; the reference, ``rp`` (5, 3) and ``rpsi`` (3,), is shared); writes
    the new state and outputs, and ``ok[i]`` False where the kernel cannot take run i's update
    (the Python one raises). Spread over the numba threads, one :func:`_update_run` call an
    iteration (each touches its own column only)."""
    for i in prange(p.shape[1]):
        _update_run(i, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz,
                    new_tzd, new_obs, new_psi, cmd, ach, sat, sing, ok)


def _update_run(i, p, v, eta, w, tz_a, tzd_a, obs, obs_psi, rp, rpsi, veh, gk, new_tz, new_tzd,
                new_obs, new_psi, cmd, ach, sat, sing, ok):
    """Run ``i`` of :func:`_update` (a serial function: numba's parallel loops take arrays, not
    the tuples the scalar update is written on, and do not analyse its inlined body)."""
    n3 = obs.shape[0]
    refp = controller_kernel.reference_tuples(rp)
    refpsi = (rpsi[0], rpsi[1], rpsi[2])
    # the run's column as tuples (values in registers, as the scalar controller passes them)
    pi, vi = (p[0, i], p[1, i], p[2, i]), (v[0, i], v[1, i], v[2, i])
    ei, wi = (eta[0, i], eta[1, i], eta[2, i]), (w[0, i], w[1, i], w[2, i])
    si = (obs_psi[0, i], obs_psi[1, i])
    if n3 == 12:
        ob = (obs[0, i], obs[1, i], obs[2, i], obs[3, i], obs[4, i], obs[5, i], obs[6, i],
              obs[7, i], obs[8, i], obs[9, i], obs[10, i], obs[11, i])
        res = controller_kernel.update(pi, vi, ei, wi, tz_a[i], tzd_a[i], ob, si, refp,
                                       refpsi, veh[i], gk)
    else:
        ob9 = (obs[0, i], obs[1, i], obs[2, i], obs[3, i], obs[4, i], obs[5, i], obs[6, i],
               obs[7, i], obs[8, i])
        res = controller_kernel.update(pi, vi, ei, wi, tz_a[i], tzd_a[i], ob9, si, refp,
                                       refpsi, veh[i], gk)
    ok[i] = res[0]
    if not res[0]:
        return
    c, s = res[2], res[5]
    cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i] = c[0], c[1], c[2], c[3]
    ach[0, i] = res[3]
    ach[1, i], ach[2, i], ach[3, i] = res[4][0], res[4][1], res[4][2]
    sat[i] = s[0] or s[1] or s[2] or s[3]
    sing[i] = res[1]
    new_tz[i] = res[6]
    new_tzd[i] = res[7]
    ob = res[8]
    for k in range(n3):
        new_obs[k, i] = ob[k]
    new_psi[0, i] = res[9][0]
    new_psi[1, i] = res[9][1]


_update_run = jit.njit(_update_run)
_update = jit.batch_loop(_update)


class BatchController:
    """N copies of the paper's discrete controller (see module doc)."""

    def __init__(self, vehicles: Sequence[VehicleParams], gains: Gains,
                 rate_hz: float | None = None, rate_checks: int = 8, name: str = "paper"
                 ) -> None:
        if not supports(gains):
            raise ValueError("BatchController: output feedback with exact allocation only")
        self.name = name
        rate = gains.rate_hz if rate_hz is None else float(rate_hz)
        self._check_rates(vehicles, gains, rate, rate_checks)
        self.gains, self.rate_hz, self.dt = gains, rate, 1.0 / rate
        g = gains

        def arr(name: str) -> np.ndarray:
            return np.array([getattr(v, name) for v in vehicles], dtype=float)

        self.n_runs = len(vehicles)
        self._m, self._g = arr("mass_kg"), arr("gravity_m_s2")
        self._n = 4 if g.extended else 3
        hs = (g.h1_per_s, g.h2_per_s2, g.h3_per_s3) + ((g.h4_per_s4,) if g.extended else ())
        self.observer = ZohObserver(hs, self.dt, chi_row=2)
        self.yaw_observer = (ZohObserver((g.lpsi1_per_s, g.lpsi2_per_s2), self.dt, chi_row=0,
                                         axes=1) if g.yaw_observer else None)
        # the compiled update's constants: each vehicle's as the scalar Controller has them (one
        # row of controller_kernel.vehicle_row per run), the gains and observer matrices once
        rows = [controller_kernel.vehicle_row(
            Allocator(v, "exact"), v.mass_kg, v.gravity_m_s2,
            (v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2),
            abs(det_c_eq35(v.weight_N, 0.0, 0.0, v.mass_kg, v.jxx_kg_m2, v.jyy_kg_m2,
                           v.jzz_kg_m2))) for v in vehicles]
        self._veh = np.array(rows)  # (N, 21)
        self._gk = controller_kernel.gains_row(g, self.dt, self.observer, self.yaw_observer)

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

    # -- one discrete step -------------------------------------------------------------------

    def update(self, state: BatchState, meas: Measurement, ref: Reference
               ) -> tuple[BatchState, BatchOutput]:
        """``Controller.update`` for every run (law, guard, allocation, chi, integration).
        Runs whose guard trips may produce inf/nan in the unused law branch: ignored."""
        nr = self.n_runs
        obs_p = np.ascontiguousarray(state.obs_p)
        new_tz, new_tzd = np.empty(nr), np.empty(nr)
        new_obs, new_psi = np.empty_like(obs_p), np.empty((2, nr))
        cmd, ach = np.empty((4, nr)), np.empty((4, nr))
        sat, sing = np.empty(nr, dtype=np.bool_), np.empty(nr, dtype=np.bool_)
        ok = np.empty(nr, dtype=np.bool_)
        _update(np.array(meas.p_ned_m, dtype=float), np.array(meas.v_ned_m_s, dtype=float),
                np.array(meas.eta_rad, dtype=float), np.array(meas.omega_frd_rad_s, dtype=float),
                np.ascontiguousarray(state.t_z_N, dtype=float),
                np.ascontiguousarray(state.t_z_dot_N_s, dtype=float), obs_p,
                np.ascontiguousarray(state.obs_psi),
                np.array(ref.p, dtype=np.float64), np.array(ref.psi, dtype=np.float64),
                self._veh, self._gk, new_tz, new_tzd, new_obs,
                new_psi, cmd, ach, sat, sing, ok)
        if not ok.all():
            raise KernelDeclined(self.name, int(np.argmin(ok)))
        return (BatchState(new_tz, new_tzd, new_obs, new_psi),
                BatchOutput(cmd, ach[0], sat, sing))
