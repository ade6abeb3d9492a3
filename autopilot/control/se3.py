"""Geometric tracking control on SE(3) with flatness feed-forward (a reconstruction).

After Lee, Leok and McClamroch, *Geometric tracking control of a quadrotor UAV on SE(3)*, IEEE
CDC 2010 (the reference baseline of RotorPy and most research stacks), written from the
paper's equations for this vehicle; not any published code. Lee et al. already use e3 downward
and the thrust f along -R e3, i.e. NED / FRD with T_z = -f (ERRATA sign convention). Frames: NED /
FRD; R body -> NED; plain floats in the update. See docs/baselines.md.

Position (Lee Eq. 12-13, gains per unit mass, k_x = m kx, k_v = m kv):

    e_x = p - p_d,  e_v = v - p_d'
    F_d = m (p_d'' - kx e_x - kv e_v - g e3)          (the force -f R e3 wanted)
    T_z = F_d . R e3   (Lee: f = -F_d . R e3),   b3_d = -F_d / |F_d|

F_d also subtracts the body drag the NOMINAL model predicts in still air (paper Eq. 6-7 at the
measured v and R, :func:`still_air_drag_ned`: the law has no integral action, and without it the
drag of a 1.4 m/s move is a 1.3 mm Scenario 1 error; a model-based feed-forward in the spirit of
Faessler et al. 2018, not part of Lee's law; the downwash is taken at hover thrust). F_d is
limited as the hierarchical loops limit theirs (tilt <= ``tiltmax_rad``, vertical part
>= ``thrust_min_ratio`` m g: :func:`autopilot.control.hierarchical.thrust_vector`), an addition
to Lee's law. Lee's b1_d is chosen as y_c x b3_d (y_c = (-s psi_d, c psi_d, 0)) so that the ZYX
yaw of R_d is psi_d: R_d is the flatness attitude (:mod:`autopilot.control.flatness`, F3).
Omega_d and Omega_d' are the flatness body rates and accelerations of the wanted acceleration
p_d'' - kx e_x - kv e_v with the reference's jerk and snap (F4-F7; zero while F_d is limited).

Attitude (Lee Eq. 10-11, 15-16; gains normalised by the inertia, K_R = J diag(kr), K_W = J
diag(kw)):

    e_R = (R_d^T R - R^T R_d)^vee / 2,   e_W = W - R^T R_d W_d
    tau = -J (kr e_R + kw e_W) + W x J W - J (W x R^T R_d W_d - R^T R_d W_d')

which makes J e_W' = -J (kr e_R + kw e_W) exactly, and e_R' = C e_W with
C = (tr(R^T R_d) I - R^T R_d) / 2 -> I: near the desired attitude each axis of e_R obeys
e'' + kw e' + kr e = 0 (:func:`attitude_error`, :func:`rate_error`, :func:`attitude_moment`).
(T_z, tau) go through the same allocation (Eq. 14 corrected, autopilot.control.allocation).

:meth:`Se3Law.update` runs the compiled form (:mod:`autopilot.control.se3_kernel`, the same
floats as :meth:`Se3Law.update_reference`, which stays the reference:
tests/twins/test_se3_kernel.py) for the exact allocation; the law is an
:class:`autopilot.control.batch_law.CompiledLaw`, so campaigns fly it batched.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Literal

import numpy as np

from autopilot.control.allocation import Allocator, Saturation
from autopilot.control.batch_law import NoBatchForm
from autopilot.control.controller import ControllerOutput
from autopilot.control.flatness import attitude_from_thrust_axis, flat_state
from autopilot.control.hierarchical import thrust_vector
from glmav import jit
from glmav.config import load_dataclass, require_positive
from glmav.frames import rotation_rows
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement, Reference, Vec3

__all__ = ["Se3Gains", "Se3Law", "attitude_error", "attitude_moment", "load_se3_gains",
           "rate_error", "still_air_drag_ned"]

_ZERO3 = (0.0, 0.0, 0.0)
_tuple_new = tuple.__new__
Rot = tuple[float, ...]  # row-major 3 x 3


@dataclass(frozen=True)
class Se3Gains:
    """Gains of the SE(3) law (per unit mass / per unit inertia); units in the names."""

    kx_per_s2: float  # position gain k_x / m
    kv_per_s: float  # velocity gain k_v / m
    kr_per_s2: float  # attitude gain, roll/pitch (K_R = J kr)
    kw_per_s: float  # body-rate gain, roll/pitch (K_W = J kw)
    kr_yaw_per_s2: float  # attitude gain, yaw
    kw_yaw_per_s: float  # body-rate gain, yaw
    tiltmax_rad: float  # tilt limit of F_d
    thrust_min_ratio: float  # -F_d,z >= this m g
    allocation: Literal["exact", "small_angle"]
    rate_hz: float

    def validate(self) -> None:
        require_positive(self, "kx_per_s2", "kv_per_s", "kr_per_s2", "kw_per_s",
                         "kr_yaw_per_s2", "kw_yaw_per_s", "tiltmax_rad", "thrust_min_ratio",
                         "rate_hz")
        if not self.tiltmax_rad < 1.5707963267948966:
            raise ValueError("key 'tiltmax_rad': must be < pi/2")
        if not self.thrust_min_ratio < 1.0:
            raise ValueError("key 'thrust_min_ratio': must be < 1")


def _mtm(a: Rot, b: Rot) -> Rot:
    """a^T b, row-major."""
    return tuple(a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j]
                 for i in range(3) for j in range(3))


def _mv(a: Rot, v: Vec3) -> Vec3:
    return (a[0] * v[0] + a[1] * v[1] + a[2] * v[2], a[3] * v[0] + a[4] * v[1] + a[5] * v[2],
            a[6] * v[0] + a[7] * v[1] + a[8] * v[2])


def attitude_error(r: Rot, r_d: Rot) -> Vec3:
    """e_R = (R_d^T R - R^T R_d)^vee / 2 (Lee Eq. 10); with E = R_d^T R, (E - E^T)^vee / 2."""
    e = _mtm(r_d, r)
    return (0.5 * (e[7] - e[5]), 0.5 * (e[2] - e[6]), 0.5 * (e[3] - e[1]))


def rate_error(r: Rot, w: Vec3, r_d: Rot, w_d: Vec3) -> Vec3:
    """e_W = W - R^T R_d W_d (Lee Eq. 11)."""
    x = _mv(_mtm(r, r_d), w_d)
    return (w[0] - x[0], w[1] - x[1], w[2] - x[2])


def attitude_moment(r: Rot, w: Vec3, r_d: Rot, w_d: Vec3, dw_d: Vec3, j: Vec3, kr: Vec3,
                    kw: Vec3) -> tuple[Vec3, Vec3]:
    """(tau, e_W): tau = -J (kr e_R + kw e_W) + W x J W - J (W x R^T R_d W_d - R^T R_d W_d')
    (module doc, Lee Eq. 16 with K_R = J diag(kr), K_W = J diag(kw)), N m (FRD); J = diag(j).
    e_R, e_W as :func:`attitude_error`, :func:`rate_error`, unrolled (hot path)."""
    a = _mtm(r, r_d)  # R^T R_d; R_d^T R is its transpose
    er0, er1, er2 = 0.5 * (a[5] - a[7]), 0.5 * (a[6] - a[2]), 0.5 * (a[1] - a[3])
    x, y, z = w_d
    b0, b1, b2 = a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z, \
        a[6] * x + a[7] * y + a[8] * z  # R^T R_d W_d
    x, y, z = dw_d
    c0, c1, c2 = a[0] * x + a[1] * y + a[2] * z, a[3] * x + a[4] * y + a[5] * z, \
        a[6] * x + a[7] * y + a[8] * z  # R^T R_d W_d'
    p, q, rr = w
    jx, jy, jz = j
    ew = (p - b0, q - b1, rr - b2)
    tau = (-jx * (kr[0] * er0 + kw[0] * ew[0]) + (jz - jy) * q * rr - jx * (q * b2 - rr * b1 - c0),
           -jy * (kr[1] * er1 + kw[1] * ew[1]) + (jx - jz) * rr * p - jy * (rr * b0 - p * b2 - c1),
           -jz * (kr[2] * er2 + kw[2] * ew[2]) + (jy - jx) * p * q - jz * (p * b1 - q * b0 - c2))
    return tau, ew


def still_air_drag_ned(r: Rot, v: Vec3, t_z: float, vehicle: VehicleParams) -> Vec3:
    """The body drag of the nominal model in still air, NED (N): R (f_w(V) - f_w(V_r)) with
    V = V_r - R^T v (Eq. 6 without wind), f_w(V) = rho/2 [S_c C_x V_x, S_c C_y V_y, S_s C_z V_z]
    |V| (Eq. 7) and V_r = (0, 0, sqrt(|T_z| / (2 rho S_prop))) with the momentum downwash
    (V_r = 0 with ``downwash_model = "none"``), as the simulator applies it."""
    hr = 0.5 * vehicle.air_density_kg_m3
    k = (hr * vehicle.cylinder_area_sc_m2 * vehicle.cx_drag,
         hr * vehicle.cylinder_area_sc_m2 * vehicle.cy_drag,
         hr * vehicle.half_sphere_area_ss_m2 * vehicle.cz_drag)
    vr = 0.0
    if vehicle.downwash_model == "momentum":
        vr = (abs(t_z) / (2.0 * vehicle.air_density_kg_m3 * vehicle.rotor_disc_area_sprop_m2)
              ) ** 0.5
    # V = V_r - R^T v
    ax = -(r[0] * v[0] + r[3] * v[1] + r[6] * v[2])
    ay = -(r[1] * v[0] + r[4] * v[1] + r[7] * v[2])
    az = vr - (r[2] * v[0] + r[5] * v[1] + r[8] * v[2])
    n = (ax * ax + ay * ay + az * az) ** 0.5
    return _mv(r, (k[0] * ax * n, k[1] * ay * n, k[2] * (az * n - vr * vr)))


class Se3Law:
    """The SE(3) geometric law as a :class:`autopilot.control.contract.ControlLaw` (stateless:
    the state is the empty tuple) and a :class:`autopilot.control.batch_law.CompiledLaw`.

    ``kernel``: ``'auto'`` runs :meth:`update` through the compiled form
    (:mod:`autopilot.control.se3_kernel`) when the gains ask for the exact allocation, else
    :meth:`update_reference`; ``'compiled'`` requires it (ValueError otherwise), ``'reference'``
    never uses it. :attr:`kernel_form` is the choice made (``'compiled'`` or ``'reference'``);
    :attr:`kernel` is the kernel module (imported, with numba, on first use).
    """

    def __init__(self, name: str, vehicle: VehicleParams, gains: Se3Gains,
                 rate_hz: float | None = None, *, kernel: str = "auto") -> None:
        gains.validate()
        self.name = name
        self.rate_hz = gains.rate_hz if rate_hz is None else float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.params, self.gains = vehicle, gains
        self._m, self._g = vehicle.mass_kg, vehicle.gravity_m_s2
        self._j = (vehicle.jxx_kg_m2, vehicle.jyy_kg_m2, vehicle.jzz_kg_m2)
        self._kr = (gains.kr_per_s2, gains.kr_per_s2, gains.kr_yaw_per_s2)
        self._kw = (gains.kw_per_s, gains.kw_per_s, gains.kw_yaw_per_s)
        self._fz_min = gains.thrust_min_ratio * vehicle.weight_N
        self.allocator = Allocator(vehicle, gains.allocation)
        self._exact = gains.allocation == "exact"
        self.kernel_form = jit.choose(kernel, why_not=None if self._exact else
                                      "the compiled update covers the exact allocation only")
        self._step = None
        self._rows: tuple[np.ndarray, np.ndarray] | None = None
        if self.kernel_form == "compiled":
            self._rows = self.kernel_rows()
            self._step = self.kernel.update
            z3 = (0.0, 0.0, 0.0)  # load (or compile) it now, not at the first control step
            self._step(z3, z3, z3, z3, (z3,) * 5, z3, self._rows[0], self._rows[1])

    # -- the compiled form (autopilot.control.batch_law.CompiledLaw) --------------------------

    @property
    def kernel(self) -> ModuleType:
        """The kernel module (:mod:`autopilot.control.se3_kernel`, with ``batch_update``)."""
        from autopilot.control import se3_kernel  # numba: imported only when wanted

        return se3_kernel

    def kernel_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle row, gains row) of the kernel; :class:`NoBatchForm` for the small-angle
        allocation, which it does not cover."""
        if not self._exact:
            raise NoBatchForm(f"{self.name}: the compiled update covers the exact allocation "
                              "only")
        if self._rows is None:
            k = self.kernel
            self._rows = (k.vehicle_row(self.params, self.allocator, self.gains.thrust_min_ratio),
                          k.gains_row(self.gains))
        return self._rows

    def state_vector(self, state: tuple[()]) -> tuple[float, ...]:
        """The empty state as the kernel's state vector (no entries)."""
        return ()

    def initial_state(self, measurement: Measurement, reference: Reference) -> tuple[()]:
        """No state."""
        return ()

    def update(self, state: tuple[()], measurement: Measurement, reference: Reference
               ) -> tuple[tuple[()], ControllerOutput]:
        """One control period: :meth:`update_reference`'s result, computed by the compiled kernel
        when :attr:`kernel_form` is ``'compiled'`` (the same floats; where the Python code
        raises, it is run and raises)."""
        step = self._step
        if step is None:
            return self.update_reference(state, measurement, reference)
        ms = measurement
        try:
            res = step(ms.p_ned_m, ms.v_ned_m_s, ms.eta_rad, ms.omega_frd_rad_s, reference.p,
                       reference.psi, self._rows[0], self._rows[1])
        except ZeroDivisionError:
            res = None
        if res is None or not res[0]:
            return self.update_reference(state, measurement, reference)
        _, cmd, tz_a, tau_a, sat, tau, ev, ew2 = res
        # tuple.__new__ is what the NamedTuples' __new__ calls (without its Python frame)
        return state, _tuple_new(ControllerOutput, (
            _tuple_new(ActuatorCommand, cmd), tz_a, 0.0, tau, tau_a, ev, ew2, _ZERO3, _ZERO3,
            _ZERO3, 0.0, _tuple_new(Saturation, sat), False))

    def update_reference(self, state: tuple[()], measurement: Measurement,
                         reference: Reference) -> tuple[tuple[()], ControllerOutput]:
        """The reference update (module doc), in plain Python."""
        g, m = self.gains, self._m
        p, v = measurement.p_ned_m, measurement.v_ned_m_s
        eta, w = measurement.eta_rad, measurement.omega_frd_rad_s
        pd0, pd1, pd2 = reference.p[0], reference.p[1], reference.p[2]
        kx, kv = g.kx_per_s2, g.kv_per_s
        ev = (v[0] - pd1[0], v[1] - pd1[1], v[2] - pd1[2])
        r = rotation_rows(eta[0], eta[1], eta[2])
        drag = still_air_drag_ned(r, v, self.params.weight_N, self.params)
        acc = tuple(pd2[i] - kx * (p[i] - pd0[i]) - kv * ev[i] - drag[i] / m for i in range(3))
        tz_d, b3d, limited = thrust_vector(acc, m, self._g, g.tiltmax_rad, self._fz_min)
        psi = reference.psi
        if limited:  # the limited F_d has no known derivatives
            xb, yb, zb = attitude_from_thrust_axis(b3d, psi[0])
            r_d = (xb[0], yb[0], zb[0], xb[1], yb[1], zb[1], xb[2], yb[2], zb[2])
            w_d, dw_d = _ZERO3, _ZERO3
        else:
            fs = flat_state(acc, reference.p[3], reference.p[4], psi, m, self._g)
            r_d, w_d, dw_d = fs.rotation, fs.omega_frd_rad_s, fs.omega_dot_frd_rad_s2
        # T_z = F_d . R e3, F_d = T_z,d b3_d
        tz = tz_d * (b3d[0] * r[2] + b3d[1] * r[5] + b3d[2] * r[8])
        tau, ew = attitude_moment(r, w, r_d, w_d, dw_d, self._j, self._kr, self._kw)
        alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
        tz_a, el, em, en = alloc.achieved
        out = ControllerOutput(alloc.command, tz_a, 0.0, tau, (el, em, en), ev, ew[2], _ZERO3,
                               _ZERO3, _ZERO3, 0.0, alloc.saturation, False)
        return state, out


def load_se3_gains(path: str | Path) -> Se3Gains:
    """An SE(3) preset, loaded strictly."""
    return load_dataclass(Se3Gains, path)


def make_se3(name: str, vehicle: VehicleParams, g: Se3Gains, rate_hz: float | None = None, *,
             kernel: str = "auto") -> Se3Law:
    """The SE(3) law with gains ``g`` at ``rate_hz`` (default: the preset's); ``kernel`` as
    :class:`Se3Law`'s."""
    return Se3Law(name, vehicle, g, rate_hz, kernel=kernel)
