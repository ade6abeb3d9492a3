"""One vehicle's flight, whatever log it came from: named tracks of samples on the vehicle clock.

Every reader (MAVLink tlog: :mod:`gcs_tools.logs.mavlog`, PX4 ULog: :mod:`gcs_tools.logs.ulog_read`)
returns :class:`FlightLog` objects; the review, the HTML report and the ULog writer only see
these. Times are seconds on the vehicle's own boot clock (``time_boot_ms``, ULog
``timestamp``), SI units, NED, angles in radians. Track names and their columns:

=================== ======================================================================
position            x, y, z, vx, vy, vz (m, m/s, local NED)
attitude            roll, pitch, yaw (rad); rollspeed, pitchspeed, yawspeed (rad/s) if known
attitude_setpoint   roll, pitch, yaw (rad)
rates_setpoint      roll, pitch, yaw (rad/s)
position_setpoint   x, y, z, yaw (m, rad; NaN where the setpoint does not command it)
nav_error           alt_error, xtrack_error (m; NAV_CONTROLLER_OUTPUT)
actuators           c0, c1, ... (:attr:`FlightLog.actuator_unit` says PWM us, rad/s, or -)
gps                 lat, lon (deg), alt (m AMSL), fix_type, satellites
battery             voltage (V), remaining (0..1)
named.NAME          value (NAMED_VALUE_FLOAT NAME)
=================== ======================================================================

``modes`` are ``(t_s, name)`` at each change, ``armed`` ``(t_s, bool)`` likewise, ``events``
``(t_s, text)`` (STATUSTEXT, logged messages, mission progress). ``notes`` are the reader's
one-line remarks (bytes skipped, file truncated, what could not be converted).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Track:
    """Samples of one source: ``t`` (N,) s, ascending, and columns of (N,) arrays."""

    t: np.ndarray
    cols: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        order = np.argsort(self.t, kind="stable")
        if np.any(order != np.arange(order.size)):
            self.t = self.t[order]
            self.cols = {k: np.asarray(v)[order] for k, v in self.cols.items()}

    def __getitem__(self, name: str) -> np.ndarray:
        return self.cols[name]

    def stack(self, *names: str) -> np.ndarray:
        """Columns ``names`` as an (N, len(names)) float array."""
        return np.column_stack([np.asarray(self.cols[n], dtype=float) for n in names])

    def __len__(self) -> int:
        return int(self.t.size)


@dataclass
class FlightLog:
    """One vehicle's flight (module doc)."""

    source: str  # "tlog" or "ulog"
    path: str
    sysid: int = 1
    autopilot: str = "unknown"  # "PX4", "ArduPilot", ...
    vehicle_type: str = "unknown"
    identity: dict[str, str] = field(default_factory=dict)
    params: dict[str, float] = field(default_factory=dict)
    tracks: dict[str, Track] = field(default_factory=dict)
    modes: list[tuple[float, str]] = field(default_factory=list)
    armed: list[tuple[float, bool]] = field(default_factory=list)
    events: list[tuple[float, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    actuator_unit: str = "-"
    actuator_labels: list[str] = field(default_factory=list)

    def has(self, name: str) -> bool:
        return name in self.tracks and len(self.tracks[name]) > 0

    def time_span(self) -> tuple[float, float]:
        """First and last sample time over every track, mode change and event."""
        lo, hi = np.inf, -np.inf
        for tr in self.tracks.values():
            if len(tr):
                lo, hi = min(lo, tr.t[0]), max(hi, tr.t[-1])
        for t, _ in (*self.modes, *self.events):
            lo, hi = min(lo, t), max(hi, t)
        return (float(lo), float(hi)) if lo <= hi else (0.0, 0.0)

    @property
    def label(self) -> str:
        return f"system {self.sysid}" if self.source == "tlog" else "vehicle"
