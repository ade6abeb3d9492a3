"""MAVLink parameters: the controller gains and the flight limits as PARAM_VALUE (REAL32).

Names are the dataclass field names upper-cased (both dataclasses keep them <= 16 chars, units
included): every float field of ``autopilot.control.gains.Gains`` except ``rate_hz`` (the control
rate is the simulator's lockstep period, fixed at start) - the filtered-error gains (CP_PER_S,
KP0_PER_S3 ...), the robust-term bounds, the high-gain observer (H1_PER_S ... H4_PER_S4) and the yaw
observer (LPSI1_PER_S, LPSI2_PER_S2), the singularity guard - then every field of
``autopilot.commander.config.FlightConfig`` (speeds, land detector, offboard / GCS failsafe
timeouts, geofence). Index order is this order.

PX4 names (:data:`PX4_ALIASES`), after those: a flight limit that has a PX4 parameter of the same
meaning and unit is also listed under PX4's name (MIS_TAKEOFF_ALT, RTL_RETURN_ALT, MPC_LAND_SPEED
...), its own entry with its own index but the same value: a set of either changes both (and is
answered with PARAM_VALUE of the name asked for, then of its twin, so a client's cache of both stays
right). That is what MAVSDK's ``Action.set_takeoff_altitude`` / ``set_return_to_launch_altitude``
and PX4-style scripts write. The value range is this project's (e.g. PX4's NAV_DLL_ACT 0
"disabled" is refused: GCS_TIMEOUT_S 0 turns that failsafe off).

``CTRL_LAW`` (read-only, first) reports the running control law: its index in
``autopilot.control.registry.names()`` (0 paper, 1 robust, 2 leso, 3 ftdo, 4 pid, 5 indi,
6 se3; -1 a law of your own, ``module:Class`` or an entry point); the law is chosen at start
(``glmav-autopilot --controller NAME``), so setting it is refused. With a baseline law the gain
parameters are that law's preset fields (same naming rule) instead of ``Gains``'.

A PARAM_SET is accepted only if the new value is finite, fits a REAL32, and the whole set stays
valid: ``Gains.validate()`` plus the start-up rate check ``autopilot.control.gains.check_rate`` at
the control rate for a gain, ``FlightConfig.validate()`` for a flight limit. A refused set is
answered with PARAM_VALUE carrying the old value and a STATUSTEXT saying why (PX4 does the same). An
accepted one is stored (``autopilot.mavlink.param_store``), reported with PARAM_VALUE, and passed to
``on_change(name, value, gains, flight)`` so the server can rebuild the controller; the flight
manager gets the new FlightConfig directly.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.commander.config import FlightConfig
from autopilot.control import registry
from autopilot.control.gains import Gains, UnstableRateError, check_rate
from autopilot.mavlink.param_store import ParamStore
from glmav.params import VehicleParams

PARAM_TYPE = mavlink2.MAV_PARAM_TYPE_REAL32
GAIN_EXCLUDED = ("rate_hz",)
GAIN_MAX = 1e9  # absurd-value guard before the physical validation
LAW_PARAM = "CTRL_LAW"
# PX4 parameter -> the FlightConfig field of the same meaning and unit (module doc)
PX4_ALIASES = {
    "MIS_TAKEOFF_ALT": "takeoff_alt_m",
    "RTL_RETURN_ALT": "rtl_return_alt_m",
    "RTL_DESCEND_ALT": "rtl_land_alt_m",
    "MPC_TKO_SPEED": "climb_speed_m_s",
    "MPC_LAND_SPEED": "land_speed_m_s",
    "MPC_XY_VEL_MAX": "max_speed_m_s",
    "MPC_XY_CRUISE": "wp_speed_m_s",
    "MPC_Z_VEL_MAX_UP": "max_climb_m_s",
    "MPC_Z_VEL_MAX_DN": "max_descent_m_s",
    "MPC_ACC_HOR": "max_accel_m_s2",
    "NAV_ACC_RAD": "accept_radius_m",
    "COM_OF_LOSS_T": "offboard_loss_s",
    "COM_DISARM_PRFLT": "disarm_preflt_s",
    "GF_MAX_HOR_DIST": "fence_radius_m",
    "GF_MAX_VER_DIST": "fence_max_alt_m",
    "NAV_DLL_ACT": "gcs_loss_act",
    "COM_OBL_RC_ACT": "offb_loss_act",
    "GF_ACTION": "fence_action",
}


def param_id(raw) -> str:
    """A PARAM_* ``param_id`` (str or bytes, NUL padded) as a clean upper-case string."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\0", 1)[0].strip().upper()


def _float32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def _fields(cls, exclude=()) -> list[str]:
    hints = {f.name: f.type for f in dataclasses.fields(cls)}
    return [n for n, tp in hints.items() if tp in ("float", float) and n not in exclude]


def _reason(exc: Exception, field: str) -> str:
    return str(exc).replace(f"key {field!r}: ", "")


