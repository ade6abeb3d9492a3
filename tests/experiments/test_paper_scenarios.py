"""Paper §4 reproduced on the full simulator (Eq. 1-11) with the corrected controller.

Known answers: ERRATA's findings (Scenario 1 converges, 5 % settling about 6 s; Scenario 2 with
the published gains keeps a steady offset of about 2.5 m per horizontal axis) and the issue's
targets (robust preset: RMS position error <= 5 cm after 10 s under the Eq. 47 loads).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from autopilot.control.gains import load_gains
from autopilot.navigation.flight_plan import load_flight_plan
from experiments.closed_loop import record_metrics, run_closed_loop
from experiments.paper import main
from sitl.scenario import load_scenario

pytestmark = pytest.mark.slow


@functools.cache
def flight(scenario: str, preset: str):
    rec = run_closed_loop(load_scenario(scenario), load_flight_plan(scenario), load_gains(preset))
    return rec, record_metrics(rec)


def test_scenario1_paper_gains_converge():
    rec, m = flight("scenario1", "paper")
    late = rec.t >= 15.0
    err = np.linalg.norm(rec.p - rec.p_d, axis=1)
    assert err[late].max() < 0.05
    assert 4.0 < m["settling_time_5pct_s"] < 8.0  # ERRATA: ~6 s (slow poles -0.5 +- 0.87j)
    assert m["saturation_fraction"] == 0.0


def test_scenario2_paper_gains_show_the_errata_offset():
    """The published gains do not reject the constant moment load: a steady offset remains."""
    rec, m = flight("scenario2", "paper")
    last = rec.t >= rec.t[-1] - 10.0
    mean_err = (rec.p - rec.p_d)[last].mean(axis=0)
    assert 1.5 < abs(mean_err[0]) < 3.5 and 1.5 < abs(mean_err[1]) < 3.5
    assert m["rms_position_error_m"] > 1.0


def test_scenario2_robust_preset_rejects_the_loads():
    _, m = flight("scenario2", "robust")
    assert m["rms_position_error_m"] <= 0.05
    assert m["max_position_error_m"] < 0.15
    assert m["rms_yaw_error_rad"] < 0.01


@pytest.mark.parametrize("scenario", ["scenario3", "scenario4"])
def test_noise_and_turbulence_stay_bounded_without_saturation_lock_up(scenario):
    rec, m = flight(scenario, "robust")
    assert np.all(np.isfinite(rec.p))
    assert m["max_position_error_m"] < 0.5
    assert m["max_tilt_rad"] < np.radians(35)
    assert m["saturation_fraction"] < 0.05
    assert not rec.singular.any()
    # no lock-up: the last seconds are not saturated
    assert rec.saturated[-2000:].mean() < 0.01


def test_glmav_paper_cli_writes_figures_and_metrics(tmp_path, capsys):
    out = tmp_path / "s1"
    assert main(["scenario1", "--preset", "paper", "--duration", "12", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("settling_time_5pct_s", "rms_position_error_m", "max_position_error_m",
                "rms_yaw_error_rad", "max_tilt_rad", "saturation_fraction", "preset",
                "scenario", "duration_s"):
        assert key in m
    assert m["preset"] == "paper" and m["scenario"] == "scenario1"
    assert m["duration_s"] == pytest.approx(12.0)
    for name in ("states", "inputs", "path3d", "topview", "errors"):
        assert (out / f"{name}.png").stat().st_size > 10_000
    assert "rms_position_error_m" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["nonexistent"], ["scenario1", "--preset", "nope"],
                                  ["scenario1", "--duration", "-1"]])
def test_glmav_paper_cli_bad_input_exits_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("glmav-paper: ") and err.count("\n") == 1
