"""A scripted set of flights through the FlightManager, recorded step by step: the fixture that
holds the commander's behaviour fixed across a refactoring
(tests/autopilot/commander/test_commander_golden.py).

Each flight drives a FlightManager as the autopilot's runtime does (``reference`` when armed,
``attitude_target``, ``after_control``; the launch sequence's ``control`` while it runs) over a
perfect-tracking plant: the next measurement is the last reference's position and velocity. The
requests of a ground station (arm, takeoff, modes, repositions, setpoints, missions, home, rally,
fence, speed, pause) are made at fixed simulated times. Together the flights pass through every
mode and every failsafe: arming refusals, takeoff and its "already higher", HOLD and
repositions, OFFBOARD position / velocity / attitude setpoints and the stream's loss, LAND with
touchdown and auto-disarm, missions (takeoff, waypoints, loiter, delay, DO_JUMP, DO_CHANGE_SPEED,
DO_SET_HOME, camera, land, RTL item, the climb of a mission started without takeoff, the current
item moved in flight, pause / continue), RTL to home and to a rally point, the geofence (radius,
an exclusion circle, hold / return / land / terminate), GCS heartbeat loss, sim-link loss, the
singularity guard, a simulator restart, the preflight auto-disarm, the gun-launched start and the
airborne TRAJECTORY scenario.

Every step writes one line (time, mode, armed, landed state, current item, the reference and the
attitude target as ``repr``: exact floats), followed by one line per event; every request one line
with its result. The fixture keeps the requests and events, a step line now and then, and hashes
of every step (:func:`compact`). ``python -m tests.commander_flight`` rewrites
tests/golden/commander_flight.txt.xz (only when the behaviour is meant to change).
"""

from __future__ import annotations

import dataclasses
import hashlib
import lzma
import math
from pathlib import Path

from autopilot.commander.config import FlightConfig
from autopilot.commander.launch import LaunchConfig, LaunchSequence
from autopilot.commander.modes import FlightManager, Mode
from autopilot.control.attitude import AttitudeTarget
from autopilot.control.controller import ControllerOutput
from autopilot.navigation.reference import Hover
from glmav.fence import FenceArea
from glmav.mission import MissionStep
from glmav.params import load_vehicle
from glmav.signals import Measurement

GOLDEN = Path(__file__).parent / "golden" / "commander_flight.txt.xz"
DT = 0.02
NAN = math.nan
G0 = 9.80665
# the singularity guard tripped (the only field the commander reads)
CHUNK, SAMPLE = 50, 250  # steps per hash line, per kept step line (compact)
SINGULAR = ControllerOutput(*([None] * 12), True)


class Pilot:
    """One FlightManager, its perfect-tracking plant and the record."""

    def __init__(self, name: str, fm: FlightManager, lines: list[str],
                 p0=(0.0, 0.0, 0.0)) -> None:
        self.name, self.fm, self.lines = name, fm, lines
        self.t = 0.0
        self.k = 0
        self.p, self.v = tuple(p0), (0.0, 0.0, 0.0)
        lines.append(f"F {name}")

    def meas(self) -> Measurement:
        return Measurement(self.t, self.p, self.v, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def call(self, label: str, fn, *args, **kw):
        res = fn(*args, **kw)
        self.lines.append(f"C {self.t!r} {label} {res!r}")
        self._events()
        return res

    def _events(self) -> None:
        for e in self.fm.pop_events():
            self.lines.append(f"E {e!r}")

    def step(self, out=None, each=None) -> None:
        """One control step at self.t, then the plant moves and the clock advances."""
        fm = self.fm
        if each is not None:
            each(self)
        m = self.meas()
        att = None
        launch = fm.launch
        if launch is not None and launch.active:
            # the runtime's launch path: the sequence flies, the flight logic only watches
            kick = self.t < 0.1
            launch.control(m, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -600.0 if kick else -G0))
            ref = None
            fm.after_control(m, None)
        else:
            ref = fm.reference(m) if fm.armed() else None
            if ref is not None:
                att = fm.attitude_target()
            fm.after_control(m, out if ref is not None else None)
        self.lines.append(f"S {self.t!r} {fm.mode.value} {int(fm.armed())} {int(fm.landed)} "
                          f"{fm.mission_current} {ref!r} {att!r}")
        self._events()
        if ref is not None and att is None:
            self.p, self.v = ref.p[0], ref.p[1]
        else:
            self.v = (0.0, 0.0, 0.0)
        self.k += 1
        self.t = self.k * DT

    def fly(self, seconds: float, each=None) -> None:
        for _ in range(int(round(seconds / DT))):
            self.step(each=each)

    def fly_until(self, done, t_max: float, each=None) -> None:
        """Fly until ``done(pilot)`` (checked after each step) or ``t_max`` s more."""
        for _ in range(int(round(t_max / DT))):
            self.step(each=each)
            if done(self):
                return


