"""autopilot.commander.geofence: the cylinder about home with its distances, the uploaded areas
(glmav.fence) on top of it, and the breach monitor's one report per excursion."""

from __future__ import annotations

import math

import pytest

from autopilot.commander.geofence import BreachMonitor, Geofence
from glmav.fence import FenceArea

CYL = Geofence(radius_m=100.0, max_alt_m=50.0)
NO_GO = FenceArea("circle", inclusion=False, center=(10.0, 0.0), radius_m=5.0, index=2)
SQUARE = FenceArea("polygon", inclusion=True, index=0,
                   vertices=((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)))


@pytest.mark.parametrize("p, problem", [
    ((0.0, 0.0, 0.0), None),
    ((60.0, 80.0, -10.0), None),  # r = 100: on the radius is inside
    ((0.0, 0.0, -50.0), None),  # at the altitude cap
    ((90.0, 120.0, -10.0), "50.0 m beyond the 100 m fence radius"),  # r = 150
    ((0.0, 0.0, -62.5), "12.5 m above the 50 m fence"),
    ((0.0, 0.0, 30.0), None),  # below home: the cylinder has no floor
    ((math.nan, 0.0, 0.0), "position not finite"),
    ((0.0, math.inf, 0.0), "position not finite"),
])
def test_cylinder_problem_and_distance(p, problem):
    assert CYL.problem(p) == problem
    assert CYL.contains(p) is (problem is None)


def test_the_radius_is_checked_before_the_altitude():
    assert CYL.problem((200.0, 0.0, -80.0)) == "100.0 m beyond the 100 m fence radius"


def test_areas_inside_the_cylinder():
    fence = Geofence(100.0, 50.0, (SQUARE, NO_GO))
    assert fence.problem((0.0, 0.0, -5.0)) is None
    # 2 m inside the no-go circle (centre 10 m north, radius 5): 3 m from its centre
    assert fence.problem((13.0, 0.0, -5.0)) == "2.0 m inside fence exclusion circle 2"
    # 30 m north: 10 m outside the 20 m half-width square
    assert fence.problem((30.0, 0.0, -5.0)) == "10.0 m outside fence inclusion polygon 0"
    assert not fence.contains((30.0, 0.0, -5.0))
    # the cylinder still caps the areas
    assert fence.problem((0.0, 0.0, -51.0)) == "1.0 m above the 50 m fence"


def test_breach_is_reported_once_per_excursion():
    mon = BreachMonitor()
    inside, out1, out2 = (0.0, 0.0, -5.0), (0.0, 0.0, -55.0), (0.0, 0.0, -60.0)
    assert mon.check(CYL, inside) is None
    assert mon.check(CYL, out1) == "5.0 m above the 50 m fence"
    assert mon.check(CYL, out2) is None  # still outside: already reported
    assert mon.outside
    assert mon.check(CYL, inside) is None and not mon.outside  # back inside: re-armed
    assert mon.check(CYL, out2) == "10.0 m above the 50 m fence"
    mon.reset()
    assert mon.check(CYL, out2) == "10.0 m above the 50 m fence"  # reset: reported again
