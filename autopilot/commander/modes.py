"""The commander: the FlightManager (a ``autopilot.runtime.FlightLogic``), pure and socket-free.

Simulated time comes from the measurement (``meas.t_s``) and from the ``t_s`` arguments of the
ground-station calls, which must be the same clock (the simulator's boot time). No wall clock.

Modes (PX4 names and custom_mode encoding live in ``glmav.px4_modes``):

========== =====================================================================================
HOLD       PX4 AUTO_LOITER: hold the position where the mode was entered (through the Prefilter,
           starting from the current reference, so it brakes smoothly). Armed on the ground,
           HOLD *idles*: reference None, motors stopped, until TAKEOFF (or OFFBOARD/MISSION);
           after ``disarm_preflt_s`` idling it auto-disarms (PX4 COM_DISARM_PRFLT).
TAKEOFF    climb vertically at ``climb_speed_m_s`` to an altitude above home, then HOLD there.
LAND       descend at ``land_speed_m_s`` at the current N, E; landed when below
           ``land_alt_m`` with |v| < ``land_v_m_s`` for ``land_t_s``
           -> ON_GROUND -> auto-disarm (in every mode, PX4 COM_DISARM_LAND).
OFFBOARD   SET_POSITION_TARGET_LOCAL_NED setpoints through the Prefilter: position (per axis;
           an ignored axis holds the filter's position) + velocity/accel feed-forward, yaw or
           yaw rate. Entered only with a setpoint younger than ``offboard_loss_s``; loss of
           the stream for longer -> HOLD, then LAND after ``offboard_land_s``.
MISSION    items one after the other (autopilot.navigation.mission.MissionExecutor), each leg a
           rest-to-rest min-snap curve. An item is reached when that leg has ended and the
           vehicle is within the acceptance radius (TAKEOFF: altitude error), and after its
           hold time -> event with ``reached_seq``. NAV_TAKEOFF climbs at the current N, E;
           NAV_LAND flies to its N, E (NaN = current) then lands as LAND. Started on the ground
           without a NAV_TAKEOFF it climbs first (PX4, MIS_TKO_LAND_REQ 0); the other items:
           autopilot.navigation.mission. After the last item (not a LAND) -> HOLD.
           ``set_mission_current`` jumps (brake, then a new leg; autopilot.navigation.mission).
RTL        PX4 AUTO_RTL: climb to ``rtl_return_alt_m`` (or stay higher), fly home, descend to
           ``rtl_land_alt_m``, land, disarm (autopilot.navigator.rtl).
TRAJECTORY the paper's airborne scenario: armed from the start, tracking the
           trajectory in simulated time.
LAUNCH     gun-launched start (autopilot.commander.launch): armed in the tube, motors stopped,
           through the shot until the deployment is commanded at the apogee.
RECOVER    the recovery law from the deployment until stabilised and through the hand-over's
           warm-up, then HOLD at the recovery point (or MISSION when one was uploaded) while the
           selected law's command is blended in. Neither is entered by a mode change.
========== =====================================================================================

As PX4 splits its commander and navigator, the FlightManager is the commander: the ground
station's requests, arming (autopilot.commander.arming), the landed state (landed), the geofence
(geofence), the failsafes (failsafe) and the mode, changed only through :data:`MODE_REQUESTS`
(what a user may select and what each needs) and the failsafes below. The references of the
modes are the navigator's (autopilot.navigator.navigator: hold, takeoff, land, offboard, mission,
RTL, trajectory); :data:`ENTRIES` and :data:`REFERENCES` say which navigator call enters each mode
and which one flies it at every control step. The mission executor
(autopilot.navigation.mission) asks the commander for what it needs through a MissionHost.

Transitions the vehicle makes itself (after_control, in this order each step): the launch
sequence's end -> HOLD or MISSION; the singularity guard in flight (not landing) -> LAND; touchdown
-> disarm (HOLD); TAKEOFF at its altitude -> HOLD; the mission's end -> HOLD, its RTL item -> RTL;
a geofence breach, offboard or GCS loss -> its action; the failsafe hold's timer -> LAND; armed
idle on the ground -> disarm.

Failsafes: GCS heartbeat lost for ``gcs_timeout_s`` (0 = off, the default; armed in the air only,
after a first heartbeat) -> the ``gcs_loss_act`` action (PX4 NAV_DLL_ACT codes; default HOLD, then
LAND after ``gcs_land_after_s``; or RTL, or LAND); offboard stream lost -> the ``offb_loss_act``
action (PX4 COM_OBL_RC_ACT codes; default HOLD, then LAND after ``offboard_land_s``);
singularity guard or sim-link loss -> LAND (a guard trip near the ground while landing is the
touchdown - the thrust target is below the ground - not a failsafe). Geofence: a cylinder about
home, horizontal radius ``fence_radius_m`` and altitude above home at most ``fence_max_alt_m``;
setpoints, repositions, takeoffs and mission items outside it are refused (the TRAJECTORY
scenario is not fenced); the vehicle itself outside it in flight -> STATUSTEXT and the
``fence_action`` (PX4 GF_ACTION codes; default 2, HOLD).

Every transition appends an :class:`Event` (severity as MAV_SEVERITY, text <= 50 chars); the GCS
layer drains them with :meth:`FlightManager.pop_events` and sends STATUSTEXT. Without a ground
station (``glmav-autopilot --no-gcs``, the in-process flights) nobody drains them: the newest
``EVENTS_KEPT`` are kept and ``events_dropped`` counts the rest, so memory stays flat.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

from autopilot.commander.arming import Arming, prearm_refusal
from autopilot.commander.config import FlightConfig
from autopilot.commander.events import CRITICAL, EMERGENCY, INFO, NOTICE, WARNING, Event, event
from autopilot.commander.failsafe import GcsLoss, LandTimer, OffboardStream, Setpoint, SimLink
from autopilot.commander.geofence import BreachMonitor, Geofence
from autopilot.commander.landed import LandDetector, Landed, near_ground
from autopilot.control.attitude import AttitudeTarget
from autopilot.navigation.mission import MissionExecutor
from autopilot.navigation.reference import Trajectory
from autopilot.navigator.glide import Glide
from autopilot.navigator.navigator import Navigator
from autopilot.navigator.rtl import Return
from glmav.mission import MAX_SPEED_M_S, MissionStep
from glmav.signals import Measurement, Reference, Vec3

__all__ = ["ENTRIES", "EVENTS_KEPT", "FAILSAFE_ACTIONS", "MODE_REQUESTS", "REFERENCES",
           "FlightManager", "Mode", "ModeRequest", "Result", "refused"]


class Mode(enum.Enum):
    """The flight modes (module doc); PX4 names and custom_mode encoding: glmav.px4_modes."""

    HOLD = "HOLD"
    TAKEOFF = "TAKEOFF"
    LAND = "LAND"
    OFFBOARD = "OFFBOARD"
    MISSION = "MISSION"
    TRAJECTORY = "TRAJECTORY"
    RTL = "RTL"
    LAUNCH = "LAUNCH"
    RECOVER = "RECOVER"


EVENTS_KEPT = 1000  # undrained events kept (the newest); a ground station drains every tick
UNFENCED = (Mode.TRAJECTORY, Mode.LAUNCH, Mode.RECOVER)  # not fenced: the paper's scenarios
PAUSABLE = (Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.TAKEOFF)  # DO_PAUSE_CONTINUE from these
# a disarm (touchdown, termination) from these leaves the vehicle in HOLD
HOLD_WHEN_DISARMED = (Mode.LAND, Mode.TAKEOFF, Mode.MISSION, Mode.RTL, Mode.TRAJECTORY)

# The members that the per-step methods (reference, after_control, attitude_target, _landing)
# compare with, as module globals: the attribute of an Enum class costs ~0.1 us (the enum
# metaclass), a global ~10 ns, and one control step made a dozen such comparisons.
_HOLD, _TAKEOFF, _LAND, _OFFBOARD = Mode.HOLD, Mode.TAKEOFF, Mode.LAND, Mode.OFFBOARD
_MISSION, _TRAJECTORY, _RTL = Mode.MISSION, Mode.TRAJECTORY, Mode.RTL
_ON_GROUND, _IN_AIR = Landed.ON_GROUND, Landed.IN_AIR


class Result(NamedTuple):
    """Outcome of a request; ``bad_param`` tells a bad argument (DENIED) from a state refusal."""

    ok: bool
    reason: str = ""
    bad_param: bool = False


def refused(reason: str) -> Result:
    return Result(False, reason)


class SteadyGate(NamedTuple):
    """:meth:`FlightManager.steady_gate`: the trajectory followed and the checks of a step."""

    trajectory: Trajectory
    land_alt_m: float  # below it (above home) the land detector acts
    land_deadline_s: float  # the landing timer's (inf: none)
    gcs_watch: bool  # the GCS heartbeat's loss is watched
    gcs_last_heartbeat_s: float
    gcs_timeout_s: float
    gcs_lost: bool  # lost now: a step where that changes is the flight logic's


class FlightManager:
    """Modes, arming, failsafes and missions over the FlightLogic contract (see module doc).

    ``FlightManager(config, trajectory=None, airborne_start=False)``: with a trajectory and
    ``airborne_start`` the vehicle starts armed, in the air, in TRAJECTORY; otherwise disarmed in
    HOLD (on the ground once a measurement says so).
    """

    def __init__(self, config: FlightConfig | None = None, *, trajectory: Trajectory | None = None,
                 airborne_start: bool = False, launch=None) -> None:
        config = FlightConfig() if config is None else config
        config.validate()
        self.airborne_start = bool(airborne_start and trajectory is not None)
        # bounded: nobody drains it without a ground station (--no-gcs, in-process flights)
        self.events: deque[Event] = deque(maxlen=EVENTS_KEPT)
        self.events_dropped = 0  # the oldest events pushed out undrained
        self.mode = Mode.TRAJECTORY if self.airborne_start else Mode.HOLD
        self.meas: Measurement | None = None
        self.singular = False
        self.arming = Arming(self.airborne_start)
        self.landed_state = LandDetector(Landed.IN_AIR if self.airborne_start
                                         else Landed.UNDEFINED)
        self.nav = Navigator(config, trajectory)
        self.fence = Geofence(config.fence_radius_m, config.fence_max_alt_m)
        self.offboard = OffboardStream()
        self.gcs = GcsLoss()
        self.sim_link = SimLink()
        self.land_timer = LandTimer()
        self.breach = BreachMonitor()  # the vehicle outside the geofence (fence_action)
        self.speeds: dict[str, float] = {}  # DO_CHANGE_SPEED overrides of FlightConfig fields
        self.paused: Mode | None = None  # the mode DO_PAUSE_CONTINUE paused
        self._mission_host = _MissionHost(self)
        self._reference_mode: Mode | None = None  # the mode whose REFERENCES entry is
        self._reference_of = None  # _reference_of (looked up again when the mode changes)
        self.set_config(config)
        # gun-launched start: a autopilot.commander.launch.LaunchSequence flies first
        self.launch = launch
        if launch is not None:
            self.mode = Mode.LAUNCH
            self.arming = Arming(True)
            self.landed_state = LandDetector(Landed.IN_AIR)

    # --- configuration and small queries ------------------------------------------------------
    def set_config(self, config: FlightConfig) -> None:
        config.validate()
        self.config = config
        c = dataclasses.replace(config, **self.speeds)  # with the DO_CHANGE_SPEED overrides
        self.nav.configure(c)
        # the uploaded areas stay; the cylinder follows the parameters
        self.fence = self.fence._replace(radius_m=c.fence_radius_m, max_alt_m=c.fence_max_alt_m)

    # the navigator's state, as the ground-station layer and the tests read it
    @property
    def trajectory(self) -> Trajectory | None:
        return self.nav.trajectory

    @property
    def last_reference(self) -> Reference | None:
        return self.nav.last_reference

    @property
    def glide(self) -> Glide:
        return self.nav.glide

    @property
    def missions(self) -> MissionExecutor:
        return self.nav.missions

    @property
    def rtl(self) -> Return:
        return self.nav.rtl

    @property
    def home_ned(self) -> Vec3:
        return self.nav.home_ned

    @property
    def rally_ned(self) -> tuple:
        return self.nav.rally_ned

    @property
    def attitude_sp(self) -> AttitudeTarget | None:
        return self.nav.attitude_sp

    @property
    def landed(self) -> Landed:
        return self.landed_state.state

    @landed.setter
    def landed(self, state: Landed) -> None:
        self.landed_state.state = state

    @property
    def link_healthy(self) -> bool:
        return self.sim_link.healthy

    def _event(self, t: float, severity: int, text: str, reached: int | None = None) -> None:
        self._keep(event(t, severity, text, reached))

    def _keep(self, ev: Event) -> None:
        events = self.events
        if len(events) == EVENTS_KEPT:
            self.events_dropped += 1
        events.append(ev)

    def pop_events(self) -> list[Event]:
        """The events since the last call, oldest first (at most the newest ``EVENTS_KEPT``:
        ``events_dropped`` counts the ones pushed out)."""
        out = list(self.events)
        self.events.clear()
        return out

    def armed(self) -> bool:
        return self.arming.armed

    def in_fence(self, p_ned) -> bool:
        """Inside the geofence cylinder (finite, radius about home, altitude cap)."""
        return self.fence.contains(p_ned)

    def _now(self, t_s: float | None) -> float:
        if t_s is not None and math.isfinite(t_s):
            return float(t_s)
        return self.meas.t_s if self.meas is not None else 0.0

    def _near_ground(self) -> bool:
        return near_ground(self.meas, self.config)

    # --- ground-station inputs ----------------------------------------------------------------
    def gcs_heartbeat(self, t_s: float) -> None:
        self.gcs.heartbeat(t_s)

    def on_sim_link_lost(self) -> None:
        """FlightLogic hook (autopilot.runtime): the sim link went silent or dropped."""
        self.set_link_healthy(False)

    def on_sim_link_restored(self) -> None:
        self.set_link_healthy(True)

    def on_sim_ended(self) -> None:
        """FlightLogic hook: the simulator ended its scenario (its notice on the sim link)."""
        self._event(self._now(None), INFO, "Simulation ended")

    def on_sim_restarted(self, meas: Measurement) -> None:
        """FlightLogic hook: a new simulated world. The old reference is meaningless: on the
        ground -> disarmed, in the air -> LAND from the new measurement."""
        self.meas = meas
        self.nav.reset()
        t = meas.t_s
        self._event(t, WARNING, "Sim restarted")
        if not self.armed():
            return
        if self._near_ground():
            self.disarm(t, force=True, reason="sim restarted")
        else:
            self._enter(Mode.LAND, t)

    def set_link_healthy(self, healthy: bool, t_s: float | None = None) -> None:
        """Sim-link state from the server; a loss while armed in the air -> LAND."""
        change = self.sim_link.report(healthy)
        if change == "restored":
            self._event(self._now(t_s), NOTICE, "Sim link restored")
        if change == "lost":
            self._event(self._now(t_s), CRITICAL, "Failsafe: sim link lost")
            if self.armed() and self.landed != Landed.ON_GROUND and self.mode != Mode.LAND:
                self._enter(Mode.LAND, self._now(t_s))

    def prearm_check(self) -> Result:
        reason = prearm_refusal(self.meas, singular=self.singular, link_healthy=self.link_healthy,
                                may_fly=self.airborne_start or self._near_ground())
        return refused(reason) if reason else Result(True)

    def arm(self, t_s: float | None = None, force: bool = False) -> Result:
        t = self._now(t_s)
        if self.armed():
            return Result(True, "already armed")
        if not force:
            chk = self.prearm_check()
            if not chk.ok:
                self._event(t, CRITICAL, f"Arming denied: {chk.reason}")
                return chk
            if self.mode == Mode.LAND:
                return self._deny(t, "Arming denied: LAND mode")
            if self.mode == Mode.OFFBOARD and not self._setpoint_fresh(t):
                return self._deny(t, "Arming denied: no offboard setpoint")
        self.arming.arm(t)
        self.landed_state.restart()
        self._event(t, INFO, "Armed" + (" (forced)" if force else ""))
        if self.mode == Mode.MISSION:
            self._mission_begin(t)
        elif self.mode in (Mode.OFFBOARD, Mode.HOLD):
            self._enter(self.mode, t, announce=False)
        return Result(True)

    def disarm(self, t_s: float | None = None, force: bool = False, reason: str = "") -> Result:
        t = self._now(t_s)
        if not self.armed():
            return Result(True, "already disarmed")
        if not force and not self.landed_state.grounded:
            return self._deny(t, "Disarming denied: not landed")
        self.arming.disarm()
        self.land_timer.cancel()
        self._event(t, INFO, "Disarmed" + (f": {reason}" if reason else ""))
        if self.mode in HOLD_WHEN_DISARMED:
            self.mode = Mode.HOLD
        self.nav.rtl.cancel()
        return Result(True)

    def _deny(self, t: float, text: str, bad_param: bool = False) -> Result:
        self._event(t, CRITICAL, text)
        return Result(False, text, bad_param)

    def _setpoint_fresh(self, t: float) -> bool:
        return self.offboard.fresh(t, self.config.offboard_loss_s)

    def set_mode(self, mode: Mode, t_s: float | None = None) -> Result:
        """A user mode change (DO_SET_MODE) as :data:`MODE_REQUESTS` allows it; clears pending
        failsafe timers."""
        t = self._now(t_s)
        request = MODE_REQUESTS.get(mode)
        if request is None or self._launching():
            return self._deny(t, f"{mode.value} rejected: launch sequence")
        why = request.refusal(self, t) if request.refusal is not None else ""
        if why:
            return self._deny(t, f"{mode.value} rejected: {why}")
        return request.enter(self, t, mode)

    def _select(self, t: float, mode: Mode) -> Result:
        """A requested mode without a request of its own: entered as it is."""
        self.land_timer.cancel()
        self._enter(mode, t)
        return Result(True)

    def _offboard_refusal(self, t: float) -> str:
        return "" if self._setpoint_fresh(t) else "no setpoint"

    def _mission_refusal(self, t: float) -> str:
        return self._mission_ok().reason

    def _trajectory_refusal(self, t: float) -> str:
        if self.nav.trajectory is None or self.landed == Landed.ON_GROUND:
            return "none or on ground"
        return ""

    def takeoff(self, t_s: float | None, altitude_m: float | None) -> Result:
        """TAKEOFF to ``altitude_m`` above home; needs armed. As PX4 v1.14 (navigator
        takeoff.cpp): None/NaN = the current altitude (home on the ground) + ``takeoff_alt_m``
        (MIS_TAKEOFF_ALT); a target below the current altitude is raised to it - a takeoff
        never descends ("Already higher than takeoff altitude", then HOLD there)."""
        t = self._now(t_s)
        if altitude_m is not None and not math.isnan(altitude_m) and not (
                math.isfinite(altitude_m) and altitude_m > 0.0):
            return self._deny(t, f"Takeoff denied: altitude {altitude_m:g} m", bad_param=True)
        if not self.armed() or self.meas is None:
            return self._deny(t, "Takeoff denied: disarmed")
        p = self.meas.p_ned_m
        here = 0.0 if self.landed_state.grounded else max(-p[2], 0.0)
        if altitude_m is None or math.isnan(altitude_m):
            alt = here + self.config.takeoff_alt_m
            self._event(t, INFO, "Using default takeoff altitude: "
                        f"{self.config.takeoff_alt_m:.1f} m")
        else:
            alt = float(altitude_m)
        if alt > self.config.fence_max_alt_m:
            return self._deny(t, f"Takeoff denied: altitude {alt:g} m", bad_param=True)
        if alt < here:
            alt = here
            self._event(t, CRITICAL, "Already higher than takeoff altitude")
        self.land_timer.cancel()
        self._enter(Mode.TAKEOFF, t, target=((p[0], p[1], -alt), self.meas.eta_rad[2]))
        return Result(True)

    def return_to_launch(self, t_s: float | None = None) -> Result:
        """RTL (NAV_RETURN_TO_LAUNCH, AUTO_RTL): climb, fly home, descend, land (rtl)."""
        t = self._now(t_s)
        if not self.armed() or self.meas is None or self.landed_state.grounded:
            return self._deny(t, "RTL denied: not flying")
        if self.mode == Mode.RTL:
            return Result(True)  # as PX4: asking again does not restart the return
        self.land_timer.cancel()
        self._enter(Mode.RTL, t)
        return Result(True)

    def change_speed(self, t_s: float | None, kind: int, speed_m_s: float) -> Result:
        """DO_CHANGE_SPEED: ``kind`` 0/1 (air/ground) sets the cruise speed (mission legs and
        the HOLD/OFFBOARD/RTL shaping), 2 the climb and 3 the descent limit; ``speed_m_s`` -2
        returns to the parameter, -1 keeps it. Overrides the parameters until -2."""
        t = self._now(t_s)
        fields = {0: ("wp_speed_m_s", "max_speed_m_s"), 1: ("wp_speed_m_s", "max_speed_m_s"),
                  2: ("max_climb_m_s",), 3: ("max_descent_m_s",)}
        if kind not in fields:
            return self._deny(t, f"Change speed: speed type {kind} unknown", bad_param=True)
        if speed_m_s == -1.0:
            return Result(True)
        if speed_m_s == -2.0:
            for f in fields[kind]:
                self.speeds.pop(f, None)
        elif not (math.isfinite(speed_m_s) and 0.0 < speed_m_s <= MAX_SPEED_M_S):
            return self._deny(t, f"Change speed: {speed_m_s:g} m/s out of (0, {MAX_SPEED_M_S:g}]",
                              bad_param=True)
        else:
            self.speeds.update({f: float(speed_m_s) for f in fields[kind]})
        self.set_config(self.config)
        self._event(t, INFO, f"Speed {kind}: {speed_m_s:g} m/s" if speed_m_s > 0
                    else f"Speed {kind}: default")
        return Result(True)

    def pause_continue(self, t_s: float | None, pause: bool) -> Result:
        """DO_PAUSE_CONTINUE: pause holds where the vehicle is (MISSION keeps its item, RTL its
        plan); continue resumes the paused mode."""
        t = self._now(t_s)
        if pause:
            if not self.armed() or self.landed_state.grounded:
                return self._deny(t, "Pause denied: not flying")
            if self.mode not in PAUSABLE:
                return self._deny(t, f"Pause denied: in {self.mode.value}")
            if self.mode != Mode.HOLD:
                self.paused = self.mode
                self._enter(Mode.HOLD, t)
            return Result(True)
        was, self.paused = self.paused, None
        if was is None or self.mode != Mode.HOLD:
            return self._deny(t, "Continue denied: nothing paused")
        if was == Mode.TAKEOFF:
            target = self.nav.glide.target
            return self.takeoff(t, -target[0][2] if target else None)
        return self.set_mode(was, t)

    def land(self, t_s: float | None = None) -> Result:
        t = self._now(t_s)
        if not self.armed():
            return self._deny(t, "Land denied: disarmed")
        self.land_timer.cancel()
        self._enter(Mode.LAND, t)
        return Result(True)

    def reposition(self, t_s: float | None, p_ned, yaw_rad: float | None) -> Result:
        """DO_REPOSITION: HOLD at ``p_ned`` (NaN components: current) with ``yaw_rad``."""
        t = self._now(t_s)
        if not self.armed() or self.meas is None or self.landed == Landed.ON_GROUND:
            return self._deny(t, "Reposition denied: not flying")
        p = tuple(float(c) if math.isfinite(c) else float(m)
                  for c, m in zip(p_ned, self.meas.p_ned_m, strict=True))
        if not self.in_fence(p):
            return self._deny(t, "Reposition denied: outside geofence", bad_param=True)
        yaw = self.meas.eta_rad[2] if yaw_rad is None or not math.isfinite(yaw_rad) else yaw_rad
        self.land_timer.cancel()
        self._enter(Mode.HOLD, t, target=(p, float(yaw)))
        return Result(True)

    def offboard_setpoint(self, t_s: float, p=None, v=None, a=None, yaw: float | None = None,
                          yaw_rate: float | None = None) -> Result:
        """One setpoint (NED m, m/s, m/s^2, rad, rad/s); None = ignored (per axis: NaN)."""
        vals = [c for g in (p, v, a) if g is not None for c in g if not math.isnan(c)]
        vals += [x for x in (yaw, yaw_rate) if x is not None]
        if not all(math.isfinite(x) for x in vals) or not math.isfinite(t_s):
            return Result(False, "setpoint not finite", True)
        if p is not None:
            probe = tuple(0.0 if math.isnan(c) else c for c in p)
            if not self.in_fence(probe):
                return Result(False, "setpoint outside geofence", True)
        self.offboard.feed(Setpoint(float(t_s), p, v, a, yaw, yaw_rate))
        self.nav.attitude_sp = None
        return Result(True)

    def offboard_attitude(self, target: AttitudeTarget) -> Result:
        """One SET_ATTITUDE_TARGET (autopilot.control.attitude): in OFFBOARD the vehicle flies
        it instead of a position reference until a position setpoint arrives. It keeps the
        stream fresh like a position setpoint (the same loss rule)."""
        vals = [target.t_s, target.thrust, *(target.q or ())]
        vals += [r for r in target.rates if not math.isnan(r)]
        if not all(math.isfinite(x) for x in vals):
            return Result(False, "setpoint not finite", True)
        if not 0.0 <= target.thrust <= 1.0:
            return Result(False, "thrust outside [0, 1]", True)
        if target.q is not None and not math.hypot(*target.q) > 0.5:
            return Result(False, "quaternion not normalised", True)
        self.offboard.feed(Setpoint(float(target.t_s), None, None, None, None, None))
        self.nav.attitude_sp = target
        return Result(True)

    def attitude_target(self) -> AttitudeTarget | None:
        """The attitude setpoint to fly now (runtime: instead of the position law), or None."""
        sp = self.nav.attitude_sp
        if self.mode != _OFFBOARD or not self.armed() or sp is None:
            return None
        return sp if self._setpoint_fresh(self._now(None)) else None

    # --- missions (executed by autopilot.navigation.mission.MissionExecutor) -----------------
    @property
    def mission(self) -> list[MissionStep]:
        return self.nav.missions.mission

    @property
    def mission_current(self) -> int:
        return self.nav.missions.current

    @property
    def mission_done(self) -> bool:
        return self.nav.missions.done

    def set_mission(self, steps: list[MissionStep], t_s: float | None = None) -> Result:
        t = self._now(t_s)
        for k, s in enumerate(steps):
            probe = tuple(0.0 if math.isnan(c) else c for c in s.p_ned_m)
            if not self.in_fence(probe):
                return self._deny(t, f"Mission item {k} outside geofence", bad_param=True)
        self.nav.missions.load(steps)
        if self.mode == Mode.MISSION:
            self._enter(Mode.HOLD, t)
            self._event(t, WARNING, "Mission changed: holding")
        return Result(True)

    def clear_mission(self, t_s: float | None = None) -> None:
        self.set_mission([], t_s)

    def _mission_ok(self) -> Result:
        grounded = self.landed in (Landed.ON_GROUND, Landed.UNDEFINED) or not self.armed()
        reason = self.nav.missions.start_refusal(grounded)
        return refused(reason) if reason else Result(True)

    def start_mission(self, t_s: float | None = None, first: int = 0) -> Result:
        """MISSION_START: run the mission from item ``first``."""
        t = self._now(t_s)
        if not self.nav.missions.restart_at(first):
            return self._deny(t, f"Mission start: bad item {first}", bad_param=True)
        return self.set_mode(Mode.MISSION, t)

    def set_mission_current(self, seq: int, t_s: float | None = None) -> Result:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: item ``seq`` becomes the current one.

        In a running mission the vehicle first brakes (the prefilter continues the current
        reference toward its stopping point), then flies a new leg to item ``seq``; otherwise
        the next start in MISSION mode begins there. A finished mission is reset."""
        t = self._now(t_s)
        if not self.nav.missions.select(seq):
            return self._deny(t, f"Mission current: bad item {seq}", bad_param=True)
        self._event(t, INFO, f"Mission current: item {seq}")
        if self.mode != Mode.MISSION or not self.armed() or self.meas is None:
            return Result(True)
        if self.landed == Landed.LANDING and not self._near_ground():
            self.landed = Landed.IN_AIR
        self.nav.missions.jump(t, self.nav.last_reference, self.meas, self._mission_host)
        return Result(True)

    def _mission_begin(self, t: float) -> None:
        self.nav.enter_mission(t, self.meas, self.armed(), self._mission_host,
                               self.landed_state.grounded)

    def set_home(self, t_s: float | None, p_ned=None) -> Result:
        """DO_SET_HOME: home (HOME_POSITION, where RTL returns) to ``p_ned`` (NED about the
        local origin; None: the current position). As PX4 this moves home, not the estimate's
        origin: positions stay about the origin; the geofence cylinder (and, in the MAVLink
        surface, relative altitudes) are about the new home; the land detector stays about the
        ground (the origin's altitude)."""
        t = self._now(t_s)
        if p_ned is None:
            if self.meas is None:
                return self._deny(t, "Set home denied: no position")
            p_ned = self.meas.p_ned_m
        p = tuple(float(c) for c in p_ned)
        if len(p) != 3 or not all(math.isfinite(c) for c in p):
            return self._deny(t, "Set home denied: position not finite", bad_param=True)
        self.nav.home_ned = p
        self.fence = self.fence._replace(home_ned=p)  # the cylinder is about home (PX4)
        self._event(t, INFO, f"Home set: {p[0]:.1f} {p[1]:.1f} {p[2]:.1f} m NED")
        return Result(True)

    def set_rally_points(self, points) -> None:
        """The uploaded rally points (mission type RALLY: N, E, D about the origin, m); a
        return goes to the nearest of them and home (autopilot.navigator.rtl)."""
        self.nav.rally_ned = tuple(tuple(float(c) for c in p[:3]) for p in points)

    def set_fence_areas(self, areas) -> None:
        """The uploaded fence (mission type FENCE: glmav.fence areas, NED about home)."""
        self.fence = self.fence._replace(areas=tuple(areas))

    # --- transitions --------------------------------------------------------------------------
    def _start_prefilter(self, t: float, kind: str, target) -> None:
        """Prefilter from the current reference (or the measurement at rest) toward target."""
        self.nav.start_glide(t, kind, target, self.armed(), self.meas)

    def _enter(self, mode: Mode, t: float, target=None, announce: bool = True) -> None:
        """Switch to ``mode`` (no checks; :data:`ENTRIES`); target = (p, psi) for HOLD and
        TAKEOFF."""
        old = self.mode
        self.mode = mode
        entry = ENTRIES.get(mode)
        if entry is not None:
            entry(self, t, target)
        if mode != Mode.RTL:
            self.nav.rtl.cancel()
        if announce and (old != mode or target is not None):
            self._event(t, INFO, f"Mode {mode.value}")

    def _enter_hold(self, t: float, target) -> None:
        self.nav.enter_hold(t, self.meas, self.armed(), target)

    def _enter_takeoff(self, t: float, target) -> None:
        self.nav.enter_takeoff(t, self.meas, self.armed(), target)
        if self.landed != Landed.IN_AIR:
            self.landed = Landed.TAKEOFF

    def _enter_land(self, t: float, target) -> None:
        self.nav.enter_land(t, self.meas, self.armed())
        if self.landed == Landed.ON_GROUND and self.armed():
            self.disarm(t, reason="landed")
        elif self.armed():
            self.landed = Landed.LANDING

    def _enter_offboard(self, t: float, target) -> None:
        self.nav.enter_hold(t, self.meas, self.armed())

    def _enter_mission(self, t: float, target) -> None:
        self._mission_begin(t)

    def _enter_rtl(self, t: float, target) -> None:
        dest = self.nav.enter_rtl(t, self.meas, self.armed())
        if dest is not None:
            self._event(t, INFO, f"RTL: to {dest}")

    # --- FlightLogic ---------------------------------------------------------------------------
    def reference(self, meas: Measurement) -> Reference | None:
        """The navigator's reference of the mode (:data:`REFERENCES`); None disarmed."""
        self.meas = meas
        if not self.arming.armed:
            return None
        mode = self.mode
        if mode is not self._reference_mode:  # a dict lookup by a Mode hashes it in Python
            self._reference_of, self._reference_mode = REFERENCES[mode], mode
        return self._reference_of(self, meas)

    def _hold_reference(self, meas: Measurement) -> Reference | None:
        return self.nav.hold_reference(meas.t_s, meas, self.landed_state.grounded)

    def _offboard_reference(self, meas: Measurement) -> Reference | None:
        return self.nav.offboard_reference(meas.t_s, meas, self.offboard.setpoint,
                                           self.attitude_target() is not None)

    def _mission_reference(self, meas: Measurement) -> Reference | None:
        return self.nav.mission_reference(meas.t_s, meas)

    def _trajectory_reference(self, meas: Measurement) -> Reference | None:
        return self.nav.trajectory_reference(meas.t_s, meas)

    def _glide_reference(self, meas: Measurement) -> Reference | None:
        return self.nav.glide_reference(meas.t_s, meas)

    def after_control(self, meas: Measurement, out) -> None:
        # at every control step: the armed and landed states are read from their holders
        # (self.arming, self.landed_state), not through armed() and the landed property
        self.meas = meas
        if self.launch is not None and self._launch_progress(meas):
            return
        t = meas.t_s
        c = self.config
        # the checks below call a holder only where it has something to do (a timeout set,
        # a deadline pending, an idle time running): the same answers, fewer calls a step
        if out is not None and out.singular and not self.singular:
            landing = self._landing() or (self.mode == _MISSION
                                          and self.nav.missions.descending)
            # touchdown: the landing target lies below the ground, so the thrust falls through
            # the guard's T_z floor - expected, and the landing already is the safe action
            if not (landing and self._near_ground()):
                self._event(t, CRITICAL, "Failsafe: controller singular")
            if self.arming.armed and not landing and self.landed_state.state != _ON_GROUND:
                self._enter(_LAND, t)
        self.singular = bool(out is not None and out.singular)
        if self.landed_state.update(meas, c, armed=self.arming.armed,
                                    landing_mode=self._landing()):
            self._event(t, INFO, "Landing detected")
            if self.mode == _MISSION:
                self.nav.missions.touched_down(meas, self.nav.last_reference, self._mission_host)
            self.disarm(t, reason="landed")
        if not self.arming.armed:
            return
        nav = self.nav
        if self.mode == _TAKEOFF and (target := nav.takeoff_reached(meas)) is not None:
            self.landed = Landed.IN_AIR
            self._event(t, INFO, "Takeoff complete")
            self._enter(_HOLD, t, target=target, announce=True)
        if self.mode == _MISSION:
            nav.missions.progress(meas, nav.last_reference, self._mission_host)
        if self.mode == _RTL and (phase := nav.rtl_progress(t, meas, self.arming.armed)):
            if phase == "land":
                self.landed = Landed.LANDING
            self._event(t, INFO, f"RTL: {phase}")
        if self.mode not in UNFENCED and not self.landed_state.grounded:
            self._fence_check(t, meas)
        if self.mode == _OFFBOARD and not self._setpoint_fresh(t):
            self._failsafe(t, "offboard lost", c.loss_action("offboard"), c.offboard_land_s)
        if c.gcs_timeout_s > 0.0 and self.gcs.trips(
                t, c.gcs_timeout_s, on_ground=self.landed_state.state == _ON_GROUND,
                landing=self._landing()):
            self._failsafe(t, "GCS link lost", c.loss_action("gcs"), c.gcs_land_after_s)
        if (self.land_timer.deadline_s is not None and self.land_timer.due(t)
                and self.mode != _LAND):
            self._event(t, CRITICAL, "Failsafe: landing")
            self._enter(_LAND, t)
        idle = self.mode == _HOLD and self.landed_state.state == _ON_GROUND
        arming = self.arming
        if ((idle or arming.idle_since is not None)
                and arming.idle_expired(t, idle, c.disarm_preflt_s)):
            self.disarm(t, reason="no takeoff")


    # --- steady steps (autopilot.lockstep_loop) -------------------------------------------------
    def steady_gate(self) -> SteadyGate | None:
        """When the next steps are ones that :meth:`reference` and :meth:`after_control`
        answer with the trajectory's sample and nothing else, the checks that decide it at
        each step (a compiled loop makes them, autopilot.lockstep_loop; the steps that fail
        one come back here): None when it is not so now. So: armed, no launch, TRAJECTORY
        (not fenced, no takeoff, mission, return or offboard to watch), in the air, the
        pre-flight idle timer not running; per step the vehicle above ``land_alt_m`` (the land
        detector does nothing), before the landing timer's deadline and without a change of the
        GCS heartbeat's loss (what ``GcsLoss.trips`` would report or keep)."""
        if (self.launch is not None or not self.arming.armed or self.mode != _TRAJECTORY
                or self.landed_state.state != _IN_AIR or self.arming.idle_since is not None):
            return None
        c, g = self.config, self.gcs
        deadline = self.land_timer.deadline_s
        watch = c.gcs_timeout_s > 0.0 and g.last_heartbeat_s is not None
        return SteadyGate(self.nav.trajectory, c.land_alt_m,
                          math.inf if deadline is None else deadline, watch,
                          g.last_heartbeat_s if watch else 0.0, c.gcs_timeout_s, g.lost)

    def steady_steps(self, meas: Measurement, ref: Reference) -> None:
        """What :meth:`reference` and :meth:`after_control` keep of the steps a compiled loop
        took under :meth:`steady_gate` (``meas`` and ``ref`` the last one's)."""
        self.meas = meas
        mode = self.mode
        if mode is not self._reference_mode:
            self._reference_of, self._reference_mode = REFERENCES[mode], mode
        self.nav.last_reference = ref
        self.singular = False
        self.landed_state.update(meas, self.config, armed=True, landing_mode=self._landing())

    def _launching(self) -> bool:
        return self.launch is not None and self.launch.active

    def _launch_progress(self, meas: Measurement) -> bool:
        """The launch sequence's events and mode; at its end HOLD at the recovery point (or
        MISSION). True while it runs (the normal checks wait)."""
        seq = self.launch
        for ev in seq.pop_events():
            self._keep(ev)
        if seq.active:
            mode = Mode.RECOVER if seq.deploy else Mode.LAUNCH
            if mode != self.mode:
                self._enter(mode, meas.t_s)
            return True
        self.launch = None
        if self.nav.missions.mission:
            self._enter(Mode.MISSION, meas.t_s)
        else:
            self._enter(Mode.HOLD, meas.t_s, target=seq.recovery_point)
        return False

    def _landing(self) -> bool:
        """LAND, or RTL's landing phase (the land detector's landing mode)."""
        return self.mode == _LAND or (self.mode == _RTL and self.nav.rtl.phase == "land")

    def _failsafe(self, t: float, what: str, action: str,
                  land_after_s: float | None = None) -> None:
        """A failsafe's action (:data:`FAILSAFE_ACTIONS`): "hold" (then LAND after
        ``land_after_s``; None: no landing follows), "return" (a hold if the return is
        refused), "land", "terminate"."""
        FAILSAFE_ACTIONS[action](self, t, what, land_after_s)

    def _failsafe_hold(self, t: float, what: str, land_after_s: float | None) -> None:
        self._event(t, CRITICAL, f"Failsafe: {what}, holding")
        self._enter(Mode.HOLD, t)
        if land_after_s is None:
            self.land_timer.cancel()
        else:
            self.land_timer.start(t, land_after_s)

    def _failsafe_return(self, t: float, what: str, land_after_s: float | None) -> None:
        if self.return_to_launch(t).ok:
            self._event(t, CRITICAL, f"Failsafe: {what}, returning")
        else:
            self._failsafe_hold(t, what, land_after_s)

    def _failsafe_land(self, t: float, what: str, land_after_s: float | None) -> None:
        self._event(t, CRITICAL, f"Failsafe: {what}, landing")
        self._enter(Mode.LAND, t)

    def _failsafe_terminate(self, t: float, what: str, land_after_s: float | None) -> None:
        self._event(t, EMERGENCY, f"Failsafe: {what}, terminating")
        self.disarm(t, force=True, reason="flight termination")

    def _fence_check(self, t: float, meas: Measurement) -> None:
        """The vehicle left the geofence (once per excursion): STATUSTEXT and the
        ``fence_action`` (PX4 GF_ACTION). A return or landing under way is not interrupted by
        a hold, return or land action (those are what it would do)."""
        why = self.breach.check(self.fence, meas.p_ned_m)
        action = self.config.fence_action_name
        if why is None or action == "none":
            return
        self._event(t, CRITICAL, f"Geofence: {why}")
        if action == "warning" or (action != "terminate" and self.mode in (Mode.RTL, Mode.LAND)):
            return
        self._failsafe(t, "geofence", action)


