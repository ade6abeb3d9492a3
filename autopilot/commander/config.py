"""The flight-mode configuration: limits, failsafe timeouts and the geofence, loaded from TOML.

Every key is also a MAVLink parameter (autopilot.mavlink.params: ``name.upper()``); the behaviour
it shapes is described in autopilot.commander.modes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from glmav.config import load_dataclass, require_positive


@dataclass(frozen=True)
class FlightConfig:
    """Flight-mode limits and failsafe timeouts (names <= 16 chars: ``name.upper()`` is the
    MAVLink parameter id). Defaults are the documented design values."""

    takeoff_alt_m: float = 2.5  # default takeoff altitude above home (NaN altitude)
    climb_speed_m_s: float = 1.0
    land_speed_m_s: float = 0.5
    land_alt_m: float = 0.3  # "near ground": altitude above home below this
    land_v_m_s: float = 0.2
    land_t_s: float = 1.0
    max_speed_m_s: float = 2.0  # HOLD / OFFBOARD prefilter
    max_accel_m_s2: float = 1.0
    bandwidth_rad_s: float = 1.0
    yaw_rate_rad_s: float = 0.5
    yaw_acc_rad_s2: float = 1.0
    wp_speed_m_s: float = 1.0
    accept_radius_m: float = 0.5  # default acceptance radius (items with 0)
    offboard_loss_s: float = 0.5  # setpoint age that ends OFFBOARD
    offboard_land_s: float = 5.0  # then HOLD this long before LAND
    gcs_timeout_s: float = 0.0  # GCS heartbeat loss failsafe; 0 = off
    gcs_land_after_s: float = 10.0
    disarm_preflt_s: float = 10.0  # armed idle on the ground -> disarm; 0 = off
    fence_radius_m: float = 200.0
    fence_max_alt_m: float = 150.0

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v) or v < 0.0:
                raise ValueError(f"key {f.name!r}: must be finite and >= 0, got {v!r}")
        require_positive(self, "takeoff_alt_m", "climb_speed_m_s", "land_speed_m_s", "land_alt_m",
                         "land_v_m_s", "max_speed_m_s", "max_accel_m_s2", "bandwidth_rad_s",
                         "yaw_rate_rad_s", "yaw_acc_rad_s2", "wp_speed_m_s", "accept_radius_m",
                         "offboard_loss_s", "fence_radius_m", "fence_max_alt_m")
        for name in ("climb_speed_m_s", "land_speed_m_s", "max_speed_m_s", "wp_speed_m_s"):
            if getattr(self, name) > 20.0:
                raise ValueError(f"key {name!r}: must be <= 20 m/s, got {getattr(self, name)!r}")
        if self.takeoff_alt_m > self.fence_max_alt_m:
            raise ValueError("key 'takeoff_alt_m': above fence_max_alt_m")


def load_flight_config(path: str | Path) -> FlightConfig:
    """A FlightConfig from a TOML file (strict: unknown keys are errors)."""
    return load_dataclass(FlightConfig, path)
