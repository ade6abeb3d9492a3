"""The launch scenario in the simulator and the autopilot's launch sequence.

Known answers: the tube exit time 2 L / v_exit after firing (sitl.launch), the true apogee where
the recorded vertical velocity changes sign, the drag-only accelerometer k_drag |V|^2 / m in the
ballistic phase, the apogee timer's time, the deployment starting at the step of the command,
and continuity of the commanded thrust and moments across the hand-over.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.commander.launch import LaunchConfig, LaunchPhase, LaunchSequence
from autopilot.commander.modes import FlightManager, Mode
from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments import gun_launch as LR
from experiments.closed_loop import fly, make_cores
from glmav.config import ConfigError
from glmav.scenario_file import scenario_path
from glmav.signals import Measurement
from sitl.launch import Phase
from sitl.runtime import SimCore
from sitl.scenario import load_scenario
from sitl.truth import TruthWriter, read_truth
from sitl.vehicle import load_true_vehicle

VT, VN = load_true_vehicle(), load_nominal_vehicle()
G0 = 9.80665


def _record_shot(seconds: float) -> tuple[SimCore, dict]:
    """The launch scenario's world alone (no deployment command), one row per 1 ms step:
    truth, the sensors' accelerometer and gyro, the phase."""
    core = SimCore(load_scenario("launch"), VT)
    rows: dict[str, list] = {"t": [], "x": [], "f": [], "acc": [], "gyro": [], "phase": []}
    for _ in range(int(round(seconds / core.dt_s))):
        s = core.sensors()
        rows["t"].append(core.t_s)
        rows["x"].append(core.x)
        rows["f"].append(s.specific_force_frd_m_s2)
        rows["acc"].append(s.imu.accel_frd_m_s2)
        rows["gyro"].append(s.imu.gyro_frd_rad_s)
        rows["phase"].append(core.phase)
        core.step()
    return core, {k: np.asarray(v) for k, v in rows.items()}


@pytest.fixture(scope="module")
def shot():
    return _record_shot(7.0)


def test_launch_table_is_strict(tmp_path):
    good = scenario_path("launch").read_text()
    bad_key = tmp_path / "bad_key.toml"
    bad_key.write_text(good.replace("exit_speed_m_s =", "exit_speed_mps ="))
    with pytest.raises(ConfigError, match="exit_speed"):
        load_scenario(bad_key)
    airborne = tmp_path / "airborne.toml"
    airborne.write_text(good.replace('mode = "ground"\nposition_ned_m = [0.0, 0.0, 0.0]',
                                     'mode = "airborne"\nposition_ned_m = [0.0, 0.0, -5.0]'))
    with pytest.raises(ConfigError, match="starts in the tube"):
        load_scenario(airborne)
    assert load_flight_plan("launch").launch_start


def test_phases_and_sensors_through_the_shot(shot, tmp_path):
    core, r = shot
    w = core.launch.world
    ph, t = r["phase"], r["t"]
    # the phase goes 0 (tube) -> 1 (ballistic) at the muzzle, 2 L / v_exit after firing
    t_exit = w.launch.fire_time_s + 2.0 * w.launch.tube_length_m / w.launch.exit_speed_m_s
    first_ballistic = t[np.argmax(ph == int(Phase.BALLISTIC))]
    assert_allclose(first_ballistic, math.ceil(t_exit / 1e-3 - 1e-9) * 1e-3, atol=1e-9)
    assert set(np.unique(ph)) == {0, 1}  # no deployment without the command
    # at rest in the tube the accelerometer reads 1 g; in the tube about v^2 / 2L = 300 g
    rest = t < w.launch.fire_time_s - 1e-9
    assert_allclose(np.linalg.norm(r["acc"][rest], axis=1), w.g, atol=0.15)
    firing = (t >= w.launch.fire_time_s) & (t < t_exit - 1e-3)
    assert_allclose(-r["f"][firing, 2], w.accel_m_s2 + w.g * math.sin(math.radians(75.0)),
                    rtol=1e-6)
    # ballistic: drag only, |f| = k_drag |V|^2 / m (V = the air velocity of the CP ~ of G)
    ball = (ph == 1) & (t > t_exit + 0.01)
    v = np.linalg.norm(r["x"][ball, 3:6], axis=1)
    assert_allclose(np.linalg.norm(r["f"][ball], axis=1), w.k_drag * v * v / w.mass,
                    rtol=0.02, atol=0.15)
    assert np.linalg.norm(r["acc"][ball], axis=1).max() < 1.0 * G0  # near free fall
    # the gyro follows the shaft spin (12 rad/s) with its noise
    assert_allclose(r["gyro"][ball, 2], r["x"][ball, 12], atol=0.02)
    # the truth log carries the phase column
    tw = TruthWriter(tmp_path / "truth.npy").open()
    for k in range(0, len(t), 50):
        tw.append(t[k], r["x"][k], (0.0,) * 4, False, int(ph[k]))
    tw.close()
    log = read_truth(tmp_path / "truth.npy")
    assert_allclose(log["phase"], ph[::50])


