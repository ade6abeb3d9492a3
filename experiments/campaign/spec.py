"""Campaign spec files: what to fly, how often, what to vary and what counts as a success.

A spec is a TOML file, read strictly: an unknown table or key, a wrong type or a bad value is a
:class:`SpecError` whose message names the key (``vary.vehicle.mass_kg.high: ...``), and the CLI
prints it on one line and exits 2. Units are in the key names, as everywhere.

::

    [campaign]
    name = "robust-vs-paper"        # optional, default: the file's stem
    controllers = ["paper", "robust"]   # registry names, or your own law: "mypkg.mylaw:MyLaw"
    scenario = "scenario2"          # base scenario: packaged name or a scenario TOML path
    samples = 200                   # runs per controller (each run flies every controller)
    seed = 1
    duration_s = 20.0               # optional, default: the scenario's duration
    after_s = 10.0                  # metrics window starts here (glmav-paper's default)
    chunk_runs = 1024               # runs per task (a batch of the batched engine)

    [criteria]                      # success: every listed metric <= its bound; not crashed
    rms_position_error_m = 0.05
    singular_fraction = 0.0

    [vary.vehicle]                  # the TRUE vehicle (sitl); the autopilot keeps its nominal
    mass_kg = { dist = "uniform", low = -0.1, high = 0.1 }     # relative (default): x (1 + d)
    rotor_time_constant_s = { dist = "uniform", low = 0.0, high = 0.02, mode = "absolute" }
    [vary.initial]                  # position_ned_m, velocity_ned_m_s, euler_rad, omega_frd_rad_s
    euler_rad = { dist = "normal", mean = 0.0, std = [0.05, 0.05, 0.0], mode = "offset" }
    [vary.loads]                    # Eq. 47: force_ned_N, force_amplitude_N, moment_frd_Nm,
                                    # moment_amplitude_Nm, omega_rad_s, phase_rad
    [vary.wind]                     # speed_m_s, direction_rad, turbulence_intensity,
                                    # hub_height_m, wind20_m_s (Dryden), gust_amplitude_m_s,
                                    # gust_start_s, gust_duration_s, gust_direction_rad
    [vary.noise]                    # relative_level

    [sweep]                         # optional: glmav-campaign --sweep
    variable = "wind.speed_m_s"     # a key of [vary] (section.key)
    intensities = [0.25, 0.5, 1.0, 1.5, 2.0]
    min_success = 0.9               # stop once every controller is below this success rate

Distributions: ``uniform`` (low, high), ``normal`` (mean, std), ``fixed`` (value); each
parameter a number or, for a vector key, a list of 3 (one per component, drawn independently).
``mode``: ``relative`` (value = base (1 + d), the default for vehicle keys), ``absolute``
(value = d, the default elsewhere), ``offset`` (value = base + d). A sweep intensity s scales the
distribution's parameters (low, high, mean, std, value) by s.

The mass and inertia of the NOMINAL vehicle are those of the autopilot's file; varying the true
vehicle is what makes the model wrong. Keys the base scenario's kind does not have (a wind
speed with no wind, a load amplitude with no loads of kind sine) are an error naming the key,
except loads of kind none/constant, which become sines of zero amplitude (the same flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from glmav.config import ConfigError, read_toml

VEHICLE_KEYS = ("mass_kg", "jxx_kg_m2", "jyy_kg_m2", "jzz_kg_m2", "alpha_N_s2_per_rad2",
                "beta_N_s2_per_rad2", "gamma1_Nm_s2_per_rad2", "gamma2_Nm_s2_per_rad2",
                "sigma_efficiency", "cx_drag", "cy_drag", "cz_drag", "rotor_time_constant_s",
                "air_density_kg_m3")
INITIAL_KEYS = ("position_ned_m", "velocity_ned_m_s", "euler_rad", "omega_frd_rad_s")
LOAD_KEYS = ("force_ned_N", "force_amplitude_N", "moment_frd_Nm", "moment_amplitude_Nm",
             "omega_rad_s", "phase_rad")
WIND_KEYS = ("speed_m_s", "direction_rad", "turbulence_intensity", "hub_height_m",
             "wind20_m_s", "gust_amplitude_m_s", "gust_start_s", "gust_duration_s",
             "gust_direction_rad")
NOISE_KEYS = ("relative_level",)
SECTIONS = {"vehicle": VEHICLE_KEYS, "initial": INITIAL_KEYS, "loads": LOAD_KEYS,
            "wind": WIND_KEYS, "noise": NOISE_KEYS}
VECTOR_KEYS = set(INITIAL_KEYS) | {"force_ned_N", "force_amplitude_N", "moment_frd_Nm",
                                   "moment_amplitude_Nm"}
DISTS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "fixed": ("value",)}
MODES = ("relative", "absolute", "offset")


class SpecError(ConfigError):
    """A bad campaign spec; the message names the key and the problem."""


@dataclass(frozen=True)
class Variable:
    """One sampled variable: ``section.key`` with a distribution."""

    section: str
    key: str
    dist: str
    params: dict[str, Any]  # parameter name -> float or 3 floats
    mode: str

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}"

    @property
    def size(self) -> int:
        return 3 if self.key in VECTOR_KEYS else 1

    def columns(self) -> list[str]:
        """Column names in the run table: ``section.key`` or ``section.key[i]``."""
        return [self.name] if self.size == 1 else [f"{self.name}[{i}]" for i in range(3)]

    def scaled(self, s: float) -> Variable:
        """The distribution with every parameter multiplied by ``s`` (a sweep intensity)."""
        def sc(v):
            return [s * x for x in v] if isinstance(v, list) else s * v
        return Variable(self.section, self.key, self.dist,
                        {k: sc(v) for k, v in self.params.items()}, self.mode)


@dataclass(frozen=True)
class Sweep:
    variable: str
    intensities: tuple[float, ...]
    min_success: float


@dataclass(frozen=True)
class Spec:
    name: str
    controllers: tuple[str, ...]
    scenario: str
    samples: int
    seed: int
    duration_s: float | None
    after_s: float
    chunk_runs: int
    criteria: dict[str, float]
    variables: tuple[Variable, ...]
    sweep: Sweep | None = None
    source: str = "<spec>"
    base_dir: Path = field(default_factory=Path)


def _err(key: str, problem: str) -> SpecError:
    return SpecError(f"{key}: {problem}")


def _num(v: Any, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(key, f"expected a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise _err(key, f"must be finite, got {v!r}")
    return x


def _int(v: Any, key: str, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _err(key, f"expected an integer, got {v!r}")
    if v < lo:
        raise _err(key, f"must be >= {lo}, got {v}")
    return v


def _known(table: dict, allowed, where: str) -> None:
    for k in table:
        if k not in allowed:
            raise _err(f"{where}.{k}" if where else k,
                       f"unknown key (known: {', '.join(allowed)})")


def _param(v: Any, key: str, vector: bool):
    if isinstance(v, list):
        if not vector:
            raise _err(key, "expected a number (this key is a scalar)")
        if len(v) != 3:
            raise _err(key, f"expected 3 components, got {len(v)}")
        return [_num(x, f"{key}[{i}]") for i, x in enumerate(v)]
    return _num(v, key)


def _variable(section: str, key: str, t: Any) -> Variable:
    where = f"vary.{section}.{key}"
    if not isinstance(t, dict):
        raise _err(where, "expected a table like { dist = \"uniform\", low = ..., high = ... }")
    dist = t.get("dist")
    if dist not in DISTS:
        raise _err(f"{where}.dist", f"must be one of {', '.join(DISTS)}, got {dist!r}")
    mode = t.get("mode", "relative" if section == "vehicle" else "absolute")
    if mode not in MODES:
        raise _err(f"{where}.mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    names = DISTS[dist]
    _known(t, ("dist", "mode") + names, where)
    vector = key in VECTOR_KEYS
    params = {}
    for p in names:
        if p not in t:
            raise _err(f"{where}.{p}", f"missing (required by dist {dist!r})")
        params[p] = _param(t[p], f"{where}.{p}", vector)
    if dist == "uniform":
        lo, hi = (v if isinstance(v, list) else [v] * 3 for v in (params["low"], params["high"]))
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise _err(f"{where}.high", "must be >= low")
    if dist == "normal":
        std = params["std"]
        if any(s < 0.0 for s in (std if isinstance(std, list) else [std])):
            raise _err(f"{where}.std", "must be >= 0")
    return Variable(section, key, dist, params, mode)


def parse_spec(table: dict[str, Any], source: str = "<spec>",
               base_dir: Path | None = None) -> Spec:
    """A :class:`Spec` from a parsed TOML table (module doc), strictly."""
    _known(table, ("campaign", "criteria", "vary", "sweep"), "")
    c = table.get("campaign")
    if not isinstance(c, dict):
        raise _err("campaign", "missing table [campaign]")
    allowed = ("name", "controllers", "scenario", "samples", "seed", "duration_s", "after_s",
               "chunk_runs")
    _known(c, allowed, "campaign")
    for req in ("controllers", "scenario", "samples", "seed"):
        if req not in c:
            raise _err(f"campaign.{req}", "missing")
    ctrl = c["controllers"]
    if not isinstance(ctrl, list) or not ctrl or not all(isinstance(x, str) for x in ctrl):
        raise _err("campaign.controllers", "expected a non-empty list of controller names")
    from autopilot.control import registry

    for x in ctrl:  # a built-in name, or a law of your own (module:Class, entry point)
        try:
            registry.check_name(x)
        except ValueError as exc:
            raise _err("campaign.controllers", str(exc)) from None
    if len(set(ctrl)) != len(ctrl):
        raise _err("campaign.controllers", "a controller is listed twice")
    if not isinstance(c["scenario"], str):
        raise _err("campaign.scenario", "expected a scenario name or path")
    duration = c.get("duration_s")
    if duration is not None and not _num(duration, "campaign.duration_s") > 0.0:
        raise _err("campaign.duration_s", "must be > 0")
    after = _num(c.get("after_s", 10.0), "campaign.after_s")
    if after < 0.0:
        raise _err("campaign.after_s", "must be >= 0")
    crit = table.get("criteria", {})
    if not isinstance(crit, dict):
        raise _err("criteria", "expected a table of metric = upper bound")
    from experiments.campaign.engine import METRIC_KEYS

    criteria = {}
    for k, v in crit.items():
        if k not in METRIC_KEYS:
            raise _err(f"criteria.{k}", f"unknown metric (known: {', '.join(METRIC_KEYS)})")
        criteria[k] = _num(v, f"criteria.{k}")
    vary = table.get("vary", {})
    if not isinstance(vary, dict):
        raise _err("vary", "expected tables [vary.SECTION]")
    _known(vary, tuple(SECTIONS), "vary")
    variables = []
    for section, keys in vary.items():
        if not isinstance(keys, dict):
            raise _err(f"vary.{section}", "expected a table")
        _known(keys, SECTIONS[section], f"vary.{section}")
        variables += [_variable(section, k, t) for k, t in keys.items()]
    sweep = None
    if "sweep" in table:
        s = table["sweep"]
        if not isinstance(s, dict):
            raise _err("sweep", "expected a table")
        _known(s, ("variable", "intensities", "min_success"), "sweep")
        for req in ("variable", "intensities"):
            if req not in s:
                raise _err(f"sweep.{req}", "missing")
        names = [v.name for v in variables]
        if s["variable"] not in names:
            raise _err("sweep.variable", f"{s['variable']!r} is not a key of [vary] "
                                         f"(varied: {', '.join(names) or 'none'})")
        ints = s["intensities"]
        if not isinstance(ints, list) or not ints:
            raise _err("sweep.intensities", "expected a non-empty list of numbers")
        vals = tuple(_num(x, "sweep.intensities") for x in ints)
        if any(b <= a for a, b in zip(vals, vals[1:], strict=False)) or vals[0] < 0.0:
            raise _err("sweep.intensities", "must be >= 0 and increasing")
        ms = _num(s.get("min_success", 0.9), "sweep.min_success")
        if not 0.0 <= ms <= 1.0:
            raise _err("sweep.min_success", "must lie in [0, 1]")
        sweep = Sweep(s["variable"], vals, ms)
    name = c.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise _err("campaign.name", "expected a non-empty string")
    return Spec(name, tuple(ctrl), c["scenario"], _int(c["samples"], "campaign.samples", 1),
                _int(c["seed"], "campaign.seed", 0),
                None if duration is None else float(duration), after,
                _int(c.get("chunk_runs", 1024), "campaign.chunk_runs", 1), criteria,
                tuple(variables), sweep, source, base_dir or Path("."))


def load_spec(path: str | Path) -> Spec:
    """Read and check a spec file (:func:`parse_spec`); errors are :class:`SpecError`."""
    p = Path(path)
    try:
        table = read_toml(p)
    except ConfigError as exc:
        raise SpecError(str(exc)) from None
    return parse_spec(table, str(p), p.parent)
