"""The pure MAVLink pieces of the ground-station client (no sockets, no state).

PX4 mode names <-> HEARTBEAT custom_mode and DO_SET_MODE params (``glmav.px4_modes``, the table
the autopilot encodes its modes with), the messages the client sends
(COMMAND_LONG, SET_POSITION_TARGET_LOCAL_NED, GCS HEARTBEAT), names of MAV_RESULT /
MAV_MISSION_RESULT / MAV_CMD values, REAL32 parameter values (their shortest text:
``glmav.mav.units.f32_text``), and the reassembly of chunked STATUSTEXTs.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable

from pymavlink.dialects.v20 import common as mavlink

from glmav import px4_modes

M = mavlink
GCS_SYSTEM, GCS_COMPONENT = 255, 190
MODE_NAMES = px4_modes.MODE_NAMES
SETPOINT_POSITION_YAW = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
                         | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
                         | M.POSITION_TARGET_TYPEMASK_AX_IGNORE
                         | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
                         | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                         | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def mode_custom(name: str) -> int:
    """PX4 custom_mode of a mode name (case-insensitive); ValueError naming the known ones."""
    try:
        return px4_modes.custom_mode(name.strip().upper())
    except KeyError:
        raise ValueError(f"unknown mode {name!r} (one of {', '.join(MODE_NAMES)})") from None


def mode_name(custom_mode: int) -> str:
    """The mode name of a HEARTBEAT custom_mode ("UNKNOWN(0x..)" if not one of ours)."""
    name = px4_modes.name_of_custom(custom_mode)
    return name if name is not None else f"UNKNOWN(0x{custom_mode:08x})"


def set_mode_params(name: str) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE param1..3 for a PX4 mode name: custom flag, main mode, sub mode."""
    main, sub = px4_modes.main_sub(mode_custom(name))
    return float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)


def enum_name(enum: str, value: int, prefix: str = "") -> str:
    """``MAV_RESULT`` 4 -> "FAILED" (the pymavlink enum entry without ``prefix``)."""
    entry = M.enums[enum].get(value)
    if entry is None or entry.name.endswith("_ENUM_END"):
        return f"{enum} {value}"
    return entry.name.removeprefix(prefix)


def result_name(result: int) -> str:
    return enum_name("MAV_RESULT", result, "MAV_RESULT_")


def mission_result_name(code: int) -> str:
    return enum_name("MAV_MISSION_RESULT", code, "MAV_MISSION_")


def command_name(cmd: int) -> str:
    return enum_name("MAV_CMD", cmd, "MAV_CMD_")


def float32(v: float) -> float:
    """``v`` as the REAL32 a PARAM_VALUE carries (inf if it does not fit)."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def param_id_bytes(name: str) -> bytes:
    """A parameter name as PARAM_* ``param_id`` (ASCII, at most 16 chars); ValueError if not."""
    raw = name.strip().upper().encode("ascii", "replace")
    if not raw or len(raw) > 16:
        raise ValueError(f"parameter name {name!r} must be 1-16 ASCII characters")
    return raw


def command_long(target: tuple[int, int], cmd: int, params: Iterable[float],
                 confirmation: int = 0):
    """COMMAND_LONG with up to 7 params (missing ones 0)."""
    p = [float(v) for v in params]
    if len(p) > 7:
        raise ValueError("COMMAND_LONG has 7 params")
    p += [0.0] * (7 - len(p))
    return M.MAVLink_command_long_message(target[0], target[1], cmd, confirmation & 0xFF, *p)


def setpoint_local_ned(target: tuple[int, int], time_boot_ms: int, p_ned, yaw_rad=None):
    """SET_POSITION_TARGET_LOCAL_NED: position (m, NED) and yaw (rad; None = ignored)."""
    mask = SETPOINT_POSITION_YAW | (M.POSITION_TARGET_TYPEMASK_YAW_IGNORE if yaw_rad is None
                                    else 0)
    return M.MAVLink_set_position_target_local_ned_message(
        int(time_boot_ms) & 0xFFFFFFFF, target[0], target[1], M.MAV_FRAME_LOCAL_NED, mask,
        float(p_ned[0]), float(p_ned[1]), float(p_ned[2]), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        0.0 if yaw_rad is None else float(yaw_rad), 0.0)


def gcs_heartbeat():
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                       M.MAV_STATE_ACTIVE, 3)


def is_vehicle_heartbeat(msg, target_system: int | None = None) -> bool:
    """A HEARTBEAT of a vehicle (not a ground station), of ``target_system`` if given."""
    if msg.get_type() != "HEARTBEAT" or msg.type == M.MAV_TYPE_GCS:
        return False
    return target_system is None or msg.get_srcSystem() == target_system


def addressed_to_gcs(msg) -> bool:
    """True unless the message names another target than this client (system 255, comp 190)."""
    ts = getattr(msg, "target_system", 0)
    tc = getattr(msg, "target_component", 0)
    return ts in (0, GCS_SYSTEM) and tc in (0, GCS_COMPONENT)


class StatusTextAssembler:
    """STATUSTEXT chunks (MAVLink 2 ``id``, ``chunk_seq``) -> whole texts. At most
    ``max_pending`` texts wait for their last chunk; a new one beyond that drops the oldest
    (a lost last chunk must not keep its text, nor a sender of endless ids grow the dict)."""

    def __init__(self, max_pending: int = 16) -> None:
        self._parts: dict[int, dict[int, str]] = {}
        self.max_pending = max_pending

    def add(self, msg) -> str | None:
        """The complete text once its last chunk arrived, else None."""
        raw = msg.text
        text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
        text = text.split("\0", 1)[0]
        ident = getattr(msg, "id", 0)
        if not ident:
            return text
        parts = self._parts.get(ident)
        if parts is None:
            if len(self._parts) >= self.max_pending:
                del self._parts[next(iter(self._parts))]  # the oldest waiting text
            parts = self._parts[ident] = {}
        parts[getattr(msg, "chunk_seq", 0)] = text
        if len(text) >= 50:
            return None
        del self._parts[ident]
        return "".join(parts[k] for k in sorted(parts))
