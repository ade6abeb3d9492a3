"""Write a FlightLog as a PX4 ULog (``.ulg``), with PX4's topic names and fields.

The file format (PX4 "ULog File Format", version 1): a 16-byte header (``ULog`` magic, version,
start timestamp in us), then messages of ``uint16 size, uint8 type, payload``: the definitions
(``B`` flag bits first, ``F`` formats, ``I`` info, ``P`` parameters), then the data section
(``A`` subscriptions, ``D`` data, ``L`` logged strings), data in time order. pyulog has no
writer for data it did not read, so this module writes the format itself; every sample is packed
column-wise with numpy (a one-hour log in well under a second).

Topics written, for the tracks a FlightLog has (field names as PX4 v1.14's msg/ files):
vehicle_local_position (x, y, z, vx, vy, vz, heading, *_valid), vehicle_attitude (q from the
Euler angles), vehicle_angular_velocity (xyz), vehicle_attitude_setpoint (q_d),
vehicle_rates_setpoint, trajectory_setpoint (position, yaw; the rest NaN as PX4 writes what it
does not command), actuator_outputs (noutputs, output[16]), vehicle_gps_position, battery_status,
debug_key_value (NAMED_VALUE_FLOAT), vehicle_status (nav_state from the mode name; 255 where PX4
has no navigation state for the mode, e.g. ArduPilot's or AUTO_READY), logged messages (events,
level from the STATUSTEXT severity), parameters, and info sys_name / ver_sw / sys_uuid.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from gcs_tools.logs.flightlog import FlightLog
from gcs_tools.logs.modes import NAV_STATE_NAMES

MAGIC = b"ULog\x01\x12\x35"
VERSION = 1
_TYPES = {"uint64_t": "<u8", "int64_t": "<i8", "uint32_t": "<u4", "int32_t": "<i4",
          "uint16_t": "<u2", "int16_t": "<i2", "uint8_t": "u1", "int8_t": "i1", "bool": "u1",
          "float": "<f4", "double": "<f8", "char": "S1"}
_NAV_OF_NAME = {v: k for k, v in NAV_STATE_NAMES.items()}
NAV_STATE_UNKNOWN = 255
_LEVELS = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")


def _msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def _fields_dtype(fields: list[tuple[str, str]]) -> np.dtype:
    out = [("_size", "<u2"), ("_type", "u1"), ("_id", "<u2")]
    for typ, name in fields:
        base, _, count = typ.partition("[")
        np_t = _TYPES[base]
        if count:
            n = int(count.rstrip("]"))
            out.append((name, f"S{n}") if base == "char" else (name, np_t, (n,)))
        else:
            out.append((name, np_t))
    return np.dtype(out)


def quat_from_euler(eta: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions w, x, y, z of (N, 3) ZYX Euler angles (body FRD -> NED)."""
    h = 0.5 * np.asarray(eta, float)
    cr, sr = np.cos(h[:, 0]), np.sin(h[:, 0])
    cp, sp = np.cos(h[:, 1]), np.sin(h[:, 1])
    cy, sy = np.cos(h[:, 2]), np.sin(h[:, 2])
    return np.column_stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


class _Topic:
    def __init__(self, name: str, fields: list[tuple[str, str]], t_us: np.ndarray):
        self.name = name
        self.fields = [("uint64_t", "timestamp"), *fields]
        self.dtype = _fields_dtype(self.fields)
        self.rows = np.zeros(len(t_us), dtype=self.dtype)
        self.rows["timestamp"] = t_us

    def format_message(self) -> bytes:
        text = f"{self.name}:" + "".join(f"{t} {n};" for t, n in self.fields)
        return _msg(b"F", text.encode())


def _us(t_s) -> np.ndarray:
    return np.round(np.asarray(t_s, float) * 1e6).astype(np.uint64)


