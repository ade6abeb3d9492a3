"""MAVLink telemetry log (``.tlog``, PX4, ArduPilot or this project) -> one FlightLog per vehicle.

Payloads are decoded column-wise (one numpy structured array per message type) with the
layouts of pymavlink's ``ardupilotmega`` dialect, which includes ``common``: what PX4, ArduPilot
and this project send. Messages of other dialects are counted, not decoded.

Vehicle clock. Series come with their own boot-clock stamps (``time_boot_ms``; ``time_usec``
of ACTUATOR_OUTPUT_STATUS and SERVO_OUTPUT_RAW). Messages without one (HEARTBEAT, STATUSTEXT,
NAV_CONTROLLER_OUTPUT, SYS_STATUS, GPS_RAW_INT, MISSION_ITEM_REACHED, COMMAND_ACK) are put at
the vehicle time of the last ``time_boot_ms`` message the same vehicle sent before them in the
log (the first one after, at the start): a vehicle sends in its own time order, so this holds
whatever the log's wall stamps say (lockstep SITL faster than real time, bursts, a paused
logger), to within one telemetry period. A log spanning reboots (``time_boot_ms`` going back
by more than :data:`REBOOT_JUMP_S`) is reviewed from the last boot on, and says so.

Sources (what becomes which :mod:`gcs_tools.logs.flightlog` track): LOCAL_POSITION_NED
(position; else GLOBAL_POSITION_INT about its first fix), ATTITUDE, ATTITUDE_TARGET,
POSITION_TARGET_LOCAL_NED (LOCAL_NED frame; type_mask's ignored axes NaN),
POSITION_TARGET_GLOBAL_INT (into the local frame through the LOCAL/GLOBAL_POSITION_INT pair),
NAV_CONTROLLER_OUTPUT (nav_error; nav_roll/pitch/bearing as the attitude setpoint when there is
no ATTITUDE_TARGET), ACTUATOR_OUTPUT_STATUS (physical units, this project) or SERVO_OUTPUT_RAW
(PWM), GPS_RAW_INT, SYS_STATUS (battery), NAMED_VALUE_FLOAT, PARAM_VALUE, AUTOPILOT_VERSION,
HEARTBEAT of the autopilot component (modes by :mod:`gcs_tools.logs.modes`, arming),
STATUSTEXT (chunks joined), MISSION_ITEM_REACHED, COMMAND_ACK.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs_tools.logs import modes as modes_mod
from gcs_tools.logs.flightlog import FlightLog, Track
from gcs_tools.logs.tlog import TlogIndex, TlogReport, scan_tlog_set

M = mavlink
_NP = {"Q": "<u8", "q": "<i8", "I": "<u4", "i": "<i4", "H": "<u2", "h": "<i2", "B": "u1",
       "b": "i1", "f": "<f4", "d": "<f8", "c": "S1"}
EARTH_RADIUS_M = 6371000.0
# messages with a time_boot_ms field: the vehicle clock of the records around them
_DTYPES: dict[int, np.dtype] = {}
_SEVERITY = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")


class LogFormatError(ValueError):
    """The file is not a log this reader can read; the message is one line."""


def message_dtype(msgid: int) -> np.dtype:
    """numpy structured dtype of a message's full (untruncated) wire payload, from pymavlink."""
    dt = _DTYPES.get(msgid)
    if dt is not None:
        return dt
    cls = mavlink.mavlink_map[msgid]
    tokens = re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format.lstrip("<"))
    fields = []
    for name, (count, code) in zip(cls.ordered_fieldnames, tokens, strict=True):
        if code == "s":
            fields.append((name, f"S{count}"))
        elif count and int(count) > 1:
            fields.append((name, _NP[code], (int(count),)))
        else:
            fields.append((name, _NP[code]))
    dt = np.dtype(fields)
    if dt.itemsize != cls.unpacker.size:  # pragma: no cover - a pymavlink layout we misread
        raise LogFormatError(f"{cls.msgname}: cannot map wire format {cls.unpacker.format}")
    _DTYPES[msgid] = dt
    return dt


def _text(raw: bytes) -> str:
    return raw.split(b"\0")[0].decode("utf-8", "replace")


