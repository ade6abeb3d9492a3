"""Robust state / output feedback controller of the paper (Eq. 15-46, ERRATA), discrete.

Pure: ``Controller.update(state, measurement, reference) -> (state, output)`` at a fixed rate;
the state holds T_z, T_z' (integrated from the control T_z'', started at (-m g, 0)), the
high-gain observer (Eq. 38) and, for the robust preset, the disturbance estimates. No I/O, no
clock; state, measurement, reference and output are plain floats and tuples (numpy/scipy only at
construction).

One function per paper equation (plain floats). Frames: NED / FRD / Euler ZYX; R is a 9-tuple,
row-major. The start-up rate check is :func:`autopilot.control.gains.check_rate` (linearized
discrete closed loop, see docs/paper-law.md).

Two forms of the update (docs/architecture.md, "Twins"): :meth:`Controller.update_reference`
(this module, the reference) and :func:`autopilot.control.controller_kernel.update`, the same
update compiled with numba (bit-for-bit the reference's floats;
tests/twins/test_controller_kernel.py),
which ``Controller.update`` runs when the preset is one it covers (output feedback, exact
allocation): ~3 us a step instead of ~20 us (bench/bench_controller.py). ``kernel="auto" |
"compiled" | "reference"`` (:func:`glmav.jit.choose`) picks (:attr:`Controller.kernel`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from autopilot.control.allocation import Allocator, Saturation
from autopilot.control.bounds import theta_p_errata2, theta_psi_errata3
from autopilot.control.gains import Gains, UnstableRateError, check_rate
from autopilot.control.observer import ZohObserver
from glmav import jit
from glmav.frames import rotation_rows, wrap_pi
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Reference, Vec3

__all__ = [
    "Controller", "ControllerOutput", "ControllerState", "LawResult", "UnstableRateError",
    "chi_eq37", "det_c_eq35", "filtered_error_eq16", "filtered_yaw_error_eq23", "robust_eq43",
    "rotation_rows", "snap_drift_eq20", "solve_eq33", "theta_p_errata2", "theta_psi_errata3",
    "tracking_errors_eq15_18", "x1_eq34_46", "x2_eq34_46", "yaw_chi_eq26", "yaw_drift_eq26",
    "yaw_errors_eq22_25",
]


# --- paper equations, plain floats -------------------------------------------------------------


def tracking_errors_eq15_18(p: Vec3, v: Vec3, tz: float, tzd: float, rot: tuple[float, ...],
                            w: Vec3, ref_p: tuple, m: float, g: float
                            ) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """delta_p0 (Eq. 15) and delta_p1..3 (Eq. 18, ERRATA 1: p_d^(3)), with F_ext = 0.

    delta_p2 = (T_z R e3)/m + g e3 - p_d'', delta_p3 = (T_z' R e3 + T_z R w~ e3)/m - p_d^(3):
    the state-feedback law rebuilds a and a' from the model (the loads are unknown).
    """
    pd0, pd1, pd2, pd3 = ref_p[0], ref_p[1], ref_p[2], ref_p[3]
    wx, wy = w[0], w[1]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
    k = tz / m
    kd = tzd / m
    d0 = (p[0] - pd0[0], p[1] - pd0[1], p[2] - pd0[2])
    d1 = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
    d2 = (k * r02 - pd2[0], k * r12 - pd2[1], k * r22 + g - pd2[2])
    # R w~ e3 = R (wy, -wx, 0)
    d3 = (kd * r02 + k * (r00 * wy - r01 * wx) - pd3[0],
          kd * r12 + k * (r10 * wy - r11 * wx) - pd3[1],
          kd * r22 + k * (r20 * wy - r21 * wx) - pd3[2])
    return d0, d1, d2, d3


def filtered_error_eq16(d0: Vec3, d1: Vec3, d2: Vec3, d3: Vec3, kp0: float, kp1: float,
                        kp2: float) -> Vec3:
    """r_p = kp0 d0 + kp1 d1 + kp2 d2 + d3 (Eq. 16; with estimates d2, d3 it is Eq. 56)."""
    return (kp0 * d0[0] + kp1 * d1[0] + kp2 * d2[0] + d3[0],
            kp0 * d0[1] + kp1 * d1[1] + kp2 * d2[1] + d3[1],
            kp0 * d0[2] + kp1 * d1[2] + kp2 * d2[2] + d3[2])


def yaw_errors_eq22_25(eta: Vec3, w: Vec3, psi_ref: tuple) -> tuple[float, float]:
    """delta_psi0 = wrap(psi - psi_d) (Eq. 22, ERRATA 8), delta_psi1 = e3' Q w - psi_d' (Eq. 25)."""
    phi, theta = eta[0], eta[1]
    d0 = wrap_pi(eta[2] - psi_ref[0])
    d1 = (math.sin(phi) * w[1] + math.cos(phi) * w[2]) / math.cos(theta) - psi_ref[1]
    return d0, d1


def filtered_yaw_error_eq23(dpsi0: float, dpsi1: float, kpsi0: float) -> float:
    """r_psi = k_psi0 delta_psi0 + delta_psi1 (Eq. 23)."""
    return kpsi0 * dpsi0 + dpsi1


def robust_eq43(r: float, eps: float, use_tanh: bool) -> float:
    """The robust switching term: tanh(r/eps) (Eq. 43, used in Eq. 46) or sgn(r) (Eq. 33)."""
    if use_tanh:
        return math.tanh(r / eps)
    return (r > 0.0) - (r < 0.0)


def snap_drift_eq20(tz: float, tzd: float, rot: tuple[float, ...], w: Vec3, jxx: float,
                    jyy: float, jzz: float, m: float) -> Vec3:
    """The input-free part of delta_p4 (Eq. 20; also in Eq. 34, 37, 46):

    (1/m)(2 T_z' R w~ e3 + T_z R w~^2 e3 + T_z R e3~ J^-1 (w x J w)), computed as R b with
    w~ e3 = (wy, -wx, 0), w~^2 e3 = (wz wx, wz wy, -(wx^2 + wy^2)), e3~ u = (-uy, ux, 0).
    """
    wx, wy, wz = w
    gx = (jzz - jyy) * wy * wz / jxx
    gy = (jxx - jzz) * wz * wx / jyy
    b0 = (2.0 * tzd * wy + tz * (wz * wx - gy)) / m
    b1 = (-2.0 * tzd * wx + tz * (wz * wy + gx)) / m
    b2 = -tz * (wx * wx + wy * wy) / m
    r = rot
    return (r[0] * b0 + r[1] * b1 + r[2] * b2,
            r[3] * b0 + r[4] * b1 + r[5] * b2,
            r[6] * b0 + r[7] * b1 + r[8] * b2)


def yaw_drift_eq26(eta: Vec3, w: Vec3, jxx: float, jyy: float, jzz: float) -> float:
    """The input-free part of delta_psi2 (Eq. 26): e3'(Q' w - Q J^-1 (w x J w)).

    e3' Q' = [0, (c phi phi' c theta + s phi s theta theta')/c^2 theta,
    (-s phi phi' c theta + c phi s theta theta')/c^2 theta] (ERRATA 5), eta' = Q w (Eq. 3).
    """
    phi, theta = eta[0], eta[1]
    wx, wy, wz = w
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    phid = wx + (sf * wy + cf * wz) * st / ct
    thd = cf * wy - sf * wz
    ict2 = 1.0 / (ct * ct)
    qd = ((cf * phid * ct + sf * st * thd) * wy + (-sf * phid * ct + cf * st * thd) * wz) * ict2
    gy = (jxx - jzz) * wz * wx / jyy
    gz = (jyy - jxx) * wx * wy / jzz
    return qd - (sf * gy + cf * gz) / ct


def yaw_chi_eq26(ydrift: float, tau: Vec3, phi: float, theta: float, jyy: float, jzz: float,
                 psid2: float) -> float:
    """The known part of delta_psi2 (Eq. 26 without M_ext): drift + e3' Q J^-1 tau - psi_d''."""
    return ydrift + (math.sin(phi) * tau[1] / jyy + math.cos(phi) * tau[2] / jzz) \
        / math.cos(theta) - psid2


def x1_eq34_46(drift: Vec3, rob: Vec3, theta_p: Vec3, cp: float, r: Vec3, d1: Vec3, d2: Vec3,
               d3: Vec3, kp0: float, kp1: float, kp2: float, pd4: Vec3, phi_hat: Vec3) -> Vec3:
    """X1 of Eq. 34 (state feedback: d2, d3, r = r_p) or X1-bar of Eq. 46 (estimates, r = r_p-hat).

    X1 = -drift - rob * Theta_p - cp r - (kp0 d1 + kp1 d2 + kp2 d3) + p_d^(4) - Phi_hat, with
    ``rob`` = sgn(r) or tanh(r/eps_p) (ERRATA 6) and Phi_hat the extended-observer estimate
    of Phi_p (robust preset; zero for the paper's law).
    """
    return tuple(-drift[i] - rob[i] * theta_p[i] - cp * r[i]
                 - (kp0 * d1[i] + kp1 * d2[i] + kp2 * d3[i]) + pd4[i] - phi_hat[i]
                 for i in range(3))


def x2_eq34_46(ydrift: float, rob: float, theta_psi: float, cpsi: float, rpsi: float,
               kpsi0: float, dpsi1: float, psid2: float, phi_psi_hat: float) -> float:
    """X2 of Eq. 34 / 46 (ERRATA 4-5): e3'(-Q' w + Q J^-1 (w x J w)) - rob Theta_psi
    - c_psi r_psi - k_psi0 delta_psi1 + psi_d'' - Phi_psi_hat (robust preset; else 0)."""
    return -ydrift - rob * theta_psi - cpsi * rpsi - kpsi0 * dpsi1 + psid2 - phi_psi_hat


def solve_eq33(x1: Vec3, x2: float, tz: float, rot: tuple[float, ...], phi: float, theta: float,
               jxx: float, jyy: float, jzz: float, m: float) -> tuple[Vec3, float]:
    """(tau, T_z'') = C^-1 X (Eq. 33), C of Eq. 34, in closed form.

    Rows 1-3: -(T_z/m) R e3~ u + (1/m) R e3 T_z'' = X1 with u = J^-1 tau; with Y = m R' X1 this
    is T_z uy = Y0, -T_z ux = Y1, T_z'' = Y2. Row 4: (s phi uy + c phi uz)/c theta = X2.
    """
    r = rot
    y0 = m * (r[0] * x1[0] + r[3] * x1[1] + r[6] * x1[2])
    y1 = m * (r[1] * x1[0] + r[4] * x1[1] + r[7] * x1[2])
    y2 = m * (r[2] * x1[0] + r[5] * x1[1] + r[8] * x1[2])
    uy = y0 / tz
    ux = -y1 / tz
    uz = (x2 * math.cos(theta) - math.sin(phi) * uy) / math.cos(phi)
    return (jxx * ux, jyy * uy, jzz * uz), y2


def det_c_eq35(tz: float, phi: float, theta: float, m: float, jxx: float, jyy: float,
               jzz: float) -> float:
    """det C = -T_z^2 c phi / (m^3 Jxx Jyy Jzz c theta) (Eq. 35)."""
    return -tz * tz * math.cos(phi) / (m ** 3 * jxx * jyy * jzz * math.cos(theta))


def chi_eq37(tzdd: float, tau: Vec3, tz: float, rot: tuple[float, ...], drift: Vec3,
             pd4: Vec3, jxx: float, jyy: float, m: float) -> Vec3:
    """chi (Eq. 37) with the CURRENT T_z'' and tau (ERRATA notes):

    (1/m)(T_z'' R e3 - T_z R e3~ J^-1 tau) + drift (Eq. 20) - p_d^(4)
    = R (T_z uy, -T_z ux, T_z'')/m + drift - p_d^(4).
    """
    b0 = tz * tau[1] / (jyy * m)
    b1 = -tz * tau[0] / (jxx * m)
    b2 = tzdd / m
    r = rot
    return (r[0] * b0 + r[1] * b1 + r[2] * b2 + drift[0] - pd4[0],
            r[3] * b0 + r[4] * b1 + r[5] * b2 + drift[1] - pd4[1],
            r[6] * b0 + r[7] * b1 + r[8] * b2 + drift[2] - pd4[2])


# --- the discrete controller ---------------------------------------------------------------------


class ControllerState(NamedTuple):
    """What the controller integrates between updates."""

    t_z_N: float  # T_z, a controller state (Remark 2), started at -m g
    t_z_dot_N_s: float  # T_z', started at 0
    obs_p: tuple[float, ...]  # observer, axis-major (dhat1, dhat2, dhat3[, Phi_hat]) x 3
    obs_psi: tuple[float, float]  # yaw disturbance observer (dhat_psi1, Phi_psi_hat)


class LawResult(NamedTuple):
    """The continuous control law Eq. 33 / 45 evaluated once (see :meth:`Controller.law`)."""

    tau_Nm: Vec3
    t_z_ddot_N_s2: float
    r_p: Vec3  # r_p (state feedback) or r_p-hat (Eq. 56, output feedback)
    r_psi: float
    singular: bool
    det_c: float
    rot: tuple[float, ...]
    drift: Vec3  # Eq. 20 input-free part
    ydrift: float  # Eq. 26 input-free part
    delta_p1: Vec3
    delta_psi1: float


class ControllerOutput(NamedTuple):
    """One update's result."""

    command: ActuatorCommand
    t_z_N: float  # commanded (allocated) thrust, N (< 0 is up)
    t_z_ddot_N_s2: float
    tau_Nm: Vec3  # commanded moments (L, M, N) before allocation
    tau_achieved_Nm: Vec3  # moments of the allocated command (forward map)
    r_p: Vec3
    r_psi: float
    delta_p2_hat: Vec3  # observer estimates (state feedback: model values)
    delta_p3_hat: Vec3
    phi_p_hat: Vec3  # extended-state estimate of Phi_p (zeros unless robust preset)
    phi_psi_hat: float
    saturation: Saturation
    singular: bool  # singularity guard tripped: the safe command was returned


_ZERO3 = (0.0, 0.0, 0.0)
_tuple_new = tuple.__new__


class Controller:
    """The paper's controller at a fixed rate, with allocation and the singularity guard.

    ``Controller(params, gains, rate_hz=None)``: ``params`` is the NOMINAL vehicle
    (autopilot.vehicle.load_nominal_vehicle()), ``gains`` a preset
    (autopilot.control.gains.load_gains), ``rate_hz`` defaults to the preset's. Raises
    UnstableRateError when the preset's discrete
    closed loop would be unstable at that rate (autopilot.control.gains.check_rate). ``name``
    is the registry name it reports (autopilot.control.contract.ControlLaw). ``kernel``:
    ``'auto'`` runs :meth:`update` through the compiled form when the preset is one it covers
    (:func:`autopilot.control.controller_kernel.covers`), else :meth:`update_reference`;
    ``'compiled'`` requires it (ValueError otherwise), ``'reference'`` never uses it.
    :attr:`kernel` is the choice made (``'compiled'`` or ``'reference'``).
    """

    def __init__(self, params: VehicleParams, gains: Gains, rate_hz: float | None = None, *,
                 name: str = "paper", kernel: str = "auto") -> None:
        rate = gains.rate_hz if rate_hz is None else float(rate_hz)
        self.name = name
        self.spectral_radii = check_rate(params, gains, rate)
        self.params, self.gains, self.rate_hz = params, gains, rate
        self.dt = 1.0 / rate
        g = gains
        self._m, self._g = params.mass_kg, params.gravity_m_s2
        self._j = (params.jxx_kg_m2, params.jyy_kg_m2, params.jzz_kg_m2)
        self._kp = (g.kp0_per_s3, g.kp1_per_s2, g.kp2_per_s)
        self._tanh = g.robust_fn == "tanh"
        self._scalar = g.theta_p_bound == "scalar"
        self._output = g.feedback == "output"
        self._n = 4 if g.extended else 3
        self.observer = (ZohObserver(g.observer_gains, self.dt, chi_row=2) if self._output
                         else None)
        self.yaw_observer = (ZohObserver(g.yaw_observer_gains, self.dt, chi_row=0, axes=1)
                             if g.yaw_observer else None)
        self.allocator = Allocator(params, g.allocation)
        self._tz_lo, self._tz_hi = self.allocator.thrust_range()
        jx, jy, jz = self._j
        self._det_hover = abs(det_c_eq35(params.weight_N, 0.0, 0.0, self._m, jx, jy, jz))
        self.kernel = self._choose_kernel(kernel)
        self._step = None
        if self.kernel == "compiled":
            self._setup_kernel()

    # -- the compiled update ----------------------------------------------------------------

    def _choose_kernel(self, kernel: str) -> str:
        if jit.choose(kernel) == "reference":
            return "reference"
        from autopilot.control import controller_kernel  # numba: imported only when wanted

        return jit.choose(kernel, why_not=None if controller_kernel.covers(self.gains) else
                          "the compiled update covers output feedback with the exact "
                          "allocation only")

    def _setup_kernel(self) -> None:
        """The kernel's constant rows, and one call to load (or compile) it now rather than
        at the first control step."""
        from autopilot.control import controller_kernel
        self._kveh = controller_kernel.vehicle_row(self.allocator, self._m, self._g, self._j,
                                                   self._det_hover)
        self._kgk = controller_kernel.gains_row(self.gains, self.dt, self.observer,
                                                self.yaw_observer)
        self._step = controller_kernel.update_into
        # the state the last compiled step returned, and its floats in the kernel's array:
        # while the caller passes that state back (every control step), the kernel reads it
        # from the array (one argument instead of four tuples to convert, ~0.4 us a call)
        self._held = np.zeros(4 + 3 * self._n)
        self._held_state: ControllerState | None = None
        self._step_held = (controller_kernel.update_held12 if self._n == 4
                           else controller_kernel.update_held9)
        # likewise a reference passed again (a held point: the same Reference object at every
        # step): its floats in two arrays, filled at its second step (_reference_rows)
        self._ref_p, self._ref_psi = np.zeros((5, 3)), np.zeros(3)
        self._ref_last: Reference | None = None  # the reference of the last compiled step
        self._ref_filled: Reference | None = None  # the one whose floats the arrays hold
        self._ref_arrays = False  # (if they could: all floats, the right shapes)
        z3 = (0.0, 0.0, 0.0)
        self._step(z3, z3, z3, z3, -1.0, 0.0, (0.0,) * (3 * self._n), (0.0, 0.0), (z3,) * 5,
                   z3, self._kveh, self._kgk, self._held)
        for refp, refpsi in (((z3,) * 5, z3), (self._ref_p, self._ref_psi)):
            self._step_held(z3, z3, z3, z3, refp, refpsi, self._held, self._kveh, self._kgk)

    def __getstate__(self) -> dict:
        """A copy (``copy.copy``, pickle) gets kernel arrays of its own and trusts none of
        them: two controllers sharing the arrays would read each other's state."""
        state = self.__dict__.copy()
        if self._step is not None:
            state.update(_held=np.zeros_like(self._held), _held_state=None,
                         _ref_p=np.zeros_like(self._ref_p), _ref_psi=np.zeros_like(self._ref_psi),
                         _ref_last=None, _ref_filled=None, _ref_arrays=False)
        return state

    def _reference_rows(self, reference: Reference) -> tuple:
        """The reference's (p, psi) as the kernel takes them when it is the reference of the
        last step too: the arrays that hold its floats (filled at the first such step), or its
        tuples for a reference with other leaves than floats or other shapes."""
        if reference is not self._ref_filled:
            self._ref_filled = reference
            p, psi = reference.p, reference.psi
            self._ref_arrays = (len(p) == 5 and all(len(r) == 3 and all(type(x) is float
                                                                        for x in r) for r in p)
                                and len(psi) == 3 and all(type(x) is float for x in psi))
            if self._ref_arrays:
                self._ref_p[:], self._ref_psi[:] = p, psi
        if self._ref_arrays:
            return self._ref_p, self._ref_psi
        return reference.p, reference.psi

    # -- helpers ----------------------------------------------------------------------------

    def _model_observer_state(self, tz: float, tzd: float, meas: Measurement, ref: Reference
                              ) -> tuple[tuple[float, ...], tuple[float, float]]:
        """Observer states consistent with the model (F_ext = 0, no disturbance)."""
        rot = rotation_rows(*meas.eta_rad)
        _, d1, d2, d3 = tracking_errors_eq15_18(meas.p_ned_m, meas.v_ned_m_s, tz, tzd, rot,
                                                meas.omega_frd_rad_s, ref.p, self._m, self._g)
        obs: list[float] = []
        for i in range(3):
            obs += [d1[i], d2[i], d3[i]] + ([0.0] if self._n == 4 else [])
        _, dpsi1 = yaw_errors_eq22_25(meas.eta_rad, meas.omega_frd_rad_s, ref.psi)
        return tuple(obs), (dpsi1, 0.0)

    def initial_state(self, measurement: Measurement, reference: Reference) -> ControllerState:
        """T_z = -m g, T_z' = 0, observer at the model's values for the measured state."""
        tz = -self._m * self._g
        obs_p, obs_psi = self._model_observer_state(tz, 0.0, measurement, reference)
        return ControllerState(tz, 0.0, obs_p, obs_psi)

    # -- the continuous law --------------------------------------------------------------------

    def law(self, tz: float, tzd: float, meas: Measurement, ref: Reference,
            obs_p: tuple[float, ...] | None = None, obs_psi: tuple[float, float] | None = None
            ) -> LawResult:
        """Eq. 33 (state feedback) or Eq. 45 (output feedback, estimates from ``obs_p``).

        A pure function of (T_z, T_z', measurement, reference, observer states): the closed-loop
        tests integrate it in continuous time. ``singular`` set means Eq. 33 was not solved
        (tau = 0, T_z'' = 0 are returned; :meth:`update` then issues the safe command).
        """
        g = self.gains
        m = self._m
        jx, jy, jz = self._j
        kp0, kp1, kp2 = self._kp
        eta, w = meas.eta_rad, meas.omega_frd_rad_s
        phi, theta = eta[0], eta[1]
        rot = rotation_rows(phi, theta, eta[2])
        d0, d1, d2, d3 = tracking_errors_eq15_18(meas.p_ned_m, meas.v_ned_m_s, tz, tzd, rot, w,
                                                 ref.p, m, self._g)
        phi_hat = _ZERO3
        if self._output and obs_p is not None:
            n = self._n
            d2 = (obs_p[1], obs_p[n + 1], obs_p[2 * n + 1])
            d3 = (obs_p[2], obs_p[n + 2], obs_p[2 * n + 2])
            if n == 4:
                phi_hat = (obs_p[3], obs_p[7], obs_p[11])
        r = filtered_error_eq16(d0, d1, d2, d3, kp0, kp1, kp2)
        dpsi0, dpsi1 = yaw_errors_eq22_25(eta, w, ref.psi)
        rpsi = filtered_yaw_error_eq23(dpsi0, dpsi1, g.kpsi0_per_s)
        det = det_c_eq35(tz, phi, theta, m, jx, jy, jz)
        tmax = g.tiltmax_rad
        if (abs(tz) < g.tzmin_N or abs(phi) > tmax or abs(theta) > tmax
                or abs(det) < g.detmin_ratio * self._det_hover):
            return LawResult(_ZERO3, 0.0, r, rpsi, True, det, rot, _ZERO3, 0.0, d1, dpsi1)
        drift = snap_drift_eq20(tz, tzd, rot, w, jx, jy, jz, m)
        ydrift = yaw_drift_eq26(eta, w, jx, jy, jz)
        thp = theta_p_errata2(tz, rot, g.mbar_Nm, g.f2bar_N_per_s2, m, jx, jy, self._scalar)
        eps, tanh = g.epsp_m_s3, self._tanh
        rob = (robust_eq43(r[0], eps, tanh), robust_eq43(r[1], eps, tanh),
               robust_eq43(r[2], eps, tanh))
        x1 = x1_eq34_46(drift, rob, thp, g.cp_per_s, r, d1, d2, d3, kp0, kp1, kp2, ref.p[4],
                        phi_hat)
        thpsi = theta_psi_errata3(phi, theta, g.mbar_Nm, jy, jz)
        phi_psi_hat = obs_psi[1] if (obs_psi is not None and self.yaw_observer) else 0.0
        x2 = x2_eq34_46(ydrift, robust_eq43(rpsi, g.epspsi_rad_s, tanh), thpsi, g.cpsi_per_s,
                        rpsi, g.kpsi0_per_s, dpsi1, ref.psi[2], phi_psi_hat)
        tau, tzdd = solve_eq33(x1, x2, tz, rot, phi, theta, jx, jy, jz, m)
        return LawResult(tau, tzdd, r, rpsi, False, det, rot, drift, ydrift, d1, dpsi1)

    # -- one discrete step ---------------------------------------------------------------------

    def safe_moments(self, meas: Measurement) -> Vec3:
        """Safe command's moments: level attitude, zero rates (PD, no division)."""
        g = self.gains
        jx, jy, jz = self._j
        eta, w = meas.eta_rad, meas.omega_frd_rad_s
        ka, kr = g.safe_katt_s2, g.safe_krate_s
        return (-jx * (ka * eta[0] + kr * w[0]), -jy * (ka * eta[1] + kr * w[1]),
                -jz * kr * w[2])

    def update(self, state: ControllerState, measurement: Measurement, reference: Reference
               ) -> tuple[ControllerState, ControllerOutput]:
        """One control period: :meth:`update_reference`'s result, computed by the compiled kernel
        when :attr:`kernel` is ``'compiled'`` (the same floats; where the Python code raises,
        it is run and raises)."""
        step = self._step
        if step is None:
            return self.update_reference(state, measurement, reference)
        m = measurement
        try:
            if state is self._held_state:  # its floats are the array's (see _setup_kernel)
                if reference is not self._ref_last:
                    self._ref_last = reference
                    refp, refpsi = reference.p, reference.psi
                elif reference is self._ref_filled and self._ref_arrays:
                    refp, refpsi = self._ref_p, self._ref_psi
                else:
                    refp, refpsi = self._reference_rows(reference)
                res = self._step_held(m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s,
                                      refp, refpsi, self._held, self._kveh, self._kgk)
            else:
                self._ref_last = reference
                res = step(m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s, state.t_z_N,
                           state.t_z_dot_N_s, state.obs_p, state.obs_psi, reference.p,
                           reference.psi, self._kveh, self._kgk, self._held)
        except ZeroDivisionError:
            res = None
        if res is None or not res[0]:
            self._held_state = None
            return self.update_reference(state, measurement, reference)
        (_, singular, cmd, tz_a, tau_a, sat, tz1, tzd1, obs_p, obs_psi, tzdd, tau, r, rpsi, d2h,
         d3h, phh, php) = res
        if self._n == 3:
            obs_p = obs_p[:9]
        # tuple.__new__ is what the NamedTuples' __new__ calls (without its Python frame)
        new = self._held_state = _tuple_new(ControllerState, (tz1, tzd1, obs_p, obs_psi))
        return (new, _tuple_new(ControllerOutput, (_tuple_new(ActuatorCommand, cmd), tz_a, tzdd,
                                                   tau, tau_a, r, rpsi, d2h, d3h, phh, php,
                                                   _tuple_new(Saturation, sat), singular)))

    def update_reference(self, state: ControllerState, measurement: Measurement,
                      reference: Reference) -> tuple[ControllerState, ControllerOutput]:
        """The reference update: control first (Eq. 33/45), allocate (Eq. 14), then chi
        (Eq. 37) and integrate the controller states over one period (T_z, T_z' exactly for a
        held T_z''; observer by its zero-order-hold discretization)."""
        dt = self.dt
        tz, tzd = state.t_z_N, state.t_z_dot_N_s
        law = self.law(tz, tzd, measurement, reference, state.obs_p, state.obs_psi)
        if law.singular:
            tz_h = -self._m * self._g
            tau = self.safe_moments(measurement)
            alloc = self.allocator.allocate(tz_h, tau[0], tau[1], tau[2])
            obs_p, obs_psi = self._model_observer_state(tz_h, 0.0, measurement, reference)
            new = ControllerState(tz_h, 0.0, obs_p, obs_psi)
            out = ControllerOutput(alloc.command, alloc.achieved[0], 0.0, tau,
                                   alloc.achieved[1:], law.r_p, law.r_psi, _ZERO3, _ZERO3,
                                   _ZERO3, 0.0, alloc.saturation, True)
            return new, out
        tau, tzdd = law.tau_Nm, law.t_z_ddot_N_s2
        alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
        ach = alloc.achieved
        tau_a = (ach[1], ach[2], ach[3])
        jx, jy, jz = self._j
        # controller states T_z, T_z' (anti-windup: stop at the thrust the rotors can give)
        tz1 = tz + dt * tzd + 0.5 * dt * dt * tzdd
        tzd1 = tzd + dt * tzdd
        if tz1 < self._tz_lo:
            tz1, tzd1 = self._tz_lo, max(tzd1, 0.0)
        elif tz1 > self._tz_hi:
            tz1, tzd1 = self._tz_hi, min(tzd1, 0.0)
        n = self._n
        obs_p = state.obs_p
        if self.observer is not None:
            chi = chi_eq37(tzdd, tau_a, tz, law.rot, law.drift, reference.p[4], jx, jy, self._m)
            obs_p = self.observer.step(obs_p, law.delta_p1, chi)
        obs_psi = state.obs_psi
        if self.yaw_observer is not None:
            eta = measurement.eta_rad
            chi_psi = yaw_chi_eq26(law.ydrift, tau_a, eta[0], eta[1], jy, jz, reference.psi[2])
            obs_psi = self.yaw_observer.step(obs_psi, (law.delta_psi1,), (chi_psi,))
        new = ControllerState(tz1, tzd1, obs_p, obs_psi)
        so = state.obs_p
        if self._output:
            d2h = (so[1], so[n + 1], so[2 * n + 1])
            d3h = (so[2], so[n + 2], so[2 * n + 2])
        else:
            _, _, d2h, d3h = tracking_errors_eq15_18(measurement.p_ned_m, measurement.v_ned_m_s,
                                                     tz, tzd, law.rot, measurement.omega_frd_rad_s,
                                                     reference.p, self._m, self._g)
        phh = (so[3], so[7], so[11]) if n == 4 else _ZERO3
        out = ControllerOutput(alloc.command, ach[0], tzdd, tau, tau_a, law.r_p, law.r_psi,
                               d2h, d3h, phh, state.obs_psi[1], alloc.saturation, False)
        return new, out
