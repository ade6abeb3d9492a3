"""The simulator's per-step fast paths against the reference they replace, bit for bit.

Oracles (issue 16: no number may change): ``sitl.sensors.SensorSuite.sample`` against the four
pure sensor functions called in order; ``SimCore.sensors`` / ``environment`` / ``measurement``
against the composition of the pure parts they were written from (truth -> Measurement ->
MeasurementNoise.corrupt, the load and wind sources called afresh, the sensor functions); every
comparison is exact (``==`` on floats and on the types, not a tolerance).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glmav.params import load_vehicle
from glmav.signals import ActuatorCommand, Measurement
from sitl import sensors
from sitl.model import Environment, specific_force_frd
from sitl.runtime import SensorStep, SimCore
from sitl.scenario import LoadsConfig, NoiseConfig, WindConfig, load_scenario


def _exact(a, b) -> None:
    """a == b with the same types all the way down (floats compared by value, -0.0 by sign)."""
    assert type(a) is type(b), (a, b)
    if isinstance(a, tuple):
        assert len(a) == len(b), (a, b)
        for p, q in zip(a, b, strict=True):
            _exact(p, q)
    elif isinstance(a, float):
        assert a == b or (math.isnan(a) and math.isnan(b)), (a, b)
        assert math.copysign(1.0, a) == math.copysign(1.0, b), (a, b)
    else:
        assert a == b, (a, b)


# --- SensorSuite against the four functions ----------------------------------------------------

_f = st.floats(-50.0, 50.0, allow_nan=False)
_vec = st.tuples(_f, _f, _f)
_std = st.floats(0.0, 2.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(p=st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3), st.floats(-3e3, 50.0)),
       v=_vec, q=st.tuples(st.floats(0.05, 2.0), _f, _f, _f), w=_vec, f_sp=_vec,
       stds=st.tuples(_std, _std, _std, _std, _std, _std, _std), ba=_vec, bg=_vec,
       field=_vec, home=st.tuples(st.floats(-1.4, 1.4), st.floats(-3.1, 3.1),
                                  st.floats(-100.0, 3000.0)),
       seed=st.integers(0, 2**32 - 1), with_gps=st.booleans())
def test_sensor_suite_equals_the_four_functions_in_order(p, v, q, w, f_sp, stds, ba, bg, field,
                                                         home, seed, with_gps):
    noise = sensors.SensorNoise(stds[0], stds[1], ba, bg, stds[2], stds[3], stds[4], stds[5],
                                stds[6], 7)
    x = (*p, *v, *q, *w, 100.0, 110.0)
    ref_rng = sensors.NormalStream(np.random.default_rng(seed), block=13)
    want = (sensors.gps_fix(p, v, home, ref_rng, noise) if with_gps else None,
            sensors.imu_sample(f_sp, w, ref_rng, noise),
            sensors.magnetometer_sample(q, field, ref_rng, noise),
            sensors.barometer_sample(p[2], home[2], ref_rng, noise))
    suite = sensors.SensorSuite(noise, home, field)
    rng = sensors.NormalStream(np.random.default_rng(seed), block=13)
    got = suite.sample(x, f_sp, rng, with_gps)
    _exact(got, want)
    assert rng.take(5) == ref_rng.take(5)  # the same draws consumed
    # and with a bare Generator (one standard_normal call per sensor) as the reference's rng
    gen_ref, gen = np.random.default_rng(seed), np.random.default_rng(seed)
    if with_gps:
        sensors.gps_fix(p, v, home, gen_ref, noise)
    want_imu = sensors.imu_sample(f_sp, w, gen_ref, noise)
    _exact(suite.sample(x, f_sp, gen, with_gps)[1], want_imu)


# --- SimCore against the composition it replaced -----------------------------------------------


def _reference_step(core: SimCore, rng_meas, rng_sensors) -> tuple[Environment, SensorStep]:
    """The environment and SensorStep of ``core``'s current step, computed the way SimCore did
    before its fast paths, from generators of its own (``rng_*``: NormalStreams on generators
    seeded like the core's)."""
    t, x = core.t_s, core.x
    f, m = core.sources.loads.force_moment(t)
    w = core.sources.wind.wind_ned(t, (x[0], x[1], x[2]))
    env = Environment(tuple(f), tuple(m), tuple(w))
    tr = core.truth()
    clean = Measurement(tr.t_s, tr.p_ned_m, tr.v_ned_m_s, tr.eta_rad, tr.omega_frd_rad_s)
    meas = core.sources.noise.corrupt(clean, rng_meas)
    f_sp = (specific_force_frd(x, core.u, core.c, env, core.on_ground) if core.launch is None
            else core.launch.specific_force(t, x, core.u, env, core.on_ground))
    noise = core.scenario.sensors
    fix = None
    if core.k % GPS_EVERY == 0:
        fix = sensors.gps_fix(x[0:3], x[3:6], core.home, rng_sensors, noise)
    imu = sensors.imu_sample(f_sp, x[10:13], rng_sensors, noise)
    mag = sensors.magnetometer_sample(x[6:10], core.scenario.home.mag_field_ned_gauss,
                                      rng_sensors, noise)
    baro = sensors.barometer_sample(x[2], core.home[2], rng_sensors, noise)
    return env, SensorStep(t, meas, f_sp, fix, imu, mag, baro)


GPS_EVERY = 20  # gps_rate_hz = 50 at 1 kHz


def _streams(seed: int):
    _, meas, sens = np.random.SeedSequence(seed).spawn(3)
    return (sensors.NormalStream(np.random.default_rng(meas), block=5),
            sensors.NormalStream(np.random.default_rng(sens), block=7))


def _variants():
    s3 = load_scenario("scenario3")  # sine loads, 3 % measurement noise
    yield "scenario3", s3
    yield "scenario4", load_scenario("scenario4")  # Kaimal wind
    yield "ground", load_scenario("ground")
    yield "launch", load_scenario("launch")
    steady = dataclasses.replace(
        s3, loads=LoadsConfig("constant", (0.5, -0.2, 0.1), (1e-3, 0.0, -2e-3)),
        wind=WindConfig("constant", speed_m_s=4.0, direction_rad=0.7, up_m_s=0.3),
        noise=NoiseConfig(0.05, position_ref_ned_m=(0.0, 0.0, -100.0)))
    yield "constant loads and wind", steady
    yield "constant wind, sine loads", dataclasses.replace(steady, loads=s3.loads)
    yield "no loads, Kaimal wind", dataclasses.replace(load_scenario("scenario4"),
                                                       loads=LoadsConfig("none"))


@pytest.mark.parametrize("name,scenario", list(_variants()), ids=lambda v: v
                         if isinstance(v, str) else "")
def test_sim_core_steps_equal_the_reference_composition(name, scenario):
    vehicle = load_vehicle()
    core = SimCore(scenario, vehicle, gps_rate_hz=50.0)
    rng_meas, rng_sensors = _streams(scenario.seed)
    cmd_rng = np.random.default_rng(11)
    hover = core.u
    for k in range(400):
        env_want, want = _reference_step(core, rng_meas, rng_sensors)
        got = core.sensors()
        _exact(got, want)
        _exact(core.environment(), env_want)
        assert core.environment() is core.environment()  # held over the step
        # a command near hover with noise (or stopped on the ground and in the tube)
        if k % 3 == 0 and hover[0] > 0.0:
            a = cmd_rng.uniform(0.95, 1.05, 2)
            b = cmd_rng.uniform(-0.05, 0.05, 2)
            core.u = ActuatorCommand(float(hover[0] * a[0]), float(hover[1] * a[1]),
                                     float(b[0]), float(b[1]))
        core.step()
    assert core.k == 400


def test_measurement_draws_what_the_reference_draws():
    """measurement() alone (the direct loop) matches truth -> corrupt and draws 12 normals."""
    core = SimCore(load_scenario("scenario3"), load_vehicle())
    rng_meas, _ = _streams(load_scenario("scenario3").seed)
    for _ in range(50):
        tr = core.truth()
        want = core.sources.noise.corrupt(
            Measurement(tr.t_s, tr.p_ned_m, tr.v_ned_m_s, tr.eta_rad, tr.omega_frd_rad_s),
            rng_meas)
        _exact(core.measurement(), want)
        core.step()
