"""The flight-mode configuration: limits, failsafe timeouts and the geofence.

Every key is also a MAVLink parameter (autopilot.mavlink.params: ``name.upper()``); the behaviour
it shapes is described in autopilot.commander.modes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from glmav.config import require_positive
from glmav.mission import MAX_SPEED_M_S


@dataclass(frozen=True)
class FlightConfig:
    """Flight-mode limits and failsafe timeouts (names <= 16 chars: ``name.upper()`` is the
    MAVLink parameter id). Defaults are the documented design values."""

    takeoff_alt_m: float = 2.5  # default takeoff altitude above home (NaN altitude)
    climb_speed_m_s: float = 1.0
    land_speed_m_s: float = 0.7  # PX4 MPC_LAND_SPEED default
    land_alt_m: float = 0.3  # "near ground": altitude above home below this
    land_v_m_s: float = 0.2
    land_t_s: float = 1.0
    # HOLD / OFFBOARD prefilter: a 2 m step within 10 cm in 1.9 s, a 5 m climb in 2.9 s (20 deg
    # tilt, 6 deg swashplate, 57 % of the rotor-speed range: docs/mavlink.md "Setpoint shaping")
    max_speed_m_s: float = 3.0  # PX4 MPC_XY_VEL_MAX analogue (vector norm)
    max_accel_m_s2: float = 3.0  # PX4 MPC_ACC_HOR
    bandwidth_rad_s: float = 4.0  # position-law bandwidth (PX4 MPC_XY_P / MPC_Z_P analogue)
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
    # --- PX4 parity (what MAVSDK and PX4-style scripts expect) --------------------------------
    max_climb_m_s: float = 3.0  # HOLD / OFFBOARD upward speed (PX4 MPC_Z_VEL_MAX_UP)
    max_descent_m_s: float = 1.5  # downward speed (PX4 MPC_Z_VEL_MAX_DN)
    rtl_return_alt_m: float = 60.0  # RTL climbs to this above home (PX4 RTL_RETURN_ALT)
    rtl_land_alt_m: float = 2.0  # then descends above home to this, then lands
    gcs_loss_act: float = 1.0  # GCS-loss action, PX4 NAV_DLL_ACT codes: 1 hold (then land
    #                            after gcs_land_after_s), 2 return, 3 land
    offb_loss_act: float = 0.0  # offboard-loss action, PX4 COM_OBL_RC_ACT codes: 0 (PX4's
    #                             position mode: a hold without RC) or 5 hold (then land after
    #                             offboard_land_s), 3 return, 4 land
    fence_action: float = 2.0  # the vehicle leaves the geofence in flight: PX4 GF_ACTION codes
    #                            0 none, 1 warning, 2 hold (PX4's default), 3 return, 4
    #                            terminate (motors stopped), 5 land
    rtl_type: float = 0.0  # the return's destinations, PX4 RTL_TYPE codes: 0 home or a rally
    #                        point (PX4's default), 1 a rally point or the mission landing
    #                        (home if neither), 3 the closest of all; 2 (the mission path) is
    #                        not implemented (autopilot.navigator.rtl)

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not math.isfinite(v) or v < 0.0:
                raise ValueError(f"key {f.name!r}: must be finite and >= 0, got {v!r}")
        require_positive(self, "takeoff_alt_m", "climb_speed_m_s", "land_speed_m_s", "land_alt_m",
                         "land_v_m_s", "max_speed_m_s", "max_accel_m_s2", "bandwidth_rad_s",
                         "yaw_rate_rad_s", "yaw_acc_rad_s2", "wp_speed_m_s", "accept_radius_m",
                         "offboard_loss_s", "fence_radius_m", "fence_max_alt_m",
                         "max_climb_m_s", "max_descent_m_s", "rtl_return_alt_m",
                         "rtl_land_alt_m")
        for name in ("climb_speed_m_s", "land_speed_m_s", "max_speed_m_s", "wp_speed_m_s",
                     "max_climb_m_s", "max_descent_m_s"):
            if getattr(self, name) > MAX_SPEED_M_S:
                raise ValueError(f"key {name!r}: must be <= {MAX_SPEED_M_S:g} m/s, got "
                                 f"{getattr(self, name)!r}")
        if self.takeoff_alt_m > self.fence_max_alt_m:
            raise ValueError("key 'takeoff_alt_m': above fence_max_alt_m")
        if self.gcs_loss_act not in GCS_LOSS_ACTIONS:
            raise ValueError(f"key 'gcs_loss_act': must be one of {sorted(GCS_LOSS_ACTIONS)} "
                             f"(1 hold, 2 return, 3 land), got {self.gcs_loss_act!r}")
        if self.offb_loss_act not in OFFBOARD_LOSS_ACTIONS:
            raise ValueError(f"key 'offb_loss_act': must be one of "
                             f"{sorted(OFFBOARD_LOSS_ACTIONS)} (0 / 5 hold, 3 return, 4 land), got "
                             f"{self.offb_loss_act!r}")
        if self.fence_action not in FENCE_ACTIONS:
            raise ValueError(f"key 'fence_action': must be one of {sorted(FENCE_ACTIONS)} (0 "
                             "none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land), got "
                             f"{self.fence_action!r}")

        if self.rtl_type not in RTL_TYPES:
            why = (" (2, the mission path to its landing, is not implemented)"
                   if self.rtl_type == 2.0 else "")
            raise ValueError(f"key 'rtl_type': must be one of {sorted(RTL_TYPES)} (0 home or "
                             "rally point, 1 rally point or mission landing, 3 closest of "
                             f"all){why}, got {self.rtl_type!r}")

    @property
    def fence_action_name(self) -> str:
        """The geofence-breach action: "none", "warning", "hold", "return", "terminate",
        "land"."""
        return FENCE_ACTIONS[self.fence_action]

    def loss_action(self, link: str) -> str:
        """The failsafe action of link ``"gcs"`` or ``"offboard"``: "hold", "return", "land"."""
        if link == "gcs":
            return GCS_LOSS_ACTIONS[self.gcs_loss_act]
        return OFFBOARD_LOSS_ACTIONS[self.offb_loss_act]


# PX4 codes -> action (NAV_DLL_ACT; COM_OBL_RC_ACT, whose 0 "position mode" is a hold here)
GCS_LOSS_ACTIONS = {1.0: "hold", 2.0: "return", 3.0: "land"}
OFFBOARD_LOSS_ACTIONS = {0.0: "hold", 3.0: "return", 4.0: "land", 5.0: "hold"}
# PX4 GF_ACTION codes -> action on a geofence breach in flight
# PX4 RTL_TYPE codes implemented -> where a return may go (autopilot.navigator.rtl)
RTL_TYPES = {0.0: "home or rally point", 1.0: "rally point or mission landing", 3.0: "closest"}
FENCE_ACTIONS = {0.0: "none", 1.0: "warning", 2.0: "hold", 3.0: "return", 4.0: "terminate",
                 5.0: "land"}
