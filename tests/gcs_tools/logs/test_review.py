"""Log review on a synthetic tlog with known errors (written with pymavlink)."""

import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gcs_tools.logs.review import SERIES_COLUMNS, ReviewError, main, review, write_synthetic_log


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("review") / "flight.tlog"
    truth = write_synthetic_log(path, duration_s=40.0, sysids=(1, 2))
    return path, truth


def _expected_settling(truth, rate_hz=50.0):
    # the series starts at the first position sample with a reference before it (t = 1/rate)
    t0 = 1.0 / rate_hz
    e_start = truth["offset_m"][0] + truth["e0_m"] * math.exp(-t0 / truth["tau_s"])
    band = 0.05 * e_start
    return -truth["tau_s"] * math.log((band - truth["offset_m"][0]) / truth["e0_m"]) - t0


def test_known_metrics_one_vehicle(log, tmp_path):
    path, truth = log
    res = review(path, tmp_path, sysid=1, write_json=True, write_csv=True, figures=False)
    m = res.metrics[1]
    assert res.sysids == [1] and res.report.bytes_skipped == 0
    assert_allclose(m["rms_position_error_m"], 0.03, atol=2e-5)  # float32 positions
    assert_allclose(m["rms_error_x_m"], 0.03, atol=2e-5)
    assert_allclose([m["rms_error_y_m"], m["rms_error_z_m"]], 0.0, atol=2e-5)
    assert_allclose(m["rms_yaw_error_rad"], truth["yaw_offset_rad"], atol=1e-6)
    phi, theta = truth["tilt_rad"]
    assert_allclose(m["max_tilt_rad"], math.acos(math.cos(phi) * math.cos(theta)), atol=1e-6)
    sat_share = (truth["sat_window_s"][1] - truth["sat_window_s"][0]) / truth["duration_s"]
    assert_allclose(m["saturation_fraction"], sat_share, atol=3 / m["samples"])
    assert_allclose(m["settling_time_5pct_s"], _expected_settling(truth), atol=2e-3)
    assert_allclose(m["duration_s"], truth["duration_s"] - 0.02, atol=1e-9)  # first 0.02 s cut
    d = json.loads((tmp_path / "metrics.json").read_text())
    assert d["sysid"] == 1 and d["bytes_skipped"] == 0
    assert_allclose(d["rms_position_error_m"], m["rms_position_error_m"], rtol=1e-12)
    table = np.loadtxt(res.csv[1], delimiter=",", skiprows=1)
    header = (tmp_path / "series_sys1.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == SERIES_COLUMNS and table.shape == (m["samples"], len(SERIES_COLUMNS))
    col = {c: table[:, k] for k, c in enumerate(SERIES_COLUMNS)}
    assert_allclose(col["omega1_rad_s"], 225.0) and assert_allclose(col["delta_cy_rad"], -0.02)
    assert_allclose(col["x_m"][col["t_s"] > 10] - col["x_d_m"][col["t_s"] > 10], 0.03, atol=1e-5)


def test_two_vehicles_figures_and_html(log, tmp_path):
    path, truth = log
    res = review(path, tmp_path, write_json=True)
    assert res.sysids == [1, 2]
    assert_allclose(res.metrics[2]["rms_position_error_m"], 0.06, atol=2e-5)  # offset * 2
    assert math.isnan(res.metrics[2]["settling_time_5pct_s"])  # 0.06 > 5 % of 1.06: never
    assert {p.name for p in tmp_path.glob("metrics*.json")} == {"metrics_sys1.json",
                                                                 "metrics_sys2.json"}
    html = res.html.read_text()
    for s in (1, 2):
        assert set(res.figures[s]) == {"states", "inputs", "path3d", "topview", "errors"}
        for p in res.figures[s].values():
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
            assert f"src='{p.name}'" in html
    assert "halfway &lt;there&gt;" in html and "MISSION_ITEM_REACHED seq 3" in html
    assert "No bytes skipped" in html
    events = [e for e in res.events if e[1] == 1 and "STATUSTEXT" in e[2]]
    assert_allclose(events[0][0], truth["duration_s"] / 2 - 0.02, atol=1e-3)


def test_corrupted_log_reports_skipped_bytes(log, tmp_path):
    path, _ = log
    data = bytearray(path.read_bytes())
    data[5000] ^= 0xFF  # inside some frame: that whole record is dropped
    cut = len(data) - 7
    bad = tmp_path / "bad.tlog"
    bad.write_bytes(bytes(data[:cut]))
    res = review(bad, tmp_path / "out", sysid=1, figures=False)
    rep = res.report
    assert rep.skip_events == 2 and rep.truncated_tail_bytes > 0
    assert rep.bytes_skipped == rep.bytes_total - sum(
        8 + len(r) for r in _frames_of(bad))
    assert f"skipped {rep.bytes_skipped} bytes" in res.html.read_text()
    assert_allclose(res.metrics[1]["rms_position_error_m"], 0.03, atol=2e-5)


def _frames_of(path):
    from gcs_tools.logs.tlog import read_tlog

    return [r.frame for r in read_tlog(path)[0]]


def test_bad_inputs(log, tmp_path):
    path, _ = log
    with pytest.raises(ReviewError, match="no such log file"):
        review(tmp_path / "missing.tlog", tmp_path)
    with pytest.raises(ReviewError, match=r"no LOCAL_POSITION_NED from system 9 \(vehicles"):
        review(path, tmp_path, sysid=9)
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(bytes(1000))
    with pytest.raises(ReviewError, match="1000 bytes skipped"):
        review(junk, tmp_path)


def test_main(log, tmp_path, capsys):
    path, _ = log
    assert main([str(path), "-o", str(tmp_path / "o"), "--sysid", "1", "--json", "--csv"]) == 0
    out = capsys.readouterr().out
    assert "system 1: rms position error 0.03 m" in out
    assert (tmp_path / "o" / "metrics.json").exists()
    assert (tmp_path / "o" / "series_sys1.csv").exists()
    assert main([str(tmp_path / "nope.tlog")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such log file" in err


def test_input_limits_either_form(tmp_path):
    from gcs_tools.logs.figures import limit_pairs, plot_inputs
    from glmav.params import load_vehicle

    v = load_vehicle(nominal=True)
    as_map = {"omega1": (v.omega1_min_rad_s, v.omega1_max_rad_s),
              "omega2": (v.omega2_min_rad_s, v.omega2_max_rad_s),
              "delta": (-v.delta_max_rad, v.delta_max_rad)}
    assert limit_pairs(v) == limit_pairs(as_map)
    t = np.linspace(0.0, 1.0, 11)
    for k, lim in enumerate((v, as_map, None)):
        p = plot_inputs(tmp_path / f"i{k}.png", t, t, t, t, t, limits=lim)
        assert p.read_bytes()[:4] == b"\x89PNG"


def test_a_rotated_log_reviews_like_the_whole_log(log, tmp_path):
    """The same flight written in ~64 kB segments (LOG, LOG.1, ...) gives the same records and
    the same metrics as the single file."""
    path, _ = log
    rotated = tmp_path / "rotated.tlog"
    write_synthetic_log(rotated, duration_s=40.0, sysids=(1, 2), rotate_bytes=64_000)
    assert (tmp_path / "rotated.tlog.3").exists()
    whole = review(path, tmp_path / "a", figures=False)
    parts = review(rotated, tmp_path / "b", figures=False)
    assert parts.report.records == whole.report.records
    assert parts.report.bytes_total == whole.report.bytes_total
    assert parts.report.bytes_skipped == 0 and "rotated segments" in parts.report.path
    for s in (1, 2):
        for key, v in whole.metrics[s].items():
            assert parts.metrics[s][key] == pytest.approx(v, nan_ok=True), key
