"""tracking_metrics against signals with known answers."""

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gcs_tools.logs.metrics import settling_time, tracking_metrics, wrap_angle, write_metrics_json

DT = 0.01


def _flight(duration=30.0, offset=(0.0, 0.0, 0.0)):
    t = np.arange(0.0, duration + DT / 2, DT)
    p_d = np.column_stack([np.sin(0.2 * t), 0.5 * t, -10.0 - 0.1 * t])
    p = p_d + np.asarray(offset)
    zeros = np.zeros_like(t)
    return t, p, p_d, zeros, zeros, np.zeros((t.size, 3))


@pytest.mark.parametrize("offset", [(0.03, 0.0, 0.0), (0.0, -0.03, 0.0), (0.01, 0.02, -0.02)])
def test_constant_offset(offset):
    t, p, p_d, psi, psi_d, eta = _flight(offset=offset)
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None)
    norm = math.sqrt(sum(c * c for c in offset))
    assert_allclose(m["rms_position_error_m"], norm, rtol=1e-12)
    assert_allclose(m["max_position_error_m"], norm, rtol=1e-12)
    for k, ax in enumerate("xyz"):
        assert_allclose(m[f"rms_error_{ax}_m"], abs(offset[k]), atol=1e-12)
        assert_allclose(m[f"max_error_{ax}_m"], abs(offset[k]), atol=1e-12)
    # constant error: never enters the 5 % band of its own initial value
    assert math.isnan(m["settling_time_5pct_s"])
    assert math.isnan(m["saturation_fraction"])
    assert_allclose(m["duration_s"], 30.0, atol=1e-9)
    assert m["window_samples"] == np.count_nonzero(t >= 10.0)


@pytest.mark.parametrize("tau,e0", [(0.5, 1.0), (1.5, 2.0), (2.0, 0.3)])
def test_exponential_settling(tau, e0):
    t, p, p_d, psi, psi_d, eta = _flight()
    p[:, 1] += e0 * np.exp(-t / tau)
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None)
    # |e| = e0 exp(-t/tau) <= 0.05 e0  <=>  t >= tau ln 20; linear interpolation error
    # between samples is below (DT^2 / 8) * max curvature relative -> well under 1e-3 s here
    assert_allclose(m["settling_time_5pct_s"], tau * math.log(20.0), atol=2e-3)


def test_settling_uses_largest_commanded_step():
    # zero initial error, a 2 m step in x_d at t = 5 s followed by a first-order response
    t, p, p_d, psi, psi_d, eta = _flight()
    step = np.where(t >= 5.0, 2.0, 0.0)
    p_d[:, 0] += step
    tau = 0.8
    p[:, 0] += step * (1.0 - np.exp(-(t - 5.0) / tau))
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None)
    assert_allclose(m["settling_time_5pct_s"], 5.0 + tau * math.log(20.0), atol=2e-3)


@pytest.mark.parametrize("err", [0.05, -0.2, 3.0])
def test_yaw_error_is_wrapped(err):
    t, p, p_d, _, _, eta = _flight()
    psi_d = wrap_angle(0.7 * t)  # crosses +-pi many times
    psi = wrap_angle(psi_d + err)
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None)
    assert_allclose(m["rms_yaw_error_rad"], abs(err), atol=1e-9)
    assert_allclose(m["max_yaw_error_rad"], abs(err), atol=1e-9)


@pytest.mark.parametrize("phi,theta", [(0.0, 0.0), (0.3, 0.0), (0.1, -0.25), (-0.4, 0.4)])
def test_max_tilt(phi, theta):
    t, p, p_d, psi, psi_d, eta = _flight()
    eta[:, 0] = phi * np.sin(t) ** 2  # peaks are reached at t = pi/2 + k pi (within a sample)
    eta[:, 1] = theta * np.sin(t) ** 2
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None)
    assert_allclose(m["max_tilt_rad"], math.acos(math.cos(phi) * math.cos(theta)), atol=1e-4)


@pytest.mark.parametrize("frac", [0.0, 0.25, 0.5])
def test_saturation_fraction(frac):
    t, p, p_d, psi, psi_d, eta = _flight()
    sat = (np.arange(t.size) < round(frac * t.size)).astype(float)
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, sat)
    assert_allclose(m["saturation_fraction"], round(frac * t.size) / t.size, rtol=1e-12)


def test_window_after_s_excludes_transient():
    t, p, p_d, psi, psi_d, eta = _flight()
    p[:, 0] += np.where(t < 10.0, 5.0, 0.02)
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None, after_s=10.0)
    assert_allclose(m["rms_position_error_m"], 0.02, rtol=1e-12)
    m0 = tracking_metrics(t, p, p_d, psi, psi_d, eta, None, after_s=0.0)
    assert_allclose(m0["max_position_error_m"], 5.0, rtol=1e-12)


def test_empty_window_is_nan_and_limits():
    t, p, p_d, psi, psi_d, eta = _flight(duration=5.0, offset=(0.1, 0, 0))
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None, after_s=10.0,
                         limits={"rms_position_error_m": 1.0, "max_tilt_rad": 0.5})
    assert math.isnan(m["rms_position_error_m"]) and m["window_samples"] == 0
    assert m["limits_ok"] is False and m["limit_violations"] == ["rms_position_error_m"]
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None, after_s=1.0,
                         limits={"rms_position_error_m": 0.2})
    assert m["limits_ok"] is True and m["limit_violations"] == []
    with pytest.raises(ValueError, match="unknown metric"):
        tracking_metrics(t, p, p_d, psi, psi_d, eta, None, limits={"nope": 1.0})


@pytest.mark.parametrize("idx,expected", [(0, "^p: expected 3000 samples, got 3001"),
                                          (1, "^p: expected 3001 samples, got 3000"),
                                          (3, "^psi: expected 3001 samples, got 3000"),
                                          (5, r"^eta: expected 3001 samples")])
def test_shape_errors(idx, expected):
    args = list(_flight())
    args[idx] = args[idx][:-1]
    with pytest.raises(ValueError, match=expected):
        tracking_metrics(*args, None)


def test_settling_time_edge_cases():
    t = np.arange(5.0)
    assert settling_time(t, [0.1, 0.1, 0.1, 0.1, 0.1], 0.2) == 0.0
    assert math.isnan(settling_time(t, [0.1, 0.1, 0.1, 0.1, 0.3], 0.2))
    assert_allclose(settling_time(t, [1.0, 0.6, 0.3, 0.1, 0.0], 0.2), 2.5)  # 0.3 -> 0.1 at 2.5


def test_wrap_angle_matches_frames_convention():
    from glmav.frames import wrap_pi

    a = np.linspace(-10.0, 10.0, 2001).tolist() + [math.pi, -math.pi, 3 * math.pi]
    assert_allclose(wrap_angle(a), [wrap_pi(x) for x in a], atol=1e-12)


def test_metrics_json_nan_is_null(tmp_path):
    t, p, p_d, psi, psi_d, eta = _flight(offset=(0.03, 0, 0))
    m = tracking_metrics(t, p, p_d, psi, psi_d, eta, None)
    path = write_metrics_json(tmp_path / "metrics.json", m, preset="robust", scenario="s2")
    d = json.loads(path.read_text())
    assert d["settling_time_5pct_s"] is None and d["saturation_fraction"] is None
    assert d["preset"] == "robust" and d["scenario"] == "s2"
    assert_allclose(d["rms_position_error_m"], 0.03, rtol=1e-12)
