"""Flight-mode names as each autopilot names them, and the mode timeline of a flight.

- PX4 over MAVLink: HEARTBEAT ``custom_mode = main_mode << 16 | sub_mode << 24``
  (px4_custom_mode.h); :func:`px4_mode_name` names it by PX4's navigation state
  (``AUTO_LOITER``, ``POSCTL`` ...), the name a PX4 ULog's ``vehicle_status.nav_state`` gives
  the same mode, so a tlog and a ULog of one flight show one timeline. Where this project's
  autopilot gives the encoding its own meaning (``glmav.px4_modes``: LAUNCH, RECOVER,
  TRAJECTORY ...) that name follows in parentheses.
- ArduPilot: ``custom_mode`` is the mode number of the vehicle type (HEARTBEAT ``type``),
  named with pymavlink's ArduPilot tables (``mode_mapping_bynumber``: Copter, Plane, Rover ...).
- PX4 ULog: ``vehicle_status.nav_state`` (:data:`NAV_STATE_NAMES`).

An unknown number is named ``custom_mode N`` (or ``nav_state N``), never dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink import mavutil

from glmav import px4_modes

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12

# PX4 vehicle_status.nav_state (msg/VehicleStatus.msg, v1.14)
NAV_STATE_NAMES: dict[int, str] = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
    6: "POSITION_SLOW", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
    15: "STAB", 17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET",
    20: "AUTO_PRECLAND", 21: "ORBIT", 22: "AUTO_VTOL_TAKEOFF",
}
# PX4 (main_mode, sub_mode) -> nav_state (PX4's commander/px4_custom_mode.h get_px4_custom_mode)
_PX4_MAIN_SUB_TO_NAV: dict[tuple[int, int], int] = {
    (1, 0): 0, (2, 0): 1, (3, 0): 2, (3, 1): 21, (3, 2): 6, (5, 0): 10, (6, 0): 14,
    (7, 0): 15, (8, 0): 15, (4, 2): 17, (4, 3): 4, (4, 4): 3, (4, 5): 5, (4, 6): 18,
    (4, 8): 19, (4, 9): 20, (4, 10): 22,
}
_NAV_TO_PX4_MAIN_SUB = {nav: ms for ms, nav in reversed(list(_PX4_MAIN_SUB_TO_NAV.items()))}
_PX4_MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                   7: "STAB", 8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"}
_PX4_AUTO_SUB_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
                       7: "RTGS", 8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}


def px4_nav_state(custom_mode: int) -> int | None:
    """PX4 nav_state of a PX4 custom_mode, None when PX4 has no navigation state for it."""
    main, sub = px4_modes.main_sub(int(custom_mode))
    return _PX4_MAIN_SUB_TO_NAV.get((main, sub if main in (3, 4) else 0))


def px4_custom_mode_of_nav_state(nav_state: int) -> int | None:
    """The HEARTBEAT custom_mode PX4 sends in navigation state ``nav_state`` (None: unknown)."""
    ms = _NAV_TO_PX4_MAIN_SUB.get(int(nav_state))
    return None if ms is None else (ms[0] << 16) | (ms[1] << 24)


def px4_mode_name(custom_mode: int) -> str:
    """PX4's name of a HEARTBEAT custom_mode (module doc)."""
    custom_mode = int(custom_mode)
    main, sub = px4_modes.main_sub(custom_mode)
    nav = px4_nav_state(custom_mode)
    if nav is not None:
        name = NAV_STATE_NAMES[nav]
    elif main == 4 and sub in _PX4_AUTO_SUB_NAMES:
        name = f"AUTO_{_PX4_AUTO_SUB_NAMES[sub]}"
    elif main in _PX4_MAIN_NAMES:
        name = _PX4_MAIN_NAMES[main]
    else:
        return f"custom_mode {custom_mode}"
    ours = px4_modes.name_of_custom(custom_mode)
    if ours is not None and ours not in name:
        name = f"{name} ({ours})"
    return name


def nav_state_name(nav_state: int) -> str:
    """PX4's name of a ULog ``vehicle_status.nav_state``."""
    return NAV_STATE_NAMES.get(int(nav_state), f"nav_state {int(nav_state)}")


def ardupilot_mode_name(custom_mode: int, mav_type: int) -> str:
    """ArduPilot's name of mode number ``custom_mode`` for vehicle type ``mav_type``."""
    table = mavutil.mode_mapping_bynumber(int(mav_type)) or {}
    return table.get(int(custom_mode), f"custom_mode {int(custom_mode)}")


def mode_name(autopilot: int, mav_type: int, base_mode: int, custom_mode: int) -> str:
    """The mode name of one HEARTBEAT, by its autopilot's encoding."""
    if not base_mode & mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and custom_mode == 0:
        return f"base_mode {int(base_mode)}"
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ardupilot_mode_name(custom_mode, mav_type)
    if autopilot == MAV_AUTOPILOT_PX4:
        return px4_mode_name(custom_mode)
    return f"custom_mode {int(custom_mode)}"


def autopilot_name(autopilot: int) -> str:
    """``PX4``, ``ArduPilot`` or the MAV_AUTOPILOT enum name."""
    if autopilot == MAV_AUTOPILOT_PX4:
        return "PX4"
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ArduPilot"
    entry = mavutil.mavlink.enums["MAV_AUTOPILOT"].get(int(autopilot))
    return entry.name if entry is not None else f"autopilot {int(autopilot)}"


@dataclass(frozen=True)
class Segment:
    """One stretch of a flight in one mode: ``[t0_s, t1_s)`` on the vehicle clock."""

    name: str
    t0_s: float
    t1_s: float


def segments(changes: list[tuple[float, str]], t_end_s: float) -> list[Segment]:
    """Mode segments from ``(t_s, name)`` changes (in time order) up to ``t_end_s``; a repeated
    name continues its segment."""
    out: list[Segment] = []
    for t, name in changes:
        if out and out[-1].name == name:
            continue
        if out:
            out[-1] = Segment(out[-1].name, out[-1].t0_s, t)
        out.append(Segment(name, t, max(t, t_end_s)))
    return out
