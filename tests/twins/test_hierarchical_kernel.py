"""The compiled hierarchical update (leso, ftdo) is the Python update, bit for bit.

``HierarchicalLaw.update`` runs :func:`autopilot.control.hierarchical_kernel.update` (numba) for
the LESO and FTDO estimators with the exact allocation; :meth:`HierarchicalLaw.update_reference`
is the reference. Every comparison is exact: the same type and the same 64 bits for every float
of the new state and the output (NaN: both NaN), over

- hypothesis-drawn measurements, references and estimator states for both estimators and both
  feedforward modes, including ones that limit the thrust vector (tilt, minimum thrust) and
  saturate the allocation;
- a seeded sweep that checks those branches are really taken;
- Levant's step alone (``abs(e) ** (2/3)`` and ``math.copysign``: numba's ``**`` is the C
  library's pow, the one CPython's float power calls) and the LESO's observer rows alone, over
  the whole float range;
- NaN and infinite inputs (ValueError where Python raises it), a division by zero;
- an estimator of one's own (no compiled form): the reference, and no batched form;
- whole closed-loop flights (scenario 2) with either kernel: every update and the record.

Plus the choice of path (``kernel=``) and the CompiledLaw contract.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.control import hierarchical_kernel as hk
from autopilot.control import registry
from autopilot.control.batch_law import CompiledLaw, NoBatchForm
from autopilot.control.controller import ControllerOutput
from autopilot.control.ftdo import make_ftdo
from autopilot.control.hierarchical import HierarchicalLaw, outer_loop_accel, thrust_vector
from autopilot.control.leso import make_leso
from autopilot.control.levant import levant_step
from autopilot.control.observer import ZohObserver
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
MAKERS = {"leso": make_leso, "ftdo": make_ftdo}
VARIANTS = {f"{law}-{ff}": (law, ff) for law in MAKERS for ff in ("flatness", "none")}


def _gains(law: str, ff: str):
    return dataclasses.replace(registry.load_preset(law), feedforward=ff)


PAIRS = {k: tuple(MAKERS[law](law, VN, _gains(law, ff), kernel=kern)
                  for kern in ("reference", "compiled"))
         for k, (law, ff) in VARIANTS.items()}
SIZE = {"leso": 15, "ftdo": 18}


def _both(key, state, meas, ref):
    py, comp = PAIRS[key]
    a, b = py.update(state, meas, ref), comp.update(state, meas, ref)
    assert_identical(a, b)
    return a


# --- drawn inputs ---------------------------------------------------------------------------


@st.composite
def _case(draw):
    key = draw(st.sampled_from(sorted(VARIANTS)))
    # small errors (the unlimited thrust vector, the flatness map), large ones (limited)
    s = draw(st.sampled_from([0.05, 1.0, 40.0]))
    tilt = st.one_of(_f(-0.8, 0.8), _f(-1.56, 1.56))
    eta = (draw(tilt), draw(tilt), draw(_f(-10.0, 10.0)))
    p0 = draw(_vec(-500.0, 500.0))
    meas = Measurement(0.0, p0, draw(_vec(-s, s)), eta, draw(_vec(-15.0, 15.0)))
    pd0 = tuple(c + d for c, d in zip(p0, draw(_vec(-s, s)), strict=True))
    ref = Reference((pd0,) + tuple(draw(_vec(-s, s)) for _ in range(4)),
                    draw(st.tuples(_f(-10.0, 10.0), _f(-5.0, 5.0), _f(-5.0, 5.0))))
    n = SIZE[VARIANTS[key][0]]
    state = tuple(draw(_f(-s, s)) for _ in range(n))
    return key, state, meas, ref


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_case())
def test_compiled_update_is_the_python_update(case):
    _both(*case)


def _random_case(rng, law):
    s = float(rng.choice([0.05, 1.0, 20.0]))
    eta = (rng.normal(0, 0.5), rng.normal(0, 0.5), rng.uniform(-7, 7))
    p = tuple(rng.normal(0, 3, 3).tolist())
    meas = Measurement(0.0, p, tuple(rng.normal(0, s, 3).tolist()),
                       tuple(float(e) for e in eta), tuple(rng.normal(0, 2, 3).tolist()))
    pd0 = tuple((np.array(p) + rng.normal(0, s, 3)).tolist())
    ref = Reference((pd0,) + tuple(tuple(rng.normal(0, s, 3).tolist()) for _ in range(4)),
                    tuple(rng.normal(0, 1, 3).tolist()))
    state = tuple(rng.normal(0, s, SIZE[law]).tolist())
    return state, meas, ref


@pytest.mark.parametrize("key", sorted(VARIANTS))
def test_sweep_exercises_every_branch(key):
    """The thrust vector unlimited (the flatness map), tilt-limited and held at the minimum
    thrust; the allocation saturated and not."""
    py = PAIRS[key][0]
    g = py.gains
    rng = np.random.default_rng(22)
    counts = dict.fromkeys(("free", "tilt", "min_thrust", "saturated", "plain"), 0)
    for _ in range(3000):
        state, meas, ref = _random_case(rng, VARIANTS[key][0])
        _, out = _both(key, state, meas, ref)
        d_p, _ = py.estimator.estimates(state)
        mu = outer_loop_accel(meas.p_ned_m, meas.v_ned_m_s, ref.p, g.k1_per_s2, g.k2_per_s,
                              d_p)
        _, _, limited = thrust_vector(mu, VN.mass_kg, VN.gravity_m_s2, g.tiltmax_rad,
                                      py._fz_min)
        min_thrust = -VN.mass_kg * (mu[2] - VN.gravity_m_s2) < py._fz_min
        counts["free"] += not limited
        counts["min_thrust"] += min_thrust
        counts["tilt"] += limited and not min_thrust
        counts["saturated"] += out.saturation.any
        counts["plain"] += not (limited or out.saturation.any)
    assert min(counts.values()) > 100, counts


# --- the estimators' steps alone ------------------------------------------------------------

_any = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=1000, deadline=None)
@given(_any, _any, _any, _any, _any, st.floats(1e-3, 1e3), st.floats(1e-3, 1e3),
       st.floats(1e-3, 1e4), st.sampled_from([1e-3, 2e-3, 0.01]))
def test_levant_step_is_the_python_step(z0, z1, z2, y, u, k2, k1, k0, dt):
    assert_identical(tuple(hk._levant(z0, z1, z2, y, u, k2, k1, k0, dt)),
                     levant_step(z0, z1, z2, y, u, k2, k1, k0, dt))


@numba.njit
def _pow23(x, out):
    for i in range(x.size):
        out[i] = abs(x[i]) ** (2.0 / 3.0)


def test_compiled_two_thirds_power_is_cpythons():
    """numba's float ``**`` and CPython's give the same bits for |e| ** (2/3), over every
    binary exponent (subnormals included), zeros and both signs."""
    rng = np.random.default_rng(3)
    x = np.ldexp(rng.uniform(0.5, 1.0, 200_000), rng.integers(-1074, 1024, 200_000))
    x *= rng.choice([-1.0, 1.0], x.size)
    x = np.concatenate([x, [0.0, -0.0, 5e-324, -5e-324, 1.0, 1.7976931348623157e308]])
    out = np.empty_like(x)
    _pow23(x, out)
    want = np.array([abs(float(e)) ** (2.0 / 3.0) for e in x])
    assert np.array_equal(out.view(np.uint64), want.view(np.uint64))


@settings(max_examples=300, deadline=None)
@given(st.lists(_f(-1e6, 1e6), min_size=15, max_size=15), _vec(-1e3, 1e3), _vec(-1e3, 1e3),
       _vec(-1e3, 1e3), _vec(-1e3, 1e3))
def test_leso_rows_are_the_zoh_observer_step(x, y, c, yr, cr):
    est = PAIRS["leso-none"][1].estimator
    gk = PAIRS["leso-none"][1].kernel_rows()[1]
    o = len(hk.GAIN_FIELDS)
    pos = tuple(v for i in range(3)
                for v in hk._zoh3(gk, o, x[3 * i], x[3 * i + 1], x[3 * i + 2], y[i], c[i]))
    rate = tuple(v for i in range(3)
                 for v in hk._zoh2(gk, o + 15, x[9 + 2 * i], x[10 + 2 * i], yr[i], cr[i]))
    assert_identical(pos, est.position.step(tuple(x[:9]), y, c))
    assert_identical(rate, est.rate.step(tuple(x[9:]), yr, cr))
    assert isinstance(est.position, ZohObserver)


# --- special inputs -------------------------------------------------------------------------

GOOD = Measurement(0.0, (0.1, -0.2, -100.0), (0.0, 0.1, 0.0), (0.02, -0.01, 0.3),
                   (0.0, 0.1, -0.1))
HOLD = Reference.hold((0.0, 0.0, -100.0), 0.2)


def test_output_types_are_the_python_types():
    for key, (law, _) in VARIANTS.items():
        py, comp = PAIRS[key]
        state = comp.initial_state(GOOD, HOLD)
        new, out = comp.update(state, GOOD, HOLD)
        assert isinstance(new, tuple) and len(new) == SIZE[law]
        assert isinstance(out, ControllerOutput) and isinstance(out.command, ActuatorCommand)
        assert type(out.saturation).__name__ == "Saturation" and out.singular is False
        assert all(type(x) is float for x in _leaves((new, out.command, out.tau_Nm)))
        assert_identical(py.update(state, GOOD, HOLD), (new, out))


@pytest.mark.parametrize("key", sorted(VARIANTS))
def test_nan_and_infinite_inputs_behave_as_python(key):
    py, comp = PAIRS[key]
    state = py.initial_state(GOOD, HOLD)
    nans = [GOOD._replace(eta_rad=(0.0, math.nan, 0.3)),  # math.cos(nan) is nan
            GOOD._replace(omega_frd_rad_s=(math.nan, 0.0, 0.0))]
    if key.endswith("none"):  # with the flatness map a NaN wanted acceleration raises
        nans.append(GOOD._replace(p_ned_m=(math.nan, 0.0, -100.0)))
    else:
        bad_mu = GOOD._replace(p_ned_m=(math.nan, 0.0, -100.0))
        for law in (py, comp):
            with pytest.raises(ValueError, match="flatness: the wanted acceleration"):
                law.update(state, bad_mu, HOLD)
    for m in nans:
        assert_identical(py.update(state, m, HOLD), comp.update(state, m, HOLD))
    infs = [(GOOD._replace(eta_rad=(0.0, 0.0, math.inf)), HOLD),  # math.fmod(inf)
            (GOOD._replace(eta_rad=(-math.inf, 0.0, 0.0)), HOLD),  # math.sin(inf)
            (GOOD._replace(eta_rad=(0.0, math.inf, 0.0)), HOLD),  # math.tan(inf)
            (GOOD, Reference(HOLD.p, (math.inf, 0.0, 0.0))),  # math.cos(psi_d)
            (GOOD._replace(eta_rad=(0.0, 0.0, 1.7e308)),  # psi - psi_d + pi overflows
             Reference(HOLD.p, (-1.7e308, 0.0, 0.0))),
            (GOOD._replace(eta_rad=(0.0, 0.0, math.inf)),  # inf - inf: rotation_rows' cos
             Reference(HOLD.p, (math.inf, 0.0, 0.0)))]
    for m, r in infs:
        for law in (py, comp):
            with pytest.raises(ValueError, match="math domain error"):
                law.update(state, m, r)


def test_division_by_zero_in_the_kernel_runs_python():
    """The kernel raises ZeroDivisionError where Python does (numba's Python error model);
    update() then runs update_reference, whose result (or exception) the caller gets."""
    py = PAIRS["ftdo-flatness"][0]
    comp = make_ftdo("ftdo", VN, _gains("ftdo", "flatness"), kernel="compiled")
    state = py.initial_state(GOOD, HOLD)
    calls = []

    def raising(*args):
        calls.append(args)
        raise ZeroDivisionError("division by zero")

    comp._step = raising
    assert_identical(comp.update(state, GOOD, HOLD), py.update(state, GOOD, HOLD))
    assert len(calls) == 1


# --- whole flights --------------------------------------------------------------------------


class _Recorder:
    """A ControlLaw that forwards to ``inner`` and keeps every update's (state, output)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.steps: list = []
        self.name, self.rate_hz, self.dt = inner.name, inner.rate_hz, inner.dt

    def initial_state(self, meas, ref):
        return self.inner.initial_state(meas, ref)

    def update(self, state, meas, ref):
        r = self.inner.update(state, meas, ref)
        self.steps.append(r)
        return r


@pytest.mark.parametrize("law", ["leso", "ftdo"])
def test_closed_loop_flight_is_identical(law):
    sc, plan = load_scenario("scenario2"), load_flight_plan("scenario2")
    laws, records = {}, {}
    for kernel in ("reference", "compiled"):
        rec = _Recorder(MAKERS[law](law, VN, registry.load_preset(law), kernel=kernel))
        assert rec.inner.kernel_choice == kernel
        records[kernel] = run_closed_loop(sc, plan, rec, duration_s=3.0)
        laws[kernel] = rec
    a, b = laws["reference"].steps, laws["compiled"].steps
    assert len(a) == len(b) >= 2900
    for x, y in zip(a, b, strict=True):
        assert_identical(x, y)
    ra, rb = records["reference"], records["compiled"]
    for field in ("t", "p", "v", "eta", "command", "saturated", "singular", "t_z"):
        np.testing.assert_array_equal(getattr(rb, field), getattr(ra, field), err_msg=field)


# --- the choice of path and the contract ----------------------------------------------------


@pytest.mark.parametrize("law", ["leso", "ftdo"])
def test_kernel_choice(law):
    built = registry.build(law, VN)
    assert built.kernel_choice == "compiled"
    assert isinstance(built, CompiledLaw) and built.kernel is hk
    g = registry.load_preset(law)
    assert MAKERS[law](law, VN, g, kernel="reference").kernel_choice == "reference"
    small = dataclasses.replace(g, allocation="small_angle")
    assert hk.why_not(small, built.estimator) is not None
    assert MAKERS[law](law, VN, small).kernel_choice == "reference"
    with pytest.raises(ValueError, match="kernel 'compiled'"):
        MAKERS[law](law, VN, small, kernel="compiled")
    with pytest.raises(NoBatchForm, match="exact allocation"):
        MAKERS[law](law, VN, small).kernel_rows()
    with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference', got"):
        MAKERS[law](law, VN, g, kernel="numba")


def test_kernel_rows_and_state_vector():
    for key, (law, ff) in VARIANTS.items():
        comp = PAIRS[key][1]
        veh, gk = comp.kernel_rows()
        assert veh.shape == (len(hk.VEHICLE_FIELDS),) and veh[-1] == comp._fz_min
        assert gk.shape == (len(hk.GAIN_FIELDS) + hk.ESTIMATOR_FIELDS[law],)
        assert gk[0] == hk.ESTIMATOR_FORMS.index(law) and gk[1] == float(ff == "flatness")
        assert gk[8] == math.tan(comp.gains.tiltmax_rad)
        s = comp.initial_state(GOOD, HOLD)
        assert comp.state_vector(s) == s and len(s) == hk.STATE_SIZE[law]


class _Wrapped:
    """A DisturbanceEstimator of one's own (the LESO's numbers, no ``kernel_form``)."""

    def __init__(self, inner) -> None:
        self.inner = inner

    def initial(self, meas):
        return self.inner.initial(meas)

    def estimates(self, est):
        return self.inner.estimates(est)

    def step(self, est, meas, accel_known, alpha_known):
        return self.inner.step(est, meas, accel_known, alpha_known)


def test_an_estimator_without_a_compiled_form_runs_the_reference():
    leso = PAIRS["leso-flatness"][1]
    own = HierarchicalLaw("own", VN, leso.gains, _Wrapped(leso.estimator), leso.rate_hz)
    assert own.kernel_choice == "reference"
    with pytest.raises(ValueError, match="_Wrapped has no compiled form"):
        HierarchicalLaw("own", VN, leso.gains, _Wrapped(leso.estimator), leso.rate_hz,
                        kernel="compiled")
    with pytest.raises(NoBatchForm, match="no compiled form"):
        own.kernel_rows()
    state = own.initial_state(GOOD, HOLD)
    assert_identical(own.update(state, GOOD, HOLD), leso.update(state, GOOD, HOLD))
