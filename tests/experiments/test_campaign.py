"""glmav-campaign: spec checking, sampling, determinism (chunks, workers, a killed worker),
the scalar fallback, replays, the Wilson interval, the CLI and Ctrl-C.

Dask clusters here are LocalClusters with the scheduler on port 0 (a free port) and no
dashboard; flights are short (0.3 s) so that the tests stay fast; the flights' equality with the
scalar loop is tests/twins/test_batch_equality.py's job.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import time

import numpy as np
import pytest

from experiments.campaign import cli, engine, runner
from experiments.campaign.replay import read_replay
from experiments.campaign.report import read_table_csv, summarise, wilson_interval
from experiments.campaign.runner import Table, run_dask, run_local
from experiments.campaign.sampling import draw, load_base, run_input
from experiments.campaign.spec import SpecError, load_spec, parse_spec

SPEC = {
    "campaign": {"controllers": ["paper", "robust"], "scenario": "scenario2", "samples": 12,
                 "seed": 5, "duration_s": 0.3, "after_s": 0.1, "chunk_runs": 4},
    # the runs start 1.7 m off the reference: over 0.3 s their RMS errors spread over
    # 1.69-1.74 m, and this bound splits them (paper 8/12 succeed, robust 3/12), so that a
    # success count that ignores the criterion fails test_reference_criterion_discriminates
    "criteria": {"rms_position_error_m": 1.705},
    "vary": {
        "vehicle": {"mass_kg": {"dist": "uniform", "low": -0.2, "high": 0.2},
                    "rotor_time_constant_s": {"dist": "uniform", "low": 0.002, "high": 0.02,
                                              "mode": "absolute"}},
        "initial": {"euler_rad": {"dist": "normal", "mean": 0.0, "std": [0.05, 0.05, 0.0],
                                  "mode": "offset"}},
        "loads": {"phase_rad": {"dist": "uniform", "low": 0.0, "high": 6.0}},
        "noise": {"relative_level": {"dist": "uniform", "low": 0.0, "high": 0.03}},
    },
    "sweep": {"variable": "vehicle.mass_kg", "intensities": [0.5, 1.0, 4.0],
              "min_success": 0.5},
}


def _spec(**campaign):
    t = {k: (dict(v) if isinstance(v, dict) else v) for k, v in SPEC.items()}
    t["campaign"] = {**SPEC["campaign"], **campaign}
    return parse_spec(t, "test.toml")


def _tables_equal(a: Table, b: Table) -> None:
    assert a.done.all() and b.done.all()
    np.testing.assert_array_equal(a.seeds, b.seeds)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.metrics, b.metrics)
    np.testing.assert_array_equal(a.crashed, b.crashed)


# --- spec ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("patch, where", [
    ({"campaign": {"samplez": 3}}, "campaign.samplez"),
    ({"vary": {"vehicle": {"mass": {"dist": "fixed", "value": 0.0}}}}, "vary.vehicle.mass"),
    ({"vary": {"vehicle": {"mass_kg": {"dist": "lognormal"}}}}, "vary.vehicle.mass_kg.dist"),
    ({"vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": 1.0}}}},
     "vary.vehicle.mass_kg.high"),
    ({"vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": 1.0, "high": 0.0}}}},
     "vary.vehicle.mass_kg.high"),
    ({"vary": {"loads": {"phase_rad": {"dist": "fixed", "value": [1.0, 2.0, 3.0]}}}},
     "vary.loads.phase_rad.value"),
    ({"vary": {"weather": {}}}, "vary.weather"),
    ({"criteria": {"rms_err": 1.0}}, "criteria.rms_err"),
    ({"campaign": {"controllers": ["paper", "nope"]}}, "campaign.controllers"),
    ({"campaign": {"samples": 0}}, "campaign.samples"),
    ({"sweep": {"variable": "wind.speed_m_s", "intensities": [1.0]}}, "sweep.variable"),
    ({"sweep": {"variable": "vehicle.mass_kg", "intensities": [2.0, 1.0]}},
     "sweep.intensities"),
])
def test_bad_spec_names_the_key(patch, where):
    t = {k: dict(v) for k, v in SPEC.items()}
    for sec, val in patch.items():
        if sec == "vary":
            t["vary"] = {**t["vary"], **val}
        else:
            t[sec] = {**t[sec], **val}
    with pytest.raises(SpecError) as exc:
        parse_spec(t, "test.toml")
    assert str(exc.value).startswith(where + ":"), str(exc.value)


def test_sampled_key_the_base_lacks_is_an_error():
    t = {k: dict(v) for k, v in SPEC.items()}
    t["vary"] = {"wind": {"speed_m_s": {"dist": "uniform", "low": 1.0, "high": 2.0}}}
    t.pop("sweep")
    spec = parse_spec(t, "t.toml")
    with pytest.raises(SpecError, match=r"^vary\.wind\.speed_m_s: .*kind 'none'"):
        run_input(spec, load_base(spec), 0)


def test_cli_bad_spec_one_line_exit_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text('[campaign]\ncontrollers = ["robust"]\nscenario = "scenario2"\nsamples = 2\n'
                 'seed = 1\n[vary.vehicle]\nmass_kg = { dist = "uniform", low = 0.1 }\n')
    assert cli.main([str(p), "--out", str(tmp_path / "o"), "--no-dask"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["glmav-campaign: vary.vehicle.mass_kg.high: missing (required by dist "
                   "'uniform')"]


# --- sampling -----------------------------------------------------------------------------------


def test_run_draws_depend_on_seed_and_index_only():
    spec = _spec()
    s3, v3 = draw(spec, 3)
    assert draw(spec, 3) == (s3, v3)
    assert draw(dataclasses.replace(spec, samples=1000), 3) == (s3, v3)
    assert draw(spec, 4) != (s3, v3)
    assert draw(_spec(seed=6), 3) != (s3, v3)
    base = load_base(spec)
    run, vals = run_input(spec, base, 3)
    assert run.scenario.seed == s3
    np.testing.assert_allclose(run.vehicle_true.mass_kg,
                               base.vehicle_true.mass_kg * (1.0 + v3["vehicle.mass_kg"]))
    assert run.vehicle_nominal == base.vehicle_nominal  # the autopilot keeps its file
    assert run.scenario.loads.phase_rad == v3["loads.phase_rad"]
    e = run.scenario.initial.euler_rad
    assert e[2] == 0.0 and e[0] == v3["initial.euler_rad"][0]


def test_wilson_interval_known_values():
    np.testing.assert_allclose(wilson_interval(5, 10), (0.236593, 0.763407), atol=1e-6)
    z2 = 1.959963984540054 ** 2  # all or none: the bounds are n / (n + z^2), z^2 / (n + z^2)
    np.testing.assert_allclose(wilson_interval(0, 10), (0.0, z2 / (10 + z2)), rtol=1e-12)
    np.testing.assert_allclose(wilson_interval(10, 10), (10 / (10 + z2), 1.0), rtol=1e-12)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


# --- determinism and faults ------------------------------------------------------------------


@pytest.fixture(scope="module")
def reference_table():
    spec = _spec()
    return run_local(spec, Table(spec))


def test_table_independent_of_chunk_size(reference_table):
    spec = _spec()
    for chunk in (1, 5, 12):
        _tables_equal(run_local(spec, Table(spec), chunk_runs=chunk), reference_table)


def test_chunks_flown_at_once_give_the_same_table(reference_table):
    """run_local with jobs > 1 (chunks on threads of the process, kernels without the GIL)
    fills the table run by run as in order: the same values, metrics and flags."""
    spec = _spec()
    for jobs, threads in ((2, 1), (3, None)):
        seen: list[int] = []
        table = run_local(spec, Table(spec), chunk_runs=4, jobs=jobs, threads=threads,
                          on_chunk=lambda r, seen=seen: seen.extend(r.indices.tolist()))
        _tables_equal(table, reference_table)
        assert sorted(seen) == sorted(list(range(table.n)) * len(spec.controllers))


def test_chunks_flown_at_once_propagate_a_failure_with_the_rows_so_far(monkeypatch):
    """A chunk that raises ends run_local with its exception; every other chunk that finished
    (the one in flight beside it included) is in the table, the failed one is not."""
    spec = _spec()
    first = spec.controllers[0]
    assert len(spec.controllers) == 2
    real = runner.run_chunk

    def chunk(spec_, idx, c, intensity=None):
        if 0 in idx and c == first:
            raise RuntimeError("worker lost")
        return real(spec_, idx, c, intensity)

    monkeypatch.setattr(runner, "run_chunk", chunk)
    table, seen = Table(spec), []
    with pytest.raises(RuntimeError, match="worker lost"):
        run_local(spec, table, chunk_runs=4, jobs=2,
                  on_chunk=lambda r: seen.append((r.controller, r.indices.tolist())))
    assert not table.done[0, :4].any()
    # the other controller's first chunk started with it (two threads): it finished and is kept
    assert table.done[1, :4].all() and (spec.controllers[1], [0, 1, 2, 3]) in seen
    assert int(table.done.sum()) == sum(len(i) for _, i in seen)


@pytest.mark.slow
@pytest.mark.processes  # Dask worker processes
def test_dask_one_and_two_workers_give_the_same_table(reference_table):
    spec = _spec()
    for n_workers, chunk in ((1, 3), (2, 5)):
        client = runner.local_client(n_workers)
        try:
            table = run_dask(spec, Table(spec), client, chunk_runs=chunk)
        finally:
            runner.close_client(client)
        _tables_equal(table, reference_table)


@pytest.mark.slow
@pytest.mark.processes  # Dask worker processes
def test_killed_worker_mid_campaign_table_complete_and_equal(reference_table):
    spec = _spec()
    client = runner.local_client(2)
    killed = []
    try:
        pids = client.run(os.getpid)

        def kill_one(_result):
            if killed:
                return
            busy = [w for w, tasks in client.processing().items() if tasks]
            if busy:
                os.kill(pids[busy[0]], signal.SIGKILL)
                killed.append(busy[0])

        table = run_dask(spec, Table(spec), client, chunk_runs=2, on_chunk=kill_one)
    finally:
        runner.close_client(client)
    assert killed, "no worker was busy when the first chunk finished"
    _tables_equal(table, reference_table)


def test_scalar_fallback_same_rows(monkeypatch, reference_table):
    spec = _spec(samples=3)
    monkeypatch.setattr(engine, "batch_selection", lambda name, vehicle: None)
    table = run_local(spec, Table(spec))
    assert set(table.engines.values()) == {"scalar"}
    np.testing.assert_array_equal(table.values, reference_table.values[:, :3])
    np.testing.assert_allclose(table.metrics, reference_table.metrics[:, :3], rtol=1e-9,
                               atol=1e-12)


# --- outputs, replay, CLI -----------------------------------------------------------------------


def test_reference_criterion_discriminates(reference_table):
    ok = reference_table.success()
    assert not reference_table.crashed.any()
    for c in range(2):
        rms = reference_table.metric(c, "rms_position_error_m")
        np.testing.assert_array_equal(ok[c], rms <= 1.705)
        assert 0 < ok[c].sum() < 12  # some runs fail, some succeed
    assert ok.sum(axis=1).tolist() == [8, 3]
    for c, i in zip(*np.nonzero(~ok), strict=True):
        assert reference_table.failed_criteria(c, i) == ["rms_position_error_m"]
        assert reference_table.status(c, i) == "failed"


def test_summary_counts(reference_table):
    s = summarise(reference_table)
    ok = reference_table.success()
    for c, name in enumerate(reference_table.controllers):
        assert s[name]["runs"] == 12 and s[name]["successes"] == int(ok[c].sum())
        v = reference_table.metric(c, "rms_position_error_m")
        np.testing.assert_allclose(s[name]["metrics"]["rms_position_error_m"]["p95"],
                                   np.percentile(v, 95))


def test_cli_outputs_and_replay_reproduces_the_row(tmp_path, capsys):
    p = tmp_path / "spec.toml"
    p.write_text('[campaign]\ncontrollers = ["robust"]\nscenario = "scenario3"\nsamples = 3\n'
                 'seed = 2\nduration_s = 0.5\nafter_s = 0.2\n[criteria]\n'
                 'rms_position_error_m = 0.02\n[vary.vehicle]\n'
                 'mass_kg = { dist = "uniform", low = -0.1, high = 0.1 }\n'
                 'rotor_time_constant_s = { dist = "fixed", value = 0.01, mode = "absolute" }\n'
                 '[vary.initial]\nposition_ned_m = { dist = "normal", mean = 0.0, std = 0.2, '
                 'mode = "offset" }\n')
    out = tmp_path / "out"
    assert cli.main([str(p), "--out", str(out), "--no-dask", "--worst", "1"]) == 0
    rows = read_table_csv(out / "runs.csv")
    assert len(rows) == 3 and {r["controller"] for r in rows} == {"robust"}
    assert (out / "report.html").read_text().count("<img") >= 14
    (replay,) = sorted((out / "worst").iterdir())
    i = int(replay.name[3:9])
    run = read_replay(replay)
    orig = run_input(load_spec(p), load_base(load_spec(p)), i)[0]
    named = {"name": run.scenario.name, "description": run.scenario.description}
    assert run.scenario == dataclasses.replace(orig.scenario, **named)
    assert (run.plan.start, run.plan.reference, run.plan.home) == \
        (orig.plan.start, orig.plan.reference, orig.plan.home)
    assert (run.vehicle_true, run.vehicle_nominal) == (orig.vehicle_true, orig.vehicle_nominal)
    assert run.scenario.seed == int(rows[i]["seed"])
    m, _, _ = engine.fly_scalar_one(run, "robust", run.scenario.duration_s, after_s=0.2)
    for k in ("rms_position_error_m", "max_tilt_rad", "settling_time_5pct_s"):
        np.testing.assert_allclose(m[k], float(rows[i][k]), rtol=1e-9)
    capsys.readouterr()
    assert cli.main(["--replay", str(replay), "--controller", "robust"]) == 0


_CTRL_C_SPEC = ('[campaign]\ncontrollers = ["robust"]\nscenario = "scenario1"\nsamples = 6\n'
                'seed = 2\nduration_s = 0.2\nafter_s = 0.1\nchunk_runs = 2\n')


def _interrupt_at_chunk(monkeypatch, first_run: int) -> None:
    """Ctrl-C while the chunk that starts at ``first_run`` flies: keyed by the chunk, not
    by the order of calls, which on the pool's threads is the scheduler's."""
    real = runner.run_chunk

    def interrupted(spec, idx, *a, **k):
        if int(idx[0]) == first_run:
            raise KeyboardInterrupt
        return real(spec, idx, *a, **k)

    monkeypatch.setattr(runner, "run_chunk", interrupted)


def test_ctrl_c_keeps_finished_rows(tmp_path, monkeypatch):
    p = tmp_path / "spec.toml"
    p.write_text(_CTRL_C_SPEC)
    _interrupt_at_chunk(monkeypatch, 2)
    out = tmp_path / "out"
    assert cli.main([str(p), "--out", str(out), "--no-dask", "--jobs", "1"]) == 130
    rows = read_table_csv(out / "runs.csv")
    assert [r["run"] for r in rows] == ["0", "1"]


def test_ctrl_c_on_threads_keeps_every_finished_chunk(tmp_path, monkeypatch):
    """Two chunks at once: the pool takes chunks in order, so the first is flying or done when
    the second is interrupted and its rows are kept; the third may or may not have started, and
    is kept whole or not at all; the kept rows are the uninterrupted campaign's."""
    p = tmp_path / "spec.toml"
    p.write_text(_CTRL_C_SPEC)
    full = tmp_path / "full"
    assert cli.main([str(p), "--out", str(full), "--no-dask", "--jobs", "1"]) == 0
    want = {r["run"]: r for r in read_table_csv(full / "runs.csv")}
    _interrupt_at_chunk(monkeypatch, 2)
    out = tmp_path / "out"
    assert cli.main([str(p), "--out", str(out), "--no-dask", "--jobs", "2"]) == 130
    rows = read_table_csv(out / "runs.csv")
    runs = [r["run"] for r in rows]
    assert runs in (["0", "1"], ["0", "1", "4", "5"])
    for r in rows:
        assert r == want[r["run"]]


