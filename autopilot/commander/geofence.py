"""The geofence: a cylinder about home (FENCE_RADIUS_M, FENCE_MAX_ALT_M, as PX4's
GF_MAX_HOR_DIST / GF_MAX_VER_DIST, measured from home: DO_SET_HOME moves it) and the uploaded
areas (mission type FENCE: inclusion and exclusion polygons and circles, glmav.fence with PX4's
semantics). Setpoints, repositions, takeoffs and mission items must stay inside (the
FlightManager refuses them otherwise; the TRAJECTORY scenario is not fenced). The vehicle
itself leaving it in flight (a velocity setpoint, wind, an overshoot) is a breach:
:class:`BreachMonitor` reports it once per excursion, and the FlightManager takes the
``fence_action`` (PX4 GF_ACTION)."""

from __future__ import annotations

import math
from typing import NamedTuple

from glmav import fence


class Geofence(NamedTuple):
    """Horizontal radius about home, the highest altitude above home (m), uploaded areas;
    ``home_ned``: home, NED about the local origin (the FlightManager's home_ned)."""

    radius_m: float
    max_alt_m: float
    areas: tuple = ()
    home_ned: tuple = (0.0, 0.0, 0.0)

    def contains(self, p_ned) -> bool:
        """``p_ned`` (NED about the local origin, m) is finite, inside the cylinder about home
        and inside the areas (their vertices NED about the origin too)."""
        return self.problem(p_ned) is None

    def problem(self, p_ned) -> str | None:
        """Why ``p_ned`` is outside the fence, with the distance; None if inside."""
        if not all(math.isfinite(c) for c in p_ned):
            return "position not finite"
        h = self.home_ned
        r = math.hypot(p_ned[0] - h[0], p_ned[1] - h[1])
        if r > self.radius_m:
            return f"{r - self.radius_m:.1f} m beyond the {self.radius_m:g} m fence radius"
        alt = h[2] - p_ned[2]  # above home
        if alt > self.max_alt_m:
            return f"{alt - self.max_alt_m:.1f} m above the {self.max_alt_m:g} m fence"
        v = fence.violation(self.areas, p_ned)
        if v is not None:
            where = "outside" if v[1].inclusion else "inside"
            return f"{v[0]:.1f} m {where} fence {v[1].label}"
        return None


class BreachMonitor:
    """Edge detector of the vehicle's own position leaving the fence: :meth:`check` returns the
    problem (Geofence.problem) the first step the vehicle is outside, None otherwise - inside,
    or still outside after a breach already reported; back inside re-arms it."""

    def __init__(self) -> None:
        self.outside = False

    def check(self, fence: Geofence, p_ned) -> str | None:
        why = fence.problem(p_ned)
        if why is None:
            self.outside = False
            return None
        if self.outside:
            return None
        self.outside = True
        return why

    def reset(self) -> None:
        self.outside = False
