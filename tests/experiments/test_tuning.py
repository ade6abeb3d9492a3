"""The fair tuning procedure (experiments.tuning) on a model flight with a known answer.

The model flight: settling time T(w_n) = 4.81 / w_n (a critically damped 2nd-order loop's 5 %
settling, 4.74/w_n, is of this form), saturation whenever w_i > 11 rad/s, divergence at
w_i = 20. The procedure must skip w_i = 20 (diverges) and 16, 12.5 (saturate), keep 10 rad/s,
and bisect w_n to T = target within 1 %: w_n = 4.81 / target.
"""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.control import registry
from experiments.tuning import scaled_gains, tune


def _model(name):
    seen = []

    def fly(g):
        if name == "pid":
            wn, wi = 2.0 * g.pos_p_per_s, 0.5 * g.rate_p_per_s
        elif name == "se3":
            wn, wi = g.kv_per_s / 2.0, g.kw_per_s / 2.0
        else:
            wn, wi = g.k2_per_s / 2.0, g.krate_per_s / 2.0
        seen.append((wn, wi))
        if wi >= 20.0:
            raise ZeroDivisionError("diverged")
        return {"settling_time_5pct_s": 4.81 / wn, "saturation_fraction": float(wi > 11.0),
                "rms_position_error_m": 0.01}

    return fly, seen


@pytest.mark.parametrize("name", registry.RECONSTRUCTIONS)
def test_procedure_finds_the_fastest_unsaturated_inner_loop_and_the_target(name):
    fly, seen = _model(name)
    target = 3.40
    gains, trials = tune(name, target, fly)
    kept = trials[-1]
    assert kept.wi == 10.0 and kept.saturation == 0.0
    assert kept.settling_s == pytest.approx(target, rel=0.01)
    assert_allclose(kept.wn, 4.81 / target, rtol=0.01)
    assert {t.wi for t in trials} == {20.0, 16.0, 12.5, 10.0}
    assert math.isinf([t for t in trials if t.wi == 20.0][0].settling_s)
    assert gains == scaled_gains(name, registry.load_preset(name), kept.wn, kept.wi)


def test_scaled_gains_maps_bandwidths_to_gains():
    g = scaled_gains("leso", registry.load_preset("leso"), 2.0, 10.0)
    assert (g.k1_per_s2, g.k2_per_s, g.katt_per_s2, g.krate_per_s) == (4.0, 4.0, 100.0, 20.0)
    assert (g.wo_pos_rad_s, g.wo_rate_rad_s) == (10.0, 40.0)
    p = scaled_gains("pid", registry.load_preset("pid"), 2.0, 10.0)
    assert (p.pos_p_per_s, p.vel_p_per_s, p.vel_i_per_s2) == (1.0, 4.0, 1.0)
    assert (p.att_p_per_s, p.rate_p_per_s, p.rate_i_per_s2) == (5.0, 20.0, 25.0)
    s = scaled_gains("se3", registry.load_preset("se3"), 2.0, 10.0)
    assert (s.kx_per_s2, s.kv_per_s, s.kr_per_s2, s.kw_per_s) == (4.0, 4.0, 100.0, 20.0)
    assert (s.kr_yaw_per_s2, s.kw_yaw_per_s) == (25.0, 10.0)
    with pytest.raises(ValueError, match="not tuned by this procedure"):
        scaled_gains("robust", registry.load_preset("robust"), 1.0, 1.0)


def test_no_candidate_meets_the_target_is_an_error():
    def fly(g):
        return {"settling_time_5pct_s": 3.4, "saturation_fraction": 0.5,
                "rms_position_error_m": 0.01}

    with pytest.raises(RuntimeError, match="without saturation"):
        tune("ftdo", 3.4, fly)
