"""Scenario files: where they are, which part is whose, and the part both sides read.

A scenario file (``glmav/scenarios/*.toml``) describes one run for two readers that never import
each other. The simulator reads the *world* (``sitl.scenario``: initial state, loads, wind,
noise, sensors, duration, seed); the autopilot reads the *flight plan* it starts with
(``autopilot.navigation.flight_plan``: start mode, reference). Both read ``name``,
``description`` and ``[home]`` (:class:`HomeConfig`: the GPS origin of the simulator, the home
position of the autopilot).

Each side loads its part with :func:`load_part`, strictly: its own tables through
``glmav.config`` (unknown, missing or mistyped keys are ``ConfigError`` naming the file and the
key), the other side's tables (:data:`WORLD_KEYS`, :data:`PLAN_KEYS`) left to the other side.
Any other top-level name, a typo of a table name included, is an unknown key for both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from glmav.config import ConfigError, from_table, read_toml

T = TypeVar("T")
Vec3 = tuple[float, float, float]

WORLD_KEYS = ("duration_s", "interactive", "seed", "initial", "loads", "wind", "noise", "sensors",
              "launch")
PLAN_KEYS = ("start", "reference")

# Earth field at PX4's default SITL home (Zurich, 47.3977 N 8.5456 E), WMM, rounded:
# 0.48 G total, inclination 63 deg, declination +2.5 deg.
DEFAULT_MAG_FIELD_NED_GAUSS: Vec3 = (0.2177, 0.0095, 0.4277)


@dataclass(frozen=True)
class HomeConfig:
    """The ``[home]`` table: lat_deg, lon_deg, alt_m (AMSL), mag_field_ned_gauss (the Earth's
    field there; default: Zurich, PX4's SITL home)."""

    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL
    mag_field_ned_gauss: Vec3 = DEFAULT_MAG_FIELD_NED_GAUSS

    def validate(self) -> None:
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"key 'lat_deg': must lie in [-90, 90], got {self.lat_deg!r}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"key 'lon_deg': must lie in [-180, 180], got {self.lon_deg!r}")

    def geodetic_rad(self) -> tuple[float, float, float]:
        """(lat rad, lon rad, alt m AMSL), the ``home`` argument of glmav.frames."""
        return math.radians(self.lat_deg), math.radians(self.lon_deg), self.alt_m


def scenarios_dir() -> Path:
    """The packaged scenario directory."""
    return Path(str(resources.files("glmav").joinpath("scenarios")))


def packaged_scenarios() -> list[str]:
    """Names of the packaged scenarios (file stems)."""
    return sorted(p.stem for p in scenarios_dir().glob("*.toml"))


def scenario_path(name_or_path: str | Path) -> Path:
    """The file of a packaged scenario name ("scenario1" .. "scenario4", "ground", "hover", ...)
    or of a path (a Path, a ``.toml`` name, anything with a ``/`` or an existing file). A name
    that is neither is a ConfigError listing the packaged names."""
    s = str(name_or_path)
    p = Path(s)
    if isinstance(name_or_path, Path) or p.suffix == ".toml" or "/" in s or p.exists():
        return p
    candidate = scenarios_dir() / f"{s}.toml"
    if not candidate.is_file():
        raise ConfigError(f"{s}: no such scenario (packaged: {', '.join(packaged_scenarios())})")
    return candidate


def _part_table(table: dict[str, Any], others: tuple[str, ...]) -> dict[str, Any]:
    """``table`` without the other side's top-level keys ``others``: what one side validates."""
    return {k: v for k, v in table.items() if k not in others}


def load_part(cls: type[T], name_or_path: str | Path, others: tuple[str, ...]) -> T:
    """Dataclass ``cls`` (one side's part: shared keys and its own tables) from a scenario name or
    file, strictly; the top-level keys ``others`` (the other side's part) are skipped."""
    path = scenario_path(name_or_path)
    return from_table(cls, _part_table(read_toml(path), others), str(path))
