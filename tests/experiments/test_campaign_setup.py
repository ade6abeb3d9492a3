"""A chunk's cheap setup against the straightforward one, bit for bit.

``sampling.run_inputs`` (one RunPlan a chunk, the run generators' states computed at once) must
give the RunInputs and values of ``sampling.run_input_reference`` (one replace a change, every
part validated, ``run_rng`` a run), and raise the same SpecError for a run that draws an invalid
vehicle or scenario; ``BatchWorld`` (constants, sources and start states made once per distinct
value) must hold the arrays that a construction run by run gives; ``BatchController``'s vehicle
rows the rows of each run's vehicle. The spec varies every section: vehicle, initial state,
loads, wind (a Dryden speed and a gust) and noise.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control import controller_kernel, registry
from autopilot.control.allocation import Allocator
from autopilot.control.batch import BatchController
from autopilot.control.controller import det_c_eq35
from experiments.campaign.sampling import (
    load_base,
    run_input,
    run_input_reference,
    run_inputs,
    run_rng,
    run_states,
)
from experiments.campaign.spec import SpecError, parse_spec
from sitl.batch import BatchWorld, _Noise, initial_states_reference
from sitl.loads import BatchLoads
from sitl.model import ModelConstants
from sitl.scenario import build_sources
from sitl.wind import BatchWind

SCENARIO = """name = "setup-test"
description = "sine loads, Dryden wind with a gust, noise without its own x_ref"
duration_s = 5.0
seed = 3

[initial]
mode = "airborne"
position_ned_m = [0.0, 0.0, -100.0]

[home]
lat_deg = 47.397742
lon_deg = 8.545594
alt_m = 488.0

[loads]
kind = "sine"
force_ned_N = [1.0, 1.0, 1.0]
force_amplitude_N = [0.2, 0.2, 0.2]
moment_frd_Nm = [1.5e-3, 1.5e-3, 1.5e-3]
moment_amplitude_Nm = [0.3e-3, 0.3e-3, 0.3e-3]
omega_rad_s = 0.5

[wind]
kind = "dryden"
speed_m_s = 6.0
direction_rad = 0.3
wind20_m_s = 10.0
hub_height_m = 100.0
series_duration_s = 60.0

[[wind.gusts]]
amplitude_m_s = 3.0
start_s = 0.5
duration_s = 1.0
direction_rad = 1.0

[noise]
relative_level = 0.0

[start]
mode = "airborne"

