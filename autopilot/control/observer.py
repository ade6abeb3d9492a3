"""High-gain observer Eq. 38 (paper) and its extended form (robust preset), discretized exactly.

Per axis the observer is driven by the measured delta_p1 = v - p_d' and the known snap chi
(Eq. 37); with the paper's gains (h1, h2, h3) it estimates (delta_p2, delta_p3):

    d/dt dhat1 = dhat2 + h1 (delta_p1 - dhat1)
    d/dt dhat2 = dhat3 + h2 (delta_p1 - dhat1)          (Eq. 38)
    d/dt dhat3 = chi   + h3 (delta_p1 - dhat1)

Its error obeys e' = A e + B Phi_p (Eq. 40-41); A is Hurwitz iff h1 h2 > h3 (ERRATA 7). The
extended observer (h4 > 0) adds the lumped disturbance as a 4th, constant-modelled state:
dhat3' = chi + Phi_hat + h3 e, Phi_hat' = h4 e (Hurwitz iff h1 h2 h3 > h3^2 + h1^2 h4). The
same class, with one chain state, is the yaw disturbance observer of the robust preset.

Discretization: inputs (delta_p1, chi) are held over one control period (they are sampled by the
controller), so the zero-order-hold discretization x+ = Ad x + Bd (y, chi) is exact for them;
Ad = expm(A_o dt), precomputed once (scipy) and applied with plain floats.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def observer_matrix_eq41(gains: tuple[float, ...], axes: int = 3) -> np.ndarray:
    """A of Eq. 41 (error dynamics of Eq. 38/39): kron of the per-axis companion matrix and I.

    ``gains`` = (h1, h2, h3) for the paper's observer, (h1, h2, h3, h4) for the extended one.
    ``axes`` = 3 gives the paper's 9x9 matrix (state order e1, e2, e3, each a 3-vector);
    ``axes`` = 1 the per-axis n x n matrix.
    """
    n = len(gains)
    a = np.zeros((n, n))
    a[:, 0] = -np.asarray(gains, dtype=float)
    a[np.arange(n - 1), np.arange(1, n)] = 1.0
    return np.kron(a, np.eye(axes))


def observer_eigenvalues(gains: tuple[float, ...]) -> np.ndarray:
    """Roots of s^n + h1 s^(n-1) + ... + hn, the eigenvalues of Eq. 41's A, sorted by real part."""
    ev = np.linalg.eigvals(observer_matrix_eq41(gains, axes=1))
    return ev[np.argsort(ev.real)]


def observer_derivative_eq38(xhat: tuple[float, ...], y: float, chi: float,
                             gains: tuple[float, ...], chi_row: int = 2) -> tuple[float, ...]:
    """Right-hand side of Eq. 38 for one axis (extended by a constant state when len(gains) > 3).

    ``chi`` drives row ``chi_row`` (the last chain state); a state after it (the disturbance
    estimate) adds to that row too.
    """
    e = y - xhat[0]
    n = len(gains)
    out = []
    for i in range(n):
        nxt = xhat[i + 1] if i + 1 < n else 0.0
        out.append(nxt + gains[i] * e + (chi if i == chi_row else 0.0))
    return tuple(out)


