"""Return to launch (PX4 AUTO_RTL): climb to the return altitude, fly to the nearest safe point,
descend, land.

The destination, chosen when the return begins, by a direct path, is the one nearest the vehicle
horizontally among the candidates of the parameter ``rtl_type`` (PX4 v1.14 ``RTL_TYPE``):

===== ========================================================================================
0     home (the FlightManager's ``home_ned``, moved by DO_SET_HOME) and the uploaded rally
      points (mission type RALLY) - PX4's default "closest safe point, home or rally point"
1     the rally points and the mission landing, not home ("closest safe point other than
      home"); home only when there is neither
3     home, the rally points and the mission landing ("closest destination")
===== ========================================================================================

The mission landing is the position of the uploaded mission's last NAV_LAND item (glmav's
missions have no DO_LAND_START, so the landing pattern is that item alone: a landing at its N, E,
which the descend and land phases below fly); a NAV_LAND without a position (NaN N/E: "land
here") is none. PX4's type 2 (fly the mission path to its landing, or back along it home) is not
implemented: FlightConfig refuses it. On a tie the earlier candidate wins (home, then the rally
points in order, then the mission landing). Altitudes are above home (the simulated ground is
flat, so a rally point's own altitude is not used; PX4 takes it as the destination's altitude for
the return and descent altitudes).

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


def mission_landing(mission) -> Vec3 | None:
    """N E D of the last NAV_LAND item of ``mission`` (glmav.mission.MissionStep list) with a
    position; None without one."""
    for step in reversed(mission):
        if step.command == "LAND":
            p = step.p_ned_m
            if math.isfinite(p[0]) and math.isfinite(p[1]):
                return (float(p[0]), float(p[1]), 0.0)
            return None
    return None


def destination(p_ned: Vec3, home_ned: Vec3, rally_ned=(), rtl_type: float = 0.0,
                landing: Vec3 | None = None) -> tuple[str, Vec3]:
    """(name, N E D) of the return's destination from ``p_ned``: the horizontally nearest of
    the ``rtl_type`` candidates (module doc), the earlier on a tie. Names: "home", "rally point
    K", "mission landing"."""
    candidates = []
    if rtl_type != 1.0:
        candidates.append(("home", tuple(float(c) for c in home_ned)))
    candidates += [(f"rally point {k}", tuple(float(c) for c in r))
                   for k, r in enumerate(rally_ned)]
    if rtl_type != 0.0 and landing is not None:
        candidates.append(("mission landing", landing))
    if not candidates:  # type 1 without rally points or a mission landing
        return "home", tuple(float(c) for c in home_ned)
    best = candidates[0]
    d_best = math.hypot(p_ned[0] - best[1][0], p_ned[1] - best[1][1])
    for name, q in candidates[1:]:
        d = math.hypot(p_ned[0] - q[0], p_ned[1] - q[1])
        if d < d_best:
            best, d_best = (name, q), d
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
              rally_ned=(), landing: Vec3 | None = None) -> tuple[str, Vec3]:
        """Start a return from ``p_ned`` to its destination (:func:`destination` with
        ``config.rtl_type``; ``landing``: the mission landing, or None): the climb phase and
        its target."""
        self.dest_name, self.dest = destination(p_ned, home_ned, rally_ned, config.rtl_type,
                                                landing)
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
