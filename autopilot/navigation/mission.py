"""Mission execution: the item walk of MISSION mode, pure and socket-free, simulated time only.

:class:`MissionExecutor` owns the mission (a list of :class:`glmav.mission.MissionStep`), the
current item, whether the mission is done, and the current leg: a rest-to-rest min-snap curve from
the current reference to the item (autopilot.navigation.minsnap.waypoint_trajectory). An item is
reached when its leg has ended and the vehicle is within the acceptance radius (TAKEOFF: altitude
error), and after its hold time. What each item does (as PX4 v1.14 on a multicopter):

- NAV_TAKEOFF climbs at the current N, E; NAV_WAYPOINT / NAV_LOITER_TIME fly to the point (NaN
  N/E = here) and hold ``hold_s``; NAV_LOITER_UNLIM flies there and holds until the mission is
  changed (never reached); NAV_DELAY holds where the vehicle is for ``hold_s``.
- NAV_LAND flies to its N, E (NaN = current) then descends until the vehicle reports the
  touchdown (:meth:`MissionExecutor.touched_down`). NAV_RETURN_TO_LAUNCH hands over to the
  vehicle's return-to-launch mode (``MissionHost.return_to_launch``, as PX4 switches to
  AUTO_RTL): the item is reached and the mission over; when the host declines (False: no RTL
  mode, or it refused), the executor's own: fly home at the current altitude, then land as
  NAV_LAND.
- DO_JUMP jumps to its target ``repeat`` times (the counters restart with the mission), then
  is passed; DO_CHANGE_SPEED sets the cruise speed of the following legs; DO_SET_HOME tells the
  host; camera and gimbal items are passed over with a note (no camera on this vehicle). These
  take no time and are reported reached when passed.
- Started on the ground with a current item that is not a takeoff (PX4 with MIS_TKO_LAND_REQ = 0),
  the vehicle first climbs at its position to the first positional item's altitude (at least
  the takeoff altitude), then flies the mission from that item.

A jump to another item while flying (:meth:`MissionExecutor.jump`) first brakes to the
reference's stopping point, then flies a new leg. :meth:`MissionExecutor.pause` brakes and holds;
:meth:`MissionExecutor.resume` flies on to the current item.

It knows nothing of modes, arming or the ground station. The vehicle drives it (the commander,
``autopilot.commander.modes.FlightManager``: whether to fly, and with which reference and
measurement) and hands it a :class:`MissionHost`, the narrow interface through which the executor
asks for what it cannot do itself: tell the ground station, descend or brake through the
vehicle's prefilter, report the flight phase, and say that the mission is over.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from autopilot.navigation import horner_kernel
from autopilot.navigation.minsnap import waypoint_trajectory
from autopilot.navigation.reference import Trajectory
from glmav.mission import MissionStep
from glmav.signals import Measurement, Reference, Vec3

INSTANT = ("DO_JUMP", "DO_CHANGE_SPEED", "DO_SET_HOME", "CAMERA")
POSITIONAL = ("WAYPOINT", "TAKEOFF", "LAND", "LOITER_UNLIM", "LOITER_TIME")
MAX_INSTANT_RUN = 10_000  # items without duration passed in one step before giving up


class LegLimits(NamedTuple):
    """What shapes a leg: cruise speed, acceleration and yaw-rate limits, the acceptance radius
    of items that give 0, and the least altitude of the climb before a mission started on the
    ground without a takeoff item."""

    wp_speed_m_s: float
    max_accel_m_s2: float
    yaw_rate_rad_s: float
    accept_radius_m: float
    takeoff_alt_m: float = 2.5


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

    def set_home(self, t_s: float, p_ned: Vec3) -> None:
        """A DO_SET_HOME item moved home to ``p_ned``."""

    def return_to_launch(self, t_s: float) -> bool:
        """A NAV_RETURN_TO_LAUNCH item: True if the vehicle entered its own RTL mode (the
        mission is over), False to fly home and land through the executor."""


class MissionExecutor:
    """The mission, its current item and its progress (see module doc)."""

    def __init__(self, limits: LegLimits) -> None:
        # the legs evaluate through the compiled Horner loop: compile it (or load it from
        # numba's cache, ~0.3 s) now, not at the first leg in flight, inside a lockstep step
        horner_kernel.load()
        self.limits = limits
        self.mission: list[MissionStep] = []
        self.current = 0
        self.done = False
        self.leg: Trajectory | None = None
        self.phase = ""  # "fly", "hold", "loiter", "land", "brake", "climb", "paused"
        self.speed_m_s = math.nan  # DO_CHANGE_SPEED (NaN: the configured cruise speed)
        self.home_ned: Vec3 = (0.0, 0.0, 0.0)  # where NAV_RETURN_TO_LAUNCH returns
        self._goal: Vec3 | None = None
        self._hold_until: float | None = None
        self._jumps: dict[int, int] = {}
        self._after_brake = ""

    # --- the mission and its current item -----------------------------------------------------
    def load(self, steps: list[MissionStep]) -> None:
        """A new mission (checked by the caller), from its first item."""
        self.mission = list(steps)
        self.current = 0
        self.done = False
        self._restart_counters()

    def _restart_counters(self) -> None:
        self._jumps = {}
        self.speed_m_s = math.nan

    def first_altitude_d(self, start: int | None = None) -> float | None:
        """D (NED) of the first positional item from ``start`` (the current one), None if it is
        a landing or there is none (DO_JUMPs followed as they would be)."""
        k, jumps, guard = self.current if start is None else start, dict(self._jumps), 0
        while 0 <= k < len(self.mission) and guard < MAX_INSTANT_RUN:
            s, guard = self.mission[k], guard + 1
            if s.command == "DO_JUMP" and jumps.get(k, 0) < s.repeat:
                jumps[k] = jumps.get(k, 0) + 1
                k = s.jump_to
                continue
            if s.command in ("LAND", "RETURN_TO_LAUNCH"):
                return None
            if s.command in POSITIONAL:
                return s.p_ned_m[2]
            k += 1
        return None

    def start_refusal(self, grounded: bool) -> str:
        """Why the mission cannot run now ("" if it can): on the ground (or disarmed) there must
        be an altitude to climb to before any landing."""
        if not self.mission:
            return "no mission"
        if self.current >= len(self.mission):
            return "mission complete"
        if grounded and self.mission[self.current].command != "TAKEOFF" \
                and self.first_altitude_d() is None:
            return "no item to take off to"
        return ""

    def restart_at(self, first: int) -> bool:
        """MISSION_START from item ``first`` (0 of an empty mission too); False if out of range."""
        if not 0 <= first < max(len(self.mission), 1):
            return False
        self.current, self.done = first, False
        self._restart_counters()
        return True

    def select(self, seq: int) -> bool:
        """Item ``seq`` becomes the current one (a finished mission is reset); False if none."""
        if not 0 <= seq < len(self.mission):
            return False
        if self.done:
            self._restart_counters()
        self.current, self.done = seq, False
        return True

    # --- flying -------------------------------------------------------------------------------
    def leg_reference(self, t_s: float) -> Reference | None:
        """The leg's reference at ``t_s``; None while the vehicle's prefilter flies (no leg,
        descending, braking or paused)."""
        if self.leg is None or self.phase in ("land", "brake", "paused"):
            return None
        return self.leg.sample(t_s)

    @property
    def descending(self) -> bool:
        """A LAND item (or the return's landing) is descending to the touchdown."""
        return self.phase == "land"

    def _leg(self, t: float, p0, psi0, goal, yaw) -> None:
        lim = self.limits
        speed = self.speed_m_s if self.speed_m_s > 0.0 else lim.wp_speed_m_s
        self.leg = waypoint_trajectory(t, p0, psi0, [(goal, yaw)], speed, 0.0,
                                       max_accel_m_s2=lim.max_accel_m_s2,
                                       max_yaw_rate_rad_s=lim.yaw_rate_rad_s)
        self._goal = goal
        self._hold_until = None

    def begin(self, t: float, ref: Reference | None, meas: Measurement,
              host: MissionHost, grounded: bool = False) -> None:
        """Build the leg of the current item from ``ref`` (at rest; None: hold ``meas``),
        passing items that take no time; ``grounded``: climb first unless it is a takeoff."""
        ref = ref or Reference.hold(meas.p_ned_m, meas.eta_rad[2])
        p0, psi0 = ref.p[0], ref.psi[0]
        if not self._pass_instant(t, host, p0):
            return
        step = self.mission[self.current]
        if grounded and step.command != "TAKEOFF":
            d = self.first_altitude_d()
            d = -self.limits.takeoff_alt_m if d is None else min(d, -self.limits.takeoff_alt_m)
            self._leg(t, p0, psi0, (p0[0], p0[1], d), None)
            self.phase = "climb"
            host.taking_off()
            host.note(t, f"Mission: takeoff to {-d:g} m first")
            return
        if step.command == "TAKEOFF":
            goal = (p0[0], p0[1], step.p_ned_m[2])
        elif step.command == "DELAY":
            goal = tuple(p0)
        elif step.command == "RETURN_TO_LAUNCH":
            if host.return_to_launch(t):  # the vehicle's RTL mode takes over: the mission is over
                host.note(t, f"Mission item {self.current} reached", reached_seq=self.current)
                self.current = len(self.mission)
                self.done, self.leg, self.phase = True, None, ""
                host.note(t, "Mission finished: returning")
                return
            goal = (self.home_ned[0], self.home_ned[1], p0[2])
        else:
            goal = tuple(g if math.isfinite(g) else c for g, c in zip(
                step.p_ned_m, p0, strict=True))
            if step.command == "LAND":
                goal = (goal[0], goal[1], p0[2])
        yaw = step.yaw_rad if math.isfinite(step.yaw_rad) else None
        self._leg(t, p0, psi0, goal, yaw)
        self.phase = "fly"
        if step.command == "TAKEOFF":
            host.taking_off()
        host.note(t, f"Mission item {self.current}: {step.command}")

    def _pass_instant(self, t: float, host: MissionHost, here: Vec3) -> bool:
        """Carry out the items at the current one that take no time; False if the mission
        ended (or ran only such items for MAX_INSTANT_RUN steps: then it holds)."""
        for _ in range(MAX_INSTANT_RUN):
            if self.current >= len(self.mission):
                self._finish(t, host)
                return False
            k, step = self.current, self.mission[self.current]
            if step.command not in INSTANT:
                return True
            if step.command == "DO_JUMP":
                n = self._jumps.get(k, 0)
                if n < step.repeat:
                    self._jumps[k] = n + 1
                    self.current = step.jump_to
                    host.note(t, f"Mission: jump to item {step.jump_to} ({n + 1}/{step.repeat})")
                    continue
            elif step.command == "DO_CHANGE_SPEED":
                if math.isfinite(step.speed_m_s):
                    self.speed_m_s = step.speed_m_s if step.speed_m_s > 0.0 else math.nan
                    what = f"{step.speed_m_s:g} m/s" if step.speed_m_s > 0.0 else "default"
                    host.note(t, f"Mission: speed {what}")
            elif step.command == "DO_SET_HOME":
                p = step.p_ned_m if math.isfinite(step.p_ned_m[0]) else here
                self.home_ned = (float(p[0]), float(p[1]), float(p[2]))
                host.set_home(t, self.home_ned)
                host.note(t, "Mission: home set")
            else:
                host.note(t, f"{step.name} skipped: no camera")
            host.note(t, f"Mission item {k} reached", reached_seq=k)
            self.current += 1
        self.leg, self.phase = None, "hold"
        host.note(t, "Mission: too many items without a position in a row")
        return False

    def jump(self, t: float, ref: Reference | None, meas: Measurement,
             host: MissionHost) -> None:
        """Fly to the (newly selected) current item: at once from rest, else brake first (the
        vehicle's prefilter continues ``ref`` toward its stopping point)."""
        if ref is None or _at_rest(ref):
            self.begin(t, ref, meas, host)
            return
        self._brake(t, ref, host)
        self._after_brake = "begin"

    def _brake(self, t: float, ref: Reference, host: MissionHost) -> None:
        v = ref.p[1]
        k = math.sqrt(sum(c * c for c in v)) / self.limits.max_accel_m_s2
        stop = tuple(p + c * k for p, c in zip(ref.p[0], v, strict=True))
        host.glide_to(t, "main", (stop, ref.psi[0]))
        self.phase = "brake"

    def pause(self, t: float, ref: Reference | None, meas: Measurement,
              host: MissionHost) -> bool:
        """Stop and hold where the reference can stop (DO_PAUSE_CONTINUE 0); False if there is
        nothing to pause (not flying a leg)."""
        if self.phase not in ("fly", "hold", "loiter", "climb"):
            return False
        ref = ref or Reference.hold(meas.p_ned_m, meas.eta_rad[2])
        self._brake(t, ref, host)
        self._after_brake = "pause"
        host.note(t, "Mission paused")
        return True

    def resume(self, t: float, ref: Reference | None, meas: Measurement,
               host: MissionHost) -> bool:
        """Fly on to the current item (DO_PAUSE_CONTINUE 1); False if not paused."""
        if self.phase != "paused" and not (self.phase == "brake"
                                           and self._after_brake == "pause"):
            return False
        host.note(t, "Mission continued")
        self._after_brake = ""
        self.begin(t, ref, meas, host)
        return True

    def progress(self, meas: Measurement, ref: Reference | None, host: MissionHost) -> None:
        """One control step of the running mission: ``ref`` is the vehicle's last reference."""
        t = meas.t_s
        if self.phase == "brake":
            if ref is None or _at_rest(ref):
                if self._after_brake == "pause":
                    self.phase = "paused"
                else:
                    self.begin(t, ref, meas, host)
            return
        if self.leg is None or self.current >= len(self.mission) or self.phase == "paused":
            return
        step = self.mission[self.current]
        accept = step.acceptance_radius_m or self.limits.accept_radius_m
        end = self.leg.start_s + self.leg.duration_s
        g, p = self._goal, meas.p_ned_m
        if self.phase == "climb" and t >= end and abs(p[2] - g[2]) <= self.limits.accept_radius_m:
            host.airborne()
            host.note(t, "Mission: takeoff complete")
            self.begin(t, ref, meas, host)
            return
        if self.phase == "fly" and t >= end:
            err = abs(p[2] - g[2]) if step.command == "TAKEOFF" else math.dist(p, g)
            if step.command in ("LAND", "RETURN_TO_LAUNCH"):
                self.phase = "land"
                host.glide_to(t, "land", ((g[0], g[1], 1.0), self.leg.sample(t).psi[0]))
                host.landing()
            elif err <= accept:
                if step.command == "LOITER_UNLIM":
                    self.phase = "loiter"
                    host.note(t, f"Mission item {self.current}: loitering")
                    return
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
            self._finish(t, host)
        else:
            self.begin(t, ref, meas, host)

    def _finish(self, t: float, host: MissionHost) -> None:
        self.done = True
        self.leg = None
        self.phase = ""
        host.note(t, "Mission finished")
        host.finished(t)


def _at_rest(ref: Reference, v_m_s: float = 0.02, a_m_s2: float = 0.05) -> bool:
    """The reference has (nearly) stopped: a rest-to-rest leg can start from it."""
    return (math.sqrt(sum(c * c for c in ref.p[1])) < v_m_s
            and math.sqrt(sum(c * c for c in ref.p[2])) < a_m_s2)
