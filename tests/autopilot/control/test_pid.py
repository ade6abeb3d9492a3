"""autopilot.control.pid (the cascaded PID baseline) against known answers: hover holds with the
hover rotor speeds and no moments, the position loop's velocity limit, the velocity integrator's
growth and clamp, its start-up hold, the drag feed-forward, the D term on a velocity step, and the
preset checks' messages."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from autopilot.control.pid import PidLaw, PidState, load_pid_gains
from autopilot.vehicle import load_nominal_vehicle
from glmav.signals import Measurement, Reference

PRESET = Path(__file__).resolve().parents[3] / "autopilot" / "presets" / "pid.toml"
GAINS = load_pid_gains(PRESET)
VEHICLE = load_nominal_vehicle()
Z3 = (0.0, 0.0, 0.0)


def _meas(p=(0.0, 0.0, -2.0), v=Z3):
    return Measurement(0.0, p, v, Z3, Z3)


def _law(**changes):
    return PidLaw("pid", VEHICLE, dataclasses.replace(GAINS, **changes))


def test_hover_on_the_reference_is_the_hover_command():
    law = _law()
    meas, ref = _meas(), Reference.hold((0.0, 0.0, -2.0))
    state = law.initial_state(meas, ref)
    assert state == PidState(Z3, Z3, Z3, Z3, Z3, Z3)
    state, out = law.update(state, meas, ref)
    w1, w2 = VEHICLE.hover_omegas()
    assert_allclose(out.command, (w1, w2, 0.0, 0.0), rtol=1e-9, atol=1e-9)
    assert out.t_z_N == pytest.approx(-VEHICLE.weight_N, rel=1e-9)
    assert_allclose(out.tau_Nm, Z3, atol=1e-12)
    assert out.r_p == Z3 and state.vel_int == Z3 and state.rate_int == Z3
    assert not out.saturation.any and not out.singular


def test_position_error_asks_at_most_the_velocity_limit():
    law = _law(vel_i_per_s2=0.0)
    ref = Reference.hold((0.0, 0.0, -2.0))
    meas = _meas(p=(-100.0, 1.0, -2.0))  # 100 m south, 1 m east of the reference
    _, out = law.update(law.initial_state(meas, ref), meas, ref)
    # e_v = v_sp - v = (clamp(K_p 100, v_max), clamp(-K_p 1, v_max), 0)
    assert out.r_p == pytest.approx((GAINS.vel_max_m_s, -GAINS.pos_p_per_s, 0.0), abs=1e-15)


def test_velocity_integrator_grows_by_ki_e_dt_and_is_clamped():
    law = _law(velint_max_m_s2=0.01)
    ref = Reference.hold((0.0, 0.0, -2.0))
    meas = _meas(v=(0.0, -0.1, 0.0))  # 0.1 m/s west of the held point's rest: e_v = (0, 0.1, 0)
    state = law.initial_state(meas, ref)
    state, out = law.update(state, meas, ref)
    assert out.r_p == pytest.approx((0.0, 0.1, 0.0), abs=1e-15)
    step = GAINS.vel_i_per_s2 * 0.1 / GAINS.rate_hz
    assert state.vel_int == pytest.approx((0.0, step, 0.0), rel=1e-12)
    for _ in range(2000):
        state, _ = law.update(state, meas, ref)
    assert state.vel_int[1] == 0.01  # |K_vi int e_v| <= velint_max_m_s2


def test_d_term_filters_a_velocity_step():
    """The measured acceleration is low-passed: one step of dv over dt gives lp dv/dt."""
    law = _law()
    ref = Reference.hold((0.0, 0.0, -2.0))
    state = law.initial_state(_meas(), ref)
    dv = 0.01
    state, _ = law.update(state, _meas(v=(dv, 0.0, 0.0)), ref)
    lp = 1.0 - math.exp(-2.0 * math.pi * GAINS.dterm_cutoff_hz / GAINS.rate_hz)
    assert state.acc_f == pytest.approx((lp * dv * GAINS.rate_hz, 0.0, 0.0), rel=1e-12)
    assert state.v_prev == (dv, 0.0, 0.0)


@pytest.mark.parametrize("changes, message", [
    (dict(tiltmax_rad=math.pi / 2), "key 'tiltmax_rad': must be < pi/2"),
    (dict(thrust_min_ratio=1.0), "key 'thrust_min_ratio': must be < 1"),
    (dict(dterm_cutoff_hz=500.0), "key 'dterm_cutoff_hz': must be below half the control rate"),
    (dict(pos_p_per_s=0.0), "pos_p_per_s"),
    (dict(vel_d=-1.0), "vel_d"),
])
def test_preset_checks_name_the_key(changes, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        dataclasses.replace(GAINS, **changes).validate()


def test_the_packaged_preset_is_valid():
    GAINS.validate()
    assert GAINS.rate_hz == 1000.0 and GAINS.allocation == "exact"


def test_velocity_integrator_is_held_until_the_vehicle_reaches_its_reference():
    """Start-up hold: 1 m off the reference the integrator stays empty (the hold counts down by
    dt), it integrates once within velint_engage_m, and keeps integrating (for good) after."""
    law = _law()
    ref = Reference.hold((0.0, 0.0, -2.0))
    far = _meas(p=(1.0, 0.0, -2.0))
    state = law.initial_state(far, ref)
    assert state.hold_s == GAINS.velint_hold_s
    for _ in range(10):
        state, out = law.update(state, far, ref)
        assert state.vel_int == Z3 and out.r_p[0] != 0.0  # a velocity error, not integrated
    assert state.hold_s == pytest.approx(GAINS.velint_hold_s - 10 / GAINS.rate_hz, rel=1e-12)
    near = _meas(p=(0.5 * GAINS.velint_engage_m, 0.0, -2.0))
    state, out = law.update(state, near, ref)
    assert state.hold_s == 0.0
    ev = out.r_p[0]  # K_p (p_d - p) < 0
    assert state.vel_int == pytest.approx((GAINS.vel_i_per_s2 * ev / GAINS.rate_hz, 0.0, 0.0),
                                          rel=1e-12)
    before = state.vel_int[0]
    state, _ = law.update(state, far, ref)  # away again: still integrating
    assert state.vel_int[0] < before < 0.0


def test_velocity_integrator_hold_ends_after_velint_hold_s():
    """A vehicle held off its reference (a load) gets its integrator after velint_hold_s."""
    law = _law(velint_hold_s=0.005)
    ref = Reference.hold((0.0, 0.0, -2.0))
    far = _meas(p=(1.0, 0.0, -2.0))
    state = law.initial_state(far, ref)
    held = 0
    for _ in range(10):
        state, _ = law.update(state, far, ref)
        held += state.vel_int == Z3
    assert held == 4  # 0.005 s at 1 kHz: the 5th update integrates (rounding of the count)
    assert state.vel_int[0] < 0.0


def test_without_a_hold_the_integrator_runs_from_the_start():
    law = _law(velint_hold_s=0.0)
    ref = Reference.hold((0.0, 0.0, -2.0))
    far = _meas(p=(1.0, 0.0, -2.0))
    state = law.initial_state(far, ref)
    assert state.hold_s == 0.0
    state, out = law.update(state, far, ref)
    assert state.vel_int[0] == GAINS.vel_i_per_s2 * out.r_p[0] / GAINS.rate_hz


def test_drag_feedforward_cancels_the_nominal_drag_of_the_reference_velocity():
    """At the reference (position and velocity, level), a_sp differs from the law without the
    feed-forward by -F_drag(p_d')/m: the thrust vector tilts into the drag."""
    from autopilot.control.se3 import still_air_drag_ned
    from glmav.frames import rotation_rows

    vel = (2.0, 0.0, 0.0)
    ref = Reference(((0.0, 0.0, -2.0), vel, Z3, Z3, Z3), Z3)
    meas = _meas(v=vel)
    outs = []
    for drag in (True, False):
        law = _law(drag_feedforward=drag, feedforward="none")
        _, out = law.update(law.initial_state(meas, ref), meas, ref)
        outs.append(out)
    d = still_air_drag_ned(rotation_rows(0.0, 0.0, 0.0), vel, VEHICLE.weight_N, VEHICLE)
    assert d[0] < 0.0  # drag opposes the motion
    # without feed-forward a_sp = 0 (hover thrust); with it a_sp = -d/m: T_z = -m |a_sp - g e3|
    m, g = VEHICLE.mass_kg, VEHICLE.gravity_m_s2
    a = tuple(-di / m for di in d)
    assert outs[1].tau_Nm == pytest.approx(Z3, abs=1e-12)
    assert outs[0].tau_Nm[1] != 0.0  # pitches toward the drag
    want = -m * math.sqrt(a[0] ** 2 + a[1] ** 2 + (a[2] - g) ** 2)
    assert outs[0].t_z_N == pytest.approx(want, rel=1e-6)
