"""The simulator core: one vehicle's state, time, disturbance sources and sensor synthesis.

No sockets, no wall clock: the server (``sitl.server``) moves the bytes; this class turns a
step index into sensor frames and actuator frames into the next state, deterministically for a
given scenario seed. The in-process closed loop (``gcs_tools.launch.paper``) drives the same class.

Random streams: the scenario seed is split with ``numpy.random.SeedSequence.spawn`` into three
independent generators: the wind field (drawn once at start), the measurement noise of the
paper's setting (p, v, eta, omega) and the HIL sensor noise (IMU, baro, mag, GPS). Keeping them
apart means the controller sees the same measurement noise whether or not HIL sensors are made.

What the autopilot measures: HIL_STATE_QUATERNION carries the *measured* state of paper §3.3
(p, v, eta, omega with the scenario's measurement noise), as PX4 takes HIL_STATE_QUATERNION as
its state estimate in HIL mode. Ground truth stays in ``SimCore.x`` (and ``truth()``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from glmav.frames import euler_from_quat, quat_from_euler
from glmav.mav import hil
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement
from sitl import ground, sensors
from sitl.model import (
    Environment,
    ModelConstants,
    hover_command,
    initial_state,
    model_constants,
    specific_force_frd,
)
from sitl.scenario import Scenario, build_sources

DEFAULT_DT_S = 0.001
SENSOR_FIELDS = hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_MAG | hil.FIELDS_BARO


class Truth(NamedTuple):
    t_s: float
    p_ned_m: tuple[float, float, float]
    v_ned_m_s: tuple[float, float, float]
    eta_rad: tuple[float, float, float]
    omega_frd_rad_s: tuple[float, float, float]
    rotors_rad_s: tuple[float, float]
    on_ground: bool


def stopped_command() -> ActuatorCommand:
    return ActuatorCommand(0.0, 0.0, 0.0, 0.0)


class SimCore:
    """Deterministic single-vehicle simulator (see module doc)."""

    def __init__(self, scenario: Scenario, vehicle: VehicleParams, *, dt_s: float = DEFAULT_DT_S,
                 sysid: int = 1, gps_rate_hz: float = 10.0, sensor_rate_hz: float | None = None,
                 ground_z: float = 0.0):
        self.scenario = scenario
        self.vehicle = vehicle
        self.c: ModelConstants = model_constants(vehicle)
        self.dt_s = dt_s
        self.sysid = sysid
        self.ground_z = ground_z
        self.home = scenario.home.geodetic_rad()
        seeds = np.random.SeedSequence(scenario.seed).spawn(3)
        rng_wind, self.rng_meas, self.rng_sensors = (np.random.default_rng(s) for s in seeds)
        self.sources = build_sources(scenario, rng_wind)
        ini = scenario.initial
        airborne = ini.mode == "airborne"
        self.x = initial_state(ini.position_ned_m, ini.velocity_ned_m_s, ini.euler_rad,
                               ini.omega_frd_rad_s, self.c, hover_rotors=airborne)
        if not airborne:
            self.x = ground.resting_state(self.x, ground_z)
        self.on_ground = not airborne
        self.u = hover_command(self.c) if airborne else stopped_command()
        self.k = 0
        steps_per_s = 1.0 / dt_s
        self._gps_every = max(1, round(steps_per_s / gps_rate_hz))
        self._sensor_every = 1 if sensor_rate_hz is None else max(1, round(steps_per_s
                                                                          / sensor_rate_hz))
        self._seq = 0
        self.actuator_clips = 0
        self._env_k = -1
        self._env = Environment()

    # --- time and truth ------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self.k * self.dt_s

    @property
    def time_usec(self) -> int:
        return round(self.k * self.dt_s * 1e6)

    def truth(self) -> Truth:
        x = self.x
        q = x[6:10]
        eta = euler_from_quat(q)
        return Truth(self.t_s, (x[0], x[1], x[2]), (x[3], x[4], x[5]), eta,
                     (x[10], x[11], x[12]), (x[13], x[14]), self.on_ground)

    def environment(self) -> Environment:
        """Loads and wind at the current step, held over it (evaluated once per step)."""
        if self._env_k != self.k:
            t, x = self.t_s, self.x
            f, m = self.sources.loads.force_moment(t)
            w = self.sources.wind.wind_ned(t, (x[0], x[1], x[2]))
            self._env, self._env_k = Environment(tuple(f), tuple(m), tuple(w)), self.k
        return self._env

    # --- what the autopilot sees ----------------------------------------------------------------
    def measurement(self) -> Measurement:
        """The paper's measured outputs at the current step, with the scenario's noise."""
        tr = self.truth()
        clean = Measurement(tr.t_s, tr.p_ned_m, tr.v_ned_m_s, tr.eta_rad, tr.omega_frd_rad_s)
        return self.sources.noise.corrupt(clean, self.rng_meas)

    def _next_seq(self) -> int:
        s = self._seq
        self._seq = (s + 1) & 0xFF
        return s

    def sensor_frames(self) -> bytes:
        """The frames of the current step: HIL_STATE_QUATERNION (measured state), HIL_GPS (at
        its rate) and, last, HIL_SENSOR, which the autopilot answers."""
        env = self.environment()
        x, t = self.x, self.t_s
        meas = self.measurement()
        f_sp = specific_force_frd(x, self.u, self.c, env, self.on_ground)
        q_meas = quat_from_euler(meas.eta_rad)
        state = hil.hil_state_from_truth(t, meas.p_ned_m, meas.v_ned_m_s, q_meas,
                                         meas.omega_frd_rad_s, f_sp, self.home)
        out = [hil.encode_hil_state_quaternion(state, self._next_seq(), self.sysid)]
        noise = self.scenario.sensors
        if self.k % self._gps_every == 0:
            fix = sensors.gps_fix(x[0:3], x[3:6], self.home, self.rng_sensors, noise)
            out.append(hil.encode_hil_gps(
                hil.hil_gps_from_fix(t, fix.lat_rad, fix.lon_rad, fix.alt_m, fix.vel_ned_m_s,
                                     fix.eph_m, fix.epv_m, fix.fix_type, fix.satellites_visible),
                self._next_seq(), self.sysid))
        imu = sensors.imu_sample(f_sp, x[10:13], self.rng_sensors, noise)
        mag = sensors.magnetometer_sample(x[6:10], self.scenario.home.mag_field_ned_gauss,
                                          self.rng_sensors, noise)
        baro = sensors.barometer_sample(x[2], self.home[2], self.rng_sensors, noise)
        msg = hil.hil_sensor_from_si(t, imu.accel_frd_m_s2, imu.gyro_frd_rad_s,
                                     mag.field_frd_gauss, baro.pressure_hPa, 0.0,
                                     baro.pressure_altitude_m, baro.temperature_degC,
                                     SENSOR_FIELDS)
        out.append(hil.encode_hil_sensor(msg, self._next_seq(), self.sysid))
        return b"".join(out)

    # --- actuators and stepping ------------------------------------------------------------------
    def apply_controls(self, controls) -> ActuatorCommand:
        """Scale HIL_ACTUATOR_CONTROLS.controls by the TRUE vehicle's limits (glmav.mav.hil)."""
        cmd, clipped = hil.actuators_from_controls_checked(controls, self.vehicle)
        if clipped:
            self.actuator_clips += 1
        self.u = cmd
        return cmd

    def step(self) -> None:
        """Advance one step with the held actuator command and environment."""
        res = ground.step(self.t_s, self.x, self.u, self.c, self.environment(), self.dt_s,
                          self.ground_z)
        self.x, self.on_ground = res.x, res.on_ground
        self.k += 1

