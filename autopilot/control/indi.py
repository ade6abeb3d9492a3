"""Incremental nonlinear dynamic inversion (INDI) with differential-flatness feedforward.

A reconstruction (docs/baselines.md) of attitude INDI after Smeur, Chu, de Croon, *Adaptive
incremental nonlinear dynamic inversion for attitude control of micro air vehicles*, JGCD 39(3),
2016, and of the position-loop INDI with differential flatness after Tal and Karaman, *Accurate
tracking of aggressive quadrotor trajectories using incremental nonlinear dynamic inversion and
differential flatness*, IEEE TCST 29(3), 2021, written for this vehicle (thrust T_z < 0 along body
z, moments from the swashplate and the rotor torques, ERRATA Eq. 14). Frames: NED / FRD / Euler
ZYX; plain floats in the update.

Neither loop has a disturbance model: what the nominal model does not explain is read off the
measured accelerations, filtered by ONE second-order low-pass H(s) (:class:`SecondOrderFilter`)
applied alike to the measurement and to the actuator side, so that the two are synchronised:

- translation, m p'' = T_z R e3 + m g e3 + F: the specific force a - g e3 (the accelerometer, in
  NED) is the derivative state of H on the measured velocity (:meth:`IndiLaw.update`), the thrust
  vector of the actuator state through H is T_f; F-hat = m (a_f - g e3) - T_f = H F;
- rotation, J w' + w x J w = tau + M: w'_f, the derivative state of H on the gyro (the
  differentiated gyro through H), K_f = H (tau(u) - w x J w); M-hat = J w'_f - K_f = H M.

The commands are the incremental ones (:func:`incremental_thrust_vector`,
:func:`incremental_moment`): T_c = T_f + m (a_c - a_f) and tau_c = K_f + J (nu - w'_f) + w x J w,
i.e. the nominal inverse plus the filtered unknown part, so that on the nominal model the loops
see a_c and nu unfiltered and a constant F or M is cancelled exactly (no integrator, no offset).
a_c is the reference acceleration plus a PD on the position and velocity errors; the thrust
direction of T_c, psi_d, the reference's jerk and snap give the attitude, body rates and angular
accelerations by differential flatness (:func:`autopilot.control.flatness.flat_state`, the
flatness map every law shares); nu is the angular acceleration
of the flat output plus a PD on the SO(3) attitude error. The actuator increment is
Delta u = B(u0)^-1 (nu_u - F(u0)) with B the Jacobian of the nominal Eq. 14 model in
(Omega1^2, Omega2^2, delta_cx, delta_cy) at the current actuator state u0
(:func:`effectiveness_eq14`, :func:`actuator_increment`): one Newton step per period toward the
exact inversion; an increment that leaves the actuator box goes through the shared allocation
(Eq. 14, :class:`autopilot.control.allocation.Allocator`) and its priority rule instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Literal, NamedTuple

import numpy as np
from scipy.linalg import expm

from autopilot.control.allocation import Allocator, Saturation, forward_exact
from autopilot.control.controller import ControllerOutput
from autopilot.control.flatness import flat_state
from autopilot.control.hierarchical import gyroscopic, thrust_vector
from glmav import jit
from glmav.config import load_dataclass, require_positive
from glmav.frames import rotation_rows
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Reference, Vec3

__all__ = [
    "IndiGains", "IndiLaw", "IndiState", "SecondOrderFilter", "actuator_increment",
    "effectiveness_eq14", "incremental_moment", "incremental_thrust_vector", "load_indi_gains",
    "make_indi",
]

_ZERO3 = (0.0, 0.0, 0.0)
_NO_SAT = Saturation(False, False, False, False)
_tuple_new = tuple.__new__


@dataclass(frozen=True)
class IndiGains:
    """INDI gains; units in the names (at most 16 characters: MAVLink parameter ids)."""

    k1_per_s2: float  # position error gain of a_c
    k2_per_s: float  # velocity error gain of a_c
    katt_per_s2: float  # roll/pitch attitude error gain of nu
    krate_per_s: float  # roll/pitch body-rate error gain of nu
    kyaw_per_s2: float  # yaw attitude error gain
    kyawrate_per_s: float  # yaw rate error gain
    filter_cutoff_hz: float  # H(s): natural frequency of the second-order low-pass
    filter_damping: float  # H(s): damping ratio (1/sqrt(2): Butterworth)
    tiltmax_rad: float  # tilt limit of the thrust vector
    thrust_min_ratio: float  # -T_z,c >= this m g
    allocation: Literal["exact", "small_angle"]  # the fallback allocation's mode
    rate_hz: float

    def validate(self) -> None:
        require_positive(self, "k1_per_s2", "k2_per_s", "katt_per_s2", "krate_per_s",
                         "kyaw_per_s2", "kyawrate_per_s", "filter_cutoff_hz", "filter_damping",
                         "tiltmax_rad", "thrust_min_ratio", "rate_hz")
        if not self.tiltmax_rad < 1.5707963267948966:
            raise ValueError("key 'tiltmax_rad': must be < pi/2")
        if not self.thrust_min_ratio < 1.0:
            raise ValueError("key 'thrust_min_ratio': must be < 1")
        if not self.filter_cutoff_hz < 0.5 * self.rate_hz:
            raise ValueError("key 'filter_cutoff_hz': must be below half the control rate")


# --- the filter --------------------------------------------------------------------------------


class SecondOrderFilter:
    """H(s) = w_f^2 / (s^2 + 2 zeta w_f s + w_f^2), exact for an input held over the period.

    State per channel: (y, y'), y' being the derivative of the filtered signal (s H of the
    input): on the gyro it is the filtered angular acceleration, on the velocity the filtered
    acceleration. ``step(y, yd, u)`` returns the state after one period with input ``u``.
    """

    def __init__(self, cutoff_hz: float, damping: float, dt: float) -> None:
        w = 2.0 * math.pi * cutoff_hz
        self.wf, self.zeta, self.dt = w, damping, dt
        a = np.array([[0.0, 1.0, 0.0], [-w * w, -2.0 * damping * w, w * w], [0.0, 0.0, 0.0]])
        e = expm(a * dt)  # [[Phi, Gamma], [0, 1]]: the zero-order-hold discretisation
        self.phi = ((float(e[0, 0]), float(e[0, 1])), (float(e[1, 0]), float(e[1, 1])))
        self.gamma = (float(e[0, 2]), float(e[1, 2]))

    def step(self, y: float, yd: float, u: float) -> tuple[float, float]:
        (p00, p01), (p10, p11) = self.phi
        g0, g1 = self.gamma
        return p00 * y + p01 * yd + g0 * u, p10 * y + p11 * yd + g1 * u

    def step3(self, y: Vec3, yd: Vec3, u: Vec3) -> tuple[Vec3, Vec3]:
        """Three channels at once: (y, y') after one period."""
        (p00, p01), (p10, p11) = self.phi
        g0, g1 = self.gamma
        return ((p00 * y[0] + p01 * yd[0] + g0 * u[0], p00 * y[1] + p01 * yd[1] + g0 * u[1],
                 p00 * y[2] + p01 * yd[2] + g0 * u[2]),
                (p10 * y[0] + p11 * yd[0] + g1 * u[0], p10 * y[1] + p11 * yd[1] + g1 * u[1],
                 p10 * y[2] + p11 * yd[2] + g1 * u[2]))

    def frequency_response(self, w_rad_s) -> np.ndarray:
        """The discrete y/u transfer C (zI - Phi)^-1 Gamma at z = exp(j w dt) (not for the loop)."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        phi, gam = np.array(self.phi), np.array(self.gamma)
        out = np.empty(w.shape, dtype=complex)
        for i, wi in enumerate(w):
            z = np.exp(1j * wi * self.dt)
            out[i] = np.linalg.solve(z * np.eye(2) - phi, gam)[0]
        return out


# --- the incremental laws -----------------------------------------------------------------------


def incremental_thrust_vector(t_f: Vec3, a_f: Vec3, a_c: Vec3, m: float) -> Vec3:
    """T_c = T_f + m (a_c - a_f) (Tal and Karaman): the filtered thrust vector of the actuator
    state plus the mass times the acceleration still missing (NED, N)."""
    return (t_f[0] + m * (a_c[0] - a_f[0]), t_f[1] + m * (a_c[1] - a_f[1]),
            t_f[2] + m * (a_c[2] - a_f[2]))


def incremental_moment(k_f: Vec3, dw_f: Vec3, nu: Vec3, w: Vec3, j: Vec3) -> Vec3:
    """tau_c = K_f + J (nu - w'_f) + w x J w (Smeur et al.), K_f = H (tau(u) - w x J w): the
    filtered moment of the actuator state plus the inertia times the angular acceleration still
    missing, with the gyroscopic term's change over the filter's lag (N m, FRD)."""
    jx, jy, jz = j
    gx, gy, gz = gyroscopic(w, jx, jy, jz)
    return (k_f[0] + jx * (nu[0] - dw_f[0]) + gx, k_f[1] + jy * (nu[1] - dw_f[1]) + gy,
            k_f[2] + jz * (nu[2] - dw_f[2]) + gz)


def effectiveness_eq14(p: VehicleParams, w1: float, w2: float, dcx: float, dcy: float
                       ) -> tuple[tuple[float, ...], ...]:
    """B = d(T_z, L, M, N)/d(W1, W2, delta_cx, delta_cy) of the small-angle model behind ERRATA
    Eq. 14 (T_z = s(a W1 + b W2), L = -d b dcx W2, M = d b dcy W2, N = g1 W1 + g2 W2), W = Omega^2,
    at the actuator state (rows: T_z, L, M, N)."""
    s, a, b, d = p.sigma_efficiency, p.alpha_N_s2_per_rad2, p.beta_N_s2_per_rad2, \
        p.rotor2_offset_d_m
    db = d * b
    return ((s * a, s * b, 0.0, 0.0),
            (0.0, -db * dcx, -db * w2, 0.0),
            (0.0, db * dcy, 0.0, db * w2),
            (p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2, 0.0, 0.0))


def actuator_increment(p: VehicleParams, w1: float, w2: float, dcx: float, dcy: float,
                       dnu: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Delta u = B^-1 Delta nu (:func:`effectiveness_eq14` at (W1, W2, delta_cx, delta_cy)) for
    Delta nu = (Delta T_z, Delta L, Delta M, Delta N): (Delta W1, Delta W2, Delta delta_cx,
    Delta delta_cy). Block-triangular: the (T_z, N) rows fix Delta W, then L and M the angles."""
    s, a, b, d = p.sigma_efficiency, p.alpha_N_s2_per_rad2, p.beta_N_s2_per_rad2, \
        p.rotor2_offset_d_m
    g1, g2 = p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2
    dt, dl, dm, dn = dnu
    det = s * (a * g2 - b * g1)
    dw1 = (g2 * dt - s * b * dn) / det
    dw2 = (s * a * dn - g1 * dt) / det
    db = d * b
    return dw1, dw2, -(dl + db * dcx * dw2) / (db * w2), (dm - db * dcy * dw2) / (db * w2)


# --- the law -------------------------------------------------------------------------------------


class IndiState(NamedTuple):
    """The filters' states (value, derivative) and the last command."""

    v_f: Vec3  # H on the measured velocity
    a_f: Vec3  # its derivative: the filtered acceleration p''
    w_f: Vec3  # H on the gyro
    dw_f: Vec3  # its derivative: the filtered angular acceleration
    t_f: Vec3  # H on the actuator state's thrust vector T_z R e3 (NED, N)
    dt_f: Vec3
    k_f: Vec3  # H on tau(u) - w x J w (FRD, N m)
    dk_f: Vec3
    command: ActuatorCommand  # the last command (held over the period that follows it)
    rotor: tuple[float, float]  # the rotor speeds of the nominal lag model


class IndiLaw:
    """Position and attitude INDI with flatness feedforward (module doc), a ControlLaw and a
    CompiledLaw (autopilot.control.batch_law).

    ``kernel``: ``'auto'`` runs :meth:`update` through the compiled form
    (:mod:`autopilot.control.indi_kernel`) when it covers the gains (the exact fallback
    allocation), else :meth:`update_reference`; ``'compiled'`` requires it (ValueError
    otherwise), ``'reference'`` never uses it (:func:`glmav.jit.choose`). :attr:`kernel_choice`
    is the choice made; :attr:`kernel` is the kernel module (the batched form's, whatever the
    scalar choice).
    """

    def __init__(self, name: str, vehicle: VehicleParams, gains: IndiGains,
                 rate_hz: float | None = None, *, kernel: str = "auto") -> None:
        gains.validate()
        self.name = name
        self.rate_hz = gains.rate_hz if rate_hz is None else float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        if not gains.filter_cutoff_hz < 0.5 * self.rate_hz:
            raise ValueError(f"indi: filter_cutoff_hz {gains.filter_cutoff_hz:g} must be below "
                             f"half the control rate {self.rate_hz:g} Hz")
        self.params, self.gains = vehicle, gains
        self._m, self._g = vehicle.mass_kg, vehicle.gravity_m_s2
        self._j = (vehicle.jxx_kg_m2, vehicle.jyy_kg_m2, vehicle.jzz_kg_m2)
        self._fz_min = gains.thrust_min_ratio * vehicle.weight_N
        self.filter = SecondOrderFilter(gains.filter_cutoff_hz, gains.filter_damping, self.dt)
        self.allocator = Allocator(vehicle, gains.allocation)
        tc = vehicle.rotor_time_constant_s
        self._lag = 1.0 if tc <= 0.0 else 1.0 - math.exp(-self.dt / tc)
        p = vehicle
        self._box = (p.omega1_min_rad_s ** 2, p.omega1_max_rad_s ** 2, p.omega2_min_rad_s ** 2,
                     p.omega2_max_rad_s ** 2, p.delta_max_rad)
        self._hover = self.allocator.allocate(-vehicle.weight_N, 0.0, 0.0, 0.0).command
        sa, ab, bb = p.sigma_efficiency, p.alpha_N_s2_per_rad2, p.beta_N_s2_per_rad2
        g1, g2 = p.gamma1_Nm_s2_per_rad2, p.gamma2_Nm_s2_per_rad2
        self._det = sa * (ab * g2 - bb * g1)
        self._cap = (sa, ab, g1, p.omega2_min_rad_s ** 2, p.omega2_max_rad_s ** 2,
                     p.rotor2_offset_d_m * abs(bb), math.sin(p.delta_max_rad))
        self.kernel_choice = self._choose_kernel(kernel)
        self._step = None
        if self.kernel_choice == "compiled":
            self._setup_kernel()

    # -- the compiled update ----------------------------------------------------------------

    def _why_not_compiled(self) -> str | None:
        if self.gains.allocation != "exact":
            return "the compiled INDI update covers the exact fallback allocation only"
        return None

    def _choose_kernel(self, kernel: str) -> str:
        if jit.choose(kernel) == "reference":
            return "reference"
        return jit.choose(kernel, why_not=self._why_not_compiled())

    @property
    def kernel(self) -> ModuleType:
        """The compiled form's module (:mod:`autopilot.control.indi_kernel`, imported here:
        numba only when wanted)."""
        from autopilot.control import indi_kernel
        return indi_kernel

    def kernel_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle row, gains row) of the kernel (``indi_kernel.vehicle_row``, ``gains_row``);
        NoBatchForm for gains the kernel does not cover."""
        why = self._why_not_compiled()
        if why is not None:
            from autopilot.control.batch_law import NoBatchForm
            raise NoBatchForm(f"{self.name}: {why}")
        k = self.kernel
        return k.vehicle_row(self), k.gains_row(self)

    @staticmethod
    def state_vector(state: IndiState) -> tuple[float, ...]:
        """The state as the kernel's 30 floats: the eight filter 3-vectors, the command, the
        rotor speeds (:class:`IndiState` order)."""
        return (*state.v_f, *state.a_f, *state.w_f, *state.dw_f, *state.t_f, *state.dt_f,
                *state.k_f, *state.dk_f, *state.command, *state.rotor)

    def _setup_kernel(self) -> None:
        """The kernel's rows, and one call to load (or compile) it now rather than at the first
        control step."""
        self._kveh, self._kgk = self.kernel_rows()
        self._step = self.kernel.update
        z3 = (0.0, 0.0, 0.0)
        h = self._hover
        self._step(z3, z3, z3, z3, z3, z3, z3, z3, z3, z3, z3, z3, h, (h[0], h[1]), (z3,) * 5,
                   z3, self._kveh, self._kgk)

    def initial_state(self, measurement: Measurement, reference: Reference) -> IndiState:
        """Filters at rest at the measured v and w, the hover command, estimates F, M at 0."""
        h = self._hover
        mg = self._m * self._g
        return IndiState(measurement.v_ned_m_s, _ZERO3, measurement.omega_frd_rad_s, _ZERO3,
                         (0.0, 0.0, -mg), _ZERO3, _ZERO3, _ZERO3, h,
                         (h.omega1_rad_s, h.omega2_rad_s))

    def _limit_roll_pitch(self, tz: float, tau: Vec3) -> tuple[Vec3, bool]:
        """(L, M) scaled down to the swashplate's authority at the commanded T_z and N, and
        whether they were (reported as a swashplate saturation).

        At the lower rotor's W2 of (T_z, N) (Eq. 14) the exact map reaches |L| <= d|b| W2
        sin(delta_max) and then |M| <= d|b| W2 cos(delta_cx) sin(delta_max). Beyond that the
        shared allocation would raise W2 and give up yaw for roll/pitch (its priority rule);
        with the INDI loops still asking, the yaw then runs away (a 10 m step from hover did so,
        as it does for leso and pid). Limited here (direction kept), roll/pitch saturate and yaw
        keeps its authority.
        """
        s, a, g1, w2lo, w2hi, db, sdmax = self._cap
        w2 = (s * a * tau[2] - g1 * tz) / self._det
        w2 = w2lo if w2 < w2lo else (w2hi if w2 > w2hi else w2)
        el, em = tau[0], tau[1]
        cap = db * w2 * sdmax
        k = 1.0
        if abs(el) > cap:
            k = cap / abs(el)
        sx = k * el / (db * w2) if w2 > 0.0 else 0.0
        cap_m = cap * math.sqrt(max(0.0, 1.0 - sx * sx))
        if abs(k * em) > cap_m:
            k = cap_m / abs(em)
        if k >= 1.0:
            return tau, False
        return (el * k, em * k, tau[2]), True

    def update(self, state: IndiState, measurement: Measurement, reference: Reference
               ) -> tuple[IndiState, ControllerOutput]:
        """One control period: :meth:`update_reference`'s result, computed by the compiled kernel
        when :attr:`kernel_choice` is ``'compiled'`` (the same floats; where the Python code
        raises, it is run and raises)."""
        step = self._step
        if step is None:
            return self.update_reference(state, measurement, reference)
        m, s = measurement, state
        try:
            res = step(m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s, s.v_f, s.a_f, s.w_f,
                       s.dw_f, s.t_f, s.dt_f, s.k_f, s.dk_f, s.command, s.rotor, reference.p,
                       reference.psi, self._kveh, self._kgk)
        except ZeroDivisionError:
            res = None
        if res is None or not res[0]:
            return self.update_reference(state, measurement, reference)
        (_, v_f, a_f, w_f, dw_f, t_f, dt_f, k_f, dk_f, cmd, rotor, ach, tau, sat, f_hat, m_hat_z,
         ev) = res
        cmd = _tuple_new(ActuatorCommand, cmd)
        # tuple.__new__ is what the NamedTuples' __new__ calls (without its Python frame)
        new = _tuple_new(IndiState, (v_f, a_f, w_f, dw_f, t_f, dt_f, k_f, dk_f, cmd, rotor))
        out = _tuple_new(ControllerOutput, (
            cmd, ach[0], 0.0, tau, (ach[1], ach[2], ach[3]), ev,
            m.omega_frd_rad_s[2] - reference.psi[1], _ZERO3, _ZERO3, f_hat, m_hat_z,
            _tuple_new(Saturation, sat), False))
        return new, out

    def update_reference(self, state: IndiState, measurement: Measurement, reference: Reference
                         ) -> tuple[IndiState, ControllerOutput]:
        """One control period in plain Python: the reference of the compiled form."""
        g, flt, vp = self.gains, self.filter, self.params
        m, grav = self._m, self._g
        v, eta, w = measurement.v_ned_m_s, measurement.eta_rad, measurement.omega_frd_rad_s
        p = measurement.p_ned_m
        rot = rotation_rows(eta[0], eta[1], eta[2])
        # the actuator state over the last period: the last command through the nominal rotor lag
        u = state.command
        o1, o2 = state.rotor
        lag = self._lag
        o1, o2 = o1 + lag * (u.omega1_rad_s - o1), o2 + lag * (u.omega2_rad_s - o2)
        tz0, l0, m0, n0 = forward_exact(vp, ActuatorCommand(o1, o2, u.delta_cx_rad, u.delta_cy_rad))
        jx, jy, jz = self._j
        gx, gy, gz = gyroscopic(w, jx, jy, jz)
        # the same filter on the measurements and on the actuator side
        v_f, a_f = flt.step3(state.v_f, state.a_f, v)
        w_f, dw_f = flt.step3(state.w_f, state.dw_f, w)
        t_f, dt_f = flt.step3(state.t_f, state.dt_f, (tz0 * rot[2], tz0 * rot[5], tz0 * rot[8]))
        k_f, dk_f = flt.step3(state.k_f, state.dk_f, (l0 - gx, m0 - gy, n0 - gz))
        # translation: a_c = p_d'' + PD, T_c = T_f + m (a_c - a_f)
        pd0, pd1, pd2, pd3, pd4 = reference.p
        k1, k2 = g.k1_per_s2, g.k2_per_s
        a_c = tuple(pd2[i] + k1 * (pd0[i] - p[i]) + k2 * (pd1[i] - v[i]) for i in range(3))
        tc = incremental_thrust_vector(t_f, a_f, a_c, m)
        # thrust_vector() takes the acceleration whose m (a - g e3) is the thrust vector
        tz, b3, _ = thrust_vector((tc[0] / m, tc[1] / m, tc[2] / m + grav), m, grav,
                                  g.tiltmax_rad, self._fz_min)
        k = tz / m
        psi_ref = reference.psi
        # the flat map of the thrust per mass k b3 = p'' - g e3 (the acceleration it flies) with
        # the reference's jerk and snap: R_d, w_d, w_d'
        fs = flat_state((k * b3[0], k * b3[1], k * b3[2] + grav), pd3, pd4, psi_ref, m, grav)
        # attitude: SO(3) error e_R = vee(R_d^T R - R^T R_d)/2, desired rates in the body frame
        e = _rt_times(fs.rotation, rot)  # R_d^T R
        e_r = (0.5 * (e[7] - e[5]), 0.5 * (e[2] - e[6]), 0.5 * (e[3] - e[1]))
        wd = _rt_apply(e, fs.omega_frd_rad_s)  # R^T R_d w_d
        awd = _rt_apply(e, fs.omega_dot_frd_rad_s2)
        ka, kr, kya, kyr = g.katt_per_s2, g.krate_per_s, g.kyaw_per_s2, g.kyawrate_per_s
        nu = (awd[0] - ka * e_r[0] - kr * (w[0] - wd[0]),
              awd[1] - ka * e_r[1] - kr * (w[1] - wd[1]),
              awd[2] - kya * e_r[2] - kyr * (w[2] - wd[2]))
        tau = incremental_moment(k_f, dw_f, nu, w, self._j)
        tau, limited = self._limit_roll_pitch(tz, tau)
        # actuators: one Newton step from the last command with the Eq. 14 effectiveness
        w1, w2 = u.omega1_rad_s * u.omega1_rad_s, u.omega2_rad_s * u.omega2_rad_s
        tzu, lu, mu, nuz = forward_exact(vp, u)
        lo1, hi1, lo2, hi2, dmax = self._box
        # the increment's swashplate rows divide by d beta W2: with the lower rotor stopped
        # (omega2_min may be 0) there is no swashplate authority to linearise, the allocation
        # takes over
        inside = vp.rotor2_offset_d_m * vp.beta_N_s2_per_rad2 * w2 != 0.0
        if inside:
            d = actuator_increment(vp, w1, w2, u.delta_cx_rad, u.delta_cy_rad,
                                   (tz - tzu, tau[0] - lu, tau[1] - mu, tau[2] - nuz))
            nw1, nw2 = w1 + d[0], w2 + d[1]
            dcx, dcy = u.delta_cx_rad + d[2], u.delta_cy_rad + d[3]
            inside = lo1 <= nw1 <= hi1 and lo2 <= nw2 <= hi2 and -dmax <= dcx <= dmax \
                and -dmax <= dcy <= dmax and w2 > 0.0
        if inside:
            cmd = ActuatorCommand(math.sqrt(nw1), math.sqrt(nw2), dcx, dcy)
            achieved, sat = forward_exact(vp, cmd), _NO_SAT
        else:
            alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
            cmd, achieved, sat = alloc.command, alloc.achieved, alloc.saturation
        if limited:
            sat = sat._replace(delta=True)
        new = IndiState(v_f, a_f, w_f, dw_f, t_f, dt_f, k_f, dk_f, cmd, (o1, o2))
        f_hat = tuple(a_f[i] - t_f[i] / m for i in range(3))  # F-hat/m, gravity aside
        f_hat = (f_hat[0], f_hat[1], f_hat[2] - grav)
        m_hat_z = dw_f[2] - k_f[2] / jz
        ev = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
        out = ControllerOutput(cmd, achieved[0], 0.0, tau, (achieved[1], achieved[2], achieved[3]),
                               ev, w[2] - psi_ref[1], _ZERO3, _ZERO3, f_hat, m_hat_z, sat, False)
        return new, out


def _rt_times(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
    """A^T B of two row-major 3x3."""
    return tuple(a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j]
                 for i in range(3) for j in range(3))


def _rt_apply(e: tuple[float, ...], x: Vec3) -> Vec3:
    """E^T x for a row-major 3x3 E (E = R_d^T R: R^T R_d x)."""
    return (e[0] * x[0] + e[3] * x[1] + e[6] * x[2], e[1] * x[0] + e[4] * x[1] + e[7] * x[2],
            e[2] * x[0] + e[5] * x[1] + e[8] * x[2])


def load_indi_gains(path: str | Path) -> IndiGains:
    """An INDI preset, loaded strictly."""
    return load_dataclass(IndiGains, path)


def make_indi(name: str, vehicle: VehicleParams, g: IndiGains, rate_hz: float | None = None
              ) -> IndiLaw:
    """The INDI law with gains ``g`` at ``rate_hz`` (default: the preset's)."""
    return IndiLaw(name, vehicle, g, rate_hz)