def geodetic_to_ned(lat_deg, lon_deg, alt_m, origin) -> np.ndarray:
    """(N, 3) local NED of geodetic points about ``origin = (lat_deg, lon_deg, alt_m)``: the
    azimuthal-equidistant projection of :func:`glmav.frames.geodetic_to_ned`, on arrays."""
    lat, lon = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
    lat0, lon0 = np.radians(origin[0]), np.radians(origin[1])
    sl, cl, sl0, cl0 = np.sin(lat), np.cos(lat), np.sin(lat0), np.cos(lat0)
    cdl = np.cos(lon - lon0)
    c = np.arccos(np.clip(sl0 * sl + cl0 * cl * cdl, -1.0, 1.0))
    k = np.where(c > 1e-12, c / np.where(c > 1e-12, np.sin(c), 1.0), 1.0)
    n = k * (cl0 * sl - sl0 * cl * cdl) * EARTH_RADIUS_M
    e = k * cl * np.sin(lon - lon0) * EARTH_RADIUS_M
    return np.column_stack([n, e, origin[2] - np.asarray(alt_m, float)])


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw (ZYX) of (N, 4) quaternions w, x, y, z (body FRD -> NED)."""
    w, x, y, z = (np.asarray(q[:, k], float) for k in range(4))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def decode_records(idx: TlogIndex, recs: np.ndarray, msgid: int) -> np.ndarray:
    """Decode records ``recs`` of ``idx`` (all of message ``msgid``) into a structured array,
    gathered straight from the file's bytes (MAVLink 2 truncated payloads zero-extended)."""
    dt = message_dtype(msgid)
    size = dt.itemsize
    start = idx.payload_start()[recs]
    plen = idx.payload_len()[recs]
    cols = np.arange(size)
    rows = idx.buf[np.minimum(start[:, None] + cols, idx.buf.size - 1)]
    if recs.size and plen.min() < size:
        rows[cols >= plen[:, None]] = 0
    return np.ascontiguousarray(rows).view(dt).reshape(-1)


class _Vehicle:
    """One system's records: record numbers (in log order) grouped by message id."""

    def __init__(self, sysid: int, idx: TlogIndex, recs: np.ndarray):
        self.sysid = sysid
        self.idx = idx
        msg = idx.msgid[recs]
        order = np.argsort(msg, kind="stable")
        ids, first = np.unique(msg[order], return_index=True)
        bounds = [*first[1:], order.size]
        self.index: dict[int, np.ndarray] = {
            int(m): recs[order[a:b]] for m, a, b in zip(ids, first, bounds, strict=True)
            if int(m) in mavlink.mavlink_map}
        self.payloads = self.index  # the message ids present
        self._cols: dict[int, np.ndarray] = {}
        self.clock_idx = np.zeros(0, dtype=np.int64)
        self.clock_t = np.zeros(0)

    def col(self, msgid: int) -> np.ndarray | None:
        if msgid not in self.index:
            return None
        if msgid not in self._cols:
            self._cols[msgid] = decode_records(self.idx, self.index[msgid], msgid)
        return self._cols[msgid]

    def build_clock(self) -> None:
        idx, ts = [], []
        for msgid in self.payloads:
            if "time_boot_ms" in message_dtype(msgid).names:
                idx.append(self.index[msgid])
                ts.append(self.col(msgid)["time_boot_ms"] * 1e-3)
        if idx:
            i, t = np.concatenate(idx), np.concatenate(ts)
            order = np.argsort(i, kind="stable")
            self.clock_idx, self.clock_t = i[order], t[order]

    def times(self, msgid: int) -> np.ndarray:
        """Vehicle time of every record of ``msgid`` by the record-order clock (module doc)."""
        idx = self.index[msgid]
        if self.clock_t.size == 0:
            return np.full(idx.size, np.nan)
        k = np.searchsorted(self.clock_idx, idx, side="left") - 1
        return self.clock_t[np.clip(k, 0, self.clock_t.size - 1)]


