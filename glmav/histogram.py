"""A bounded quantile estimator: a fixed-bin histogram with log-spaced bins.

Memory is fixed by the range and the resolution, whatever the number of samples: ``add`` is
O(1), ``quantile`` O(bins). With ``bins_per_decade`` b, every bin spans a factor 10^(1/b), and a
quantile is reported at the geometric centre of the bins that hold the order statistics numpy's
default (linear) ``percentile`` interpolates between, so for samples inside [lo, hi) it is within
a relative ``rel_tol`` = 10^(1/(2 b)) - 1 of numpy's (b = 100: 1.16 %). Samples below ``lo`` (or
<= 0) count in the first bin, samples at or above ``hi`` in the last; the exact minimum and
maximum are kept (quantiles 0 and 1, and the clip of any other), as are the count and the sum.

A hot loop adds its samples a block at a time (:meth:`LogHistogram.add_many`, vectorised: a
per-step ``add`` costs a lockstep step ~2-3 us, a list append and a block ~0.1 us).
"""

from __future__ import annotations

import math

import numpy as np


class LogHistogram:
    """Counts of positive samples in log-spaced bins from ``lo`` to ``hi`` (see module doc)."""

    def __init__(self, lo: float, hi: float, bins_per_decade: int = 100):
        if not 0.0 < lo < hi or bins_per_decade < 1:
            raise ValueError("LogHistogram needs 0 < lo < hi and bins_per_decade >= 1")
        self.lo, self.hi, self.bins_per_decade = lo, hi, bins_per_decade
        self._log_lo = math.log10(lo)
        self.bins = math.ceil((math.log10(hi) - self._log_lo) * bins_per_decade)
        self.counts = [0] * self.bins
        self.count = 0
        self.total = 0.0
        self.min = math.inf
        self.max = -math.inf

    @property
    def rel_tol(self) -> float:
        """The relative bound of a quantile's error against the exact one, inside [lo, hi)."""
        return 10.0 ** (0.5 / self.bins_per_decade) - 1.0

    def add(self, x: float) -> None:
        if x > 0.0:
            i = int((math.log10(x) - self._log_lo) * self.bins_per_decade)
            i = 0 if i < 0 else (self.bins - 1 if i >= self.bins else i)
        else:
            i = 0
        self.counts[i] += 1
        self.count += 1
        self.total += x
        if x < self.min:
            self.min = x
        if x > self.max:
            self.max = x

    def add_many(self, values) -> None:
        """:meth:`add` of each of ``values`` (a sequence of floats) at once: the same bins (a
        sample within a unit in the last place of a bin's edge may fall on its other side:
        numpy's log10 is not CPython's), count, minimum and maximum; the sum up to rounding."""
        x = np.asarray(values, dtype=np.float64).ravel()
        if not x.size:
            return
        pos = x > 0.0  # NaN and <= 0: the first bin, as add()
        f = np.zeros(x.size)
        f[pos] = (np.log10(x[pos]) - self._log_lo) * self.bins_per_decade
        i = np.clip(f, 0.0, self.bins - 1).astype(np.int64)  # int() truncates: so does astype
        counts = self.counts
        for b, n in zip(*np.unique(i, return_counts=True), strict=True):
            counts[b] += int(n)
        self.count += int(x.size)
        self.total += float(x.sum())
        real = x[~np.isnan(x)]  # NaN never becomes the minimum or the maximum
        if real.size:
            self.min = min(self.min, float(real.min()))
            self.max = max(self.max, float(real.max()))

    def _centre(self, i: int) -> float:
        return 10.0 ** (self._log_lo + (i + 0.5) / self.bins_per_decade)

    def _value_at_rank(self, rank: int) -> float:
        """The geometric centre of the bin of the ``rank``-th smallest sample (0-based); the
        exact extremes for the first and the last."""
        if rank <= 0:
            return self.min
        if rank >= self.count - 1:
            return self.max
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen > rank:
                return self._centre(i)
        return self.max

    def quantile(self, q: float) -> float:
        """The ``q`` quantile (0..1), as numpy.quantile's linear method would place it; NaN when
        empty."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"quantile: q must be in [0, 1], got {q}")
        if self.count == 0:
            return math.nan
        h = (self.count - 1) * q
        k = math.floor(h)
        a = self._value_at_rank(k)
        b = self._value_at_rank(min(k + 1, self.count - 1))
        v = a + (h - k) * (b - a)
        return min(max(v, self.min), self.max)

    def mean(self) -> float:
        return self.total / self.count if self.count else math.nan
