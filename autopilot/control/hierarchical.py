"""The hierarchical (outer position / inner attitude) loops shared by the LESO and FTDO baselines.

A reconstruction of the structure of Mokhtari, Braham, Cherki (ISA Trans. 61, 2016; LESO) and
Mokhtari, Cherki, Braham (ISA Trans. 67, 2017; FTDO), the paper's references [20] and [21]; their
full texts were not at hand, so these are the standard forms written in docs/baselines.md, not
the published laws. Frames: NED / FRD / Euler ZYX. Plain floats and tuples in the update.

Translation, with the thrust T_z (< 0 up) along body z: p'' = (T_z/m) R e3 + g e3 + d_p.

- outer loop (:func:`outer_loop_accel`): mu = p_d'' - K1 e - K2 e' - d_p-hat, e = p - p_d;
- thrust vector (:func:`thrust_vector`): f = m (mu - g e3) = T_z R e3, so T_z = -|f| and the
  desired body z axis is -f/|f|; the tilt of f is limited to ``tiltmax_rad`` and -f_z kept
  >= ``thrust_min_ratio`` m g;
- desired attitude (:func:`attitude_from_axis`): roll/pitch that put body z on -f/|f| at yaw psi_d.

Rotation, J w' = -w x J w + tau + M_ext, i.e. w' = J^-1 (tau - w x J w) + d_w:

- inner loop (:func:`inner_loop_moments`): eta'' wanted = (0, 0, psi_d'') - K_a e_eta
  - K_r (Q w - (0, 0, psi_d')), mapped to body rates by W(eta) (w = W eta', the W' eta' term
  neglected), and tau = J (w'_wanted - d_w-hat) + w x J w.

The disturbances d_p (m/s^2, NED) and d_w (rad/s^2, FRD) come from an estimator
(:class:`DisturbanceEstimator`: :mod:`autopilot.control.leso` or :mod:`autopilot.control.ftdo`),
driven after each update by the measured p, v, w and the KNOWN parts of the dynamics evaluated
with what the allocation achieved: a_known = (T_z/m) R e3 + g e3, alpha_known = J^-1 (tau - w x
J w). Every command goes through the same allocation (Eq. 14, :mod:`autopilot.control.allocation`).

:meth:`HierarchicalLaw.update` runs the compiled form of
:meth:`HierarchicalLaw.update_reference` (:mod:`autopilot.control.hierarchical_kernel`, the same
floats: tests/twins/test_hierarchical_kernel.py) for the LESO and FTDO estimators with the exact
allocation; ``kernel="auto" | "compiled" | "reference"`` (:func:`glmav.jit.choose`) picks, as
for the paper law's Controller. The law is a :class:`autopilot.control.batch_law.CompiledLaw`:
campaigns fly it batched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Literal, Protocol

import numpy as np

from autopilot.control.allocation import Allocator, Saturation
from autopilot.control.controller import ControllerOutput
from autopilot.control.flatness import flat_state
from glmav import jit
from glmav.config import require_positive
from glmav.frames import rotation_rows, wrap_pi
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Reference, Vec3

__all__ = [
    "DisturbanceEstimator", "HierarchicalGains", "HierarchicalLaw", "attitude_from_axis",
    "body_rates_from_euler_rates", "euler_rate_map_dot", "gyroscopic", "inner_loop_moments",
    "outer_loop_accel",
    "thrust_vector",
]

_ZERO3 = (0.0, 0.0, 0.0)
_PAD3 = (0.0, 0.0, 0.0)  # a 15-float (LESO) state to the kernel's 18
_tuple_new = tuple.__new__


@dataclass(frozen=True)
class HierarchicalGains:
    """The loops' gains (outer PD on position, inner PD on attitude); units in the names."""

    k1_per_s2: float  # outer loop: position error gain K1
    k2_per_s: float  # outer loop: velocity error gain K2
    katt_per_s2: float  # inner loop, roll/pitch: angle gain K_a
    krate_per_s: float  # inner loop, roll/pitch: Euler-rate gain K_r
    kyaw_per_s2: float  # inner loop, yaw: angle gain
    kyawrate_per_s: float  # inner loop, yaw: rate gain
    tiltmax_rad: float  # tilt limit of the thrust vector
    thrust_min_ratio: float  # -f_z >= this m g
    allocation: Literal["exact", "small_angle"]
    rate_hz: float
    # "flatness": attitude rates and accelerations fed forward from the reference's jerk and
    # snap (autopilot.control.flatness); "none": the desired roll/pitch rates taken as zero
    feedforward: Literal["flatness", "none"]

    def validate(self) -> None:
        require_positive(self, "k1_per_s2", "k2_per_s", "katt_per_s2", "krate_per_s",
                         "kyaw_per_s2", "kyawrate_per_s", "tiltmax_rad", "thrust_min_ratio",
                         "rate_hz")
        if not self.tiltmax_rad < 1.5707963267948966:
            raise ValueError("key 'tiltmax_rad': must be < pi/2")
        if not self.thrust_min_ratio < 1.0:
            raise ValueError("key 'thrust_min_ratio': must be < 1")


