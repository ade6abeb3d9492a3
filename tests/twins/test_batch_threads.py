"""The batched loops give the same bits on one thread as on several (glmav.jit.set_threads).

Their parallel loops (``numba.prange``, ``glmav.jit.BatchLoop``) hand each run's column to one
thread, so no result may depend on the thread count: a whole batched flight of every law, with
noise, loads and different vehicles per run, recorded on the serial form and on the parallel one
over every thread, is compared bit for bit. Which form a BatchLoop runs is tested on a toy loop.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign.engine import RunInput, fly_batch
from glmav import jit
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle


def _runs(k: int, spread: float = 0.02) -> list[RunInput]:
    """k runs of Scenario 2, each its own seed and a true mass ``spread`` x (i - k / 2) off."""
    sc, vt, vn = load_scenario("scenario2"), load_true_vehicle(), load_nominal_vehicle()
    plan = load_flight_plan("scenario2")
    runs = []
    for i in range(k):
        s = dataclasses.replace(sc, seed=100 + i)
        t = dataclasses.replace(vt, mass_kg=vt.mass_kg * (1.0 + spread * (i - k / 2)))
        runs.append(RunInput(s, plan, t, vn))
    return runs


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="one CPU: nothing to compare")
@pytest.mark.parametrize("name", registry.names())
def test_a_batched_flight_is_the_same_on_one_thread_and_on_all(name, restore_threads,
                                                               monkeypatch):
    monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 2)  # 9 runs: the parallel form on 2+ threads
    runs = _runs(9)
    jit.set_threads(1)
    one = fly_batch(runs, name, 0.3, after_s=0.0, record=True)
    jit.set_threads(None)
    assert numba.get_num_threads() >= 2
    many = fly_batch(runs, name, 0.3, after_s=0.0, record=True)
    assert one.record.tobytes() == many.record.tobytes()
    for k in one.metrics:
        assert one.metrics[k].tobytes() == many.metrics[k].tobytes(), k


@pytest.mark.parametrize("name", registry.names())
def test_runs_in_spans_are_each_the_run_flown_alone(name, restore_threads, monkeypatch):
    """The laws' parallel loops step spans of glmav.jit.SPAN_RUNS runs (the last one short):
    every run of a batch of two spans and a bit is the same, bit for bit, as that run flown as
    a batch of one (one span, one run), serial and over every thread."""
    monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 2)  # the parallel form on 2+ threads
    k = 2 * jit.SPAN_RUNS + 5
    runs = _runs(k, 0.2 / k)
    alone = [fly_batch([r], name, 0.05, after_s=0.0, record=True).record[:, :, 0]
             for r in runs]
    for threads in (1, None):
        jit.set_threads(threads)
        batch = fly_batch(runs, name, 0.05, after_s=0.0, record=True).record
        for i in range(k):
            assert batch[:, :, i].tobytes() == alone[i].tobytes(), (threads, i)


def test_set_threads_refuses_a_count_outside_the_cpus(restore_threads):
    with pytest.raises(ValueError, match="threads: between 1 and"):
        jit.set_threads(0)
    with pytest.raises(ValueError, match="threads: between 1 and"):
        jit.set_threads(numba.config.NUMBA_NUM_THREADS + 1)
    assert jit.set_threads(1) == 1 and numba.get_num_threads() == 1


def _toy(x, out):
    for i in numba.prange(x.shape[1]):
        out[0, i] = x[0, i] * 2.0 + i


def test_a_batch_loop_runs_its_parallel_form_for_big_batches_on_several_threads(
        restore_threads, monkeypatch):
    monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 4)
    loop = jit.BatchLoop(_toy)
    small, big = np.ones((1, 3)), np.ones((1, 4))
    out_s, out_b = np.empty((1, 3)), np.empty((1, 4))
    jit.set_threads(None)
    loop(small, out_s)
    assert loop.serial.signatures and not loop.parallel.signatures  # 3 < 4 runs
    loop(big, out_b)
    if numba.config.NUMBA_NUM_THREADS > 1:
        assert loop.parallel.signatures
    np.testing.assert_array_equal(out_b, [[2.0, 3.0, 4.0, 5.0]])
    jit.set_threads(1)
    out_1 = np.empty((1, 4))
    n_par = len(loop.parallel.signatures)
    loop(big, out_1)
    assert len(loop.parallel.signatures) == n_par
    np.testing.assert_array_equal(out_1, out_b)
