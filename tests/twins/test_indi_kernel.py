"""The compiled INDI update is the Python update, bit for bit.

``IndiLaw.update`` runs :func:`autopilot.control.indi_kernel.update` (numba) when the gains ask
for the exact fallback allocation (every preset); :meth:`IndiLaw.update_reference` is the
reference. The rule of the compiled paths: no change to the law's numbers, so every comparison
here is exact (the same NamedTuple types, leaf types and 64 bits of every float; NaN: both NaN),
over

- hypothesis-drawn measurements, references and law states (filter states, last commands
  inside and outside the actuator box, rotor speeds), on the nominal vehicle (no rotor lag:
  the actuator state is the command) and on one with a rotor lag, at two filter cut-offs;
- a seeded sweep that checks, by watching the reference, that every branch is taken: the
  increment inside the box, the fallback through the shared allocation (saturating or not),
  the roll/pitch limit, the thrust vector's tilt and minimum-thrust limits;
- the inputs where Python raises (infinite attitude or swashplate angle, the flatness map's
  non-finite acceleration, a zero lower-rotor speed in the last command): the compiled path
  raises the same exception;
- a whole closed-loop flight (Scenario 2 with its loads): every update's state and output,
  and the flight record;

plus the choice of path (``kernel=``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.control import indi, indi_kernel, registry
from autopilot.control.allocation import Saturation, forward_exact
from autopilot.control.controller import ControllerOutput
from autopilot.control.flatness import NotFinite
from autopilot.control.indi import IndiLaw, IndiState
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
GAINS = registry.load_preset("indi")
LAGGED = dataclasses.replace(VN, rotor_time_constant_s=0.02, mass_kg=0.45, jzz_kg_m2=3.1e-4)
VARIANTS = {  # (vehicle, gains): lag 1 (the command) and lag < 1, two filters
    "preset": (VN, GAINS),
    "lagged": (LAGGED, GAINS),
    "lagged-20hz": (LAGGED, dataclasses.replace(GAINS, filter_cutoff_hz=20.0,
                                                 filter_damping=0.9)),
}
PAIRS = {k: (IndiLaw("indi", v, g, kernel="reference"), IndiLaw("indi", v, g, kernel="compiled"))
         for k, (v, g) in VARIANTS.items()}
W1MAX, W2MAX = VN.omega1_max_rad_s, VN.omega2_max_rad_s


def _run(law, state, meas, ref):
    try:
        return law.update(state, meas, ref)
    except (ValueError, ZeroDivisionError) as exc:
        return exc


def _both(key, state, meas, ref):
    """The reference's and the compiled law's results, identical (or the same exception)."""
    py, comp = PAIRS[key]
    a, b = _run(py, state, meas, ref), _run(comp, state, meas, ref)
    if isinstance(a, Exception):
        assert type(b) is type(a) and str(b) == str(a), (a, b)
    else:
        assert_identical(a, b)
    return a


def _state(v: list[float]) -> IndiState:
    t = [tuple(float(x) for x in v[i:i + 3]) for i in range(0, 24, 3)]
    return IndiState(*t, ActuatorCommand(*(float(x) for x in v[24:28])),
                     (float(v[28]), float(v[29])))


# --- drawn inputs ---------------------------------------------------------------------------


@st.composite
def _case(draw):
    key = draw(st.sampled_from(sorted(VARIANTS)))
    hold = draw(_vec(-50.0, 50.0))
    meas = Measurement(0.0, tuple(h + draw(_f(-20.0, 20.0)) for h in hold),
                       draw(_vec(-15.0, 15.0)),
                       (draw(_f(-1.2, 1.2)), draw(_f(-1.2, 1.2)), draw(_f(-10.0, 10.0))),
                       draw(_vec(-10.0, 10.0)))
    ref = Reference((hold, draw(_vec(-5.0, 5.0)), draw(_vec(-12.0, 12.0)),
                     draw(_vec(-30.0, 30.0)), draw(_vec(-100.0, 100.0))),
                    (draw(_f(-10.0, 10.0)), draw(_f(-3.0, 3.0)), draw(_f(-10.0, 10.0))))
    w = 0.3 * VN.weight_N
    filters = [draw(_vec(-15.0, 15.0)), draw(_vec(-30.0, 30.0)),  # v_f, a_f
               draw(_vec(-10.0, 10.0)), draw(_vec(-200.0, 200.0)),  # w_f, w'_f
               draw(_vec(-3.0 * w, 3.0 * w)), draw(_vec(-100.0, 100.0)),  # T_f, T_f'
               draw(_vec(-0.05, 0.05)), draw(_vec(-5.0, 5.0))]  # K_f, K_f'
    cmd = ActuatorCommand(draw(_f(0.0, 1.1 * W1MAX)),
                          draw(st.one_of(_f(1.0, 1.1 * W2MAX), st.just(0.0))),
                          draw(_f(-0.35, 0.35)), draw(_f(-0.35, 0.35)))
    rotor = (draw(_f(0.0, 1.1 * W1MAX)), draw(_f(0.0, 1.1 * W2MAX)))
    return key, IndiState(*filters, cmd, rotor), meas, ref


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_compiled_update_is_the_python_update(case):
    _both(*case)


def _random_case(rng):
    hold = tuple(rng.normal(0.0, 5.0, 3).tolist())
    spread = rng.choice([0.05, 1.0, 10.0])  # near the reference, a step, a big step
    p = tuple((np.array(hold) + rng.normal(0.0, spread, 3)).tolist())
    meas = Measurement(0.0, p, tuple(rng.normal(0.0, spread, 3).tolist()),
                       tuple((rng.normal(0.0, 0.3, 3) * (1.0, 1.0, 10.0)).tolist()),
                       tuple(rng.normal(0.0, 0.5 * spread, 3).tolist()))
    ref = Reference((hold, *(tuple(rng.normal(0.0, 0.5 * spread, 3).tolist()) for _ in range(4))),
                    tuple(rng.normal(0.0, 0.5, 3).tolist()))
    py = PAIRS["lagged"][0]
    s0 = py.initial_state(meas, ref)
    x = np.array(IndiLaw.state_vector(s0))
    x[:24] += rng.normal(0.0, 0.2 * spread, 24)
    x[24:26] *= rng.uniform(0.8, 1.2, 2)
    x[26:28] = rng.uniform(-0.2, 0.2, 2)
    x[28:30] *= rng.uniform(0.8, 1.2, 2)
    return _state(x.tolist()), meas, ref


def test_sweep_takes_every_branch(monkeypatch):
    """The branches, counted on the reference (its allocator, _limit_roll_pitch and
    thrust_vector watched) while the compiled path is held to it."""
    py = PAIRS["lagged"][0]
    calls = {"alloc": 0, "limited": 0, "thrust_limited": 0}
    allocate, limit, thrust = py.allocator.allocate, py._limit_roll_pitch, indi.thrust_vector

    def alloc_spy(*a):
        calls["alloc"] += 1
        return allocate(*a)

    def limit_spy(*a):
        r = limit(*a)
        calls["limited"] += r[1]
        return r

    def thrust_spy(*a):
        r = thrust(*a)
        calls["thrust_limited"] += r[2]
        return r

    monkeypatch.setattr(py.allocator, "allocate", alloc_spy)
    monkeypatch.setattr(py, "_limit_roll_pitch", limit_spy)
    monkeypatch.setattr(indi, "thrust_vector", thrust_spy)
    rng = np.random.default_rng(7)
    n = 1500
    box = alloc_sat = alloc_plain = 0
    for _ in range(n):
        before = calls["alloc"]
        _, out = _both("lagged", *_random_case(rng))
        if calls["alloc"] == before:
            box += 1
        elif out.saturation.any:
            alloc_sat += 1
        else:
            alloc_plain += 1
    assert box > 200 and alloc_sat > 200 and alloc_plain > 10, (box, alloc_sat, alloc_plain)
    assert 50 < calls["limited"] < n - 50 and 50 < calls["thrust_limited"] < n - 50, calls


def test_output_types_are_the_python_types():
    py, comp = PAIRS["preset"]
    meas = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    ref = Reference.hold((0.0, 0.0, -100.0), 0.2)
    state = comp.initial_state(meas, ref)
    new, out = comp.update(state, meas, ref)
    assert isinstance(new, IndiState) and isinstance(out, ControllerOutput)
    assert isinstance(new.command, ActuatorCommand) and isinstance(out.saturation, Saturation)
    assert all(type(x) is float for x in _leaves((new, out.command, out.tau_Nm, out.r_p,
                                                  out.phi_p_hat, out.t_z_N, out.phi_psi_hat)))
    assert out.singular is False and all(type(x) is bool for x in out.saturation)
    assert_identical(py.update(state, meas, ref), (new, out))
    assert len(IndiLaw.state_vector(new)) == indi_kernel.STATE_SIZE


def test_inputs_where_python_raises_raise_alike():
    py, comp = PAIRS["preset"]
    ref = Reference.hold((0.0, 0.0, -100.0))
    good = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    state = py.initial_state(good, ref)
    # NaN passes through both (math.cos(nan) is nan) until the flatness map names it
    cases = [(state, good._replace(eta_rad=(0.0, math.inf, 0.3)), ref),  # math.cos(inf)
             (state, good._replace(v_ned_m_s=(math.nan, 0.0, 0.0)), ref),  # flat_state
             (state, good._replace(p_ned_m=(math.inf, 0.0, -100.0)), ref),
             (state, good, Reference(ref.p, (math.inf, 0.0, 0.0))),  # math.sin(inf)
             (state._replace(command=state.command._replace(delta_cx_rad=-math.inf)), good,
              ref)]
    kinds = set()
    for s, m, r in cases:
        exc = _both("preset", s, m, r)
        assert isinstance(exc, Exception), (s, m, r)
        kinds.add(type(exc))
        # the kernel itself declines (it does not raise): the scalar law then ran Python
        res = indi_kernel.update(m.p_ned_m, m.v_ned_m_s, m.eta_rad, m.omega_frd_rad_s, *s[:8],
                                 s.command, s.rotor, r.p, r.psi, comp._kveh, comp._kgk)
        assert res[0] is False
    assert kinds == {ValueError, NotFinite}  # NotFinite: the NaN velocity
    # the lower rotor stopped (omega2_min is 0) or so slow that d beta W2 underflows: no
    # swashplate authority to linearise, both paths fly the allocation instead of dividing by 0
    for o2 in (0.0, 1e-160):
        s0 = state._replace(command=state.command._replace(omega2_rad_s=o2))
        new, out = _both("preset", s0, good, ref)
        assert out.command.omega2_rad_s > 0.0  # the allocation spins the lower rotor up
        assert new.command == out.command
        ach = forward_exact(py.params, out.command)  # what the command achieves, to rounding
        np.testing.assert_allclose((out.t_z_N, *out.tau_achieved_Nm), ach, rtol=1e-12,
                                   atol=1e-15)
    # a NaN the flatness map does not see (a rate) flows through both alike
    a = _both("preset", state, good._replace(omega_frd_rad_s=(math.nan, 0.0, 0.0)), ref)
    assert math.isnan(a[1].tau_Nm[0])


def test_division_by_zero_in_the_kernel_runs_python():
    """A ZeroDivisionError from the kernel (numba's Python error model: a division the kernel
    does not test first) makes update() run update_reference, whose result the caller gets."""
    py = PAIRS["preset"][0]
    comp = IndiLaw("indi", VN, GAINS, kernel="compiled")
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


# --- a whole flight --------------------------------------------------------------------------


class _Recorder:
    """A ControlLaw that forwards to ``inner`` and keeps every update's (state, output)."""

    def __init__(self, inner: IndiLaw) -> None:
        self.inner = inner
        self.steps: list = []
        self.name, self.rate_hz, self.dt = inner.name, inner.rate_hz, inner.dt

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
        law = _Recorder(IndiLaw("indi", VN, GAINS, kernel=kernel))
        assert law.inner.kernel_choice == kernel
        records[kernel] = run_closed_loop(sc, plan, law, duration_s=3.0)
        laws[kernel] = law
    a, b = laws["reference"].steps, laws["compiled"].steps
    assert len(a) == len(b) >= 2900
    for x, y in zip(a, b, strict=True):
        assert_identical(x, y)
    ra, rb = records["reference"], records["compiled"]
    for field in ("t", "p", "v", "eta", "command", "saturated", "singular", "t_z"):
        np.testing.assert_array_equal(getattr(rb, field), getattr(ra, field), err_msg=field)
    # the flight is not trivial: the initial step saturates nothing but moves everything
    assert np.ptp(ra.p[:, 0]) > 0.5 and np.ptp(ra.command[:, 2]) > 1e-3


# --- the choice of path ---------------------------------------------------------------------


def test_kernel_choice():
    assert registry.build("indi", VN).kernel_choice == "compiled"
    assert IndiLaw("indi", VN, GAINS, kernel="reference").kernel_choice == "reference"
    assert IndiLaw("indi", VN, GAINS).kernel is indi_kernel
    small = dataclasses.replace(GAINS, allocation="small_angle")
    assert not indi_kernel.covers(small) and indi_kernel.covers(GAINS)
    assert IndiLaw("indi", VN, small).kernel_choice == "reference"
    with pytest.raises(ValueError, match="kernel 'compiled': the compiled INDI update covers"):
        IndiLaw("indi", VN, small, kernel="compiled")
    with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference', got"):
        IndiLaw("indi", VN, GAINS, kernel="numba")
