"""The simulator's end of the sim link on the wire: PX4's ``simulator_mavlink`` frames.

Out, per step (:meth:`SimWire.sensor_frames` of a ``sitl.runtime.SensorStep``):
HIL_STATE_QUATERNION (the measured state), HIL_GPS (when the step has a fix) and, last,
HIL_SENSOR, which the autopilot answers. In (:meth:`SimWire.actuator_command`):
HIL_ACTUATOR_CONTROLS, ``controls[0:4]`` scaled by the TRUE vehicle's limits
(``glmav.mav.hil``), and ``controls[4]``, the launch world's deployment channel
(``sitl.launch.deploy_requested``, latched in :attr:`SimWire.deploy`). The only module of
``sitl`` that knows MAVLink: ``sitl.runtime`` is the world in SI units, ``sitl.server`` the
sockets and the lockstep.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from glmav import jit
from glmav.frames import quat_from_euler
from glmav.mav import hil, hil_fast, hil_kernel
from glmav.mav.codec import Frame, StreamParser
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand
from sitl import model_kernel, wire_kernel
from sitl.launch import DEPLOY_THRESHOLD, deploy_requested
from sitl.model import model_constants
from sitl.runtime import SensorStep, SimCore

SENSOR_FIELDS = hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_MAG | hil.FIELDS_BARO
_MSG_ID_ACTUATORS = hil.MSG_ID_HIL_ACTUATOR_CONTROLS
_decode_actuators = hil.decode_hil_actuator_controls
_encode_state, _encode_sensor = hil_fast.encode_hil_state_si, hil_fast.encode_hil_sensor_si
_actuators_checked = hil.actuators_from_controls_checked
_new = tuple.__new__


class SimWire:
    """Encoder of one simulator's sensor frames (its sequence numbers, its sysid) and decoder of
    the actuator replies for ``vehicle`` (the true one). ``home``: (lat rad, lon rad, alt m).

    ``kernel="auto" | "compiled" | "reference"`` (``glmav.jit.choose``): the form of
    :meth:`step_frames`, ``sitl.wire_kernel``'s one compiled call per step or the Python route
    ``sensor_frames(core.sensors())`` (the same bytes and draws)."""

    def __init__(self, vehicle: VehicleParams, home, *, sysid: int = 1, kernel: str = "auto"):
        self.vehicle = vehicle
        self.home = home
        self.sysid = sysid
        plain = all(type(c) is float for c in home)
        self.kernel = jit.choose(kernel, why_not=None if plain else "its home is not plain floats")
        self._seq = 0
        self._out = np.zeros(2 * hil_kernel.MAX_FRAME, np.uint8)
        self._core: SimCore | None = None  # the core whose parameters _p holds
        self._p = np.zeros(0)
        self._env = self._env_args = None  # the last Environment and its kernel arguments
        self._limits = (float(vehicle.omega1_max_rad_s), float(vehicle.omega2_max_rad_s),
                        float(vehicle.delta_max_rad))  # one compiled specialisation
        if self.kernel == "compiled":  # numba loads or compiles now, not in a lockstep step
            wire_kernel.load(model_kernel.constants(model_constants(vehicle)))
            self._ans_vals, self._ans_times = hil_kernel.load_answers()
        self.actuator_clips = 0  # applied actuator messages with a channel out of range
        self.bad_actuator_frames = 0  # HIL_ACTUATOR_CONTROLS frames that do not decode
        self.deploy = False  # an applied message asked for the deployment (controls[4] > 0.5)

    def sensor_frames(self, s: SensorStep) -> bytes:
        """The frames of one step, in the order the autopilot expects them."""
        t, m, f_sp, fix, imu, mag, baro = s
        _, p, v, eta, omega = m
        seq, sysid = self._seq, self.sysid  # one sequence counter over the frames, in order
        state = _encode_state(t, p, v, quat_from_euler(eta), omega, f_sp, self.home, seq, sysid)
        seq = (seq + 1) & 0xFF
        gps = b""
        if fix is not None:  # 10 Hz: the message-tuple route
            gps = hil.encode_hil_gps(
                hil.hil_gps_from_fix(t, fix.lat_rad, fix.lon_rad, fix.alt_m, fix.vel_ned_m_s,
                                     fix.eph_m, fix.epv_m, fix.fix_type, fix.satellites_visible),
                seq, sysid)
            seq = (seq + 1) & 0xFF
        accel, gyro = imu
        pressure_hPa, pressure_alt_m, temperature_degC = baro
        sensor = _encode_sensor(t, accel, gyro, mag[0], pressure_hPa, 0.0, pressure_alt_m,
                                temperature_degC, SENSOR_FIELDS, seq, sysid)
        self._seq = (seq + 1) & 0xFF
        return state + gps + sensor

    def step_frames(self, core: SimCore) -> bytes:
        """The frames of ``core``'s current step: ``sensor_frames(core.sensors())``, in one
        compiled call (``sitl.wire_kernel``) where it covers the step: not the GPS fix's, not
        a launch world's (those, and the ``reference`` form, take the Python route)."""
        if (self.kernel == "reference" or core.kernel == "reference" or core.launch is not None
                or core.k % core._gps_every == 0 or core.x.__class__ is not tuple):
            return self.sensor_frames(core.sensors())
        p = self.kernel_params(core)
        env = core.environment()
        if env is not self._env:
            self._env, self._env_args = env, model_kernel._env(env)
        m_ext, f_ext, has_f, wind, has_w = self._env_args
        n_meas = 12 if p[0] != 0.0 else 0
        zm, im = core.rng_meas.window(n_meas)
        zs, iz = core.rng_sensors.window(10)
        o1, o2, dx, dy = core.u
        seq = self._seq
        out = self._out
        n = wire_kernel.step_frames(core.x, float(o1), float(o2), float(dx),
                                    float(dy), m_ext, f_ext, has_f, wind, has_w,
                                    bool(core.on_ground), core.k * core.dt_s, zm, im, zs, iz, p,
                                    seq, self.sysid, out)
        if n < 0:  # the reference raises here (or takes its own route): let it
            return self.sensor_frames(core.sensors())
        core.rng_meas.skip(n_meas)
        core.rng_sensors.skip(10)
        self._seq = (seq + 2) & 0xFF
        return out[:n].tobytes()

    def kernel_params(self, core: SimCore) -> np.ndarray:
        """``sitl.wire_kernel.params`` of ``core`` (its noise, sensors and model constants)
        and this wire's home: the compiled step frames' parameter array, built once a core."""
        if core is not self._core:
            self._p = wire_kernel.params(core.sources.noise, core._suite, self.home,
                                         SENSOR_FIELDS, core.c.kernel)
            self._core = core
        return self._p

    def end_frame(self) -> bytes:
        """The notice that the scenario has ended (glmav.mav.hil.encode_sim_ended), sent just
        before the simulator closes the link."""
        seq, self._seq = self._seq, (self._seq + 1) & 0xFF
        return hil.encode_sim_ended(seq, self.sysid)

    def answer(self, parser: StreamParser, data: bytes,
               want_usec: int | None = None) -> tuple[int, ActuatorCommand | None]:
        """``frames = parser.feed(data)`` and ``actuator_command(frames, want_usec)``: (the
        number of frames, the command), the same counters, deployment latch and parser, with
        the scan and the decoding of HIL_ACTUATOR_CONTROLS in one compiled call
        (``glmav.mav.hil_kernel.answers``, ``StreamParser.feed_rows``) where it covers them."""
        if not data and not parser.buffered:  # nothing came: no frame, nothing to count
            return 0, None
        rows = None
        if self.kernel == "compiled":
            vals, times = self._ans_vals, self._ans_times
            rows = parser.feed_rows(data, hil_kernel.answers, self._limits, vals, times)
        if rows is None:
            frames = parser.feed(data)
            return len(frames), self.actuator_command(frames, want_usec)
        cmd = None
        decoded = vals[:len(rows)].tolist()  # one conversion for all rows
        for i, (msgid, sysid, compid, seq, a, b) in enumerate(rows):
            if msgid != _MSG_ID_ACTUATORS:
                continue
            v = decoded[i]
            if v[0] != 1.0:  # the Python decoder: its command, or its rejection
                got = self.actuator_command([_new(Frame, (msgid, sysid, compid, seq, data[a:b]))],
                                            want_usec)
                if got is not None:
                    cmd = got
                continue
            if want_usec is None or int(times[i]) == want_usec:
                cmd = _new(ActuatorCommand, (v[2], v[3], v[4], v[5]))
                if v[6]:
                    self.actuator_clips += 1
                if not self.deploy:
                    self.deploy = v[7] > DEPLOY_THRESHOLD
        return len(rows), cmd

    def actuator_command(self, frames: Iterable[Frame],
                         want_usec: int | None = None) -> ActuatorCommand | None:
        """The command of the last HIL_ACTUATOR_CONTROLS in ``frames`` that echoes
        ``want_usec`` (any when None), or None when none does; other frames are ignored."""
        cmd = None
        for f in frames:
            if f.msgid != _MSG_ID_ACTUATORS:
                continue
            try:
                msg = _decode_actuators(f.payload)
            except hil.HilDecodeError:
                self.bad_actuator_frames += 1
                continue
            if want_usec is None or msg.time_usec == want_usec:
                controls = msg.controls
                cmd, clipped = _actuators_checked(controls, self.vehicle)
                if clipped:
                    self.actuator_clips += 1
                if not self.deploy:
                    self.deploy = deploy_requested(controls)
        return cmd
