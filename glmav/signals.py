"""Signals that cross module boundaries: measurements, references and actuator commands.

Plain immutable tuples of floats in SI units and the project's frames (NED / FRD / Euler ZYX), so
that hot loops unpack them without numpy overhead. Conversions to and from MAVLink units happen in
``glmav.mav`` only.
"""

from __future__ import annotations

from typing import NamedTuple

Vec3 = tuple[float, float, float]


class ActuatorCommand(NamedTuple):
    """The vehicle's four actuators (paper Eq. 5, 10): rotor speeds and swashplate angles.

    Order and meaning are fixed here and mapped to HIL_ACTUATOR_CONTROLS.controls[0..3] in
    ``glmav.mav.hil`` (the one place that documents the wire mapping).
    """

    omega1_rad_s: float  # upper rotor speed, >= 0
    omega2_rad_s: float  # lower rotor speed, >= 0
    delta_cx_rad: float  # swashplate incidence about body x
    delta_cy_rad: float  # swashplate incidence about body y


class Measurement(NamedTuple):
    """What the autopilot measures (paper §3.3: p, v, eta, omega), possibly noisy."""

    t_s: float
    p_ned_m: Vec3
    v_ned_m_s: Vec3
    eta_rad: Vec3  # (phi, theta, psi), Euler ZYX
    omega_frd_rad_s: Vec3


class Reference(NamedTuple):
    """Desired position with four derivatives and yaw with two (paper Assumption 2).

    ``p[k]`` is the k-th time derivative of p_d (k = 0..4), NED; ``psi[k]`` the k-th of psi_d.
    """

    p: tuple[Vec3, Vec3, Vec3, Vec3, Vec3]
    psi: tuple[float, float, float]

    @staticmethod
    def hold(p_ned_m: Vec3, psi_rad: float = 0.0) -> Reference:
        """A constant reference: hold a point and a heading."""
        z = (0.0, 0.0, 0.0)
        return Reference((tuple(float(c) for c in p_ned_m), z, z, z, z), (float(psi_rad), 0.0, 0.0))
