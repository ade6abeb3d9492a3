"""The autopilot's local origin and home from the simulator's first fix (pure geodetic math).

As PX4 takes its EKF origin from the first GPS fix and home where the vehicle starts, only the
simulator is told where the world is (``glmav-sitl --home``, PX4's PX4_HOME_LAT/LON/ALT): the
autopilot reads the first HIL_STATE_QUATERNION and puts its origin where that fix says the
scenario's start point is. The start point (NED about the origin) is the flight plan's: on the
ground or in the launch tube (0, 0, 0), above home; an airborne start at its reference's anchor
(``[reference] origin_ned_m``: the paper's p0, 100 m up).

The configured home (the scenario's ``[home]``, or ``glmav-autopilot --home`` / GLMAV_HOME) is
checked against that origin:

* within :data:`HOME_MATCH_M` (3-D): the configured home is kept, exactly (the fix agrees with it
  to the wire's 1e-7 deg / mm quantisation and a start that is not quite at its point, so a
  lockstep flight stays bit for bit what it was);
* farther, and the home came from the scenario file: the simulator moved the world, the origin is
  the fix's (``--home`` given to the simulator alone);
* farther, and the home was given to the autopilot (``--home``): :class:`HomeMismatch`, a one-line
  error; glmav-autopilot exits 2 instead of flying 1886 km from where the simulator put it.

DO_SET_HOME later moves home about this origin, never the origin itself.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from glmav.frames import geodetic_to_ned_xyz, ned_to_geodetic
from glmav.home import home_arg

HOME_MATCH_M = 5.0  # a configured home farther than this from the first fix is another place
_ITERATIONS = 3  # origin_of_fix's corrections: each one shrinks the error by ~ distance / R

Vec3 = tuple[float, float, float]
Geodetic = tuple[float, float, float]  # lat rad, lon rad, alt m AMSL


class HomeMismatch(ValueError):
    """The autopilot's ``--home`` is not where the simulator's first fix puts the vehicle."""


class Origin(NamedTuple):
    home: Geodetic  # the local NED origin (lat rad, lon rad, alt m AMSL)
    source: str  # "configured" (the fix agrees with it) or "fix" (the simulator's)
    offset_m: float  # distance from the configured home to the fix's origin


def origin_of_fix(fix: Geodetic, start_ned_m: Vec3) -> Geodetic:
    """The origin about which the geodetic ``fix`` is at ``start_ned_m`` (NED, m): the fix moved
    back by the start's north / east, then corrected for the projection's asymmetry (the
    meridians converge: 0.3 mm at 58 m) until the fix projects onto the start (exact when north
    and east are 0); altitude ``fix_alt + start_d``."""
    n, e, d = (float(c) for c in start_ned_m)
    origin = (*ned_to_geodetic((-n, -e, 0.0), fix)[:2], float(fix[2]) + d)
    for _ in range(_ITERATIONS if n or e else 0):
        fn, fe, _ = geodetic_to_ned_xyz(fix[0], fix[1], fix[2], origin)
        origin = (*ned_to_geodetic((fn - n, fe - e, 0.0), origin)[:2], origin[2])
    return origin


def distance_m(a: Geodetic, b: Geodetic) -> float:
    """Great-circle horizontal and vertical distance between two geodetic points (m)."""
    n, e, d = geodetic_to_ned_xyz(a[0], a[1], a[2], b)
    return math.sqrt(n * n + e * e + d * d)


def describe_m(d: float) -> str:
    """``12.3 m`` below 10 km, ``1886 km`` above."""
    return f"{d:.1f} m" if d < 10_000.0 else f"{d / 1000.0:.0f} km"


def resolve_origin(fix: Geodetic, start_ned_m: Vec3, configured: Geodetic, *, given: bool,
                   tolerance_m: float = HOME_MATCH_M) -> Origin:
    """The local origin for the first ``fix`` (see the module doc); ``given``: the configured
    home came from the autopilot's ``--home`` (an override that must agree with the fix)."""
    derived = origin_of_fix(fix, start_ned_m)
    offset = distance_m(configured, derived)
    if offset <= tolerance_m:
        return Origin(tuple(float(c) for c in configured), "configured", offset)
    if given:
        raise HomeMismatch(
            f"--home {geodetic_text(configured)} is {describe_m(offset)} from home as the "
            f"simulator's first fix puts it ({geodetic_text(derived)}): give glmav-sitl the same "
            f"--home, or drop the autopilot's")
    return Origin(derived, "fix", offset)


def geodetic_text(p: Geodetic) -> str:
    """``LAT,LON,ALT_M``: the form ``--home`` takes."""
    return home_arg(math.degrees(p[0]), math.degrees(p[1]), p[2])
