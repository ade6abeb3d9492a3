"""Mission execution: the item walk of MISSION mode, pure and socket-free, simulated time only.

:class:`MissionExecutor` owns the mission (a list of :class:`glmav.mission.MissionStep`), the
current item, whether the mission is done, and the current leg: a rest-to-rest min-snap curve from
the current reference to the item (autopilot.navigation.minsnap.waypoint_trajectory). An item is
reached when its leg has ended and the vehicle is within the acceptance radius (TAKEOFF: altitude
error), and after its hold time. NAV_TAKEOFF climbs at the current N, E; NAV_LAND flies to its
N, E (NaN = current) then descends until the vehicle reports the touchdown
(:meth:`MissionExecutor.touched_down`). A jump to another item while flying
(:meth:`MissionExecutor.jump`) first brakes to the reference's stopping point, then flies a new
leg.

It knows nothing of modes, arming or the ground station. The vehicle drives it (the commander,
``autopilot.commander.modes.FlightManager``: whether to fly, and with which reference and
measurement) and hands it a :class:`MissionHost`, the narrow interface through which the executor
asks for what it cannot do itself: tell the ground station, descend or brake through the
vehicle's prefilter, report the flight phase, and say that the mission is over.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from autopilot.navigation.minsnap import waypoint_trajectory
from autopilot.navigation.reference import Trajectory
from glmav.mission import MissionStep
from glmav.signals import Measurement, Reference, Vec3


class LegLimits(NamedTuple):
    """What shapes a leg: cruise speed, acceleration and yaw-rate limits, and the acceptance
    radius of items that give 0."""

    wp_speed_m_s: float
    max_accel_m_s2: float
    yaw_rate_rad_s: float
    accept_radius_m: float


class MissionHost(Protocol):
    """What the executor asks of the vehicle (implemented by the commander)."""

    def note(self, t_s: float, text: str, reached_seq: int | None = None) -> None:
        """Tell the ground station (``reached_seq``: this item was reached)."""

    def glide_to(self, t_s: float, kind: str, target: tuple[Vec3, float]) -> None:
        """Leave the leg: the vehicle's prefilter ``kind`` ("main" to brake, "land" to descend)
        from the current reference toward ``target`` = (p NED, yaw)."""

    def taking_off(self) -> None:
        """A TAKEOFF item starts climbing (the vehicle is not yet in the air)."""

    def airborne(self) -> None:
        """A TAKEOFF item reached its altitude."""

    def landing(self) -> None:
        """A LAND item starts its descent."""

    def finished(self, t_s: float) -> None:
        """The last item was reached."""


class MissionExecutor:
    """The mission, its current item and its progress (see module doc)."""

    def __init__(self, limits: LegLimits) -> None:
        self.limits = limits
        self.mission: list[MissionStep] = []
        self.current = 0
        self.done = False
        self.leg: Trajectory | None = None
        self.phase = ""  # "fly", "hold", "land", "brake" (before a jump)
        self._goal: Vec3 | None = None
        self._hold_until: float | None = None

    # --- the mission and its current item -----------------------------------------------------
    def load(self, steps: list[MissionStep]) -> None:
        """A new mission (checked by the caller), from its first item."""
        self.mission = list(steps)
        self.current = 0
        self.done = False

    def start_refusal(self, grounded: bool) -> str:
        """Why the mission cannot run now ("" if it can): on the ground (or disarmed) the
        current item must be a takeoff."""
        if not self.mission:
            return "no mission"
        if self.current >= len(self.mission):
            return "mission complete"
        if grounded and self.mission[self.current].command != "TAKEOFF":
            return "first item must be a takeoff"
        return ""

    def restart_at(self, first: int) -> bool:
        """MISSION_START from item ``first`` (0 of an empty mission too); False if out of range."""
        if not 0 <= first < max(len(self.mission), 1):
            return False
        self.current, self.done = first, False
        return True

    def select(self, seq: int) -> bool:
        """Item ``seq`` becomes the current one (a finished mission is reset); False if none."""
        if not 0 <= seq < len(self.mission):
            return False
        self.current, self.done = seq, False
        return True

    # --- flying -------------------------------------------------------------------------------
    def leg_reference(self, t_s: float) -> Reference | None:
        """The leg's reference at ``t_s``; None while the vehicle's prefilter flies (no leg,
        descending or braking)."""
        if self.leg is None or self.phase in ("land", "brake"):
            return None
        return self.leg.sample(t_s)

    @property
    def descending(self) -> bool:
        """A LAND item is descending to the touchdown."""
        return self.phase == "land"

    def begin(self, t: float, ref: Reference | None, meas: Measurement,
              host: MissionHost) -> None:
        """Build the leg of the current item from ``ref`` (at rest; None: hold ``meas``)."""
        step = self.mission[self.current]
        ref = ref or Reference.hold(meas.p_ned_m, meas.eta_rad[2])
        p0, psi0 = ref.p[0], ref.psi[0]
        if step.command == "TAKEOFF":
            goal = (p0[0], p0[1], step.p_ned_m[2])
        else:
            goal = tuple(g if math.isfinite(g) else c for g, c in zip(
                step.p_ned_m, p0, strict=True))
            if step.command == "LAND":
                goal = (goal[0], goal[1], p0[2])
        yaw = step.yaw_rad if math.isfinite(step.yaw_rad) else None
        lim = self.limits
        self.leg = waypoint_trajectory(t, p0, psi0, [(goal, yaw)], lim.wp_speed_m_s, 0.0,
                                       max_accel_m_s2=lim.max_accel_m_s2,
                                       max_yaw_rate_rad_s=lim.yaw_rate_rad_s)
        self._goal = goal
        self.phase = "fly"
        self._hold_until = None
        if step.command == "TAKEOFF":
            host.taking_off()
        host.note(t, f"Mission item {self.current}: {step.command}")

    def jump(self, t: float, ref: Reference | None, meas: Measurement,
             host: MissionHost) -> None:
        """Fly to the (newly selected) current item: at once from rest, else brake first (the
        vehicle's prefilter continues ``ref`` toward its stopping point)."""
        if ref is None or _at_rest(ref):
            self.begin(t, ref, meas, host)
            return
        v = ref.p[1]
        k = math.sqrt(sum(c * c for c in v)) / self.limits.max_accel_m_s2
        stop = tuple(p + c * k for p, c in zip(ref.p[0], v, strict=True))
        host.glide_to(t, "main", (stop, ref.psi[0]))
        self.phase = "brake"

    def progress(self, meas: Measurement, ref: Reference | None, host: MissionHost) -> None:
        """One control step of the running mission: ``ref`` is the vehicle's last reference."""
        t = meas.t_s
        if self.phase == "brake":
            if ref is None or _at_rest(ref):
                self.begin(t, ref, meas, host)
            return
        if self.leg is None or self.current >= len(self.mission):
            return
        step = self.mission[self.current]
        accept = step.acceptance_radius_m or self.limits.accept_radius_m
        end = self.leg.start_s + self.leg.duration_s
        if self.phase == "fly" and t >= end:
            g, p = self._goal, meas.p_ned_m
            err = abs(p[2] - g[2]) if step.command == "TAKEOFF" else math.dist(p, g)
            if step.command == "LAND":
                self.phase = "land"
                host.glide_to(t, "land", ((g[0], g[1], 1.0), self.leg.sample(t).psi[0]))
                host.landing()
            elif err <= accept:
                self.phase = "hold"
                self._hold_until = t + step.hold_s
                if step.command == "TAKEOFF":
                    host.airborne()
        if self.phase == "hold" and t >= self._hold_until:
            self._reached(meas, ref, host)

    def touched_down(self, meas: Measurement, ref: Reference | None, host: MissionHost) -> None:
        """The vehicle detected its landing: a descending LAND item is reached."""
        if self.descending:
            self._reached(meas, ref, host)

    def _reached(self, meas: Measurement, ref: Reference | None, host: MissionHost) -> None:
        t, seq = meas.t_s, self.current
        host.note(t, f"Mission item {seq} reached", reached_seq=seq)
        self.current += 1
        if self.current >= len(self.mission):
            self.done = True
            self.leg = None
            host.note(t, "Mission finished")
            host.finished(t)
        else:
            self.begin(t, ref, meas, host)


def _at_rest(ref: Reference, v_m_s: float = 0.02, a_m_s2: float = 0.05) -> bool:
    """The reference has (nearly) stopped: a rest-to-rest leg can start from it."""
    return (math.sqrt(sum(c * c for c in ref.p[1])) < v_m_s
            and math.sqrt(sum(c * c for c in ref.p[2])) < a_m_s2)
