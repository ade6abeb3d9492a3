"""The campaign's metric accumulator: its compiled update is its numpy reference, bit for bit.

``MetricAccumulator.update`` (a compiled loop over the runs) against ``update_reference``
(numpy over the runs) on the same drawn samples: positions far and near the reference (the
settling band crossed both ways), yaw errors across +-pi, tilts past +-1, NaN samples (a
diverged run), flags, with the metrics window opening mid-way; every accumulated array and the
final metrics compared as bytes, on the serial form and on the parallel one.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from experiments.campaign.metrics import MetricAccumulator
from glmav import jit


def _samples(rng, n_runs: int, n_steps: int):
    for k in range(n_steps):
        scale = 2.0 * np.exp(-k / 6.0)  # errors shrink: runs enter (and leave) the band
        p = rng.normal(0.0, scale, (3, n_runs)) + rng.normal(0.0, 0.01, (3, n_runs))
        p_d = rng.normal(0.0, 0.1, 3)
        psi = rng.uniform(-7.0, 7.0, n_runs)
        cos_tilt = rng.uniform(-1.2, 1.2, n_runs)
        sat = rng.random(n_runs) < 0.2
        sing = rng.random(n_runs) < 0.05
        if k in (7, 13):
            p[:, 3] = np.nan  # a diverged run
            cos_tilt[4] = np.nan
            psi[5] = np.nan
        yield k, p, p_d, psi, float(rng.uniform(-3.0, 3.0)), cos_tilt, sat, sing


_STATE = ("band", "last_out", "e_last", "e_next", "prev_out", "sum_e2", "sum_ax2", "max_e",
          "max_ax", "sum_y2", "max_y", "min_cc", "n_sat", "n_sing", "n_win")


@pytest.fixture
def restore_threads():
    n = numba.get_num_threads()
    yield
    numba.set_num_threads(n)


@pytest.mark.parametrize("parallel", [False, True])
def test_compiled_accumulator_is_the_numpy_reference_bit_for_bit(parallel, monkeypatch,
                                                                  restore_threads):
    n_runs, n_steps, dt = 37, 25, 0.5
    if parallel:
        monkeypatch.setattr(jit, "PARALLEL_MIN_RUNS", 2)
        jit.set_threads(None)
    p0 = np.cumsum(np.full((n_steps, 3), 0.01), axis=0)
    a = MetricAccumulator(n_runs, n_steps, dt, p0, after_s=4.0)
    b = MetricAccumulator(n_runs, n_steps, dt, p0, after_s=4.0)
    rng = np.random.default_rng(3)
    for k, p, p_d, psi, psi_d, ct, sat, sing in _samples(rng, n_runs, n_steps):
        a.update(k, p, p_d, psi, psi_d, ct, sat, sing)
        b.update_reference(k, p, p_d, psi, psi_d, ct, sat, sing)
        for name in _STATE:
            x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), (k, name)
    ra, rb = a.result(), b.result()
    assert ra.keys() == rb.keys()
    for key in ra:
        assert ra[key].tobytes() == rb[key].tobytes(), key
    # the draws really cross the band both ways and open the window
    assert (a.last_out >= 0).any() and (a.last_out < n_steps - 1).any() and a.n_win == 17
