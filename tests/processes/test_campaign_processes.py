"""A campaign run's replay files, flown by the real glmav-sitl and glmav-autopilot processes.

The pair in lockstep over TCP (free port) flies the replay's scenario with its true vehicle on the
simulator side and its nominal vehicle and controller on the autopilot side. Its ground truth
equals the in-process loop that exchanges the same MAVLink frames (experiments.closed_loop with
``wire=True``, 1e-9: lockstep is exact), and stays within the wire's quantisation of the
campaign's own batched flight of that run (positions 5 mm over 3 s; measured 1.2 mm).
"""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control import registry
from experiments.campaign.engine import fly_batch
from experiments.campaign.replay import read_replay, write_replay
from experiments.campaign.sampling import load_base, run_input
from experiments.campaign.spec import parse_spec
from experiments.closed_loop import run_closed_loop
from tests.procs import Proc, free_port

pytestmark = [pytest.mark.processes, pytest.mark.slow]

SPEC = {
    "campaign": {"controllers": ["robust"], "scenario": "scenario2", "samples": 4, "seed": 8,
                 "duration_s": 3.0},
    "vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.1, "high": 0.1},
                         "rotor_time_constant_s": {"dist": "fixed", "value": 0.01,
                                                   "mode": "absolute"}},
             "loads": {"phase_rad": {"dist": "uniform", "low": 0.0, "high": 6.0}}},
}


def test_replay_through_the_sitl_processes(tmp_path):
    spec = parse_spec(SPEC, "t.toml")
    base = load_base(spec)
    run, _ = run_input(spec, base, 2)
    d = write_replay(tmp_path / "run000002-robust", run, "robust")
    port = free_port()
    truth = tmp_path / "truth.npy"
    sim = Proc("sitl.server", "--scenario", str(d / "scenario.toml"), "--vehicle",
               str(d / "vehicle_true.toml"), "--duration", "3.0", "--port", str(port),
               "--truth-log", str(truth))
    assert sim.wait_for("listening", 20) is not None, sim.text()
    ap = Proc("autopilot.server", "--scenario", str(d / "scenario.toml"), "--vehicle",
              str(d / "vehicle_nominal.toml"), "--controller", "robust", "--sim-port", str(port),
              "--once", "--no-gcs")
    try:
        assert sim.wait(120) == 0, sim.text()
        assert ap.wait(30) == 0, ap.text()
    finally:
        sim.kill()
        ap.kill()
    t = np.load(truth)
    r = read_replay(d)
    wire = run_closed_loop(r.scenario, r.plan, registry.build("robust", r.vehicle_nominal),
                           duration_s=3.0, vehicle_true=r.vehicle_true,
                           vehicle_nominal=r.vehicle_nominal, wire=True)
    n = len(wire.t)
    assert t["x"].shape[0] == n
    np.testing.assert_allclose(t["x"][:, 0:3], wire.p, atol=1e-9, rtol=0)
    batch = fly_batch([run], "robust", 3.0, record=True).record[:, 0:3, 0]
    # the wire's quantisation (MAVLink scaled integers) only: measured 1.2 mm over 3 s
    np.testing.assert_allclose(t["x"][:, 0:3], batch, atol=0.005, rtol=0)