[reference]
kind = "hover"
origin_ned_m = [0.0, 0.0, -100.0]
"""

VARY = {
    "vehicle": {"mass_kg": {"dist": "uniform", "low": -0.1, "high": 0.1},
                "jxx_kg_m2": {"dist": "normal", "mean": 0.0, "std": 0.05},
                "rotor_time_constant_s": {"dist": "uniform", "low": 0.002, "high": 0.02,
                                          "mode": "absolute"}},
    "initial": {"position_ned_m": {"dist": "normal", "mean": 0.0, "std": [0.5, 0.5, 0.2],
                                   "mode": "offset"},
                "euler_rad": {"dist": "uniform", "low": -0.05, "high": 0.05, "mode": "offset"}},
    "loads": {"phase_rad": {"dist": "uniform", "low": 0.0, "high": 6.28},
              "force_amplitude_N": {"dist": "uniform", "low": [0.0, 0.1, 0.2],
                                    "high": [0.3, 0.4, 0.5]}},
    "wind": {"speed_m_s": {"dist": "uniform", "low": -0.2, "high": 0.2, "mode": "relative"},
             "gust_amplitude_m_s": {"dist": "normal", "mean": 2.0, "std": 0.5}},
    "noise": {"relative_level": {"dist": "fixed", "value": 0.03}},
}

N = 24


def _spec(tmp_path, vary=VARY, seed=5):
    (tmp_path / "world.toml").write_text(SCENARIO)
    world = str(tmp_path / "world.toml")
    return parse_spec({"campaign": {"controllers": ["robust"], "scenario": world, "samples": N,
                                    "seed": seed, "duration_s": 0.05},
                       "vary": vary}, str(tmp_path / "spec.toml"))


def _same(a, b) -> bool:
    """Equal and with the same float bits (repr is round-trip exact and tells -0.0 apart)."""
    return a == b and repr(a) == repr(b)


def test_run_inputs_are_the_straightforward_runs(tmp_path):
    spec = _spec(tmp_path)
    base = load_base(spec)
    fast = run_inputs(spec, base, range(N))
    for i, (run, values) in enumerate(fast):
        ref_run, ref_values = run_input_reference(spec, base, i)
        assert _same(run, ref_run), i
        assert _same(values, ref_values), i
        assert _same(run_input(spec, base, i), (ref_run, ref_values)), i
    # every section took its draw (the test would not see a section left at its base)
    r0 = fast[0][0]
    assert r0.vehicle_true != base.vehicle_true
    assert r0.scenario.initial != base.scenario.initial
    assert r0.scenario.loads != base.scenario.loads
    assert r0.scenario.wind.speed_m_s != base.scenario.wind.speed_m_s
    assert r0.scenario.wind.gusts[0] != base.scenario.wind.gusts[0]
    assert r0.scenario.noise.position_ref_ned_m == (0.0, 0.0, -100.0)


def test_a_subset_of_indices_gives_the_same_runs(tmp_path):
    """A chunk's runs do not depend on the chunk: indices out of order, repeated, alone."""
    spec = _spec(tmp_path)
    base = load_base(spec)
    idx = [17, 3, 3, 0, 23]
    for i, got in zip(idx, run_inputs(spec, base, np.array(idx)), strict=True):
        assert _same(got, run_input_reference(spec, base, i)), i


@pytest.mark.parametrize("seed", [0, 1, 5, 2**32 - 1, 2**32, 2**63 + 11, 2**128 - 1])
def test_run_states_are_the_run_generators_states(seed):
    idx = list(range(200)) + [2**16, 2**31 - 1, 2**31, 2**32 - 1]
    for i, st in zip(idx, run_states(seed, idx), strict=True):
        rng = run_rng(seed, i)
        assert st == rng.bit_generator.state, (seed, i)
        g = np.random.Generator(np.random.PCG64(0))
        g.bit_generator.state = st
        assert g.random(4).tobytes() == rng.random(4).tobytes()


def test_run_states_decline_what_they_do_not_cover():
    assert run_states(2**128, [0]) is None
    assert run_states(1, [2**32]) is None
    assert run_states(1, [-1]) is None


def _outcome(f, *args):
    try:
        return f(*args)
    except SpecError as exc:
        return ("SpecError", str(exc))


@pytest.mark.parametrize("vary, needle", [
    ({"vehicle": {"mass_kg": {"dist": "uniform", "low": -1.5, "high": 0.5}}},
     "draws an invalid vehicle: key 'mass_kg'"),
    ({"vehicle": {"rotor_time_constant_s": {"dist": "uniform", "low": 0.0, "high": 0.0008,
                                            "mode": "absolute"}}},
     "draws an invalid vehicle: dt = "),
    ({"initial": {"position_ned_m": {"dist": "uniform", "low": [0.0, 0.0, 0.0],
                                     "high": [0.0, 0.0, 200.0], "mode": "offset"}}},
     "draws an invalid scenario: key 'position_ned_m'"),
    ({"wind": {"turbulence_intensity": {"dist": "fixed", "value": 0.1}}},
     "has no turbulence_intensity"),
])
def test_invalid_draws_raise_the_same_spec_error(tmp_path, vary, needle):
    spec = _spec(tmp_path, vary)
    base = load_base(spec)
    outcomes = [(_outcome(run_input, spec, base, i), _outcome(run_input_reference, spec, base, i))
                for i in range(N)]
    for i, (fast, ref) in enumerate(outcomes):
        assert _same(fast, ref), i
    bad = [f for f, _ in outcomes if isinstance(f[0], str)]
    assert bad and all(needle in msg for _, msg in bad)
    with pytest.raises(SpecError, match="invalid|has no"):
        run_inputs(spec, base, range(N))