class ModeRequest(NamedTuple):
    """How a user's change to a mode (DO_SET_MODE) is checked and made: ``refusal(fm, t)``
    says why not now ("" = allowed; None = always allowed), ``enter(fm, t, mode)`` makes it
    (a mode with a request of its own - takeoff, land, return - goes through that request and
    its checks)."""

    refusal: Callable[[FlightManager, float], str] | None
    enter: Callable[[FlightManager, float, Mode], Result]


#: The modes a user may select and what each needs. LAUNCH and RECOVER are not in it: only the
#: launch sequence enters them, and while it runs every request is refused.
MODE_REQUESTS: dict[Mode, ModeRequest] = {
    Mode.HOLD: ModeRequest(None, FlightManager._select),
    Mode.OFFBOARD: ModeRequest(FlightManager._offboard_refusal, FlightManager._select),
    Mode.MISSION: ModeRequest(FlightManager._mission_refusal, FlightManager._select),
    Mode.TRAJECTORY: ModeRequest(FlightManager._trajectory_refusal, FlightManager._select),
    Mode.TAKEOFF: ModeRequest(None, lambda fm, t, mode: fm.takeoff(t, None)),
    Mode.LAND: ModeRequest(None, lambda fm, t, mode: fm.land(t)),
    Mode.RTL: ModeRequest(None, lambda fm, t, mode: fm.return_to_launch(t)),
}

