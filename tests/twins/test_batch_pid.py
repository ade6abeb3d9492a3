"""The batched PID is the scalar PID run by run.

``registry.build_batch("pid", vehicles)`` is a :class:`KernelBatchLaw` over the scalar laws (each
on its own NOMINAL vehicle) running :func:`autopilot.control.pid_kernel.batch_update`: the
scalar law's compiled update per column. Held here:

- on random measurements over several steps, with DIFFERENT nominal vehicles (mass, inertia),
  every run's initial state, new state and output (command, allocated T_z, saturation) are the
  scalar law's bits, the start-up hold held / engaging and the limits included;
- a run the kernel cannot take (a NaN velocity: the flatness map's ValueError) is reported by
  index, the others' columns still written;
- whole flights: ``experiments.campaign.engine.fly_batch`` equals ``fly_scalar_one`` (the scalar
  closed loop through AutopilotCore) under the tolerance rule of the paper law's comparison
  (tests/twins/test_batch_equality.py: relative 1e-9 of each column's range, the same metrics);
- the law is a CompiledLaw and the campaign engine flies it on the "batch" engine.
"""

from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest

from autopilot.control import pid_kernel, registry
from autopilot.control.batch_law import CompiledLaw, KernelBatchLaw
from autopilot.vehicle import load_nominal_vehicle
from experiments.campaign.engine import fly
from glmav.signals import Measurement, Reference
from tests.twins.test_batch_equality import _compare, _variants

VN = load_nominal_vehicle()
VEHICLES = [VN,
            dataclasses.replace(VN, mass_kg=VN.mass_kg * 1.15, jxx_kg_m2=VN.jxx_kg_m2 * 0.9),
            dataclasses.replace(VN, mass_kg=VN.mass_kg * 0.85, jzz_kg_m2=VN.jzz_kg_m2 * 1.2,
                                jyy_kg_m2=VN.jyy_kg_m2 * 1.1),
            VN]


def _bits(a):
    return [struct.pack("<d", float(x)) for x in np.ravel(a)]


def _column_meas(rng, n, k):
    """Measurements (3, n) near the reference, a few runs far off (limits)."""
    p = rng.normal(0.0, 0.005, (3, n)) + np.array([[0.0], [0.0], [-100.0]])
    p[:, k % n] += rng.normal(0.0, 20.0, 3)
    return Measurement(0.0, p, rng.normal(0.0, 0.05, (3, n)), rng.normal(0.0, 0.02, (3, n)),
                       rng.normal(0.0, 0.05, (3, n)))


def _scalar(meas, i):
    def c(v):
        return (float(v[0][i]), float(v[1][i]), float(v[2][i]))
    return Measurement(0.0, c(meas.p_ned_m), c(meas.v_ned_m_s), c(meas.eta_rad),
                       c(meas.omega_frd_rad_s))


def test_batch_is_the_scalar_law_run_by_run():
    sel = registry.select("pid")
    batch = sel.build_batch(VEHICLES)
    assert isinstance(batch, KernelBatchLaw) and batch.n_runs == len(VEHICLES)
    laws = [registry.build("pid", v) for v in VEHICLES]
    assert all(isinstance(law, CompiledLaw) for law in laws)
    rng = np.random.default_rng(5)
    n = len(VEHICLES)
    ref = Reference(((0.0, 0.0, -100.0), (0.4, -0.2, 0.1), (0.1, 0.05, 0.0), (0.0, 0.01, 0.0),
                     (0.001, 0.0, 0.0)), (0.2, 0.05, 0.0))
    meas0 = Measurement(0.0, np.array([[0.0, 1.0, 0.003, 0.0], [0.0, 1.0, 0.0, 0.0],
                                       [-100.0, -101.0, -100.0, -100.0]]),
                        np.zeros((3, n)), np.zeros((3, n)), np.zeros((3, n)))
    xb = batch.initial_state(meas0, ref)
    states = [law.initial_state(_scalar(meas0, i), ref) for i, law in enumerate(laws)]
    for i in range(n):
        assert _bits(xb[:, i]) == _bits(laws[i].state_vector(states[i]))
    assert xb[-1, 1] == sel.gains.velint_hold_s and xb[-1, 0] == 0.0  # held / engaged
    sat_seen = 0
    for k in range(60):
        meas = _column_meas(rng, n, k)
        xb, out = batch.update(xb, meas, ref)
        for i, law in enumerate(laws):
            states[i], o = law.update(states[i], _scalar(meas, i), ref)
            assert _bits(xb[:, i]) == _bits(law.state_vector(states[i])), (k, i)
            assert _bits(out.command[:, i]) == _bits(o.command), (k, i)
            assert _bits([out.t_z_N[i]]) == _bits([o.t_z_N])
            assert bool(out.saturated[i]) == o.saturation.any and not out.singular[i]
            sat_seen += o.saturation.any
    assert sat_seen > 0  # the far runs drive the allocation into its limits
    # the different vehicles give different commands for the same measurement
    assert len({tuple(out.command[:, i]) for i in range(3)}) == 3


def test_a_run_the_kernel_cannot_take_is_reported_by_index():
    batch = registry.select("pid").build_batch(VEHICLES)
    ref = Reference.hold((0.0, 0.0, -100.0))
    z = np.zeros((3, 4))
    p = np.array([[0.0] * 4, [0.0] * 4, [-100.0] * 4])
    meas = Measurement(0.0, p, z, z, z)
    x = batch.initial_state(meas, ref)
    v = z.copy()
    v[0, 2] = math.nan  # a NaN acceleration for the flatness map: its reference raises
    with pytest.raises(ValueError, match="run 2"):
        batch.update(x, Measurement(0.0, p, v, z, z), ref)
    law = registry.build("pid", VEHICLES[2])
    with pytest.raises(ValueError):
        law.update(law.initial_state(_scalar(meas, 2), ref),
                   _scalar(Measurement(0.0, p, v, z, z), 2), ref)
    # the kernel's own loop: the index, every column written
    veh = np.array([registry.build("pid", vv).kernel_rows()[0] for vv in VEHICLES])
    gk = registry.build("pid", VN).kernel_rows()[1]
    new = np.full_like(x, -7.0)
    cmd, tz = np.empty((4, 4)), np.empty(4)
    sat, sing = np.empty(4, dtype=np.bool_), np.empty(4, dtype=np.bool_)
    bad = pid_kernel.batch_update(p, v, z, z, x, np.array(ref.p), np.array(ref.psi),
                                  veh, gk, new, cmd, tz, sat, sing)
    assert bad == 2
    assert not (new[:, 3] == -7.0).any()


@pytest.mark.parametrize("name", ["scenario1", "scenario2", "scenario3"])
def test_batched_flights_agree_with_the_scalar_closed_loop(name):
    _compare(_variants(name, 2), "pid", 1.0)


@pytest.mark.slow
def test_batched_flights_agree_over_the_hold_and_after():
    """7 s: the start-up hold (up to 5 s) ends inside the flight."""
    _compare(_variants("scenario1", 3), "pid", 7.0)


def test_the_campaign_engine_flies_pid_batched():
    runs = _variants("scenario2", 2)
    metrics, crashed, engine, reasons = fly(runs, "pid", 0.5, after_s=0.0)
    assert engine == "batch" and not crashed.any() and reasons == ["", ""]
    assert np.isfinite(metrics["rms_position_error_m"]).all()
