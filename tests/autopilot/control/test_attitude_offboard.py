"""SET_ATTITUDE_TARGET flown in OFFBOARD (autopilot.control.attitude) in the closed loop: the full
model (SimCore, ground scenario), the autopilot core (robust preset) and the FlightManager in one
process. Known answers: hover thrust (0.5, PX4 MPC_THR_HOVER) at level attitude holds the
altitude; a 10 deg nose-down pitch at thrust 0.5 / cos(10 deg) accelerates north at
g tan(10 deg) = 1.73 m/s^2 (less the drag) at constant altitude; a 0.5 rad/s yaw-rate setpoint
turns at 0.5 rad/s; a position setpoint afterwards brings back the position law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.commander.config import FlightConfig
from autopilot.commander.modes import FlightManager, Mode
from autopilot.control.attitude import AttitudeTarget
from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.runtime import AutopilotCore
from glmav.frames import quat_from_euler
from glmav.params import load_vehicle
from sitl.runtime import SimCore
from sitl.scenario import load_scenario

pytestmark = pytest.mark.slow
NAN = math.nan
PITCH = math.radians(-10.0)


class Loop:
    def __init__(self):
        vt, vn = load_vehicle(), load_vehicle(nominal=True)
        gains = load_gains("robust")
        self.sim = SimCore(load_scenario("ground"), vt, dt_s=1.0 / gains.rate_hz)
        self.fm = FlightManager(FlightConfig())
        self.ap = AutopilotCore(vn, gains, self.fm, load_flight_plan("ground").home.geodetic_rad())
        self.t_sp = 0.0

    def run(self, seconds, send):
        """Fly ``seconds``, calling send(t) at 20 Hz; rows (t, p, v, eta, omega, saturated)."""
        rows = []
        t_end = self.sim.measurement().t_s + seconds
        while True:
            m = self.sim.measurement()
            if m.t_s >= t_end:
                return rows
            if m.t_s >= self.t_sp:
                send(m.t_s)
                self.t_sp = m.t_s + 0.05
            self.sim.u = self.ap.control(m)
            out = self.ap.output
            rows.append((m.t_s, m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s,
                         out is not None and out.saturation.any))
            self.sim.step()


@pytest.fixture(scope="module")
def flown():
    lp = Loop()
    fm = lp.fm
    lp.run(0.5, lambda t: None)  # on the ground, disarmed: the manager sees measurements
    m = lp.sim.measurement()
    assert fm.offboard_setpoint(m.t_s, (0.0, 0.0, -5.0), None, None, 0.0, None).ok
    assert fm.arm(m.t_s).ok and fm.set_mode(Mode.OFFBOARD, m.t_s).ok
    lp.run(8.0, lambda t: fm.offboard_setpoint(t, (0.0, 0.0, -5.0), None, None, 0.0, None))
    level = (1.0, 0.0, 0.0, 0.0)
    out = {"hover": lp.run(2.0, lambda t: fm.offboard_attitude(
        AttitudeTarget(t, level, (NAN, NAN, NAN), 0.5)))}
    q = quat_from_euler((0.0, PITCH, 0.0))
    out["pitch"] = lp.run(2.0, lambda t: fm.offboard_attitude(
        AttitudeTarget(t, q, (NAN, NAN, NAN), 0.5 / math.cos(PITCH))))
    out["rates"] = lp.run(2.0, lambda t: fm.offboard_attitude(
        AttitudeTarget(t, None, (0.0, 0.0, 0.5), 0.5)))
    p = out["rates"][-1][1]
    out["back"] = lp.run(8.0, lambda t: fm.offboard_setpoint(t, p, None, None, None, None))
    out["mode"] = fm.mode
    return out


def test_hover_thrust_holds_the_altitude(flown):
    rows = flown["hover"]
    vz = np.array([r[2][2] for r in rows])
    assert np.abs(vz).max() < 0.1
    eta = np.array([r[3] for r in rows])
    assert np.abs(eta[:, :2]).max() < math.radians(1.0)


def test_pitch_setpoint_accelerates_north(flown):
    rows = flown["pitch"]
    t = np.array([r[0] for r in rows])
    v = np.array([r[2] for r in rows])
    eta = np.array([r[3] for r in rows])
    late = t - t[0] > 1.0
    assert_allclose(eta[late, 1], PITCH, atol=math.radians(0.5))
    acc = np.polyfit(t[late], v[late, 0], 1)[0]
    g_tan = 9.81 * math.tan(-PITCH)
    assert 0.8 * g_tan < acc <= g_tan * 1.02, acc  # the drag takes a little
    assert np.abs(v[:, 2]).max() < 0.3
    assert not any(r[5] for r in rows)


def test_yaw_rate_setpoint(flown):
    rows = flown["rates"]
    t = np.array([r[0] for r in rows])
    w = np.array([r[4] for r in rows])
    late = t - t[0] > 0.5
    assert_allclose(w[late, 2], 0.5, atol=0.02)
    assert np.abs(w[late, :2]).max() < 0.05


def test_a_position_setpoint_brings_back_the_position_law(flown):
    rows = flown["back"]
    assert flown["mode"] == Mode.OFFBOARD
    v = np.array([r[2] for r in rows[-500:]])
    assert np.linalg.norm(v, axis=1).max() < 0.05