#: What each failsafe action does (the link losses' and the geofence's, config codes -> names).
FAILSAFE_ACTIONS: dict[str, Callable[[FlightManager, float, str, float | None], None]] = {
    "hold": FlightManager._failsafe_hold,
    "return": FlightManager._failsafe_return,
    "land": FlightManager._failsafe_land,
    "terminate": FlightManager._failsafe_terminate,
}

#: What entering each mode asks of the navigator (and of the landed state); LAUNCH, RECOVER and
#: TRAJECTORY need nothing.
ENTRIES: dict[Mode, Callable[[FlightManager, float, object], None]] = {
    Mode.HOLD: FlightManager._enter_hold,
    Mode.TAKEOFF: FlightManager._enter_takeoff,
    Mode.LAND: FlightManager._enter_land,
    Mode.OFFBOARD: FlightManager._enter_offboard,
    Mode.MISSION: FlightManager._enter_mission,
    Mode.RTL: FlightManager._enter_rtl,
}

#: The navigator's reference of each mode at a control step (armed).
REFERENCES: dict[Mode, Callable[[FlightManager, Measurement], Reference | None]] = {
    Mode.HOLD: FlightManager._hold_reference,
    Mode.TAKEOFF: FlightManager._glide_reference,
    Mode.LAND: FlightManager._glide_reference,
    Mode.OFFBOARD: FlightManager._offboard_reference,
    Mode.MISSION: FlightManager._mission_reference,
    Mode.TRAJECTORY: FlightManager._trajectory_reference,
    Mode.RTL: FlightManager._glide_reference,
    Mode.LAUNCH: FlightManager._glide_reference,
    Mode.RECOVER: FlightManager._glide_reference,
}