def disarmed(pilot: Pilot) -> bool:
    return not pilot.fm.armed()


def stream(p=None, v=None, yaw=0.0, yaw_rate=None):
    """An ``each`` that sends one OFFBOARD setpoint a step."""
    def send(pilot: Pilot) -> None:
        pilot.fm.offboard_setpoint(pilot.t, p, v, None, yaw, yaw_rate)
    return send


def heartbeat(pilot: Pilot) -> None:
    pilot.fm.gcs_heartbeat(pilot.t)


def flight_offboard(lines: list[str]) -> None:
    """Arming refusals, takeoff, repositions, speed, OFFBOARD setpoints and their loss, LAND."""
    fm = FlightManager(FlightConfig(fence_radius_m=40.0, rtl_return_alt_m=8.0))
    a = Pilot("offboard", fm, lines)
    a.call("arm", fm.arm, 0.0)
    a.step()
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)
    a.call("takeoff", fm.takeoff, a.t, 3.0)
    a.call("arm", fm.arm, a.t)
    a.call("arm", fm.arm, a.t)
    a.fly(1.0)
    a.call("takeoff", fm.takeoff, a.t, -1.0)
    a.call("takeoff", fm.takeoff, a.t, NAN)
    a.fly(5.0)
    a.call("takeoff", fm.takeoff, a.t, 1.0)
    a.fly(1.0)
    a.call("disarm", fm.disarm, a.t)
    a.call("reposition", fm.reposition, a.t, (10.0, 5.0, NAN), None)
    a.fly(8.0)
    a.call("reposition", fm.reposition, a.t, (50.0, 0.0, -5.0), None)
    a.call("change_speed", fm.change_speed, a.t, 0, 2.0)
    a.call("change_speed", fm.change_speed, a.t, 7, 2.0)
    a.call("reposition", fm.reposition, a.t, (0.0, 10.0, -6.0), 1.0)
    a.fly(8.0)
    a.call("change_speed", fm.change_speed, a.t, 0, -2.0)
    a.call("pause", fm.pause_continue, a.t, True)
    a.call("continue", fm.pause_continue, a.t, False)
    a.call("setpoint", fm.offboard_setpoint, a.t, (99.0, 0.0, -5.0), None, None, 0.0, None)
    a.call("setpoint", fm.offboard_setpoint, a.t, (5.0, 5.0, -5.0), None, None, 0.0, None)
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)
    a.fly(4.0, each=stream(p=(5.0, 5.0, -5.0)))
    a.fly(2.0, each=stream(v=(1.0, 0.0, 0.0), yaw=None, yaw_rate=0.2))
    a.fly(2.0, each=stream(p=(NAN, 5.0, -5.0), v=(0.5, 0.0, 0.0)))

    def attitude(pilot: Pilot) -> None:
        pilot.fm.offboard_attitude(AttitudeTarget(pilot.t, (1.0, 0.0, 0.0, 0.0),
                                                  (NAN, NAN, NAN), 0.5))
    a.call("attitude", fm.offboard_attitude, AttitudeTarget(a.t, None, (0.0, 0.0, 0.0), 1.5))
    a.fly(1.0, each=attitude)
    a.fly(1.0, each=stream(p=(5.0, 5.0, -5.0)))
    a.fly_until(disarmed, 30.0)  # lost -> HOLD, then LAND after offboard_land_s
    a.call("disarm", fm.disarm, a.t)
    a.fly(1.0)


