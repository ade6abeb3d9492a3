"""sitl.model_kernel (the compiled step: command preparation, RK4, and the accelerometer's
specific force) against the Python reference in sitl.model: the same floats, bit for bit
(``repr`` tells -0.0 from 0.0 and shows every digit), over drawn states, commands, loads and
winds, with and without rotor lag and downwash, on and off the ground, and over whole flights."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand
from sitl import model
from sitl.runtime import SimCore
from sitl.scenario import load_scenario

P = load_vehicle()
VEHICLES = {
    "instant": P,
    "lag": dataclasses.replace(P, rotor_time_constant_s=0.02),
    "no downwash": dataclasses.replace(P, downwash_model="none"),
    "lag, no downwash": dataclasses.replace(P, rotor_time_constant_s=0.05,
                                            downwash_model="none"),
}


def _bits(values) -> list[str]:
    return [repr(float(v)) for v in values]


def assert_same(got, want, size=model.STATE_SIZE):
    assert len(got) == len(want) == size
    assert all(v.__class__ is float for v in got)
    assert _bits(got) == _bits(want)


finite = st.floats(-50.0, 50.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
small3 = st.tuples(*(st.floats(-2.0, 2.0, allow_nan=False),) * 3)
absent_or = st.one_of(st.just((0.0, 0.0, 0.0)), vec3)


@st.composite
def states(draw):
    p = draw(vec3)
    v = draw(vec3)
    q = draw(st.tuples(*(st.floats(-1.0, 1.0, allow_nan=False),) * 4).filter(
        lambda q: sum(a * a for a in q) > 0.1))  # unnormalised, as inside RK4
    w = draw(st.tuples(*(st.floats(-20.0, 20.0, allow_nan=False),) * 3))
    rotors = draw(st.tuples(st.floats(0.0, 900.0), st.floats(0.0, 900.0)))
    return (*p, *v, *q, *w, *rotors)


commands = st.builds(ActuatorCommand, st.floats(-100.0, 1200.0), st.floats(-100.0, 1200.0),
                     st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
environments = st.builds(model.Environment, absent_or, small3, absent_or)


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(VEHICLES)), x=states(), u=commands, env=environments,
       dt=st.sampled_from([1e-3, 2e-3, 5e-4]))
def test_compiled_step_and_specific_force_equal_the_reference(name, x, u, env, dt):
    c = model.model_constants(VEHICLES[name])
    assert_same(model.compiled_step(x, c, u, env, dt), model.reference_step(x, c, u, env, dt))
    for on_ground in (False, True):
        assert_same(model.compiled_specific_force(x, u, c, env, on_ground),
                    model.reference_specific_force(x, u, c, env, on_ground), size=3)


def test_negative_zeros_and_a_list_state_keep_their_bits():
    c = model.model_constants(P)
    x = [0.0, -0.0, -1.0, -0.0, 0.0, -0.0, 1.0, -0.0, 0.0, -0.0, -0.0, 0.0, -0.0, 400.0, 410.0]
    env = model.ZERO_ENV
    for u in (ActuatorCommand(400.0, 410.0, -0.0, 0.0), (400, 410, 0, 0),
              ActuatorCommand(*np.array([400.0, 410.0, -0.0, 0.0]))):  # ints, numpy floats
        assert_same(model.compiled_step(x, c, u, env, 1e-3),
                    model.reference_step(x, c, u, env, 1e-3))
        assert_same(model.compiled_specific_force(x, u, c, env, False),
                    model.reference_specific_force(x, u, c, env, False), size=3)


def test_the_simulator_steps_with_the_compiled_twin():
    assert model.forms() == ("compiled", model.compiled_step, model.compiled_specific_force)
    assert model.forms("compiled") == model.forms()
    assert model.forms("reference") == ("reference", model.reference_step,
                                        model.reference_specific_force)
    assert SimCore(load_scenario("hover"), P).kernel == "compiled"
    assert SimCore(load_scenario("hover"), P, kernel="reference").kernel == "reference"
    with pytest.raises(ValueError, match="kernel: 'auto', 'compiled' or 'reference', got 'numba'"):
        SimCore(load_scenario("hover"), P, kernel="numba")
    # and the compiled step is a real RK4: hover stays put to rounding
    c = model.model_constants(P)
    x = model.initial_state((0.0, 0.0, -5.0), (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, c)
    xn = model.rk4_step(0.0, x, model.hover_command(c), c)
    np.testing.assert_allclose(xn[:13], x[:13], rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("scenario", ["scenario2", "scenario4", "ground"])
def test_a_flight_is_the_same_with_either_step(scenario):
    """A SimCore flight (loads, turbulence, sensors, ground) stepped by the compiled twin and by
    the reference visits the same states and its accelerometer reads the same specific force,
    float for float; the commands vary every step."""

    def fly(kernel: str) -> list[tuple]:
        sim = SimCore(load_scenario(scenario), P, kernel=kernel)
        rng = np.random.default_rng(7)
        hover = model.hover_command(sim.c)
        states_seen, forces = [], []
        for k in range(400):
            forces.append(sim.sensors().specific_force_frd_m_s2)
            o1, o2, *_ = hover
            sim.u = ActuatorCommand(o1 * (1.0 + 0.02 * math.sin(0.05 * k)),
                                    o2 * (1.0 + 0.01 * rng.standard_normal()),
                                    0.02 * rng.standard_normal(), 0.02 * rng.standard_normal())
            sim.step()
            states_seen.append(sim.x)
        return states_seen, forces

    fast, f_fast = fly("compiled")
    slow, f_slow = fly("reference")
    assert len(fast) == len(slow) == 400
    for a, b in zip(fast, slow, strict=True):
        assert_same(a, b)
    for a, b in zip(f_fast, f_slow, strict=True):
        assert_same(a, b, size=3)
