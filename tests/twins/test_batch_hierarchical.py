"""The batched hierarchical laws (leso, ftdo) are the scalar laws, run by run.

``registry.build_batch`` makes them :class:`autopilot.control.batch_law.KernelBatchLaw` over the
scalar laws (each a CompiledLaw): one compiled loop calling, for each run, the scalar law's own
compiled update (:func:`autopilot.control.hierarchical_kernel.update`) with that run's NOMINAL
vehicle. Held here:

- over some steps of drawn measurements (limited thrust vectors, saturating allocations) with
  several different nominal vehicles: each run's state (the initial one included), command,
  thrust and flags are the bits of the scalar law's ``update_reference``;
- whole flights (scenarios 1-4 with model mismatch, noise, loads, wind): the batched engine's
  trajectories equal the scalar closed loop's (AutopilotCore) to relative 1e-9 of each column's
  range, the rule of the paper law's comparison (tests/twins/test_batch_equality.py, whose run
  variants and comparison are used as they are); the metrics to 1e-9;
- the campaign engine flies both laws batched (engine "batch").
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control import hierarchical_kernel, registry
from autopilot.control.batch_law import CompiledLaw, KernelBatchLaw, NoBatchForm
from autopilot.control.hierarchical import outer_loop_accel, thrust_vector
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign.engine import METRIC_KEYS, fly, fly_scalar_one
from glmav.signals import Measurement, Reference
from tests.twins.test_batch_equality import _compare, _variants

LAWS = ("leso", "ftdo")


def _vehicles(n: int) -> list:
    """n nominal vehicles of 4 distinct kinds (mass, inertia), some repeated."""
    vn = load_nominal_vehicle()
    kinds = [vn] + [dataclasses.replace(vn, mass_kg=vn.mass_kg * f, jxx_kg_m2=vn.jxx_kg_m2 / f,
                                        jyy_kg_m2=vn.jyy_kg_m2 * f, jzz_kg_m2=vn.jzz_kg_m2 * f)
                    for f in (0.9, 1.07, 1.15)]
    return [kinds[i % len(kinds)] for i in range(n)]


def _measurements(rng, n: int, scale: float) -> Measurement:
    """A batched measurement near a hover at 100 m, larger errors for larger ``scale``."""
    p = rng.normal(0, scale, (3, n)) + np.array([[0.0], [0.0], [-100.0]])
    v = rng.normal(0, scale, (3, n))
    eta = rng.normal(0, 0.15 * scale, (3, n))
    w = rng.normal(0, 0.5 * scale, (3, n))
    return Measurement(0.0, tuple(p), tuple(v), tuple(eta), tuple(w))


def _column(meas: Measurement, i: int) -> Measurement:
    def c(a):
        return tuple(float(a[k][i]) for k in range(3))
    return Measurement(0.0, c(meas.p_ned_m), c(meas.v_ned_m_s), c(meas.eta_rad),
                       c(meas.omega_frd_rad_s))


def _limited(law, state, meas, ref) -> bool:
    """The law's thrust vector is limited (tilt or minimum thrust) at this update."""
    g = law.gains
    mu = outer_loop_accel(meas.p_ned_m, meas.v_ned_m_s, ref.p, g.k1_per_s2, g.k2_per_s,
                          law.estimator.estimates(state)[0])
    return thrust_vector(mu, law._m, law._g, g.tiltmax_rad, law._fz_min)[2]


@pytest.mark.parametrize("ff", ["flatness", "none"])
@pytest.mark.parametrize("law", LAWS)
def test_batched_update_is_the_scalar_update_run_by_run(law, ff):
    n, steps = 24, 40
    sel = registry.select(law)
    sel = sel._replace(gains=dataclasses.replace(sel.gains, feedforward=ff))
    vs = _vehicles(n)
    batch = sel.build_batch(vs)
    assert isinstance(batch, KernelBatchLaw) and batch.n_runs == n
    scalars = [sel.build(v) for v in vs]
    assert all(isinstance(s, CompiledLaw) for s in scalars)
    rng = np.random.default_rng(5)
    ref = Reference(((0.5, -0.4, -100.5), (0.3, 0.1, -0.2), (0.1, 0.2, 0.05),
                     (0.0, 0.05, 0.02), (0.01, 0.0, 0.0)), (0.4, 0.1, 0.02))
    meas = _measurements(rng, n, 1.0)
    state = batch.initial_state(meas, ref)
    sstates = [s.initial_state(_column(meas, i), ref) for i, s in enumerate(scalars)]
    for i, s in enumerate(sstates):
        np.testing.assert_array_equal(state[:, i], np.array(s))
    limited = saturated = 0
    for k in range(steps):
        if k:
            meas = _measurements(rng, n, float(rng.choice([0.3, 1.0, 8.0])))
        state, out = batch.update(state, meas, ref)
        for i, law_i in enumerate(scalars):
            s1, o = law_i.update_reference(sstates[i], _column(meas, i), ref)
            # the same bits: assert_array_equal compares the floats exactly
            np.testing.assert_array_equal(state[:, i], np.array(s1), err_msg=f"run {i} step {k}")
            np.testing.assert_array_equal(out.command[:, i], np.array(o.command))
            np.testing.assert_array_equal(out.t_z_N[i], o.t_z_N)
            assert bool(out.saturated[i]) == o.saturation.any
            assert not out.singular[i] and not o.singular
            saturated += o.saturation.any
            limited += _limited(law_i, sstates[i], _column(meas, i), ref)
            sstates[i] = s1
    assert 0 < saturated < n * steps and 0 < limited < n * steps, (saturated, limited)


def test_batch_refuses_the_small_angle_allocation():
    sel = registry.select("leso")
    small = sel._replace(gains=dataclasses.replace(sel.gains, allocation="small_angle"))
    with pytest.raises(NoBatchForm):
        small.build_batch(_vehicles(2))


def test_a_run_the_kernel_cannot_take_is_named():
    """A run whose scalar update raises (an infinite angle) makes the batched update raise,
    naming the first such run."""
    n = 5
    batch = registry.select("ftdo").build_batch(_vehicles(n))
    ref = Reference.hold((0.0, 0.0, -100.0))
    meas = _measurements(np.random.default_rng(1), n, 0.1)
    state = batch.initial_state(meas, ref)
    eta = np.array(meas.eta_rad)
    eta[1, 3] = eta[0, 4] = np.inf
    with pytest.raises(ValueError, match="run 3"):
        batch.update(state, meas._replace(eta_rad=tuple(eta)), ref)
    assert hierarchical_kernel.batch_update is batch.kernel.batch_update


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4"])
@pytest.mark.parametrize("law", LAWS)
def test_flights_agree_1s(law, name):
    _compare(_variants(name, 2), law, 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4"])
@pytest.mark.parametrize("law", LAWS)
def test_flights_agree_10s(law, name):
    _compare(_variants(name, 3), law, 10.0)


@pytest.mark.parametrize("law", LAWS)
def test_the_engine_flies_the_law_batched(law):
    runs = _variants("scenario2", 2)
    ms, crashed, engine, reasons = fly(runs, law, 0.5, after_s=0.0)
    assert engine == "batch"
    assert not crashed.any() and reasons == ["", ""]
    assert np.isfinite(ms["max_position_error_m"]).all()
    for i, run in enumerate(runs):
        m, _, _ = fly_scalar_one(run, law, 0.5, after_s=0.0)
        for key in METRIC_KEYS:  # settling: NaN for both (not settled within 0.5 s)
            np.testing.assert_allclose(ms[key][i], m[key], rtol=1e-9, atol=1e-12, err_msg=key)
