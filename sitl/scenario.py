"""Scenario files: initial condition, home, disturbance sources, noise and reference.

A scenario is a TOML file (``sitl/scenarios/*.toml``) loaded strictly into :class:`Scenario` by
``glmav.config.load_dataclass``: unknown, missing or mistyped keys, a bad ``kind`` and a field
that does not belong to the chosen kind are all ``ConfigError`` naming the file and the key.

Tables (all SI, units in the key names)::

    name, description, duration_s, seed
    [initial]   mode = "airborne" | "ground", position_ned_m, velocity_ned_m_s, euler_rad,
                omega_frd_rad_s
    [home]      lat_deg, lon_deg, alt_m (AMSL), mag_field_ned_gauss (default: Zurich, PX4's home)
    [loads]     kind = "none" | "constant" | "sine"; force_ned_N, moment_frd_Nm (constant value,
                or sine bias), force_amplitude_N, moment_amplitude_Nm, omega_rad_s, phase_rad
    [wind]      kind = "none" | "constant" | "kaimal" | "gust"; speed_m_s (constant speed or Kaimal
                mean V_hub), direction_rad (toward, see sitl.wind), up_m_s (constant only),
                turbulence_intensity, hub_height_m, series_duration_s, sample_dt_s,
                frozen_turbulence; [[wind.gusts]] amplitude_m_s, start_s, duration_s,
                direction_rad, elevation_rad (added to any kind; kind "gust" = gusts only)
    [noise]     relative_level, position_floor_m, velocity_floor_m_s, euler_floor_rad,
                omega_floor_rad_s (see sitl.sensors.MeasurementNoise)
    [reference] kind (a trajectory name: "paper", "hover", "circle", ... validated by the
                trajectory module), origin_ned_m, yaw_rad, and optional radius_m, period_s,
                speed_m_s, altitude_m
    [sensors]   optional, sitl.sensors.SensorNoise

The measurement noise's position reference x_ref is ``reference.origin_ned_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from glmav.config import ConfigError, load_dataclass, require_nonnegative, require_positive
from sitl.loads import ConstantLoads, LoadSource, NoLoads, SineLoads
from sitl.sensors import MeasurementNoise, SensorNoise
from sitl.wind import ConstantWind, Gust, KaimalTurbulence, NoWind, SumWind, WindSource

Vec3 = tuple[float, float, float]
_Z3: Vec3 = (0.0, 0.0, 0.0)
# Earth field at PX4's default SITL home (Zurich, 47.3977 N 8.5456 E), WMM, rounded:
# 0.48 G total, inclination 63 deg, declination +2.5 deg.
DEFAULT_MAG_FIELD_NED_GAUSS: Vec3 = (0.2177, 0.0095, 0.4277)


def _check_fields(obj, kind: str, required: tuple[str, ...], allowed: tuple[str, ...]) -> None:
    """Fields in ``required`` must be set; optional fields outside ``allowed`` must be unset."""
    for name in required:
        if getattr(obj, name) is None:
            raise ValueError(f"key {name!r}: missing (required by kind {kind!r})")
    for f in obj.__dataclass_fields__:
        if f == "kind" or f in allowed or f in required:
            continue
        if getattr(obj, f) is not None:
            raise ValueError(f"key {f!r}: not used by kind {kind!r}")


@dataclass(frozen=True)
class InitialConfig:
    mode: Literal["airborne", "ground"]
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3 = _Z3
    euler_rad: Vec3 = _Z3
    omega_frd_rad_s: Vec3 = _Z3

    def validate(self) -> None:
        z = self.position_ned_m[2]
        if self.mode == "ground":
            if z != 0.0:
                raise ValueError(f"key 'position_ned_m': on the ground z must be 0, got {z!r}")
            for name in ("velocity_ned_m_s", "omega_frd_rad_s"):
                if any(c != 0.0 for c in getattr(self, name)):
                    raise ValueError(f"key {name!r}: must be zero on the ground")
        elif not z < 0.0:
            raise ValueError(f"key 'position_ned_m': airborne needs z < 0 (NED), got {z!r}")
        if not abs(self.euler_rad[1]) < math.pi / 2:
            raise ValueError("key 'euler_rad': |theta| must be < pi/2")


@dataclass(frozen=True)
class HomeConfig:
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


@dataclass(frozen=True)
class LoadsConfig:
    kind: Literal["none", "constant", "sine"]
    force_ned_N: Vec3 | None = None  # constant value, or the sine's bias
    moment_frd_Nm: Vec3 | None = None  # constant value, or the sine's bias
    force_amplitude_N: Vec3 | None = None
    moment_amplitude_Nm: Vec3 | None = None
    omega_rad_s: float | None = None
    phase_rad: float | None = None

    def validate(self) -> None:
        if self.kind == "none":
            _check_fields(self, "none", (), ())
        elif self.kind == "constant":
            _check_fields(self, "constant", ("force_ned_N", "moment_frd_Nm"), ())
        else:
            _check_fields(self, "sine", ("force_ned_N", "moment_frd_Nm", "force_amplitude_N",
                                         "moment_amplitude_Nm", "omega_rad_s"), ("phase_rad",))


@dataclass(frozen=True)
class GustConfig:
    amplitude_m_s: float
    start_s: float
    duration_s: float
    direction_rad: float
    elevation_rad: float = 0.0

    def validate(self) -> None:
        if not self.duration_s > 0.0:
            raise ValueError(f"key 'duration_s': must be > 0, got {self.duration_s!r}")


@dataclass(frozen=True)
class WindConfig:
    kind: Literal["none", "constant", "kaimal", "gust"]
    speed_m_s: float | None = None
    direction_rad: float | None = None
    up_m_s: float | None = None
    turbulence_intensity: float | None = None
    hub_height_m: float | None = None
    series_duration_s: float | None = None
    sample_dt_s: float | None = None
    frozen_turbulence: bool | None = None
    gusts: tuple[GustConfig, ...] = ()

    def validate(self) -> None:
        if self.kind in ("none", "gust"):
            _check_fields(self, self.kind, (), ("gusts",))
            if self.kind == "gust" and not self.gusts:
                raise ValueError("key 'gusts': kind 'gust' needs at least one [[wind.gusts]]")
        elif self.kind == "constant":
            _check_fields(self, "constant", ("speed_m_s", "direction_rad"), ("up_m_s", "gusts"))
        else:
            _check_fields(self, "kaimal",
                          ("speed_m_s", "direction_rad", "turbulence_intensity", "hub_height_m"),
                          ("series_duration_s", "sample_dt_s", "frozen_turbulence", "gusts"))
        require_positive(self, "hub_height_m", "series_duration_s", "sample_dt_s")
        if self.kind == "kaimal" and not self.speed_m_s > 0.0:
            raise ValueError(f"key 'speed_m_s': must be > 0, got {self.speed_m_s!r}")
        require_nonnegative(self, "speed_m_s", "turbulence_intensity")


@dataclass(frozen=True)
class NoiseConfig:
    relative_level: float = 0.0
    position_floor_m: float = 0.1
    velocity_floor_m_s: float = 0.1
    euler_floor_rad: float = 0.01
    omega_floor_rad_s: float = 0.01

    def validate(self) -> None:
        require_nonnegative(self, "relative_level", "position_floor_m", "velocity_floor_m_s",
                            "euler_floor_rad", "omega_floor_rad_s")


@dataclass(frozen=True)
class ReferenceConfig:
    kind: str
    origin_ned_m: Vec3 = _Z3
    yaw_rad: float = 0.0
    radius_m: float | None = None
    period_s: float | None = None
    speed_m_s: float | None = None
    altitude_m: float | None = None

    def validate(self) -> None:
        if not self.kind.strip():
            raise ValueError("key 'kind': must name a trajectory")
        for name in ("radius_m", "period_s"):
            v = getattr(self, name)
            if v is not None and not v > 0.0:
                raise ValueError(f"key {name!r}: must be > 0, got {v!r}")


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    seed: int
    initial: InitialConfig
    home: HomeConfig
    loads: LoadsConfig
    wind: WindConfig
    noise: NoiseConfig
    reference: ReferenceConfig
    sensors: SensorNoise = field(default_factory=SensorNoise)

    def validate(self) -> None:
        if not self.duration_s > 0.0:
            raise ValueError(f"key 'duration_s': must be > 0, got {self.duration_s!r}")
        if self.seed < 0:
            raise ValueError(f"key 'seed': must be >= 0, got {self.seed!r}")


class Sources(NamedTuple):
    loads: LoadSource
    wind: WindSource
    noise: MeasurementNoise


def scenarios_dir() -> Path:
    """The packaged scenario directory."""
    return Path(str(resources.files("sitl").joinpath("scenarios")))


def packaged_scenarios() -> list[str]:
    """Names of the packaged scenarios (file stems)."""
    return sorted(p.stem for p in scenarios_dir().glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a packaged scenario by name ("scenario1" .. "scenario4", "ground", "hover") or a
    scenario file by path. A name that is neither is a ConfigError listing the packaged names."""
    s = str(name_or_path)
    p = Path(s)
    if isinstance(name_or_path, Path) or p.suffix == ".toml" or "/" in s or p.exists():
        return load_dataclass(Scenario, p)
    candidate = scenarios_dir() / f"{s}.toml"
    if not candidate.is_file():
        raise ConfigError(f"{s}: no such scenario (packaged: {', '.join(packaged_scenarios())})")
    return load_dataclass(Scenario, candidate)