class ZohObserver:
    """Discrete (zero-order-hold exact) form of Eq. 38 for ``axes`` independent axes.

    State layout: a flat tuple, axis-major ``(x_0[0..n-1], x_1[0..n-1], ...)``.
    """

    def __init__(self, gains: tuple[float, ...], dt: float, chi_row: int = 2,
                 axes: int = 3) -> None:
        self.gains = tuple(float(g) for g in gains)
        self.n = n = len(self.gains)
        if not 0 <= chi_row < n:
            raise ValueError("chi_row outside the observer state")
        self.chi_row = chi_row
        self.axes = axes
        self.dt = dt
        a = observer_matrix_eq41(self.gains, axes=1)
        b = np.zeros((n, 2))
        b[:, 0] = self.gains
        b[chi_row, 1] = 1.0
        m = np.zeros((n + 2, n + 2))
        m[:n, :n] = a
        m[:n, n:] = b
        em = scipy.linalg.expm(m * dt)
        self.ad = em[:n, :n].copy()
        self.bd = em[:n, n:].copy()
        self._ad = tuple(tuple(float(v) for v in row) for row in self.ad)
        self._bd = tuple((float(r[0]), float(r[1])) for r in self.bd)
        # the coefficients flat, row by row (bd[r][0], bd[r][1], ad[r][0..n-1]), for the
        # written-out steps of n = 2, 3, 4 (the presets' observers)
        self._k = tuple(v for r in range(n) for v in (*self._bd[r], *self._ad[r]))
        self._unrolled = {2: self._step2, 3: self._step3, 4: self._step4}.get(n)

    def step(self, xhat: tuple[float, ...], y: tuple[float, ...], chi: tuple[float, ...]
             ) -> tuple[float, ...]:
        """One control period: x+ = Ad x + Bd (y, chi), per axis, plain floats. Each row is
        summed as bd0 y + bd1 chi + ad0 x0 + ad1 x1 + ..., left to right (the written-out
        steps below keep that order, so they give the same floats)."""
        if self._unrolled is not None:
            return self._unrolled(xhat, y, chi)
        n, ad, bd = self.n, self._ad, self._bd
        out: list[float] = []
        for i in range(self.axes):
            xi = xhat[i * n:(i + 1) * n]
            yi, ci = y[i], chi[i]
            for r in range(n):
                row = ad[r]
                acc = bd[r][0] * yi + bd[r][1] * ci
                for c in range(n):
                    acc += row[c] * xi[c]
                out.append(acc)
        return tuple(out)

    def _step2(self, xhat, y, chi) -> tuple[float, ...]:
        b00, b01, a00, a01, b10, b11, a10, a11 = self._k
        out: list[float] = []
        for i in range(self.axes):
            x0, x1 = xhat[2 * i:2 * i + 2]
            yi, ci = y[i], chi[i]
            out += (b00 * yi + b01 * ci + a00 * x0 + a01 * x1,
                    b10 * yi + b11 * ci + a10 * x0 + a11 * x1)
        return tuple(out)

    def _step3(self, xhat, y, chi) -> tuple[float, ...]:
        (b00, b01, a00, a01, a02, b10, b11, a10, a11, a12,
         b20, b21, a20, a21, a22) = self._k
        out: list[float] = []
        for i in range(self.axes):
            x0, x1, x2 = xhat[3 * i:3 * i + 3]
            yi, ci = y[i], chi[i]
            out += (b00 * yi + b01 * ci + a00 * x0 + a01 * x1 + a02 * x2,
                    b10 * yi + b11 * ci + a10 * x0 + a11 * x1 + a12 * x2,
                    b20 * yi + b21 * ci + a20 * x0 + a21 * x1 + a22 * x2)
        return tuple(out)

    def _step4(self, xhat, y, chi) -> tuple[float, ...]:
        (b00, b01, a00, a01, a02, a03, b10, b11, a10, a11, a12, a13,
         b20, b21, a20, a21, a22, a23, b30, b31, a30, a31, a32, a33) = self._k
        out: list[float] = []
        for i in range(self.axes):
            x0, x1, x2, x3 = xhat[4 * i:4 * i + 4]
            yi, ci = y[i], chi[i]
            out += (b00 * yi + b01 * ci + a00 * x0 + a01 * x1 + a02 * x2 + a03 * x3,
                    b10 * yi + b11 * ci + a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3,
                    b20 * yi + b21 * ci + a20 * x0 + a21 * x1 + a22 * x2 + a23 * x3,
                    b30 * yi + b31 * ci + a30 * x0 + a31 * x1 + a32 * x2 + a33 * x3)
        return tuple(out)
