"""The batched flight compiled whole (experiments.campaign.fused) against the per-step loop of
experiments.campaign.engine.fly_batch: the same metrics, crash flags and reasons, bit for bit.

Cases: every law on Scenario 2 with sampled vehicles and loads, over chunks that do not divide
the batch on two threads and in one chunk on one; runs flown into the ground (hover, true
vehicles up to 9x the nominal mass); a run whose state is not finite from the first step (the
divergence check freezes it); measurement noise on some runs of a batch, over several blocks of
its draws; wind (Kaimal, Dryden, constant, gusts); what the compiled flight leaves to the
per-step loop (two turbulence series, a law that overrides the update, a recorded flight, a
kernel not compiled by glmav.jit) and the fallback when a run's update is declined.
"""

from __future__ import annotations

import dataclasses
import types

import numba
import numpy as np
import pytest

from autopilot.control import registry
from autopilot.control.batch import BatchController
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign import engine, fused
from experiments.campaign.sampling import load_base, run_input
from experiments.campaign.spec import parse_spec
from glmav import jit
from sitl.batch import BatchWorld
from sitl.scenario import WindConfig, load_scenario
from sitl.vehicle import load_true_vehicle

SAMPLED = {"campaign": {"controllers": ["robust"], "scenario": "scenario2", "samples": 21,
                        "seed": 3, "duration_s": 0.25, "after_s": 0.1},
           "vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.1, "high": 0.1},
                                "jxx_kg_m2": {"dist": "uniform", "low": -0.1, "high": 0.1},
                                "rotor_time_constant_s": {"dist": "uniform", "low": 0.002,
                                                          "high": 0.02, "mode": "absolute"}},
                    "loads": {"phase_rad": {"dist": "uniform", "low": 0.0, "high": 6.28}}}}
