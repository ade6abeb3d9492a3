"""Missions of the FlightManager (split from autopilot.commander.modes along the mission seam).

:class:`MissionLogic` is a mixin of :class:`autopilot.commander.modes.FlightManager`: it owns the
mission state (``mission``, ``mission_current``, ``mission_done``, the current leg) and the item
walk
described in autopilot.commander.modes (MISSION mode). It uses the manager's ``_event``, ``_deny``,
``_enter``, ``_start_prefilter``, ``set_mode`` and ``in_fence``; no I/O, simulated time only.
"""

from __future__ import annotations

import math

from autopilot.commander.types import INFO, WARNING, Landed, Mode, Result, refused
from autopilot.navigation.minsnap import waypoint_trajectory
from autopilot.navigation.reference import Trajectory
from glmav.mission import MissionStep
from glmav.signals import Measurement, Reference


class MissionLogic:
    """Mission upload, start, the current item and its progress (mixin, see module doc)."""

    def _init_mission(self) -> None:
        self.mission: list[MissionStep] = []
        self.mission_current = 0
        self.mission_done = False
        self._leg: Trajectory | None = None
        self._leg_phase = ""  # "fly", "hold", "land", "brake" (before a jump)
        self._hold_until: float | None = None

    def set_mission(self, steps: list[MissionStep], t_s: float | None = None) -> Result:
        t = self._now(t_s)
        for k, s in enumerate(steps):
            probe = tuple(0.0 if math.isnan(c) else c for c in s.p_ned_m)
            if not self.in_fence(probe):
                return self._deny(t, f"Mission item {k} outside geofence", bad_param=True)
        self.mission = list(steps)
        self.mission_current = 0
        self.mission_done = False
        if self.mode == Mode.MISSION:
            self._enter(Mode.HOLD, t)
            self._event(t, WARNING, "Mission changed: holding")
        return Result(True)

    def clear_mission(self, t_s: float | None = None) -> None:
        self.set_mission([], t_s)

    def _mission_ok(self) -> Result:
        if not self.mission:
            return refused("no mission")
        if self.mission_current >= len(self.mission):
            return refused("mission complete")
        grounded = self.landed in (Landed.ON_GROUND, Landed.UNDEFINED) or not self._armed
        if grounded and self.mission[self.mission_current].command != "TAKEOFF":
            return refused("first item must be a takeoff")
        return Result(True)

    def start_mission(self, t_s: float | None = None, first: int = 0) -> Result:
        """MISSION_START: run the mission from item ``first``."""
        t = self._now(t_s)
        if not 0 <= first < max(len(self.mission), 1):
            return self._deny(t, f"Mission start: bad item {first}", bad_param=True)
        self.mission_current = first
        self.mission_done = False
        return self.set_mode(Mode.MISSION, t)

    def set_mission_current(self, seq: int, t_s: float | None = None) -> Result:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: item ``seq`` becomes the current one.

        In a running mission the vehicle first brakes (the prefilter continues the current
        reference toward its stopping point), then flies a new leg to item ``seq``; otherwise
        the next start in MISSION mode begins there. A finished mission is reset."""
        t = self._now(t_s)
        if not 0 <= seq < len(self.mission):
            return self._deny(t, f"Mission current: bad item {seq}", bad_param=True)
        self.mission_current = seq
        self.mission_done = False
        self._event(t, INFO, f"Mission current: item {seq}")
        if self.mode != Mode.MISSION or not self._armed or self.meas is None:
            return Result(True)
        if self.landed == Landed.LANDING and not self._near_ground():
            self.landed = Landed.IN_AIR
        ref = self.last_reference
        if ref is None or _at_rest(ref):
            self._mission_begin(t)
        else:
            v = ref.p[1]
            k = math.sqrt(sum(c * c for c in v)) / self.config.max_accel_m_s2
            stop = tuple(p + c * k for p, c in zip(ref.p[0], v, strict=True))
            self._start_prefilter(t, "main", (stop, ref.psi[0]))
            self._leg_phase = "brake"
        return Result(True)

    def _mission_begin(self, t: float) -> None:
        """Build the leg of the current item from the current reference (at rest)."""
        if not self._armed or self.meas is None:
            return
        step = self.mission[self.mission_current]
        ref = self.last_reference or Reference.hold(self.meas.p_ned_m, self.meas.eta_rad[2])
        p0, psi0 = ref.p[0], ref.psi[0]
        if step.command == "TAKEOFF":
            goal = (p0[0], p0[1], step.p_ned_m[2])
        else:
            goal = tuple(g if math.isfinite(g) else c for g, c in zip(
                step.p_ned_m, p0, strict=True))
            if step.command == "LAND":
                goal = (goal[0], goal[1], p0[2])
        yaw = step.yaw_rad if math.isfinite(step.yaw_rad) else None
        c = self.config
        self._leg = waypoint_trajectory(t, p0, psi0, [(goal, yaw)], c.wp_speed_m_s, 0.0,
                                        max_accel_m_s2=c.max_accel_m_s2,
                                        max_yaw_rate_rad_s=c.yaw_rate_rad_s)
        self._leg_goal = goal
        self._leg_phase = "fly"
        self._hold_until = None
        if step.command == "TAKEOFF" and self.landed != Landed.IN_AIR:
            self.landed = Landed.TAKEOFF
        self._event(t, INFO, f"Mission item {self.mission_current}: {step.command}")

    def _mission_progress(self, meas: Measurement) -> None:
        t = meas.t_s
        if self._leg_phase == "brake":
            if self.last_reference is None or _at_rest(self.last_reference):
                self._mission_begin(t)
            return
        if self._leg is None or self.mission_current >= len(self.mission):
            return
        step = self.mission[self.mission_current]
        accept = step.acceptance_radius_m or self.config.accept_radius_m
        end = self._leg.start_s + self._leg.duration_s
        if self._leg_phase == "fly" and t >= end:
            g, p = self._leg_goal, meas.p_ned_m
            err = abs(p[2] - g[2]) if step.command == "TAKEOFF" else math.dist(p, g)
            if step.command == "LAND":
                self._leg_phase = "land"
                self._start_prefilter(t, "land", ((g[0], g[1], 1.0), self._leg.sample(t).psi[0]))
                self.landed = Landed.LANDING
            elif err <= accept:
                self._leg_phase = "hold"
                self._hold_until = t + step.hold_s
                if step.command == "TAKEOFF":
                    self.landed = Landed.IN_AIR
        if self._leg_phase == "hold" and t >= self._hold_until:
            self._item_reached(t)

    def _item_reached(self, t: float) -> None:
        seq = self.mission_current
        self._event(t, INFO, f"Mission item {seq} reached", reached=seq)
        self.mission_current += 1
        if self.mission_current >= len(self.mission):
            self.mission_done = True
            self._leg = None
            self._event(t, INFO, "Mission finished")
            if self._armed:
                self._enter(Mode.HOLD, t)
        else:
            self._mission_begin(t)


def _at_rest(ref: Reference, v_m_s: float = 0.02, a_m_s2: float = 0.05) -> bool:
    """The reference has (nearly) stopped: a rest-to-rest leg can start from it."""
    return (math.sqrt(sum(c * c for c in ref.p[1])) < v_m_s
            and math.sqrt(sum(c * c for c in ref.p[2])) < a_m_s2)