class _MissionHost:
    """The FlightManager as the mission executor sees it (autopilot.navigation.mission)."""

    def __init__(self, fm: FlightManager) -> None:
        self._fm = fm

    def note(self, t_s: float, text: str, reached_seq: int | None = None) -> None:
        self._fm._event(t_s, INFO, text, reached_seq)

    def glide_to(self, t_s: float, kind: str, target: tuple[Vec3, float]) -> None:
        self._fm._start_prefilter(t_s, kind, target)

    def taking_off(self) -> None:
        if self._fm.landed != Landed.IN_AIR:
            self._fm.landed = Landed.TAKEOFF

    def airborne(self) -> None:
        self._fm.landed = Landed.IN_AIR

    def landing(self) -> None:
        self._fm.landed = Landed.LANDING

    def finished(self, t_s: float) -> None:
        if self._fm.armed():
            self._fm._enter(Mode.HOLD, t_s)

    def set_home(self, t_s: float, p_ned: Vec3) -> None:
        """A DO_SET_HOME item: the vehicle's home moves (HOME_POSITION, the RTL's home)."""
        self._fm.set_home(t_s, p_ned)

    def return_to_launch(self, t_s: float) -> bool:
        """A NAV_RETURN_TO_LAUNCH item: the RTL mode takes over (as PX4's AUTO_RTL)."""
        return self._fm.return_to_launch(t_s).ok
