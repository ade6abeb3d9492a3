"""autopilot.navigator.rtl: the destination (home or the nearest rally point, PX4 RTL_TYPE 0), the
return altitude (RTL_RETURN_ALT, never lower, capped by the fence), the phase sequence and the
descent's two ways of being over."""

from __future__ import annotations

import pytest

from autopilot.commander.config import FlightConfig
from autopilot.navigator.rtl import PHASES, Return, destination
from glmav.signals import Reference

CFG = FlightConfig(rtl_return_alt_m=20.0, rtl_land_alt_m=2.0, fence_max_alt_m=50.0)


def test_destination_is_the_horizontally_nearest_and_home_wins_a_tie():
    home = (0.0, 0.0, 0.0)
    rally = [(100.0, 0.0, -30.0), (0.0, 40.0, 0.0)]
    assert destination((90.0, 0.0, -5.0), home, rally) == ("rally point 0", (100.0, 0.0, -30.0))
    assert destination((5.0, 30.0, -5.0), home, rally) == ("rally point 1", (0.0, 40.0, 0.0))
    assert destination((5.0, 5.0, -5.0), home, rally) == ("home", home)
    # 20 m from home and from rally point 1 (0, 40): a tie goes home
    assert destination((0.0, 20.0, -99.0), home, rally)[0] == "home"
    assert destination((1e4, 1e4, 0.0), (3.0, 4.0, -1.0)) == ("home", (3.0, 4.0, -1.0))


@pytest.mark.parametrize("start_alt, home_alt, alt", [
    (5.0, 0.0, 20.0),  # climbs to rtl_return_alt_m above home
    (30.0, 0.0, 30.0),  # higher already: stays (PX4 never descends to return)
    (5.0, 40.0, 50.0),  # home 40 m up + 20 m > the 50 m fence cap: the cap
    (5.0, 10.0, 30.0),  # above home, not above the origin
])
def test_the_climb_target_altitude(start_alt, home_alt, alt):
    r = Return()
    phase, target = r.begin((7.0, -3.0, -start_alt), CFG, (0.0, 0.0, -home_alt))
    assert (phase, target) == ("climb", (7.0, -3.0, -alt))  # straight up at the current N, E
    assert r.alt_m == alt and r.phase == "climb"


def test_the_phases_in_order_to_a_rally_point():
    r = Return()
    r.begin((25.0, 0.0, -5.0), CFG, (0.0, 0.0, 0.0), [(30.0, 0.0, 0.0)])
    assert r.dest_name == "rally point 0"
    assert r.advance(CFG) == ("home", (30.0, 0.0, -20.0))
    assert r.advance(CFG) == ("descend", (30.0, 0.0, -2.0))
    assert r.advance(CFG) == ("land", (30.0, 0.0, 1.0))  # below the ground: LAND's target
    assert list(PHASES) == ["climb", "home", "descend", "land"]


def test_the_descent_is_skipped_when_the_return_altitude_is_already_below_it():
    low = FlightConfig(rtl_return_alt_m=1.0, rtl_land_alt_m=2.0)
    r = Return()
    r.begin((0.0, 0.0, -0.5), low)
    assert r.alt_m == 1.0
    assert r.advance(low)[0] == "home"
    assert r.advance(low) == ("land", (0.0, 0.0, 1.0))


def test_reached_within_the_acceptance_radius():
    r = Return()
    assert not r.reached((0.0, 0.0, 0.0), 1.0)  # no return started
    r.begin((0.0, 0.0, -5.0), CFG)
    assert r.reached((0.3, 0.0, -19.6), 0.5)  # |(0.3, 0, 0.4)| = 0.5
    assert not r.reached((0.3, 0.0, -19.5), 0.5)
    r.cancel()
    assert r.phase == "" and r.target is None and not r.reached((0.0, 0.0, -20.0), 1.0)


def test_descend_is_over_by_altitude_alone_or_when_its_reference_stopped_there():
    r = Return()
    r.begin((0.0, 0.0, -5.0), CFG)
    r.advance(CFG)
    assert r.advance(CFG) == ("descend", (0.0, 0.0, -2.0))
    assert r.reached((8.0, 8.0, -2.4), 0.5)  # the horizontal offset does not count
    assert not r.reached((0.0, 0.0, -2.6), 0.5)
    # hovering 0.6 m off (ground effect): over once the reference has arrived and stopped
    stopped = Reference.hold((0.0, 0.0, -2.0))
    assert r.reached((0.0, 0.0, -2.6), 0.5, stopped)
    moving = Reference(((0.0, 0.0, -2.0), (0.0, 0.0, 0.01), *stopped.p[2:]), stopped.psi)
    assert not r.reached((0.0, 0.0, -2.6), 0.5, moving)
    above = Reference.hold((0.0, 0.0, -2.01))
    assert not r.reached((0.0, 0.0, -2.6), 0.5, above)
