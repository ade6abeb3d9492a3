"""State that stays bounded over long runs and many clients (issue 18): the streamed truth log,
the latency histogram, the UDP telemetry peer table."""

from __future__ import annotations

import numpy as np
import pytest

from glmav.histogram import LogHistogram
from glmav.params import load_vehicle
from sitl.runtime import SimCore
from sitl.scenario import load_scenario
from sitl.truth import TRUTH_DTYPE, TruthWriter, read_truth

# --- truth stream ------------------------------------------------------------------------------


def _simulate(writer: TruthWriter | None, steps: int) -> np.ndarray:
    """``steps`` steps of the circle scenario with a varying command; the rows kept in memory
    (the reference) and, when given, streamed to ``writer``."""
    core = SimCore(load_scenario("circle"), load_vehicle())
    ref = np.zeros(steps, dtype=TRUTH_DTYPE)
    hover = core.u
    for k in range(steps):
        core.u = hover._replace(delta_cx_rad=0.02 * np.sin(k * 1e-2))
        ref[k] = (core.t_s, core.x, core.u, float(core.on_ground))
        if writer is not None:
            writer.append(core.t_s, core.x, core.u, core.on_ground)
            assert len(writer._rows) < writer.chunk_rows  # never more than one chunk in memory
        core.step()
    return ref


def test_truth_stream_reads_back_equal_to_what_was_simulated(tmp_path):
    path = tmp_path / "truth.npy"
    w = TruthWriter(path, chunk_rows=700).open()
    ref = _simulate(w, 2500)  # 3 full chunks and a partial one
    w.close()
    got = read_truth(path)
    assert got.dtype == TRUTH_DTYPE and got.shape == (2500,)
    for name in TRUTH_DTYPE.names:
        np.testing.assert_array_equal(got[name], ref[name])  # bit for bit
    np.testing.assert_array_equal(np.load(path)["x"], ref["x"])  # plain numpy reads it too
    assert np.ptp(got["u"][:, 2]) > 0.03  # the rows differ: the command really varied


def test_truth_stream_is_readable_after_each_chunk_without_close(tmp_path):
    """A killed simulator leaves every complete chunk readable (the header counts them)."""
    path = tmp_path / "truth.npy"
    w = TruthWriter(path, chunk_rows=500).open()
    ref = _simulate(w, 1250)
    got = read_truth(path, mmap=False)  # not closed: the last 250 rows are still in memory
    assert got.shape == (1000,)
    np.testing.assert_array_equal(got["x"], ref["x"][:1000])
    w.close()
    assert read_truth(path).shape == (1250,)


def test_truth_log_must_be_npy_and_other_files_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"\.npy"):
        TruthWriter(tmp_path / "truth.npz")
    other = tmp_path / "other.npy"
    np.save(other, np.zeros((3, 21)))
    with pytest.raises(ValueError, match="not a truth log"):
        read_truth(other)


# --- latency histogram ---------------------------------------------------------------------------


@pytest.mark.parametrize("q", [0.01, 0.5, 0.9, 0.99, 0.999])
def test_histogram_quantiles_match_numpy_within_half_a_bin(q):
    """Lognormal latencies (median 100 us, a tail to ~ms) plus a few 5 ms outliers: every
    quantile within the stated relative bound 10^(1/(2 b)) - 1 (1.16 % at 100 bins a decade)."""
    rng = np.random.default_rng(18)
    x = np.concatenate([rng.lognormal(np.log(100e-6), 0.6, 200_000), np.full(300, 5e-3)])
    h = LogHistogram(1e-6, 10.0, bins_per_decade=100)
    for v in x:
        h.add(float(v))
    assert h.rel_tol == pytest.approx(10 ** 0.005 - 1)
    np.testing.assert_allclose(h.quantile(q), np.quantile(x, q), rtol=h.rel_tol * (1 + 1e-9))
    assert h.count == x.size and len(h.counts) == 700  # 7 decades: fixed size
    np.testing.assert_allclose(h.mean(), x.mean(), rtol=1e-12)


def test_histogram_known_answers_and_range_clipping():
    h = LogHistogram(1e-6, 1e-2, bins_per_decade=50)
    assert np.isnan(h.quantile(0.5))
    for k in range(1, 1001):  # 1 .. 1000 us: median 500.5 us, p99 990.01 us
        h.add(k * 1e-6)
    np.testing.assert_allclose(h.quantile(0.5), 500.5e-6, rtol=h.rel_tol)
    np.testing.assert_allclose(h.quantile(0.99), 990.01e-6, rtol=h.rel_tol)
    assert h.quantile(0.0) == 1e-6 and h.quantile(1.0) == 1000e-6  # exact min and max
    h.add(1.0)  # above the range: counted in the last bin, max kept exactly
    assert h.quantile(1.0) == 1.0 and h.count == 1001
    with pytest.raises(ValueError):
        h.quantile(1.5)
