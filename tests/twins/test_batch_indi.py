"""The batched INDI law is the scalar INDI law, run by run.

The registry batches INDI with :class:`autopilot.control.batch_law.KernelBatchLaw` over
:func:`autopilot.control.indi_kernel.batch_update`: for each run (its own NOMINAL vehicle) the
scalar law's compiled update. Known answers:

- over several steps of drawn measurements, runs on different nominal vehicles (mass, inertia,
  rotor lag) get exactly the scalar law's state (the initial one included) and output, against
  the Python reference update; a run the kernel cannot take is named;
- whole flights with model mismatch, loads, noise and wind through the campaign engine: the
  batched flight equals the scalar closed loop (``fly_scalar_one``, through AutopilotCore) to the
  paper law's rule, relative 1e-9 of each column's range
  (tests/twins/test_batch_equality.py::_compare: a difference would be the batched world's, not
  the law's, which is bit for bit above; measured, INDI's flights of Scenarios 1-4 are the same
  bits on both engines);
- INDI is a CompiledLaw and the engine reports "batch" for it; gains the kernel does not cover
  have no batched form (NoBatchForm).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control import registry
from autopilot.control.batch_law import CompiledLaw, KernelBatchLaw, NoBatchForm, column
from autopilot.control.indi import IndiLaw
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign import engine
from glmav.signals import Measurement, Reference
from tests.twins.test_batch_equality import _compare, _variants

VN = load_nominal_vehicle()


def _vehicles(n: int) -> list:
    """n nominal vehicles, all different (mass, inertia, rotor lag), one repeated."""
    vs = [dataclasses.replace(VN, mass_kg=VN.mass_kg * (0.9 + 0.05 * i),
                              jxx_kg_m2=VN.jxx_kg_m2 * (1.1 - 0.04 * i),
                              jzz_kg_m2=VN.jzz_kg_m2 * (0.95 + 0.03 * i),
                              rotor_time_constant_s=0.005 * i) for i in range(n - 1)]
    return vs + [vs[1]]


def _batch_meas(rng, n: int, k: int) -> Measurement:
    big = rng.uniform(size=n) < 0.3  # some runs far off: saturating, limited
    s = np.where(big, 5.0, 0.2)
    p = rng.normal(0.0, 1.0, (3, n)) * s + np.array([[0.0], [0.0], [-100.0]])
    return Measurement(0.001 * k, tuple(p), tuple(rng.normal(0.0, 1.0, (3, n)) * s),
                       tuple(rng.normal(0.0, 0.1, (3, n)) * np.sqrt(s)),
                       tuple(rng.normal(0.0, 0.5, (3, n)) * s))


def test_batch_update_is_the_scalar_update_run_by_run():
    vs = _vehicles(7)
    n = len(vs)
    bl = registry.select("indi").build_batch(vs)
    assert isinstance(bl, KernelBatchLaw)
    laws = [registry.build("indi", v) for v in vs]
    rng = np.random.default_rng(5)
    ref = Reference(((1.0, -1.0, -101.0), (0.3, 0.0, -0.1), (0.2, 0.4, 0.0), (0.0, 0.5, 0.1),
                     (0.3, 0.0, -1.0)), (0.4, 0.2, -0.3))
    meas = _batch_meas(rng, n, 0)
    x = bl.initial_state(meas, ref)
    states = [law.initial_state(column(meas, i), ref) for i, law in enumerate(laws)]
    for i in range(n):
        np.testing.assert_array_equal(x[:, i], IndiLaw.state_vector(states[i]))
    sat_seen = 0
    for k in range(40):
        x, out = bl.update(x, meas, ref)
        for i, law in enumerate(laws):
            states[i], o = law.update_reference(states[i], column(meas, i), ref)
            np.testing.assert_array_equal(x[:, i], IndiLaw.state_vector(states[i]))
            np.testing.assert_array_equal(out.command[:, i], o.command)
            np.testing.assert_array_equal(out.t_z_N[i], o.t_z_N)
            assert bool(out.saturated[i]) == o.saturation.any
            assert not out.singular[i] and not o.singular
        sat_seen += int(out.saturated.sum())
        meas = _batch_meas(rng, n, k + 1)
    # the runs' nominal vehicles differ (one repeated: one law for both), and some saturate
    assert len({tuple(r) for r in bl._veh}) == n - 1 and bl._laws[1] is bl._laws[n - 1]
    assert 0 < sat_seen < 40 * n


def test_a_run_the_kernel_cannot_take_is_named():
    vs = _vehicles(4)
    bl = registry.select("indi").build_batch(vs)
    ref = Reference.hold((0.0, 0.0, -100.0))
    rng = np.random.default_rng(1)
    meas = _batch_meas(rng, len(vs), 0)
    x = bl.initial_state(meas, ref)
    eta = np.array(meas.eta_rad)
    eta[1, 2] = np.inf  # run 2: math.cos(inf) raises in the scalar law
    bad = meas._replace(eta_rad=tuple(eta))
    with pytest.raises(ValueError, match="run 2: the compiled update cannot take"):
        bl.update(x, bad, ref)
    with pytest.raises(ValueError, match="math domain error"):
        registry.build("indi", vs[2]).update(
            bl._laws[2].initial_state(column(meas, 2), ref), column(bad, 2), ref)


def test_indi_is_a_compiled_law_and_flies_batched():
    law = registry.build("indi", VN)
    assert isinstance(law, CompiledLaw)
    runs = _variants("scenario1", 2)
    _, crashed, eng, _ = engine.fly(runs, "indi", 0.2, after_s=0.1)
    assert eng == "batch" and not crashed.any()


def test_gains_without_a_kernel_have_no_batched_form():
    small = dataclasses.replace(registry.load_preset("indi"), allocation="small_angle")
    with pytest.raises(NoBatchForm, match="exact fallback allocation"):
        registry.build_batch("indi", [VN], small)


@pytest.mark.parametrize("name", ["scenario2", "scenario3"])
def test_flights_agree_with_the_scalar_closed_loop(name):
    _compare(_variants(name, 2), "indi", 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3", "scenario4"])
def test_flights_agree_10s(name):
    _compare(_variants(name, 3), "indi", 10.0)
