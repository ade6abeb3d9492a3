"""The shipped comparison campaign (experiments/campaign/specs/comparison.toml): it flies every
registered law in the world docs/scenario5.md describes, on common random numbers across laws
and across the two engines."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from autopilot.control import registry
from experiments.campaign import engine
from experiments.campaign.runner import Table, run_local
from experiments.campaign.sampling import load_base, run_input
from experiments.campaign.spec import load_spec

SPEC = Path(__file__).parents[2] / "experiments" / "campaign" / "specs" / "comparison.toml"
MISMATCH = ("mass_kg", "jxx_kg_m2", "jyy_kg_m2", "jzz_kg_m2", "alpha_N_s2_per_rad2",
            "beta_N_s2_per_rad2", "cx_drag", "cy_drag", "cz_drag")


def _variables(spec):
    return {v.name: v for v in spec.variables}


def test_the_spec_describes_the_documented_world():
    spec = load_spec(SPEC)
    assert set(spec.controllers) == set(registry.names())
    vs = _variables(spec)
    for key in MISMATCH:  # the joint +-20 % model mismatch, relative to the base vehicle
        v = vs[f"vehicle.{key}"]
        assert (v.dist, v.mode, v.params) == ("uniform", "relative", {"low": -0.2, "high": 0.2})
    lag = vs["vehicle.rotor_time_constant_s"]
    assert (lag.mode, lag.params) == ("absolute", {"low": 0.002, "high": 0.04})
    noise = vs["noise.relative_level"]
    assert noise.params == {"low": 0.0, "high": 0.03}
    for key in ("force_ned_N", "force_amplitude_N", "moment_frd_Nm", "moment_amplitude_Nm",
                "omega_rad_s", "phase_rad"):
        assert f"loads.{key}" in vs
    base = load_base(spec)
    assert base.scenario.loads.kind == "sine" and base.scenario.wind.kind == "dryden"
    # the criteria discriminate on position, not on the initial step's tilt
    assert spec.criteria["rms_position_error_m"] == 0.05
    assert spec.criteria["max_tilt_rad"] > np.deg2rad(35.0)


def test_every_law_flies_the_same_worlds_on_both_engines():
    spec = dataclasses.replace(load_spec(SPEC), samples=2, duration_s=1.0, after_s=0.5)
    table = run_local(spec, Table(spec))
    assert table.done.all()
    # common random numbers: one world seed and one set of drawn values per run, for every law
    assert (table.seeds == table.seeds[0]).all()
    np.testing.assert_array_equal(table.values,
                                  np.broadcast_to(table.values[0], table.values.shape))
    assert table.engines["robust"] == "batch" and table.engines["indi"] == "batch"
    # ... and the batched engine flies the world the scalar loop flies (to 1e-9)
    base = load_base(spec)
    c = spec.controllers.index("robust")
    for i in range(2):
        m, _, _ = engine.fly_scalar_one(run_input(spec, base, i)[0], "robust", base.duration_s,
                                        after_s=spec.after_s)
        np.testing.assert_allclose(table.metrics[c, i], [m[k] for k in engine.METRIC_KEYS],
                                   rtol=1e-9, atol=1e-12)
