"""The landed state (MAV_LANDED_STATE) and the touchdown detector.

Disarmed, the state follows the measurement (ON_GROUND below ``land_alt_m`` above home, else
IN_AIR). Armed, the FlightManager moves it through TAKEOFF, IN_AIR and LANDING; a landing is
detected when the vehicle is below ``land_alt_m`` with |v| < ``land_v_m_s`` for ``land_t_s``
(PX4's land detector), which ends in ON_GROUND.
"""

from __future__ import annotations

import enum
import math

from autopilot.commander.config import FlightConfig
from glmav.signals import Measurement


class Landed(enum.IntEnum):
    """MAV_LANDED_STATE values (EXTENDED_SYS_STATE.landed_state)."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


def near_ground(meas: Measurement | None, config: FlightConfig) -> bool:
    """Below ``land_alt_m`` above home (False without a measurement)."""
    return meas is not None and -meas.p_ned_m[2] < config.land_alt_m


class LandDetector:
    """The landed state and the touchdown timer (see module doc)."""

    def __init__(self, state: Landed = Landed.UNDEFINED) -> None:
        self.state = state
        self._since: float | None = None

    @property
    def grounded(self) -> bool:
        """On the ground or not known yet (a vehicle that has not flown)."""
        return self.state in (Landed.ON_GROUND, Landed.UNDEFINED)

    def restart(self) -> None:
        """Forget a touchdown being timed (on arming)."""
        self._since = None

    def update(self, meas: Measurement, config: FlightConfig, *, armed: bool,
               landing_mode: bool) -> bool:
        """Follow the measurement; True when a touchdown is detected at this step."""
        near = near_ground(meas, config)
        slow = math.sqrt(sum(v * v for v in meas.v_ned_m_s)) < config.land_v_m_s
        if not armed:
            self.state = Landed.ON_GROUND if near else Landed.IN_AIR
            self._since = None
            return False
        if self.grounded:
            self.state = Landed.ON_GROUND if near else Landed.IN_AIR
            return False
        if self.state == Landed.IN_AIR and landing_mode:
            self.state = Landed.LANDING
        if self.state == Landed.TAKEOFF:
            return False
        if not (near and slow):
            self._since = None
            return False
        if self._since is None:
            self._since = meas.t_s
            return False
        if meas.t_s - self._since < config.land_t_s:
            return False
        self._since = None
        self.state = Landed.ON_GROUND
        return True
