"""Attitude / body-rate + thrust control: what OFFBOARD flies for SET_ATTITUDE_TARGET.

PX4 semantics (offboard docs, mavlink_receiver): a normalised collective thrust in [0, 1] with
either an attitude quaternion or body rates (FRD, rad/s). Thrust maps linearly to the thrust
magnitude, ``hover_thrust`` (PX4 MPC_THR_HOVER, 0.5) giving the weight: |T_z| = thrust / hover
m g, so 1.0 asks for twice the weight (the allocation clips at the rotor-speed box).

- attitude: the inner loop of the hierarchical baselines (autopilot.control.hierarchical
  :func:`inner_loop_moments`, a PD on the Euler angles mapped to body rates, plus the gyroscopic
  term) toward the quaternion's roll, pitch and yaw;
- body rates: tau = J K_w (w_d - w) + w x J w (a P loop on the rates; an ignored rate axis holds
  zero rate on that axis).

Every command goes through the vehicle's allocation (Eq. 14, autopilot.control.allocation).
Plain floats; pure (no state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from autopilot.control.allocation import Allocator
from autopilot.control.controller import ControllerOutput
from autopilot.control.hierarchical import gyroscopic, inner_loop_moments
from glmav.frames import euler_from_quat
from glmav.params import VehicleParams
from glmav.signals import Measurement

_ZERO3 = (0.0, 0.0, 0.0)


class AttitudeTarget(NamedTuple):
    """One SET_ATTITUDE_TARGET: ``q`` [w, x, y, z] (None = body rates), ``rates`` FRD rad/s
    (NaN = axis ignored), ``thrust`` in [0, 1]."""

    t_s: float
    q: tuple[float, float, float, float] | None
    rates: tuple[float, float, float]
    thrust: float


@dataclass(frozen=True)
class AttitudeGains:
    """Inner-loop gains (the LESO preset's inner loop) and the thrust map."""

    katt_per_s2: float = 100.0
    krate_per_s: float = 20.0
    kyaw_per_s2: float = 25.0
    kyawrate_per_s: float = 10.0
    kbodyrate_per_s: float = 20.0
    hover_thrust: float = 0.5  # PX4 MPC_THR_HOVER


class AttitudeLaw:
    """Attitude or body-rate + thrust -> allocated command (see module doc)."""

    def __init__(self, vehicle: VehicleParams, gains: AttitudeGains | None = None) -> None:
        self.gains = AttitudeGains() if gains is None else gains
        self._m, self._g = vehicle.mass_kg, vehicle.gravity_m_s2
        self._j = (vehicle.jxx_kg_m2, vehicle.jyy_kg_m2, vehicle.jzz_kg_m2)
        self.allocator = Allocator(vehicle)

    def thrust_N(self, thrust: float) -> float:
        """T_z (N, < 0 up) of a normalised thrust."""
        return -thrust / self.gains.hover_thrust * self._m * self._g

    def moments(self, meas: Measurement, target: AttitudeTarget):
        g = self.gains
        eta, w = meas.eta_rad, meas.omega_frd_rad_s
        if target.q is not None:
            phi_d, theta_d, psi_d = euler_from_quat(target.q)
            return inner_loop_moments(eta, w, phi_d, theta_d, (psi_d, 0.0, 0.0), g.katt_per_s2,
                                      g.krate_per_s, g.kyaw_per_s2, g.kyawrate_per_s, self._j,
                                      _ZERO3)
        wd = tuple(0.0 if math.isnan(r) else r for r in target.rates)
        gx, gy, gz = gyroscopic(w, *self._j)
        k = g.kbodyrate_per_s
        jx, jy, jz = self._j
        return (jx * k * (wd[0] - w[0]) + gx, jy * k * (wd[1] - w[1]) + gy,
                jz * k * (wd[2] - w[2]) + gz)

    def command(self, meas: Measurement, target: AttitudeTarget) -> ControllerOutput:
        tz = self.thrust_N(target.thrust)
        tau = self.moments(meas, target)
        alloc = self.allocator.allocate(tz, tau[0], tau[1], tau[2])
        tz_a, el, em, en = alloc.achieved
        return ControllerOutput(alloc.command, tz_a, 0.0, tau, (el, em, en), _ZERO3, 0.0,
                                _ZERO3, _ZERO3, _ZERO3, 0.0, alloc.saturation, False)
