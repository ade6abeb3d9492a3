"""Known flights as PX4-style and ArduPilot-style tlogs, written with pymavlink's own dialects.

One analytic flight (vehicle clock ``t`` in s since boot, 20 Hz), the autopilot's own modes:

==========  ===========  ==========  =====================================================
t [s]       PX4 mode     ArduCopter  reference p_d (NED m); measured p = p_d + offset
==========  ===========  ==========  =====================================================
[1, 2)      POSCTL       STABILIZE   none; on the ground at the origin, disarmed
[2, 8)      AUTO_TAKEOFF GUIDED      (0, 0, -5 (t-2)/6); offset (0, 0, 0.2)
[8, 28)     OFFBOARD     GUIDED      circle R = 10 m, w = 0.2 rad/s, z = -5; offset (0.1, 0, 0)
[28, 34]    AUTO_LAND    LAND        descent to z = 0 at the circle's end; offset (0, 0.05, 0)
==========  ===========  ==========  =====================================================

Armed at 2 s, disarmed at 34 s. STATUSTEXT events at known vehicle times (:data:`EVENTS`): each
is sent right after the position message of that time. The log's wall stamps run four times
faster than the vehicle clock and start at an arbitrary epoch, so any review that times events
by the wall stamps gets them wrong. PX4 sends POSITION_TARGET_LOCAL_NED and ATTITUDE_TARGET
(roll_d = pitch_d = 0 while the vehicle holds roll 0.02 rad); ArduPilot sends
POSITION_TARGET_GLOBAL_INT (relative altitude frame) and NAV_CONTROLLER_OUTPUT in GUIDED only,
SERVO_OUTPUT_RAW PWM, PARAM_VALUE.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common

from gcs_tools.logs.tlog import TlogWriter
from glmav.frames import ned_to_geodetic

RATE_HZ = 20.0
T_START, T_ARM, T_CIRCLE, T_LAND, T_END = 1.0, 2.0, 8.0, 28.0, 34.0
RADIUS_M, OMEGA = 10.0, 0.2
ROLL_RAD = 0.02
HOME = (47.397742, 8.545594, 488.0)  # deg, deg, m AMSL
EVENTS = {2.5: "Takeoff detected", 17.05: "halfway round", 33.0: "Landing detected"}
OFFSETS = {"takeoff": (0.0, 0.0, 0.2), "circle": (0.1, 0.0, 0.0), "land": (0.0, 0.05, 0.0)}
PX4_MODES = {"ground": (3, 0), "takeoff": (4, 2), "circle": (6, 0), "land": (4, 6)}
PX4_NAMES = {"ground": "POSCTL", "takeoff": "AUTO_TAKEOFF", "circle": "OFFBOARD",
             "land": "AUTO_LAND"}
APM_MODES = {"ground": 0, "takeoff": 4, "circle": 4, "land": 9}
APM_NAMES = {"ground": "STABILIZE", "takeoff": "GUIDED", "circle": "GUIDED", "land": "LAND"}
POSITION_YAW = 0x1F8 | (1 << 11)  # type_mask: position and yaw commanded
PARAMS = {"WPNAV_SPEED": 500.0, "ATC_RAT_RLL_P": 0.135}


def phase(t: float) -> str:
    if t < T_ARM:
        return "ground"
    if t < T_CIRCLE:
        return "takeoff"
    if t < T_LAND:
        return "circle"
    return "land"


def reference(t: float) -> tuple[float, float, float] | None:
    """p_d at vehicle time t (None before the takeoff)."""
    ph = phase(t)
    if ph == "ground":
        return None
    if ph == "takeoff":
        return 0.0, 0.0, -5.0 * (t - T_ARM) / (T_CIRCLE - T_ARM)
    tau = min(t, T_LAND) - T_CIRCLE
    x, y = RADIUS_M * math.sin(OMEGA * tau), RADIUS_M * (1.0 - math.cos(OMEGA * tau))
    if ph == "circle":
        return x, y, -5.0
    return x, y, -5.0 + 5.0 * (t - T_LAND) / (T_END - T_LAND)


def measured(t: float) -> tuple[float, float, float]:
    ref = reference(t)
    if ref is None:
        return 0.0, 0.0, 0.0
    off = OFFSETS[phase(t)]
    return tuple(r + o for r, o in zip(ref, off, strict=True))


def times() -> np.ndarray:
    n = int(round((T_END - T_START) * RATE_HZ)) + 1
    return T_START + np.arange(n) / RATE_HZ


def _yaw(t: float) -> float:
    return math.remainder(OMEGA * max(0.0, min(t, T_LAND) - T_CIRCLE), 2 * math.pi)


def _wall_us(t: float) -> int:
    return 1_650_000_000_000_000 + int((t - T_START) * 0.25e6)


def _geo(p) -> tuple[int, int, float]:
    home = (math.radians(HOME[0]), math.radians(HOME[1]), HOME[2])
    lat, lon, alt = ned_to_geodetic(p, home)
    return int(round(math.degrees(lat) * 1e7)), int(round(math.degrees(lon) * 1e7)), alt


def write_flight(path, autopilot: str) -> dict:
    """The flight as a ``"px4"`` or ``"ardupilot"`` tlog at ``path``; returns the truth."""
    px4 = autopilot == "px4"
    mav = (common if px4 else apm).MAVLink(None, srcSystem=1, srcComponent=1)
    d = common if px4 else apm
    ap_id = d.MAV_AUTOPILOT_PX4 if px4 else d.MAV_AUTOPILOT_ARDUPILOTMEGA
    pending = dict(EVENTS)
    last_hb = None
    with TlogWriter(path) as w:
        def send(msg, t):
            w.write(msg.pack(mav), _wall_us(t))

        if not px4:
            send(mav.statustext_encode(6, b"ArduCopter V4.5.1 (deadbeef)"), T_START)
            for k, (name, value) in enumerate(PARAMS.items()):
                send(mav.param_value_encode(name.encode(), value, 9, len(PARAMS), k), T_START)
        for t in times():
            ms = int(round(t * 1e3))
            ph = phase(t)
            p = measured(t)
            ref = reference(t)
            yaw = _yaw(t)
            send(mav.local_position_ned_encode(ms, *p, 0.0, 0.0, 0.0), t)
            send(mav.attitude_encode(ms, ROLL_RAD, 0.0, yaw, 0.0, 0.0, 0.0), t)
            lat, lon, alt = _geo(p)
            send(mav.global_position_int_encode(ms, lat, lon, int(round(alt * 1e3)),
                                                int(round(-p[2] * 1e3)), 0, 0, 0, 0), t)
            armed = T_ARM <= t < T_END
            state = (ph, armed)
            if state != last_hb or abs(t - round(t)) < 1e-9:
                base = d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    d.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
                if px4:
                    main, sub = PX4_MODES[ph]
                    custom = (main << 16) | (sub << 24)
                else:
                    custom = APM_MODES[ph]
                send(mav.heartbeat_encode(d.MAV_TYPE_QUADROTOR, ap_id, base, custom,
                                          d.MAV_STATE_ACTIVE if armed else d.MAV_STATE_STANDBY),
                     t)
                last_hb = state
            if px4 and ref is not None:
                send(mav.position_target_local_ned_encode(ms, d.MAV_FRAME_LOCAL_NED, POSITION_YAW,
                                                          *ref, 0, 0, 0, 0, 0, 0, yaw, 0), t)
                q = _quat(0.0, 0.0, yaw)
                send(mav.attitude_target_encode(ms, 0b0000_0111, q, 0, 0, 0, 0.5), t)
            if not px4 and ref is not None and APM_NAMES[ph] == "GUIDED":
                rl, ro, _ = _geo(ref)
                send(mav.position_target_global_int_encode(
                    ms, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_YAW,
                    rl, ro, -ref[2], 0, 0, 0, 0, 0, 0, yaw, 0), t)
                off = OFFSETS[ph]
                send(mav.nav_controller_output_encode(0.0, 0.0, 0, 0, 0, off[2], 0.0, off[0]), t)
            if not px4 and int(round(t * RATE_HZ)) % 2 == 0:
                pwm = [1500 if armed else 1000] * 4 + [0] * 4
                send(mav.servo_output_raw_encode(ms * 1000, 0, *pwm), t)
            if int(round(t * RATE_HZ)) % 20 == 0:
                send(mav.gps_raw_int_encode(ms * 1000, 3, lat, lon, int(alt * 1e3), 80, 120, 0,
                                            0, 12), t)
                send(mav.sys_status_encode(0, 0, 0, 300, 16000 - int(10 * t), 1200, 90, 0, 0, 0,
                                           0, 0, 0), t)
            for te in list(pending):
                if abs(te - t) < 1e-9:
                    send(mav.statustext_encode(6, pending.pop(te).encode()), t)
    return {"events": EVENTS, "names": PX4_NAMES if px4 else APM_NAMES}


def _quat(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