# --- the loops, plain floats -------------------------------------------------------------------


def outer_loop_accel(p: Vec3, v: Vec3, ref_p: tuple, k1: float, k2: float, d_hat: Vec3) -> Vec3:
    """mu = p_d'' - K1 (p - p_d) - K2 (v - p_d') - d_p-hat (NED, m/s^2)."""
    pd0, pd1, pd2 = ref_p[0], ref_p[1], ref_p[2]
    return (pd2[0] - k1 * (p[0] - pd0[0]) - k2 * (v[0] - pd1[0]) - d_hat[0],
            pd2[1] - k1 * (p[1] - pd0[1]) - k2 * (v[1] - pd1[1]) - d_hat[1],
            pd2[2] - k1 * (p[2] - pd0[2]) - k2 * (v[2] - pd1[2]) - d_hat[2])


def thrust_vector(accel: Vec3, m: float, g: float, tiltmax: float, fz_min: float
                  ) -> tuple[float, Vec3, bool]:
    """(T_z, desired body z axis in NED, limited) for the wanted acceleration (NED).

    f = m (a - g e3) must equal T_z R e3: T_z = -|f|, R e3 = -f/|f|. The vertical part is kept
    at -f_z >= ``fz_min`` (N) and the tilt atan(|f_h| / -f_z) at most ``tiltmax``; ``limited``
    says a limit was active.
    """
    fx, fy, fz = m * accel[0], m * accel[1], m * (accel[2] - g)
    limited = False
    if -fz < fz_min:
        fz, limited = -fz_min, True
    fh = math.sqrt(fx * fx + fy * fy)
    hmax = -fz * math.tan(tiltmax)
    if fh > hmax:
        s = hmax / fh
        fx, fy, limited = fx * s, fy * s, True
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    return -n, (-fx / n, -fy / n, -fz / n), limited


def attitude_from_axis(b3: Vec3, psi: float) -> tuple[float, float]:
    """(phi, theta) of the Euler ZYX attitude whose body z axis is ``b3`` (NED) at yaw ``psi``.

    R e3 = [c psi s theta c phi + s psi s phi, s psi s theta c phi - c psi s phi, c theta c phi];
    rotating by -psi gives (s theta c phi, -s phi, c theta c phi).
    """
    cp, sp = math.cos(psi), math.sin(psi)
    a = cp * b3[0] + sp * b3[1]
    b = -sp * b3[0] + cp * b3[1]
    return math.asin(max(-1.0, min(1.0, -b))), math.atan2(a, b3[2])


