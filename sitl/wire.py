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

from glmav.frames import quat_from_euler
from glmav.mav import hil, hil_fast
from glmav.mav.codec import Frame
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand
from sitl.launch import deploy_requested
from sitl.runtime import SensorStep

SENSOR_FIELDS = hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_MAG | hil.FIELDS_BARO
_MSG_ID_ACTUATORS = hil.MSG_ID_HIL_ACTUATOR_CONTROLS
_decode_actuators = hil.decode_hil_actuator_controls
_encode_state, _encode_sensor = hil_fast.encode_hil_state_si, hil_fast.encode_hil_sensor_si
_actuators_checked = hil.actuators_from_controls_checked


class SimWire:
    """Encoder of one simulator's sensor frames (its sequence numbers, its sysid) and decoder of
    the actuator replies for ``vehicle`` (the true one). ``home``: (lat rad, lon rad, alt m)."""

    def __init__(self, vehicle: VehicleParams, home, *, sysid: int = 1):
        self.vehicle = vehicle
        self.home = home
        self.sysid = sysid
        self._seq = 0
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

    def end_frame(self) -> bytes:
        """The notice that the scenario has ended (glmav.mav.hil.encode_sim_ended), sent just
        before the simulator closes the link."""
        seq, self._seq = self._seq, (self._seq + 1) & 0xFF
        return hil.encode_sim_ended(seq, self.sysid)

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
