"""Mode names from known custom_mode values, as PX4 and ArduPilot name them."""

import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from gcs_tools.logs import modes
from gcs_tools.logs.modes import Segment, segments

CUSTOM = apm.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


@pytest.mark.parametrize(("custom", "name"), [
    (px4(1), "MANUAL"), (px4(2), "ALTCTL"), (px4(3), "POSCTL"), (px4(3, 1), "ORBIT"),
    (px4(5), "ACRO"), (px4(6), "OFFBOARD"), (px4(7), "STAB"),
    (px4(4, 2), "AUTO_TAKEOFF"), (px4(4, 3), "AUTO_LOITER (HOLD)"), (px4(4, 4), "AUTO_MISSION"),
    (px4(4, 5), "AUTO_RTL"), (px4(4, 6), "AUTO_LAND"), (px4(4, 9), "AUTO_PRECLAND"),
    # this project's modes without a PX4 equivalent keep PX4's name and add theirs
    (px4(4, 1), "AUTO_READY (LAUNCH)"), (px4(4, 8), "AUTO_FOLLOW_TARGET (TRAJECTORY)"),
    (px4(4, 10), "AUTO_VTOL_TAKEOFF (RECOVER)"),
    (134479872, "AUTO_FOLLOW_TARGET (TRAJECTORY)"),  # 0x08040000, the number make sim printed
    (px4(42), "custom_mode 2752512"),
])
def test_px4_custom_mode_names(custom, name):
    assert modes.mode_name(modes.MAV_AUTOPILOT_PX4, apm.MAV_TYPE_QUADROTOR, CUSTOM, custom) == name


def test_px4_custom_mode_and_nav_state_agree():
    """A tlog (custom_mode) and a ULog (nav_state) of one flight name its modes alike."""
    for nav, name in modes.NAV_STATE_NAMES.items():
        custom = modes.px4_custom_mode_of_nav_state(nav)
        if custom is None:
            continue
        assert modes.px4_nav_state(custom) == nav
        assert modes.px4_mode_name(custom).split(" (")[0] == name == modes.nav_state_name(nav)
    assert modes.nav_state_name(99) == "nav_state 99"


@pytest.mark.parametrize(("mav_type", "custom", "name"), [
    (apm.MAV_TYPE_QUADROTOR, 0, "STABILIZE"), (apm.MAV_TYPE_QUADROTOR, 3, "AUTO"),
    (apm.MAV_TYPE_QUADROTOR, 4, "GUIDED"), (apm.MAV_TYPE_QUADROTOR, 5, "LOITER"),
    (apm.MAV_TYPE_QUADROTOR, 6, "RTL"), (apm.MAV_TYPE_QUADROTOR, 9, "LAND"),
    (apm.MAV_TYPE_HEXAROTOR, 16, "POSHOLD"),
    (apm.MAV_TYPE_FIXED_WING, 10, "AUTO"), (apm.MAV_TYPE_FIXED_WING, 0, "MANUAL"),
    (apm.MAV_TYPE_GROUND_ROVER, 15, "GUIDED"), (apm.MAV_TYPE_QUADROTOR, 250, "custom_mode 250"),
])
def test_ardupilot_mode_names_by_vehicle_type(mav_type, custom, name):
    assert modes.mode_name(modes.MAV_AUTOPILOT_ARDUPILOTMEGA, mav_type, CUSTOM, custom) == name


def test_other_autopilots_and_no_custom_mode():
    assert modes.mode_name(apm.MAV_AUTOPILOT_GENERIC, 2, CUSTOM, 7) == "custom_mode 7"
    assert modes.mode_name(modes.MAV_AUTOPILOT_PX4, 2, 0, 0) == "base_mode 0"
    assert modes.autopilot_name(modes.MAV_AUTOPILOT_PX4) == "PX4"
    assert modes.autopilot_name(apm.MAV_AUTOPILOT_GENERIC) == "MAV_AUTOPILOT_GENERIC"


def test_segments_merge_repeats_and_end_at_the_flight_end():
    changes = [(1.0, "A"), (2.0, "B"), (2.5, "B"), (4.0, "A")]
    assert segments(changes, 9.0) == [Segment("A", 1.0, 2.0), Segment("B", 2.0, 4.0),
                                      Segment("A", 4.0, 9.0)]
    assert segments([], 3.0) == []
