"""Campaign runs that crash, on both engines, are those runs' failures, never the campaign's.

- Runs flown into the ground (a true vehicle up to 9x the nominal mass: the thrust cannot hold
  it), robust on the batched engine and pid on the scalar one: ``crashed`` rows with "hit the
  ground" reasons, counted as failures (there are no criteria, so only the crash fails them),
  each with a replay directory; the crashed ones are exactly the heaviest ones.
- A batched flight whose step raises or goes non-finite for some runs (a controller that does so
  whenever a run sinks): those runs crash with the reason, the others keep the very rows of the
  unbroken batch.
- The known trigger: a pid flight under a joint model mismatch spins up until its quaternion
  collapses (a ZeroDivisionError out of euler_from_quat once ended the whole campaign).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autopilot.control.batch import BatchController
from autopilot.control.flatness import NotFinite
from autopilot.control.registry import build_batch as registry_build_batch
from experiments.campaign import cli, engine
from experiments.campaign.report import read_table_csv, summarise
from experiments.campaign.runner import Table, run_local
from experiments.campaign.sampling import load_base, run_input
from experiments.campaign.spec import parse_spec
from glmav.frames import DegenerateQuaternion, euler_from_quat

HEAVY = {"campaign": {"controllers": ["robust", "pid"], "scenario": "hover", "samples": 8,
                      "seed": 4, "duration_s": 2.5, "after_s": 0.0},
         "vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.2, "high": 8.0}}}}


def _write(tmp_path, table: dict) -> str:
    from glmav.config import dump_toml

    p = tmp_path / "spec.toml"
    p.write_text(dump_toml(table))
    return str(p)


def test_runs_into_the_ground_are_failures_on_both_engines(tmp_path, capsys, monkeypatch):
    batched = engine.batch_selection
    monkeypatch.setattr(engine, "batch_selection",  # pid on the scalar loop
                        lambda name, v: None if name == "pid" else batched(name, v))
    out = tmp_path / "out"
    assert cli.main([_write(tmp_path, HEAVY), "--out", str(out), "--no-dask", "--worst",
                     "0"]) == 0
    rows = read_table_csv(out / "runs.csv")
    assert len(rows) == 16
    summary = json.loads((out / "summary.json").read_text())
    replays = {d.name for d in (out / "worst").iterdir()}
    for name, eng in (("robust", "batch"), ("pid", "scalar")):
        mine = [r for r in rows if r["controller"] == name]
        assert {r["engine"] for r in mine} == {eng}
        crashed = [r for r in mine if r["crashed"] == "1"]
        flew = [r for r in mine if r["crashed"] == "0"]
        assert crashed and flew, name  # both kinds on each engine
        # no criteria: a run fails only by crashing
        assert all(r["success"] == "0" and r["status"] == "crashed" for r in crashed)
        assert all(r["success"] == "1" and r["status"] == "ok" and r["reason"] == ""
                   for r in flew)
        assert all(r["reason"].startswith("hit the ground at t = ") for r in crashed)
        t = [float(r["reason"].split("t = ")[1].split(" s")[0]) for r in crashed]
        assert all(0.5 < x < 2.5 for x in t)  # falling from 10 m, not at the start
        # the heaviest vehicles are the ones that cannot be held
        assert min(float(r["vehicle.mass_kg"]) for r in crashed) > \
            max(float(r["vehicle.mass_kg"]) for r in flew)
        s = summary[name]
        assert (s["runs"], s["successes"], s["crashed"]) == (8, len(flew), len(crashed))
        assert s["success_rate"] == len(flew) / 8
        assert {f"run{int(r['run']):06d}-{name}" for r in crashed} <= replays
    assert "crashed" in (out / "report.html").read_text()


def test_a_grounded_batch_run_is_grounded_on_the_scalar_loop_too():
    spec = parse_spec(HEAVY, "t.toml")
    table = run_local(spec, Table(spec), chunk_runs=8)
    base = load_base(spec)
    i = int(np.argmax(table.values[0, :, 0]))  # the heaviest run
    assert table.crashed[0, i]
    _, crashed, rec = engine.fly_scalar_one(run_input(spec, base, i)[0], "robust", 2.5)
    assert crashed and np.max(rec.p[:, 2]) >= 0.0


class _SinkingBreaks(BatchController):
    """The paper law's batch, but a run that has sunk 0.1 m below its start breaks: ``how``
    raise (a step that raises) or nan (NaN commands: the state goes non-finite)."""

    how = "raise"

    def update(self, state, meas, ref):
        state, out = super().update(state, meas, ref)
        sunk = np.asarray(meas.p_ned_m[2]) > ref.p[0][2] + 0.1
        if sunk.any():
            if self.how == "raise":
                raise ArithmeticError("the step broke")
            cmd = out.command.copy()
            cmd[:, sunk] = np.nan
            out = out._replace(command=cmd)
        return state, out


@pytest.mark.parametrize("how, reason", [("raise", "raised at t = "),
                                         ("nan", "diverged by t = ")])
def test_a_breaking_batch_run_fails_alone(monkeypatch, how, reason):
    # true masses 1.0-2.0x the nominal: the robust law holds them all, the heavier ones after
    # sinking 0.12-0.2 m (those break), the lighter ones within 0.06 m
    spec = parse_spec({"campaign": {**HEAVY["campaign"], "controllers": ["robust"],
                                    "duration_s": 1.0},
                       "vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.3,
                                                        "high": 1.0}}}}, "t.toml")
    clean = run_local(spec, Table(spec))
    monkeypatch.setattr(_SinkingBreaks, "how", how)
    def build(name, vehicles, gains, rate_hz=None):
        law = registry_build_batch(name, vehicles, gains, rate_hz)
        return _SinkingBreaks(vehicles, gains, rate_hz, name=name) \
            if isinstance(law, BatchController) else law

    monkeypatch.setattr("autopilot.control.registry.build_batch", build)
    broken = run_local(spec, Table(spec))
    bad = broken.crashed[0]
    assert bad.any() and (~bad).any()
    assert broken.engines == {"robust": "batch"}
    for i in np.flatnonzero(bad):
        assert broken.reasons[0, i].startswith(reason), broken.reasons[0, i]
        if how == "raise":
            assert broken.reasons[0, i].endswith("ArithmeticError: the step broke")
    # the runs that did not break fly exactly as in the unbroken batch
    np.testing.assert_array_equal(broken.metrics[0, ~bad], clean.metrics[0, ~bad])
    assert not clean.crashed[0, ~bad].any()
    # the heavy ones sink: those are the ones that broke
    assert table_heavier(broken, bad)
    s = summarise(broken)["robust"]
    assert s["crashed"] == int(bad.sum()) and s["successes"] <= 8 - int(bad.sum())


def table_heavier(table: Table, bad: np.ndarray) -> bool:
    m = table.values[0, :, 0]
    return bool(m[bad].min() > m[~bad].max())


def test_a_zero_quaternion_is_a_named_error_the_engine_classifies():
    with pytest.raises(DegenerateQuaternion, match="zero norm"):
        euler_from_quat((0.0, 0.0, 0.0, 0.0))
    assert euler_from_quat((2.0, 0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    r = engine.crash_reason(DegenerateQuaternion("attitude quaternion of zero norm"), 5.84)
    assert r == "diverged at t = 5.840 s: attitude quaternion of zero norm"
    assert engine.crash_reason(KeyError("x"), 1.0) == "raised at t = 1.000 s: KeyError: 'x'"


MISMATCH = {
    "campaign": {"controllers": ["pid"], "scenario": "scenario2", "samples": 8, "seed": 1,
                 "duration_s": 6.0, "after_s": 2.0},
    "criteria": {"rms_position_error_m": 0.1},
    "vary": {
        "vehicle": {k: {"dist": "uniform", "low": -0.2, "high": 0.2} for k in (
            "mass_kg", "jxx_kg_m2", "jyy_kg_m2", "jzz_kg_m2", "alpha_N_s2_per_rad2",
            "beta_N_s2_per_rad2", "cx_drag", "cy_drag", "cz_drag")}
        | {"rotor_time_constant_s": {"dist": "uniform", "low": 0.002, "high": 0.04,
                                     "mode": "absolute"}},
        "loads": {"force_amplitude_N": {"dist": "uniform", "low": 0.0, "high": 0.4},
                  "moment_amplitude_Nm": {"dist": "uniform", "low": 0.0, "high": 0.02},
                  "phase_rad": {"dist": "uniform", "low": 0.0, "high": 2.0 * math.pi}},
        "noise": {"relative_level": {"dist": "uniform", "low": 0.0, "high": 0.03}},
    },
}


@pytest.mark.slow
def test_the_known_trigger_a_pid_flight_that_diverges(tmp_path):
    """Run 6 of this spec (a joint +-20 % mismatch, 2-40 ms rotor lag, random Eq. 47 loads,
    0-3 % noise) drives the pid law's loop to a non-finite state at 5.84 s: the flatness map
    refuses its NaN wanted acceleration (NotFinite). On the batched engine the compiled kernel
    declines that step and the run is flown on the scalar loop, so its row gives the scalar
    loop's reason, filed as a divergence."""
    spec = parse_spec(MISMATCH, "t.toml")
    base = load_base(spec)
    with pytest.raises(engine.FlightRaised) as exc:
        engine.fly_scalar_one(run_input(spec, base, 6)[0], "pid", 6.0, after_s=2.0)
    assert isinstance(exc.value.exc, NotFinite) and 5.8 < exc.value.t_s < 5.9
    want = engine.crash_reason(exc.value.exc, exc.value.t_s)
    assert want.startswith(f"diverged at t = {exc.value.t_s:.3f} s: NotFinite: flatness: the "
                           "wanted acceleration is not finite")
    out = tmp_path / "out"
    one = {**MISMATCH, "campaign": {**MISMATCH["campaign"], "samples": 7}}
    assert cli.main([_write(tmp_path, one), "--out", str(out), "--no-dask", "--worst",
                     "0"]) == 0
    rows = read_table_csv(out / "runs.csv")
    assert len(rows) == 7 and {r["engine"] for r in rows} == {"batch"}
    r6 = rows[6]
    assert (r6["status"], r6["success"]) == ("crashed", "0")
    assert r6["reason"] == want
    assert all(r["reason"] == "" or r["status"] != "crashed" for r in rows[:6])
    assert (out / "worst" / "run000006-pid" / "scenario.toml").is_file()
    assert (out / "report.html").is_file()
