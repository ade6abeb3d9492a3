"""The simulator core: one vehicle's state, time, disturbance sources and sensor synthesis.

Pure world: no sockets, no wall clock, no MAVLink. This class turns a step index into the
step's sensor readings in SI units (:meth:`SimCore.sensors`) and an actuator command into the
next state, deterministically for a given scenario seed. Everything of the wire (encoding the
sensor frames, decoding HIL_ACTUATOR_CONTROLS) is ``sitl.wire``; the server (``sitl.server``)
moves the bytes. The in-process closed loop (``experiments.paper``) drives the same classes.

Random streams: the scenario seed is split with ``numpy.random.SeedSequence.spawn`` into three
independent generators: the wind field (drawn once at start), the measurement noise of the
paper's setting (p, v, eta, omega) and the HIL sensor noise (IMU, baro, mag, GPS). Keeping them
apart means the controller sees the same measurement noise whether or not HIL sensors are made.

What the autopilot measures: HIL_STATE_QUATERNION carries the *measured* state of paper §3.3
(p, v, eta, omega with the scenario's measurement noise), as PX4 takes HIL_STATE_QUATERNION as
its state estimate in HIL mode. Ground truth stays in ``SimCore.x`` (and ``truth()``).

``SimCore(..., kernel="auto" | "compiled" | "reference")``: the model step's form
(``sitl.model.forms``; the compiled twin by default, the same floats).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from glmav.frames import euler_from_quat
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand, Measurement
from sitl import ground, model_kernel, sensors
from sitl.launch import Phase
from sitl.launch_sim import LaunchStep
from sitl.model import (
    Environment,
    ModelConstants,
    check_step_size,
    forms,
    hover_command,
    initial_state,
    load_kernels,
    model_constants,
    specific_force_frd,
)
from sitl.scenario import Scenario, build_sources

DEFAULT_DT_S = 0.001
# NamedTuple from the tuple of its fields, without a call of the generated __new__ (hot path)
_new = tuple.__new__


class Truth(NamedTuple):
    t_s: float
    p_ned_m: tuple[float, float, float]
    v_ned_m_s: tuple[float, float, float]
    eta_rad: tuple[float, float, float]
    omega_frd_rad_s: tuple[float, float, float]
    rotors_rad_s: tuple[float, float]
    on_ground: bool


class SensorStep(NamedTuple):
    """What the simulator's sensors read at one step (SI units; ``sitl.wire`` encodes it)."""

    t_s: float
    measured: Measurement  # the paper's measured outputs (sent as HIL_STATE_QUATERNION)
    specific_force_frd_m_s2: tuple[float, float, float]
    gps: sensors.GpsFix | None  # None between GPS fixes
    imu: sensors.ImuSample
    mag: sensors.MagSample
    baro: sensors.BaroSample


def stopped_command() -> ActuatorCommand:
    return ActuatorCommand(0.0, 0.0, 0.0, 0.0)


