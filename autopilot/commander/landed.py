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


# the members the per-step update compares with, as globals (an Enum class attribute costs
# ~0.1 us, through the enum metaclass)
_GROUNDED = (Landed.ON_GROUND, Landed.UNDEFINED)
_ON_GROUND, _IN_AIR, _TAKEOFF, _LANDING = (Landed.ON_GROUND, Landed.IN_AIR, Landed.TAKEOFF,
                                           Landed.LANDING)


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
        return self.state in _GROUNDED

    def restart(self) -> None:
        """Forget a touchdown being timed (on arming)."""
        self._since = None

    def update(self, meas: Measurement, config: FlightConfig, *, armed: bool,
               landing_mode: bool) -> bool:
        """Follow the measurement; True when a touchdown is detected at this step."""
        near = near_ground(meas, config)
        if not armed:
            self.state = _ON_GROUND if near else _IN_AIR
            self._since = None
            return False
        if self.state in _GROUNDED:
            self.state = _ON_GROUND if near else _IN_AIR
            return False
        if self.state == _IN_AIR and landing_mode:
            self.state = _LANDING
        if self.state == _TAKEOFF:
            return False
        # the speed only near the ground (in the air, as most of the time, it is not needed)
        if not (near and math.sqrt(sum(v * v for v in meas.v_ned_m_s)) < config.land_v_m_s):
            self._since = None
            return False
        if self._since is None:
            self._since = meas.t_s
            return False
        if meas.t_s - self._since < config.land_t_s:
            return False
        self._since = None
        self.state = _ON_GROUND
        return True
