"""Return to launch (PX4 AUTO_RTL): climb to the return altitude, fly to the nearest safe point,
descend, land.

The destination, chosen when the return begins (PX4 v1.14 ``RTL_TYPE`` 0, its default: "return
to the closest safe point, home or a rally point, by a direct path"): of home (the FlightManager's
``home_ned``, moved by DO_SET_HOME) and the uploaded rally points (mission type RALLY), the one
nearest the vehicle horizontally; home on a tie or without rally points. Altitudes are above
home (the simulated ground is flat, so a rally point's own altitude is not used; PX4 takes it as
the destination's altitude for the return and descent altitudes).

The phases, each flown through the vehicle's prefilter (autopilot.navigator.glide) toward one
target, the next starting when the vehicle is within the acceptance radius of it:

========= ================================================================================
climb     straight up at the current N, E to the return altitude: ``rtl_return_alt_m``
          above home (PX4 RTL_RETURN_ALT), or the current altitude if higher (PX4 never
          descends to return), at most the geofence's ``fence_max_alt_m``
home      horizontally to the destination at the return altitude
descend   straight down to ``rtl_land_alt_m`` above home (PX4 RTL_DESCEND_ALT; skipped if
          already lower), at the prefilter's descent limit ``max_descent_m_s`` (PX4
          MPC_Z_VEL_MAX_DN); over when the altitude is within the acceptance radius of it (the
          horizontal offset does not count: the landing below corrects it), or when the
          reference has arrived there and stopped (a vehicle that hovers off it, e.g. in ground
          effect, lands from there instead of waiting)
land      as LAND (``land_speed_m_s``, PX4 MPC_LAND_SPEED) at the destination, then the land
          detector disarms
========= ================================================================================

Pure state; the navigator (autopilot.navigator.navigator) flies the targets, the commander
(autopilot.commander.modes) owns the mode.
"""

from __future__ import annotations

import math

from autopilot.navigator.params import NavigatorParams
from glmav.signals import Vec3

PHASES = ("climb", "home", "descend", "land")
SETTLED_M, SETTLED_M_S = 1e-3, 1e-3  # the descent's reference has arrived and stopped


def destination(p_ned: Vec3, home_ned: Vec3, rally_ned=()) -> tuple[str, Vec3]:
    """(name, N E D) of the nearest safe point to ``p_ned`` horizontally: home or one of the
    rally points (PX4 RTL_TYPE 0); home wins a tie. Names: "home", "rally point K"."""
    best = ("home", tuple(float(c) for c in home_ned))
    d_best = math.hypot(p_ned[0] - home_ned[0], p_ned[1] - home_ned[1])
    for k, r in enumerate(rally_ned):
        d = math.hypot(p_ned[0] - r[0], p_ned[1] - r[1])
        if d < d_best:
            best, d_best = (f"rally point {k}", tuple(float(c) for c in r)), d
    return best


class Return:
    """The phase of a return, its destination and its target (p NED about the origin, m)."""

    def __init__(self) -> None:
        self.phase = ""
        self.alt_m = 0.0
        self.target: Vec3 | None = None
        self.dest_name = "home"
        self.dest: Vec3 = (0.0, 0.0, 0.0)
        self.home_alt_m = 0.0

    def begin(self, p_ned: Vec3, config: NavigatorParams, home_ned: Vec3 = (0.0, 0.0, 0.0),
              rally_ned=()) -> tuple[str, Vec3]:
        """Start a return from ``p_ned`` to the nearest of home and the rally points: the climb
        phase and its target."""
        self.dest_name, self.dest = destination(p_ned, home_ned, rally_ned)
        self.home_alt_m = -float(home_ned[2])
        alt = min(max(-float(p_ned[2]), self.home_alt_m + config.rtl_return_alt_m),
                  config.fence_max_alt_m)
        self.alt_m = alt
        return self._go("climb", (float(p_ned[0]), float(p_ned[1]), -alt))

    def _go(self, phase: str, target: Vec3) -> tuple[str, Vec3]:
        self.phase, self.target = phase, target
        return phase, target

    def reached(self, p_ned: Vec3, accept_radius_m: float, ref=None) -> bool:
        """The current phase's target is reached by the vehicle at ``p_ned`` (``ref``: the
        reference now, a glmav.signals.Reference, for the descent's arrival test)."""
        if self.target is None:
            return False
        if self.phase == "descend":
            if abs(p_ned[2] - self.target[2]) <= accept_radius_m:
                return True
            return ref is not None and abs(ref.p[0][2] - self.target[2]) <= SETTLED_M \
                and abs(ref.p[1][2]) <= SETTLED_M_S
        return math.dist(p_ned, self.target) <= accept_radius_m

    def advance(self, config: NavigatorParams) -> tuple[str, Vec3]:
        """The phase after the current one (whose target was reached) and its target."""
        n, e = self.dest[0], self.dest[1]
        land_alt = self.home_alt_m + config.rtl_land_alt_m
        if self.phase == "climb":
            return self._go("home", (n, e, -self.alt_m))
        if self.phase == "home" and self.alt_m > land_alt:
            return self._go("descend", (n, e, -land_alt))
        return self._go("land", (n, e, 1.0))  # below the ground: LAND's target

    def cancel(self) -> None:
        self.phase, self.target = "", None
