"""The compiled PID update is the Python update, bit for bit.

``PidLaw.update`` runs :func:`autopilot.control.pid_kernel.update` (numba);
:meth:`PidLaw.update_reference` is the reference. As for the paper law
(tests/twins/test_controller_kernel.py), every comparison is exact: the same NamedTuple types, the
same leaf types and the same 64 bits for every float of the new state and the output, over

- hypothesis-drawn measurements, references and states (saturating, tilt- and thrust-limited,
  held and engaged integrators) for the preset and its variants (no flatness feed-forward, no
  drag feed-forward, no start-up hold);
- a seeded sweep that counts each branch the kernel has (limited thrust vector, allocation
  thrust / swashplate-or-yaw limits, the hold held / engaging / counting down, plain);
- NaN and infinite inputs (the reference raises: so does the compiled path), a division by zero;
- a whole closed-loop flight (Scenario 1, the start-up hold and its end included): every
  update's state and output, and the flight record.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.control import pid as pid_module
from autopilot.control import pid_kernel, registry
from autopilot.control.allocation import Saturation
from autopilot.control.batch_law import CompiledLaw, NoBatchForm
from autopilot.control.controller import ControllerOutput
from autopilot.control.pid import PidLaw, PidState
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
PID = registry.load_preset("pid")
VARIANTS = {
    "preset": PID,
    "no-flatness": dataclasses.replace(PID, feedforward="none"),
    "no-drag": dataclasses.replace(PID, drag_feedforward=False),
    "no-hold": dataclasses.replace(PID, velint_hold_s=0.0),
}
PAIRS = {k: (PidLaw("pid", VN, g, kernel="reference"), PidLaw("pid", VN, g, kernel="compiled"))
         for k, g in VARIANTS.items()}


def _both(key, state, meas, ref):
    py, comp = PAIRS[key]
    a, b = py.update_reference(state, meas, ref), comp.update(state, meas, ref)
    assert_identical(a, b)
    return a


# --- drawn inputs ---------------------------------------------------------------------------


@st.composite
def _case(draw):
    key = draw(st.sampled_from(sorted(VARIANTS)))
    eta = (draw(_f(-1.2, 1.2)), draw(_f(-1.2, 1.2)), draw(_f(-10.0, 10.0)))
    pd0 = draw(_vec(-50.0, 50.0))
    # near the reference (the hold engages, nothing limited) or anywhere (limits, saturation)
    off = draw(st.one_of(_vec(-0.02, 0.02), _vec(-0.5, 0.5), _vec(-100.0, 100.0)))
    meas = Measurement(0.0, (pd0[0] + off[0], pd0[1] + off[1], pd0[2] + off[2]),
                       draw(_vec(-20.0, 20.0)), eta, draw(_vec(-10.0, 10.0)))
    ref = Reference((pd0,) + tuple(draw(_vec(-20.0, 20.0)) for _ in range(4)),
                    (draw(_f(-10.0, 10.0)), draw(_f(-3.0, 3.0)), draw(_f(-3.0, 3.0))))
    hold = draw(st.one_of(st.just(0.0), st.just(0.0005), _f(0.0, 5.0)))
    state = PidState(draw(_vec(-5.0, 5.0)), draw(_vec(-20.0, 20.0)), draw(_vec(-20.0, 20.0)),
                     draw(_vec(-50.0, 50.0)), draw(_vec(-10.0, 10.0)), draw(_vec(-200.0, 200.0)),
                     hold)
    return key, state, meas, ref


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_compiled_update_is_the_python_update(case):
    _both(*case)


def _random_case(rng, flat):
    """Half calm (near the reference, small rates: nothing limited), half wild."""
    k = 1.0 if rng.random() < 0.5 else 0.05
    pd0 = tuple(rng.normal(0, 5, 3).tolist())
    scale = float(rng.choice([0.003, 0.3, 3.0, 30.0])) * k
    p = tuple((np.array(pd0) + rng.normal(0, scale, 3)).tolist())
    eta = (float(rng.normal(0, 0.4 * k)), float(rng.normal(0, 0.4 * k)),
           float(rng.uniform(-7, 7)))
    pd1 = tuple(rng.normal(0, 1.5, 3).tolist())
    meas = Measurement(0.0, p, tuple((np.array(pd1) + rng.normal(0, 2 * k, 3)).tolist()), eta,
                       tuple(rng.normal(0, 1.5 * k, 3).tolist()))
    ref = Reference((pd0, pd1) + tuple(tuple(rng.normal(0, 1.5 * k, 3).tolist())
                                       for _ in range(3)),
                    (eta[2] + float(rng.normal(0, k)), *rng.normal(0, k, 2).tolist()))
    hold = float(rng.choice([0.0, 0.0005, 2.0]))
    state = PidState(*(tuple(rng.normal(0, s * k, 3).tolist()) for s in (1, 3, 2, 5, 1.5, 30)),
                     hold)
    if k < 1.0:  # the D terms' filters near the measurement (else their derivative is wild)
        vr = np.array(meas.v_ned_m_s) - (np.array(pd1) if flat else 0.0)
        state = state._replace(v_prev=tuple((vr + rng.normal(0, 1e-4, 3)).tolist()),
                               w_prev=tuple((np.array(meas.omega_frd_rad_s)
                                             + rng.normal(0, 1e-3, 3)).tolist()))
    return state, meas, ref


@pytest.mark.parametrize("key", sorted(VARIANTS))
def test_sweep_exercises_every_branch(key, monkeypatch):
    """Every branch of the kernel is taken, each on > 50 of 3000 cases: the thrust vector
    limited (counted on the reference's thrust_vector) or not, the allocation's thrust and
    swashplate/yaw limits, the hold kept (counting down), ending by the band or by time."""
    limited = []
    tv = pid_module.thrust_vector

    def counting(*args):
        r = tv(*args)
        limited.append(r[2])
        return r

    monkeypatch.setattr(pid_module, "thrust_vector", counting)
    rng = np.random.default_rng(23)
    n = dict(limited=0, free=0, sat_thrust=0, sat_rate=0, plain=0, held=0, engaged=0, timed=0)
    for _ in range(3000):
        state, meas, ref = _random_case(rng, VARIANTS[key].feedforward == "flatness")
        new, out = _both(key, state, meas, ref)
        s = out.saturation
        n["limited" if limited[-1] else "free"] += 1
        n["sat_thrust"] += s.thrust
        n["sat_rate"] += s.delta or s.yaw
        n["plain"] += not (limited[-1] or s.any)
        if state.hold_s > 0.0:
            n["held"] += new.hold_s > 0.0
            n["engaged"] += new.hold_s == 0.0
            n["timed"] += new.hold_s < 0.0
    assert all(v > 50 for v in n.values()), str(n)


def test_output_types_are_the_python_types():
    py, comp = PAIRS["preset"]
    meas = Measurement(0.0, (0.1, -0.2, -100.0), (0.3, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    ref = Reference(((0.0, 0.0, -100.0), (0.5, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0),
                     (0.0, 0.0, 0.1)), (0.3, 0.1, 0.0))
    state = comp.initial_state(meas, ref)
    new, out = comp.update(state, meas, ref)
    assert isinstance(new, PidState) and isinstance(out, ControllerOutput)
    assert isinstance(out.command, ActuatorCommand) and isinstance(out.saturation, Saturation)
    assert all(type(x) is float for x in _leaves((new, out.command, out.tau_Nm, out.r_p,
                                                  out.tau_achieved_Nm, out.phi_p_hat)))
    assert all(type(x) is bool for x in (*out.saturation, out.singular))
    assert_identical(py.update_reference(state, meas, ref), (new, out))


def test_nan_and_infinite_inputs_behave_as_python():
    py, comp = PAIRS["preset"]
    ref = Reference.hold((0.0, 0.0, -100.0), 0.3)
    good = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                       (0.0, 0.1, -0.1))
    state = py.initial_state(good, ref)
    nan_v = good._replace(v_ned_m_s=(math.nan, 0.1, 0.0))
    # without the flatness map NaN flows through (math.cos(nan) is nan) ...
    pn, cn = PAIRS["no-flatness"]
    assert_identical(pn.update_reference(state, nan_v, ref), cn.update(state, nan_v, ref))
    # ... with it flat_state refuses a non-finite acceleration: both raise its ValueError
    for law in (py, comp):
        with pytest.raises(ValueError):
            law.update(state, nan_v, ref)
    for bad in (good._replace(eta_rad=(0.0, 0.0, math.inf)),  # math.cos(inf): ValueError
                good._replace(eta_rad=(-math.inf, 0.0, 0.0))):
        for law in (py, comp):
            with pytest.raises(ValueError, match="math domain error"):
                law.update(state, bad, ref)
    far = Reference(ref.p, (-1.7e308, 0.0, 0.0))  # psi_d - psi overflows: math.fmod(inf)
    wide = good._replace(eta_rad=(0.0, 0.0, 1.7e308))
    pd, cd = PAIRS["no-drag"]  # (with the drag feed-forward math.cos(1.7e308) is finite too)
    for law in (pd, cd, py, comp):
        with pytest.raises(ValueError):
            law.update(state, wide, far)


def test_division_by_zero_in_the_kernel_runs_python():
    """A ZeroDivisionError in the kernel (numba's Python error model) runs update_reference."""
    py = PAIRS["preset"][0]
    comp = PidLaw("pid", VN, PID, kernel="compiled")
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


# --- a whole flight -------------------------------------------------------------------------


class _Recorder:
    """A ControlLaw that forwards to ``inner`` and keeps every update's (state, output)."""

    def __init__(self, inner: PidLaw) -> None:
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
    """Scenario 1 for 7 s: the initial 1.73 m convergence with the integrator held, the hold's
    end (at 5 s) and the integrator running after it, on either path."""
    sc, plan = load_scenario("scenario1"), load_flight_plan("scenario1")
    laws, records = {}, {}
    for kernel in ("reference", "compiled"):
        law = _Recorder(PidLaw("pid", VN, PID, kernel=kernel))
        assert law.inner.kernel_form == kernel
        records[kernel] = run_closed_loop(sc, plan, law, duration_s=7.0)
        laws[kernel] = law
    a, b = laws["reference"].steps, laws["compiled"].steps
    assert len(a) == len(b) >= 6900
    holds = [s.hold_s for s, _ in b]
    assert holds[0] > 0.0 and holds[-1] <= 0.0 and b[-1][0].vel_int != (0.0, 0.0, 0.0)
    for x, y in zip(a, b, strict=True):
        assert_identical(x, y)
    ra, rb = records["reference"], records["compiled"]
    for field in ("t", "p", "v", "eta", "command", "saturated", "singular", "t_z"):
        np.testing.assert_array_equal(getattr(rb, field), getattr(ra, field), err_msg=field)


# --- the choice of path and the contract ----------------------------------------------------


def test_kernel_choice_and_contract():
    law = registry.build("pid", VN)
    assert law.kernel_form == "compiled" and isinstance(law, CompiledLaw)
    assert law.kernel is pid_kernel
    veh, gk = law.kernel_rows()
    assert veh.shape == (pid_kernel.NV,) and gk.shape == (len(pid_kernel.GAIN_FIELDS),)
    meas = Measurement(0.0, (1.0, 1.0, -101.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    x = law.state_vector(law.initial_state(meas, Reference.hold((0.0, 0.0, -100.0))))
    assert len(x) == pid_kernel.NS and x[-1] == PID.velint_hold_s
    assert PidLaw("pid", VN, PID, kernel="reference").kernel_form == "reference"
    small = dataclasses.replace(PID, allocation="small_angle")
    assert PidLaw("pid", VN, small).kernel_form == "reference"
    with pytest.raises(ValueError, match="kernel 'compiled'"):
        PidLaw("pid", VN, small, kernel="compiled")
    with pytest.raises(NoBatchForm):
        PidLaw("pid", VN, small).kernel_rows()
    with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference', got"):
        PidLaw("pid", VN, PID, kernel="numba")