def flight_mission(lines: list[str]) -> None:
    """A mission of every item kind, the current item moved in flight, pause / continue."""
    fm = FlightManager(FlightConfig(fence_radius_m=60.0, rtl_return_alt_m=8.0))
    a = Pilot("mission", fm, lines)
    a.step()
    a.call("set_mission", fm.set_mission, [MissionStep("WAYPOINT", (90.0, 0.0, -5.0))], a.t)
    a.call("start_mission", fm.start_mission, a.t)
    steps = [
        MissionStep("TAKEOFF", (NAN, NAN, -5.0), name="NAV_TAKEOFF"),
        MissionStep("WAYPOINT", (10.0, 0.0, -5.0), hold_s=1.0, name="NAV_WAYPOINT"),
        MissionStep("DO_CHANGE_SPEED", (NAN, NAN, NAN), speed_m_s=2.0, name="DO_CHANGE_SPEED"),
        MissionStep("LOITER_TIME", (10.0, 10.0, -6.0), hold_s=2.0, name="NAV_LOITER_TIME"),
        MissionStep("CAMERA", (NAN, NAN, NAN), name="IMAGE_START_CAPTURE"),
        MissionStep("DO_JUMP", (NAN, NAN, NAN), jump_to=1, repeat=1, name="DO_JUMP"),
        MissionStep("DELAY", (NAN, NAN, NAN), hold_s=1.0, name="NAV_DELAY"),
        MissionStep("DO_CHANGE_SPEED", (NAN, NAN, NAN), speed_m_s=0.0, name="DO_CHANGE_SPEED"),
        MissionStep("WAYPOINT", (0.0, 10.0, -5.0), acceptance_radius_m=1.0,
                    name="NAV_WAYPOINT"),
        MissionStep("DO_SET_HOME", (0.0, 5.0, 0.0), name="DO_SET_HOME"),
        MissionStep("LAND", (NAN, NAN, 0.0), name="NAV_LAND"),
    ]
    a.call("set_mission", fm.set_mission, steps, a.t)
    a.call("arm", fm.arm, a.t)
    a.call("start_mission", fm.start_mission, a.t, 99)
    a.call("start_mission", fm.start_mission, a.t)
    a.fly(20.0)
    a.call("set_mission_current", fm.set_mission_current, 3, a.t)
    a.fly(6.0)
    a.call("pause", fm.pause_continue, a.t, True)
    a.fly(3.0)
    a.call("continue", fm.pause_continue, a.t, False)
    a.fly_until(disarmed, 120.0)
    a.fly(0.5)


def flight_rtl(lines: list[str]) -> None:
    """A mission started without takeoff, LOITER_UNLIM, modes in between, RTL to a rally point
    paused and continued; then a mission's RTL item."""
    fm = FlightManager(FlightConfig(fence_radius_m=60.0, rtl_return_alt_m=8.0))
    a = Pilot("rtl", fm, lines)
    a.step()
    fm.set_rally_points([(4.0, 2.0, -8.0), (-30.0, 0.0, -8.0)])
    a.call("set_mission", fm.set_mission, [
        MissionStep("WAYPOINT", (5.0, 5.0, -4.0), name="NAV_WAYPOINT"),
        MissionStep("LOITER_UNLIM", (15.0, 0.0, -4.0), name="NAV_LOITER_UNLIM")], a.t)
    a.call("set_mode", fm.set_mode, Mode.MISSION, a.t)
    a.call("return_to_launch", fm.return_to_launch, a.t)
    a.call("arm", fm.arm, a.t)
    a.fly(15.0)
    a.call("set_mode", fm.set_mode, Mode.HOLD, a.t)
    a.fly(2.0)
    a.call("set_mode", fm.set_mode, Mode.MISSION, a.t)
    a.fly(8.0)
    a.call("set_mode", fm.set_mode, Mode.RTL, a.t)
    a.fly(4.0)
    a.call("return_to_launch", fm.return_to_launch, a.t)
    a.call("pause", fm.pause_continue, a.t, True)
    a.fly(2.0)
    a.call("continue", fm.pause_continue, a.t, False)
    a.fly_until(disarmed, 90.0)
    a.fly(0.5)
    a.call("set_mission", fm.set_mission, [
        MissionStep("TAKEOFF", (NAN, NAN, -4.0), name="NAV_TAKEOFF"),
        MissionStep("WAYPOINT", (-10.0, 0.0, -4.0), name="NAV_WAYPOINT"),
        MissionStep("RETURN_TO_LAUNCH", (NAN, NAN, NAN), name="NAV_RETURN_TO_LAUNCH")], a.t)
    a.call("set_home", fm.set_home, a.t, (0.0, 0.0, NAN))
    a.call("set_home", fm.set_home, a.t)
    a.call("arm", fm.arm, a.t)
    a.call("set_mode", fm.set_mode, Mode.MISSION, a.t)
    a.fly_until(disarmed, 90.0)
    a.fly(0.5)


