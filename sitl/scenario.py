"""The world part of a scenario file: initial state, home, disturbance sources, noise, sensors.

A scenario file (``glmav/scenarios/*.toml``, located by ``glmav.scenario_file``) holds the world,
read here, and the autopilot's flight plan (``[start]``, ``[reference]``), read by
``autopilot.navigation.flight_plan`` and skipped here. :func:`load_scenario` loads the world
strictly into :class:`Scenario` through ``glmav.config``: unknown, missing or mistyped keys, a
bad ``kind`` and a field that does not belong to the chosen kind are all ``ConfigError`` naming
the file and the key; a top-level name that is neither side's is an unknown key.

Tables (all SI, units in the key names)::

    name, description, duration_s, seed, interactive (optional, default false: a world meant for
                a ground station; glmav-sitl then runs until stopped unless --duration is given,
                and duration_s is only the length of an in-process run such as glmav-paper's)
    [initial]   mode = "airborne" | "ground", position_ned_m, velocity_ned_m_s, euler_rad,
                omega_frd_rad_s
    [home]      lat_deg, lon_deg, alt_m (AMSL), mag_field_ned_gauss (glmav.scenario_file, read
                by both sides: here the GPS origin and the magnetic field)
    [loads]     kind = "none" | "constant" | "sine"; force_ned_N, moment_frd_Nm (constant value,
                or sine bias), force_amplitude_N, moment_amplitude_Nm, omega_rad_s, phase_rad
    [wind]      kind = "none" | "constant" | "kaimal" | "gust" | "dryden"; speed_m_s (constant
                speed or Kaimal mean V_hub), direction_rad (toward, see sitl.wind), up_m_s
                (constant only), turbulence_intensity, hub_height_m, series_duration_s, sample_dt_s,
                frozen_turbulence; [[wind.gusts]] amplitude_m_s, start_s, duration_s,
                direction_rad, elevation_rad (added to any kind; kind "gust" = gusts only);
                kind "dryden" (sitl.wind.DrydenTurbulence): speed_m_s (mean), direction_rad,
                wind20_m_s, hub_height_m (the altitude of its scale lengths), series keys
    [noise]     relative_level, position_floor_m, velocity_floor_m_s, euler_floor_rad,
                omega_floor_rad_s, position_ref_ned_m (see sitl.sensors.MeasurementNoise)
    [sensors]   optional, sitl.sensors.SensorNoise
    [launch]    optional, sitl.launch.LaunchParams (every key of sitl/data/launch.toml): the run
                starts in the launch tube and flies sitl.launch's phases (sitl.launch_sim);
                [initial] must then be mode = "ground" (the launcher stands at home)

The measurement noise's position reference x_ref is ``[noise] position_ref_ned_m``, required
when ``relative_level > 0`` (the packaged files put it at the reference's origin, where the
paper's trajectory is anchored).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from glmav.config import require_nonnegative, require_positive
from glmav.scenario_file import PLAN_KEYS, HomeConfig, load_part
from sitl.launch import LaunchParams
from sitl.loads import ConstantLoads, LoadSource, NoLoads, SineLoads
from sitl.sensors import MeasurementNoise, SensorNoise
from sitl.wind import (
    ConstantWind,
    DrydenTurbulence,
    Gust,
    KaimalTurbulence,
    NoWind,
    SumWind,
    WindSource,
)

Vec3 = tuple[float, float, float]
_Z3: Vec3 = (0.0, 0.0, 0.0)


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
    kind: Literal["none", "constant", "kaimal", "gust", "dryden"]
    speed_m_s: float | None = None
    direction_rad: float | None = None
    up_m_s: float | None = None
    turbulence_intensity: float | None = None
    hub_height_m: float | None = None
    series_duration_s: float | None = None
    sample_dt_s: float | None = None
    frozen_turbulence: bool | None = None
    gusts: tuple[GustConfig, ...] = ()
    wind20_m_s: float | None = None  # Dryden: wind speed at 20 ft (turbulence severity)

    def validate(self) -> None:
        if self.kind in ("none", "gust"):
            _check_fields(self, self.kind, (), ("gusts",))
            if self.kind == "gust" and not self.gusts:
                raise ValueError("key 'gusts': kind 'gust' needs at least one [[wind.gusts]]")
        elif self.kind == "constant":
            _check_fields(self, "constant", ("speed_m_s", "direction_rad"), ("up_m_s", "gusts"))
        elif self.kind == "dryden":
            _check_fields(self, "dryden",
                          ("speed_m_s", "direction_rad", "wind20_m_s", "hub_height_m"),
                          ("series_duration_s", "sample_dt_s", "frozen_turbulence", "gusts"))
        else:
            _check_fields(self, "kaimal",
                          ("speed_m_s", "direction_rad", "turbulence_intensity", "hub_height_m"),
                          ("series_duration_s", "sample_dt_s", "frozen_turbulence", "gusts"))
        require_positive(self, "hub_height_m", "series_duration_s", "sample_dt_s")
        if self.kind in ("kaimal", "dryden") and not self.speed_m_s > 0.0:
            raise ValueError(f"key 'speed_m_s': must be > 0, got {self.speed_m_s!r}")
        require_nonnegative(self, "speed_m_s", "turbulence_intensity", "wind20_m_s")


@dataclass(frozen=True)
class NoiseConfig:
    relative_level: float = 0.0
    position_floor_m: float = 0.1
    velocity_floor_m_s: float = 0.1
    euler_floor_rad: float = 0.01
    omega_floor_rad_s: float = 0.01
    position_ref_ned_m: Vec3 | None = None  # x_ref of the position noise

    def validate(self) -> None:
        require_nonnegative(self, "relative_level", "position_floor_m", "velocity_floor_m_s",
                            "euler_floor_rad", "omega_floor_rad_s")
        if self.relative_level > 0.0 and self.position_ref_ned_m is None:
            raise ValueError("key 'position_ref_ned_m': missing (required when "
                             "relative_level > 0)")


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
    sensors: SensorNoise = field(default_factory=SensorNoise)
    launch: LaunchParams | None = None  # [launch]: start in the tube (sitl.launch_sim)
    interactive: bool = False  # run until stopped (glmav-sitl), unless --duration

    def run_duration_s(self, override_s: float | None = None) -> float:
        """How long glmav-sitl runs: ``override_s`` (--duration), else ``duration_s``, except in
        an interactive world, which runs until stopped (inf), as PX4 SITL does."""
        if override_s is not None:
            return float(override_s)
        return math.inf if self.interactive else self.duration_s

    def validate(self) -> None:
        if self.launch is not None and self.initial.mode != "ground":
            raise ValueError("key 'initial': a [launch] scenario starts in the tube at home, "
                             "[initial] mode must be \"ground\"")
        if not self.duration_s > 0.0:
            raise ValueError(f"key 'duration_s': must be > 0, got {self.duration_s!r}")
        if self.seed < 0:
            raise ValueError(f"key 'seed': must be >= 0, got {self.seed!r}")


class Sources(NamedTuple):
    loads: LoadSource
    wind: WindSource
    noise: MeasurementNoise


def load_scenario(name_or_path: str | Path) -> Scenario:
    """The world part of a packaged scenario by name ("scenario1" .. "scenario4", "ground",
    "hover", ...) or of a scenario file by path (glmav.scenario_file.scenario_path)."""
    return load_part(Scenario, name_or_path, PLAN_KEYS)


def build_loads(cfg: LoadsConfig) -> LoadSource:
    """The load source of a [loads] table."""
    if cfg.kind == "none":
        return NoLoads()
    if cfg.kind == "constant":
        return ConstantLoads(cfg.force_ned_N, cfg.moment_frd_Nm)
    return SineLoads(cfg.force_ned_N, cfg.force_amplitude_N, cfg.moment_frd_Nm,
                     cfg.moment_amplitude_Nm, cfg.omega_rad_s,
                     0.0 if cfg.phase_rad is None else cfg.phase_rad)


#: the [wind] kinds whose source draws from the generator build_wind is given (the others
#: take none)
RANDOM_WIND_KINDS = ("kaimal", "dryden")


def build_wind(cfg: WindConfig, rng: np.random.Generator | None) -> WindSource:
    """The wind source of a [wind] table; Kaimal and Dryden draw their series from ``rng``
    now (:data:`RANDOM_WIND_KINDS`; the other kinds take None)."""
    parts: list[WindSource] = []
    if cfg.kind == "constant":
        parts.append(ConstantWind(cfg.speed_m_s, cfg.direction_rad,
                                  0.0 if cfg.up_m_s is None else cfg.up_m_s))
    elif cfg.kind == "kaimal":
        opt = {k: getattr(cfg, k) for k in ("series_duration_s", "sample_dt_s",
                                            "frozen_turbulence") if getattr(cfg, k) is not None}
        parts.append(KaimalTurbulence(cfg.speed_m_s, cfg.turbulence_intensity, cfg.hub_height_m,
                                      cfg.direction_rad, rng, **opt))
    elif cfg.kind == "dryden":  # hub_height_m: the altitude of the Dryden scale lengths
        opt = {k: getattr(cfg, k) for k in ("series_duration_s", "sample_dt_s",
                                            "frozen_turbulence") if getattr(cfg, k) is not None}
        parts.append(DrydenTurbulence(cfg.speed_m_s, cfg.wind20_m_s, cfg.hub_height_m,
                                      cfg.direction_rad, rng, **opt))
    parts.extend(Gust(g.amplitude_m_s, g.start_s, g.duration_s, g.direction_rad, g.elevation_rad)
                 for g in cfg.gusts)
    if not parts:
        return NoWind()
    return parts[0] if len(parts) == 1 else SumWind(tuple(parts))


def build_noise(scenario: Scenario) -> MeasurementNoise:
    """The measurement noise of a scenario (x_ref for the position: [noise]
    position_ref_ned_m, the NED origin when left out)."""
    n = scenario.noise
    ref = _Z3 if n.position_ref_ned_m is None else n.position_ref_ned_m
    return MeasurementNoise(n.relative_level, n.position_floor_m, n.velocity_floor_m_s,
                            n.euler_floor_rad, n.omega_floor_rad_s, ref)


def build_sources(scenario: Scenario, rng: np.random.Generator) -> Sources:
    """Loads, wind and measurement noise of ``scenario``; random sources draw from ``rng``
    (pass ``np.random.default_rng(scenario.seed)`` to reproduce the scenario's own run)."""
    return Sources(build_loads(scenario.loads), build_wind(scenario.wind, rng),
                   build_noise(scenario))
