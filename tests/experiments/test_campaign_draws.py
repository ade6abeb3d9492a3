"""Campaign draws against their distributions: bounds and moments over thousands of run indices
for each distribution (uniform, normal, fixed) and each mode (relative, absolute, offset), on
scalar and vector keys, through ``run_input`` (the values the flights get).

Tolerances are statistical: with N draws the sample mean lies within 5 standard errors
(sigma / sqrt(N)) of its expectation and the sample standard deviation within 5 of its own
(sigma / sqrt(2 N) for a normal, sigma sqrt((9/5 - 1) / 4N) for a uniform: excess kurtosis -6/5);
a false alarm is ~1e-6 per check. A uniform over half its range, or a normal with 3x its std,
misses by tens of standard errors (checked by mutation of ``sampling._draw``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.campaign.sampling import load_base, run_input
from experiments.campaign.spec import parse_spec

N = 4000


def _values(vary: dict, n: int = N) -> tuple[dict[str, np.ndarray], object, list]:
    spec = parse_spec({"campaign": {"controllers": ["robust"], "scenario": "scenario2",
                                    "samples": n, "seed": 11}, "vary": vary}, "draws.toml")
    base = load_base(spec)
    runs, vals = [], {}
    for i in range(n):
        run, v = run_input(spec, base, i)
        runs.append(run)
        for k, x in v.items():
            vals.setdefault(k, []).append(x)
    return {k: np.asarray(x, dtype=float) for k, x in vals.items()}, base, runs


def _check_uniform(x: np.ndarray, lo: float, hi: float) -> None:
    w = hi - lo
    assert x.min() >= lo and x.max() <= hi
    # the whole range is covered: N draws leave a gap of w / N on average at each end
    assert x.min() < lo + 0.005 * w and x.max() > hi - 0.005 * w
    sd = w / math.sqrt(12.0)
    assert abs(x.mean() - 0.5 * (lo + hi)) < 5.0 * sd / math.sqrt(x.size)
    assert abs(x.std() - sd) < 5.0 * sd * math.sqrt(0.8 / (4.0 * x.size))


def _check_normal(x: np.ndarray, mean: float, std: float) -> None:
    assert abs(x.mean() - mean) < 5.0 * std / math.sqrt(x.size)
    assert abs(x.std() - std) < 5.0 * std / math.sqrt(2.0 * x.size)
    # the tails: 4000 draws of a normal reach beyond 2.5 std (P = 1.2 %) but not beyond 5.5
    z = np.abs(x - mean) / std
    assert z.max() < 5.5 and 0.006 < np.mean(z > 2.5) < 0.02


@pytest.fixture(scope="module")
def drawn():
    vary = {
        "vehicle": {  # relative (the default for vehicle keys): value = base (1 + d)
            "mass_kg": {"dist": "uniform", "low": -0.2, "high": 0.1},
            "jxx_kg_m2": {"dist": "normal", "mean": 0.05, "std": 0.04},
            "cx_drag": {"dist": "fixed", "value": -0.3},
            # absolute: value = d
            "rotor_time_constant_s": {"dist": "uniform", "low": 0.002, "high": 0.04,
                                      "mode": "absolute"},
            "cy_drag": {"dist": "normal", "mean": 0.3, "std": 0.02, "mode": "absolute"},
        },
        "initial": {  # offset: value = base + d, per component
            "position_ned_m": {"dist": "normal", "mean": [0.0, 1.0, -2.0],
                               "std": [0.5, 0.1, 0.0], "mode": "offset"},
            "euler_rad": {"dist": "uniform", "low": [-0.1, 0.0, -0.3],
                          "high": [0.1, 0.2, 0.3], "mode": "offset"},
        },
        "loads": {  # absolute (the default elsewhere)
            "phase_rad": {"dist": "uniform", "low": 0.0, "high": 6.0},
            "force_amplitude_N": {"dist": "normal", "mean": [0.1, 0.2, 0.3],
                                  "std": [0.01, 0.02, 0.05]},
            "omega_rad_s": {"dist": "fixed", "value": 0.7},
            "moment_amplitude_Nm": {"dist": "uniform", "low": [0.0, 0.0, 0.0],
                                    "high": [1e-3, 2e-3, 3e-3], "mode": "relative"},
        },
        "noise": {"relative_level": {"dist": "uniform", "low": 0.0, "high": 0.03}},
    }
    return _values(vary)


def test_relative_uniform_normal_fixed(drawn):
    v, base, runs = drawn
    vt = base.vehicle_true
    _check_uniform(v["vehicle.mass_kg"] / vt.mass_kg - 1.0, -0.2, 0.1)
    _check_normal(v["vehicle.jxx_kg_m2"] / vt.jxx_kg_m2 - 1.0, 0.05, 0.04)
    np.testing.assert_allclose(v["vehicle.cx_drag"], vt.cx_drag * 0.7, rtol=1e-15)
    # the flights get exactly these values, the nominal vehicle is untouched
    assert [r.vehicle_true.mass_kg for r in runs] == list(v["vehicle.mass_kg"])
    assert all(r.vehicle_nominal == base.vehicle_nominal for r in runs)


def test_absolute_uniform_normal_fixed(drawn):
    v, base, runs = drawn
    _check_uniform(v["vehicle.rotor_time_constant_s"], 0.002, 0.04)
    _check_normal(v["vehicle.cy_drag"], 0.3, 0.02)
    _check_uniform(v["loads.phase_rad"], 0.0, 6.0)
    _check_normal(v["loads.force_amplitude_N"][:, 0], 0.1, 0.01)
    _check_normal(v["loads.force_amplitude_N"][:, 1], 0.2, 0.02)
    _check_normal(v["loads.force_amplitude_N"][:, 2], 0.3, 0.05)
    assert np.all(v["loads.omega_rad_s"] == 0.7)
    _check_uniform(v["noise.relative_level"], 0.0, 0.03)
    assert [r.scenario.loads.phase_rad for r in runs] == list(v["loads.phase_rad"])


def test_offset_vectors_per_component(drawn):
    v, base, runs = drawn
    p0 = np.asarray(base.scenario.initial.position_ned_m)
    d = v["initial.position_ned_m"] - p0
    _check_normal(d[:, 0], 0.0, 0.5)
    _check_normal(d[:, 1], 1.0, 0.1)
    np.testing.assert_allclose(d[:, 2], -2.0, atol=1e-12)  # std 0: the mean exactly
    e = v["initial.euler_rad"] - np.asarray(base.scenario.initial.euler_rad)
    for i, (lo, hi) in enumerate(((-0.1, 0.1), (0.0, 0.2), (-0.3, 0.3))):
        _check_uniform(e[:, i], lo, hi)
    # components drawn independently: no correlation between them
    assert abs(np.corrcoef(e[:, 0], e[:, 2])[0, 1]) < 5.0 / math.sqrt(N)


def test_relative_on_a_base_of_zero_amplitude_stays_zero_and_sine_base_scales(drawn):
    v, base, _ = drawn
    b = np.asarray(base.scenario.loads.moment_amplitude_Nm)
    m = v["loads.moment_amplitude_Nm"]
    for i, hi in enumerate((1e-3, 2e-3, 3e-3)):
        _check_uniform(m[:, i] / b[i] - 1.0, 0.0, hi)


def test_the_draws_of_one_run_do_not_depend_on_the_campaign_size():
    """Run i's values are a function of (seed, i, spec) alone: 50 or 80 samples, the same."""
    vary = {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.2, "high": 0.2}}}
    a, _, _ = _values(vary, 50)
    b, _, _ = _values(vary, 80)
    np.testing.assert_array_equal(a["vehicle.mass_kg"], b["vehicle.mass_kg"][:50])


@pytest.mark.parametrize("dist, params", [("uniform", {"low": -0.2, "high": 0.3}),
                                          ("normal", {"mean": 0.1, "std": 0.05}),
                                          ("value", {"value": 0.7})])
def test_a_scalar_draw_is_the_broadcast_draw_bit_for_bit(dist, params):
    """The scalar fast path of sampling._draw gives, over 5 000 run generators, the bits of
    the (1,)-array path it skips, and leaves each generator at the same place."""
    from experiments.campaign.sampling import _draw, _draw_broadcast, run_rng
    from experiments.campaign.spec import Variable

    v = Variable("vehicle", "mass_kg", dist, params, "relative")
    for i in range(5000):
        r1, r2 = run_rng(11, i), run_rng(11, i)
        a, b = _draw(v, r1), _draw_broadcast(v, r2)
        assert type(a) is float and np.float64(a).tobytes() == np.float64(b).tobytes(), i
        assert r1.random() == r2.random()
