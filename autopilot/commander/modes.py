"""Flight modes: the FlightManager (a ``autopilot.runtime.FlightLogic``), pure and socket-free.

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
           ``rtl_land_alt_m``, land, disarm (autopilot.commander.rtl).
TRAJECTORY the paper's airborne scenario: armed from the start, tracking the
           trajectory in simulated time.
LAUNCH     gun-launched start (autopilot.commander.launch): armed in the tube, motors stopped,
           through the shot until the deployment is commanded at the apogee.
RECOVER    the recovery law from the deployment until stabilised, then HOLD at the recovery
           point (or MISSION when one was uploaded). Neither is entered by a mode change.
========== =====================================================================================

The FlightManager composes small objects: the configuration (autopilot.commander.config), arming
(arming), the landed state (landed), the geofence (geofence), the link failsafes (failsafe), the
prefilter modes' reference (glide) and the mission executor (autopilot.navigation.mission, which
asks for what it needs through a MissionHost). The manager owns the mode and the transitions.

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
layer drains them with :meth:`FlightManager.pop_events` and sends STATUSTEXT.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import NamedTuple

from autopilot.commander.arming import Arming, prearm_refusal
from autopilot.commander.config import FlightConfig
from autopilot.commander.events import CRITICAL, EMERGENCY, INFO, NOTICE, WARNING, Event, event
from autopilot.commander.failsafe import GcsLoss, LandTimer, OffboardStream, Setpoint, SimLink
from autopilot.commander.geofence import BreachMonitor, Geofence
from autopilot.commander.glide import Glide, hold_state
from autopilot.commander.landed import LandDetector, Landed, near_ground
from autopilot.commander.rtl import Return
from autopilot.control.attitude import AttitudeTarget
from autopilot.navigation.mission import LegLimits, MissionExecutor
from autopilot.navigation.reference import Trajectory
from glmav.mission import MAX_SPEED_M_S, MissionStep
from glmav.signals import Measurement, Reference, Vec3

__all__ = ["FlightManager", "Mode", "Result", "refused"]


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


UNFENCED = (Mode.TRAJECTORY, Mode.LAUNCH, Mode.RECOVER)  # not fenced: the paper's scenarios

# The members that the per-step methods (reference, after_control, attitude_target, _landing)
# compare with, as module globals: the attribute of an Enum class costs ~0.1 us (the enum
# metaclass), a global ~10 ns, and one control step made a dozen such comparisons.
_HOLD, _TAKEOFF, _LAND, _OFFBOARD = Mode.HOLD, Mode.TAKEOFF, Mode.LAND, Mode.OFFBOARD
_MISSION, _TRAJECTORY, _RTL = Mode.MISSION, Mode.TRAJECTORY, Mode.RTL
_ON_GROUND = Landed.ON_GROUND


class Result(NamedTuple):
    """Outcome of a request; ``bad_param`` tells a bad argument (DENIED) from a state refusal."""

    ok: bool
    reason: str = ""
    bad_param: bool = False


def refused(reason: str) -> Result:
    return Result(False, reason)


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
        self.trajectory = trajectory
        self.airborne_start = bool(airborne_start and trajectory is not None)
        self.events: list[Event] = []
        self.mode = Mode.TRAJECTORY if self.airborne_start else Mode.HOLD
        self.meas: Measurement | None = None
        self.last_reference: Reference | None = None
        self.singular = False
        self.arming = Arming(self.airborne_start)
        self.landed_state = LandDetector(Landed.IN_AIR if self.airborne_start
                                         else Landed.UNDEFINED)
        self.glide = Glide(config)
        self.missions = MissionExecutor(_leg_limits(config))
        self.fence = Geofence(config.fence_radius_m, config.fence_max_alt_m)
        self.offboard = OffboardStream()
        self.gcs = GcsLoss()
        self.sim_link = SimLink()
        self.land_timer = LandTimer()
        self.rtl = Return()
        self.home_ned: Vec3 = (0.0, 0.0, 0.0)  # where RTL returns (DO_SET_HOME moves it)
        self.rally_ned: tuple = ()  # uploaded rally points (NED about the origin, m)
        self.breach = BreachMonitor()  # the vehicle outside the geofence (fence_action)
        self.speeds: dict[str, float] = {}  # DO_CHANGE_SPEED overrides of FlightConfig fields
        self.paused: Mode | None = None  # the mode DO_PAUSE_CONTINUE paused
        self.attitude_sp: AttitudeTarget | None = None  # OFFBOARD attitude / rates + thrust
        self._mission_host = _MissionHost(self)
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
        self.glide.configure(c)
        # the uploaded areas stay; the cylinder follows the parameters
        self.fence = self.fence._replace(radius_m=c.fence_radius_m, max_alt_m=c.fence_max_alt_m)
        self.missions.limits = _leg_limits(c)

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
        self.events.append(event(t, severity, text, reached))

    def pop_events(self) -> list[Event]:
        out, self.events = self.events, []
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

    def on_sim_restarted(self, meas: Measurement) -> None:
        """FlightLogic hook: a new simulated world. The old reference is meaningless: on the
        ground -> disarmed, in the air -> LAND from the new measurement."""
        self.meas = meas
        self.last_reference = None
        self.glide.reset()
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
        if self.mode in (Mode.LAND, Mode.TAKEOFF, Mode.MISSION, Mode.RTL, Mode.TRAJECTORY):
            self.mode = Mode.HOLD
        self.rtl.cancel()
        return Result(True)

    def _deny(self, t: float, text: str, bad_param: bool = False) -> Result:
        self._event(t, CRITICAL, text)
        return Result(False, text, bad_param)

    def _setpoint_fresh(self, t: float) -> bool:
        return self.offboard.fresh(t, self.config.offboard_loss_s)

    def set_mode(self, mode: Mode, t_s: float | None = None) -> Result:
        """A user mode change (DO_SET_MODE); clears pending failsafe timers."""
        t = self._now(t_s)
        if mode in (Mode.LAUNCH, Mode.RECOVER) or self._launching():
            return self._deny(t, f"{mode.value} rejected: launch sequence")
        if mode == Mode.OFFBOARD and not self._setpoint_fresh(t):
            return self._deny(t, "OFFBOARD rejected: no setpoint")
        if mode == Mode.MISSION:
            chk = self._mission_ok()
            if not chk.ok:
                return self._deny(t, f"MISSION rejected: {chk.reason}")
        if mode == Mode.TRAJECTORY and (self.trajectory is None or self.landed == Landed.ON_GROUND):
            return self._deny(t, "TRAJECTORY rejected: none or on ground")
        if mode == Mode.TAKEOFF:
            return self.takeoff(t, None)
        if mode == Mode.LAND:
            return self.land(t)
        if mode == Mode.RTL:
            return self.return_to_launch(t)
        self.land_timer.cancel()
        self._enter(mode, t)
        return Result(True)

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
            if self.mode not in (Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.TAKEOFF):
                return self._deny(t, f"Pause denied: in {self.mode.value}")
            if self.mode != Mode.HOLD:
                self.paused = self.mode
                self._enter(Mode.HOLD, t)
            return Result(True)
        was, self.paused = self.paused, None
        if was is None or self.mode != Mode.HOLD:
            return self._deny(t, "Continue denied: nothing paused")
        if was == Mode.TAKEOFF:
            return self.takeoff(t, -self.glide.target[0][2] if self.glide.target else None)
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
        self.attitude_sp = None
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
        self.attitude_sp = target
        return Result(True)

    def attitude_target(self) -> AttitudeTarget | None:
        """The attitude setpoint to fly now (runtime: instead of the position law), or None."""
        if self.mode != _OFFBOARD or not self.armed() or self.attitude_sp is None:
            return None
        return self.attitude_sp if self._setpoint_fresh(self._now(None)) else None

    # --- missions (executed by autopilot.navigation.mission.MissionExecutor) -----------------
    @property
    def mission(self) -> list[MissionStep]:
        return self.missions.mission

    @property
    def mission_current(self) -> int:
        return self.missions.current

    @property
    def mission_done(self) -> bool:
        return self.missions.done

    def set_mission(self, steps: list[MissionStep], t_s: float | None = None) -> Result:
        t = self._now(t_s)
        for k, s in enumerate(steps):
            probe = tuple(0.0 if math.isnan(c) else c for c in s.p_ned_m)
            if not self.in_fence(probe):
                return self._deny(t, f"Mission item {k} outside geofence", bad_param=True)
        self.missions.load(steps)
        if self.mode == Mode.MISSION:
            self._enter(Mode.HOLD, t)
            self._event(t, WARNING, "Mission changed: holding")
        return Result(True)

    def clear_mission(self, t_s: float | None = None) -> None:
        self.set_mission([], t_s)

    def _mission_ok(self) -> Result:
        grounded = self.landed in (Landed.ON_GROUND, Landed.UNDEFINED) or not self.armed()
        reason = self.missions.start_refusal(grounded)
        return refused(reason) if reason else Result(True)

    def start_mission(self, t_s: float | None = None, first: int = 0) -> Result:
        """MISSION_START: run the mission from item ``first``."""
        t = self._now(t_s)
        if not self.missions.restart_at(first):
            return self._deny(t, f"Mission start: bad item {first}", bad_param=True)
        return self.set_mode(Mode.MISSION, t)

    def set_mission_current(self, seq: int, t_s: float | None = None) -> Result:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: item ``seq`` becomes the current one.

        In a running mission the vehicle first brakes (the prefilter continues the current
        reference toward its stopping point), then flies a new leg to item ``seq``; otherwise
        the next start in MISSION mode begins there. A finished mission is reset."""
        t = self._now(t_s)
        if not self.missions.select(seq):
            return self._deny(t, f"Mission current: bad item {seq}", bad_param=True)
        self._event(t, INFO, f"Mission current: item {seq}")
        if self.mode != Mode.MISSION or not self.armed() or self.meas is None:
            return Result(True)
        if self.landed == Landed.LANDING and not self._near_ground():
            self.landed = Landed.IN_AIR
        self.missions.jump(t, self.last_reference, self.meas, self._mission_host)
        return Result(True)

    def _mission_begin(self, t: float) -> None:
        if self.armed() and self.meas is not None:
            self.missions.begin(t, self.last_reference, self.meas, self._mission_host,
                                grounded=self.landed_state.grounded)

    def set_home(self, t_s: float | None, p_ned=None) -> Result:
        """DO_SET_HOME: home (HOME_POSITION, where RTL returns) to ``p_ned`` (NED about the
        local origin; None: the current position). As PX4 this moves home, not the estimate's
        origin: positions stay about the origin, and so do relative altitudes, the geofence
        and the land detector."""
        t = self._now(t_s)
        if p_ned is None:
            if self.meas is None:
                return self._deny(t, "Set home denied: no position")
            p_ned = self.meas.p_ned_m
        p = tuple(float(c) for c in p_ned)
        if len(p) != 3 or not all(math.isfinite(c) for c in p):
            return self._deny(t, "Set home denied: position not finite", bad_param=True)
        self.home_ned = p
        self._event(t, INFO, f"Home set: {p[0]:.1f} {p[1]:.1f} {p[2]:.1f} m NED")
        return Result(True)

    def set_rally_points(self, points) -> None:
        """The uploaded rally points (mission type RALLY: N, E, D about the origin, m); a
        return goes to the nearest of them and home (autopilot.commander.rtl)."""
        self.rally_ned = tuple(tuple(float(c) for c in p[:3]) for p in points)

    def set_fence_areas(self, areas) -> None:
        """The uploaded fence (mission type FENCE: glmav.fence areas, NED about home)."""
        self.fence = self.fence._replace(areas=tuple(areas))

    # --- transitions --------------------------------------------------------------------------
    def _start_prefilter(self, t: float, kind: str, target) -> None:
        """Prefilter from the current reference (or the measurement at rest) toward target."""
        ref = self.last_reference if self.armed() else None
        self.glide.start(t, kind, target, ref, self.meas)

    def _enter(self, mode: Mode, t: float, target=None, announce: bool = True) -> None:
        """Switch to ``mode`` (no checks); target = (p, psi) for HOLD and TAKEOFF."""
        old = self.mode
        self.mode = mode
        m = self.meas
        if mode == Mode.HOLD:
            tgt = target or hold_state(self.last_reference, m)
            if tgt is not None:
                self._start_prefilter(t, "main", tgt)
        elif mode == Mode.TAKEOFF:
            self._start_prefilter(t, "climb", target)
            if self.landed != Landed.IN_AIR:
                self.landed = Landed.TAKEOFF
        elif mode == Mode.LAND:
            tgt = hold_state(self.last_reference, m)
            if tgt is not None:
                self._start_prefilter(t, "land", ((tgt[0][0], tgt[0][1], 1.0), tgt[1]))
            if self.landed == Landed.ON_GROUND and self.armed():
                self.disarm(t, reason="landed")
            elif self.armed():
                self.landed = Landed.LANDING
        elif mode == Mode.OFFBOARD:
            tgt = hold_state(self.last_reference, m)
            if tgt is not None:
                self._start_prefilter(t, "main", tgt)
        elif mode == Mode.MISSION:
            self._mission_begin(t)
        elif mode == Mode.RTL and m is not None:
            _, p = self.rtl.begin(m.p_ned_m, self.config, self.home_ned, self.rally_ned)
            self._start_prefilter(t, "main", (p, m.eta_rad[2]))
            self._event(t, INFO, f"RTL: to {self.rtl.dest_name}")
        if mode != Mode.RTL:
            self.rtl.cancel()
        if announce and (old != mode or target is not None):
            self._event(t, INFO, f"Mode {mode.value}")

    # --- FlightLogic ---------------------------------------------------------------------------
    def reference(self, meas: Measurement) -> Reference | None:
        self.meas = meas
        if not self.armed():
            return None
        mode, t = self.mode, meas.t_s
        if mode == _TRAJECTORY:
            ref = self.trajectory.sample(t)
        elif mode == _MISSION and (leg := self.missions.leg_reference(t)) is not None:
            ref = leg
        elif mode == _HOLD and self.landed_state.grounded:
            ref = None  # armed idle on the ground: motors stopped until a takeoff
        else:
            sp = self.offboard.setpoint if mode == _OFFBOARD else None
            if self.attitude_target() is not None:
                self.glide.reset()  # attitude flight: the reference rests at the vehicle
                self.last_reference = None
            ref = self.glide.step(t, self.last_reference, self.meas, sp)
        self.last_reference = ref
        return ref

    def after_control(self, meas: Measurement, out) -> None:
        # at every control step: the armed and landed states are read from their holders
        # (self.arming, self.landed_state), not through armed() and the landed property
        self.meas = meas
        if self.launch is not None and self._launch_progress(meas):
            return
        t = meas.t_s
        c = self.config
        if out is not None and out.singular and not self.singular:
            landing = self._landing() or (self.mode == _MISSION
                                          and self.missions.descending)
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
                self.missions.touched_down(meas, self.last_reference, self._mission_host)
            self.disarm(t, reason="landed")
        if not self.arming.armed:
            return
        target = self.glide.target
        if self.mode == _TAKEOFF and abs(meas.p_ned_m[2] - target[0][2]) <= c.accept_radius_m:
            self.landed = Landed.IN_AIR
            self._event(t, INFO, "Takeoff complete")
            self._enter(_HOLD, t, target=(target[0], target[1]), announce=True)
        if self.mode == _MISSION:
            self.missions.progress(meas, self.last_reference, self._mission_host)
        if self.mode == _RTL:
            self._rtl_progress(t, meas)
        if not self.landed_state.grounded and self.mode not in UNFENCED:
            self._fence_check(t, meas)
        if self.mode == _OFFBOARD and not self._setpoint_fresh(t):
            self._failsafe(t, "offboard lost", c.loss_action("offboard"), c.offboard_land_s)
        if self.gcs.trips(t, c.gcs_timeout_s, on_ground=self.landed_state.state == _ON_GROUND,
                          landing=self._landing()):
            self._failsafe(t, "GCS link lost", c.loss_action("gcs"), c.gcs_land_after_s)
        if self.land_timer.due(t) and self.mode != _LAND:
            self._event(t, CRITICAL, "Failsafe: landing")
            self._enter(_LAND, t)
        idle = self.mode == _HOLD and self.landed_state.state == _ON_GROUND
        if self.arming.idle_expired(t, idle, c.disarm_preflt_s):
            self.disarm(t, reason="no takeoff")


    def _launching(self) -> bool:
        return self.launch is not None and self.launch.active

    def _launch_progress(self, meas: Measurement) -> bool:
        """The launch sequence's events and mode; at its end HOLD at the recovery point (or
        MISSION). True while it runs (the normal checks wait)."""
        seq = self.launch
        self.events.extend(seq.pop_events())
        if seq.active:
            mode = Mode.RECOVER if seq.deploy else Mode.LAUNCH
            if mode != self.mode:
                self._enter(mode, meas.t_s)
            return True
        self.launch = None
        if self.missions.mission:
            self._enter(Mode.MISSION, meas.t_s)
        else:
            self._enter(Mode.HOLD, meas.t_s, target=seq.recovery_point)
        return False

    def _landing(self) -> bool:
        """LAND, or RTL's landing phase (the land detector's landing mode)."""
        return self.mode == _LAND or (self.mode == _RTL and self.rtl.phase == "land")

    def _failsafe(self, t: float, what: str, action: str, land_after_s: float) -> None:
        """A link failsafe's action: "hold" (then LAND after ``land_after_s``), "return",
        "land"."""
        if action == "return" and self.return_to_launch(t).ok:
            self._event(t, CRITICAL, f"Failsafe: {what}, returning")
            return
        if action == "land":
            self._event(t, CRITICAL, f"Failsafe: {what}, landing")
            self._enter(Mode.LAND, t)
            return
        self._event(t, CRITICAL, f"Failsafe: {what}, holding")
        self._enter(Mode.HOLD, t)
        self.land_timer.start(t, land_after_s)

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
        if action == "terminate":
            self._event(t, EMERGENCY, "Failsafe: geofence, terminating")
            self.disarm(t, force=True, reason="flight termination")
        elif action == "return" and self.return_to_launch(t).ok:
            self._event(t, CRITICAL, "Failsafe: geofence, returning")
        elif action == "land":
            self._event(t, CRITICAL, "Failsafe: geofence, landing")
            self._enter(Mode.LAND, t)
        else:
            self._event(t, CRITICAL, "Failsafe: geofence, holding")
            self.land_timer.cancel()
            self._enter(Mode.HOLD, t)

    def _rtl_progress(self, t: float, meas: Measurement) -> None:
        if self.rtl.phase == "land" or not self.rtl.reached(
                meas.p_ned_m, self.config.accept_radius_m, self.last_reference):
            return
        phase, p = self.rtl.advance(self.config)
        kind = "land" if phase == "land" else "main"
        self._start_prefilter(t, kind, (p, self.glide.target[1]))
        if phase == "land":
            self.landed = Landed.LANDING
        self._event(t, INFO, f"RTL: {phase}")


def _leg_limits(c: FlightConfig) -> LegLimits:
    return LegLimits(c.wp_speed_m_s, c.max_accel_m_s2, c.yaw_rate_rad_s, c.accept_radius_m,
                     c.takeoff_alt_m)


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