def _meas(t: float, x) -> Measurement:
    from glmav.frames import euler_from_quat

    return Measurement(t, tuple(x[0:3]), tuple(x[3:6]), euler_from_quat(x[6:10]),
                       tuple(x[10:13]))


def test_phase_detection_on_recorded_truth(shot):
    """Replay the recorded shot: launch detected within 20 ms before the tube exit (3 samples
    over 5 g from the firing), apogee within 2 ms of the true one (the sign change of the
    recorded v_z, linearly interpolated)."""
    core, r = shot
    w = core.launch.world
    seq = LaunchSequence(VN)
    t, x = r["t"], r["x"]
    for k in range(len(t)):
        seq.control(_meas(t[k], x[k]), tuple(x[k][6:10]), tuple(r["acc"][k]))
        if seq.deploy:
            break
    t_exit = w.t_exit_s
    assert w.launch.fire_time_s <= seq.t_launch_s <= t_exit
    assert t_exit - seq.t_launch_s <= 0.020
    assert_allclose(seq.t_launch_s, w.launch.fire_time_s + 0.002, atol=1e-9)  # 3rd sample
    vz = x[:, 5]
    i = int(np.flatnonzero((vz[:-1] < 0.0) & (vz[1:] >= 0.0))[0])
    t_true = t[i] + (t[i + 1] - t[i]) * (-vz[i]) / (vz[i + 1] - vz[i])
    assert not seq.apogee_by_timer
    assert abs(seq.t_apogee_s - t_true) <= 0.002, (seq.t_apogee_s, t_true)
    assert seq.deploy and seq.phase is LaunchPhase.RECOVER
    texts = [e.text for e in seq.pop_events()]
    assert texts[0].startswith("Launch detected") and texts[1].startswith("Apogee at")
    assert texts[2] == "Deploy commanded"


def test_apogee_timer_fallback():
    """A climb the velocity never ends: apogee (timer) exactly apogee_timeout_s after the
    launch detection, at the first control step at or after it."""
    cfg = LaunchConfig(apogee_timeout_s=3.0)
    seq = LaunchSequence(VN, cfg)
    q = (1.0, 0.0, 0.0, 0.0)
    for k in range(6000):
        t = k * 1e-3
        kick = 0.1 <= t < 0.12
        m = Measurement(t, (0.0, 0.0, -1.0 - t), (0.0, 0.0, -1.0), (0.0, 0.0, 0.0),
                        (0.0, 0.0, 0.0))
        seq.control(m, q, (0.0, 0.0, -3000.0 if kick else -G0))
        if seq.deploy:
            break
    assert_allclose(seq.t_launch_s, 0.102, atol=1e-9)
    assert seq.apogee_by_timer
    assert_allclose(seq.t_apogee_s, 3.102, atol=1e-9)
    assert any("Apogee (timer)" in e.text for e in seq.pop_events())


def test_modes_refused_while_launching():
    fm = FlightManager(launch=LaunchSequence(VN))
    assert fm.mode == Mode.LAUNCH and fm.armed()
    assert not fm.set_mode(Mode.HOLD, 0.0).ok
    assert not FlightManager().set_mode(Mode.RECOVER, 0.0).ok


@pytest.fixture(scope="module", params=["paper", "robust"])
def flight(request):
    law = registry.build(request.param, VN)
    sim, ap = make_cores(load_scenario("launch"), load_flight_plan("launch"), law, VT, VN)
    fm = ap.flight
    seq = ap.launch

    def stop(s, a) -> bool:
        return not seq.active and s.t_s >= seq.t_handover_s + seq.handover.blend_s + 2.0

    rec = fly(sim, ap, 15.0, wire=True, stop=stop)
    return request.param, sim, ap, fm, rec


