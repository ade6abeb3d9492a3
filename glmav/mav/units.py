"""MAVLink's scaled integers, in one place: the only conversions between SI and wire units.

Every encoder and decoder of the project (the hot sim-link codec in ``glmav.mav.hil`` and the
ground-station telemetry in ``autopilot.mavlink.telemetry``) converts through these functions.
Also the text of a REAL32 field (:func:`f32_text`), as parameter listings and mission files
write it.
"""

from __future__ import annotations

import math

import numpy as np


def usec_from_s(t_s: float) -> int:
    """Simulated time in s -> MAVLink time_usec (rounded to the nearest microsecond)."""
    return round(t_s * 1e6)


def boot_ms(t_s: float) -> int:
    """time_boot_ms of a time in s: truncated, clamped to uint32."""
    return max(0, min(int(t_s * 1e3), 2**32 - 1))


def boot_us(t_s: float) -> int:
    """time_usec (since boot) of a time in s: truncated, >= 0."""
    return max(0, int(t_s * 1e6))


def saturate(v: float, lo: int, hi: int) -> int:
    """Round to the nearest integer and clamp to [lo, hi] (the field's integer range)."""
    r = round(v)
    return lo if r < lo else (hi if r > hi else r)


def saturate_finite(v: float, lo: int, hi: int) -> int:
    """:func:`saturate`, with NaN and inf sent as 0 (telemetry of a value not known)."""
    if not math.isfinite(v):
        return 0
    return saturate(v, lo, hi)


def degE7(angle_rad: float) -> int:
    """An angle in rad as degrees * 1e7 (lat/lon fields), rounded."""
    return round(math.degrees(angle_rad) * 1e7)


def rad_from_degE7(v: int) -> float:
    """degrees * 1e7 (lat/lon fields) -> rad."""
    return math.radians(v * 1e-7)


def f32_text(v: float) -> str:
    """The shortest text that reads back as the same REAL32 (0.1, not 0.100000001)."""
    if not math.isfinite(v):
        return str(v)
    text = str(np.float32(v))
    return text[:-2] if text.endswith(".0") else text
