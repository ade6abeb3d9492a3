"""A law of one's own (tests/user_law_example.py: PD + gravity) flies through every entry point a
built-in law does: glmav-paper, scenario 5, glmav-autopilot / glmav-stack (processes) and a
campaign (the scalar loop, the engine column says so); a law that breaks the ControlLaw contract
gets a one-line error naming it, exit 2.

Known answers: the in-process flight of the user law equals a hand-built closed loop of the very
class (1e-12); the process pair's ground truth equals the in-process wire loop (1e-9: lockstep is
exact); the hover is held within the law's own steady error.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from autopilot.control import plugins, registry
from autopilot.control.contract import ContractError, ControlLaw
from autopilot.mavlink.params import ParamSet
from autopilot.navigation.flight_plan import load_flight_plan
from autopilot.vehicle import load_nominal_vehicle
from experiments import paper, scenario5
from experiments.campaign import cli, engine
from experiments.campaign.report import read_table_csv
from experiments.campaign.runner import Table, run_local
from experiments.campaign.sampling import load_base, run_input
from experiments.campaign.spec import SpecError, parse_spec
from experiments.closed_loop import record_metrics, run_closed_loop
from glmav.config import load_dataclass
from sitl.scenario import load_scenario
from tests import user_law_example as ex
from tests.procs import ROOT, Proc, free_instance, free_port

LAW = "tests.user_law_example:PdLaw"
PRESET = ROOT / "tests" / "user_law_example.toml"


# --- the registry's lookup -----------------------------------------------------------------------


def test_module_class_name_builds_the_class_with_its_default_preset():
    sel = registry.select(LAW)
    assert sel.gains == load_dataclass(ex.PdGains, PRESET)
    assert sel.label == "tests.user_law_example-PdLaw"
    law = sel.build(load_nominal_vehicle())
    assert isinstance(law, ControlLaw) and isinstance(law.law, ex.PdLaw)
    assert (law.name, law.rate_hz, law.dt) == (LAW, 1000.0, 1e-3)
    assert registry.preset_file(LAW) == PRESET
    assert not registry.is_builtin(LAW) and registry.is_builtin("pid")
    assert LAW not in registry.names()  # the built-in table is unchanged


def test_preset_file_gives_the_gains(tmp_path):
    p = tmp_path / "soft.toml"
    p.write_text(PRESET.read_text().replace("kp_per_s2 = 2.0", "kp_per_s2 = 0.5"))
    sel = registry.select(LAW, p)
    assert sel.gains.kp_per_s2 == 0.5 and sel.label == "tests.user_law_example-PdLaw-soft"
    p.write_text(PRESET.read_text() + "kq = 1.0\n")
    with pytest.raises(ValueError, match="kq"):
        registry.select(LAW, p)


def test_entry_point_name_resolves(monkeypatch):
    from importlib import metadata

    ep = metadata.EntryPoint("pdlaw", LAW, plugins.ENTRY_POINT_GROUP)

    def eps(group=None):
        return [ep] if group == plugins.ENTRY_POINT_GROUP else []

    monkeypatch.setattr(metadata, "entry_points", eps)
    assert plugins.entry_point_names() == ("pdlaw",)
    law = registry.select("pdlaw").build(load_nominal_vehicle())
    assert law.name == "pdlaw" and isinstance(law.law, ex.PdLaw)


@pytest.mark.parametrize("name, match", [
    ("nope", r"unknown controller 'nope' \(known: paper, robust.*module:Class"),
    ("tests.no_such_module:X", "cannot import 'tests.no_such_module'"),
    ("tests.user_law_example:Nope", "has no 'Nope'"),
    ("tests.user_law_example:Z3", "is not a class"),
    ("tests.user_law_example:PdGains", "breaks the ControlLaw contract: PdGains has no "
                                       "initial_state, update"),
])
def test_bad_names_are_one_clear_error(name, match):
    with pytest.raises(ValueError, match=match):
        registry.select(name)


# --- the contract, at build and at the first update --------------------------------------------


@pytest.mark.parametrize("cls, what", [
    ("BrokenLaw", "update returned command = .*: expected 4 finite floats \\(got 3\\)"),
    ("BrokenNaN", "update returned t_z_N = nan: expected a finite float"),
    ("BrokenRaises", "update raised RuntimeError: the law's own bug"),
])
def test_a_broken_law_is_named_at_its_first_update(cls, what, capsys, tmp_path):
    name = f"tests.user_law_example:{cls}"
    with pytest.raises(ContractError, match=f"controller '{name}' breaks the ControlLaw "
                                            f"contract: {what}"):
        run_closed_loop(load_scenario("hover"), load_flight_plan("hover"),
                        registry.build(name, load_nominal_vehicle()), duration_s=0.01)
    assert paper.main(["hover", "--controller", name, "--duration", "0.01", "--out",
                       str(tmp_path / "never")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("glmav-paper:")]
    assert len(err) == 1 and name in err[0] and "contract" in err[0]


def test_build_checks_rate_and_dt(monkeypatch):
    monkeypatch.setattr(ex.PdLaw, "__init__", _bad_dt_init)
    with pytest.raises(ContractError, match=f"'{LAW}'.*dt must be 1 / rate_hz"):
        registry.build(LAW, load_nominal_vehicle())


def _bad_dt_init(self, vehicle, gains, rate_hz=None):
    self.name, self.rate_hz, self.dt = "x", 1000.0, 0.01


# --- glmav-paper and scenario 5 --------------------------------------------------------------


def _hand_built_flight(duration_s):
    """The closed loop with the class built by hand, not through the registry."""
    vn = load_nominal_vehicle()
    law = ex.PdLaw(vn, load_dataclass(ex.PdGains, PRESET))
    return run_closed_loop(load_scenario("scenario1"), load_flight_plan("scenario1"), law,
                           duration_s=duration_s)


def test_glmav_paper_flies_the_user_law(tmp_path, capsys):
    out = tmp_path / "paper"
    assert paper.main(["scenario1", "--controller", LAW, "--duration", "11", "--out",
                       str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    ref = record_metrics(_hand_built_flight(11.0))
    for k in ("rms_position_error_m", "max_tilt_rad", "settling_time_5pct_s"):
        np.testing.assert_allclose(m[k], ref[k], rtol=1e-12, err_msg=k)
    # a PD with gravity compensation tracks Scenario 1's smooth reference to a few cm
    assert 0.001 < m["rms_position_error_m"] < 0.05


def test_scenario5_adds_the_user_law_to_the_table(tmp_path, capsys):
    out = tmp_path / "s5"
    assert scenario5.main(["--controllers", "robust", "--controller", LAW, "--scenarios",
                           "scenario1", "--duration", "11", "--out", str(out)]) == 0
    md = (out / "scenario5.md").read_text()
    assert f"{LAW} (user law)" in md and "robust (paper law)" in md
    res = json.loads((out / "metrics.json").read_text())["scenarios"]["scenario1"]
    np.testing.assert_allclose(res[LAW]["rms_position_error_m"],
                               record_metrics(_hand_built_flight(11.0))["rms_position_error_m"],
                               rtol=1e-12)
    assert scenario5.main(["--controllers", "robust", "--controller", "nope:X",
                           "--scenarios", "scenario1", "--out", str(out)]) == 2


# --- campaigns --------------------------------------------------------------------------------


def _spec(controllers, samples=3, scenario="scenario2", **vary):
    return parse_spec({"campaign": {"controllers": controllers, "scenario": scenario,
                                    "samples": samples, "seed": 3, "duration_s": 0.4,
                                    "after_s": 0.1},
                       "criteria": {"rms_position_error_m": 0.5},
                       "vary": vary or {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.1,
                                                                "high": 0.1}}}}, "t.toml")


def test_campaign_flies_the_user_law_on_the_scalar_loop(tmp_path):
    spec = _spec(["robust", LAW])
    table = run_local(spec, Table(spec))
    assert table.engines == {"robust": "batch", LAW: "scalar"}
    base = load_base(spec)
    for i in range(3):
        m, _, _ = engine.fly_scalar_one(run_input(spec, base, i)[0], LAW, base.duration_s,
                                        after_s=spec.after_s)
        np.testing.assert_array_equal(table.metrics[1, i], [m[k] for k in engine.METRIC_KEYS])
    p = tmp_path / "spec.toml"
    p.write_text(textwrap.dedent(f"""\
        [campaign]
        controllers = ["{LAW}"]
        scenario = "scenario2"
        samples = 2
        seed = 1
        duration_s = 0.3
        after_s = 0.1
        """))
    assert cli.main([str(p), "--out", str(tmp_path / "o"), "--no-dask", "--worst", "0"]) == 0
    rows = read_table_csv(tmp_path / "o" / "runs.csv")
    assert [(r["controller"], r["engine"]) for r in rows] == [(LAW, "scalar")] * 2
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary[LAW]["engine"] == "scalar"


def test_campaign_spec_names_a_bad_law(tmp_path, capsys):
    with pytest.raises(SpecError, match=r"^campaign.controllers: .*cannot import"):
        _spec(["robust", "nowhere.law:X"])
    p = tmp_path / "spec.toml"
    p.write_text('[campaign]\ncontrollers = ["tests.user_law_example:BrokenNaN"]\n'
                 'scenario = "scenario2"\nsamples = 2\nseed = 1\nduration_s = 0.2\n')
    assert cli.main([str(p), "--out", str(tmp_path / "o"), "--no-dask"]) == 2
    err = [ln for ln in capsys.readouterr().err.replace("\r", "\n").splitlines()
           if ln.startswith("glmav-campaign:")]
    assert len(err) == 1 and "BrokenNaN" in err[0] and "t_z_N = nan" in err[0]


def test_user_law_raising_mid_flight_is_that_runs_crash():
    """Fragile raises once below its reference: with a heavy true vehicle it sinks and raises,
    with a light one it climbs and flies on; the campaign keeps both rows."""
    spec = _spec(["tests.user_law_example:Fragile"], samples=4, scenario="hover",
                 vehicle={"mass_kg": {"dist": "uniform", "low": -0.3, "high": 0.3}})
    table = run_local(spec, Table(spec))
    heavy = table.values[0, :, 0] > load_base(spec).vehicle_true.mass_kg
    assert heavy.any() and (~heavy).any(), table.values
    np.testing.assert_array_equal(table.crashed[0], heavy)
    for i in np.flatnonzero(heavy):
        assert table.reasons[0, i].startswith("diverged at t = ")
        assert table.reasons[0, i].endswith("FloatingPointError: law diverged below its "
                                            "reference")
        assert table.status(0, i) == "crashed"
    assert not table.success()[0, heavy].any()


# --- the autopilot's parameters --------------------------------------------------------------


def test_params_report_a_user_law_and_its_gains():
    from autopilot.commander.config import FlightConfig

    sel = registry.select(LAW)
    ps = ParamSet(sel.gains, FlightConfig(), load_nominal_vehicle(), controller=LAW,
                  rate_hz=1000.0)
    assert ps.value("CTRL_LAW") == -1.0 and ps.value("KP_PER_S2") == 2.0
    assert ps.set("CTRL_LAW", 0.0)[0] is False


# --- the processes ---------------------------------------------------------------------------


@pytest.mark.processes
@pytest.mark.slow
def test_glmav_autopilot_flies_the_user_law(tmp_path):
    port = free_port()
    truth = tmp_path / "truth.npy"
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "1.0", "--port", str(port),
               "--truth-log", str(truth))
    assert sim.wait_for("listening", 20) is not None, sim.text()
    ap = Proc("autopilot.server", "--scenario", "hover", "--controller", LAW, "--sim-port",
              str(port), "--once", "--no-gcs")
    try:
        assert sim.wait(120) == 0, sim.text()
        assert ap.wait(30) == 0, ap.text()
    finally:
        sim.kill()
        ap.kill()
    assert f"controller {LAW} at 1000 Hz" in ap.text()
    t = np.load(truth)
    wire = run_closed_loop(load_scenario("hover"), load_flight_plan("hover"),
                           registry.build(LAW, load_nominal_vehicle()), duration_s=1.0,
                           wire=True)
    assert t["x"].shape[0] == len(wire.t)
    np.testing.assert_allclose(t["x"][:, 0:3], wire.p, atol=1e-9, rtol=0)
    assert np.max(np.abs(wire.p - [0.0, 0.0, -10.0])) < 0.05  # the hover is held


@pytest.mark.processes
@pytest.mark.slow
def test_glmav_stack_flies_the_user_law(tmp_path):
    k = free_instance(range(181, 201))
    assert k is not None, "no free vehicle instance in 181..200"
    run = tmp_path / "run"
    cp = subprocess.run([sys.executable, "-m", "gcs_tools.stack.stack", "up", "--scenario",
                         "hover", "--controller", LAW, "--duration", "2", "--first-instance",
                         str(k), "--truth-log", "--run-dir", str(run)],
                        cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert cp.returncode == 0, cp.stdout + cp.stderr
    assert f"controller {LAW} at 1000 Hz" in (run / "autopilot-0.log").read_text()
    x = np.load(run / "truth-0.npy")["x"]
    assert x.shape[0] > 1500
    assert np.max(np.abs(x[:, 0:3] - [0.0, 0.0, -10.0])) < 0.05
    bad = subprocess.run([sys.executable, "-m", "gcs_tools.stack.stack", "up", "--controller",
                          "tests.user_law_example:Nope"], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "Nope" in bad.stderr


@pytest.mark.processes
@pytest.mark.slow
def test_glmav_autopilot_names_a_broken_law_and_exits_2(tmp_path):
    name = "tests.user_law_example:BrokenNaN"
    port = free_port()
    sim = Proc("sitl.server", "--scenario", "hover", "--duration", "1.0", "--port", str(port))
    assert sim.wait_for("listening", 20) is not None, sim.text()
    ap = Proc("autopilot.server", "--scenario", "hover", "--controller", name, "--sim-port",
              str(port), "--once", "--no-gcs")
    try:
        assert ap.wait(60) == 2, ap.text()
    finally:
        sim.kill()
        ap.kill()
    lines = [ln for ln in ap.text().splitlines() if "breaks the ControlLaw contract" in ln]
    assert len(lines) == 1 and name in lines[0] and "t_z_N = nan" in lines[0], ap.text()
