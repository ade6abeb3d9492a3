"""The hand-over after a gun launch (autopilot.control.handover, LaunchSequence): any law.

Known answers: the complementary filter is exact on consistent measurements (a position ramp
with its velocity, Euler angles integrated from constant body rates) and leaves a white noise of
std sigma at sigma sqrt(k / (2 - k)), k = 1 - exp(-dt / tau) (the stationary variance of
x += k (z - x)); the blend weight is the smoothstep with its largest step 1.5 dt / blend_s. In
closed loop over the wire, for every registered law: the first blended command is the recovery
law's own (exactly), every blended step changes by at most the two laws' own changes plus
max|ds| |u_law - u_recovery| (bumpless), and the worst deployment states of the recovery bench
with the paper's 3 % noise all stay stabilised through the hand-over and 2 s after it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.commander.launch import LaunchPhase
from autopilot.control import handover as H
from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments import gun_launch as LR
from experiments.closed_loop import fly, make_cores
from glmav.signals import ActuatorCommand, Measurement
from sitl.launch import LaunchMode, Phase
from sitl.scenario import NoiseConfig, load_scenario
from sitl.vehicle import load_true_vehicle

VT, VN = load_true_vehicle(), load_nominal_vehicle()
# the envelope bench's sampler and limits (a script, not a package: loaded from its file)
_spec = importlib.util.spec_from_file_location(
    "bench_recovery_envelope",
    Path(__file__).resolve().parents[3] / "bench" / "bench_recovery_envelope.py")
BENCH = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(BENCH)

#: The deployment states (bench seed 15) whose hold after the former hand-over (the law
#: switched in at once from the last raw measurement) tilted most with 3 % noise (robust,
#: 12 to 26 deg, none of them held 0.5 s), plus the bench's slowest recoveries (index 16,
#: 29 m/s, hand-over 5.2 s after the deployment).
WORST = (49, 26, 4, 0, 83, 68, 48, 52, 67, 37, 16)


def test_filter_is_exact_on_consistent_measurements():
    """p = p0 + v t with its v, and eta from constant body rates at small angles integrated
    with the same Euler-rate map: the filter reproduces them (it only removes what the rates
    contradict)."""
    dt, tau = 1e-3, 0.1
    v = (1.2, -0.4, 0.3)
    p0 = (3.0, -2.0, -50.0)
    meas = [Measurement(k * dt, tuple(p0[i] + v[i] * k * dt for i in range(3)), v,
                        (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)) for k in range(2000)]
    f = H.filter_start(meas[0])
    for m in meas[1:]:
        f = H.complementary_step(f, m, tau)
        assert_allclose(f.p_ned_m, m.p_ned_m, atol=1e-9)
        assert_allclose(f.eta_rad, (0.0, 0.0, 1.0), atol=1e-12)
    # a yaw rate r at level attitude: psi' = r exactly, the filter follows a yaw ramp through
    # the wrap at pi
    r = 0.8
    psi = [math.remainder(3.0 + r * k * dt, 2 * math.pi) for k in range(1000)]
    ms = [Measurement(k * dt, p0, (0.0, 0.0, 0.0), (0.0, 0.0, psi[k]), (0.0, 0.0, r))
          for k in range(1000)]
    f = H.filter_start(ms[0])
    for m in ms[1:]:
        f = H.complementary_step(f, m, tau)
        assert abs(math.remainder(f.eta_rad[2] - m.eta_rad[2], 2 * math.pi)) < 1e-9


def test_euler_rates_against_the_frames_matrix():
    from glmav.frames import euler_rate_matrix

    rng = np.random.default_rng(3)
    for _ in range(20):
        eta = rng.uniform(-1.0, 1.0, 3)
        w = rng.normal(size=3)
        assert_allclose(H.euler_rates(tuple(eta), tuple(w)),
                        euler_rate_matrix(eta) @ w, rtol=1e-10, atol=1e-12)


def test_filter_starts_as_the_running_mean():
    """A point at rest measured with noise: after n samples the filter is their mean (to
    rounding), the least-squares estimate of a constant, until 1 / n falls below the
    first-order gain."""
    rng = np.random.default_rng(5)
    z = rng.normal(size=(300, 3))
    zero = (0.0, 0.0, 0.0)
    ms = [Measurement(k * 1e-3, tuple(z[k]), zero, (0.01 * z[k, 0], 0.0, 0.0), zero)
          for k in range(300)]
    f = H.filter_start(ms[0])
    for k, m in enumerate(ms[1:], start=2):
        f = H.complementary_step(f, m, 3.0)
        assert f.n == k
        assert_allclose(f.p_ned_m, z[:k].mean(axis=0), atol=1e-12)
        assert_allclose(f.eta_rad[0], 0.01 * z[:k, 0].mean(), atol=1e-14)
    assert H.filter_gain(10, 1e-3, 3.0) == 1.0 / 11
    assert_allclose(H.filter_gain(10_000, 1e-3, 3.0), 1.0 - math.exp(-1e-3 / 3.0), rtol=1e-15)


def test_sequence_holds_the_mean_since_the_shaft_came_within_30_deg():
    """The sequence driven through the shot with synthetic estimates: tilted 40 deg, then level
    at rest with noisy positions. The filter starts at the first sample within 30 deg, so the
    point to hold and the law's start are the mean of the level samples up to the hand-over
    (the running mean: fewer than tau / dt samples), 0.2 s settle + 0.4 s warm-up after them."""
    from autopilot.commander.launch import LaunchConfig, LaunchSequence

    seq = LaunchSequence(VN, LaunchConfig(apogee_timeout_s=1.0))
    zero = (0.0, 0.0, 0.0)
    level, tilted = (1.0, 0.0, 0.0, 0.0), (math.cos(math.radians(20)), math.sin(math.radians(20)),
                                            0.0, 0.0)
    rng = np.random.default_rng(11)
    p0 = np.array([5.0, -3.0, -120.0])
    seen = []
    t_level = 1.5
    for k in range(4000):
        t = k * 1e-3
        kick = 0.1 <= t < 0.12
        if t < t_level:
            m = Measurement(t, tuple(p0), zero, (math.radians(40), 0.0, 0.0), zero)
            q = tilted
        else:
            p = p0 + rng.normal(scale=0.5, size=3)
            seen.append(p)
            m = Measurement(t, tuple(p), zero, zero, zero)
            q = level
        seq.control(m, q, (0.0, 0.0, -3000.0 if kick else -9.80665))
        if not seq.active:
            break
    assert not seq.active
    assert_allclose(seq.t_recovered_s, t_level + seq.config.settle_s, atol=1.5e-3)
    assert_allclose(seq.t_handover_s, seq.t_recovered_s + seq.handover.warmup_s, atol=1.5e-3)
    want = np.mean(seen, axis=0)
    assert_allclose(seq.recovery_point[0], want, atol=1e-9)
    start = seq.take_start_measurement(m)
    assert_allclose(start.p_ned_m, want, atol=1e-9)
    assert seq.take_start_measurement(m) is m  # only the first start after the hand-over
    # one raw sample is 0.5 m off; the mean of ~600 is within 4 sigma / sqrt(600) = 0.08 m
    assert np.abs(want - p0).max() < 0.08


def test_filter_attenuates_white_noise_as_a_first_order_filter():
    """At rest, position noise of std 1 m: the filtered std is sqrt(k / (2 - k)) (3 % on
    100 000 samples); the mean stays at the truth."""
    dt, tau, n = 1e-3, 0.1, 100_000
    rng = np.random.default_rng(7)
    z = rng.normal(size=(n, 3))
    f = H.filter_start(Measurement(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                   (0.0, 0.0, 0.0)))
    out = np.empty((n, 3))
    for k in range(n):
        f = H.complementary_step(f, Measurement((k + 1) * dt, tuple(z[k]), (0.0, 0.0, 0.0),
                                                (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), tau)
        out[k] = f.p_ned_m
    k_gain = 1.0 - math.exp(-dt / tau)
    want = math.sqrt(k_gain / (2.0 - k_gain))  # 0.0708
    assert_allclose(out[2000:].std(axis=0), want, rtol=0.03)
    assert np.abs(out[2000:].mean(axis=0)).max() < 0.01


@pytest.mark.parametrize("blend_s", [0.1, 0.4])
def test_blend_weight_is_a_smoothstep_with_its_stated_step_bound(blend_s):
    dt = 1e-3
    t = np.arange(-0.05, blend_s + 0.05, dt)
    s = np.array([H.blend_weight(x, 0.0, blend_s) for x in t])
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) >= 0.0)
    x = 0.5 * blend_s
    assert_allclose(H.blend_weight(x, 0.0, blend_s), 0.5, atol=1e-15)
    assert_allclose(H.blend_weight(0.25 * blend_s, 0.0, blend_s), 3 / 16 - 2 / 64, atol=1e-15)
    bound = H.blend_step_bound(dt, blend_s)
    assert np.diff(s).max() <= bound + 1e-15
    assert np.diff(s).max() >= 0.99 * bound  # the bound is the smoothstep's, not a loose one
    a, b = ActuatorCommand(200.0, 210.0, 0.01, -0.02), ActuatorCommand(220.0, 230.0, -0.01, 0.0)
    assert H.blend_commands(a, b, 0.0) == a and H.blend_commands(a, b, 1.0) == b
    assert_allclose(H.blend_commands(a, b, 0.25), (205.0, 215.0, 0.005, -0.015), atol=1e-12)


def test_config_is_validated():
    with pytest.raises(ValueError, match="filter_tau_s"):
        H.HandoverConfig(filter_tau_s=0.0).validate()
    with pytest.raises(ValueError, match="blend_s"):
        H.HandoverConfig(blend_s=-0.1).validate()


def _fly_deployment(law_name: str, index: int, noise: float, after_s: float = 2.0):
    """Bench sample ``index`` (seed 15) flown over the wire with ``law_name`` after the
    hand-over; per step the blended command, the recovery law's and the selected law's."""
    law = registry.build(law_name, VN)
    x0, _ = BENCH.sample_state(np.random.default_rng([15, index]))
    sc = dataclasses.replace(load_scenario("launch"), seed=15 * 100003 + index,
                             noise=NoiseConfig(relative_level=noise,
                                               position_ref_ned_m=(0.0, 0.0, -BENCH.ALT_M)))
    sim, ap = make_cores(sc, load_flight_plan("launch"), law, VT, VN)
    sim.x = x0
    sim.launch.mode = LaunchMode(Phase.BALLISTIC)
    seq = ap.launch
    seq.phase = LaunchPhase.BALLISTIC  # in flight: the apogee timer fires at once
    seq.t_launch_s = -seq.config.apogee_timeout_s
    h = seq.handover
    steps: list[tuple] = []

    def stop(s, a) -> bool:
        if seq.phase is LaunchPhase.DONE and a.output is not None:
            steps.append((s.t_s, tuple(a.command), tuple(seq.output.command),
                          tuple(a.output.command)))
        return (not seq.active
                and s.t_s >= seq.t_recovered_s + h.warmup_s + h.blend_s + after_s)

    rec = fly(sim, ap, BENCH.LIMIT_S + h.warmup_s + h.blend_s + after_s, wire=True, stop=stop)
    return seq, rec, steps


@pytest.mark.slow
@pytest.mark.parametrize("law_name", registry.names())
def test_hand_over_is_bumpless(law_name):
    """With 3 % noise, the bench's slowest sample: the first blended command is the recovery
    law's exactly; each blended step moves by at most the two laws' own step changes plus
    1.5 dt / blend_s |u_law - u_recovery| (per actuator); after the blend the law flies alone."""
    seq, rec, steps = _fly_deployment(law_name, 16, 0.03, after_s=0.1)
    h = seq.handover
    t = np.array([s[0] for s in steps])
    u, ur, ul = (np.array([s[i] for s in steps]) for i in (1, 2, 3))
    blend = t < seq.t_blend0_s + h.blend_s - 1e-9
    assert blend.sum() == pytest.approx(h.blend_s / 1e-3, abs=1)
    assert_allclose(t[0], seq.t_blend0_s, atol=1e-12)
    assert_allclose(u[0], ur[0], rtol=0, atol=0)  # s = 0: the recovery law's command
    ds = H.blend_step_bound(1e-3, h.blend_s)
    nb = int(blend.sum())
    du = np.abs(np.diff(u[:nb + 1], axis=0))
    own = (np.abs(np.diff(ur[:nb + 1], axis=0)) + np.abs(np.diff(ul[:nb + 1], axis=0))
           + ds * np.abs(ul[1:nb + 1] - ur[1:nb + 1]))
    assert np.all(du <= own + 1e-9), (du - own).max()
    assert_allclose(u[~blend], ul[~blend], rtol=0, atol=0)
    print(law_name, "switch jump", np.abs(ul[0] - ur[0]), "blend max step", du.max(axis=0))


@pytest.mark.slow
@pytest.mark.parametrize("law_name", registry.names())
def test_worst_deployments_stay_stabilised_after_the_hand_over(law_name):
    """The paper's 3 % noise, the envelope's worst states: each recovered within 6 s, and the
    TRUE state stays stabilised (tilt < 5 deg, |v| < 0.5 m/s, |omega| < 0.5 rad/s) from the
    recovered event through the warm-up, the blend and 2 s of the law alone."""
    bad = []
    for index in WORST:
        seq, rec, _ = _fly_deployment(law_name, index, 0.03)
        h = seq.handover
        assert not seq.active, (law_name, index)
        assert seq.t_recovered_s - seq.t_apogee_s <= 6.0, (law_name, index)
        win = rec.t >= seq.t_recovered_s
        assert rec.t[-1] >= seq.t_recovered_s + h.warmup_s + h.blend_s + 2.0 - 1e-9
        ok = LR.stabilised_mask(rec.x[win])
        if not ok.all():
            bad.append((index, float(np.degrees(LR.tilt(rec.x[win])).max())))
    assert not bad, (law_name, bad)
