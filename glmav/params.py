"""GLMAV vehicle parameters (paper Table 1) plus the actuator limits Table 1 lacks.

The simulator's *true* vehicle and the autopilot's *nominal* model are separate files with this
schema, equal by default, so a model mismatch is one edited file away; each upper package knows
where its own file is (``sitl.vehicle``, ``autopilot.vehicle``), this module only loads the file it
is given. Units are in the key names; SI everywhere.

Sign convention (ERRATA): NED inertial frame, FRD body frame; alpha, beta < 0 so that positive
squared rotor speeds give T_z < 0, an upward thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from glmav.config import load_dataclass, require_nonnegative, require_positive


@dataclass(frozen=True)
class VehicleParams:
    """Table 1 of the paper (names carry units) and actuator limits (documented defaults)."""

    # --- Table 1 -----------------------------------------------------------------------------
    alpha_N_s2_per_rad2: float  # upper-rotor thrust coefficient (< 0)
    beta_N_s2_per_rad2: float  # lower-rotor thrust coefficient (< 0)
    gamma1_Nm_s2_per_rad2: float  # upper-rotor yaw coefficient
    gamma2_Nm_s2_per_rad2: float  # lower-rotor yaw coefficient
    air_density_kg_m3: float
    sigma_efficiency: float  # coaxial thrust efficiency, 0.8 <= sigma <= 1
    cx_drag: float
    cy_drag: float
    cz_drag: float
    rotor2_offset_d_m: float  # d: distance from G to the lower-rotor hub O2
    body_diameter_D_m: float  # D
    gravity_m_s2: float
    jxx_kg_m2: float
    jyy_kg_m2: float
    jzz_kg_m2: float
    body_length_l_m: float  # l
    mass_kg: float
    cylinder_area_sc_m2: float  # S_c
    rotor_disc_area_sprop_m2: float  # S_prop
    half_sphere_area_ss_m2: float  # S_s
    # --- actuator limits and rotor model (not in Table 1; defaults documented in the TOML) ----
    omega1_min_rad_s: float = 0.0
    omega1_max_rad_s: float = 451.68  # 2 x hover
    omega2_min_rad_s: float = 0.0
    omega2_max_rad_s: float = 476.50  # 2 x hover
    delta_max_rad: float = 0.2617993877991494  # 15 deg, both swashplate angles
    rotor_time_constant_s: float = 0.0  # first-order rotor-speed lag; 0 = instantaneous
    downwash_model: Literal["momentum", "none"] = "momentum"

    def validate(self) -> None:
        """Reject non-physical values; the message names the key (the loader adds the file)."""
        positive = (
            "air_density_kg_m3", "rotor2_offset_d_m", "body_diameter_D_m", "gravity_m_s2",
            "jxx_kg_m2", "jyy_kg_m2", "jzz_kg_m2", "body_length_l_m", "mass_kg",
            "cylinder_area_sc_m2", "rotor_disc_area_sprop_m2", "half_sphere_area_ss_m2",
            "omega1_max_rad_s", "omega2_max_rad_s", "delta_max_rad",
        )
        require_positive(self, *positive)
        require_nonnegative(self, "cx_drag", "cy_drag", "cz_drag", "omega1_min_rad_s",
                            "omega2_min_rad_s", "rotor_time_constant_s")
        if not 0.8 <= self.sigma_efficiency <= 1.0:
            raise ValueError(
                f"key 'sigma_efficiency': must lie in [0.8, 1], got {self.sigma_efficiency!r}")
        for name in ("alpha_N_s2_per_rad2", "beta_N_s2_per_rad2"):
            if not getattr(self, name) < 0.0:
                value = getattr(self, name)
                raise ValueError(f"key {name!r}: must be < 0 (NED: thrust up), got {value!r}")
        if self.omega1_min_rad_s >= self.omega1_max_rad_s:
            raise ValueError("key 'omega1_min_rad_s': must be below omega1_max_rad_s")
        if self.omega2_min_rad_s >= self.omega2_max_rad_s:
            raise ValueError("key 'omega2_min_rad_s': must be below omega2_max_rad_s")
        if self.delta_max_rad >= math.pi / 2:
            raise ValueError(f"key 'delta_max_rad': must be < pi/2, got {self.delta_max_rad!r}")
        det = self.sigma_efficiency * (
            self.alpha_N_s2_per_rad2 * self.gamma2_Nm_s2_per_rad2
            - self.beta_N_s2_per_rad2 * self.gamma1_Nm_s2_per_rad2
        )
        if det == 0.0:
            raise ValueError("keys 'gamma1/gamma2': thrust and yaw maps are singular (D = 0)")

    # --- derived values --------------------------------------------------------------------
    @property
    def weight_N(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    def hover_omegas(self) -> tuple[float, float]:
        """Rotor speeds (rad/s) with T_z = -m g and N = 0 (ERRATA: 225.84, 238.25 rad/s)."""
        s, a, b = self.sigma_efficiency, self.alpha_N_s2_per_rad2, self.beta_N_s2_per_rad2
        g1, g2 = self.gamma1_Nm_s2_per_rad2, self.gamma2_Nm_s2_per_rad2
        tz = -self.weight_N
        det = s * (a * g2 - b * g1)
        w1 = g2 * tz / det
        w2 = -g1 * tz / det
        return math.sqrt(w1), math.sqrt(w2)


def load_vehicle(path: str | Path) -> VehicleParams:
    """Load and validate the vehicle file ``path`` (strict: unknown keys are errors)."""
    return load_dataclass(VehicleParams, path)