def _topics(log: FlightLog) -> list[_Topic]:
    out = []
    tr = log.tracks
    if log.has("position"):
        p = tr["position"]
        tp = _Topic("vehicle_local_position", [
            ("uint64_t", "timestamp_sample"), ("float", "x"), ("float", "y"), ("float", "z"),
            ("float", "vx"), ("float", "vy"), ("float", "vz"), ("float", "heading"),
            ("bool", "xy_valid"), ("bool", "z_valid"), ("bool", "v_xy_valid"),
            ("bool", "v_z_valid")], _us(p.t))
        tp.rows["timestamp_sample"] = tp.rows["timestamp"]
        for k in ("x", "y", "z", "vx", "vy", "vz"):
            tp.rows[k] = p[k]
        tp.rows["heading"] = (np.interp(p.t, tr["attitude"].t, np.unwrap(tr["attitude"]["yaw"]))
                              if log.has("attitude") else np.nan)
        tp.rows["heading"] = np.angle(np.exp(1j * tp.rows["heading"].astype(float)))
        for k in ("xy_valid", "z_valid", "v_xy_valid", "v_z_valid"):
            tp.rows[k] = 1
        out.append(tp)
    if log.has("attitude"):
        a = tr["attitude"]
        ta = _Topic("vehicle_attitude", [("uint64_t", "timestamp_sample"), ("float[4]", "q")],
                    _us(a.t))
        ta.rows["timestamp_sample"] = ta.rows["timestamp"]
        ta.rows["q"] = quat_from_euler(a.stack("roll", "pitch", "yaw"))
        out.append(ta)
        if "rollspeed" in a.cols:
            tw = _Topic("vehicle_angular_velocity", [("uint64_t", "timestamp_sample"),
                                                     ("float[3]", "xyz")], _us(a.t))
            tw.rows["timestamp_sample"] = tw.rows["timestamp"]
            tw.rows["xyz"] = a.stack("rollspeed", "pitchspeed", "yawspeed")
            out.append(tw)
    if log.has("attitude_setpoint"):
        s = tr["attitude_setpoint"]
        ts = _Topic("vehicle_attitude_setpoint", [("float[4]", "q_d")], _us(s.t))
        ts.rows["q_d"] = quat_from_euler(s.stack("roll", "pitch", "yaw"))
        out.append(ts)
    if log.has("rates_setpoint"):
        s = tr["rates_setpoint"]
        ts = _Topic("vehicle_rates_setpoint", [("float", "roll"), ("float", "pitch"),
                                               ("float", "yaw")], _us(s.t))
        for k in ("roll", "pitch", "yaw"):
            ts.rows[k] = s[k]
        out.append(ts)
    if log.has("position_setpoint"):
        s = tr["position_setpoint"]
        ts = _Topic("trajectory_setpoint", [
            ("float[3]", "position"), ("float[3]", "velocity"), ("float[3]", "acceleration"),
            ("float[3]", "jerk"), ("float", "yaw"), ("float", "yawspeed")], _us(s.t))
        ts.rows["position"] = s.stack("x", "y", "z")
        for k in ("velocity", "acceleration", "jerk"):
            ts.rows[k] = np.nan
        ts.rows["yaw"], ts.rows["yawspeed"] = s["yaw"], np.nan
        out.append(ts)
    if log.has("actuators"):
        s = tr["actuators"]
        keys = list(s.cols)[:16]
        ts = _Topic("actuator_outputs", [("uint32_t", "noutputs"), ("float[16]", "output")],
                    _us(s.t))
        ts.rows["noutputs"] = len(keys)
        out16 = np.zeros((len(s), 16))
        out16[:, :len(keys)] = s.stack(*keys)
        ts.rows["output"] = out16
        out.append(ts)
    if log.has("gps"):
        s = tr["gps"]
        ts = _Topic("vehicle_gps_position", [
            ("double", "latitude_deg"), ("double", "longitude_deg"), ("double", "altitude_msl_m"),
            ("uint8_t", "fix_type"), ("uint8_t", "satellites_used")], _us(s.t))
        ts.rows["latitude_deg"], ts.rows["longitude_deg"] = s["lat"], s["lon"]
        ts.rows["altitude_msl_m"] = s["alt"]
        ts.rows["fix_type"] = np.nan_to_num(s["fix_type"]).astype(np.uint8)
        ts.rows["satellites_used"] = np.nan_to_num(s["satellites"]).astype(np.uint8)
        out.append(ts)
    if log.has("battery"):
        s = tr["battery"]
        ts = _Topic("battery_status", [("float", "voltage_v"), ("float", "remaining")], _us(s.t))
        ts.rows["voltage_v"], ts.rows["remaining"] = s["voltage"], s["remaining"]
        out.append(ts)
    named = [(k[len("named."):], v) for k, v in tr.items() if k.startswith("named.")]
    if named:
        t = np.concatenate([v.t for _, v in named])
        tk = _Topic("debug_key_value", [("char[10]", "key"), ("float", "value")], _us(t))
        tk.rows["key"] = np.concatenate([np.full(len(v), k.encode()[:10]) for k, v in named])
        tk.rows["value"] = np.concatenate([v["value"] for _, v in named])
        out.append(tk)
    if log.modes or log.armed:
        out.append(_status_topic(log))
    return out


def _status_topic(log: FlightLog) -> _Topic:
    times = sorted({t for t, _ in log.modes} | {t for t, _ in log.armed})
    ts = _Topic("vehicle_status", [("uint8_t", "nav_state"), ("uint8_t", "arming_state"),
                                   ("uint8_t", "system_id")], _us(times))
    mode_t = np.array([t for t, _ in log.modes])
    navs = np.array([_NAV_OF_NAME.get(n.split(" (")[0], NAV_STATE_UNKNOWN)
                     for _, n in log.modes], dtype=np.uint8)
    arm_t = np.array([t for t, _ in log.armed])
    arms = np.array([2 if a else 1 for _, a in log.armed], dtype=np.uint8)
    t = np.asarray(times, float)

    def hold(tt, vv, default):
        if tt.size == 0:
            return np.full(t.size, default, dtype=np.uint8)
        k = np.searchsorted(tt, t, side="right") - 1
        return np.where(k >= 0, vv[np.clip(k, 0, None)], default)

    ts.rows["nav_state"] = hold(mode_t, navs, NAV_STATE_UNKNOWN)
    ts.rows["arming_state"] = hold(arm_t, arms, 1)
    ts.rows["system_id"] = log.sysid
    return ts


