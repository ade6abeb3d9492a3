"""The per-run metrics of a batched flight, accumulated as it goes: :class:`MetricAccumulator`
computes ``gcs_tools.logs.metrics.tracking_metrics`` (plus ``singular_fraction``) from running
sums, maxima and the last band exit, one sample a step, so that no trajectory is kept; it agrees
with the record-based definition to round-off (``tests/twins/test_batch_equality.py``). Its
compiled loop over the runs, :func:`_accumulate`, is what ``experiments.campaign.engine``'s loop
and the compiled flight of ``experiments.campaign.fused`` call each step.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from gcs_tools.logs.metrics import SETTLING_BAND
from glmav import angle_kernel, jit


def _accumulate(p, k, window, p_d, psi, psi_d, cos_tilt, saturated, singular, max_step, band,
                last_out, e_last, e_next, prev_out, sum_e2, sum_ax2, max_e, max_ax, sum_y2,
                max_y, min_cc, n_sat, n_sing):
    """:meth:`MetricAccumulator.update_reference` for every run (column), its numpy
    operations written per run in their order (np.maximum, np.fmax, np.fmin and np.clip spelt
    out with their NaN rules, np.mod as ``glmav.angle_kernel.mod_two_pi``), so the same bits
    (tests/experiments/test_campaign_metrics.py)."""
    for i in prange(p.shape[1]):
        e0, e1, e2 = p[0, i] - p_d[0], p[1, i] - p_d[1], p[2, i] - p_d[2]
        en = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if k == 0:  # SETTLING_BAND * np.maximum(en, max_step): NaN wins
            band[i] = SETTLING_BAND * (en if (en >= max_step or en != en) else max_step)
        if prev_out[i]:
            e_next[i] = en
        out = not en <= band[i]
        if out:
            last_out[i] = k
            e_last[i] = en
        prev_out[i] = out
        if window:
            sum_e2[i] += en * en
            sum_ax2[0, i] += e0 * e0
            sum_ax2[1, i] += e1 * e1
            sum_ax2[2, i] += e2 * e2
            max_e[i] = np.fmax(max_e[i], en)
            max_ax[0, i] = np.fmax(max_ax[0, i], abs(e0))
            max_ax[1, i] = np.fmax(max_ax[1, i], abs(e1))
            max_ax[2, i] = np.fmax(max_ax[2, i], abs(e2))
            ye = np.pi - angle_kernel.mod_two_pi(np.pi - (psi[i] - psi_d))  # as np.mod
            sum_y2[i] += ye * ye
            max_y[i] = np.fmax(max_y[i], abs(ye))
        c = cos_tilt[i]
        if c < -1.0:  # np.clip: NaN stays NaN
            c = -1.0
        elif c > 1.0:
            c = 1.0
        min_cc[i] = np.fmin(min_cc[i], c)
        n_sat[i] += saturated[i]
        n_sing[i] += singular[i]


_accumulate = jit.batch_loop(_accumulate)


class MetricAccumulator:
    """``tracking_metrics`` of N runs from one sample per step (module doc)."""

    #: the running arrays :func:`_accumulate` updates, in its argument order (the compiled
    #: flight of ``experiments.campaign.fused`` hands a chunk's columns of them)
    ARRAYS = ("band", "last_out", "e_last", "e_next", "prev_out", "sum_e2", "sum_ax2", "max_e",
              "max_ax", "sum_y2", "max_y", "min_cc", "n_sat", "n_sing")

    def __init__(self, n_runs: int, n_steps: int, dt: float, ref_p0: np.ndarray,
                 after_s: float = 10.0) -> None:
        self.n, self.steps, self.dt, self.after_s = n_runs, n_steps, dt, after_s
        self.max_step = float(np.max(np.linalg.norm(np.diff(ref_p0, axis=0), axis=1))) \
            if n_steps > 1 else 0.0
        z = np.zeros
        self.band = z(n_runs)
        self.last_out = np.full(n_runs, -1, dtype=np.int64)
        self.e_last, self.e_next = z(n_runs), z(n_runs)
        self.prev_out = z(n_runs, dtype=bool)
        self.sum_e2, self.sum_ax2 = z(n_runs), z((3, n_runs))
        self.max_e, self.max_ax = np.full(n_runs, -np.inf), z((3, n_runs))
        self.sum_y2, self.max_y = z(n_runs), z(n_runs)
        self.min_cc = np.full(n_runs, np.inf)
        self.n_sat, self.n_sing = z(n_runs), z(n_runs)
        self.n_win = 0

    def update(self, k: int, p: np.ndarray, p_d, psi: np.ndarray, psi_d: float,
               cos_tilt: np.ndarray, saturated: np.ndarray, singular: np.ndarray) -> None:
        """Sample k: true position p (3, N), reference p_d (3,), yaw psi (N,) and psi_d,
        cos(phi) cos(theta) (N,), the allocation's and the guard's flags (N,). One compiled
        loop over the runs (:func:`_accumulate`), the numbers of :meth:`update_reference`."""
        window = k * self.dt >= self.after_s
        if window:
            self.n_win += 1
        _accumulate(np.ascontiguousarray(p), k, window, np.asarray(p_d, dtype=np.float64),
                    np.ascontiguousarray(psi), float(psi_d), np.ascontiguousarray(cos_tilt),
                    saturated, singular, self.max_step,
                    *[getattr(self, a) for a in self.ARRAYS])

    def update_reference(self, k: int, p: np.ndarray, p_d, psi: np.ndarray, psi_d: float,
                         cos_tilt: np.ndarray, saturated: np.ndarray, singular: np.ndarray
                         ) -> None:
        """:meth:`update` in numpy over the runs (the reference of its compiled loop)."""
        e = p - np.asarray(p_d, dtype=float)[:, None]
        en = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        if k == 0:
            self.band = SETTLING_BAND * np.maximum(en, self.max_step)
        self.e_next = np.where(self.prev_out, en, self.e_next)
        out = ~(en <= self.band)
        self.last_out = np.where(out, k, self.last_out)
        self.e_last = np.where(out, en, self.e_last)
        self.prev_out = out
        if k * self.dt >= self.after_s:
            self.n_win += 1
            self.sum_e2 += en * en
            self.sum_ax2 += e * e
            np.fmax(self.max_e, en, out=self.max_e)
            np.fmax(self.max_ax, np.abs(e), out=self.max_ax)
            ye = np.pi - np.mod(np.pi - (psi - psi_d), 2.0 * np.pi)
            self.sum_y2 += ye * ye
            np.fmax(self.max_y, np.abs(ye), out=self.max_y)
        np.fmin(self.min_cc, np.clip(cos_tilt, -1.0, 1.0), out=self.min_cc)
        self.n_sat += saturated
        self.n_sing += singular

    def result(self) -> dict[str, np.ndarray]:
        """Metric name -> (N,) values (``tracking_metrics`` keys plus ``singular_fraction``)."""
        n, dt = self.steps, self.dt
        ts = np.zeros(self.n)
        k = self.last_out
        e0, e1 = self.e_last, self.e_next
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(np.isfinite(e0) & (e0 != e1), (e0 - self.band) / (e0 - e1), 1.0)
        t_k = k * dt
        ts = np.where(k < 0, 0.0, np.where(k == n - 1, np.nan,
                                           t_k + frac * ((k + 1) * dt - t_k)))
        ts = np.where(self.band > 0.0, ts, 0.0)
        w = self.n_win
        nan = np.full(self.n, np.nan)
        out = {"settling_time_5pct_s": ts,
               "rms_position_error_m": np.sqrt(self.sum_e2 / w) if w else nan,
               "max_position_error_m": self.max_e if w else nan}
        for i, ax in enumerate("xyz"):
            out[f"rms_error_{ax}_m"] = np.sqrt(self.sum_ax2[i] / w) if w else nan
            out[f"max_error_{ax}_m"] = self.max_ax[i].copy() if w else nan
        out["rms_yaw_error_rad"] = np.sqrt(self.sum_y2 / w) if w else nan
        out["max_yaw_error_rad"] = self.max_y.copy() if w else nan
        out["max_tilt_rad"] = np.arccos(self.min_cc)
        out["saturation_fraction"] = self.n_sat / n
        out["singular_fraction"] = self.n_sing / n
        return out
