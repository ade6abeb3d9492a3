"""glmav.px4_modes against px4_custom_mode.h: main mode in bits 16-23, sub mode in bits 24-31;
the names are exactly the autopilot's modes; DO_SET_MODE's sub mode only counts under AUTO."""

import pytest

from autopilot.commander.modes import Mode
from glmav import px4_modes as pm


def test_the_names_are_the_autopilots_modes():
    assert set(pm.MODE_NAMES) == {m.value for m in Mode}


@pytest.mark.parametrize("name,main,sub", [
    ("HOLD", 4, 3), ("TAKEOFF", 4, 2), ("LAND", 4, 6), ("MISSION", 4, 4), ("OFFBOARD", 6, 0),
    ("TRAJECTORY", 4, 8),  # AUTO / FOLLOW_TARGET
])
def test_custom_mode_layout(name, main, sub):
    cm = pm.custom_mode(name)
    assert cm == main * 65536 + sub * 16777216
    assert pm.main_sub(cm) == (main, sub)
    assert pm.name_of_custom(cm) == name
    assert pm.name_of_set_mode(main, sub) == name


def test_unknown_modes():
    assert pm.name_of_custom(7 << 16) is None  # PX4 POSCTL is not one of ours
    assert pm.name_of_set_mode(4, 7) is None  # AUTO / RTGS (READY is LAUNCH)
    assert pm.name_of_set_mode(6, 5) == "OFFBOARD"  # the sub mode is ignored outside AUTO
    with pytest.raises(KeyError):
        pm.custom_mode("hold")  # names are the upper-case enum values