def test_closed_loop_sequence_and_bumpless_handover(flight):
    """Over the wire: the phases in order, the simulator deploys at the step of the command
    (controls[4]), then the hand-over (the recovery law's warm-up, HOLD from the end of it):
    the selected law's first T_z differs from the recovery law's last by at most 0.1 N (2.5 % of
    the weight) and its moments by at most 2e-3 N m (5 % of the 37.5 mN m roll/pitch authority
    at hover), before the blend smooths even that; 2 s after the blend the vehicle holds the
    recovery point within 0.3 m, level and still."""
    name, sim, ap, fm, rec = flight
    seq = ap.launch
    texts = [s for _, s in rec.events]
    order = ["Launch detected", "Apogee at", "Deploy commanded", "Mode RECOVER", "Recovered",
             "Mode HOLD"]
    idx = [next(i for i, s in enumerate(texts) if s.startswith(o)) for o in order]
    assert idx == sorted(idx), texts
    assert_allclose(sim.launch.mode.t_deploy_s, seq.t_apogee_s, atol=1e-9)
    assert set(np.unique(rec.phase)) == {0, 1, 2, 3}
    i = int(np.argmax(rec.t >= seq.t_handover_s))
    assert seq.t_handover_s - seq.t_recovered_s == pytest.approx(seq.handover.warmup_s,
                                                                 abs=1.5e-3)
    assert rec.mode[i - 1] == 1 and rec.mode[i + 1] == 2  # RECOVER -> HOLD
    assert abs(rec.t_z[i + 1] - rec.t_z[i]) <= 0.1, (rec.t_z[i - 1:i + 3], name)
    assert np.abs(rec.tau[i + 1] - rec.tau[i]).max() <= 2e-3, (rec.tau[i - 1:i + 3], name)
    assert np.degrees(LR.tilt(rec.x[i:i + 1]))[0] < 5.0
    assert fm.mode == Mode.HOLD
    p_rec = np.array(seq.recovery_point[0])
    assert np.linalg.norm(rec.x[-1, 0:3] - p_rec) < 0.3
    assert np.linalg.norm(rec.x[-1, 3:6]) < 0.1 and np.degrees(LR.tilt(rec.x[-1:]))[0] < 1.0
    m = LR.recovery_metrics(rec)
    assert m["stabilised"] and m["time_to_stabilised_s"] < 6.0 and m["altitude_lost_m"] < 20.0


def test_gun_launch_cli_bad_input(tmp_path, capsys):
    assert LR.main(["--scenario", "hover", "--out", str(tmp_path)]) == 2
    assert "not a launch scenario" in capsys.readouterr().err


def test_mission_uploaded_before_the_launch_is_flown_after_recovery():
    """A waypoint uploaded while in the tube: after the recovery the FlightManager starts the
    mission instead of HOLD and the vehicle reaches the waypoint (within 0.5 m)."""
    from glmav.mission import MissionStep

    law = registry.build("paper", VN)
    sim, ap = make_cores(load_scenario("launch"), load_flight_plan("launch"), law, VT, VN)
    fm = ap.flight
    wp = (90.0, 5.0, -115.0)
    assert fm.set_mission([MissionStep("WAYPOINT", wp)], 0.0).ok
    seen = []

    def stop(s, a) -> bool:
        if fm.mode == Mode.MISSION:
            seen.append(s.t_s)
        return bool(seen) and fm.mode == Mode.HOLD and s.t_s > seen[-1] + 0.5

    rec = fly(sim, ap, 60.0, wire=True, stop=stop)
    texts = [s for _, s in rec.events]
    i_rec = next(i for i, s in enumerate(texts) if s.startswith("Recovered"))
    assert "Mode MISSION" in texts[i_rec + 1:i_rec + 3], texts  # after its first-item note
    assert "Mode HOLD" not in texts[:texts.index("Mode MISSION")], texts
    assert fm.mode == Mode.HOLD and fm.mission_done, texts  # after the last item
    assert np.linalg.norm(rec.x[-1, 0:3] - np.array(wp)) < 0.5, (rec.x[-1, 0:3], texts)
