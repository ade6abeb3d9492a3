"""The batched-law contract (autopilot.control.batch_law): every built-in law has a batched form
that meets it, and KernelBatchLaw maps runs to columns as it says, on a law whose answer is known.
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

from autopilot.control import registry
from autopilot.control.batch_law import BatchLaw, CompiledLaw, KernelBatchLaw, NoBatchForm, column
from autopilot.vehicle import load_nominal_vehicle
from glmav.signals import Measurement, Reference

VN = load_nominal_vehicle()
REF = Reference(((0.0, 0.0, -1.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3),
                (0.0, 0.0, 0.0))


def _batched_measurement(n: int) -> Measurement:
    a = np.arange(n, dtype=float)
    return Measurement(0.25, (a, a + 1, a + 2), (-a, 0 * a, a), (0.01 * a, 0 * a, 0 * a),
                       (0 * a, 0 * a, 0.1 * a))


@pytest.mark.parametrize("name", registry.names())
def test_every_builtin_law_has_a_batched_form_that_meets_the_contract(name):
    vs = [VN, dataclasses.replace(VN, mass_kg=VN.mass_kg * 1.1)]
    law = registry.select(name).build_batch(vs)
    assert isinstance(law, BatchLaw)
    assert law.n_runs == 2 and law.dt == pytest.approx(1.0 / law.rate_hz)
    if name not in registry.PAPER_PRESETS:
        assert isinstance(registry.select(name).build(VN), CompiledLaw)


def test_column_is_run_i_of_a_batched_measurement():
    m = column(_batched_measurement(4), 2)
    assert m == Measurement(0.25, (2.0, 3.0, 4.0), (-2.0, 0.0, 2.0), (0.02, 0.0, 0.0),
                            (0.0, 0.0, 0.2))
    assert all(type(x) is float for v in m[1:] for x in v)


# --- a toy compiled law: tz = -m g (its vehicle row), state counts updates, command = run index


def _toy_batch_update(p, v, eta, w, x, refp, refpsi, veh, gk, new_x, cmd, tz, sat, sing):
    bad = -1
    for i in range(p.shape[1]):
        if not np.isfinite(p[0, i]):
            bad = i if bad < 0 else bad
            continue
        new_x[0, i] = x[0, i] + gk[0]
        cmd[:, i] = (p[0, i], refp[0, 2], refpsi[0], veh[i, 0])
        tz[i] = -veh[i, 0] * veh[i, 1]
        sat[i], sing[i] = False, False
    return bad


TOY = types.SimpleNamespace(batch_update=_toy_batch_update)


class _Toy:
    kernel = TOY
    name, rate_hz, dt = "toy", 500.0, 0.002

    def __init__(self, vehicle, step=1.0):
        self.vehicle, self.step = vehicle, step

    def kernel_rows(self):
        return np.array([self.vehicle.mass_kg, self.vehicle.gravity_m_s2]), np.array([self.step])

    def state_vector(self, state):
        return (float(state),)

    def initial_state(self, measurement, reference):
        return measurement.p_ned_m[1]  # a value that shows which column it came from


def test_kernel_batch_law_maps_each_run_to_its_column_and_vehicle():
    heavy = dataclasses.replace(VN, mass_kg=2.0 * VN.mass_kg)
    laws = [_Toy(VN), _Toy(heavy), _Toy(VN)]
    assert isinstance(laws[0], CompiledLaw)
    b = KernelBatchLaw(laws)
    assert isinstance(b, BatchLaw) and b.n_runs == 3 and b.rate_hz == 500.0
    meas = _batched_measurement(3)
    x0 = b.initial_state(meas, REF)
    np.testing.assert_array_equal(x0, [[1.0, 2.0, 3.0]])  # p_y of each column
    x1, out = b.update(x0, meas, REF)
    np.testing.assert_array_equal(x1, [[2.0, 3.0, 4.0]])
    np.testing.assert_array_equal(out.command[0], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(out.command[1], [-1.0] * 3)  # the shared reference
    np.testing.assert_array_equal(out.command[3], [VN.mass_kg, heavy.mass_kg, VN.mass_kg])
    np.testing.assert_array_equal(out.t_z_N, [-VN.weight_N, -heavy.weight_N, -VN.weight_N])


def test_kernel_batch_law_refuses_mixed_gains_and_names_a_run_it_cannot_take():
    with pytest.raises(ValueError, match="differ in their gains"):
        KernelBatchLaw([_Toy(VN, 1.0), _Toy(VN, 2.0)])
    with pytest.raises(ValueError, match="no runs"):
        KernelBatchLaw([])
    b = KernelBatchLaw([_Toy(VN)] * 3)
    meas = _batched_measurement(3)
    meas = meas._replace(p_ned_m=(np.array([0.0, np.nan, 1.0]),) + meas.p_ned_m[1:])
    with pytest.raises(ValueError, match=r"toy: run 1: "):
        b.update(b.initial_state(_batched_measurement(3), REF), meas, REF)


def test_a_law_without_a_kernel_has_no_batched_form():
    sel = registry.select("tests.user_law_example:PdLaw")
    assert not isinstance(sel.build(VN), CompiledLaw)
    with pytest.raises(NoBatchForm, match="no compiled per-vehicle update"):
        sel.build_batch([VN])
