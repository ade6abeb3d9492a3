"""The simulator's per-step fast paths against the reference they replace, bit for bit.

Oracles (no number may change): ``sitl.sensors.SensorSuite.sample`` against the four
pure sensor functions called in order; ``SimCore.sensors`` / ``environment`` / ``measurement``
against the composition of the pure parts they were written from (truth -> Measurement ->
MeasurementNoise.corrupt, the load and wind sources called afresh, the sensor functions);
``SimWire.sensor_frames`` against the message-tuple route of ``glmav.mav.hil``;
``SimWire.actuator_command`` and ``hil.actuators_from_controls_checked`` against the channel
clip they shortcut; ``glmav.frames.quat_from_euler`` against its previous text. Every comparison
is exact (``==`` on floats, bytes and types, not a tolerance).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glmav.frames import quat_from_euler, wrap_pi
from glmav.mav import hil
from glmav.mav.codec import StreamParser
from glmav.signals import ActuatorCommand, Measurement
from sitl import sensors
from sitl.model import Environment, specific_force_frd
from sitl.runtime import SensorStep, SimCore
from sitl.scenario import LoadsConfig, NoiseConfig, WindConfig, load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wire import SENSOR_FIELDS, SimWire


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


# --- MeasurementNoise.corrupt against its definition, std() ----------------------------------

_x = st.one_of(st.floats(-200.0, 200.0), st.sampled_from([0.0, -0.0, 0.1, -0.1, 0.01, 1e-300,
                                                           math.nan]))
_floor = st.sampled_from([0.0, 0.01, 0.1, 1.0])


@settings(max_examples=300, deadline=None)
@given(p=st.tuples(_x, _x, _x), v=st.tuples(_x, _x, _x), e=st.tuples(_x, _x, _x),
       w=st.tuples(_x, _x, _x), ref=st.tuples(_x, _x, _x),
       floors=st.tuples(_floor, _floor, _floor, _floor),
       level=st.sampled_from([0.03, 0.5, 1e-9]), seed=st.integers(0, 2**32 - 1))
def test_corrupt_is_its_std_definition_times_the_draws(p, v, e, w, ref, floors, level, seed):
    noise = sensors.MeasurementNoise(level, *floors, position_ref_ned_m=ref)
    m = Measurement(0.25, p, v, e, w)
    z = np.random.default_rng(seed).standard_normal(12).tolist()
    sp, sv, se, sw = noise.std(m)
    want = Measurement(0.25, tuple(p[i] + sp[i] * z[i] for i in range(3)),
                       tuple(v[i] + sv[i] * z[3 + i] for i in range(3)),
                       (e[0] + se[0] * z[6], e[1] + se[1] * z[7],
                        wrap_pi(e[2] + se[2] * z[8])),
                       tuple(w[i] + sw[i] * z[9 + i] for i in range(3)))
    _exact(noise.corrupt(m, sensors.NormalStream(np.random.default_rng(seed), block=5)), want)
    _exact(noise.corrupt(m, np.random.default_rng(seed)), want)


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
    vehicle = load_true_vehicle()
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
    core = SimCore(load_scenario("scenario3"), load_true_vehicle())
    rng_meas, _ = _streams(load_scenario("scenario3").seed)
    for _ in range(50):
        tr = core.truth()
        want = core.sources.noise.corrupt(
            Measurement(tr.t_s, tr.p_ned_m, tr.v_ned_m_s, tr.eta_rad, tr.omega_frd_rad_s),
            rng_meas)
        _exact(core.measurement(), want)
        core.step()


# --- the wire: frames and actuator replies against the message-tuple route -------------------


def _reference_frames(s: SensorStep, home, seq: int, sysid: int) -> bytes:
    """A step's frames through the message tuples (hil_state_from_truth, hil_gps_from_fix,
    hil_sensor_from_si and their encoders), the route the one-call encoders replaced."""
    m = s.measured
    out = hil.encode_hil_state_quaternion(
        hil.hil_state_from_truth(s.t_s, m.p_ned_m, m.v_ned_m_s, _quat_from_euler_ref(m.eta_rad),
                                 m.omega_frd_rad_s, s.specific_force_frd_m_s2, home),
        seq % 256, sysid)
    seq += 1
    if s.gps is not None:
        out += hil.encode_hil_gps(hil.hil_gps_from_fix(s.t_s, *s.gps), seq % 256, sysid)
        seq += 1
    b = s.baro
    return out + hil.encode_hil_sensor(
        hil.hil_sensor_from_si(s.t_s, s.imu.accel_frd_m_s2, s.imu.gyro_frd_rad_s,
                               s.mag.field_frd_gauss, b.pressure_hPa, 0.0, b.pressure_altitude_m,
                               b.temperature_degC, SENSOR_FIELDS), seq % 256, sysid)


@pytest.mark.parametrize("name", ["scenario3", "scenario4", "launch"])
def test_sensor_frames_are_the_message_tuple_route_byte_for_byte(name):
    vehicle = load_true_vehicle()
    core = SimCore(load_scenario(name), vehicle, gps_rate_hz=50.0)
    wire = SimWire(vehicle, core.home, sysid=7)
    seq = 0
    for _ in range(300):  # past one wrap of the 8-bit sequence number
        s = core.sensors()
        want = _reference_frames(s, core.home, seq, 7)
        assert wire.sensor_frames(s) == want
        seq += 3 if s.gps is not None else 2
        core.step()
    assert seq > 256


def _actuators_ref(controls, p):
    """hil.actuators_from_controls_checked as it was: every channel through the clip."""
    (c0, k0), (c1, k1) = hil._clip(controls[0], 0.0, 1.0), hil._clip(controls[1], 0.0, 1.0)
    (c2, k2), (c3, k3) = hil._clip(controls[2], -1.0, 1.0), hil._clip(controls[3], -1.0, 1.0)
    return (ActuatorCommand(c0 * p.omega1_max_rad_s, c1 * p.omega2_max_rad_s,
                            c2 * p.delta_max_rad, c3 * p.delta_max_rad),
            k0 | (k1 << 1) | (k2 << 2) | (k3 << 3))


_channel = st.one_of(st.floats(-1.5, 1.5), st.sampled_from(
    [0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1.0000001, -1e-300, 5e-324]))


@settings(max_examples=400, deadline=None)
@given(controls=st.tuples(_channel, _channel, _channel, _channel))
def test_actuators_from_controls_equals_the_clip_of_every_channel(controls):
    p = load_true_vehicle()
    _exact(hil.actuators_from_controls_checked(controls + (0.0,) * 12, p),
           _actuators_ref(controls, p))


@settings(max_examples=100, deadline=None)
@given(replies=st.lists(st.tuples(st.sampled_from([1000, 2000]),
                                  st.tuples(_channel, _channel, _channel, _channel),
                                  st.sampled_from([0.0, 0.7])), min_size=0, max_size=4),
       want=st.sampled_from([None, 1000, 3000]))
def test_actuator_command_is_the_last_matching_reply_decoded_and_clipped(replies, want):
    vehicle = load_true_vehicle()
    wire = SimWire(vehicle, (0.8, 0.15, 488.0))
    data = b"".join(hil.encode_hil_actuator_controls(hil.hil_actuator_controls(
        t, c + (dep,), True)) for t, c, dep in replies)
    fr = StreamParser().feed(data)
    got = wire.actuator_command(fr, want_usec=want)
    # the reference: decode every frame, keep the last that echoes ``want``
    cmd, clips, deploy, bad = None, 0, False, 0
    for f in fr:
        try:
            msg = hil.decode_hil_actuator_controls(f.payload)
        except hil.NonFiniteError:  # a NaN or inf control: counted and dropped
            bad += 1
            continue
        if want is None or msg.time_usec == want:
            cmd, mask = _actuators_ref(msg.controls, vehicle)
            clips += bool(mask)
            deploy = deploy or msg.controls[4] > 0.5
    if cmd is None:
        assert got is None
    else:
        _exact(got, cmd)
    assert (wire.actuator_clips, wire.deploy, wire.bad_actuator_frames) == (clips, deploy, bad)


# --- glmav.frames ----------------------------------------------------------------------------


def _quat_from_euler_ref(eta):
    """quat_from_euler as it was written (half angles through a generator)."""
    ph, th, ps = (0.5 * a for a in eta)
    cf, sf = math.cos(ph), math.sin(ph)
    ct, st_ = math.cos(th), math.sin(th)
    cp, sp = math.cos(ps), math.sin(ps)
    return (cf * ct * cp + sf * st_ * sp, sf * ct * cp - cf * st_ * sp,
            cf * st_ * cp + sf * ct * sp, cf * ct * sp - sf * st_ * cp)


@settings(max_examples=300, deadline=None)
@given(eta=st.tuples(st.floats(-7.0, 7.0), st.floats(-7.0, 7.0), st.floats(-7.0, 7.0)))
def test_quat_from_euler_is_unchanged(eta):
    want = _quat_from_euler_ref(eta)
    _exact(quat_from_euler(eta), want)
    _exact(quat_from_euler(list(eta)), want)
    _exact(quat_from_euler(np.array(eta)), _quat_from_euler_ref(np.array(eta)))


# --- SimCore.step against ground.step ------------------------------------------------------------


def _contact_commands(hover: ActuatorCommand, n: int):
    """Stopped on the ground, a climb above hover, then a descent that lands (each step's
    command), with a little swashplate."""
    for k in range(n):
        s = 0.0 if k < 100 else (1.15 if k < 400 else 0.85)
        yield ActuatorCommand(hover[0] * s, hover[1] * s, 0.01 * math.sin(k * 0.05),
                              -0.01 * math.cos(k * 0.03))


@pytest.mark.parametrize("name,scenario", [v for v in _variants() if v[0] != "launch"],
                         ids=lambda v: v if isinstance(v, str) else "")
def test_sim_core_step_is_ground_step(name, scenario):
    """SimCore.step calls the compiled model straight (its environment arguments kept while the
    Environment is the same object), then ground.contact: the state and the
    contact flag ground.step (the compiled route it shortcuts) gives, exactly, at rest, through
    lift-off, in flight and at the landing."""
    from sitl import ground
    from sitl.model import hover_command

    core = SimCore(scenario, load_true_vehicle())
    hover = hover_command(core.c)
    contact = []
    for u in _contact_commands(hover, 2500 if name == "ground" else 300):
        core.u = u
        want = ground.step(core.t_s, core.x, u, core.c, core.environment(), core.dt_s,
                           core.ground_z, core.kernel)
        core.step()
        _exact((core.x, core.on_ground), tuple(want))
        contact.append(core.on_ground)
    if name == "ground":  # rested, lifted off and landed again
        assert contact[0] and not contact[450] and contact[-1]