def _reference_world(scenarios, vehicles, block=64):
    """BatchWorld's parts made run by run (build_sources, initial_state, from_params)."""
    kernel = np.ascontiguousarray(
        np.array([ModelConstants.from_params(v).kernel for v in vehicles], dtype=float).T)
    loads, winds, noises, rngs = [], [], [], []
    for sc in scenarios:
        seeds = np.random.SeedSequence(sc.seed).spawn(3)
        src = build_sources(sc, np.random.default_rng(seeds[0]))
        loads.append(src.loads)
        winds.append(src.wind)
        noises.append(src.noise)
        rngs.append(np.random.default_rng(seeds[1]) if sc.noise.relative_level > 0 else None)
    return (kernel, initial_states_reference(scenarios, vehicles), BatchLoads(loads),
            BatchWind(winds), _Noise(noises, rngs, block))


@pytest.mark.parametrize("shared", [False, True])
def test_batch_world_holds_the_run_by_run_arrays(tmp_path, shared):
    """Varied true vehicles and worlds; or (shared) runs that share the nominal vehicle, an
    equal copy of it, and the base world's loads and noise."""
    spec = _spec(tmp_path)
    base = load_base(spec)
    runs = [r for r, _ in run_inputs(spec, base, range(N))]
    scs = [r.scenario for r in runs]
    vs = [r.vehicle_true for r in runs]
    if shared:
        copy = dataclasses.replace(base.vehicle_nominal)
        vs = [base.vehicle_nominal if i % 2 else copy for i in range(N)]
        scs = [dataclasses.replace(sc, loads=base.scenario.loads, noise=scs[0].noise)
               if i % 3 else sc for i, sc in enumerate(scs)]
    world = BatchWorld(scs, vs)
    kernel, x0, loads, wind, noise = _reference_world(scs, vs)
    assert world.c.kernel.tobytes() == kernel.tobytes()
    assert world.x.tobytes() == x0.tobytes()
    for t in (0.0, 0.7, 3.1):
        for a, b in zip(world.loads.force_moment(t), loads.force_moment(t), strict=True):
            assert a.tobytes() == b.tobytes()
        p = x0[0:3] + t
        assert world.wind.wind_ned(t, p).tobytes() == wind.wind_ned(t, p).tobytes()
    for _ in range(3):  # the same noise streams, step after step
        for a, b in zip(world.noise.measure(x0), noise.measure(x0), strict=True):
            assert a.tobytes() == b.tobytes()


def test_batch_controller_rows_are_each_runs_vehicle(tmp_path):
    spec = _spec(tmp_path)
    base = load_base(spec)
    runs = [r for r, _ in run_inputs(spec, base, range(N))]
    vs = [r.vehicle_true for r in runs] + [base.vehicle_nominal] * 3 + [
        dataclasses.replace(base.vehicle_nominal)]
    gains = registry.select("robust").gains
    ctrl = BatchController(vs, gains)
    rows = np.array([controller_kernel.vehicle_row(
        Allocator(v, "exact"), v.mass_kg, v.gravity_m_s2,
        (v.jxx_kg_m2, v.jyy_kg_m2, v.jzz_kg_m2),
        abs(det_c_eq35(v.weight_N, 0.0, 0.0, v.mass_kg, v.jxx_kg_m2, v.jyy_kg_m2,
                       v.jzz_kg_m2))) for v in vs])
    assert ctrl._veh.tobytes() == rows.tobytes()
    assert ctrl._veh_t.tobytes() == np.ascontiguousarray(rows.T).tobytes()