class ParamSet:
    """Current gains and flight limits behind the MAVLink parameter protocol (see module doc).

    ``ParamSet(gains, flight, vehicle, *, rate_hz=None, store=None, base_gains=None,
    base_flight=None, on_change=None)``: ``vehicle`` is the nominal model for the rate check,
    ``rate_hz`` the control rate (default: the preset's), ``store`` persists overrides against
    the bases (default: the starting values). ``controller`` is the registry name of the law
    whose preset ``gains`` is (the paper law's :class:`Gains` for ``paper`` / ``robust``).
    """

    def __init__(self, gains: Gains, flight: FlightConfig, vehicle: VehicleParams, *,
                 rate_hz: float | None = None, store: ParamStore | None = None,
                 base_gains: Gains | None = None, base_flight: FlightConfig | None = None,
                 on_change: Callable[[str, float, Gains, FlightConfig], None] | None = None,
                 controller: str = "paper") -> None:
        self.controller = controller
        self.law_index = registry.names().index(controller) if registry.is_builtin(controller) \
            else -1
        self.gains, self.flight, self.vehicle = gains, flight, vehicle
        self.rate_hz = gains.rate_hz if rate_hz is None else float(rate_hz)
        self.store = store
        self.base_gains = gains if base_gains is None else base_gains
        self.base_flight = flight if base_flight is None else base_flight
        self.on_change = on_change
        self._owner: dict[str, tuple[str, str]] = {LAW_PARAM: ("law", "")}
        gain_fields = _fields(type(gains), GAIN_EXCLUDED) if dataclasses.is_dataclass(gains) \
            else []  # a user's law may keep its gains in any form: no gain parameters then
        for f in gain_fields:
            self._owner[f.upper()] = ("gains", f)
        flight_fields = _fields(FlightConfig)
        for f in flight_fields:
            self._owner[f.upper()] = ("flight", f)
        for alias, f in PX4_ALIASES.items():
            if f in flight_fields:
                self._owner[alias] = ("flight", f)
        self.names = list(self._owner)
        too_long = [n for n in self.names if len(n) > 16]
        if too_long:
            raise ValueError(f"parameter names longer than 16 chars: {too_long}")

    def __len__(self) -> int:
        return len(self.names)

    def twins(self, name: str) -> list[str]:
        """The other names of the value behind ``name`` (a PX4 alias and its own name)."""
        owner = self._owner[name]
        return [n for n, o in self._owner.items() if o == owner and n != name]

    def is_flight(self, name: str) -> bool:
        return self._owner[name][0] == "flight"

    def value(self, name: str) -> float:
        owner, field = self._owner[name]
        if owner == "law":
            return float(self.law_index)
        return float(getattr(self.gains if owner == "gains" else self.flight, field))

    def set(self, name: str, value: float) -> tuple[bool, str]:
        """Try to set ``name``; (accepted, reason). Unknown names raise KeyError."""
        owner, field = self._owner[name]
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return False, f"{name}: value must be finite"
        value = float(value)
        if owner == "law":
            return False, (f"{name}: read-only (the law is {self.controller!r}; restart with "
                           "--controller NAME)")
        if owner == "gains":
            if not 0.0 <= value <= GAIN_MAX:
                return False, f"{name}: outside [0, {GAIN_MAX:g}]"
            new = dataclasses.replace(self.gains, **{field: value})
            try:
                new.validate()
                if isinstance(new, Gains):
                    check_rate(self.vehicle, new, self.rate_hz)
            except UnstableRateError as exc:
                return False, f"{name}: unstable at {self.rate_hz:g} Hz ({exc})"
            except ValueError as exc:
                return False, f"{name}: {_reason(exc, field)}"
            self.gains = new
        else:
            new = dataclasses.replace(self.flight, **{field: value})
            try:
                new.validate()
            except ValueError as exc:
                return False, f"{name}: {_reason(exc, field)}"
            self.flight = new
        if self.store is not None:
            self.store.save(self.gains, self.flight, self.base_gains, self.base_flight)
        if self.on_change is not None:
            self.on_change(name, value, self.gains, self.flight)
        return True, ""


class ParamProtocol:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET -> PARAM_VALUE (+ STATUSTEXT)."""

    def __init__(self, params: ParamSet, pack: Callable, statustext: Callable,
                 on_flight_change: Callable[[FlightConfig], None] | None = None) -> None:
        self.params = params
        self._pack = pack
        self._text = statustext
        self._on_flight = on_flight_change

    def param_value(self, name: str) -> bytes:
        p = self.params
        return self._pack(mavlink2.MAVLink_param_value_message(
            name.encode("ascii"), _float32(p.value(name)), PARAM_TYPE, len(p), p.names.index(name)))

    def handle(self, msg, t_s: float) -> list[bytes]:
        kind = msg.get_type()
        p = self.params
        if kind == "PARAM_REQUEST_LIST":
            return [self.param_value(n) for n in p.names]
        if kind == "PARAM_REQUEST_READ":
            idx = int(msg.param_index)
            if idx >= 0:
                return [self.param_value(p.names[idx])] if idx < len(p) else []
            name = param_id(msg.param_id)
            return [self.param_value(name)] if name in p.names else []
        if kind == "PARAM_SET":
            name = param_id(msg.param_id)
            if name not in p.names:
                return [self._text(4, f"Param {name[:16]!s}: unknown")]
            value = float(msg.param_value)
            try:
                float32 = _float32(value)
            except OverflowError:
                float32 = math.inf
            ok, reason = p.set(name, float32)
            out = []
            if not ok:
                out.append(self._text(3, f"Param refused: {reason}"))
            elif p.is_flight(name) and self._on_flight:
                self._on_flight(p.flight)
            out.append(self.param_value(name))
            if ok:
                out += [self.param_value(n) for n in p.twins(name)]
            return out
        return []
