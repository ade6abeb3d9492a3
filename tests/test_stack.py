"""glmav-stack up: the main job (make sim) checked by its metrics, and its bad-input exits."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from gcs_tools.stack import limit_violations, main, parse_limits
from gcs_tools.tlog import read_tlog
from tests.procs import ROOT

pytestmark = [pytest.mark.processes, pytest.mark.slow]


def test_make_sim_flight_meets_its_metrics(tmp_path):
    """Scenario 2 loads, robust preset, through the real processes and the logged telemetry:
    RMS position error after 10 s <= 5 cm (issue target), read back from the .tlog."""
    run = tmp_path / "run"
    cp = subprocess.run([sys.executable, "-m", "gcs_tools.stack", "up", "--scenario",
                         "scenario2", "--preset", "robust", "--review", "--limit",
                         "rms_position_error_m<=0.05", "--run-dir", str(run)],
                        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert cp.returncode == 0, cp.stdout + cp.stderr
    m = json.loads((run / "metrics.json").read_text())
    assert m["rms_position_error_m"] <= 0.05
    assert m["duration_s"] > 35.0  # the whole 40 s flight was logged
    assert (run / "report.html").stat().st_size > 1000
    records, report = read_tlog(run / "flight.tlog")
    assert report.bytes_skipped == 0 and len(records) > 5000
    assert "rms_position_error_m" in cp.stdout and "report:" in cp.stdout


@pytest.mark.parametrize("argv", [["up", "--vehicles", "0"], ["up", "--scenario", "nope"],
                                  ["up", "--limit", "rms<0.1"], ["up", "--speed", "-1"]])
def test_bad_arguments_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("glmav-stack: ") and err.count("\n") == 1


def test_limits_parse_and_nan_fails_every_bound():
    lim = parse_limits(["rms_position_error_m<=0.05", "max_tilt_rad <= 0.7"])
    assert lim == {"rms_position_error_m": 0.05, "max_tilt_rad": 0.7}
    assert limit_violations({"rms_position_error_m": 0.02, "max_tilt_rad": 0.3}, lim) == []
    assert len(limit_violations({"rms_position_error_m": float("nan"), "max_tilt_rad": 0.8},
                                lim)) == 2