def flight_failsafes(lines: list[str]) -> None:
    """Fence breach (hold), the singularity guard, GCS loss (return), sim-link loss (land)."""
    fm = FlightManager(FlightConfig(fence_radius_m=20.0, rtl_return_alt_m=6.0, gcs_timeout_s=2.0,
                                    gcs_loss_act=2.0, offb_loss_act=4.0))
    a = Pilot("failsafes", fm, lines)
    a.step(each=heartbeat)
    a.call("arm", fm.arm, a.t)
    a.call("takeoff", fm.takeoff, a.t, 5.0)
    a.fly(7.0, each=heartbeat)
    a.call("reposition", fm.reposition, a.t, (15.0, 0.0, -5.0), None)
    a.fly(12.0, each=heartbeat)
    a.call("setpoint", fm.offboard_setpoint, a.t, None, (2.0, 0.0, 0.0), None, 0.0, None)
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)

    def out(pilot: Pilot) -> None:
        heartbeat(pilot)
        stream(v=(2.0, 0.0, 0.0))(pilot)
    a.fly(6.0, each=out)  # crosses the 20 m radius: HOLD
    a.call("reposition", fm.reposition, a.t, (10.0, 0.0, -5.0), None)
    a.fly(8.0, each=heartbeat)
    heartbeat(a)
    a.step(out=SINGULAR)  # the guard in flight: LAND
    a.fly(2.0, each=heartbeat)
    a.call("takeoff", fm.takeoff, a.t, 5.0)
    a.fly(4.0, each=heartbeat)
    a.fly(6.0)  # heartbeats stop: RTL after gcs_timeout_s
    a.call("set_link_healthy", fm.set_link_healthy, False, a.t)
    a.fly(2.0)
    a.call("set_link_healthy", fm.set_link_healthy, True, a.t)
    a.call("arm", fm.arm, a.t)
    a.fly_until(disarmed, 60.0)
    a.fly(0.5)


