"""The compiled controller update is the Python update, bit for bit.

``Controller.update`` runs :func:`autopilot.control.controller_kernel.update` (numba) for the
presets it covers; :meth:`Controller.update_reference` is the reference (the paper's equations, one
function each). The rule of the compiled paths: no change to the controller's numbers, so every
comparison here is exact: the same type and the same 64 bits for every float of the new state and
the output (NaN: both NaN), over

- hypothesis-drawn measurements, references and controller states, singular (tilt beyond
  tiltmax, |T_z| below tzmin) and saturating ones included, for the covered preset variants;
- a seeded sweep that checks both branches (guard, allocation limits) are really exercised;
- the exact allocation alone against ``Allocator.allocate`` (saturating inputs);
- whole closed-loop flights (scenario 2, robust and paper presets): every update's state and
  output, and the flight record.

Plus the choice of path (``kernel=``); the numba cache fallback is tests/glmav/test_jit.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.control import controller_kernel
from autopilot.control.allocation import Allocator
from autopilot.control.controller import Controller, ControllerOutput, ControllerState
from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments.closed_loop import run_closed_loop
from glmav.signals import ActuatorCommand, Measurement, Reference
from sitl.scenario import load_scenario
from tests.twins.bits import assert_identical
from tests.twins.bits import finite as _f
from tests.twins.bits import leaves as _leaves
from tests.twins.bits import vec3 as _vec

VN = load_nominal_vehicle()
ROBUST, PAPER = load_gains("robust"), load_gains("paper")
VARIANTS = {  # every branch of the kernel: extended / paper observer, yaw observer, sgn, bound
    "robust": ROBUST,
    "paper": PAPER,
    "robust-sgn-scalar": dataclasses.replace(ROBUST, robust_fn="sgn", theta_p_bound="scalar"),
    "paper-sgn": dataclasses.replace(PAPER, robust_fn="sgn"),
}
PAIRS = {k: (Controller(VN, g, kernel="reference"), Controller(VN, g, kernel="compiled"))
         for k, g in VARIANTS.items()}


def _both(key, state, meas, ref):
    py, comp = PAIRS[key]
    a, b = py.update(state, meas, ref), comp.update(state, meas, ref)
    assert_identical(a, b)
    return a


# --- drawn inputs ---------------------------------------------------------------------------


@st.composite
def _case(draw):
    key = draw(st.sampled_from(sorted(VARIANTS)))
    n = 4 if VARIANTS[key].extended else 3
    tilt = st.one_of(_f(-0.8, 0.8), _f(-1.56, 1.56))  # beyond tiltmax = 1.396: guard
    eta = (draw(tilt), draw(tilt), draw(_f(-10.0, 10.0)))
    meas = Measurement(0.0, draw(_vec(-500.0, 500.0)), draw(_vec(-30.0, 30.0)), eta,
                       draw(_vec(-15.0, 15.0)))
    ref = Reference(tuple(draw(_vec(-200.0, 200.0)) for _ in range(5)),
                    draw(st.tuples(_f(-10.0, 10.0), _f(-5.0, 5.0), _f(-5.0, 5.0))))
    tz = draw(st.one_of(_f(-3.0 * VN.weight_N, 0.5),  # saturating, normal, reversed
                        _f(-0.6, 0.6)))  # |T_z| < tzmin = 0.4: singular
    state = ControllerState(tz, draw(_f(-200.0, 200.0)),
                            tuple(draw(_f(-300.0, 300.0)) for _ in range(3 * n)),
                            draw(st.tuples(_f(-20.0, 20.0), _f(-20.0, 20.0))))
    return key, state, meas, ref


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_compiled_update_is_the_python_update(case):
    _both(*case)


def _random_case(rng, n):
    eta = (rng.normal(0, 0.6), rng.normal(0, 0.6), rng.uniform(-7, 7))
    p, v, w = (tuple(rng.normal(0, s, 3).tolist()) for s in (3.0, 3.0, 2.0))
    meas = Measurement(0.0, p, v, tuple(float(e) for e in eta), w)
    ref = Reference(tuple(tuple(rng.normal(0, 2, 3).tolist()) for _ in range(5)),
                    tuple(rng.normal(0, 1, 3).tolist()))
    tz = float(-VN.weight_N * rng.uniform(-0.05, 2.5))
    state = ControllerState(tz, float(rng.normal(0, 5)), tuple(rng.normal(0, 5, 3 * n).tolist()),
                            tuple(rng.normal(0, 2, 2).tolist()))
    return state, meas, ref


@pytest.mark.parametrize("key", sorted(VARIANTS))
def test_sweep_exercises_guard_and_saturation(key):
    rng = np.random.default_rng(16)
    n = 4 if VARIANTS[key].extended else 3
    singular = saturated = plain = 0
    for _ in range(3000):
        _, out = _both(key, *_random_case(rng, n))
        singular += out.singular
        saturated += (not out.singular) and out.saturation.any
        plain += not (out.singular or out.saturation.any)
    assert singular > 100 and saturated > 100 and plain > 100, (singular, saturated, plain)


def test_output_types_are_the_python_types():
    py, comp = PAIRS["robust"]
    meas = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    ref = Reference.hold((0.0, 0.0, -100.0))
    state = comp.initial_state(meas, ref)
    new, out = comp.update(state, meas, ref)
    assert isinstance(new, ControllerState) and isinstance(out, ControllerOutput)
    assert isinstance(out.command, ActuatorCommand)
    assert len(new.obs_p) == 12 and len(PAIRS["paper"][1].update(
        PAIRS["paper"][1].initial_state(meas, ref), meas, ref)[0].obs_p) == 9
    assert all(type(x) is float for x in _leaves((new, out.command, out.tau_Nm, out.r_p)))
    assert_identical(py.update(state, meas, ref), (new, out))


def test_nan_and_infinite_inputs_behave_as_python():
    py, comp = PAIRS["robust"]
    ref = Reference.hold((0.0, 0.0, -100.0))
    good = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    state = py.initial_state(good, ref)
    for nan_in in (good._replace(v_ned_m_s=(math.nan, 0.1, 0.0)),
                   good._replace(eta_rad=(0.0, math.nan, 0.3))):  # math.cos(nan) is nan
        assert_identical(py.update(state, nan_in, ref), comp.update(state, nan_in, ref))
    for bad in (good._replace(eta_rad=(0.0, 0.0, math.inf)),  # math.cos(inf): ValueError
                good._replace(eta_rad=(-math.inf, 0.0, 0.0))):
        with pytest.raises(ValueError, match="math domain error"):
            py.update(state, bad, ref)
        with pytest.raises(ValueError, match="math domain error"):
            comp.update(state, bad, ref)
    far = Reference(ref.p, (-1.7e308, 0.0, 0.0))  # psi - psi_d overflows: math.fmod(inf)
    wide = good._replace(eta_rad=(0.0, 0.0, 1.7e308))
    with pytest.raises(ValueError):
        py.update(state, wide, far)
    with pytest.raises(ValueError):
        comp.update(state, wide, far)


def test_division_by_zero_in_the_kernel_runs_python():
    """The kernel raises ZeroDivisionError where Python does (numba's Python error model);
    update() then runs update_reference, whose exception (or result) the caller gets."""
    py = PAIRS["paper"][0]
    comp = Controller(VN, PAPER, kernel="compiled")
    meas = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    ref = Reference.hold((0.0, 0.0, -100.0))
    state = py.initial_state(meas, ref)
    calls = []

    def raising(*args):
        calls.append(args)
        raise ZeroDivisionError("division by zero")

    comp._step = raising
    assert_identical(comp.update(state, meas, ref), py.update(state, meas, ref))
    assert len(calls) == 1


@pytest.mark.parametrize("key", ["robust", "paper"])
def test_held_state_is_only_the_state_the_last_update_returned(key):
    """A chain of updates (the kernel reads the state it wrote) against the Python update, and
    states that are not the last one returned: an older one, an equal copy, one after a step
    the kernel declined (infinite angle: Python raises)."""
    py = PAIRS[key][0]
    comp = Controller(VN, VARIANTS[key], kernel="compiled")
    rng = np.random.default_rng(7)
    n = 4 if VARIANTS[key].extended else 3
    state, meas, ref = _random_case(rng, n)
    chain = [state]
    for _ in range(50):
        meas = meas._replace(p_ned_m=tuple(rng.normal(0, 3.0, 3).tolist()))
        a, b = py.update(chain[-1], meas, ref), comp.update(chain[-1], meas, ref)
        assert_identical(a, b)
        chain.append(b[0])
    assert comp._held_state is chain[-1]
    for old in (chain[10], ControllerState(*chain[-1]), chain[-2], chain[-1]):
        assert_identical(py.update(old, meas, ref), comp.update(old, meas, ref))
    last = comp.update(chain[-1], meas, ref)[0]
    bad = meas._replace(eta_rad=(0.0, 0.0, math.inf))
    with pytest.raises(ValueError, match="math domain error"):
        comp.update(last, bad, ref)
    assert_identical(py.update(last, meas, ref), comp.update(last, meas, ref))


@pytest.mark.parametrize("key", ["robust", "paper"])
def test_a_reference_passed_again_is_the_python_update(key):
    """A held point (the same Reference object at every step: the kernel reads its floats from
    arrays from the second step on), then another one, one whose leaves are not all floats
    (kept as tuples), and a moving reference, against the Python update."""
    py = PAIRS[key][0]
    comp = Controller(VN, VARIANTS[key], kernel="compiled")
    rng = np.random.default_rng(11)
    n = 4 if VARIANTS[key].extended else 3
    state, meas, _ = _random_case(rng, n)
    held = Reference(tuple(tuple(rng.normal(0, 2, 3).tolist()) for _ in range(5)),
                     tuple(rng.normal(0, 1, 3).tolist()))
    other = Reference.hold((1.0, -2.0, -30.0), 0.5)
    ints = Reference(((1, 2, -30), (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0)), (0, 0, 0))
    refs = [held] * 20 + [other] * 5 + [held] * 3 + [ints] * 4
    refs += [_random_case(rng, n)[2] for _ in range(5)]
    prev = None
    for ref in refs:
        meas = meas._replace(p_ned_m=tuple(rng.normal(0, 3.0, 3).tolist()))
        a, b = py.update(state, meas, ref), comp.update(state, meas, ref)
        assert_identical(a, b)
        state = b[0]
        if ref is prev:  # from the second step on
            assert comp._ref_filled is ref and comp._ref_arrays == (ref is not ints)
        prev = ref


def test_a_copied_controller_keeps_its_own_state():
    """copy.copy and pickle of a controller: the copy and the original, stepped in turns each
    with its own chain of states and a held reference, both stay the Python update."""
    import copy
    import pickle

    py = PAIRS["robust"][0]
    comp = Controller(VN, ROBUST, kernel="compiled")
    rng = np.random.default_rng(5)
    s0, meas, ref = _random_case(rng, 4)
    a = comp.update(s0, meas, ref)[0]
    a = comp.update(a, meas, ref)[0]  # the original's state and reference are in its arrays
    for twin in (copy.copy(comp), pickle.loads(pickle.dumps(comp))):
        states = {id(comp): a, id(twin): s0}
        for k in range(12):
            law = comp if k % 2 else twin
            st_ = states[id(law)]
            m = meas._replace(p_ned_m=tuple(rng.normal(0, 3.0, 3).tolist()))
            want, got = py.update(st_, m, ref), law.update(st_, m, ref)
            assert_identical(want, got)
            states[id(law)] = got[0]
        a = states[id(comp)]


@settings(max_examples=300, deadline=None)
@given(_f(-4.0 * VN.weight_N, 2.0), _f(-0.3, 0.3), _f(-0.3, 0.3), _f(-0.2, 0.2))
def test_kernel_allocation_is_allocator_allocate(tz, el, em, en):
    al = Allocator(VN, "exact")
    veh = PAIRS["robust"][1]._kveh
    ref = al.allocate(tz, el, em, en)
    cmd, ach, sat = controller_kernel._allocate(tz, el, em, en, veh)
    assert_identical((ActuatorCommand(*cmd), ach, tuple(sat)),
                     (ref.command, tuple(ref.achieved), tuple(ref.saturation)))


# --- whole flights --------------------------------------------------------------------------


class _Recorder:
    """A ControlLaw that forwards to ``inner`` and keeps every update's (state, output)."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.steps: list = []
        self.name, self.rate_hz = inner.name, inner.rate_hz

    def initial_state(self, meas, ref):
        return self.inner.initial_state(meas, ref)

    def update(self, state, meas, ref):
        r = self.inner.update(state, meas, ref)
        self.steps.append(r)
        return r


@pytest.mark.parametrize("preset", ["robust", "paper"])
def test_closed_loop_flight_is_identical(preset):
    sc, plan = load_scenario("scenario2"), load_flight_plan("scenario2")
    laws, records = {}, {}
    for kernel in ("reference", "compiled"):
        law = _Recorder(Controller(VN, load_gains(preset), name=preset, kernel=kernel))
        assert law.inner.kernel == kernel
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
    assert Controller(VN, ROBUST).kernel == "compiled"
    assert Controller(VN, PAPER, kernel="reference").kernel == "reference"
    for other in (dataclasses.replace(PAPER, feedback="state"),
                  dataclasses.replace(PAPER, allocation="small_angle")):
        assert not controller_kernel.covers(other)
        assert Controller(VN, other).kernel == "reference"
        assert Controller(VN, other, kernel="reference").kernel == "reference"
        with pytest.raises(ValueError, match="kernel 'compiled'"):
            Controller(VN, other, kernel="compiled")
    for old in ("numba", "python"):  # the words of the old switches are refused, by name
        with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference', got"):
            Controller(VN, PAPER, kernel=old)