class SimCore:
    """Deterministic single-vehicle simulator (see module doc)."""

    def __init__(self, scenario: Scenario, vehicle: VehicleParams, *, dt_s: float = DEFAULT_DT_S,
                 gps_rate_hz: float = 10.0, sensor_rate_hz: float | None = None,
                 ground_z: float = 0.0, kernel: str = "auto"):
        self.scenario = scenario
        #: the model step's form, 'compiled' or 'reference' (sitl.model.forms)
        self.kernel = forms(kernel).kernel
        self.vehicle = vehicle
        self.c: ModelConstants = model_constants(vehicle)
        self.dt_s = dt_s
        self.ground_z = ground_z
        self.home = scenario.home.geodetic_rad()
        seeds = np.random.SeedSequence(scenario.seed).spawn(3)
        rng_wind, rng_meas, rng_sensors = (np.random.default_rng(s) for s in seeds)
        # the noise generators' draws, handed out in order from blocks (the same numbers)
        self.rng_meas = sensors.NormalStream(rng_meas)
        self.rng_sensors = sensors.NormalStream(rng_sensors)
        self.sources = build_sources(scenario, rng_wind)
        # steady sources (time- and position-invariant: their ``steady``) are evaluated once
        loads, wind = self.sources.loads, self.sources.wind
        self._loads_at, self._wind_at = loads.force_moment, wind.wind_ned
        self._corrupt = self.sources.noise.corrupt
        self._steady_loads = (tuple(tuple(v) for v in loads.force_moment(0.0))
                              if loads.steady else None)
        self._steady_wind = tuple(wind.wind_ned(0.0, (0.0, 0.0, 0.0))) if wind.steady else None
        self._steady_env = None
        if self._steady_loads is not None and self._steady_wind is not None:
            self._steady_env = Environment(*self._steady_loads, self._steady_wind)
        self._suite = sensors.SensorSuite(scenario.sensors, self.home,
                                          scenario.home.mag_field_ned_gauss)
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
        self._env_k = -1
        self._env = Environment()
        self._step_env = self._step_env_args = None  # step(): the Environment, its arguments
        # A [launch] scenario flies sitl.launch's phases through its own stepper, chosen here, so
        # the normal step below stays as it is. ``deploy``: controls[4] > 0.5 (sitl.wire).
        self.deploy = False
        self.launch: LaunchStep | None = None
        if scenario.launch is not None:
            self.launch = LaunchStep(scenario.launch, vehicle, self.kernel)
            self.c = self.launch.c  # the deployed vehicle with the launch file's rotor lag
            self.x = self.launch.initial_state()
            self.on_ground = False
            self.u = stopped_command()
            self.step = self._launch_step  # type: ignore[method-assign]
        load_kernels(self.c, self.kernel)  # numba loads or compiles now, not in a lockstep step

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
        """Loads and wind at the current step, held over it (evaluated once per step; a source
        that depends on neither time nor position, once at construction)."""
        k = self.k
        if self._env_k != k:
            env = self._steady_env
            if env is None:
                t, x = k * self.dt_s, self.x
                f, m = self._steady_loads or self._loads_at(t)
                w = self._steady_wind or tuple(self._wind_at(t, (x[0], x[1], x[2])))
                env = _new(Environment, (tuple(f), tuple(m), w))
            self._env, self._env_k = env, k
        return self._env

    # --- what the autopilot sees ----------------------------------------------------------------
    def measurement(self) -> Measurement:
        """The paper's measured outputs at the current step, with the scenario's noise (the
        truth's p, v, eta, omega: the fields of :meth:`truth`)."""
        x = self.x
        clean = _new(Measurement, (self.k * self.dt_s, (x[0], x[1], x[2]), (x[3], x[4], x[5]),
                                   euler_from_quat(x[6:10]), (x[10], x[11], x[12])))
        return self._corrupt(clean, self.rng_meas)

    def sensors(self) -> SensorStep:
        """The sensor readings of the current step: the measured state, a GPS fix (at its
        rate), IMU, magnetometer and barometer, drawn in that order from their generators
        (the last four by ``sensors.SensorSuite``)."""
        env = self.environment()
        x, k = self.x, self.k
        t = k * self.dt_s
        meas = self.measurement()
        f_sp = (specific_force_frd(x, self.u, self.c, env, self.on_ground, self.kernel)
                if self.launch is None
                else self.launch.specific_force(t, x, self.u, env, self.on_ground))
        return _new(SensorStep, (t, meas, f_sp, *self._suite.sample(
            x, f_sp, self.rng_sensors, k % self._gps_every == 0)))

    # --- stepping ------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one step with the held actuator command and environment: ``ground.step``,
        with the compiled model called straight (``sitl.model_kernel.step_outlined``: the same
        call ``sitl.model.compiled_step`` makes, its environment arguments kept while the
        Environment is the same object), then ``ground.contact``."""
        k, x = self.k, self.x
        env = self.environment()
        if self.kernel != "compiled" or x.__class__ is not tuple:
            self.x, self.on_ground = ground.step(k * self.dt_s, x, self.u, self.c, env,
                                                 self.dt_s, self.ground_z, self.kernel)
            self.k = k + 1
            return
        if env is not self._step_env:
            if self._step_env is None:
                check_step_size(self.c, self.dt_s)  # what ground.step checks
            self._step_env, self._step_env_args = env, model_kernel._env(env)
        u = self.u
        o1, o2, dx, dy = u
        xn = model_kernel.step_outlined(x, self.c.kernel, float(o1), float(o2), float(dx),
                                        float(dy), *self._step_env_args, self.dt_s)
        self.x, self.on_ground = ground.contact(x, xn, u, self.c, env, self.ground_z)
        self.k = k + 1

    @property
    def phase(self) -> int:
        """The launch phase (sitl.launch.Phase value; 3 = FLYING, also without a launch)."""
        return int(Phase.FLYING if self.launch is None else self.launch.phase)

    def _launch_step(self) -> None:
        """``step`` of a launch scenario (sitl.launch_sim)."""
        self.x, self.on_ground = self.launch.step(self.t_s, self.x, self.u, self.environment(),
                                                  self.deploy, self.dt_s, self.ground_z)
        self.k += 1