def body_rates_from_euler_rates(eta: Vec3, deta: Vec3) -> Vec3:
    """w = W(eta) eta' (inverse of Eq. 3's Q), W = [[1, 0, -s th], [0, c ph, s ph c th],
    [0, -s ph, c ph c th]]."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    return (deta[0] - st * deta[2], cf * deta[1] + sf * ct * deta[2],
            -sf * deta[1] + cf * ct * deta[2])


def gyroscopic(w: Vec3, jx: float, jy: float, jz: float) -> Vec3:
    """w x J w for a diagonal J."""
    return ((jz - jy) * w[1] * w[2], (jx - jz) * w[2] * w[0], (jy - jx) * w[0] * w[1])


def euler_rate_map_dot(eta: Vec3, deta: Vec3) -> Vec3:
    """W'(eta, eta') eta', the term of w' = W eta'' + W' eta' (W of
    :func:`body_rates_from_euler_rates` differentiated along eta')."""
    sf, cf = math.sin(eta[0]), math.cos(eta[0])
    st, ct = math.sin(eta[1]), math.cos(eta[1])
    dph, dth, dps = deta
    return (-ct * dth * dps,
            -sf * dph * dth + (cf * ct * dph - sf * st * dth) * dps,
            -cf * dph * dth - (sf * ct * dph + cf * st * dth) * dps)


def inner_loop_moments(eta: Vec3, w: Vec3, phi_d: float, theta_d: float, psi_ref: tuple,
                       ka: float, kr: float, kya: float, kyr: float, j: Vec3, d_hat: Vec3,
                       ff: tuple[Vec3, Vec3] | None = None) -> Vec3:
    """tau = J (w'_wanted - d_w-hat) + w x J w (module doc), N m (FRD).

    Without ``ff``: eta''_wanted = (0, 0, psi_d'') - K_a e_eta - K_r (eta' - (0, 0, psi_d')) and
    w'_wanted = W eta''_wanted. With ``ff`` = (eta_d', eta_d'') (the flatness feedforward,
    :mod:`autopilot.control.flatness`; its yaw entries are psi_d', psi_d''):
    eta''_wanted = eta_d'' - K_a e_eta - K_r (eta' - eta_d') and w'_wanted = W eta''_wanted
    + W' eta', the exact inverse of w = W eta' differentiated.
    """
    phi, theta = eta[0], eta[1]
    sf, cf, ct = math.sin(phi), math.cos(phi), math.cos(theta)
    # eta' = Q w (Eq. 3)
    dphi = w[0] + (sf * w[1] + cf * w[2]) * math.tan(theta)
    dth = cf * w[1] - sf * w[2]
    dpsi = (sf * w[1] + cf * w[2]) / ct
    if ff is None:
        dde = (-ka * (phi - phi_d) - kr * dphi,
               -ka * (theta - theta_d) - kr * dth,
               psi_ref[2] - kya * wrap_pi(eta[2] - psi_ref[0]) - kyr * (dpsi - psi_ref[1]))
        a = body_rates_from_euler_rates(eta, dde)
    else:
        de_d, dde_d = ff
        dde = (dde_d[0] - ka * (phi - phi_d) - kr * (dphi - de_d[0]),
               dde_d[1] - ka * (theta - theta_d) - kr * (dth - de_d[1]),
               dde_d[2] - kya * wrap_pi(eta[2] - psi_ref[0]) - kyr * (dpsi - de_d[2]))
        a0 = body_rates_from_euler_rates(eta, dde)
        a1 = euler_rate_map_dot(eta, (dphi, dth, dpsi))
        a = (a0[0] + a1[0], a0[1] + a1[1], a0[2] + a1[2])
    jx, jy, jz = j
    gx, gy, gz = gyroscopic(w, jx, jy, jz)
    return (jx * (a[0] - d_hat[0]) + gx, jy * (a[1] - d_hat[1]) + gy,
            jz * (a[2] - d_hat[2]) + gz)


# --- the law -----------------------------------------------------------------------------------


class DisturbanceEstimator(Protocol):
    """What :class:`HierarchicalLaw` asks of its disturbance observer (a flat float tuple)."""

    def initial(self, meas: Measurement) -> tuple[float, ...]: ...

    def estimates(self, est: tuple[float, ...]) -> tuple[Vec3, Vec3]:
        """(d_p-hat in NED m/s^2, d_w-hat in FRD rad/s^2)."""
        ...

    def step(self, est: tuple[float, ...], meas: Measurement, accel_known: Vec3,
             alpha_known: Vec3) -> tuple[float, ...]:
        """One control period with the inputs held."""
        ...


class HierarchicalLaw:
    """Outer/inner loops with a disturbance estimator (a :class:`ControlLaw`). The state is the
    estimator's flat tuple.

    ``kernel``: ``'auto'`` runs :meth:`update` through the compiled form
    (:mod:`autopilot.control.hierarchical_kernel`) when it covers the law (the exact allocation,
    an estimator with a ``kernel_form``: :class:`autopilot.control.leso.LesoEstimator`,
    :class:`autopilot.control.ftdo.FtdoEstimator`), else :meth:`update_reference`;
    ``'compiled'`` requires it (ValueError otherwise), ``'reference'`` never uses it.
    :attr:`kernel_choice` is the choice made (``'compiled'`` or ``'reference'``);
    :attr:`kernel` is the kernel module (the :class:`autopilot.control.batch_law.CompiledLaw`
    contract: the batched law runs it whatever the scalar choice).
    """

    def __init__(self, name: str, vehicle: VehicleParams, gains: HierarchicalGains,
                 estimator: DisturbanceEstimator, rate_hz: float, *, kernel: str = "auto"
                 ) -> None:
        self.name = name
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.params, self.gains, self.estimator = vehicle, gains, estimator
        self._m, self._g = vehicle.mass_kg, vehicle.gravity_m_s2
        self._j = (vehicle.jxx_kg_m2, vehicle.jyy_kg_m2, vehicle.jzz_kg_m2)
        self._fz_min = gains.thrust_min_ratio * vehicle.weight_N
        self.allocator = Allocator(vehicle, gains.allocation)
        self._rows: tuple[np.ndarray, np.ndarray] | None = None
        self._step = None
        self.kernel_choice = self._choose_kernel(kernel)
        if self.kernel_choice == "compiled":
            self._setup_kernel()

    # -- the compiled update ----------------------------------------------------------------

    @property
    def kernel(self) -> ModuleType:
        """The kernel module (:mod:`autopilot.control.hierarchical_kernel`)."""
        from autopilot.control import hierarchical_kernel  # numba: imported only when wanted

        return hierarchical_kernel

    def _why_not(self) -> str | None:
        return self.kernel.why_not(self.gains, self.estimator)

    def _choose_kernel(self, kernel: str) -> str:
        if jit.choose(kernel) == "reference":
            return "reference"
        return jit.choose(kernel, why_not=self._why_not())

    def kernel_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle row, gains row) of the kernel (``hierarchical_kernel.vehicle_row`` and
        ``gains_row``); :class:`autopilot.control.batch_law.NoBatchForm` when the kernel does
        not cover this law."""
        if self._rows is None:
            why = self._why_not()
            if why is not None:
                from autopilot.control.batch_law import NoBatchForm

                raise NoBatchForm(f"{self.name}: {why}")
            hk = self.kernel
            self._rows = (hk.vehicle_row(self.allocator, self._m, self._g, self._j,
                                         self._fz_min),
                          hk.gains_row(self.gains, self.estimator))
        return self._rows

    def state_vector(self, state: tuple[float, ...]) -> tuple[float, ...]:
        """The state as the kernel's vector: the estimator's floats (15 LESO, 18 FTDO)."""
        return tuple(float(x) for x in state)

    def _setup_kernel(self) -> None:
        """The kernel's rows, and one call to load (or compile) it now rather than at the first
        control step."""
        self._kveh, self._kgk = self.kernel_rows()
        self._step = self.kernel.update
        z3 = (0.0, 0.0, 0.0)
        self._step(z3, z3, z3, z3, (0.0,) * 18, (z3,) * 5, z3, self._kveh,
                   self._kgk)

    def initial_state(self, measurement: Measurement, reference: Reference) -> tuple[float, ...]:
        """The estimator at the measured state with zero disturbance estimates."""
        return self.estimator.initial(measurement)

    def update(self, state: tuple[float, ...], measurement: Measurement, reference: Reference
               ) -> tuple[tuple[float, ...], ControllerOutput]:
        """One control period: :meth:`update_reference`'s result, computed by the compiled
        kernel when :attr:`kernel_choice` is ``'compiled'`` (the same floats; where the Python
        code raises, it is run and raises)."""
        step = self._step
        if step is None:
            return self.update_reference(state, measurement, reference)
        m = measurement
        ns = len(state)
        try:
            res = step(m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s,
                       state if ns == 18 else tuple(state) + _PAD3, reference.p, reference.psi,
                       self._kveh, self._kgk)
        except ZeroDivisionError:
            res = None
        if res is None or not res[0]:
            return self.update_reference(state, measurement, reference)
        _, cmd, tz_a, tau, tau_a, ev, rpsi, new, sat = res
        d_p, d_w = self.estimator.estimates(state)
        out = _tuple_new(ControllerOutput, (_tuple_new(ActuatorCommand, cmd), tz_a, 0.0, tau,
                                            tau_a, ev, rpsi, _ZERO3, _ZERO3, d_p, d_w[2],
                                            _tuple_new(Saturation, sat), False))
        return (new if ns == 18 else new[:ns]), out

    def update_reference(self, state: tuple[float, ...], measurement: Measurement,
                         reference: Reference) -> tuple[tuple[float, ...], ControllerOutput]:
        """The reference update (module doc): the loops, the allocation, one estimator step."""
        g, meas = self.gains, measurement
        m = self._m
        d_p, d_w = self.estimator.estimates(state)
        v = meas.v_ned_m_s
        mu = outer_loop_accel(meas.p_ned_m, v, reference.p, g.k1_per_s2, g.k2_per_s, d_p)
        tz, b3, limited = thrust_vector(mu, m, self._g, g.tiltmax_rad, self._fz_min)
        psi_ref = reference.psi
        phi_d, theta_d = attitude_from_axis(b3, psi_ref[0])
        eta, w = meas.eta_rad, meas.omega_frd_rad_s
        ff = None
        if g.feedforward == "flatness":
            if limited:  # the limited thrust vector has no known derivatives: yaw only
                ff = ((0.0, 0.0, psi_ref[1]), (0.0, 0.0, psi_ref[2]))
            else:
                fs = flat_state(mu, reference.p[3], reference.p[4], psi_ref, m, self._g)
                ff = (fs.eta_dot_rad_s, fs.eta_ddot_rad_s2)
        tau = inner_loop_moments(eta, w, phi_d, theta_d, psi_ref, g.katt_per_s2, g.krate_per_s,
                                 g.kyaw_per_s2, g.kyawrate_per_s, self._j, d_w, ff)
        alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
        tz_a, el, em, en = alloc.achieved
        rot = rotation_rows(eta[0], eta[1], eta[2])
        k = tz_a / m
        acc = (k * rot[2], k * rot[5], k * rot[8] + self._g)
        jx, jy, jz = self._j
        gx, gy, gz = gyroscopic(w, jx, jy, jz)
        alpha = ((el - gx) / jx, (em - gy) / jy, (en - gz) / jz)
        new = self.estimator.step(state, meas, acc, alpha)
        pd1 = reference.p[1]
        ev = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
        out = ControllerOutput(alloc.command, tz_a, 0.0, tau, (el, em, en), ev,
                               (w[2] - psi_ref[1]), _ZERO3, _ZERO3, d_p, d_w[2],
                               alloc.saturation, False)
        return new, out
