"""The compiled SE(3) update is the Python update, bit for bit.

``Se3Law.update`` runs :func:`autopilot.control.se3_kernel.update` (numba) for the exact
allocation; :meth:`Se3Law.update_reference` is the reference. Every comparison is exact: the
same nested types and the same 64 bits for every float of the output (NaN: both NaN), over

- hypothesis-drawn measurements and references on nominal vehicles with either downwash model,
  for the preset and for a low tilt limit (the limited thrust vector, by tilt and by the vertical
  floor, and the flatness branch; saturating allocations);
- a seeded sweep that checks every branch is really taken (recorded from the reference's own
  ``thrust_vector`` calls and the outputs' saturation flags);
- the drag feed-forward alone (both downwash models), where the reference's ``** 0.5`` is the C
  library's pow and not sqrt for some of the drawn arguments;
- NaN / infinite inputs (the Python exceptions) and a division by zero in the kernel;
- a whole closed-loop flight (scenario 2): every update's output, and the flight record.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.control import se3, se3_kernel
from autopilot.control.batch_law import NoBatchForm
from autopilot.control.controller import ControllerOutput
from autopilot.control.registry import load_preset
from autopilot.control.se3 import Se3Law, still_air_drag_ned
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import run_closed_loop
from glmav.frames import rotation_rows
from glmav.signals import ActuatorCommand, Measurement, Reference
from sitl.scenario import load_scenario
from tests.twins.bits import assert_identical
from tests.twins.bits import finite as _f
from tests.twins.bits import leaves as _leaves
from tests.twins.bits import vec3 as _vec

VN = load_nominal_vehicle()
VN_NONE = dataclasses.replace(VN, downwash_model="none")
VN_HEAVY = dataclasses.replace(VN, mass_kg=VN.mass_kg * 1.3, jxx_kg_m2=VN.jxx_kg_m2 * 0.8)
G = load_preset("se3")
G_LOW = dataclasses.replace(G, tiltmax_rad=0.2, thrust_min_ratio=0.6)  # limits more often
VEHICLES = {"nominal": VN, "no-downwash": VN_NONE, "heavy": VN_HEAVY}
GAINS = {"preset": G, "low-limits": G_LOW}
PAIRS = {(kv, kg): (Se3Law("se3", v, g, kernel="reference"), Se3Law("se3", v, g, kernel="compiled"))
         for kv, v in VEHICLES.items() for kg, g in GAINS.items()}


def _both(key, meas, ref):
    py, comp = PAIRS[key]
    a, b = py.update((), meas, ref), comp.update((), meas, ref)
    assert_identical(a, b)
    # the kernel answered itself (update() did not fall back to the reference)
    assert comp._step(meas.p_ned_m, meas.v_ned_m_s, meas.eta_rad, meas.omega_frd_rad_s, ref.p,
                      ref.psi, *comp.kernel_rows())[0] is True
    return a


# --- drawn inputs ---------------------------------------------------------------------------


@st.composite
def _case(draw):
    key = draw(st.sampled_from(sorted(PAIRS)))
    big = draw(st.booleans())  # large errors: limited thrust vector, saturation
    s = 1.0 if big else 0.05
    tilt = _f(-1.56, 1.56) if big else _f(-0.3, 0.3)
    eta = (draw(tilt), draw(tilt), draw(_f(-10.0, 10.0)))
    meas = Measurement(0.0, draw(_vec(-500.0 * s, 500.0 * s)), draw(_vec(-30.0 * s, 30.0 * s)),
                       eta, draw(_vec(-15.0 * s, 15.0 * s)))
    ref = Reference(tuple(draw(_vec(-200.0 * s, 200.0 * s)) for _ in range(5)),
                    draw(st.tuples(_f(-10.0, 10.0), _f(-5.0, 5.0), _f(-5.0, 5.0))))
    return key, meas, ref


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_compiled_update_is_the_python_update(case):
    _both(*case)


def _random_case(rng):
    s = rng.choice([0.02, 0.3, 3.0])
    eta = (rng.normal(0, 0.4), rng.normal(0, 0.4), rng.uniform(-7, 7))
    p, v, w = (tuple((rng.normal(0, k * s, 3)).tolist()) for k in (1.0, 2.0, 2.0))
    meas = Measurement(0.0, p, v, tuple(float(e) for e in eta), w)
    ref = Reference(tuple(tuple(rng.normal(0, s, 3).tolist()) for _ in range(5)),
                    tuple(rng.normal(0, 1, 3).tolist()))
    return meas, ref


@pytest.mark.parametrize("kg", sorted(GAINS))
def test_sweep_exercises_every_branch(kg, monkeypatch):
    """The limited thrust vector (by tilt alone, by the vertical floor), the flatness branch,
    saturated and unsaturated allocations: each taken > 100 times of 3000 (the reference's own
    thrust_vector calls say which branch it took)."""
    calls = []
    ref_tv = se3.thrust_vector

    def recording(acc, m, g, tiltmax, fz_min):
        out = ref_tv(acc, m, g, tiltmax, fz_min)
        calls.append((out[2], -m * (acc[2] - g) < fz_min))
        return out

    monkeypatch.setattr(se3, "thrust_vector", recording)
    rng = np.random.default_rng(7)
    counts = dict.fromkeys(("tilt", "floor", "flat", "saturated", "plain"), 0)
    for _ in range(3000):
        _, out = _both(("nominal", kg), *_random_case(rng))
        limited, floor = calls[-1]
        counts["floor"] += floor
        counts["tilt"] += limited and not floor
        counts["flat"] += not limited
        counts["saturated"] += out.saturation.any
        counts["plain"] += not out.saturation.any
    assert len(calls) == 3000  # the compiled side never calls Python
    assert min(counts.values()) > 100, counts


@settings(max_examples=300, deadline=None)
@given(_vec(-1.6, 1.6), _vec(-40.0, 40.0), _f(-4.0 * VN.weight_N, 4.0 * VN.weight_N),
       st.sampled_from(sorted(VEHICLES)))
def test_drag_feed_forward_is_the_reference(eta, v, tz, kv):
    vehicle = VEHICLES[kv]
    law = PAIRS[(kv, "preset")][1]
    veh, gk = law.kernel_rows()
    r = rotation_rows(*eta)
    assert_identical(se3_kernel.still_air_drag_ned(r, v, tz, veh, gk[7]),
                     still_air_drag_ned(r, v, tz, vehicle))


def test_drag_power_is_pow_not_sqrt():
    """The reference's ``x ** 0.5`` is pow(x, 0.5), which differs from sqrt(x) in the last bit
    for some arguments (module doc of se3_kernel): the downwash speeds of a sweep of T_z
    include such arguments, and the kernel's drag is the reference's on every one."""
    veh, gk = PAIRS[("nominal", "preset")][1].kernel_rows()
    rng = np.random.default_rng(3)
    r = rotation_rows(0.1, -0.2, 0.3)
    v = (1.0, -2.0, 0.5)
    k = 2.0 * VN.air_density_kg_m3 * VN.rotor_disc_area_sprop_m2
    differ = 0
    for tz in (-VN.weight_N * rng.uniform(0.1, 3.0, 20000)).tolist():
        x = abs(tz) / k
        differ += x ** 0.5 != math.sqrt(x)
        assert_identical(se3_kernel.still_air_drag_ned(r, v, tz, veh, gk[7]),
                         still_air_drag_ned(r, v, tz, VN))
    assert differ > 3, differ


def test_output_types_are_the_python_types():
    py, comp = PAIRS[("nominal", "preset")]
    meas = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    ref = Reference.hold((0.0, 0.0, -100.0))
    state = comp.initial_state(meas, ref)
    new, out = comp.update(state, meas, ref)
    assert new == () and isinstance(out, ControllerOutput)
    assert isinstance(out.command, ActuatorCommand)
    assert type(out.singular) is bool and all(type(x) is bool for x in out.saturation)
    assert all(type(x) is float for x in _leaves((out.command, out.tau_Nm, out.r_p, out.t_z_N)))
    assert_identical(py.update(state, meas, ref), (new, out))


def test_nan_and_infinite_inputs_behave_as_python():
    py, comp = PAIRS[("nominal", "preset")]
    ref = Reference.hold((0.0, 0.0, -100.0))
    good = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    assert_identical(py.update((), good._replace(omega_frd_rad_s=(math.nan, 0.0, 0.0)), ref),
                     comp.update((), good._replace(omega_frd_rad_s=(math.nan, 0.0, 0.0)), ref))
    cases = [(good._replace(eta_rad=(0.0, 0.0, math.inf)), "math domain error"),
             (good._replace(eta_rad=(-math.inf, 0.0, 0.0)), "math domain error"),
             (good._replace(v_ned_m_s=(math.nan, 0.0, 0.0)), "not finite"),  # flatness
             # p_x NaN, wanted acceleration downward: the floor limits, the axis is NaN
             (good._replace(p_ned_m=(math.nan, 0.0, -110.0)), "roll of 90 deg")]
    for bad, msg in cases:
        with pytest.raises(ValueError, match=msg):
            py.update((), bad, ref)
        with pytest.raises(ValueError, match=msg):
            comp.update((), bad, ref)
        ok = comp._step(bad.p_ned_m, bad.v_ned_m_s, bad.eta_rad, bad.omega_frd_rad_s, ref.p,
                        ref.psi, *comp.kernel_rows())[0]
        assert ok is False


def test_division_by_zero_in_the_kernel_runs_python():
    """The kernel raises ZeroDivisionError where Python does (numba's Python error model);
    update() then runs update_reference, whose exception (or result) the caller gets."""
    py = PAIRS[("nominal", "preset")][0]
    comp = Se3Law("se3", VN, G, kernel="compiled")
    meas = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    ref = Reference.hold((0.0, 0.0, -100.0))
    calls = []

    def raising(*args):
        calls.append(args)
        raise ZeroDivisionError("division by zero")

    comp._step = raising
    assert_identical(comp.update((), meas, ref), py.update((), meas, ref))
    assert len(calls) == 1


# --- whole flights --------------------------------------------------------------------------


class _Recorder:
    """A ControlLaw that forwards to ``inner`` and keeps every update's (state, output)."""

    def __init__(self, inner: Se3Law) -> None:
        self.inner = inner
        self.steps: list = []
        self.name, self.rate_hz = inner.name, inner.rate_hz

    def initial_state(self, meas, ref):
        return self.inner.initial_state(meas, ref)

    def update(self, state, meas, ref):
        r = self.inner.update(state, meas, ref)
        self.steps.append(r)
        return r


def test_closed_loop_flight_is_identical():
    sc, plan = load_scenario("scenario2"), load_flight_plan("scenario2")
    laws, records = {}, {}
    for kernel in ("reference", "compiled"):
        law = _Recorder(Se3Law("se3", VN, G, kernel=kernel))
        assert law.inner.kernel_form == kernel
        records[kernel] = run_closed_loop(sc, plan, law, duration_s=3.0)
        laws[kernel] = law
    a, b = laws["reference"].steps, laws["compiled"].steps
    assert len(a) == len(b) >= 2900
    for x, y in zip(a, b, strict=True):
        assert_identical(x, y)
    ra, rb = records["reference"], records["compiled"]
    for field in ("t", "p", "v", "eta", "command", "saturated", "singular", "t_z"):
        np.testing.assert_array_equal(getattr(rb, field), getattr(ra, field), err_msg=field)


# --- the choice of path ---------------------------------------------------------------------


def test_kernel_choice():
    assert Se3Law("se3", VN, G).kernel_form == "compiled"
    assert Se3Law("se3", VN, G, kernel="reference").kernel_form == "reference"
    assert Se3Law("se3", VN, G, kernel="reference").kernel is se3_kernel
    small = dataclasses.replace(G, allocation="small_angle")
    assert not se3_kernel.covers(small)
    assert Se3Law("se3", VN, small).kernel_form == "reference"
    with pytest.raises(ValueError, match="kernel 'compiled'"):
        Se3Law("se3", VN, small, kernel="compiled")
    with pytest.raises(NoBatchForm, match="exact allocation"):
        Se3Law("se3", VN, small).kernel_rows()
    with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference', got"):
        Se3Law("se3", VN, G, kernel="numba")