def test_sweep_stops_when_every_controller_fails(tmp_path):
    p = tmp_path / "spec.toml"
    p.write_text('[campaign]\ncontrollers = ["robust"]\nscenario = "hover"\nsamples = 4\n'
                 'seed = 2\nduration_s = 0.3\nafter_s = 0.0\n[criteria]\n'
                 'max_tilt_rad = 0.05\n[vary.initial]\n'
                 'euler_rad = { dist = "uniform", low = [0.1, 0.0, 0.0], high = [0.1, 0.0, 0.0]'
                 ', mode = "offset" }\n[sweep]\nvariable = "initial.euler_rad"\n'
                 'intensities = [0.1, 0.2, 1.0, 2.0]\nmin_success = 0.5\n')
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert cli.main([str(p), "--out", str(out), "--no-dask", "--sweep"]) == 0
    assert time.perf_counter() - t0 < 120
    rows = read_table_csv(out / "sweep.csv")
    # hovering, the largest tilt is the start's: 0.01 and 0.02 rad pass max_tilt 0.05,
    # 0.1 rad fails: the sweep stops at level 3 of 4
    assert [float(r["intensity"]) for r in rows] == [0.1, 0.2, 1.0]
    assert [float(r["success_rate"]) for r in rows] == [1.0, 1.0, 0.0]
    assert (out / "sweep.png").stat().st_size > 0


