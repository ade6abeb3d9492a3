"""External load sources: the F_ext (inertial NED, N) and M_ext (body FRD, N m) of paper Eq. 1.

Every source satisfies :class:`LoadSource`: ``force_moment(t) -> (F_ned, M_frd)``, a pure function
of simulated time ``t`` (s) returning two 3-tuples of plain floats. The simulator calls it once per
1 ms step, so implementations precompute everything they can and allocate no numpy arrays.
``sine_terms()`` is the source's batched form: its loads as the terms of Eq. 47 (a constant is a
sine of zero amplitude, which gives the same numbers), which :class:`BatchLoads` stacks over the
runs of a campaign (``sitl.batch``) and evaluates for all of them at once.

Loads are deterministic; a source that needs randomness would take a ``numpy.random.Generator`` at
construction (see ``sitl.wind.KaimalTurbulence``), never draw inside ``force_moment``.

Implementations: :class:`NoLoads` (paper §4.1), :class:`ConstantLoads`, :class:`SineLoads`
(paper §4.2, Eq. 47). The paper's Eq. 47 numbers live in ``glmav/scenarios/scenario2.toml``; note
that Eq. 47 gives the moment in mN m, so its bias 1.5 is 1.5e-3 N m in the file.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from glmav import jit

Vec3 = tuple[float, float, float]
_ZERO: Vec3 = (0.0, 0.0, 0.0)


@runtime_checkable
class LoadSource(Protocol):
    """A source of external loads, held constant over one simulator step."""

    #: True when the loads do not depend on time (the simulator evaluates them once)
    steady: bool

    def force_moment(self, t: float) -> tuple[Vec3, Vec3]:
        """(F_ext in inertial NED [N], M_ext in body FRD [N m]) at simulated time ``t`` [s]."""
        ...

    def sine_terms(self) -> SineTerms:
        """The loads as Eq. 47 terms (the batched form: :class:`BatchLoads`); a source that has
        none raises ``NotImplementedError`` with its reason (the campaign flies it scalar)."""
        ...


class SineTerms(NamedTuple):
    """Per axis ``bias + amplitude sin(omega t + phase)`` of F_ext and M_ext (Eq. 47)."""

    force_bias_N: Vec3
    force_amplitude_N: Vec3
    moment_bias_Nm: Vec3
    moment_amplitude_Nm: Vec3
    omega_rad_s: float
    phase_rad: float


def _vec3(v, name: str) -> Vec3:
    if len(v) != 3:
        raise ValueError(f"{name}: expected 3 components, got {len(v)}")
    out = a, b, c = (float(v[0]), float(v[1]), float(v[2]))
    # the three tests written out: a campaign's setup makes a source a run
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        raise ValueError(f"{name}: components must be finite, got {out}")
    return out


def sine_loads_eq47(t: float, force_bias_N: Vec3, force_amplitude_N: Vec3,
                    moment_bias_Nm: Vec3, moment_amplitude_Nm: Vec3, omega_rad_s: float,
                    phase_rad: float = 0.0) -> tuple[Vec3, Vec3]:
    """Paper Eq. 47, per axis ``b + a sin(w t + phase)`` for F_ext (N) and M_ext (N m).

    Eq. 47 uses b = 1 N, a = 0.2 N on every axis of F_ext and b = 1.5 mN m, a = 0.3 mN m on every
    axis of M_ext, w = 0.5 rad/s, no phase. One ``math.sin`` serves all six axes.
    """
    s = math.sin(omega_rad_s * t + phase_rad)
    fb, fa, mb, ma = force_bias_N, force_amplitude_N, moment_bias_Nm, moment_amplitude_Nm
    return (
        (fb[0] + fa[0] * s, fb[1] + fa[1] * s, fb[2] + fa[2] * s),
        (mb[0] + ma[0] * s, mb[1] + ma[1] * s, mb[2] + ma[2] * s),
    )


@dataclass(frozen=True)
class NoLoads:
    """F_ext = M_ext = 0 (paper §4.1, Scenario 1)."""

    steady = True

    def force_moment(self, t: float) -> tuple[Vec3, Vec3]:
        return _ZERO, _ZERO

    def sine_terms(self) -> SineTerms:
        return SineTerms(_ZERO, _ZERO, _ZERO, _ZERO, 0.0, 0.0)


@dataclass(frozen=True)
class ConstantLoads:
    """Constant F_ext (NED, N) and M_ext (FRD, N m)."""

    steady = True
    force_ned_N: Vec3
    moment_frd_Nm: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_ned_N", _vec3(self.force_ned_N, "force_ned_N"))
        object.__setattr__(self, "moment_frd_Nm", _vec3(self.moment_frd_Nm, "moment_frd_Nm"))

    def force_moment(self, t: float) -> tuple[Vec3, Vec3]:
        return self.force_ned_N, self.moment_frd_Nm

    def sine_terms(self) -> SineTerms:
        return SineTerms(self.force_ned_N, _ZERO, self.moment_frd_Nm, _ZERO, 0.0, 0.0)


@dataclass(frozen=True)
class SineLoads:
    """Per-axis ``bias + amplitude * sin(omega t + phase)`` for F_ext and M_ext (paper Eq. 47).

    One angular frequency and phase are shared by all six axes, as in Eq. 47; evaluated by
    :func:`sine_loads_eq47`.
    """

    steady = False
    force_bias_N: Vec3
    force_amplitude_N: Vec3
    moment_bias_Nm: Vec3
    moment_amplitude_Nm: Vec3
    omega_rad_s: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("force_bias_N", "force_amplitude_N", "moment_bias_Nm",
                     "moment_amplitude_Nm"):
            object.__setattr__(self, name, _vec3(getattr(self, name), name))
        for name in ("omega_rad_s", "phase_rad"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
            object.__setattr__(self, name, value)

    def force_moment(self, t: float) -> tuple[Vec3, Vec3]:
        return sine_loads_eq47(t, self.force_bias_N, self.force_amplitude_N, self.moment_bias_Nm,
                               self.moment_amplitude_Nm, self.omega_rad_s, self.phase_rad)

    def sine_terms(self) -> SineTerms:
        return SineTerms(self.force_bias_N, self.force_amplitude_N, self.moment_bias_Nm,
                         self.moment_amplitude_Nm, self.omega_rad_s, self.phase_rad)


class BatchLoads:
    """The loads of N runs at once, from each source's :meth:`LoadSource.sine_terms`:
    :func:`sine_loads_eq47` over arrays (the same expressions)."""

    def __init__(self, sources: Sequence[LoadSource]) -> None:
        terms = [s.sine_terms() for s in sources]

        def col(k: int) -> np.ndarray:
            return np.array([t[k] for t in terms], dtype=float).T.copy()

        self.fb, self.fa, self.mb, self.ma = col(0), col(1), col(2), col(3)
        self.w, self.ph = col(4), col(5)
        #: False when every run's loads are zero (the step then passes none)
        self.active = bool(np.any(self.fb) or np.any(self.fa) or np.any(self.mb)
                           or np.any(self.ma))

    def force_moment(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(F_ext NED (3, N), M_ext FRD (3, N)) at time t: :meth:`force_moment_reference` in
        one compiled loop over the runs (:func:`_sine_loads`, the same bits)."""
        n = self.w.shape[0]
        f, m = np.empty((3, n)), np.empty((3, n))
        _sine_loads(self.w, self.ph, self.fb, self.fa, self.mb, self.ma, float(t), f, m)
        return f, m

    def force_moment_reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`force_moment` in numpy over the arrays (its reference)."""
        s = np.sin(self.w * t + self.ph)
        return self.fb + self.fa * s, self.mb + self.ma * s


def _sine_loads(w, ph, fb, fa, mb, ma, t, f, m):
    """Every run's :func:`sine_loads_eq47` (compiled: :data:`sine_loads_eq47_kernel`; run i:
    column i of the (3, N) terms, w[i] and ph[i]) into ``f`` and ``m``."""
    for i in range(w.shape[0]):
        fi, mi = sine_loads_eq47_kernel(t, (fb[0, i], fb[1, i], fb[2, i]),
                                        (fa[0, i], fa[1, i], fa[2, i]),
                                        (mb[0, i], mb[1, i], mb[2, i]),
                                        (ma[0, i], ma[1, i], ma[2, i]), w[i], ph[i])
        for j in range(3):
            f[j, i] = fi[j]
            m[j, i] = mi[j]


#: :func:`sine_loads_eq47` compiled, for the compiled steps that evaluate Eq. 47 (the batched
#: loads here, the simulator's fused lockstep step): the same expressions, the same bits
sine_loads_eq47_kernel = jit.njit(sine_loads_eq47, inline="always")
_sine_loads = jit.njit(_sine_loads)  # serial: a sine a run is less than a parallel region
