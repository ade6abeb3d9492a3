"""The navigator: the reference of the mode the commander selected (PX4's navigator module:
loiter, takeoff, land, RTL, mission; and the offboard and scenario references).

=========== ======================================================================================
hold        the prefilter (autopilot.navigator.glide) from the current reference toward the point
            where the mode was entered, or a reposition's target; none on the ground (idle)
takeoff     the ``climb`` prefilter straight up to the takeoff target; reached within the
            acceptance radius of its altitude
land        the ``land`` prefilter toward a point below the ground at the current N, E
offboard    the prefilter toward the latest setpoint, which overrides the target per axis and
            adds its feed-forward; an attitude setpoint (autopilot.control.attitude) is flown
            instead, and the reference rests at the vehicle
mission     the current leg of the mission executor (autopilot.navigation.mission), or the
            prefilter while it brakes or descends
rtl         the phases of the return (autopilot.navigator.rtl), each a prefilter target
trajectory  the scenario's trajectory in simulated time
=========== ======================================================================================

Each mode has an ``enter_*`` (the commander switched to it) and a ``*_reference`` (one control
step). The navigator keeps the last reference (the next mode starts from it, so the vehicle
brakes and turns smoothly), home and the rally points (where a return goes), and the mission.
The commander (autopilot.commander.modes) tells it whether the vehicle is armed and on the
ground, takes the decisions that follow a reached target, and tells the ground station.
"""

from __future__ import annotations

from autopilot.control.attitude import AttitudeTarget
from autopilot.navigation.mission import LegLimits, MissionExecutor, MissionHost
from autopilot.navigation.reference import Trajectory
from autopilot.navigator.glide import Glide, Setpoint, hold_state
from autopilot.navigator.params import NavigatorParams
from autopilot.navigator.rtl import Return, mission_landing
from glmav.signals import Measurement, Reference, Vec3


def leg_limits(c: NavigatorParams) -> LegLimits:
    """What shapes a mission leg, from the parameters."""
    return LegLimits(c.wp_speed_m_s, c.max_accel_m_s2, c.yaw_rate_rad_s, c.accept_radius_m,
                     c.takeoff_alt_m)


class Navigator:
    """The per-mode references (module doc); ``trajectory``: the scenario's (or None)."""

    def __init__(self, params: NavigatorParams, trajectory: Trajectory | None = None) -> None:
        self.params = params
        self.trajectory = trajectory
        self.last_reference: Reference | None = None
        self.glide = Glide(params)
        self.missions = MissionExecutor(leg_limits(params))
        self.rtl = Return()
        self.home_ned: Vec3 = (0.0, 0.0, 0.0)  # where RTL returns (DO_SET_HOME moves it)
        self.rally_ned: tuple = ()  # uploaded rally points (NED about the origin, m)
        self.attitude_sp: AttitudeTarget | None = None  # OFFBOARD attitude / rates + thrust

    def configure(self, params: NavigatorParams) -> None:
        """New parameters (with the commander's DO_CHANGE_SPEED overrides applied)."""
        self.params = params
        self.glide.configure(params)
        self.missions.limits = leg_limits(params)

    def reset(self) -> None:
        """A new world: the old reference is meaningless."""
        self.last_reference = None
        self.glide.reset()

    def start_glide(self, t: float, kind: str, target, armed: bool,
                    meas: Measurement | None) -> None:
        """Prefilter ``kind`` from the current reference (or the measurement at rest, when
        disarmed) toward target = (p, psi)."""
        ref = self.last_reference if armed else None
        self.glide.start(t, kind, target, ref, meas)

    # --- entering a mode ----------------------------------------------------------------------
    def enter_hold(self, t: float, meas: Measurement | None, armed: bool, target=None) -> None:
        """Hold ``target`` = (p, psi), or where the vehicle is (OFFBOARD starts so too)."""
        tgt = target or hold_state(self.last_reference, meas)
        if tgt is not None:
            self.start_glide(t, "main", tgt, armed, meas)

    def enter_takeoff(self, t: float, meas: Measurement | None, armed: bool, target) -> None:
        self.start_glide(t, "climb", target, armed, meas)

    def enter_land(self, t: float, meas: Measurement | None, armed: bool) -> None:
        tgt = hold_state(self.last_reference, meas)
        if tgt is not None:
            self.start_glide(t, "land", ((tgt[0][0], tgt[0][1], 1.0), tgt[1]), armed, meas)

    def enter_mission(self, t: float, meas: Measurement | None, armed: bool, host: MissionHost,
                      grounded: bool) -> None:
        if armed and meas is not None:
            self.missions.begin(t, self.last_reference, meas, host, grounded=grounded)

    def enter_rtl(self, t: float, meas: Measurement | None, armed: bool) -> str | None:
        """Begin a return: its destination's name (None without a measurement)."""
        if meas is None:
            return None
        _, p = self.rtl.begin(meas.p_ned_m, self.params, self.home_ned, self.rally_ned,
                              mission_landing(self.missions.mission))
        self.start_glide(t, "main", (p, meas.eta_rad[2]), armed, meas)
        return self.rtl.dest_name

    # --- one control step ---------------------------------------------------------------------
    def glide_reference(self, t: float, meas: Measurement,
                        setpoint: Setpoint | None = None) -> Reference | None:
        """The prefilter modes (takeoff, land, RTL; hold in the air)."""
        ref = self.glide.step(t, self.last_reference, meas, setpoint)
        self.last_reference = ref
        return ref

    def hold_reference(self, t: float, meas: Measurement, grounded: bool) -> Reference | None:
        if grounded:  # armed idle on the ground: motors stopped until a takeoff
            self.last_reference = None
            return None
        return self.glide_reference(t, meas)

    def offboard_reference(self, t: float, meas: Measurement, setpoint: Setpoint | None,
                           attitude: bool) -> Reference | None:
        """``attitude``: an attitude setpoint is flown (the reference rests at the vehicle)."""
        if attitude:
            self.glide.reset()
            self.last_reference = None
        return self.glide_reference(t, meas, setpoint)

    def mission_reference(self, t: float, meas: Measurement) -> Reference | None:
        leg = self.missions.leg_reference(t)
        if leg is None:  # braking or descending through the prefilter
            return self.glide_reference(t, meas)
        self.last_reference = leg
        return leg

    def trajectory_reference(self, t: float, meas: Measurement) -> Reference:
        ref = self.trajectory.sample(t)
        self.last_reference = ref
        return ref

    # --- progress -----------------------------------------------------------------------------
    def takeoff_reached(self, meas: Measurement) -> tuple | None:
        """The takeoff's (p, psi) once the vehicle is within the acceptance radius of its
        altitude, else None."""
        target = self.glide.target
        if abs(meas.p_ned_m[2] - target[0][2]) <= self.params.accept_radius_m:
            return target[0], target[1]
        return None

    def rtl_progress(self, t: float, meas: Measurement, armed: bool) -> str:
        """The return's next phase when its current target is reached ("" otherwise)."""
        rtl = self.rtl
        if rtl.phase == "land" or not rtl.reached(meas.p_ned_m, self.params.accept_radius_m,
                                                  self.last_reference):
            return ""
        phase, p = rtl.advance(self.params)
        kind = "land" if phase == "land" else "main"
        self.start_glide(t, kind, (p, self.glide.target[1]), armed, meas)
        return phase
