"""The batched SE(3) law is the scalar law run by run, bit for bit.

``registry.build_batch("se3", ...)`` is :class:`autopilot.control.batch_law.KernelBatchLaw` over
the scalar laws (:class:`autopilot.control.se3.Se3Law` is a ``CompiledLaw``): its loop
(:func:`autopilot.control.se3_kernel.batch_update`) calls the scalar law's compiled update for
each run, on each run's own nominal vehicle. The law is stateless, so its state vector has no
entries: the batched state is a (0, N) array. Here

- one batched update over runs on DIFFERENT nominal vehicles (mass, inertia, downwash model),
  over several steps of drawn measurements and references (saturating ones included), gives each
  run the scalar reference update's command and thrust (the same bits), saturation and guard
  flags; a run the kernel cannot take is named;
- whole campaign flights (``experiments.campaign.engine.fly_batch``, the batched world and law)
  equal the scalar closed loop (``fly_scalar_one``: SimCore + AutopilotCore) EXACTLY, record
  for record, for every scenario (the paper law's comparison, test_batch_equality.py, allows a
  relative 1e-9; this law needs no tolerance), and the streaming metrics the record's to the
  tolerance of that comparison (the metrics are summed in another order);
- the campaign engine flies the law on its batched engine.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.control import registry, se3_kernel
from autopilot.control.batch_law import CompiledLaw, KernelBatchLaw
from autopilot.control.se3 import Se3Law
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign.engine import METRIC_KEYS, fly, fly_batch, fly_scalar_one
from glmav.signals import Measurement, Reference
from tests.twins.test_batch_equality import _variants

VN = load_nominal_vehicle()
VEHICLES = [VN,
            dataclasses.replace(VN, mass_kg=VN.mass_kg * 1.15, jyy_kg_m2=VN.jyy_kg_m2 * 0.9),
            dataclasses.replace(VN, mass_kg=VN.mass_kg * 0.9, jxx_kg_m2=VN.jxx_kg_m2 * 1.2,
                                jzz_kg_m2=VN.jzz_kg_m2 * 0.8),
            dataclasses.replace(VN, downwash_model="none", mass_kg=VN.mass_kg * 1.05)]


def test_se3_is_a_compiled_law():
    law = registry.build("se3", VN)
    assert isinstance(law, Se3Law) and isinstance(law, CompiledLaw)
    meas = Measurement(0.0, (0.0, 0.0, -100.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    state = law.initial_state(meas, Reference.hold((0.0, 0.0, -100.0)))
    assert law.kernel is se3_kernel and state == () and law.state_vector(state) == ()
    veh, gk = law.kernel_rows()
    assert veh.shape == (len(se3_kernel.VEHICLE_FIELDS),)
    assert gk.shape == (len(se3_kernel.GAIN_FIELDS),)


def _columns(rng, n, scale):
    eta = rng.normal(0, 0.4 * scale, (3, n))
    eta[2] = rng.uniform(-7, 7, n)
    return Measurement(0.0, tuple(rng.normal(0, 2.0 * scale, (3, n)) + [[0.0], [0.0], [-100.0]]),
                       tuple(rng.normal(0, 2.0 * scale, (3, n))), tuple(eta),
                       tuple(rng.normal(0, 1.0 * scale, (3, n))))


def test_batched_update_is_the_scalar_update_run_by_run():
    n = 64
    vehicles = [VEHICLES[i % len(VEHICLES)] for i in range(n)]
    batch = registry.select("se3").build_batch(vehicles)
    assert isinstance(batch, KernelBatchLaw) and batch.n_runs == n
    scalar = [Se3Law("se3", v, registry.load_preset("se3"), kernel="reference")
              for v in vehicles]
    rng = np.random.default_rng(5)
    state = None
    saturated = plain = 0
    for k in range(6):
        meas = _columns(rng, n, [0.05, 1.0, 3.0][k % 3])
        ref = Reference(tuple(tuple((rng.normal(0, 1.0, 3) + (0.0, 0.0, -100.0 * (j == 0))
                                     ).tolist()) for j in range(5)),
                        tuple(rng.normal(0, 1, 3).tolist()))
        if state is None:
            state = batch.initial_state(meas, ref)
            assert state.shape == (0, n) and state.dtype == np.float64
        new, out = batch.update(state, meas, ref)
        assert new.shape == (0, n)
        for i in range(n):
            m = Measurement(0.0, *(tuple(float(x) for x in np.asarray(f)[:, i])
                                   for f in meas[1:]))
            s0 = scalar[i].initial_state(m, ref)
            assert scalar[i].state_vector(s0) == ()
            s1, o = scalar[i].update_reference(s0, m, ref)
            assert s1 == ()
            np.testing.assert_array_equal(out.command[:, i], o.command)
            assert out.t_z_N[i] == o.t_z_N or (math.isnan(o.t_z_N) and math.isnan(out.t_z_N[i]))
            assert bool(out.saturated[i]) == o.saturation.any
            assert not out.singular[i] and not o.singular
            saturated += o.saturation.any
            plain += not o.saturation.any
        state = new
    assert saturated > 20 and plain > 20, (saturated, plain)


def test_a_run_the_kernel_cannot_take_is_named():
    batch = registry.select("se3").build_batch(VEHICLES)
    ref = Reference.hold((0.0, 0.0, -100.0))
    meas = _columns(np.random.default_rng(1), len(VEHICLES), 0.05)
    state = batch.initial_state(meas, ref)
    v = np.array(meas.v_ned_m_s)
    v[0, 2] = math.nan  # run 2: a NaN speed, the flatness map's ValueError in the scalar law
    with pytest.raises(ValueError, match="run 2"):
        batch.update(state, meas._replace(v_ned_m_s=tuple(v)), ref)
    m = Measurement(0.0, *(tuple(float(x) for x in np.asarray(f)[:, 2])
                           for f in meas._replace(v_ned_m_s=tuple(v))[1:]))
    with pytest.raises(ValueError, match="not finite"):
        Se3Law("se3", VEHICLES[2], registry.load_preset("se3")).update((), m, ref)


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4"])
def test_campaign_flights_equal_the_scalar_closed_loop(name):
    runs = _variants(name, 2)
    res = fly_batch(runs, "se3", 1.0, record=True)
    assert not res.crashed.any()
    for i, run in enumerate(runs):
        m, crashed, rec = fly_scalar_one(run, "se3", 1.0)
        assert not crashed
        np.testing.assert_array_equal(res.record[:, :, i], rec.state_matrix(),
                                      err_msg=f"run {i} of {name}")
        for key in METRIC_KEYS:
            np.testing.assert_allclose(res.metrics[key][i], m[key], rtol=1e-9, atol=1e-12,
                                       err_msg=key)


def test_the_engine_flies_se3_batched():
    runs = _variants("scenario2", 2)
    metrics, crashed, engine, reasons = fly(runs, "se3", 0.3)
    assert engine == "batch" and not crashed.any() and reasons == ["", ""]
    for i, run in enumerate(runs):
        m, _, _ = fly_scalar_one(run, "se3", 0.3)
        for key in METRIC_KEYS:
            np.testing.assert_allclose(metrics[key][i], m[key], rtol=1e-9, atol=1e-12,
                                       err_msg=key)
