"""A user's own control law, as docs/baselines.md's template writes one: PD on position plus
gravity compensation, PD on attitude, the project's allocation (Eq. 14). Its gains are in
``user_law_example.toml`` next to this file (the default preset of a plugin law).

Flown by tests/autopilot/control/test_user_law.py as ``--controller
tests.user_law_example:PdLaw`` through glmav-paper, scenario 5, glmav-autopilot / glmav-stack
and a campaign; :class:`BrokenLaw` and :class:`Fragile` break the contract or the flight on
purpose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.control.allocation import Allocator
from autopilot.control.contract import ControllerOutput
from glmav.config import require_positive
from glmav.params import VehicleParams
from glmav.signals import Measurement, Reference

Z3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PdGains:
    kp_per_s2: float  # position: acceleration per metre of error
    kd_per_s: float  # velocity: acceleration per m/s of error
    katt_per_s2: float  # roll / pitch / yaw: angular acceleration per radian
    krate_per_s: float  # body rates: angular acceleration per rad/s
    tiltmax_rad: float
    rate_hz: float

    def validate(self) -> None:
        require_positive(self, "kp_per_s2", "kd_per_s", "katt_per_s2", "krate_per_s",
                         "tiltmax_rad", "rate_hz")


class PdState(NamedTuple):
    t_s: float  # no memory needed; the time of the last update, for the record


class PdLaw:
    """PD + gravity: a = p_d'' - kp e - kd e', thrust vector m (a - g e3) (NED), attitude PD."""

    Gains = PdGains

    def __init__(self, vehicle: VehicleParams, gains: PdGains, rate_hz: float | None = None):
        self.name = "pd-gravity"  # the registry sets the name it was selected by
        self.rate_hz = gains.rate_hz if rate_hz is None else float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.vehicle, self.gains = vehicle, gains
        self.allocator = Allocator(vehicle)

    def initial_state(self, measurement: Measurement, reference: Reference) -> PdState:
        return PdState(measurement.t_s)

    def update(self, state: PdState, measurement: Measurement, reference: Reference
               ) -> tuple[PdState, ControllerOutput]:
        g, veh = self.gains, self.vehicle
        p, v = measurement.p_ned_m, measurement.v_ned_m_s
        pd, vd, ad = reference.p[0], reference.p[1], reference.p[2]
        a = [ad[i] - g.kp_per_s2 * (p[i] - pd[i]) - g.kd_per_s * (v[i] - vd[i])
             for i in range(3)]
        m = veh.mass_kg
        f = [m * a[0], m * a[1], min(m * (a[2] - veh.gravity_m_s2), -0.2 * veh.weight_N)]
        fh, hmax = math.hypot(f[0], f[1]), -f[2] * math.tan(g.tiltmax_rad)
        if fh > hmax:
            f[0], f[1] = f[0] * hmax / fh, f[1] * hmax / fh
        n = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
        b3 = (-f[0] / n, -f[1] / n, -f[2] / n)  # the body z axis wanted (thrust along -z)
        psi_d = reference.psi[0]
        c, s = math.cos(psi_d), math.sin(psi_d)
        phi_d = math.asin(max(-1.0, min(1.0, s * b3[0] - c * b3[1])))
        theta_d = math.atan2(c * b3[0] + s * b3[1], b3[2])
        eta, w = measurement.eta_rad, measurement.omega_frd_rad_s
        err = (eta[0] - phi_d, eta[1] - theta_d,
               math.remainder(eta[2] - psi_d, 2.0 * math.pi))
        j = (veh.jxx_kg_m2, veh.jyy_kg_m2, veh.jzz_kg_m2)
        tau = tuple(j[i] * (-g.katt_per_s2 * err[i] - g.krate_per_s * w[i]) for i in range(3))
        alloc = self.allocator.allocate(-n, tau[0], tau[1], tau[2])
        tz, el, em, en = alloc.achieved
        out = ControllerOutput(alloc.command, tz, 0.0, tau, (el, em, en), Z3, 0.0, Z3, Z3, Z3,
                               0.0, alloc.saturation, False)
        return PdState(measurement.t_s), out


class BrokenLaw(PdLaw):
    """Breaks the contract on purpose: ``how`` = shape | nan | raises (its gain file's name)."""

    how = "shape"

    def update(self, state, measurement, reference):
        state, out = super().update(state, measurement, reference)
        if self.how == "shape":
            return state, out._replace(command=tuple(out.command)[:3])
        if self.how == "nan":
            return state, out._replace(t_z_N=math.nan)
        raise RuntimeError("the law's own bug")


class BrokenNaN(BrokenLaw):
    how = "nan"


class BrokenRaises(BrokenLaw):
    how = "raises"


class Fragile(PdLaw):
    """Flies like PdLaw but raises once airborne for ``raise_after_s`` when the vehicle's mass
    is off (a stand-in for a law that fails mid-flight on some runs only)."""

    raise_after_s = 0.05

    def update(self, state, measurement, reference):
        if measurement.t_s > self.raise_after_s and measurement.p_ned_m[2] > reference.p[0][2]:
            raise FloatingPointError("law diverged below its reference")
        return super().update(state, measurement, reference)