HEAVY = {"campaign": {"controllers": ["robust"], "scenario": "hover", "samples": 10, "seed": 4,
                      "duration_s": 2.5, "after_s": 0.0},
         "vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.2, "high": 8.0}}}}


def _runs(table: dict) -> tuple[list[engine.RunInput], float, float]:
    spec = parse_spec(table, "t.toml")
    base = load_base(spec)
    n = spec.samples
    return [run_input(spec, base, i)[0] for i in range(n)], base.duration_s, spec.after_s


def _same(a: engine.FlightResult, b: engine.FlightResult) -> None:
    assert a.metrics.keys() == b.metrics.keys()
    for k in a.metrics:
        assert a.metrics[k].tobytes() == b.metrics[k].tobytes(), k
    assert a.crashed.tobytes() == b.crashed.tobytes()
    assert a.reasons == b.reasons


def _world(run: engine.RunInput, **parts) -> engine.RunInput:
    """The run with parts of its scenario replaced (noise=, wind=, ...)."""
    return dataclasses.replace(run, scenario=dataclasses.replace(run.scenario, **parts))


def _noise(run: engine.RunInput, level: float) -> engine.RunInput:
    return _world(run, noise=dataclasses.replace(run.scenario.noise, relative_level=level))


def _both(runs, name, dur, after, calls) -> engine.FlightResult:
    """The per-step loop's and the compiled flight's results, held equal; the compiled one."""
    ref = engine.fly_batch(runs, name, dur, after_s=after, fused=False)
    got = engine.fly_batch(runs, name, dur, after_s=after)
    assert calls == [True]
    _same(ref, got)
    return got


@pytest.fixture
def calls(monkeypatch):
    """What each compiled flight returned (True: it flew; False: the per-step loop did)."""
    seen: list[bool] = []
    real = fused.fly_rest

    def spy(*args, **kw):
        seen.append(real(*args, **kw))
        return seen[-1]

    monkeypatch.setattr(fused, "fly_rest", spy)
    return seen


@pytest.mark.parametrize("chunk, threads", [(8, 2), (256, 1)])
@pytest.mark.parametrize("name", registry.names())
def test_sampled_scenario2_the_same_bits(name, chunk, threads, calls, monkeypatch,
                                         restore_threads):
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("one CPU")
    # 21 runs: on one thread chunks of 256 (one chunk); on two chunks of 5, then of 4 (the tail)
    monkeypatch.setattr(fused, "CHUNK_RUNS", chunk)
    monkeypatch.setattr(fused, "TAIL_RUNS", chunk // 2)
    runs, dur, after = _runs(SAMPLED)
    jit.set_threads(threads)
    got = _both(runs, name, dur, after, calls)
    assert np.isfinite(got.metrics["rms_position_error_m"]).all()
    assert not got.crashed.any()


@pytest.mark.parametrize("runs, threads, want", [
    (1024, 1, [128] * 8),
    (1024, 2, [128] * 6 + [64] * 4),
    (1000, 2, [128] * 5 + [104] + [64] * 4),  # the head's last chunk takes the remainder
    (300, 4, [64] * 4 + [44]),  # fewer runs than the tail: all in tail chunks
    (100, 1, [100]),
    (0, 2, []),
])
def test_chunk_bounds_cover_every_run_once_smaller_ones_last(runs, threads, want):
    b = fused.chunk_bounds(runs, threads)
    assert [hi - lo for lo, hi in b] == want
    his = [hi for _, hi in b]
    assert [lo for lo, _ in b] == ([0] + his[:-1] if b else [])  # contiguous, in order
    assert (his[-1] if b else 0) == runs


def test_runs_flown_into_the_ground_the_same_bits(calls):
    runs, dur, after = _runs(HEAVY)
    got = _both(runs, "robust", dur, after, calls)
    assert got.crashed.any() and (~got.crashed).any()
    assert all(r.startswith("hit the ground at t = ") for r, c in
               zip(got.reasons, got.crashed, strict=True) if c)


def test_a_run_not_finite_is_frozen_by_the_divergence_check(calls, monkeypatch):
    class Broken(BatchWorld):  # run 1's true velocity is NaN from the start
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            self.x[3, 1] = np.nan

    monkeypatch.setattr(engine, "BatchWorld", Broken)
    runs, dur, after = _runs({**SAMPLED, "campaign": {**SAMPLED["campaign"], "samples": 3}})
    got = _both(runs, "robust", dur, after, calls)  # the compiled flight took the NaN run
    assert list(got.crashed) == [False, True, False]
    assert got.reasons[1].startswith("diverged by t = 0.020 s")


def test_a_declined_run_is_left_to_the_per_step_loop(calls, monkeypatch):
    runs, dur, after = _runs({**SAMPLED, "campaign": {**SAMPLED["campaign"], "samples": 3}})
    ref = engine.fly_batch(runs, "robust", dur, after_s=after, fused=False)
    real = fused._fly

    def declined(*args):  # the kernel's answer for a run it cannot take at step 5
        out = real(*args)
        return (5,) + out[1:]

    monkeypatch.setattr(fused, "_fly", declined)
    got = engine.fly_batch(runs, "robust", dur, after_s=after)
    assert calls == [False]
    _same(ref, got)


@pytest.mark.parametrize("name", ["robust", "leso"])
def test_measurement_noise_the_same_bits(name, calls, monkeypatch, restore_threads):
    """Runs with and without noise in one batch, over several of the noise's blocks of draws
    (the compiled calls take a block at a time), in chunks that split the noisy runs."""
    monkeypatch.setattr(fused, "CHUNK_RUNS", 4)
    monkeypatch.setattr(fused, "TAIL_RUNS", 2)
    runs, dur, after = _runs(SAMPLED)
    runs = [_noise(r, 0.004 * (i % 3)) for i, r in enumerate(runs[:10])]
    jit.set_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    got = _both(runs, name, dur, after, calls)
    # the noise matters, and a noise-free run of a mixed batch flies as in a clean batch
    clean = engine.fly_batch([_noise(r, 0.0) for r in runs], name, dur, after_s=after)
    noisy = np.arange(10) % 3 != 0
    a, b = clean.metrics["rms_position_error_m"], got.metrics["rms_position_error_m"]
    assert a[~noisy].tobytes() == b[~noisy].tobytes()
    assert (a[noisy] != b[noisy]).all()


def _winds():
    """Wind tables: Kaimal turbulence (Scenario 4's, a short series), Dryden turbulence with a
    1 - cos gust (the Dryden sweep's base), a constant wind with a gust, gusts alone."""
    kaimal = dataclasses.replace(load_scenario("scenario4").wind, series_duration_s=4.0)
    dryden = load_scenario("experiments/campaign/specs/dryden_gust_scenario.toml").wind
    gust = dryden.gusts[0]
    const = WindConfig(kind="constant", speed_m_s=3.0, direction_rad=0.7, up_m_s=0.5,
                       gusts=(dataclasses.replace(gust, start_s=0.05, duration_s=0.1),))
    gusts = WindConfig(kind="gust", gusts=(dataclasses.replace(gust, start_s=0.02),
                                           dataclasses.replace(gust, start_s=0.1)))
    return {"kaimal": kaimal, "dryden+gust": dryden, "constant+gust": const, "gusts": gusts}


@pytest.mark.parametrize("wind", list(_winds()))
@pytest.mark.parametrize("name", ["robust", "pid"])
def test_wind_the_same_bits(name, wind, calls, monkeypatch, restore_threads):
    monkeypatch.setattr(fused, "CHUNK_RUNS", 4)
    monkeypatch.setattr(fused, "TAIL_RUNS", 2)
    runs, dur, after = _runs({**SAMPLED, "campaign": {**SAMPLED["campaign"], "samples": 6}})
    w = _winds()[wind]
    runs = [_world(r, wind=w) for r in runs]
    jit.set_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    got = _both(runs, name, dur, after, calls)
    still = engine.fly_batch([_world(r, wind=WindConfig(kind="none")) for r in runs], name, dur,
                             after_s=after)
    assert (still.metrics["rms_position_error_m"] != got.metrics["rms_position_error_m"]).all()


def test_what_the_compiled_flight_leaves_to_the_per_step_loop(calls):
    sc, plan = load_scenario("scenario2"), load_flight_plan("scenario2")
    vt, vn = load_true_vehicle(), load_nominal_vehicle()
    clean = [engine.RunInput(sc, plan, vt, vn)]
    engine.fly_batch(clean, "robust", 0.05, record=True)
    assert calls == []
    # two series parts (Kaimal turbulence on Dryden turbulence): the per-step loop
    w = _winds()
    two = dataclasses.replace(sc, wind=w["kaimal"])
    world2 = BatchWorld([two], [vt], dt_s=0.001)
    world2.wind.parts = world2.wind.parts * 2
    assert not fused.supported(registry.select("robust").build_batch([vn]), world2,
                               record=False)
    world = BatchWorld([sc], [vt], dt_s=0.001)
    law = registry.select("robust").build_batch([vn])
    assert type(law) is BatchController
    assert fused.supported(law, world, record=False)

    class Other(BatchController):
        def update(self, state, meas, ref):
            return super().update(state, meas, ref)

    assert not fused.supported(Other([vn], law.gains), world, record=False)
    assert not fused.supported(law, world, record=True)
    pid = registry.select("pid").build_batch([vn])
    assert fused.supported(pid, world, record=False)
    # a kernel whose batch_update is not a glmav.jit.BatchLoop: its source is not in the
    # flight's cache key, so the per-step loop flies it
    pid.kernel = types.SimpleNamespace(batch_update=pid.kernel.batch_update.serial)
    assert not fused.supported(pid, world, record=False)


def test_the_noise_taken_a_block_at_a_time_is_what_each_step_draws():
    sc, vt = load_scenario("scenario2"), load_true_vehicle()
    scs = [dataclasses.replace(sc, seed=7 + i, noise=dataclasses.replace(
        sc.noise, relative_level=0.01 * (i % 2))) for i in range(5)]
    a, b = (BatchWorld(scs, [vt] * 5, dt_s=0.001, noise_block=8).noise for _ in range(2))
    assert list(a.idx) == [1, 3]
    steps = [b._draws() for _ in range(20)]
    taken = []
    for m in (3, 5, 8, 4):  # 3 + 5 finish the first block; 8 the second; 4 of the third
        assert a.steps_left() == (8 if m in (8, 4) else 8 - sum(t.shape[2] for t in taken))
        taken.append(a.take(m).copy())
    got = np.concatenate(taken, axis=2)
    want = np.stack([z[:, [1, 3]] for z in steps], axis=2)
    assert got.tobytes() == want.tobytes()
    assert all(not z[:, [0, 2, 4]].any() for z in steps)
    with pytest.raises(ValueError, match="5 steps, 4 left"):
        a.take(5)
