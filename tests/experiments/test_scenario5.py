"""glmav-paper scenario5 / --controller: metrics with known answers, outputs, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from autopilot.server import main as autopilot_main
from experiments.closed_loop import FlightRecord
from experiments.paper import main as paper_main
from experiments.scenario5 import effort_metrics, label, markdown_table
from experiments.scenario5 import main as s5_main
from sitl.vehicle import load_true_vehicle

VT = load_true_vehicle()


def _record(command: np.ndarray, dt: float = 1e-3) -> FlightRecord:
    n = command.shape[0]
    z3, z1 = np.zeros((n, 3)), np.zeros(n)
    return FlightRecord(t=np.arange(n) * dt, x=np.zeros((n, 15)), eta=z3, p_d=z3, psi_d=z1,
                        command=command, t_z=z1, tau=z3, saturated=z1, singular=z1,
                        phase=np.full(n, 3), mode=np.full(n, -1))


def test_effort_is_zero_at_hover_and_analytic_for_a_constant_deflection():
    w1, w2 = VT.hover_omegas()
    n = 20001
    hover = np.tile([w1, w2, 0.0, 0.0], (n, 1))
    m = effort_metrics(_record(hover), VT)
    assert m == {"control_effort": 0.0, "chatter_delta_rad": 0.0}
    # delta_cx held at delta_max / 2: effort = (delta_max / 2) / (2 delta_max) = 1/4
    held = hover.copy()
    held[:, 2] = VT.delta_max_rad / 2.0
    assert_allclose(effort_metrics(_record(held), VT)["control_effort"], 0.25, rtol=1e-12)
    # a +-a square wave on delta_cy: every step changes it by 2a
    sq = hover.copy()
    a = 1e-3
    sq[:, 3] = a * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    assert_allclose(effort_metrics(_record(sq), VT)["chatter_delta_rad"], 2 * a, rtol=1e-12)


def test_tables_mark_the_reconstructions():
    assert label("leso") == "leso (reconstruction)" and label("robust") == "robust (paper law)"
    m = {"rms_position_error_m": 0.01, "settling_time_5pct_s": math.nan,
         "saturation_fraction": 0.5, "max_tilt_rad": math.pi / 6}
    table = markdown_table({"pid": m})
    row = table.splitlines()[2]
    assert row.startswith("| pid (reconstruction) | 0.0100 |")
    assert "| never |" in row and "| 50.00 |" in row and "| 30.0 |" in row


def test_scenario5_writes_figures_metrics_and_tables(tmp_path, capsys):
    out = tmp_path / "s5"
    rc = s5_main(["--out", str(out), "--controllers", "robust,ftdo", "--scenarios",
                  "scenario2", "--duration", "2"])
    assert rc == 0
    for f in ("fig8_paths3d.png", "fig9_topview.png", "error_norms.png"):
        assert (out / f).stat().st_size > 10_000
    data = json.loads((out / "metrics.json").read_text())
    assert data["reconstructions"] == ["ftdo"] and data["main_scenario"] == "scenario2"
    m = data["scenarios"]["scenario2"]["ftdo"]
    assert m["controller"] == "ftdo" and m["reconstruction"] is True
    assert m["duration_s"] == pytest.approx(2.0)
    md = (out / "scenario5.md").read_text()
    assert "ftdo (reconstruction)" in md and "robust (paper law)" in md
    assert "ftdo (reconstruction)" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["--controllers", "nope"], ["--scenarios", "nope"],
                                  ["--duration", "-1"], ["--controllers", ""]])
def test_scenario5_bad_input_exits_2(argv, tmp_path, capsys):
    assert s5_main(["--out", str(tmp_path), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("glmav-paper scenario5: ") and err.count("\n") == 1


def test_paper_runner_flies_a_named_controller(tmp_path, capsys):
    assert paper_main(["scenario1", "--controller", "pid", "--duration", "1",
                       "--out", str(tmp_path)]) == 0
    assert "scenario1 / pid" in capsys.readouterr().out
    assert (tmp_path / "metrics.json").is_file()


@pytest.mark.parametrize("main", [paper_main, autopilot_main])
def test_unknown_controller_or_preset_exits_2(main, tmp_path, capsys):
    # any name may be a law of one's own (module:Class): an unknown one is the registry's
    # one-line error, exit 2
    assert main(["scenario1", "--controller", "nope"] if main is paper_main
                else ["--controller", "nope"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("k1_per_s2 = 1.0\n")  # incomplete leso preset
    args = (["scenario1", "--controller", "leso", "--preset", str(bad)] if main is paper_main
            else ["--controller", "leso", "--preset", str(bad), "--no-gcs"])
    assert main(args) == 2
    assert "bad.toml" in capsys.readouterr().err