@pytest.mark.slow
def test_worst_run_replays_through_glmav_paper(tmp_path):
    """The replay files of a worst run, flown by glmav-paper, give the campaign row's metrics."""
    import json

    from experiments import paper

    p = tmp_path / "spec.toml"
    p.write_text('[campaign]\ncontrollers = ["robust"]\nscenario = "scenario4"\nsamples = 1\n'
                 'seed = 9\nduration_s = 10.3\n[vary.vehicle]\n'
                 'mass_kg = { dist = "uniform", low = -0.1, high = 0.1 }\n'
                 'rotor_time_constant_s = { dist = "fixed", value = 0.01, mode = "absolute" }\n'
                 '[vary.wind]\nspeed_m_s = { dist = "uniform", low = 5.0, high = 15.0 }\n')
    out = tmp_path / "out"
    assert cli.main([str(p), "--out", str(out), "--no-dask", "--worst", "1"]) == 0
    (row,) = read_table_csv(out / "runs.csv")
    (replay,) = (out / "worst").iterdir()
    assert paper.main([str(replay / "scenario.toml"), "--controller", "robust",
                       "--vehicle-true", str(replay / "vehicle_true.toml"),
                       "--vehicle-nominal", str(replay / "vehicle_nominal.toml"),
                       "--out", str(tmp_path / "paper")]) == 0
    m = json.loads((tmp_path / "paper" / "metrics.json").read_text())
    for k in ("rms_position_error_m", "max_position_error_m", "max_tilt_rad",
              "rms_yaw_error_rad", "settling_time_5pct_s"):
        np.testing.assert_allclose(m[k], float(row[k]), rtol=1e-9, err_msg=k)


