"""Tracking metrics of one flight: the numbers every run (paper runner, log review) reports.

:func:`tracking_metrics` is the single definition; both ``glmav-paper`` and ``glmav-gcs review``
call it and write its dict as ``metrics.json`` (the caller adds ``preset``, ``scenario``, ...).
:func:`write_metrics_json` writes it with NaN as JSON ``null``.

Definitions (``e = p - p_d``, ``|e|`` its Euclidean norm, samples assumed evenly spaced):

- ``settling_time_5pct_s``: with the scale ``s = max(|e(t0)|, largest commanded step)``, where the
  largest commanded step is the largest jump ``|p_d[k] - p_d[k-1]|`` between consecutive samples,
  the band is ``0.05 s``; the settling time is the instant, measured from ``t0 = t[0]``, after
  which ``|e|`` stays within the band *for good* (to the last sample), found on the last crossing
  by linear interpolation between samples. ``0.0`` if ``|e|`` never leaves the band (also when
  ``s == 0``); ``NaN`` if the last sample is outside it (never settled).
- ``rms_position_error_m``, ``max_position_error_m``, ``rms_error_{x,y,z}_m``,
  ``max_error_{x,y,z}_m`` (max of the absolute value), ``rms_yaw_error_rad``, ``max_yaw_error_rad``
  (yaw error wrapped to (-pi, pi]): over the window ``t - t0 >= after_s`` (NaN if it is empty).
- ``max_tilt_rad = max acos(cos phi cos theta)`` and ``saturation_fraction`` (share of samples
  with ``saturated > 0.5``; NaN when ``saturated`` is None): over the whole record.
- ``duration_s = t[-1] - t0``, ``samples``, ``window_samples``, ``after_s``.

``limits`` (optional) maps metric keys to upper bounds; the result then has ``limits_ok``
(bool) and ``limit_violations`` (the keys above their bound, or NaN): a pass/fail for CI and
``make sim``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

SETTLING_BAND = 0.05
AXES = ("x", "y", "z")


def wrap_angle(a) -> np.ndarray:
    """Element-wise wrap to (-pi, pi] (vector form of ``glmav.frames.wrap_pi``)."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def settling_time(t, err_norm, band: float) -> float:
    """Time from ``t[0]`` after which ``err_norm`` stays ``<= band`` for good (see module doc)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(err_norm, dtype=float)
    outside = np.flatnonzero(~(e <= band))
    if outside.size == 0:
        return 0.0
    k = outside[-1]
    if k == e.size - 1:
        return math.nan
    e0, e1 = e[k], e[k + 1]
    frac = (e0 - band) / (e0 - e1) if math.isfinite(e0) and e0 != e1 else 1.0
    return float(t[k] + frac * (t[k + 1] - t[k]) - t[0])


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else math.nan


def _as(name: str, a, shape_tail: tuple[int, ...], n: int | None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        raise ValueError(f"{name}: expected shape (N{''.join(f', {d}' for d in shape_tail)}), "
                         f"got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name}: expected {n} samples, got {arr.shape[0]}")
    return arr


def tracking_metrics(
    t,
    p,
    p_d,
    psi,
    psi_d,
    eta,
    saturated,
    after_s: float = 10.0,
    *,
    limits: Mapping[str, float] | None = None,
) -> dict:
    """Tracking metrics of a flight (definitions in the module doc).

    ``t`` (N,) s; ``p``, ``p_d`` (N, 3) NED m; ``psi``, ``psi_d`` (N,) rad; ``eta`` (N, 3)
    Euler ZYX rad; ``saturated`` (N,) 0/1 or None.
    """
    t = _as("t", t, (), None)
    n = t.size
    if n < 2:
        raise ValueError(f"t: need at least 2 samples, got {n}")
    if np.any(np.diff(t) < 0.0):
        raise ValueError("t: must be non-decreasing")
    p = _as("p", p, (3,), n)
    p_d = _as("p_d", p_d, (3,), n)
    psi = _as("psi", psi, (), n)
    psi_d = _as("psi_d", psi_d, (), n)
    eta = _as("eta", eta, (3,), n)
    e = p - p_d
    en = np.linalg.norm(e, axis=1)
    step = float(np.max(np.linalg.norm(np.diff(p_d, axis=0), axis=1)))
    scale = max(float(en[0]), step)
    ts = settling_time(t, en, SETTLING_BAND * scale) if scale > 0.0 else 0.0
    win = (t - t[0]) >= after_s
    ew, enw = e[win], en[win]
    yaw_err = wrap_angle(psi - psi_d)[win]
    tilt = np.arccos(np.clip(np.cos(eta[:, 0]) * np.cos(eta[:, 1]), -1.0, 1.0))
    out: dict = {
        "settling_time_5pct_s": ts,
        "rms_position_error_m": _rms(enw),
        "max_position_error_m": float(np.max(enw)) if enw.size else math.nan,
    }
    for k, ax in enumerate(AXES):
        out[f"rms_error_{ax}_m"] = _rms(ew[:, k])
        out[f"max_error_{ax}_m"] = _max_abs(ew[:, k])
    out["rms_yaw_error_rad"] = _rms(yaw_err)
    out["max_yaw_error_rad"] = _max_abs(yaw_err)
    out["max_tilt_rad"] = float(np.max(tilt))
    if saturated is None:
        out["saturation_fraction"] = math.nan
    else:
        sat = _as("saturated", saturated, (), n)
        out["saturation_fraction"] = float(np.mean(sat > 0.5))
    out["duration_s"] = float(t[-1] - t[0])
    out["samples"] = int(n)
    out["window_samples"] = int(np.count_nonzero(win))
    out["after_s"] = float(after_s)
    if limits is not None:
        unknown = sorted(set(limits) - set(out))
        if unknown:
            raise ValueError(f"limits: unknown metric {unknown[0]!r}")
        bad = [k for k, lim in limits.items() if not out[k] <= lim]
        out["limits_ok"] = not bad
        out["limit_violations"] = bad
    return out


def json_safe(v):
    """``v`` with NaN/inf as None and numpy scalars as Python ones, for ``json.dumps``."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_safe(x) for x in v]
    if isinstance(v, np.generic):
        return json_safe(v.item())
    return v


def write_metrics_json(path: str | Path, metrics: Mapping, **extra) -> Path:
    """Write ``metrics`` (plus ``extra`` keys, e.g. preset, scenario) as JSON; NaN -> null."""
    p = Path(path)
    data = json_safe({**dict(metrics), **extra})
    p.write_text(json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n")
    return p