def _position(v: _Vehicle, log: FlightLog) -> None:
    pos = v.col(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
    if pos is not None:
        log.tracks["position"] = Track(pos["time_boot_ms"] * 1e-3,
                                       {k: pos[k].astype(float)
                                        for k in ("x", "y", "z", "vx", "vy", "vz")})
    g = v.col(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    if g is not None and g.size:
        if pos is None:
            origin = (g["lat"][0] * 1e-7, g["lon"][0] * 1e-7, g["alt"][0] * 1e-3)
            ned = geodetic_to_ned(g["lat"] * 1e-7, g["lon"] * 1e-7, g["alt"] * 1e-3, origin)
            log.tracks["position"] = Track(g["time_boot_ms"] * 1e-3, {
                "x": ned[:, 0], "y": ned[:, 1], "z": ned[:, 2], "vx": g["vx"] * 1e-2,
                "vy": g["vy"] * 1e-2, "vz": g["vz"] * 1e-2})
            log.notes.append("position from GLOBAL_POSITION_INT, NED about its first fix "
                             "(no LOCAL_POSITION_NED)")
        if M.MAVLINK_MSG_ID_GPS_RAW_INT not in v.payloads:
            log.tracks["gps"] = Track(g["time_boot_ms"] * 1e-3, {
                "lat": g["lat"] * 1e-7, "lon": g["lon"] * 1e-7, "alt": g["alt"] * 1e-3,
                "fix_type": np.full(g.size, np.nan), "satellites": np.full(g.size, np.nan)})


def _local_origin(v: _Vehicle, log: FlightLog):
    """(lat_deg, lon_deg, alt_amsl_m, home_alt_amsl_m) of the local frame, from the first
    GLOBAL_POSITION_INT and the local position at its time; None without both."""
    g = v.col(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT)
    if g is None or not g.size or not log.has("position"):
        return None
    pos = log.tracks["position"]
    tg = g["time_boot_ms"][0] * 1e-3
    p = [np.interp(tg, pos.t, pos[k]) for k in ("x", "y", "z")]
    lat0, lon0 = np.radians(g["lat"][0] * 1e-7), np.radians(g["lon"][0] * 1e-7)
    # shift the fix back by -p (small distances: the local tangent plane)
    lat = np.degrees(lat0 - p[0] / EARTH_RADIUS_M)
    lon = np.degrees(lon0 - p[1] / (EARTH_RADIUS_M * np.cos(lat0)))
    alt = g["alt"][0] * 1e-3 + p[2]
    return lat, lon, alt, (g["alt"][0] - g["relative_alt"][0]) * 1e-3


def _setpoints(v: _Vehicle, log: FlightLog) -> None:
    tgt = v.col(M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED)
    if tgt is not None:
        ok = np.isin(tgt["coordinate_frame"], (0, M.MAV_FRAME_LOCAL_NED))
        if not ok.all():
            log.notes.append(f"{np.count_nonzero(~ok)} POSITION_TARGET_LOCAL_NED in frames "
                             f"{sorted(set(tgt['coordinate_frame'][~ok].tolist()))} left out")
        tgt = tgt[ok]
        if tgt.size:
            cols = {k: np.where(tgt["type_mask"] & (1 << b), np.nan, tgt[k].astype(float))
                    for b, k in enumerate(("x", "y", "z"))}
            cols["yaw"] = np.where(tgt["type_mask"] & (1 << 10), np.nan, tgt["yaw"].astype(float))
            log.tracks["position_setpoint"] = Track(tgt["time_boot_ms"] * 1e-3, cols)
    gt = v.col(M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT)
    if gt is not None and "position_setpoint" not in log.tracks:
        origin = _local_origin(v, log)
        if origin is None:
            log.notes.append("POSITION_TARGET_GLOBAL_INT without GLOBAL_POSITION_INT and a local "
                             "position: not converted")
        else:
            rel = np.isin(gt["coordinate_frame"], (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                    M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                                    M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
            alt = gt["alt"].astype(float) + np.where(rel, origin[3], 0.0)
            ned = geodetic_to_ned(gt["lat_int"] * 1e-7, gt["lon_int"] * 1e-7, alt, origin[:3])
            mask = gt["type_mask"]
            cols = {k: np.where(mask & (1 << b), np.nan, ned[:, b])
                    for b, k in enumerate(("x", "y", "z"))}
            cols["yaw"] = np.where(mask & (1 << 10), np.nan, gt["yaw"].astype(float))
            log.tracks["position_setpoint"] = Track(gt["time_boot_ms"] * 1e-3, cols)
            log.notes.append("position setpoint from POSITION_TARGET_GLOBAL_INT, in the local "
                             "frame through GLOBAL_POSITION_INT")
    at = v.col(M.MAVLINK_MSG_ID_ATTITUDE_TARGET)
    if at is not None and at.size:
        t = at["time_boot_ms"] * 1e-3
        mask = at["type_mask"]
        if not np.all(mask & 0x80):
            eta = euler_from_quat(at["q"])
            eta[(mask & 0x80) != 0] = np.nan
            log.tracks["attitude_setpoint"] = Track(t, {"roll": eta[:, 0], "pitch": eta[:, 1],
                                                        "yaw": eta[:, 2]})
        if not np.all((mask & 0x07) == 0x07):
            log.tracks["rates_setpoint"] = Track(t, {
                k: np.where(mask & (1 << b), np.nan, at[f"body_{k}_rate"].astype(float))
                for b, k in enumerate(("roll", "pitch", "yaw"))})
    nav = v.col(M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT)
    if nav is not None and nav.size:
        t = v.times(M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT)
        log.tracks["nav_error"] = Track(t, {"alt_error": nav["alt_error"].astype(float),
                                            "xtrack_error": nav["xtrack_error"].astype(float)})
        if "attitude_setpoint" not in log.tracks:
            log.tracks["attitude_setpoint"] = Track(t, {
                "roll": np.radians(nav["nav_roll"].astype(float)),
                "pitch": np.radians(nav["nav_pitch"].astype(float)),
                "yaw": np.angle(np.exp(1j * np.radians(nav["nav_bearing"].astype(float))))})


def _actuators(v: _Vehicle, log: FlightLog) -> None:
    act = v.col(M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS)
    if act is not None:
        act = act[act["active"] > 0]
    if act is not None and act.size:
        n = int(act["active"].max())
        a = act["actuator"][:, :n].astype(float)
        log.tracks["actuators"] = Track(act["time_usec"] * 1e-6,
                                        {f"c{k}": a[:, k] for k in range(n)})
        log.actuator_unit = "physical (ACTUATOR_OUTPUT_STATUS)"
        if n == 4:  # this project's coaxial vehicle
            log.actuator_labels = ["Omega1 [rad/s]", "Omega2 [rad/s]", "delta_cx [rad]",
                                   "delta_cy [rad]"]
        return
    srv = v.col(M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
    if srv is not None and srv.size:
        srv = srv[srv["port"] == 0]
        names = [f"servo{k}_raw" for k in range(1, 17)]
        used = [k for k, nm in enumerate(names) if np.any(srv[nm] > 0)]
        if used:
            log.tracks["actuators"] = Track(srv["time_usec"] * 1e-6, {
                f"c{k}": srv[names[k]].astype(float) for k in used})
            log.actuator_unit = "PWM us (SERVO_OUTPUT_RAW)"
            log.actuator_labels = [f"servo{k + 1}" for k in used]


def _status(v: _Vehicle, log: FlightLog) -> None:
    gps = v.col(M.MAVLINK_MSG_ID_GPS_RAW_INT)
    if gps is not None and gps.size:
        log.tracks["gps"] = Track(v.times(M.MAVLINK_MSG_ID_GPS_RAW_INT), {
            "lat": gps["lat"] * 1e-7, "lon": gps["lon"] * 1e-7, "alt": gps["alt"] * 1e-3,
            "fix_type": gps["fix_type"].astype(float),
            "satellites": np.where(gps["satellites_visible"] == 255, np.nan,
                                   gps["satellites_visible"].astype(float))})
    ss = v.col(M.MAVLINK_MSG_ID_SYS_STATUS)
    if ss is not None and ss.size:
        volt = np.where(ss["voltage_battery"] == 0xFFFF, np.nan, ss["voltage_battery"] * 1e-3)
        rem = np.where(ss["battery_remaining"] < 0, np.nan, ss["battery_remaining"] * 1e-2)
        if np.isfinite(volt).any() or np.isfinite(rem).any():
            log.tracks["battery"] = Track(v.times(M.MAVLINK_MSG_ID_SYS_STATUS),
                                          {"voltage": volt, "remaining": rem})
    nv = v.col(M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT)
    if nv is not None and nv.size:
        names = np.char.decode(np.char.rstrip(nv["name"], b"\0"), "ascii", "replace")
        for name in np.unique(names):
            sel = nv[names == name]
            log.tracks[f"named.{name}"] = Track(sel["time_boot_ms"] * 1e-3,
                                                {"value": sel["value"].astype(float)})
    pv = v.col(M.MAVLINK_MSG_ID_PARAM_VALUE)
    if pv is not None:
        for name, value in zip(pv["param_id"], pv["param_value"], strict=True):
            log.params[_text(name)] = float(value)
    ver = v.col(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    if ver is not None and ver.size:
        r = ver[-1]
        sw = int(r["flight_sw_version"])
        log.identity["flight_sw_version"] = f"{sw >> 24}.{(sw >> 16) & 0xFF}.{(sw >> 8) & 0xFF}"
        log.identity["board_version"] = str(int(r["board_version"]))
        log.identity["vendor_id / product_id"] = f"{int(r['vendor_id'])} / {int(r['product_id'])}"
        log.identity["uid"] = f"{int(r['uid']):016x}"


def _heartbeats(v: _Vehicle, log: FlightLog) -> None:
    hb = v.col(M.MAVLINK_MSG_ID_HEARTBEAT)
    if hb is None or not hb.size:
        log.notes.append("no HEARTBEAT: no mode timeline")
        return
    t = v.times(M.MAVLINK_MSG_ID_HEARTBEAT)
    comp = v.idx.compid[v.index[M.MAVLINK_MSG_ID_HEARTBEAT]]
    keep = hb["autopilot"] != M.MAV_AUTOPILOT_INVALID
    if not keep.any():
        return
    # one autopilot's modes: component 1 (MAV_COMP_ID_AUTOPILOT1) if it sent any, else the most
    # frequent sender (a companion computer's own HEARTBEAT must not flip the timeline)
    ids, counts = np.unique(comp[keep], return_counts=True)
    chosen = 1 if 1 in ids else int(ids[np.argmax(counts)])
    keep &= comp == chosen
    hb, t = hb[keep], t[keep]
    ap, typ = int(hb["autopilot"][0]), int(hb["type"][0])
    log.autopilot = modes_mod.autopilot_name(ap)
    entry = M.enums["MAV_TYPE"].get(typ)
    log.vehicle_type = entry.name if entry is not None else str(typ)
    log.identity["autopilot"] = log.autopilot
    log.identity["type"] = log.vehicle_type
    state = np.column_stack([hb["base_mode"], hb["custom_mode"], hb["system_status"]])
    change = np.ones(len(hb), dtype=bool)
    change[1:] = np.any(state[1:] != state[:-1], axis=1)
    last_armed = None
    last_status = None
    for k in np.flatnonzero(change):
        base, custom, status = (int(x) for x in state[k])
        tk = float(t[k])
        name = modes_mod.mode_name(int(hb["autopilot"][k]), int(hb["type"][k]), base, custom)
        if not log.modes or log.modes[-1][1] != name:
            log.modes.append((tk, name))
        armed = bool(base & M.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed != last_armed:
            log.armed.append((tk, armed))
            if last_armed is not None:
                log.events.append((tk, "[INFO] Armed" if armed else "[INFO] Disarmed"))
            last_armed = armed
        if status != last_status and last_status is not None:
            entry = M.enums["MAV_STATE"].get(status)
            log.events.append((tk, f"[NOTICE] system status {entry.name if entry else status}"))
        last_status = status


def _messages(v: _Vehicle, log: FlightLog) -> None:
    st = v.col(M.MAVLINK_MSG_ID_STATUSTEXT)
    if st is not None:
        t = v.times(M.MAVLINK_MSG_ID_STATUSTEXT)
        chunks: dict[int, list[str]] = {}
        for k in range(st.size):
            sev, raw, tid = int(st["severity"][k]), bytes(st["text"][k]), int(st["id"][k])
            text = _text(raw)
            if tid:
                chunks.setdefault(tid, []).append(text)
                if len(raw.rstrip(b"\0")) == 50:
                    continue
                text = "".join(chunks.pop(tid))
            level = _SEVERITY[sev] if sev < len(_SEVERITY) else str(sev)
            log.events.append((float(t[k]), f"[{level}] {text}"))
    mir = v.col(M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED)
    if mir is not None:
        for tk, seq in zip(v.times(M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED), mir["seq"],
                           strict=True):
            log.events.append((float(tk), f"[INFO] Mission item {int(seq)} reached"))
    ack = v.col(M.MAVLINK_MSG_ID_COMMAND_ACK)
    if ack is not None:
        for tk, cmd, res in zip(v.times(M.MAVLINK_MSG_ID_COMMAND_ACK), ack["command"],
                                ack["result"], strict=True):
            c = M.enums["MAV_CMD"].get(int(cmd))
            r = M.enums["MAV_RESULT"].get(int(res))
            log.events.append((float(tk), f"[INFO] COMMAND_ACK {c.name if c else int(cmd)}: "
                                          f"{r.name if r else int(res)}"))
    log.events.sort(key=lambda e: e[0])


REBOOT_JUMP_S = 2.0  # time_boot_ms going back further than this, in log order: a new boot
_VEHICLE_MSGS = (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                 M.MAVLINK_MSG_ID_ATTITUDE)


def flight_logs(idx: TlogIndex, report: TlogReport, path: str = "") -> list[FlightLog]:
    """One FlightLog per system that sent vehicle telemetry (position or attitude)."""
    out = []
    numbers = np.arange(len(idx))
    for sysid in np.unique(idx.sysid).tolist():
        recs = numbers[idx.sysid == sysid]
        v = _Vehicle(sysid, idx, recs)
        if not any(m in v.payloads for m in _VEHICLE_MSGS):
            continue
        v.build_clock()
        restarts = np.flatnonzero(np.diff(v.clock_t) < -REBOOT_JUMP_S)
        note = None
        if restarts.size:  # the vehicle rebooted: one boot's clock, the last one
            first = v.clock_idx[restarts[-1] + 1]
            v = _Vehicle(sysid, idx, recs[recs >= first])
            v.build_clock()
            note = (f"the vehicle clock restarted {restarts.size} time(s) (a reboot): reviewing "
                    f"the last boot, from log record {int(first)}")
        log = FlightLog("tlog", path, sysid)
        if note:
            log.notes.append(note)
        _position(v, log)
        att = v.col(M.MAVLINK_MSG_ID_ATTITUDE)
        if att is not None:
            log.tracks["attitude"] = Track(att["time_boot_ms"] * 1e-3, {
                k: att[k].astype(float)
                for k in ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed")})
        _setpoints(v, log)
        _actuators(v, log)
        _status(v, log)
        _heartbeats(v, log)
        _messages(v, log)
        if report.bytes_skipped:
            log.notes.append(f"corrupted log: skipped {report.bytes_skipped} bytes in "
                             f"{report.skip_events} place(s) (truncated tail "
                             f"{report.truncated_tail_bytes} bytes)")
        if report.unknown_msgid_records:
            log.notes.append(f"{report.unknown_msgid_records} records with message ids unknown "
                             "to the ardupilotmega dialect were not decoded")
        out.append(log)
    return out


def read_mavlink_log(path: str | Path) -> tuple[list[FlightLog], TlogReport]:
    """Read a (possibly rotated) tlog; LogFormatError if no vehicle telemetry is in it."""
    idx, report = scan_tlog_set(path)
    logs = flight_logs(idx, report, str(path))
    if not logs:
        extra = ""
        if report.unknown_msgid_records:
            extra = (f"; {report.unknown_msgid_records} records with message ids unknown to the "
                     "ardupilotmega dialect (another dialect?)")
        raise LogFormatError(f"{path}: no vehicle telemetry (LOCAL_POSITION_NED, "
                             f"GLOBAL_POSITION_INT or ATTITUDE) in {report.records} records; "
                             f"{report.bytes_skipped} bytes skipped{extra}")
    return logs, report