def build_loads(cfg: LoadsConfig) -> LoadSource:
    """The load source of a [loads] table."""
    if cfg.kind == "none":
        return NoLoads()
    if cfg.kind == "constant":
        return ConstantLoads(cfg.force_ned_N, cfg.moment_frd_Nm)
    return SineLoads(cfg.force_ned_N, cfg.force_amplitude_N, cfg.moment_frd_Nm,
                     cfg.moment_amplitude_Nm, cfg.omega_rad_s,
                     0.0 if cfg.phase_rad is None else cfg.phase_rad)


def build_wind(cfg: WindConfig, rng: np.random.Generator) -> WindSource:
    """The wind source of a [wind] table; Kaimal draws its series from ``rng`` now."""
    parts: list[WindSource] = []
    if cfg.kind == "constant":
        parts.append(ConstantWind(cfg.speed_m_s, cfg.direction_rad,
                                  0.0 if cfg.up_m_s is None else cfg.up_m_s))
    elif cfg.kind == "kaimal":
        opt = {k: getattr(cfg, k) for k in ("series_duration_s", "sample_dt_s",
                                            "frozen_turbulence") if getattr(cfg, k) is not None}
        parts.append(KaimalTurbulence(cfg.speed_m_s, cfg.turbulence_intensity, cfg.hub_height_m,
                                      cfg.direction_rad, rng, **opt))
    parts.extend(Gust(g.amplitude_m_s, g.start_s, g.duration_s, g.direction_rad, g.elevation_rad)
                 for g in cfg.gusts)
    if not parts:
        return NoWind()
    return parts[0] if len(parts) == 1 else SumWind(tuple(parts))


def build_noise(scenario: Scenario) -> MeasurementNoise:
    """The measurement noise of a scenario; x_ref for the position is the reference origin."""
    n = scenario.noise
    return MeasurementNoise(n.relative_level, n.position_floor_m, n.velocity_floor_m_s,
                            n.euler_floor_rad, n.omega_floor_rad_s,
                            scenario.reference.origin_ned_m)


def build_sources(scenario: Scenario, rng: np.random.Generator) -> Sources:
    """Loads, wind and measurement noise of ``scenario``; random sources draw from ``rng``
    (pass ``np.random.default_rng(scenario.seed)`` to reproduce the scenario's own run)."""
    return Sources(build_loads(scenario.loads), build_wind(scenario.wind, rng),
                   build_noise(scenario))