def _info(key_type: str, key: str, value: bytes) -> bytes:
    k = f"{key_type} {key}".encode()
    return bytes((len(k),)) + k + value


def _definitions(log: FlightLog, topics: list[_Topic], start_us: int) -> bytes:
    parts = [MAGIC, bytes((VERSION,)), struct.pack("<Q", start_us),
             _msg(b"B", bytes(16) + bytes(24))]
    parts += [t.format_message() for t in topics]
    info = {"sys_name": log.autopilot if log.autopilot != "unknown" else "glmav",
            "ver_sw": log.identity.get("flight_sw_version", "unknown"),
            "sys_uuid": f"{log.source}:{Path(log.path).name}:sysid{log.sysid}"}
    for key, value in info.items():
        raw = value.encode()
        parts.append(_msg(b"I", _info(f"char[{len(raw)}]", key, raw)))
    for name, value in sorted(log.params.items()):
        parts.append(_msg(b"P", _info("float", name[:255], struct.pack("<f", value))))
    for k, t in enumerate(topics):
        parts.append(_msg(b"A", struct.pack("<BH", 0, k) + t.name.encode()))
    return b"".join(parts)


def _level(text: str) -> int:
    if text.startswith("["):
        name = text[1:].split("]", 1)[0]
        if name in _LEVELS:
            return ord("0") + _LEVELS.index(name)
    return ord("6")


def ulog_bytes(log: FlightLog) -> bytes:
    """The whole ULog of ``log`` as bytes (module doc)."""
    topics = _topics(log)
    chunks_t, chunks = [], []
    for k, tp in enumerate(topics):
        rows = tp.rows
        rows["_size"] = tp.dtype.itemsize - 3
        rows["_type"] = ord("D")
        rows["_id"] = k
        chunks_t.append(rows["timestamp"].astype(np.int64))
        chunks.append(rows.view(np.uint8).reshape(len(rows), tp.dtype.itemsize))
    msgs = []
    for t, text in log.events:
        level = _level(text)
        if text.startswith("[") and "] " in text:
            text = text.split("] ", 1)[1]
        raw = text.encode("utf-8", "replace")[:60000]
        msgs.append((int(round(t * 1e6)), _msg(b"L", struct.pack("<BQ", level,
                                                                 int(round(t * 1e6))) + raw)))
    # gather every record into one buffer in time order (stable: topics before messages)
    flat = [c.ravel() for c in chunks] + [np.frombuffer(m, np.uint8) for _, m in msgs]
    lens = np.concatenate([np.full(c.shape[0], c.shape[1], dtype=np.int64) for c in chunks]
                          + [np.array([len(m) for _, m in msgs], dtype=np.int64)])
    times = np.concatenate(chunks_t + [np.array([t for t, _ in msgs], dtype=np.int64)])
    start_us = int(times.min()) if times.size else 0
    head = _definitions(log, topics, max(start_us, 0))
    if not times.size:
        return head
    buf = np.concatenate(flat)
    offs = np.concatenate([[0], np.cumsum(lens)[:-1]])
    order = np.argsort(times, kind="stable")
    starts, ln = offs[order], lens[order]
    out_pos = np.concatenate([[0], np.cumsum(ln)[:-1]])
    idx = np.repeat(starts - out_pos, ln) + np.arange(int(ln.sum()))
    return head + buf[idx].tobytes()


def write_ulog(log: FlightLog, path: str | Path) -> Path:
    """Write ``log`` as a ULog at ``path`` atomically (a temporary file renamed into place)."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.partial")
    tmp.write_bytes(ulog_bytes(log))
    os.replace(tmp, p)
    return p


def ulog_path_for(tlog: str | Path, sysid: int, n_vehicles: int) -> Path:
    """``flight.tlog`` -> ``flight.ulg`` (one vehicle) or ``flight_sys{N}.ulg`` (several)."""
    p = Path(tlog)
    stem = p.name[:-len(".tlog")] if p.name.endswith(".tlog") else p.name
    return p.with_name(f"{stem}.ulg" if n_vehicles == 1 else f"{stem}_sys{sysid}.ulg")


def ulogs_beside(tlog: str | Path) -> list[Path]:
    """Write one ULog per vehicle of a (possibly rotated) tlog beside it; returns the paths.
    Raises :class:`gcs_tools.logs.mavlog.LogFormatError` if it has no vehicle telemetry."""
    from gcs_tools.logs.mavlog import read_mavlink_log

    logs, _ = read_mavlink_log(tlog)
    return [write_ulog(g, ulog_path_for(tlog, g.sysid, len(logs))) for g in logs]
