"""PX4 ULog (``.ulg``) -> FlightLog, through pyulog (the PX4 project's own parser).

Topics (instance 0) -> tracks: vehicle_local_position (position), vehicle_attitude ``q`` and
vehicle_angular_velocity ``xyz`` (attitude, rates), vehicle_attitude_setpoint ``q_d``,
vehicle_rates_setpoint, trajectory_setpoint ``position``/``yaw`` (else
vehicle_local_position_setpoint), actuator_outputs (``noutputs`` channels; else actuator_motors),
vehicle_gps_position / sensor_gps, battery_status, vehicle_status (``nav_state`` ->
:func:`gcs_tools.logs.modes.nav_state_name`, ``arming_state``). Logged messages and PX4 events
(decoded with the event metadata the log carries; nothing is fetched) are the events;
parameters and the ``sys_name``/``ver_*`` info the identity. Times: the ULog ``timestamp`` (the
vehicle's boot clock, microseconds) in seconds. A truncated or corrupt file reviews with what
pyulog read, and says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs_tools.logs.flightlog import FlightLog, Track
from gcs_tools.logs.mavlog import LogFormatError, euler_from_quat
from gcs_tools.logs.modes import nav_state_name

TOPICS = ("vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity",
          "vehicle_attitude_setpoint", "vehicle_rates_setpoint", "trajectory_setpoint",
          "vehicle_local_position_setpoint", "actuator_outputs", "actuator_motors",
          "vehicle_gps_position", "sensor_gps", "battery_status", "vehicle_status",
          "debug_key_value")
ARMING_STATE_ARMED = 2  # vehicle_status.arming_state (v1.14)


def _topic(ulog, name: str):
    for d in ulog.data_list:
        if d.name == name and d.multi_id == 0 and len(d.data["timestamp"]):
            return d.data
    return None


def _vec(d, base: str, n: int) -> np.ndarray:
    return np.column_stack([d[f"{base}[{k}]"].astype(float) for k in range(n)])


def _events(ulog, log: FlightLog) -> None:
    for m in ulog.logged_messages:
        log.events.append((m.timestamp * 1e-6, f"[{m.log_level_str()}] {m.message}"))
    for tagged in ulog.logged_messages_tagged.values():
        for m in tagged:
            log.events.append((m.timestamp * 1e-6, f"[{m.log_level_str()}] {m.message}"))
    try:
        from pyulog.px4_events import PX4Events

        ev = PX4Events()
        ev.set_default_json_definitions_cb(lambda _already: None)  # offline: the log's own
        for t_us, level, text in ev.get_logged_events(ulog):
            log.events.append((int(t_us) * 1e-6, f"[{level}] {text}"))
    except Exception as exc:  # noqa: BLE001 - events are optional; say why they are missing
        log.notes.append(f"PX4 events not decoded: {type(exc).__name__}")
    log.events.sort(key=lambda e: e[0])


_ULOG_TYPES = frozenset(b"BFIMPQADLCORS")  # message types of the ULog format


def ulog_damage(data: bytes) -> str | None:
    """A one-line account of where a ULog's message stream breaks (a message running past the
    end, an unknown message type), None if it walks cleanly to the end."""
    n, i = len(data), 16
    while i + 3 <= n:
        size, kind = data[i] | (data[i + 1] << 8), data[i + 2]
        if kind not in _ULOG_TYPES:
            return f"unknown ULog message type {kind:#04x} at byte {i}"
        if i + 3 + size > n:
            return f"truncated: the last message (at byte {i}) runs past the end of the file"
        i += 3 + size
    if i != n:
        return f"truncated: {n - i} bytes of an incomplete message header at the end"
    return None


def read_ulog(path: str | Path) -> list[FlightLog]:
    """One FlightLog from a ULog; LogFormatError (one line) if pyulog cannot read it."""
    from pyulog import ULog

    try:
        ulog = ULog(str(path), None, True)
    except Exception as exc:  # noqa: BLE001 - pyulog raises assorted types on a bad file
        raise LogFormatError(f"{path}: not a readable ULog ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else 'no detail'})") from None
    log = FlightLog("ulog", str(path), 1)
    info = ulog.msg_info_dict
    log.autopilot = str(info.get("sys_name", "PX4"))
    for key in ("sys_name", "ver_hw", "ver_sw", "ver_sw_release", "sys_os_name", "sys_uuid"):
        if key in info:
            log.identity[key] = str(info[key])
    log.params = {k: float(v) for k, v in ulog.initial_parameters.items()}
    damage = ulog_damage(Path(path).read_bytes())
    if ulog.file_corruption or damage:
        log.notes.append(f"ULog file corrupt or truncated ({damage or 'pyulog found corruption'})"
                         ": reviewed what pyulog could read")
    d = _topic(ulog, "vehicle_local_position")
    if d is not None:
        log.tracks["position"] = Track(d["timestamp"] * 1e-6, {
            k: d[k].astype(float) for k in ("x", "y", "z", "vx", "vy", "vz")})
    d = _topic(ulog, "vehicle_attitude")
    if d is not None:
        eta = euler_from_quat(_vec(d, "q", 4))
        cols = {"roll": eta[:, 0], "pitch": eta[:, 1], "yaw": eta[:, 2]}
        t = d["timestamp"] * 1e-6
        w = _topic(ulog, "vehicle_angular_velocity")
        if w is not None:
            tw = w["timestamp"] * 1e-6
            for k, name in enumerate(("rollspeed", "pitchspeed", "yawspeed")):
                cols[name] = np.interp(t, tw, w[f"xyz[{k}]"].astype(float))
        log.tracks["attitude"] = Track(t, cols)
    d = _topic(ulog, "vehicle_attitude_setpoint")
    if d is not None:
        eta = euler_from_quat(_vec(d, "q_d", 4))
        log.tracks["attitude_setpoint"] = Track(d["timestamp"] * 1e-6, {
            "roll": eta[:, 0], "pitch": eta[:, 1], "yaw": eta[:, 2]})
    d = _topic(ulog, "vehicle_rates_setpoint")
    if d is not None:
        log.tracks["rates_setpoint"] = Track(d["timestamp"] * 1e-6, {
            k: d[k].astype(float) for k in ("roll", "pitch", "yaw")})
    d = _topic(ulog, "trajectory_setpoint")
    if d is not None:
        p = _vec(d, "position", 3)
        log.tracks["position_setpoint"] = Track(d["timestamp"] * 1e-6, {
            "x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "yaw": d["yaw"].astype(float)})
    d = _topic(ulog, "vehicle_local_position_setpoint")
    if d is not None and not (log.has("position_setpoint") and np.isfinite(
            log.tracks["position_setpoint"]["x"]).any()):
        log.tracks["position_setpoint"] = Track(d["timestamp"] * 1e-6, {
            k: d[k].astype(float) for k in ("x", "y", "z", "yaw")})
    d = _topic(ulog, "actuator_outputs")
    if d is not None:
        n = max(1, int(np.max(d["noutputs"])))
        n = min(n, sum(1 for k in d if k.startswith("output[")))
        log.tracks["actuators"] = Track(d["timestamp"] * 1e-6, {
            f"c{k}": d[f"output[{k}]"].astype(float) for k in range(n)})
        log.actuator_unit = "actuator_outputs (PWM us or the output driver's unit)"
        log.actuator_labels = [f"output[{k}]" for k in range(n)]
    elif (d := _topic(ulog, "actuator_motors")) is not None:
        n = sum(1 for k in d if k.startswith("control["))
        used = [k for k in range(n) if np.isfinite(d[f"control[{k}]"]).any()]
        log.tracks["actuators"] = Track(d["timestamp"] * 1e-6, {
            f"c{k}": d[f"control[{k}]"].astype(float) for k in used})
        log.actuator_unit = "actuator_motors (normalised 0..1)"
        log.actuator_labels = [f"control[{k}]" for k in used]
    d = _topic(ulog, "vehicle_gps_position") or _topic(ulog, "sensor_gps")
    if d is not None:
        log.tracks["gps"] = Track(d["timestamp"] * 1e-6, {
            "lat": d["latitude_deg"].astype(float), "lon": d["longitude_deg"].astype(float),
            "alt": d["altitude_msl_m"].astype(float), "fix_type": d["fix_type"].astype(float),
            "satellites": d["satellites_used"].astype(float)})
    d = _topic(ulog, "battery_status")
    if d is not None:
        log.tracks["battery"] = Track(d["timestamp"] * 1e-6, {
            "voltage": d["voltage_v"].astype(float), "remaining": d["remaining"].astype(float)})
    d = _topic(ulog, "debug_key_value")
    if d is not None:
        keys = np.char.decode(np.asarray([bytes(bytearray(r)) for r in _vec(d, "key", 10)
                                          .astype(np.uint8)]).astype("S10"), "ascii", "replace")
        keys = np.char.rstrip(keys, "\0")
        for name in np.unique(keys):
            sel = keys == name
            log.tracks[f"named.{name}"] = Track(d["timestamp"][sel] * 1e-6,
                                                {"value": d["value"][sel].astype(float)})
    d = _topic(ulog, "vehicle_status")
    if d is not None:
        t = d["timestamp"] * 1e-6
        last_armed = None
        for tk, nav, arm in zip(t, d["nav_state"], d["arming_state"], strict=True):
            name = nav_state_name(int(nav))
            if not log.modes or log.modes[-1][1] != name:
                log.modes.append((float(tk), name))
            armed = int(arm) == ARMING_STATE_ARMED
            if armed != last_armed:
                log.armed.append((float(tk), armed))
                last_armed = armed
    else:
        log.notes.append("no vehicle_status: no mode timeline")
    _events(ulog, log)
    if not log.tracks:
        raise LogFormatError(f"{path}: a ULog without vehicle telemetry (none of "
                             f"{', '.join(TOPICS[:3])} ...)")
    return [log]
