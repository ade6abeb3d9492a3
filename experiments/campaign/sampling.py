"""Draw the runs of a campaign: one generator per run, independent of chunks and workers.

Run ``i`` draws from ``numpy.random.default_rng(SeedSequence(spec.seed, spawn_key=(i,)))``:
first the world's seed (the scenario seed its simulator splits into wind, noise and sensor
streams), then every variable of the spec in the order the spec lists them. So run ``i`` is the
same flight whichever chunk, worker or controller flies it (every controller flies the same
worlds: common random numbers), and :func:`run_input` rebuilds it from ``(spec, i)`` alone.

The values become a :class:`experiments.campaign.engine.RunInput`: the base scenario's world with
the sampled initial state, loads, wind, noise and seed; the base flight plan; the TRUE vehicle
(the simulator's file with the sampled vehicle keys); the NOMINAL vehicle (the autopilot's file,
unchanged). Series wind sources (Kaimal, Dryden) are synthesised over
``min(base, max(60 s, 2 x duration))`` so that every run's own series stays small (a chunk holds
one per run); the replay files carry that value, so a replay flies the same wind.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.navigation.flight_plan import FlightPlan, load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign.engine import RunInput
from experiments.campaign.spec import Spec, SpecError, Variable
from glmav.config import ConfigError
from glmav.params import VehicleParams
from sitl.model import DT_S, check_step_size, model_constants
from sitl.scenario import Scenario, load_scenario
from sitl.vehicle import load_true_vehicle

SERIES_MIN_S = 60.0


@dataclass(frozen=True)
class Base:
    """What every run starts from: the base world and plan, the two vehicle files."""

    scenario: Scenario
    plan: FlightPlan
    vehicle_true: VehicleParams
    vehicle_nominal: VehicleParams
    duration_s: float


def scenario_ref(spec: Spec) -> str | Path:
    """The base scenario as ``load_scenario`` takes it (paths relative to the spec file)."""
    s = spec.scenario
    if s.endswith(".toml") or "/" in s:
        p = Path(s)
        return p if p.is_absolute() else spec.base_dir / p
    return s


def load_base(spec: Spec) -> Base:
    """The base of a spec; a missing or bad scenario is a SpecError naming campaign.scenario."""
    ref = scenario_ref(spec)
    try:
        sc, plan = load_scenario(ref), load_flight_plan(ref)
        vt, vn = load_true_vehicle(), load_nominal_vehicle()
    except (ConfigError, ValueError) as exc:
        raise SpecError(f"campaign.scenario: {exc}") from None
    duration = sc.duration_s if spec.duration_s is None else spec.duration_s
    if sc.wind.kind in ("kaimal", "dryden"):
        cap = max(SERIES_MIN_S, 2.0 * duration)
        base_len = sc.wind.series_duration_s if sc.wind.series_duration_s is not None else 1200.0
        sc = dataclasses.replace(sc, wind=dataclasses.replace(
            sc.wind, series_duration_s=min(base_len, cap)))
    return Base(sc, plan, vt, vn, duration)


def run_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of run ``index`` (module doc)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def _draw(v: Variable, rng: np.random.Generator):
    n = v.size
    if n == 1 and not any(isinstance(x, list) for x in v.params.values()):
        # a scalar: the same draw as from the (1,) arrays below (one double, or one normal,
        # from the generator), without building them (~40 us a draw)
        q = {k: float(x) for k, x in v.params.items()}
        if v.dist == "uniform":
            return float(rng.uniform(q["low"], q["high"]))
        if v.dist == "normal":
            return float(rng.normal(q["mean"], q["std"]))
        return q["value"]
    return _draw_broadcast(v, rng)


def _draw_broadcast(v: Variable, rng: np.random.Generator):
    """:func:`_draw` through (n,) parameter arrays (the vectors' path; for a scalar the same
    value as the scalar path, tests/experiments/test_campaign_draws.py)."""
    n = v.size
    p = {k: np.broadcast_to(np.asarray(x, dtype=float), (n,)) for k, x in v.params.items()}
    if v.dist == "uniform":
        d = rng.uniform(p["low"], p["high"])
    elif v.dist == "normal":
        d = rng.normal(p["mean"], p["std"])
    else:
        d = p["value"].copy()
    return [float(x) for x in d] if n == 3 else float(d[0])


def draw(spec: Spec, index: int, variables: tuple[Variable, ...] | None = None
         ) -> tuple[int, dict[str, Any]]:
    """(world seed, variable name -> drawn value d) of run ``index``."""
    rng = run_rng(spec.seed, index)
    seed = int(rng.integers(0, 2**32 - 1))
    return seed, {v.name: _draw(v, rng) for v in (spec.variables if variables is None
                                                  else variables)}


def _apply(v: Variable, base, d):
    """Value of variable ``v`` from its base value and the drawn ``d`` (mode)."""
    if isinstance(d, list):
        b = list(base)
        return tuple(_apply1(v.mode, bi, di) for bi, di in zip(b, d, strict=True))
    return _apply1(v.mode, float(base), d)


def _apply1(mode: str, b: float, d: float) -> float:
    if mode == "relative":
        return b * (1.0 + d)
    if mode == "offset":
        return b + d
    return d


def run_input(spec: Spec, base: Base, index: int,
              variables: tuple[Variable, ...] | None = None) -> tuple[RunInput, dict[str, Any]]:
    """Run ``index`` as a RunInput plus the values its variables took (for the run table)."""
    seed, drawn = draw(spec, index, variables)
    vs = spec.variables if variables is None else variables
    sc, vt = base.scenario, base.vehicle_true
    veh: dict[str, float] = {}
    ini: dict[str, tuple] = {}
    loads: dict[str, Any] = {}
    wind: dict[str, Any] = {}
    gust: dict[str, float] = {}
    noise: dict[str, float] = {}
    values: dict[str, Any] = {}
    for v in vs:
        d = drawn[v.name]
        if v.section == "vehicle":
            val = _apply(v, getattr(vt, v.key), d)
            veh[v.key] = val
        elif v.section == "initial":
            val = _apply(v, getattr(sc.initial, v.key), d)
            ini[v.key] = val
        elif v.section == "loads":
            lc = _sine_loads(sc)
            val = _apply(v, getattr(lc, v.key), d)
            loads[v.key] = val
        elif v.section == "wind":
            if v.key.startswith("gust_"):
                if not sc.wind.gusts:
                    raise SpecError(f"vary.wind.{v.key}: the base scenario has no "
                                    "[[wind.gusts]]")
                k = v.key[len("gust_"):]
                val = _apply(v, getattr(sc.wind.gusts[0], k), d)
                gust[k] = val
            else:
                b = getattr(sc.wind, v.key, None)
                if b is None:
                    raise SpecError(f"vary.wind.{v.key}: the base scenario's wind (kind "
                                    f"{sc.wind.kind!r}) has no {v.key}")
                val = _apply(v, b, d)
                wind[v.key] = val
        else:
            val = _apply(v, getattr(sc.noise, v.key), d)
            noise[v.key] = val
        values[v.name] = val
    if veh:
        vt = dataclasses.replace(vt, **veh)
        try:
            vt.validate()
            check_step_size(model_constants(vt), DT_S)
        except ValueError as exc:
            raise SpecError(f"vary.vehicle: run {index} draws an invalid vehicle: {exc}") from None
    if ini:
        sc = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, **ini))
    if loads:
        sc = dataclasses.replace(sc, loads=dataclasses.replace(_sine_loads(sc), **loads))
    if wind or gust:
        w = dataclasses.replace(sc.wind, **wind)
        if gust:
            w = dataclasses.replace(w, gusts=tuple(dataclasses.replace(g, **gust)
                                                   for g in w.gusts))
        sc = dataclasses.replace(sc, wind=w)
    if noise:
        nz = dataclasses.replace(sc.noise, **noise)
        if nz.position_ref_ned_m is None:
            nz = dataclasses.replace(nz, position_ref_ned_m=base.plan.reference.origin_ned_m)
        sc = dataclasses.replace(sc, noise=nz)
    sc = dataclasses.replace(sc, seed=seed, duration_s=base.duration_s)
    try:
        for part in (sc.initial, sc.loads, sc.wind, sc.noise):
            part.validate()
    except ValueError as exc:
        raise SpecError(f"vary: run {index} draws an invalid scenario: {exc}") from None
    return RunInput(sc, base.plan, vt, base.vehicle_nominal), values


def _sine_loads(sc: Scenario):
    """The scenario's loads as a sine table (none / constant are zero-amplitude sines)."""
    lc = sc.loads
    if lc.kind == "sine":
        return dataclasses.replace(lc, phase_rad=0.0 if lc.phase_rad is None else lc.phase_rad)
    z = (0.0, 0.0, 0.0)
    f = z if lc.force_ned_N is None else lc.force_ned_N
    m = z if lc.moment_frd_Nm is None else lc.moment_frd_Nm
    return dataclasses.replace(lc, kind="sine", force_ned_N=f, moment_frd_Nm=m,
                               force_amplitude_N=z, moment_amplitude_Nm=z, omega_rad_s=0.0,
                               phase_rad=0.0)
