"""Wind sources: the inertial wind velocity V_w (NED, m/s) that enters the drag of Eq. 6-7.

Every source satisfies :class:`WindSource`: ``wind_ned(t, p_ned) -> (n, e, d)``, a pure function of
simulated time ``t`` (s) and vehicle position ``p_ned`` (m), returning a 3-tuple of plain floats
(the model rotates it into FRD for Eq. 6). Random sources draw everything at construction from a
``numpy.random.Generator`` passed in; ``wind_ned`` itself never draws and allocates no arrays.

Conventions (all sources):

- ``direction_rad`` is the azimuth the air moves TOWARD, clockwise from north (NED heading):
  direction 0 blows toward north, V_w = speed * (cos dir, sin dir, 0). This is *not* the
  meteorological "wind from" angle (which is direction + pi).
- Turbulence components (IEC 61400-1): u longitudinal (along the mean direction), v lateral
  (horizontal, to the LEFT of u, so that u, v, w is right-handed), w vertical positive UP. In NED:
  u -> (cos dir, sin dir, 0), v -> (sin dir, -cos dir, 0), w -> (0, 0, -1), i.e. an updraft
  w > 0 has a negative NED down component.

Batched form: ``batch_parts()`` gives a source as a tuple of parts (constant, sampled series,
gust; a :class:`SumWind` the parts of its sources in order, still air none), each of which can
stack itself with the same part of other runs (``WindPart.stack``) into a form that evaluates all
of them at once over numpy arrays with the same expressions: :class:`BatchWind`, which
``sitl.batch`` flies campaigns with.

Implementations: :class:`NoWind`, :class:`ConstantWind`, :class:`KaimalTurbulence` (IEC 61400-1
ed. 3 Kaimal spectra, inverse-FFT synthesis, paper §4.4), :class:`Gust` (discrete "1 - cos"
gust), :class:`SumWind` (adds sources, e.g. turbulence + gust) and :class:`DrydenTurbulence`
(MIL-HDBK-1797 low-altitude Dryden spectra, the same synthesis as Kaimal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

Vec3 = tuple[float, float, float]
_ZERO: Vec3 = (0.0, 0.0, 0.0)


@runtime_checkable
class WindSource(Protocol):
    """A source of inertial wind velocity."""

    #: True when the wind depends on neither time nor position (evaluated once)
    steady: bool

    def wind_ned(self, t: float, p_ned) -> Vec3:
        """Wind velocity (NED, m/s) at simulated time ``t`` (s) and position ``p_ned`` (m)."""
        ...

    def batch_parts(self) -> tuple[WindPart, ...]:
        """The source as parts that batch over runs (module doc; :class:`BatchWind`), in the
        order :meth:`wind_ned` adds them."""
        ...


class WindPart(Protocol):
    """One additive part of a run's wind, the unit :class:`BatchWind` stacks over runs."""

    #: what must be equal in every run for the part to stack (its kind and table size)
    signature: tuple

    @classmethod
    def stack(cls, parts: Sequence[WindPart]):
        """The part of N runs at once: an object with ``wind_ned(t, p) -> (3, N)`` for the
        positions p (3, N)."""
        ...


class ConstantPart:
    """A steady wind vector (NED)."""

    def __init__(self, v: Vec3) -> None:
        self.v = v
        self.signature = (ConstantPart,)

    @classmethod
    def stack(cls, parts):
        return StackedConstant(np.array([p.v for p in parts], dtype=float).T.copy())


class SeriesPart:
    """A sampled (N, E, D) series read by linear interpolation, periodic, advected
    (:meth:`SampledSeries.wind_ned`)."""

    def __init__(self, n: list, e: list, d: list, adv: Vec3, sample_dt_s: float) -> None:
        self.n, self.e, self.d, self.adv, self.sample_dt_s = n, e, d, adv, sample_dt_s
        self.signature = (SeriesPart, len(n))

    @classmethod
    def stack(cls, parts):
        runs, ns = len(parts), len(parts[0].n)
        tab = np.empty((3, runs, ns))
        for i, c in enumerate(parts):
            tab[0, i], tab[1, i], tab[2, i] = c.n, c.e, c.d
        adv = np.array([c.adv[:2] for c in parts]).T.copy()
        return StackedSeries(tab, adv, np.array([c.sample_dt_s for c in parts]))