def flight_fence_areas(lines: list[str]) -> None:
    """An exclusion circle entered by a velocity setpoint (GF_ACTION 3: return), OFFBOARD loss
    with COM_OBL_RC_ACT 3 (return), GF_ACTION 4 (terminate), a simulator restart, GF_ACTION 5."""
    fm = FlightManager(FlightConfig(fence_radius_m=30.0, rtl_return_alt_m=6.0, fence_action=3.0,
                                    offb_loss_act=3.0))
    a = Pilot("fence", fm, lines)
    a.step()
    fm.set_fence_areas([FenceArea("circle", False, center=(10.0, 0.0), radius_m=3.0)])
    a.call("arm", fm.arm, a.t)
    a.call("takeoff", fm.takeoff, a.t, 5.0)
    a.fly(7.0)
    a.call("reposition", fm.reposition, a.t, (10.0, 0.0, -5.0), None)
    a.call("reposition", fm.reposition, a.t, (10.0, -8.0, -5.0), None)
    a.fly(10.0)
    a.call("setpoint", fm.offboard_setpoint, a.t, None, (0.0, 1.0, 0.0), None, 0.0, None)
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)
    a.fly(8.0, each=stream(v=(0.0, 1.0, 0.0)))  # into the circle: RTL
    a.fly(4.0)
    a.call("set_mode", fm.set_mode, Mode.HOLD, a.t)
    a.call("setpoint", fm.offboard_setpoint, a.t, (-5.0, -5.0, -6.0), None, None, 0.0, None)
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)
    a.fly(3.0, each=stream(p=(-5.0, -5.0, -6.0)))
    a.fly(6.0)  # the stream stops: RTL (offb_loss_act 3)
    cfg = fm.config
    fm.set_config(dataclasses.replace(cfg, fence_action=4.0))
    a.call("setpoint", fm.offboard_setpoint, a.t, None, (0.0, -3.0, 0.0), None, 0.0, None)
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)
    a.fly(14.0, each=stream(v=(0.0, -3.0, 0.0)))  # out of the radius: terminate
    a.p, a.v = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    a.call("on_sim_restarted", fm.on_sim_restarted, a.meas())
    fm.set_config(dataclasses.replace(cfg, fence_action=5.0, fence_max_alt_m=12.0))
    a.call("arm", fm.arm, a.t)
    a.call("takeoff", fm.takeoff, a.t, 4.0)
    a.fly(6.0)
    a.call("on_sim_restarted", fm.on_sim_restarted,
           Measurement(a.t, (0.0, 0.0, -4.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    a.p = (0.0, 0.0, -4.0)
    a.call("takeoff", fm.takeoff, a.t, 4.0)
    a.fly(3.0)
    a.call("setpoint", fm.offboard_setpoint, a.t, None, (0.0, 0.0, -3.0), None, 0.0, None)
    a.call("set_mode", fm.set_mode, Mode.OFFBOARD, a.t)
    a.fly(6.0, each=stream(v=(0.0, 0.0, -3.0)))  # above the 12 m ceiling: LAND
    a.call("set_mode", fm.set_mode, Mode.LAND, a.t)
    a.fly_until(disarmed, 60.0)
    a.call("arm", fm.arm, a.t)
    a.fly(fm.config.disarm_preflt_s + 0.5)  # armed idle: auto-disarm


def flight_launch(lines: list[str]) -> None:
    """The gun-launched start (the apogee timer), recovery, then the uploaded mission."""
    seq = LaunchSequence(load_vehicle(nominal=True), LaunchConfig(apogee_timeout_s=1.0))
    fm = FlightManager(FlightConfig(), launch=seq)
    a = Pilot("launch", fm, lines, p0=(0.0, 0.0, -30.0))
    a.call("set_mode", fm.set_mode, Mode.HOLD, a.t)
    a.call("set_mission", fm.set_mission, [
        MissionStep("WAYPOINT", (5.0, 0.0, -30.0), name="NAV_WAYPOINT"),
        MissionStep("LAND", (NAN, NAN, 0.0), name="NAV_LAND")], a.t)
    a.fly_until(lambda p: p.fm.launch is None, 5.0)
    a.fly(10.0)
    a.call("land", fm.land, a.t)
    a.fly_until(disarmed, 80.0)


def flight_trajectory(lines: list[str]) -> None:
    """The airborne TRAJECTORY scenario, HOLD and back, LAND."""
    fm = FlightManager(FlightConfig(), trajectory=Hover((1.0, 1.0, -10.0), 0.3),
                       airborne_start=True)
    a = Pilot("trajectory", fm, lines, p0=(0.0, 0.0, -10.0))
    a.fly(2.0)
    a.call("set_mode", fm.set_mode, Mode.HOLD, a.t)
    a.fly(2.0)
    a.call("set_mode", fm.set_mode, Mode.TRAJECTORY, a.t)
    a.call("set_mode", fm.set_mode, Mode.LAUNCH, a.t)
    a.fly(1.0)
    a.call("land", fm.land, a.t)
    a.fly_until(disarmed, 40.0)
    a.call("set_mode", fm.set_mode, Mode.TRAJECTORY, a.t)
    a.call("disarm", fm.disarm, a.t, force=True)
    a.call("land", fm.land, a.t)


FLIGHTS = (flight_offboard, flight_mission, flight_rtl, flight_failsafes, flight_fence_areas,
           flight_launch, flight_trajectory)


def record() -> list[str]:
    """The whole record, one line per step, event and request."""
    lines: list[str] = []
    for flight in FLIGHTS:
        flight(lines)
    return lines


def digest(lines: list[str]) -> str:
    """sha256 of the record's lines (each ended by a newline)."""
    h = hashlib.sha256()
    for line in lines:
        h.update(line.encode() + b"\n")
    return h.hexdigest()


def compact(lines: list[str]) -> list[str]:
    """What the fixture keeps of a record: every request and event line as it is, every
    ``SAMPLE``-th step line, after every ``CHUNK`` steps an ``H`` line with the sha256 (16 hex
    digits) of all lines since the previous one, and last a ``D`` line with the whole record's
    sha256. A change anywhere changes a hash; the first changed ``H`` line says within which
    ``CHUNK`` steps."""
    out, h, n = [], hashlib.sha256(), 0
    for line in lines:
        h.update(line.encode() + b"\n")
        if line[0] != "S":
            out.append(line)
            continue
        n += 1
        if n % SAMPLE == 0:
            out.append(line)
        if n % CHUNK == 0:
            out.append(f"H {n} {h.hexdigest()[:16]}")
            h = hashlib.sha256()
    out.append(f"H {n} {h.hexdigest()[:16]}")
    out.append(f"D {n} {digest(lines)}")
    return out


def read_golden() -> list[str]:
    return lzma.decompress(GOLDEN.read_bytes()).decode().splitlines()


def main() -> None:
    kept = compact(record())
    GOLDEN.write_bytes(lzma.compress(("\n".join(kept) + "\n").encode(),
                                     preset=9 | lzma.PRESET_EXTREME))
    print(f"{GOLDEN}: {kept[-1]}, {GOLDEN.stat().st_size} bytes")


if __name__ == "__main__":
    main()
