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

A chunk's runs come from :func:`run_inputs`: what the runs share is made once (:class:`RunPlan`:
each variable's draw and base value, the base's sine-load table, the validation of the parts a
run does not change) and each run's generator is one generator put in the run's state
(:func:`run_states`, every run's SeedSequence and PCG64 seeding computed at once), ~5x cheaper
than :func:`run_input_reference`, the straightforward construction, whose values it gives bit
for bit (tests/experiments/test_campaign_setup.py).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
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
from sitl.model import DT_S, check_step_size, check_vehicle_step_size, model_constants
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


def run_input_reference(spec: Spec, base: Base, index: int,
                        variables: tuple[Variable, ...] | None = None
                        ) -> tuple[RunInput, dict[str, Any]]:
    """Run ``index`` as a RunInput plus the values its variables took (for the run table),
    built straightforwardly: one ``dataclasses.replace`` a change, every part validated
    (:func:`run_inputs` gives the same values at a fraction of the cost)."""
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


# --- the same runs, cheaply: what does not depend on the run computed once a chunk ----------


def run_input(spec: Spec, base: Base, index: int,
              variables: tuple[Variable, ...] | None = None) -> tuple[RunInput, dict[str, Any]]:
    """Run ``index`` as a RunInput plus the values its variables took (for the run table):
    :func:`run_inputs` of one run."""
    return run_inputs(spec, base, (index,), variables)[0]


def run_inputs(spec: Spec, base: Base, indices,
               variables: tuple[Variable, ...] | None = None
               ) -> list[tuple[RunInput, dict[str, Any]]]:
    """:func:`run_input_reference` of every run in ``indices``, the same values (the same
    draws from the same generators in the same order, the same dataclasses, the same
    SpecError for a run that draws an invalid vehicle or scenario;
    tests/experiments/test_campaign_setup.py), built by a :class:`RunPlan` made once, each
    run's generator one generator put in the run's state (:func:`run_states`)."""
    plan = RunPlan(spec, base, spec.variables if variables is None else variables)
    idx = [int(i) for i in indices]
    # a few runs (a replay, one run_input): their own generators cost less than the arrays
    states = run_states(spec.seed, idx) if len(idx) >= 16 else None
    if states is None:
        return [plan.run(i, run_rng(spec.seed, i)) for i in idx]
    bitgen = np.random.PCG64(0)
    rng = np.random.Generator(bitgen)
    out = []
    for i, st in zip(idx, states, strict=True):
        bitgen.state = st
        out.append(plan.run(i, rng))
    return out


# numpy's SeedSequence (numpy/random/bit_generator.pyx) and PCG64 seeding
# (numpy/random/src/pcg64: pcg64_set_seed, pcg_setseq_128_srandom_r), for run_states
_M32, _M128 = 0xFFFFFFFF, (1 << 128) - 1
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R, _POOL = 0xCA01F9DD, 0x4973F715, 4
_PCG_MULT = 0x2360ED051FC65DA44385DF649FCCF645


def _mix(x, y):
    r = (_MIX_L * x - _MIX_R * y) & _M32
    return r ^ (r >> 16)


def run_states(seed: int, indices: Sequence[int]) -> list[dict] | None:
    """The ``bit_generator.state`` of :func:`run_rng` ``(seed, i)`` for every ``i`` of
    ``indices`` (None where this does not apply: a seed of more than 128 bits, an index
    outside [0, 2**32)), computed for all of them at once. The run's SeedSequence entropy is
    the seed's four 32-bit words then the index's word: the pool after the first four is the
    same for every run, the fifth word's mixing and ``generate_state(4, uint64)`` are done
    over the indices as arrays, then PCG64's seeding in 128-bit integers.
    tests/experiments/test_campaign_setup.py holds it to ``run_rng`` for many seeds and
    indices."""
    if seed < 0 or seed >= 1 << 128 or any(not 0 <= i <= _M32 for i in indices):
        return None
    ent = [(seed >> (32 * k)) & _M32 for k in range(_POOL)]
    h = _INIT_A
    consts = []  # (xor, multiplier) of each hashmix, in call order

    def hashmix(v: int) -> int:
        nonlocal h
        hm = (h * _MULT_A) & _M32
        consts.append((h, hm))
        h = hm
        v = ((v ^ consts[-1][0]) * hm) & _M32
        return v ^ (v >> 16)

    pool = [hashmix(e) for e in ent]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = _mix(pool[dst], hashmix(pool[src]))
    consts.clear()
    for _ in range(_POOL):  # the index word's hashmix constants
        hashmix(0)
    e = np.asarray(indices, dtype=np.uint64)
    mixed = []
    for dst in range(_POOL):
        x, m = consts[dst]
        v = ((e ^ np.uint64(x)) * np.uint64(m)) & np.uint64(_M32)
        v ^= v >> np.uint64(16)
        r = (np.uint64(_MIX_L) * np.uint64(pool[dst]) - np.uint64(_MIX_R) * v) \
            & np.uint64(_M32)
        mixed.append(r ^ (r >> np.uint64(16)))
    hc, words = _INIT_B, []
    for dst in range(8):  # generate_state(4, np.uint64): 8 words, little-endian pairs
        x = hc
        hc = (hc * _MULT_B) & _M32
        v = ((mixed[dst % _POOL] ^ np.uint64(x)) * np.uint64(hc)) & np.uint64(_M32)
        words.append((v ^ (v >> np.uint64(16))).tolist())
    out = []
    for w in zip(*words, strict=True):
        s = ((w[1] << 32 | w[0]) << 64) | (w[3] << 32 | w[2])
        inc = ((((w[5] << 32 | w[4]) << 64) | (w[7] << 32 | w[6])) << 1 | 1) & _M128
        state = ((inc + s) * _PCG_MULT + inc) & _M128
        out.append({"bit_generator": "PCG64", "state": {"state": state, "inc": inc},
                    "has_uint32": 0, "uinteger": 0})
    return out


def _with(obj, changes: dict[str, Any]):
    """``dataclasses.replace(obj, **changes)`` for a frozen dataclass whose ``__init__`` only
    stores its fields (no ``__post_init__``, no ``init=False`` field): the fields copied, the
    changed ones set, without calling ``__init__`` (~10x cheaper)."""
    new = object.__new__(obj.__class__)
    d = new.__dict__
    d.update(obj.__dict__)
    d.update(changes)
    return new


@functools.cache
def _replacer(cls):
    """:func:`_with` when ``cls`` is a plain field holder, else ``dataclasses.replace``."""
    plain = (dataclasses.is_dataclass(cls) and not hasattr(cls, "__post_init__")
             and not hasattr(cls, "__slots__")
             and all(f.init for f in dataclasses.fields(cls)))
    return _with if plain else (lambda obj, changes: dataclasses.replace(obj, **changes))


def _scalar_draw(v: Variable):
    """``lambda rng: _draw(v, rng)`` for a scalar variable, its parameters read once: a
    uniform is ``low + (high - low) * rng.random()`` and a normal ``mean + std *
    rng.standard_normal()``, numpy's own expressions for ``uniform`` and ``normal`` (the same
    double from the same generator state; held by the setup test) where their arguments are
    finite, else the calls themselves."""
    q = {k: float(x) for k, x in v.params.items()}
    if v.dist == "uniform":
        lo, hi = q["low"], q["high"]
        rg = hi - lo
        if math.isfinite(lo) and math.isfinite(rg) and rg >= 0.0:
            return lambda rng: lo + rg * rng.random()
        return lambda rng: float(rng.uniform(lo, hi))
    if v.dist == "normal":
        mu, sd = q["mean"], q["std"]
        if math.isfinite(mu) and math.isfinite(sd) and sd >= 0.0:
            return lambda rng: mu + sd * rng.standard_normal()
        return lambda rng: float(rng.normal(mu, sd))
    value = q["value"]
    return lambda rng: value


def _applier(v: Variable, b):
    """``lambda d: _apply(v, b, d)`` for variable ``v`` on base value ``b``."""
    mode = v.mode
    if v.size == 3:
        bs = list(b)
        return lambda d: tuple(_apply1(mode, bi, di) for bi, di in zip(bs, d, strict=True))
    bf = float(b)
    if mode == "relative":
        return lambda d: bf * (1.0 + d)
    if mode == "offset":
        return lambda d: bf + d
    return lambda d: d


class RunPlan:
    """What every run of ``(spec, base, variables)`` shares, made once: each variable's draw
    and base value, the base's sine-load table, which parts of the world a run changes, and
    the validation of the parts it leaves as they are. :meth:`run` is then
    :func:`run_input_reference` of one run: the draws, one replace a changed part, the
    validation of the changed parts only."""

    _PARTS = ("initial", "loads", "wind", "noise")

    def __init__(self, spec: Spec, base: Base, variables: tuple[Variable, ...]) -> None:
        self.seed, self.base = spec.seed, base
        sc, vt = base.scenario, base.vehicle_true
        self.error: SpecError | None = None  # the reference raises it after the draws
        sections = {v.section for v in variables}
        lc = _sine_loads(sc) if "loads" in sections else None
        self.vars: list[tuple] = []
        for v in variables:
            draw1 = _scalar_draw(v) if v.size == 1 and not any(
                isinstance(x, list) for x in v.params.values()) else (
                lambda rng, v=v: _draw_broadcast(v, rng))
            target, key, b = v.section, v.key, None
            if v.section == "vehicle":
                b = getattr(vt, v.key)
            elif v.section == "initial":
                b = getattr(sc.initial, v.key)
            elif v.section == "loads":
                b = getattr(lc, v.key)
            elif v.section == "wind":
                if v.key.startswith("gust_"):
                    if not sc.wind.gusts:
                        self._fail(f"vary.wind.{v.key}: the base scenario has no "
                                   "[[wind.gusts]]")
                        continue
                    target, key = "gust", v.key[len("gust_"):]
                    b = getattr(sc.wind.gusts[0], key)
                else:
                    b = getattr(sc.wind, v.key, None)
                    if b is None:
                        self._fail(f"vary.wind.{v.key}: the base scenario's wind (kind "
                                   f"{sc.wind.kind!r}) has no {v.key}")
                        continue
            else:
                b = getattr(sc.noise, v.key)
            self.vars.append((v.name, draw1, target, key, _applier(v, b)))
        self.draws = tuple(d for _, d, _, _, _ in self.vars)
        self.vehicle = "vehicle" in sections
        self.sine_loads = lc
        self.changed = {p: any(t == p or (p == "wind" and t == "gust")
                               for _, _, t, _, _ in self.vars) for p in self._PARTS}
        # the parts a run leaves as the base has them: validated once (the reference
        # validates them every run, with the same outcome)
        self.kept_error: dict[str, str] = {}
        for p in self._PARTS:
            if not self.changed[p]:
                try:
                    getattr(sc, p).validate()
                except ValueError as exc:
                    self.kept_error[p] = str(exc)
        self.replace = {c: _replacer(c) for c in (type(vt), type(sc), type(sc.initial),
                                                  type(sc.loads), type(sc.wind),
                                                  type(sc.noise))}
        self.gust_replace = _replacer(type(sc.wind.gusts[0])) if sc.wind.gusts else None
        self.noise_ref = base.plan.reference.origin_ned_m

    def _fail(self, msg: str) -> None:
        if self.error is None:
            self.error = SpecError(msg)

    def run(self, index: int, rng: np.random.Generator) -> tuple[RunInput, dict[str, Any]]:
        """Run ``index`` from ``rng``, its generator (:func:`run_rng`, or one in its state):
        :func:`run_input_reference` (class doc)."""
        seed = int(rng.integers(0, 2**32 - 1))
        ds = [d(rng) for d in self.draws]
        if self.error is not None:
            raise self.error
        base = self.base
        sc, vt = base.scenario, base.vehicle_true
        rep = self.replace
        parts: dict[str, dict[str, Any]] = {"vehicle": {}, "initial": {}, "loads": {},
                                            "wind": {}, "gust": {}, "noise": {}}
        values: dict[str, Any] = {}
        for (name, _, target, key, apply), d in zip(self.vars, ds, strict=True):
            val = apply(d)
            parts[target][key] = val
            values[name] = val
        if self.vehicle:
            vt = rep[type(vt)](vt, parts["vehicle"])
            try:
                vt.validate()
                check_vehicle_step_size(vt, DT_S)
            except ValueError as exc:
                raise SpecError(f"vary.vehicle: run {index} draws an invalid vehicle: {exc}"
                                ) from None
        new: dict[str, Any] = {}
        if parts["initial"]:
            new["initial"] = rep[type(sc.initial)](sc.initial, parts["initial"])
        if parts["loads"]:
            lc = self.sine_loads
            new["loads"] = rep[type(lc)](lc, parts["loads"])
        if parts["wind"] or parts["gust"]:
            w = sc.wind
            if parts["wind"]:
                w = rep[type(w)](w, parts["wind"])
            if parts["gust"]:
                g = parts["gust"]
                gr = self.gust_replace
                w = rep[type(w)](w, {"gusts": tuple(gr(x, g) for x in w.gusts)})
            new["wind"] = w
        if parts["noise"]:
            nz = parts["noise"]
            if sc.noise.position_ref_ned_m is None:
                nz = {**nz, "position_ref_ned_m": self.noise_ref}
            new["noise"] = rep[type(sc.noise)](sc.noise, nz)
        new["seed"], new["duration_s"] = seed, base.duration_s
        sc = rep[type(sc)](sc, new)
        try:
            for p in self._PARTS:
                if p in new:
                    new[p].validate()
                elif p in self.kept_error:
                    raise ValueError(self.kept_error[p])
        except ValueError as exc:
            raise SpecError(f"vary: run {index} draws an invalid scenario: {exc}") from None
        return RunInput(sc, base.plan, vt, base.vehicle_nominal), values
