"""Wind sources: the WindSource contract, IEC Kaimal parameters, spectrum and variance of the
synthesised turbulence, frames of its components, the 1 - cos gust, and Dryden turbulence
(MIL-HDBK-1797 parameters, spectra, synthesised PSD and variance)."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.signal import welch

from sitl.wind import (
    ConstantWind,
    DrydenTurbulence,
    Gust,
    KaimalTurbulence,
    NoWind,
    SumWind,
    WindSource,
    dryden_low_altitude_parameters,
    dryden_psd,
    dryden_series,
    iec_kaimal_parameters,
    kaimal_psd,
    kaimal_series,
    one_minus_cos_gust,
)

V, TI, Z = 20.0, 0.12, 100.0  # paper §4.4


def _kaimal(seed=0, direction=0.0, **kw):
    return KaimalTurbulence(V, TI, Z, direction, np.random.default_rng(seed), **kw)


def _implementations():
    return [
        NoWind(),
        ConstantWind(5.0, 0.3, up_m_s=0.5),
        _kaimal(1, 0.4),
        _kaimal(2, 0.4, frozen_turbulence=False),
        Gust(3.0, 1.0, 2.0, 1.0, elevation_rad=0.2),
        SumWind((ConstantWind(2.0, 0.0), Gust(3.0, 1.0, 2.0, 1.0))),
        SumWind((ConstantWind(2.0, 0.0), NoWind())),
    ]


@pytest.mark.parametrize("source", _implementations(), ids=lambda s: type(s).__name__)
@pytest.mark.parametrize("t", [0.0, 1e-3, 1.9, 39.999, 5e3])
@pytest.mark.parametrize("p", [(0.0, 0.0, -100.0), (12.5, -3.0, -20.0)])
def test_every_source_meets_the_contract(source, t, p):
    assert isinstance(source, WindSource)
    w = source.wind_ned(t, p)
    assert isinstance(w, tuple) and len(w) == 3
    assert all(type(c) is float and math.isfinite(c) for c in w)
    source.wind_ned(t + 0.77, (1.0, 2.0, 3.0))  # no hidden state: other calls change nothing
    assert source.wind_ned(t, p) == w
    assert isinstance(source.steady, bool)
    if source.steady:  # the simulator evaluates it once: any time and place give the same wind
        assert source.wind_ned(t + 0.77, (1.0, 2.0, 3.0)) == w


def test_iec_parameters_match_errata():
    sigma, length = iec_kaimal_parameters(V, TI, Z)
    assert_allclose(sigma, (2.4, 1.92, 1.2), rtol=1e-12)
    assert_allclose(length, (340.2, 113.4, 27.72), rtol=1e-12)


@pytest.mark.parametrize("z,lambda1", [(10.0, 7.0), (60.0, 42.0), (61.0, 42.0), (300.0, 42.0)])
def test_iec_scale_parameter(z, lambda1):
    _, length = iec_kaimal_parameters(10.0, 0.1, z)
    assert_allclose(length, (8.1 * lambda1, 2.7 * lambda1, 0.66 * lambda1), rtol=1e-12)


@pytest.mark.parametrize("k", range(3))
def test_kaimal_psd_integrates_to_variance(k):
    sigma, length = iec_kaimal_parameters(V, TI, Z)
    # substitute f = x^3 to resolve the slow f^(-5/3) tail: integral is analytic sigma^2
    x = np.linspace(0.0, 60.0, 400001)
    integrand = kaimal_psd(x**3, sigma[k], length[k], V) * 3.0 * x**2
    total = np.trapezoid(integrand, x)
    tail = sigma[k] ** 2 * (1.0 + 6.0 * 60.0**3 * length[k] / V) ** (-2.0 / 3.0)  # analytic
    assert_allclose(total + tail, sigma[k] ** 2, rtol=1e-6)


@pytest.mark.parametrize("k", range(3))
def test_series_psd_matches_kaimal_in_inertial_range(k):
    """Welch PSD, 4 seeds averaged, in log bands over 1-10 Hz (f L / V >= 1.4 for every axis)."""
    dt = 0.02
    sigma, length = iec_kaimal_parameters(V, TI, Z)
    psds = []
    for seed in range(4):
        u = kaimal_series(V, TI, Z, np.random.default_rng(seed), 1200.0, dt)[k]
        f, pxx = welch(u, fs=1.0 / dt, nperseg=4096)
        psds.append(pxx)
    pxx = np.mean(psds, axis=0)
    edges = np.geomspace(1.0, 10.0, 7)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        expected = np.mean(kaimal_psd(f[band], sigma[k], length[k], V))
        assert_allclose(np.mean(pxx[band]), expected, rtol=0.10, err_msg=f"band {lo:.2f}-{hi:.2f}")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_series_standard_deviation(seed):
    sigma, _ = iec_kaimal_parameters(V, TI, Z)
    # unscaled: the synthesis itself, truncated to [1/1200 Hz, 25 Hz], within 5 % of sigma
    raw = kaimal_series(V, TI, Z, np.random.default_rng(seed), 1200.0, 0.02, scale_to_sigma=False)
    assert_allclose(raw.std(axis=1), sigma, rtol=0.05)
    assert np.all(raw.std(axis=1) < sigma)  # the truncated record can only lose variance
    # scaled (the default): exactly sigma over one period, zero mean
    uvw = _kaimal(seed).series_uvw
    assert_allclose(uvw.std(axis=1), sigma, rtol=1e-12)
    assert_allclose(uvw.mean(axis=1), 0.0, atol=1e-12)


def test_same_seed_same_series_different_seed_different():
    a, b, c = _kaimal(7).series_uvw, _kaimal(7).series_uvw, _kaimal(8).series_uvw
    assert np.array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1.0  # m/s: independent draws of a 2.4 m/s process
    assert abs(np.corrcoef(a[0], c[0])[0, 1]) < 0.3


@pytest.mark.parametrize("direction", [0.0, math.pi / 2, -2.0, 3.0])
def test_components_map_to_ned_as_documented(direction):
    src = _kaimal(3, direction, frozen_turbulence=False)
    uvw = src.series_uvw
    idx = np.arange(0, uvw.shape[1], 97)
    w = np.array([src.wind_ned(i * src.sample_dt_s, (0.0, 0.0, 0.0)) for i in idx])
    c, s = math.cos(direction), math.sin(direction)
    assert_allclose(w[:, 0] * c + w[:, 1] * s - V, uvw[0, idx], atol=1e-9)  # u along the mean
    assert_allclose(w[:, 0] * s - w[:, 1] * c, uvw[1, idx], atol=1e-9)  # v to the left
    assert_allclose(-w[:, 2], uvw[2, idx], atol=1e-12)  # w positive up = -NED down


def test_mean_wind_over_a_period_is_the_mean_speed_along_direction():
    src = _kaimal(4, 0.9, frozen_turbulence=False)
    n = src.series_uvw.shape[1]
    w = np.array([src.wind_ned(i * src.sample_dt_s, (0.0, 0.0, 0.0)) for i in range(n)])
    assert_allclose(w.mean(axis=0), (V * math.cos(0.9), V * math.sin(0.9), 0.0), atol=1e-9)


@pytest.mark.parametrize("t", [0.013, 17.5, 333.333])
def test_linear_interpolation_and_periodicity(t):
    src = _kaimal(5, 0.2, frozen_turbulence=False)
    dt = src.sample_dt_s
    i = math.floor(t / dt)
    a = t / dt - i
    lo = np.array(src.wind_ned(i * dt, (0, 0, 0)))
    hi = np.array(src.wind_ned((i + 1) * dt, (0, 0, 0)))
    assert_allclose(src.wind_ned(t, (0, 0, 0)), lo + a * (hi - lo), atol=1e-9)
    assert_allclose(src.wind_ned(t + src.period_s, (0, 0, 0)), src.wind_ned(t, (0, 0, 0)),
                    atol=1e-9)
    assert_allclose(src.wind_ned(t - 3 * src.period_s, (0, 0, 0)), src.wind_ned(t, (0, 0, 0)),
                    atol=1e-9)


def test_series_end_wraps_to_its_start():
    src = _kaimal(6, frozen_turbulence=False)
    end = src.period_s
    dt = src.sample_dt_s
    last = np.array(src.wind_ned(end - dt, (0, 0, 0)))
    first = np.array(src.wind_ned(0.0, (0, 0, 0)))
    assert_allclose(src.wind_ned(end - 0.5 * dt, (0, 0, 0)), 0.5 * (last + first), atol=1e-9)


@pytest.mark.parametrize("x_m", [20.0, -35.0])
def test_frozen_turbulence_is_advected_with_the_mean_wind(x_m):
    d = 0.6
    src = _kaimal(7, d)
    p = (x_m * math.cos(d), x_m * math.sin(d), -50.0)
    assert_allclose(src.wind_ned(10.0, p), src.wind_ned(10.0 - x_m / V, (0.0, 0.0, 0.0)),
                    atol=1e-9)
    cross = (-x_m * math.sin(d), x_m * math.cos(d), -50.0)  # across the wind: no delay
    assert_allclose(src.wind_ned(10.0, cross), src.wind_ned(10.0, (0.0, 0.0, 0.0)), atol=1e-9)


@pytest.mark.parametrize("direction,expected", [(0.0, (4.0, 0.0, -1.0)),
                                                (math.pi / 2, (0.0, 4.0, -1.0)),
                                                (math.pi, (-4.0, 0.0, -1.0))])
def test_constant_wind_direction_is_toward(direction, expected):
    assert_allclose(ConstantWind(4.0, direction, up_m_s=1.0).wind_ned(3.0, (0, 0, 0)), expected,
                    atol=1e-15)


@pytest.mark.parametrize("amp,t0,dur", [(5.0, 2.0, 4.0), (-2.0, 0.0, 0.5), (10.0, 30.0, 10.0)])
def test_gust_shape_peak_and_duration(amp, t0, dur):
    assert one_minus_cos_gust(t0 + dur / 2, amp, t0, dur) == pytest.approx(amp, rel=1e-12)
    assert one_minus_cos_gust(t0 + dur / 4, amp, t0, dur) == pytest.approx(amp / 2, rel=1e-12)
    for t in (t0 - 1.0, t0, t0 + dur, t0 + dur + 1.0):
        assert one_minus_cos_gust(t, amp, t0, dur) == 0.0
    ts = np.linspace(t0 - 1.0, t0 + dur + 1.0, 20001)
    g = np.array([one_minus_cos_gust(t, amp, t0, dur) for t in ts])
    nonzero = ts[np.abs(g) > 1e-9 * abs(amp)]
    assert_allclose([nonzero.min(), nonzero.max()], [t0, t0 + dur], atol=2e-3 * dur + 1e-3)
    assert ts[np.argmax(np.abs(g))] == pytest.approx(t0 + dur / 2, abs=1e-3 * dur + 1e-3)


def test_gust_direction_and_elevation():
    g = Gust(2.0, 0.0, 1.0, math.pi / 2, elevation_rad=math.pi / 6)
    assert_allclose(g.wind_ned(0.5, (0, 0, 0)), (0.0, 2.0 * math.cos(math.pi / 6), -1.0),
                    atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 1.5, 2.0, 2.7, 50.0])
def test_sum_is_the_sum_of_its_parts(t):
    parts = (_kaimal(9, 0.3), Gust(3.0, 1.0, 2.0, 1.0), ConstantWind(1.0, 2.0))
    p = (1.0, 2.0, -30.0)
    expected = np.sum([src.wind_ned(t, p) for src in parts], axis=0)
    assert_allclose(SumWind(parts).wind_ned(t, p), expected, atol=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    (dict(mean_speed_m_s=0.0), "mean_speed_m_s"),
    (dict(sample_dt_s=-0.1), "sample_dt_s"),
    (dict(hub_height_m=0.0), "hub_height_m"),
])
def test_kaimal_rejects_bad_parameters(kwargs, match):
    args = dict(mean_speed_m_s=V, intensity=TI, hub_height_m=Z, direction_rad=0.0,
                rng=np.random.default_rng(0))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        KaimalTurbulence(**args)


# --- Dryden (MIL-HDBK-1797 low altitude) ------------------------------------------------------

W20, H_DRYDEN, V_DRYDEN = 15.4, 100.0, 10.0  # moderate turbulence (30 kt), 100 m, 10 m/s mean


def test_dryden_parameters_at_1000_ft():
    # at h = 1000 ft the factor 0.177 + 0.000823 h is 1: sigma_u = sigma_v = sigma_w = 0.1 W20,
    # L_u = h, L_v = L_w = h / 2 (MIL-HDBK-1797's halved lengths)
    s, L = dryden_low_altitude_parameters(20.0, 304.8)
    assert_allclose(s, (2.0, 2.0, 2.0), rtol=1e-12)
    assert_allclose(L, (304.8, 152.4, 152.4), rtol=1e-12)


def test_dryden_rejects_altitudes_outside_the_low_altitude_model():
    with pytest.raises(ValueError, match="altitude_m"):
        dryden_low_altitude_parameters(15.0, 400.0)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_dryden_psd_integrates_to_variance(k):
    from scipy.integrate import quad

    s, L = dryden_low_altitude_parameters(W20, H_DRYDEN)
    total = quad(lambda f: float(dryden_psd(f, s[k], L[k], V_DRYDEN, k)), 0.0, np.inf,
                 limit=400)[0]
    assert_allclose(total, s[k] ** 2, rtol=1e-6)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_dryden_series_psd_matches_the_spectrum(k):
    # unscaled synthesis: the Welch estimate follows the analytic spectrum within 15 % (averaged
    # over log-spaced bands between 0.05 and 5 Hz; 1 h at 50 Hz, 64 s segments)
    s, L = dryden_low_altitude_parameters(W20, H_DRYDEN)
    dt = 0.02
    x = dryden_series(V_DRYDEN, W20, H_DRYDEN, np.random.default_rng(3), 3600.0, dt,
                      scale_to_sigma=False)[k]
    f, pxx = welch(x, fs=1.0 / dt, nperseg=3200)
    for lo in np.geomspace(0.05, 2.5, 6):
        band = (f >= lo) & (f < 2 * lo)
        ratio = np.mean(pxx[band]) / np.mean(dryden_psd(f[band], s[k], L[k], V_DRYDEN, k))
        assert 0.85 < ratio < 1.15, (k, lo, ratio)


@pytest.mark.parametrize("seed", [0, 1])
def test_dryden_series_standard_deviation(seed):
    s, _ = dryden_low_altitude_parameters(W20, H_DRYDEN)
    x = dryden_series(V_DRYDEN, W20, H_DRYDEN, np.random.default_rng(seed), 600.0, 0.02)
    assert_allclose(x.std(axis=1), s, rtol=1e-9)
    assert_allclose(x.mean(axis=1), 0.0, atol=1e-12)


def test_dryden_is_a_wind_source_with_the_mean_wind_toward_direction():
    src = DrydenTurbulence(V_DRYDEN, W20, H_DRYDEN, 0.5, np.random.default_rng(1),
                           series_duration_s=120.0, frozen_turbulence=False)
    assert isinstance(src, WindSource)
    w = np.array([src.wind_ned(t, (0.0, 0.0, -H_DRYDEN)) for t in np.arange(0.0, 120.0, 0.02)])
    assert_allclose(w.mean(axis=0), V_DRYDEN * np.array([math.cos(0.5), math.sin(0.5), 0.0]),
                    atol=1e-9)
    assert src.wind_ned(120.0, (0.0, 0.0, 0.0)) == src.wind_ned(0.0, (0.0, 0.0, 0.0))
