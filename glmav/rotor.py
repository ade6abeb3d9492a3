"""The coaxial rotor: thrust (paper Eq. 5) and rotor moments (Eq. 10) of a vehicle.

One definition shared by both sides: the simulator evaluates it on the TRUE vehicle
(``sitl.model``), the autopilot on its NOMINAL model (``autopilot.control.allocation``: forward
maps and the ERRATA Eq. 14 inversion built on them). Frames: body FRD; alpha, beta < 0 so that
positive squared speeds give T_z < 0 (up). Plain floats and ``math``: both callers are hot loops.

With W_i = Omega_i^2 and the swashplate angles delta_cx, delta_cy (lower rotor only):

    T = [-beta s_cy c_cx W2, -beta s_cx W2, sigma alpha W1 + sigma beta c_cx c_cy W2]   (Eq. 5)
    tau = [-d beta s_cx W2, d beta s_cy c_cx W2, gamma1 W1 + gamma2 W2]                 (Eq. 10)

so T_x = -M/d and T_y = L/d (ERRATA).
"""

from __future__ import annotations

import math

from glmav.params import VehicleParams
from glmav.signals import Vec3

__all__ = ["rotor_moments_eq10", "rotor_thrust_eq5"]


def rotor_thrust_eq5(omega1: float, omega2: float, delta_cx: float, delta_cy: float,
                     vehicle: VehicleParams) -> Vec3:
    """Rotor thrust [T_x, T_y, T_z] in FRD, N (paper Eq. 5), lateral components included."""
    s, b = vehicle.sigma_efficiency, vehicle.beta_N_s2_per_rad2
    w1, w2 = omega1 * omega1, omega2 * omega2
    sx, cx = math.sin(delta_cx), math.cos(delta_cx)
    sy, cy = math.sin(delta_cy), math.cos(delta_cy)
    return (-b * sy * cx * w2, -b * sx * w2,
            s * vehicle.alpha_N_s2_per_rad2 * w1 + s * b * cx * cy * w2)


def rotor_moments_eq10(omega1: float, omega2: float, delta_cx: float, delta_cy: float,
                       vehicle: VehicleParams) -> Vec3:
    """Rotor moments [L, M, N] in FRD, N m (paper Eq. 10)."""
    w1, w2 = omega1 * omega1, omega2 * omega2
    sx, cx = math.sin(delta_cx), math.cos(delta_cx)
    sy = math.sin(delta_cy)
    db = vehicle.rotor2_offset_d_m * vehicle.beta_N_s2_per_rad2
    return (-db * sx * w2, db * sy * cx * w2,
            vehicle.gamma1_Nm_s2_per_rad2 * w1 + vehicle.gamma2_Nm_s2_per_rad2 * w2)
