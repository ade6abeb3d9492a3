"""Each controller flies through the real processes and its logged flight reviews to the metrics
of the same flight in one process.

``glmav-stack up --controller NAME --review`` (glmav-sitl + glmav-autopilot --controller NAME in
lockstep on a free vehicle instance, the logger, then glmav-gcs review of the .tlog) against
``run_closed_loop(..., wire=True)`` (the same frames exchanged in one process). The review reads
the logged telemetry (float32 LOCAL_POSITION_NED / ATTITUDE at their stream rates, not the 1 kHz
truth; position and setpoint are separate messages, interpolated onto each other), so the
metrics agree within stated tolerances, not bit for bit: RMS position error 3 % + 2 mm, max
position error 5 % + SKEW_S x the reference's top speed (measured: the robust preset's logged max
is ~4 mm above the in-process one at ~1 m/s, i.e. a ~5 ms skew between the streams), RMS yaw
error 5 % + 1e-5 rad, worst tilt 2 %, saturation 1 point.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from autopilot.control import registry
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import record_metrics, run_closed_loop
from glmav.params import load_vehicle
from sitl.scenario import load_scenario
from tests.procs import ROOT, free_instance

pytestmark = [pytest.mark.processes, pytest.mark.slow]

DURATION_S = 15.0
SKEW_S = 6e-3
TOLERANCES = {  # metric: (rtol, atol)
    "rms_position_error_m": (0.03, 2e-3),
    "max_position_error_m": (0.05, None),  # abs: SKEW_S x top reference speed
    "rms_yaw_error_rad": (0.05, 1e-5),
    "max_tilt_rad": (0.02, 0.0),
    "saturation_fraction": (0.0, 0.01),
}


@pytest.mark.parametrize("name", registry.names())
def test_process_flight_reviews_to_the_in_process_metrics(tmp_path, name):
    k = free_instance(range(161, 191))
    assert k is not None, "no free vehicle instance in 161..190"
    run = tmp_path / "run"
    cp = subprocess.run(
        [sys.executable, "-m", "gcs_tools.stack.stack", "up", "--scenario", "scenario2",
         "--controller", name, "--review", "--run-dir", str(run), "--first-instance", str(k),
         "--duration", str(DURATION_S)],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert cp.returncode == 0, cp.stdout + cp.stderr
    logged = json.loads((run / "metrics.json").read_text())
    assert f"controller {name} at 1000 Hz" in (run / "autopilot-0.log").read_text()
    law = registry.build(name, load_vehicle(nominal=True))
    rec = run_closed_loop(load_scenario("scenario2"), load_flight_plan("scenario2"), law,
                          duration_s=DURATION_S, wire=True)
    ref = record_metrics(rec)
    vmax = float(np.max(np.linalg.norm(np.diff(rec.p_d, axis=0), axis=1) / np.diff(rec.t)))
    assert logged["duration_s"] > DURATION_S - 1.0
    for key, (rtol, atol) in TOLERANCES.items():
        atol = SKEW_S * vmax if atol is None else atol
        assert logged[key] == pytest.approx(ref[key], rel=rtol, abs=atol), (key, logged, ref)
