"""The sweep: its figure at success rates of exactly 1.0 and 0.0 (a Wilson bound rounding past
the rate once made matplotlib refuse the error bars and the sweep end without sweep.png or a
report), and the shipped load-amplitude sweep, on a tiny version, finding its failure point.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from experiments.campaign import cli
from experiments.campaign.report import read_table_csv, sweep_figure, wilson_interval
from experiments.campaign.spec import load_spec
from tests.procs import ROOT

SPECS = ROOT / "experiments" / "campaign" / "specs"


@pytest.mark.parametrize("n", [1, 3, 10, 12, 100, 128, 256, 1000])
def test_wilson_bounds_contain_the_rate_at_0_and_1(n):
    for s in (0, n):
        lo, hi = wilson_interval(s, n)
        assert 0.0 <= lo <= s / n <= hi <= 1.0
    z2 = 1.959963984540054 ** 2
    np.testing.assert_allclose(wilson_interval(n, n)[0], n / (n + z2), rtol=1e-12)
    np.testing.assert_allclose(wilson_interval(0, n)[1], z2 / (n + z2), rtol=1e-12)


def test_sweep_figure_at_rates_of_exactly_1_and_0(tmp_path):
    # 10 / 10 has a centre + half width of 0.9999999999999999 in floating point
    rates = {"a": [(1.0, *wilson_interval(10, 10)), (0.0, *wilson_interval(0, 10))],
             "b": [(1.0, *wilson_interval(12, 12)), (0.5, *wilson_interval(6, 12))]}
    p = sweep_figure([1.0, 2.0], rates, "loads.force_amplitude_N", 0.9, tmp_path / "s.png")
    assert p.stat().st_size > 1000


def test_shipped_sweep_specs_parse():
    for name in ("dryden_sweep.toml", "load_sweep.toml", "quick.toml", "large.toml"):
        spec = load_spec(SPECS / name)
        assert spec.samples >= 128
    large = load_spec(SPECS / "large.toml")
    assert (large.samples, large.duration_s, large.controllers) == (100_000, 10.0, ("robust",))
    s = load_spec(SPECS / "load_sweep.toml")
    assert s.sweep.variable == "loads.force_amplitude_N" and s.sweep.min_success == 0.9


@pytest.mark.slow
def test_the_load_sweep_finds_its_failure_point(tmp_path):
    """8 runs a level instead of 128: robust holds 5 cm up to 4x the load amplitude and falls
    below 90 % at 8x, the paper law's published gains fail throughout; the sweep stops at the
    first level where both are below the bound and writes sweep.png and the report."""
    out = tmp_path / "out"
    assert cli.main([str(SPECS / "load_sweep.toml"), "--out", str(out), "--no-dask",
                     "--sweep", "--samples", "8", "--worst", "1"]) == 0
    rows = read_table_csv(out / "sweep.csv")
    rate = {(float(r["intensity"]), r["controller"]): float(r["success_rate"]) for r in rows}
    levels = sorted({k[0] for k in rate})
    assert levels == [1.0, 2.0, 4.0, 8.0]  # stopped inside the swept range
    assert [rate[(s, "robust")] for s in levels[:3]] == [1.0, 1.0, 1.0]
    assert rate[(8.0, "robust")] < 0.9
    assert all(rate[(s, "paper")] < 0.9 for s in levels)
    for r in rows:
        lo, hi = float(r["wilson95_low"]), float(r["wilson95_high"])
        assert lo <= float(r["success_rate"]) <= hi
    assert (out / "sweep.png").stat().st_size > 1000
    assert "sweep.png" in (out / "report.html").read_text()
    spec = dataclasses.replace(load_spec(SPECS / "load_sweep.toml"), samples=8)
    assert len(read_table_csv(out / "runs.csv")) == 2 * spec.samples


def test_a_run_with_gusts_writes_and_reads_its_replay(tmp_path):
    """The Dryden sweep's base has [[wind.gusts]]: its worst runs' replays once failed to write
    (a gust table left as a dataclass), after all six levels had flown."""
    from experiments.campaign.replay import read_replay, write_replay
    from experiments.campaign.sampling import load_base, run_input

    spec = load_spec(SPECS / "dryden_sweep.toml")
    run, _ = run_input(spec, load_base(spec), 3)
    assert run.scenario.wind.gusts
    back = read_replay(write_replay(tmp_path / "r", run, "robust"))
    named = {"name": back.scenario.name, "description": back.scenario.description}
    assert back.scenario == dataclasses.replace(run.scenario, **named)
    assert (back.vehicle_true, back.vehicle_nominal) == (run.vehicle_true, run.vehicle_nominal)
