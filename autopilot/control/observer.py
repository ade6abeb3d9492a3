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

    def step(self, xhat: tuple[float, ...], y: tuple[float, ...], chi: tuple[float, ...]
             ) -> tuple[float, ...]:
        """One control period: x+ = Ad x + Bd (y, chi), per axis, plain floats."""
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
