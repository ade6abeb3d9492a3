"""A real client: MAVSDK (the native ``mavsdk`` package, 4.x) against glmav-sitl + glmav-autopilot
on a free vehicle instance (tests/e2e_vehicle.pick_instance; MAVSDK listens where the autopilot
sends script telemetry, udpin://127.0.0.1:14540+K). Action (arm, takeoff, goto_location, land,
return to launch), Offboard (position, velocity, position + velocity NED, attitude + thrust),
Param (get / set), Telemetry (position, flight mode, in-air, armed).

Every wait is in vehicle time: a pymavlink observer on the ground-station port (14550+K) reads
the vehicle's boot time from its telemetry, so a loaded machine running the simulation slower
only makes the test take longer (wall timeouts are generous safety nets).
"""

from __future__ import annotations

import math
import threading
import time

import pytest

mavsdk = pytest.importorskip("mavsdk")

from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import (  # noqa: E402
    Attitude,
    Offboard,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.param import Param  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from tests.e2e_vehicle import _lock, _used, pick_instance  # noqa: E402
from tests.procs import Proc, free_port  # noqa: E402

pytestmark = pytest.mark.processes
WALL_S = 240.0  # safety net per wait; the waits themselves are in vehicle time


class Clock:
    """The vehicle's boot time, read on the ground-station port by a pymavlink observer."""

    def __init__(self, port: int) -> None:
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254)
        self.t = 0.0
        self.ned = (math.nan, math.nan, math.nan)
        self._stop = False
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop:
            m = self.mav.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
            if m is not None:
                self.t = m.time_boot_ms * 1e-3
                self.ned = (m.x, m.y, m.z)

    def close(self) -> None:
        self._stop = True
        self._th.join(2.0)
        self.mav.close()


class Rig:
    """sitl + autopilot processes, a MAVSDK system on the script link, a vehicle clock."""

    def __init__(self) -> None:
        self.k = pick_instance()
        sim_port = free_port()
        self.sim = Proc("sitl.server", "--scenario", "ground", "--port", str(sim_port))
        self.ap = Proc("autopilot.server", "--scenario", "ground", "--preset", "robust",
                       "--sim-port", str(sim_port), "--instance", str(self.k))
        self.clock = Clock(14550 + self.k)
        cfg = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        self.sdk = mavsdk.Mavsdk(cfg)
        res = self.sdk.add_any_connection(f"udpin://127.0.0.1:{14540 + self.k}")
        assert res == mavsdk.ConnectionResult.SUCCESS, res
        self.system = self.sdk.first_autopilot(60.0)
        assert self.system is not None, self.logs()
        self.action = Action(self.system)
        self.offboard = Offboard(self.system)
        self.param = Param(self.system)
        self.telemetry = Telemetry(self.system)

    def logs(self) -> str:
        return "\n--- autopilot:\n" + self.ap.text()[-3000:] + "\n--- sitl:\n" \
            + self.sim.text()[-1500:]

    def close(self) -> None:
        for obj in (self.action, self.offboard, self.param, self.telemetry, self.system):
            obj.destroy()
        self.sdk.destroy()
        self.clock.close()
        for p in (self.ap, self.sim):
            p.terminate()
        with _lock:
            _used.discard(self.k)

    def until(self, pred, vehicle_s: float, what: str):
        """Poll ``pred`` until it is truthy; fail after ``vehicle_s`` of vehicle time."""
        t0 = self.clock.t
        end = time.monotonic() + WALL_S
        while True:
            got = pred()
            if got:
                return got
            if self.clock.t - t0 > vehicle_s or time.monotonic() > end:
                pytest.fail(f"{what}: not within {vehicle_s} s of vehicle time "
                            f"(at {self.clock.ned}){self.logs()}")
            time.sleep(0.05)

    def settle(self, vehicle_s: float) -> None:
        t0 = self.clock.t
        end = time.monotonic() + WALL_S
        while self.clock.t - t0 < vehicle_s and time.monotonic() < end:
            time.sleep(0.05)

    def ned(self):
        p = self.telemetry.position_velocity_ned().position
        return (p.north_m, p.east_m, p.down_m)


@pytest.fixture(scope="module")
def shared_rig():
    r = Rig()
    try:
        r.until(lambda: r.telemetry.health_all_ok() or r.clock.t > 2.0, 30.0, "telemetry")
        yield r
    finally:
        r.close()


# The parameters a test here may change, at the autopilot's defaults (FlightConfig)
DEFAULTS = {"TAKEOFF_ALT_M": 2.5, "RTL_RETURN_ALT_M": 60.0}


@pytest.fixture
def rig(shared_rig):
    """The module's vehicle, handed back on the ground, disarmed and with DEFAULTS after each
    test, so that every test passes alone and in any order (each sets what it needs)."""
    yield shared_rig
    r = shared_rig
    if r.telemetry.armed():
        r.action.land()
        r.until(lambda: not r.telemetry.armed(), 60.0, "teardown: landed and disarmed")
    for name, value in DEFAULTS.items():
        r.param.set_param_float(name, value)
        assert r.param.get_param_float(name) == pytest.approx(value), name


def near(a, b, tol):
    return math.dist(a, b) < tol


def test_telemetry_on_the_ground(rig):
    rig.until(lambda: rig.clock.t > 1.0, 30.0, "vehicle clock")
    assert rig.telemetry.armed() is False
    assert rig.telemetry.in_air() is False
    assert rig.telemetry.flight_mode() == FlightMode.HOLD
    pos = rig.telemetry.position()
    assert abs(pos.relative_altitude_m) < 0.2 and abs(pos.absolute_altitude_m - 488.0) < 0.3