def test_laws_without_a_batched_form_fly_the_scalar_loop():
    user = "tests.user_law_example:PdLaw"  # a user's law without a compiled kernel
    spec = _spec(controllers=["robust", user], samples=2)
    table = run_local(spec, Table(spec))
    assert table.engines == {"robust": "batch", user: "scalar"}
    base = load_base(spec)
    for i in range(2):
        m, _, _ = engine.fly_scalar_one(run_input(spec, base, i)[0], user, base.duration_s,
                                        after_s=spec.after_s)
        np.testing.assert_array_equal(table.metrics[1, i], [m[k] for k in engine.METRIC_KEYS])


@pytest.mark.slow
@pytest.mark.processes  # Dask worker processes
def test_cli_on_an_existing_scheduler_gives_the_in_process_table(tmp_path):
    from distributed import LocalCluster

    p = tmp_path / "spec.toml"
    p.write_text('[campaign]\ncontrollers = ["robust"]\nscenario = "scenario2"\nsamples = 5\n'
                 'seed = 4\nduration_s = 0.2\nafter_s = 0.1\nchunk_runs = 2\n[vary.vehicle]\n'
                 'mass_kg = { dist = "uniform", low = -0.1, high = 0.1 }\n')
    with LocalCluster(n_workers=1, threads_per_worker=1, scheduler_port=0,
                      dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://")
        assert cli.main([str(p), "--out", str(tmp_path / "a"), "--scheduler",
                         cluster.scheduler_address]) == 0
    assert cli.main([str(p), "--out", str(tmp_path / "b"), "--no-dask"]) == 0
    assert (tmp_path / "a" / "runs.csv").read_text() == (tmp_path / "b" / "runs.csv").read_text()


def test_a_run_drawing_an_unflyable_vehicle_is_a_spec_error(tmp_path, capsys):
    # a rotor lag below dt / 2.5 cannot be integrated at 1 kHz (sitl.model.check_step_size)
    p = tmp_path / "spec.toml"
    p.write_text('[campaign]\ncontrollers = ["robust"]\nscenario = "scenario2"\nsamples = 40\n'
                 'seed = 1\nduration_s = 0.05\nchunk_runs = 10\n[vary.vehicle]\n'
                 'rotor_time_constant_s = { dist = "uniform", low = 0.0, high = 0.004, '
                 'mode = "absolute" }\n')
    assert cli.main([str(p), "--out", str(tmp_path / "o"), "--no-dask"]) == 2
    err = [ln for ln in capsys.readouterr().err.replace("\r", "\n").splitlines()
           if ln.startswith("glmav-campaign:")]
    assert len(err) == 1 and "vary.vehicle: run " in err[0] and "rotor_time_constant_s" in err[0]
