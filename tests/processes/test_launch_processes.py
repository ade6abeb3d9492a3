"""The gun launch through the processes: glmav-sitl --scenario launch + glmav-autopilot
--scenario launch on a free instance, seen by a plain pymavlink ground station."""

from __future__ import annotations

import math

import pytest

from autopilot.commander.modes import Mode
from autopilot.mavlink.commands import mode_from_custom
from glmav import px4_modes
from tests.e2e_vehicle import M, Vehicle
from tests.procs import Proc

pytestmark = [pytest.mark.processes, pytest.mark.slow]

PHASE_TEXTS = ("Launch detected", "Apogee at", "Deploy commanded", "Mode RECOVER", "Recovered",
               "Mode HOLD")


class LaunchVehicle(Vehicle):
    def __init__(self, speed: float) -> None:
        super().__init__(speed=speed, ap_args=("--scenario", "launch"))

    def _start_sim(self) -> Proc:
        return Proc("sitl.server", "--scenario", "launch", "--speed", str(self.speed),
                    "--port", str(self.sim_port))


def test_launch_phases_in_order_then_hover():
    """The phase STATUSTEXTs arrive in order at vehicle times inside stated windows (the shot
    is fired at 1 s: launch detected within 20 ms; the apogee of the default shot ~4.7 s after
    firing; recovered within 6 s of the deployment), HEARTBEAT shows LAUNCH / RECOVER / HOLD
    (PX4 AUTO sub modes 1, 10, 3), and the vehicle ends armed, hovering still at the recovery
    point, ~120 m up."""
    v = LaunchVehicle(speed=2.0)
    try:
        assert v.ready() is not None, v.logs()
        hb = v.heartbeat()
        assert mode_from_custom(hb.custom_mode) == Mode.LAUNCH
        assert hb.custom_mode == px4_modes.custom_mode("LAUNCH") == (4 << 16) | (1 << 24)
        assert v.wait_text("Mode HOLD", 90.0) is not None, (v.texts, v.logs())
        texts = [s for _, s in v.text_vt]
        idx = [next(i for i, s in enumerate(texts) if s.startswith(p)) for p in PHASE_TEXTS]
        assert idx == sorted(idx), texts
        t_launch = v.text_time("Launch detected")
        t_apogee = v.text_time("Apogee at")
        t_rec = v.text_time("Recovered")
        assert 0.95 <= t_launch <= 1.1, t_launch  # vehicle time of the telemetry around it
        assert 4.0 <= t_apogee - t_launch <= 5.5, (t_launch, t_apogee)
        assert 0.0 < t_rec - t_apogee <= 6.0, (t_apogee, t_rec)
        assert mode_from_custom(v.heartbeat().custom_mode) == Mode.HOLD
        assert v.armed()
        assert v.settle(2.0)
        p0 = v.position()
        assert v.settle(2.0)
        lp = v.wait("LOCAL_POSITION_NED")
        assert math.dist(p0, (lp.x, lp.y, lp.z)) < 0.2
        assert math.hypot(lp.vx, lp.vy, lp.vz) < 0.1
        assert 100.0 < -lp.z < 130.0
        att = v.wait("ATTITUDE")
        assert abs(att.roll) < math.radians(2.0) and abs(att.pitch) < math.radians(2.0)
        st = v.wait("EXTENDED_SYS_STATE")
        assert st is not None and st.landed_state == M.MAV_LANDED_STATE_IN_AIR
    finally:
        v.close()


def test_stack_up_launch_logs_the_phases(tmp_path):
    """glmav-stack up --scenario launch on a free instance: the logger's flight.tlog holds the
    phase STATUSTEXTs in order and the truth log's phase column goes 0, 1, 2, 3 once each."""
    import subprocess
    import sys

    import numpy as np
    from pymavlink import mavutil

    from sitl.truth import read_truth
    from tests.e2e_vehicle import _lock, _used, pick_instance
    from tests.procs import ROOT

    k = pick_instance()
    try:
        cp = subprocess.run([sys.executable, "-m", "gcs_tools.stack.stack", "up", "--scenario",
                             "launch", "--first-instance", str(k), "--duration", "10",
                             "--run-dir", str(tmp_path), "--truth-log"], cwd=ROOT,
                            capture_output=True, text=True, timeout=180)
    finally:
        with _lock:
            _used.discard(k)
    assert cp.returncode == 0, cp.stderr
    log = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    texts = []
    while (m := log.recv_match(type="STATUSTEXT")) is not None:
        texts.append(m.text)
    idx = [next(i for i, s in enumerate(texts) if s.startswith(p)) for p in PHASE_TEXTS]
    assert idx == sorted(idx), texts
    ph = read_truth(tmp_path / "truth-0.npy")["phase"]
    changes = ph[np.flatnonzero(np.diff(ph)) + 1]
    assert ph[0] == 0 and list(changes) == [1, 2, 3]
