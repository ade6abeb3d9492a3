"""The ``--home LAT,LON,ALT_M`` argument of glmav-sitl, glmav-autopilot and glmav-stack (and
GLMAV_HOME in the compose environment): the GPS origin of the simulator and the home of the
autopilot, which must agree. It replaces the scenario's ``[home]`` latitude, longitude and
altitude (AMSL); the scenario's magnetic field is kept."""

from __future__ import annotations

import dataclasses
import math

from glmav.scenario_file import HomeConfig


def parse_home(text: str) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m AMSL) of ``LAT,LON,ALT_M``; ValueError naming the problem."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 3:
        raise ValueError(f"--home: expected LAT,LON,ALT_M (degrees, degrees, metres AMSL), "
                         f"got {text!r}")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--home: not numbers: {text!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f"--home: must be finite, got {text!r}")
    if not -90.0 <= lat <= 90.0:
        raise ValueError(f"--home: latitude {lat:g} outside [-90, 90]")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"--home: longitude {lon:g} outside [-180, 180]")
    if not -1000.0 <= alt <= 10000.0:
        raise ValueError(f"--home: altitude {alt:g} m AMSL outside [-1000, 10000]")
    return lat, lon, alt


def with_home(home: HomeConfig, text: str | None) -> HomeConfig:
    """``home`` moved to ``--home`` ``text`` (None: unchanged)."""
    if text is None:
        return home
    lat, lon, alt = parse_home(text)
    return dataclasses.replace(home, lat_deg=lat, lon_deg=lon, alt_m=alt)


def home_arg(lat_deg: float, lon_deg: float, alt_m: float) -> str:
    """The ``--home`` value of a place (1e-7 deg, mm)."""
    return f"{lat_deg:.7f},{lon_deg:.7f},{alt_m:.3f}"