class GustPart:
    """A "1 - cos" gust along a unit axis (:class:`Gust`)."""

    def __init__(self, amplitude_m_s: float, start_s: float, duration_s: float,
                 axis: Vec3) -> None:
        self.amplitude_m_s, self.start_s, self.duration_s = amplitude_m_s, start_s, duration_s
        self.axis = axis
        self.signature = (GustPart,)

    @classmethod
    def stack(cls, parts):
        return StackedGust(np.array([c.amplitude_m_s for c in parts]),
                           np.array([c.start_s for c in parts]),
                           np.array([c.duration_s for c in parts]),
                           np.array([c.axis for c in parts]).T.copy())


# The stacked parts (``WindPart.stack``): each part of N runs as arrays over the runs (what a
# compiled flight reads, ``experiments.campaign.fused``) and its ``wind_ned(t, p) -> (3, N)``.


class StackedConstant:
    """Constant parts of N runs: ``v`` (3, N)."""

    def __init__(self, v: np.ndarray) -> None:
        self.v = v

    def wind_ned(self, t: float, p: np.ndarray) -> np.ndarray:
        return self.v


class StackedSeries:
    """Series parts of N runs: ``tab`` (3, N, samples), ``adv`` (2, N) the advection's
    north / east slowness, ``dts`` (N,) the sample periods."""

    def __init__(self, tab: np.ndarray, adv: np.ndarray, dts: np.ndarray) -> None:
        self.tab, self.adv, self.dts = tab, adv, dts
        runs, self.ns = tab.shape[1], tab.shape[2]
        self._flat = tab.reshape(3, runs * self.ns)
        self._off = np.arange(runs) * self.ns

    def wind_ned(self, t: float, p: np.ndarray) -> np.ndarray:
        adv, ns = self.adv, self.ns
        x = (t - p[0] * adv[0] - p[1] * adv[1]) / self.dts
        fi = np.floor(x)
        a = x - fi
        i = fi.astype(np.int64) % ns
        j = np.where(i + 1 < ns, i + 1, 0)
        si, sj = self._flat[:, i + self._off], self._flat[:, j + self._off]
        return si + a * (sj - si)


class StackedGust:
    """Gust parts of N runs: amplitude, start, duration (N,) and the unit axis (3, N)."""

    def __init__(self, amp: np.ndarray, start: np.ndarray, dur: np.ndarray,
                 axis: np.ndarray) -> None:
        self.amp, self.start, self.dur, self.axis = amp, start, dur, axis

    def wind_ned(self, t: float, p: np.ndarray) -> np.ndarray:  # one_minus_cos_gust, arrays
        tau = t - self.start
        g = np.where((tau <= 0.0) | (tau >= self.dur), 0.0,
                     0.5 * self.amp * (1.0 - np.cos(2.0 * math.pi * tau / self.dur)))
        return g * self.axis


class BatchWind:
    """The wind of N runs at once (module doc): every run's :meth:`WindSource.batch_parts`,
    which must have the same structure (ValueError otherwise), stacked part by part."""

    def __init__(self, sources: Sequence[WindSource]) -> None:
        parts = [tuple(s.batch_parts()) for s in sources]
        sig = [tuple(p.signature for p in ps) for ps in parts]
        if any(g != sig[0] for g in sig):
            raise ValueError("wind: runs differ in the structure of their wind sources")
        #: the stacked parts in the order each run's source adds them
        self.parts = [type(col[0]).stack(col) for col in zip(*parts, strict=True)]
        #: False in still air for every run (the step then passes no wind)
        self.active = bool(self.parts)

    def wind_ned(self, t: float, p: np.ndarray) -> np.ndarray:
        """(3, N) wind at time t and positions p (3, N): the sum of the parts, in order."""
        out = np.zeros((3, p.shape[1]))
        for part in self.parts:
            out += part.wind_ned(t, p)
        return out


