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
from glmav.mav import hil
from glmav.mav.codec import Frame
from glmav.params import VehicleParams
from glmav.signals import ActuatorCommand
from sitl.launch import deploy_requested
from sitl.runtime import SensorStep

SENSOR_FIELDS = hil.FIELDS_ACCEL | hil.FIELDS_GYRO | hil.FIELDS_MAG | hil.FIELDS_BARO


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

    def _next_seq(self) -> int:
        s = self._seq
        self._seq = (s + 1) & 0xFF
        return s

    def sensor_frames(self, s: SensorStep) -> bytes:
        """The frames of one step, in the order the autopilot expects them."""
        m, t, sysid = s.measured, s.t_s, self.sysid
        state = hil.encode_hil_state_si(t, m.p_ned_m, m.v_ned_m_s, quat_from_euler(m.eta_rad),
                                        m.omega_frd_rad_s, s.specific_force_frd_m_s2, self.home,
                                        self._next_seq(), sysid)
        gps = b""
        fix = s.gps
        if fix is not None:  # 10 Hz: the message-tuple route
            gps = hil.encode_hil_gps(
                hil.hil_gps_from_fix(t, fix.lat_rad, fix.lon_rad, fix.alt_m, fix.vel_ned_m_s,
                                     fix.eph_m, fix.epv_m, fix.fix_type, fix.satellites_visible),
                self._next_seq(), sysid)
        imu, baro = s.imu, s.baro
        sensor = hil.encode_hil_sensor_si(t, imu.accel_frd_m_s2, imu.gyro_frd_rad_s,
                                          s.mag.field_frd_gauss, baro.pressure_hPa, 0.0,
                                          baro.pressure_altitude_m, baro.temperature_degC,
                                          SENSOR_FIELDS, self._next_seq(), sysid)
        return state + gps + sensor

    def actuator_command(self, frames: Iterable[Frame],
                         want_usec: int | None = None) -> ActuatorCommand | None:
        """The command of the last HIL_ACTUATOR_CONTROLS in ``frames`` that echoes
        ``want_usec`` (any when None), or None when none does; other frames are ignored."""
        cmd = None
        for f in frames:
            if f.msgid != hil.MSG_ID_HIL_ACTUATOR_CONTROLS:
                continue
            try:
                msg = hil.decode_hil_actuator_controls(f.payload)
            except hil.HilDecodeError:
                self.bad_actuator_frames += 1
                continue
            if want_usec is None or msg.time_usec == want_usec:
                cmd, clipped = hil.actuators_from_controls_checked(msg.controls, self.vehicle)
                if clipped:
                    self.actuator_clips += 1
                self.deploy = self.deploy or deploy_requested(msg.controls)
        return cmd
