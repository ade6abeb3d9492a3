"""The geofence: a cylinder about home that setpoints, repositions, takeoffs and mission items
must stay inside (the FlightManager refuses them otherwise; the TRAJECTORY scenario is not
fenced)."""

from __future__ import annotations

import math
from typing import NamedTuple


class Geofence(NamedTuple):
    """Horizontal radius about home and the highest altitude above home (m)."""

    radius_m: float
    max_alt_m: float

    def contains(self, p_ned) -> bool:
        """``p_ned`` (NED about home, m) is finite and inside the cylinder."""
        if not all(math.isfinite(c) for c in p_ned):
            return False
        return math.hypot(p_ned[0], p_ned[1]) <= self.radius_m and -p_ned[2] <= self.max_alt_m