def _finite(value, name: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return v


def _axes_ned(direction_rad: float) -> tuple[Vec3, Vec3, Vec3]:
    """Unit vectors (NED) of the IEC u (longitudinal), v (lateral, left), w (up) axes."""
    c, s = math.cos(direction_rad), math.sin(direction_rad)
    return (c, s, 0.0), (s, -c, 0.0), (0.0, 0.0, -1.0)


@dataclass(frozen=True)
class NoWind:
    """Still air."""

    steady = True

    def wind_ned(self, t: float, p_ned) -> Vec3:
        return _ZERO

    def batch_parts(self) -> tuple:
        return ()


@dataclass(frozen=True)
class ConstantWind:
    """Steady horizontal wind of ``speed_m_s`` toward ``direction_rad`` (see module doc), plus an
    optional vertical component ``up_m_s`` (positive up, so NED d = -up_m_s)."""

    steady = True
    speed_m_s: float
    direction_rad: float
    up_m_s: float = 0.0
    _v: Vec3 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        speed = _finite(self.speed_m_s, "speed_m_s")
        if speed < 0.0:
            raise ValueError(f"speed_m_s: must be >= 0, got {speed!r}")
        d = _finite(self.direction_rad, "direction_rad")
        up = _finite(self.up_m_s, "up_m_s")
        object.__setattr__(self, "_v", (speed * math.cos(d), speed * math.sin(d), -up))

    def wind_ned(self, t: float, p_ned) -> Vec3:
        return self._v

    def batch_parts(self) -> tuple:
        return (ConstantPart(self._v),)


# --- Kaimal turbulence (IEC 61400-1 ed. 3) ---------------------------------------------------


def iec_kaimal_parameters(mean_speed_m_s: float, intensity: float,
                          hub_height_m: float) -> tuple[Vec3, Vec3]:
    """Standard deviations sigma_k (m/s) and integral scales L_k (m) of IEC 61400-1 ed. 3.

    sigma1 = I V_hub (§6.3, with I the turbulence intensity), sigma2 = 0.8 sigma1,
    sigma3 = 0.5 sigma1; Lambda1 = 0.7 z for z <= 60 m else 42 m (§6.3, Eq. 5);
    L = (8.1, 2.7, 0.66) Lambda1 (Annex B, Kaimal model, Table B.1).
    For V = 20 m/s, I = 0.12, z = 100 m (ERRATA): sigma = (2.4, 1.92, 1.2),
    L = (340.2, 113.4, 27.72).
    """
    s1 = intensity * mean_speed_m_s
    lam1 = 0.7 * hub_height_m if hub_height_m <= 60.0 else 42.0
    return (s1, 0.8 * s1, 0.5 * s1), (8.1 * lam1, 2.7 * lam1, 0.66 * lam1)


def kaimal_psd(f_hz, sigma_m_s: float, length_m: float, mean_speed_m_s: float):
    """One-sided Kaimal spectrum (IEC 61400-1 ed. 3, Annex B, Kaimal model), in (m/s)^2/Hz:

    S_k(f) = 4 sigma_k^2 L_k / V / (1 + 6 f L_k / V)^(5/3).  Its integral over f in [0, inf) is
    sigma_k^2. Accepts a float or an array of frequencies.
    """
    lv = length_m / mean_speed_m_s
    return 4.0 * sigma_m_s**2 * lv / (1.0 + 6.0 * np.asarray(f_hz) * lv) ** (5.0 / 3.0)


def kaimal_series(mean_speed_m_s: float, intensity: float, hub_height_m: float,
                  rng: np.random.Generator, duration_s: float, dt_s: float,
                  scale_to_sigma: bool = True) -> np.ndarray:
    """Zero-mean turbulence (u, v, w) of shape (3, N) on the grid t_n = n dt, N = duration/dt.

    Synthesis by inverse FFT with random phases (deterministic amplitudes): on the frequencies
    f_j = j / (N dt), j = 1 .. N/2 - 1, component k is
    sum_j sqrt(2 S_k(f_j) df) cos(2 pi f_j t + phi_kj), phi_kj ~ U[0, 2 pi) from ``rng``; no DC and
    no Nyquist term. The series is periodic with period N dt. A finite record misses the
    spectrum's content below 1/(N dt) and above the Nyquist frequency (for V = 20 m/s, z = 100 m,
    a 1200 s record at 50 Hz: 2-3 % of each sigma_k^2), so with ``scale_to_sigma`` (the default)
    each component is scaled so that its variance over one period is exactly sigma_k^2, which is
    what the IEC intensity specifies; the spectral level rises by the same small factor.
    """
    n = int(round(duration_s / dt_s))
    if n < 8:
        raise ValueError(f"duration_s / dt_s: need at least 8 samples, got {n}")
    n += n % 2
    sigmas, lengths = iec_kaimal_parameters(mean_speed_m_s, intensity, hub_height_m)
    df = 1.0 / (n * dt_s)
    f = np.arange(n // 2 + 1) * df
    out = np.empty((3, n))
    for k in range(3):
        amp = np.zeros(n // 2 + 1)
        amp[1:-1] = np.sqrt(2.0 * kaimal_psd(f[1:-1], sigmas[k], lengths[k], mean_speed_m_s) * df)
        if scale_to_sigma and sigmas[k] > 0.0:
            amp *= sigmas[k] / math.sqrt(0.5 * float(np.sum(amp**2)))
        phases = rng.uniform(0.0, 2.0 * math.pi, size=amp.size)
        out[k] = np.fft.irfft(0.5 * n * amp * np.exp(1j * phases), n=n)
    return out


class SampledSeries:
    """What the series sources (Kaimal, Dryden) share: a turbulence series (u, v, w) about the
    mean wind ``v`` rotated into NED toward ``direction_rad`` (module doc), sampled by linear
    interpolation every ``sample_dt_s``, periodically past its end, and advected with the mean
    wind when ``frozen_turbulence`` (Taylor's hypothesis: the sample time is t - (p . u_hat) / V).
    """

    steady = False

    def _sample(self, v: float, uvw: np.ndarray) -> None:
        ax_u, ax_v, ax_w = (np.array(a) for a in _axes_ned(_finite(self.direction_rad,
                                                                     "direction_rad")))
        ned = (v + uvw[0])[None, :] * ax_u[:, None] + uvw[1] * ax_v[:, None] \
            + uvw[2] * ax_w[:, None]
        object.__setattr__(self, "series_uvw", uvw)
        k = 1.0 / v if self.frozen_turbulence else 0.0
        object.__setattr__(self, "_adv", (k * float(ax_u[0]), k * float(ax_u[1]), 0.0))
        # Python lists: indexing a list is several times faster than indexing an ndarray.
        object.__setattr__(self, "_n", ned[0].tolist())
        object.__setattr__(self, "_e", ned[1].tolist())
        object.__setattr__(self, "_d", ned[2].tolist())

    @property
    def period_s(self) -> float:
        """The series' period, after which the wind repeats."""
        return len(self._n) * self.sample_dt_s

    def wind_ned(self, t: float, p_ned) -> Vec3:
        adv = self._adv
        x = (t - p_ned[0] * adv[0] - p_ned[1] * adv[1]) / self.sample_dt_s
        i = math.floor(x)
        a = x - i
        n = len(self._n)
        i %= n
        j = i + 1 if i + 1 < n else 0
        sn, se, sd = self._n, self._e, self._d
        return (sn[i] + a * (sn[j] - sn[i]), se[i] + a * (se[j] - se[i]),
                sd[i] + a * (sd[j] - sd[i]))

    def batch_parts(self) -> tuple:
        return (SeriesPart(self._n, self._e, self._d, self._adv, self.sample_dt_s),)


@dataclass(frozen=True, eq=False)
class KaimalTurbulence(SampledSeries):
    """Mean wind plus IEC Kaimal turbulence (paper §4.4: V = 20 m/s, I = 12 %).

    The (u, v, w) series of :func:`kaimal_series` is drawn once at construction from ``rng``,
    rotated into NED (module doc) and sampled by linear interpolation in time, periodically past
    the series' end. With ``frozen_turbulence`` (Taylor's hypothesis) the field is advected with
    the mean wind: the sample time is t - (p . u_hat) / V, so a vehicle moving downwind sees the
    turbulence more slowly. The mean height profile is not modelled (the wind is the hub-height
    wind at every altitude).
    """

    mean_speed_m_s: float
    intensity: float
    hub_height_m: float
    direction_rad: float
    rng: np.random.Generator = field(repr=False)
    series_duration_s: float = 1200.0
    sample_dt_s: float = 0.02
    frozen_turbulence: bool = True
    scale_to_sigma: bool = True
    series_uvw: np.ndarray = field(init=False, repr=False)
    _n: list = field(init=False, repr=False)
    _adv: Vec3 = field(init=False, repr=False)
    _e: list = field(init=False, repr=False)
    _d: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        v = _finite(self.mean_speed_m_s, "mean_speed_m_s")
        if v <= 0.0:
            raise ValueError(f"mean_speed_m_s: must be > 0, got {v!r}")
        if not _finite(self.intensity, "intensity") >= 0.0:
            raise ValueError(f"intensity: must be >= 0, got {self.intensity!r}")
        if not _finite(self.hub_height_m, "hub_height_m") > 0.0:
            raise ValueError(f"hub_height_m: must be > 0, got {self.hub_height_m!r}")
        if not _finite(self.sample_dt_s, "sample_dt_s") > 0.0:
            raise ValueError(f"sample_dt_s: must be > 0, got {self.sample_dt_s!r}")
        if not _finite(self.series_duration_s, "series_duration_s") > 0.0:
            raise ValueError(f"series_duration_s: must be > 0, got {self.series_duration_s!r}")
        uvw = kaimal_series(v, self.intensity, self.hub_height_m, self.rng,
                            self.series_duration_s, self.sample_dt_s, self.scale_to_sigma)
        self._sample(v, uvw)


# --- discrete gust and sums -------------------------------------------------------------------


def one_minus_cos_gust(t: float, amplitude_m_s: float, start_s: float, duration_s: float) -> float:
    """Discrete "1 - cos" gust magnitude (m/s): A/2 (1 - cos(2 pi (t - t0) / T)) on
    [t0, t0 + T], 0 elsewhere; it peaks at A when t = t0 + T/2.

    This is the classic discrete gust (MIL-F-8785C, CS-25.341) written in time. IEC 61400-1's own
    extreme operating gust (EOG) is a different, "Mexican hat" shape and is not modelled here.
    """
    tau = t - start_s
    if tau <= 0.0 or tau >= duration_s:
        return 0.0
    return 0.5 * amplitude_m_s * (1.0 - math.cos(2.0 * math.pi * tau / duration_s))


@dataclass(frozen=True)
class Gust:
    """A "1 - cos" gust (:func:`one_minus_cos_gust`) toward azimuth ``direction_rad`` (module
    doc), tilted ``elevation_rad`` above the horizontal (positive = upward air)."""

    steady = False
    amplitude_m_s: float
    start_s: float
    duration_s: float
    direction_rad: float
    elevation_rad: float = 0.0
    _axis: Vec3 = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("amplitude_m_s", "start_s", "duration_s", "direction_rad", "elevation_rad"):
            _finite(getattr(self, name), name)
        if not self.duration_s > 0.0:
            raise ValueError(f"duration_s: must be > 0, got {self.duration_s!r}")
        d, el = self.direction_rad, self.elevation_rad
        object.__setattr__(self, "_axis", (math.cos(el) * math.cos(d), math.cos(el) * math.sin(d),
                                           -math.sin(el)))

    def wind_ned(self, t: float, p_ned) -> Vec3:
        g = one_minus_cos_gust(t, self.amplitude_m_s, self.start_s, self.duration_s)
        if g == 0.0:
            return _ZERO
        a = self._axis
        return (g * a[0], g * a[1], g * a[2])

    def batch_parts(self) -> tuple:
        return (GustPart(self.amplitude_m_s, self.start_s, self.duration_s, self._axis),)


@dataclass(frozen=True)
class SumWind:
    """The sum of several wind sources (e.g. Kaimal turbulence + a gust)."""

    sources: tuple

    def __post_init__(self) -> None:
        object.__setattr__(self, "sources", tuple(self.sources))

    @property
    def steady(self) -> bool:
        return all(src.steady for src in self.sources)

    def wind_ned(self, t: float, p_ned) -> Vec3:
        n = e = d = 0.0
        for src in self.sources:
            a, b, c = src.wind_ned(t, p_ned)
            n += a
            e += b
            d += c
        return (n, e, d)

    def batch_parts(self) -> tuple:
        return tuple(p for src in self.sources for p in src.batch_parts())


# --- Dryden turbulence (MIL-HDBK-1797, low altitude) -----------------------------------------

FT_M = 0.3048


def dryden_low_altitude_parameters(wind20_m_s: float, altitude_m: float) -> tuple[Vec3, Vec3]:
    """Standard deviations sigma (m/s) and scale lengths L (m) of the low-altitude Dryden model
    (MIL-HDBK-1797 / MIL-F-8785C, altitude 10 ft <= h <= 1000 ft), for the wind speed W20 at
    20 ft (m/s, light ~ 7.7, moderate ~ 15.4, severe ~ 23.2):

    sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
    L_w = h / 2, L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2, with h in ft (MIL-HDBK-1797's
    halved lateral and vertical lengths, used with its spectra in :func:`dryden_psd`; MIL-F-8785C
    writes the same spectra with L_v = L_u, L_w = h).
    """
    h_ft = altitude_m / FT_M
    if not 10.0 <= h_ft <= 1000.0:
        raise ValueError(f"altitude_m: the low-altitude Dryden model holds for 3.05 m to 304.8 m "
                         f"(10 to 1000 ft), got {altitude_m!r}")
    k = 0.177 + 0.000823 * h_ft
    sw = 0.1 * wind20_m_s
    su = sw / k**0.4
    lu = h_ft / k**1.2 * FT_M
    return (su, su, sw), (lu, 0.5 * lu, 0.5 * altitude_m)


def dryden_psd(f_hz, sigma_m_s: float, length_m: float, speed_m_s: float, component: int):
    """One-sided Dryden spectrum in (m/s)^2/Hz of component 0 (u) or 1, 2 (v, w) at frequency f,
    for the flight through frozen turbulence at speed V (MIL-HDBK-1797, omega = 2 pi f):

    u: Phi(omega) = sigma^2 (2 L / (pi V)) / (1 + (L omega / V)^2),
    v, w: Phi(omega) = sigma^2 (2 L / (pi V)) (1 + 12 (L omega / V)^2) / (1 + 4 (L omega / V)^2)^2,

    and S(f) = 2 pi Phi(2 pi f); each integrates to sigma^2 over f in [0, inf).
    """
    x = np.asarray(f_hz, dtype=float) * (2.0 * math.pi * length_m / speed_m_s)
    c = 2.0 * math.pi * sigma_m_s**2 * 2.0 * length_m / (math.pi * speed_m_s)
    if component == 0:
        return c / (1.0 + x * x)
    return c * (1.0 + 12.0 * x * x) / (1.0 + 4.0 * x * x) ** 2


def dryden_series(speed_m_s: float, wind20_m_s: float, altitude_m: float,
                  rng: np.random.Generator, duration_s: float, dt_s: float,
                  scale_to_sigma: bool = True) -> np.ndarray:
    """Zero-mean Dryden turbulence (u, v, w) of shape (3, N) on t_n = n dt: the inverse-FFT
    synthesis of :func:`kaimal_series` (random phases, deterministic amplitudes, no DC or Nyquist
    term, periodic with period N dt) on the spectra of :func:`dryden_psd`, the same variance
    scaling."""
    n = int(round(duration_s / dt_s))
    if n < 8:
        raise ValueError(f"duration_s / dt_s: need at least 8 samples, got {n}")
    n += n % 2
    sigmas, lengths = dryden_low_altitude_parameters(wind20_m_s, altitude_m)
    df = 1.0 / (n * dt_s)
    f = np.arange(n // 2 + 1) * df
    out = np.empty((3, n))
    for k in range(3):
        amp = np.zeros(n // 2 + 1)
        amp[1:-1] = np.sqrt(2.0 * dryden_psd(f[1:-1], sigmas[k], lengths[k], speed_m_s, k) * df)
        if scale_to_sigma and sigmas[k] > 0.0:
            amp *= sigmas[k] / math.sqrt(0.5 * float(np.sum(amp**2)))
        phases = rng.uniform(0.0, 2.0 * math.pi, size=amp.size)
        out[k] = np.fft.irfft(0.5 * n * amp * np.exp(1j * phases), n=n)
    return out


@dataclass(frozen=True, eq=False)
class DrydenTurbulence(SampledSeries):
    """Mean wind plus Dryden turbulence (MIL-HDBK-1797 low altitude), a series source like
    :class:`KaimalTurbulence`: the (u, v, w) series of :func:`dryden_series` is drawn once at
    construction from ``rng`` (the mean wind speed is the speed through the frozen field),
    rotated into NED (module doc) and sampled by linear interpolation, periodically, advected with
    the mean wind when ``frozen_turbulence``."""

    mean_speed_m_s: float
    wind20_m_s: float
    altitude_m: float
    direction_rad: float
    rng: np.random.Generator = field(repr=False)
    series_duration_s: float = 1200.0
    sample_dt_s: float = 0.02
    frozen_turbulence: bool = True
    scale_to_sigma: bool = True
    series_uvw: np.ndarray = field(init=False, repr=False)
    _n: list = field(init=False, repr=False)
    _adv: Vec3 = field(init=False, repr=False)
    _e: list = field(init=False, repr=False)
    _d: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        v = _finite(self.mean_speed_m_s, "mean_speed_m_s")
        if v <= 0.0:
            raise ValueError(f"mean_speed_m_s: must be > 0, got {v!r}")
        if not _finite(self.wind20_m_s, "wind20_m_s") >= 0.0:
            raise ValueError(f"wind20_m_s: must be >= 0, got {self.wind20_m_s!r}")
        for name in ("sample_dt_s", "series_duration_s"):
            if not _finite(getattr(self, name), name) > 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)!r}")
        uvw = dryden_series(v, self.wind20_m_s, _finite(self.altitude_m, "altitude_m"),
                            self.rng, self.series_duration_s, self.sample_dt_s,
                            self.scale_to_sigma)
        self._sample(v, uvw)
