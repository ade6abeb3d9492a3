"""PX4 flight-mode encoding: mode names <-> HEARTBEAT custom_mode and DO_SET_MODE params.

One table for both ends of the link: the autopilot encodes its mode in every HEARTBEAT and
decodes DO_SET_MODE with it, the ground-station tools do the reverse. Modes are named by the
values of the autopilot's ``Mode`` enum (``autopilot.commander.modes``), which this bottom layer
does not import.

PX4 custom_mode (px4_custom_mode.h): ``main_mode << 16 | sub_mode << 24``. Modes here:
HOLD = AUTO(4)/LOITER(3), TAKEOFF = AUTO/TAKEOFF(2), LAND = AUTO/LAND(6), MISSION = AUTO/MISSION(4),
RTL = AUTO/RTL(5),
OFFBOARD = OFFBOARD(6)/0, and TRAJECTORY (the paper scenario, no PX4 equivalent) =
AUTO/FOLLOW_TARGET(8) - following a moving reference. The gun launch (no PX4 equivalent, modes
entered by the launch sequence only): LAUNCH (in the tube and ballistic, rotors folded) =
AUTO/READY(1), PX4's "armed, waiting to fly" sub mode; RECOVER (deployment to stabilised hover) =
AUTO/VTOL_TAKEOFF(10), PX4's sub mode for a transition into hover. DO_SET_MODE: param1 needs
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 main mode, param3 sub mode (only AUTO has sub modes).
"""

from __future__ import annotations

PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD = 4, 6
# mode name -> (PX4 main mode, PX4 sub mode)
PX4_MODES: dict[str, tuple[int, int]] = {
    "HOLD": (PX4_MAIN_AUTO, 3), "TAKEOFF": (PX4_MAIN_AUTO, 2),
    "LAND": (PX4_MAIN_AUTO, 6), "MISSION": (PX4_MAIN_AUTO, 4),
    "OFFBOARD": (PX4_MAIN_OFFBOARD, 0), "TRAJECTORY": (PX4_MAIN_AUTO, 8),
    "RTL": (PX4_MAIN_AUTO, 5), "LAUNCH": (PX4_MAIN_AUTO, 1), "RECOVER": (PX4_MAIN_AUTO, 10),
}
MODE_NAMES: tuple[str, ...] = tuple(PX4_MODES)
_NAME_OF = {v: k for k, v in PX4_MODES.items()}


def custom_mode(name: str) -> int:
    """HEARTBEAT custom_mode of mode ``name`` (KeyError if not one of PX4_MODES)."""
    main, sub = PX4_MODES[name]
    return (main << 16) | (sub << 24)


def main_sub(custom: int) -> tuple[int, int]:
    """(main mode, sub mode) fields of a custom_mode."""
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


def name_of_custom(custom: int) -> str | None:
    """The mode name of a custom_mode, None if not one of ours."""
    return _NAME_OF.get(main_sub(custom))


def name_of_set_mode(main: int, sub: int) -> str | None:
    """The mode name of DO_SET_MODE's main / sub mode (sub ignored outside AUTO), None if not
    one of ours."""
    return _NAME_OF.get((main, sub if main == PX4_MAIN_AUTO else 0))