def test_param_get_set(rig):
    assert rig.param.get_param_float("TAKEOFF_ALT_M") == pytest.approx(2.5)
    assert rig.action.get_takeoff_altitude() == pytest.approx(2.5)  # reads MIS_TAKEOFF_ALT
    rig.param.set_param_float("TAKEOFF_ALT_M", 3.5)
    assert rig.param.get_param_float("TAKEOFF_ALT_M") == pytest.approx(3.5)
    assert rig.param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(3.5)
    # MAVSDK's Action setters write PX4's names, aliases of TAKEOFF_ALT_M / RTL_RETURN_ALT_M
    rig.action.set_takeoff_altitude(3.0)
    assert rig.param.get_param_float("TAKEOFF_ALT_M") == pytest.approx(3.0)
    assert rig.action.get_takeoff_altitude() == pytest.approx(3.0)
    rig.action.set_return_to_launch_altitude(6.0)
    assert rig.param.get_param_float("RTL_RETURN_ALT_M") == pytest.approx(6.0)
    assert rig.action.get_return_to_launch_altitude() == pytest.approx(6.0)
    with pytest.raises(mavsdk.MavsdkError):
        rig.param.set_param_float("NO_SUCH_PARAM", 1.0)


def test_arm_takeoff_goto_land(rig):
    rig.action.set_takeoff_altitude(3.0)
    n0, e0, _ = rig.ned()  # where the vehicle stands (an earlier test may have moved it)
    rig.action.arm()
    rig.until(rig.telemetry.armed, 5.0, "armed")
    rig.action.takeoff()  # NaN altitude: set_takeoff_altitude's 3 m above the ground
    rig.until(rig.telemetry.in_air, 10.0, "in air")
    rig.until(lambda: near(rig.ned(), (n0, e0, -3.0), 0.1), 15.0, "takeoff altitude")
    rig.until(lambda: rig.telemetry.flight_mode() == FlightMode.HOLD, 5.0, "hold")
    here = rig.telemetry.position()
    nh, eh, _ = rig.ned()
    # 3 m north and 1 m above where it holds (within 0.1 m of 3 m, still settling): 1 deg
    # latitude = 111.2 km near 47 deg
    lat = here.latitude_deg + 3.0 / 111_195.0
    rig.action.goto_location(lat, here.longitude_deg, here.absolute_altitude_m + 1.0, 0.0)
    goal = (nh + 3.0, eh, -(here.relative_altitude_m + 1.0))
    rig.until(lambda: near(rig.ned(), goal, 0.1), 15.0, "goto_location")
    rig.action.land()
    rig.until(lambda: rig.telemetry.flight_mode() == FlightMode.LAND, 5.0, "land mode")
    rig.until(lambda: not rig.telemetry.armed(), 30.0, "landed and disarmed")
    assert rig.telemetry.in_air() is False


def test_offboard_position_velocity_and_return_to_launch(rig):
    rig.action.set_takeoff_altitude(3.0)
    rig.action.set_return_to_launch_altitude(6.0)
    n0, e0, _ = rig.ned()  # where the vehicle stands (an earlier test may have moved it)
    rig.action.arm()
    rig.action.takeoff()
    rig.until(lambda: near(rig.ned(), (n0, e0, -3.0), 0.1), 20.0, "takeoff")
    rig.offboard.set_position_ned(PositionNedYaw(n0, e0, -3.0, 0.0))
    rig.offboard.start()
    rig.until(lambda: rig.telemetry.flight_mode() == FlightMode.OFFBOARD, 5.0, "offboard")
    # a 2 m step: within 10 cm in 3 s of vehicle time (+0.5 s for telemetry and the stream)
    rig.offboard.set_position_ned(PositionNedYaw(n0 + 2.0, e0, -3.0, 0.0))
    rig.until(lambda: near(rig.ned(), (n0 + 2.0, e0, -3.0), 0.1), 3.5, "2 m position step")
    rig.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.5, 0.0, 0.0))
    rig.settle(4.0)
    v = rig.telemetry.position_velocity_ned().velocity
    assert (v.north_m_s, v.east_m_s, v.down_m_s) == pytest.approx((0.0, 0.5, 0.0), abs=0.1)
    rig.offboard.set_position_velocity_ned(PositionNedYaw(n0 + 2.0, e0 + 4.0, -3.0, 0.0),
                                           VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    rig.until(lambda: near(rig.ned(), (n0 + 2.0, e0 + 4.0, -3.0), 0.1), 8.0,
              "position + velocity")
    # attitude + thrust (SET_ATTITUDE_TARGET): level at PX4's hover thrust holds the altitude
    rig.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
    rig.settle(2.0)
    assert abs(rig.ned()[2] + 3.0) < 0.3
    assert rig.telemetry.flight_mode() == FlightMode.OFFBOARD
    rig.action.return_to_launch()
    rig.until(lambda: rig.telemetry.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 5.0, "RTL")
    rig.until(lambda: rig.ned()[2] < -5.5, 10.0, "RTL climb to set_return_to_launch_altitude's")
    rig.until(lambda: not rig.telemetry.armed(), 60.0, "RTL landed and disarmed")
    n, e, _ = rig.ned()
    assert math.hypot(n, e) < 0.2  # home: the local origin, wherever the flight started
