"""Review a flight log: ``.tlog`` -> time series, tracking metrics, figures, one HTML report.

Telemetry contract this relies on (what the autopilot sends, PX4-style, MAVLink 2):

=========================== ==================================================================
LOCAL_POSITION_NED          measured p, v (NED, m, m/s); its ``time_boot_ms`` stamps the series
POSITION_TARGET_LOCAL_NED   the reference p_d (x, y, z) and psi_d (``yaw``); linearly interpolated
                            onto the position stamps (yaw unwrapped first)
ATTITUDE                    phi, theta, psi (roll, pitch, yaw), interpolated likewise
ACTUATOR_OUTPUT_STATUS      ``active == 4``, ``actuator[0..3]`` = Omega1 (rad/s), Omega2 (rad/s),
                            delta_cx (rad), delta_cy (rad): **physical units, not PWM**
NAMED_VALUE_FLOAT           controller internals by name (``TZ``, ``SAT`` = 1.0 when the
                            allocation saturated in the last period); held (zero-order)
HEARTBEAT, STATUSTEXT,      listed in the report; timed by the log stamps mapped onto the
MISSION_ITEM_REACHED        vehicle clock
=========================== ==================================================================

Time is the vehicle's boot clock (``time_boot_ms``, ``time_usec``), not the log stamps, so
lockstep SITL running faster or slower than real time reviews correctly; the series' ``t_s`` is
zero at the first position sample that has a reference on both sides. Every vehicle (system id)
that sent LOCAL_POSITION_NED is reviewed unless ``sysid`` picks one. A rotated log (``LOG``,
``LOG.1``, ... as ``glmav-gcs log --rotate-mb/--rotate-s`` writes it) is read whole. Output
in ``out_dir``: ``report.html`` (PNGs referenced beside it), ``sys{N}_*.png``; with
``write_json`` ``metrics.json`` (one vehicle) or ``metrics_sys{N}.json`` (several); with
``write_csv`` ``series_sys{N}.csv``. Payloads are decoded column-wise with pymavlink's message
layouts.
"""

from __future__ import annotations

import argparse
import html
import math
import re
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.vehicle import load_nominal_vehicle
from gcs_tools.logs.figures import tracking_figures
from gcs_tools.logs.metrics import tracking_metrics, write_metrics_json
from gcs_tools.logs.tlog import TlogReport, read_tlog_set
from glmav.config import ConfigError

ID_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
ID_POSITION_TARGET = mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
ID_ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
ID_ACTUATOR_OUTPUT_STATUS = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS
ID_NAMED_VALUE_FLOAT = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
ID_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
ID_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
ID_MISSION_ITEM_REACHED = mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED
_NP = {"Q": "<u8", "q": "<i8", "I": "<u4", "i": "<i4", "H": "<u2", "h": "<i2", "B": "u1",
       "b": "i1", "f": "<f4", "d": "<f8", "c": "S1"}
SERIES_COLUMNS = ("t_s", "t_boot_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                  "x_d_m", "y_d_m", "z_d_m", "psi_d_rad", "phi_rad", "theta_rad", "psi_rad",
                  "omega1_rad_s", "omega2_rad_s", "delta_cx_rad", "delta_cy_rad", "sat")


class ReviewError(ValueError):
    """The log cannot be reviewed (missing file, no vehicle, no reference ...); one line."""


def message_dtype(msgid: int) -> np.dtype:
    """numpy structured dtype of a message's full (untruncated) wire payload, from pymavlink."""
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
        raise ReviewError(f"{cls.msgname}: cannot map wire format {cls.unpacker.format}")
    return dt


def decode_column(payloads: list[bytes], msgid: int) -> np.ndarray:
    """Decode payloads of one message type into a structured array (zero-extends MAVLink 2)."""
    dt = message_dtype(msgid)
    size = dt.itemsize
    buf = b"".join(pl[:size] + bytes(size - len(pl)) if len(pl) != size else pl
                   for pl in payloads)
    return np.frombuffer(buf, dtype=dt)


@dataclass
class VehicleSeries:
    """One vehicle's series on the position stamps (SI, NED); absent sources are None."""

    sysid: int
    t_s: np.ndarray
    t_boot_s: np.ndarray
    p: np.ndarray
    v: np.ndarray
    p_d: np.ndarray
    psi_d: np.ndarray
    eta: np.ndarray
    actuators: np.ndarray | None  # (N, 4): Omega1, Omega2, delta_cx, delta_cy
    saturated: np.ndarray | None
    named: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def table(self) -> np.ndarray:
        n = self.t_s.size
        nan4 = np.full((n, 4), np.nan)
        cols = [self.t_s, self.t_boot_s, *self.p.T, *self.v.T, *self.p_d.T, self.psi_d,
                *self.eta.T, *(self.actuators if self.actuators is not None else nan4).T,
                self.saturated if self.saturated is not None else np.full(n, np.nan)]
        return np.column_stack(cols)


@dataclass
class ReviewResult:
    out_dir: Path
    html: Path
    report: TlogReport
    sysids: list[int]
    metrics: dict[int, dict]
    figures: dict[int, dict[str, Path]]
    series: dict[int, VehicleSeries]
    json: dict[int, Path] = field(default_factory=dict)
    csv: dict[int, Path] = field(default_factory=dict)
    events: list[tuple[float, int, str]] = field(default_factory=list)


def _interp_angle(t, ts, a):
    return np.angle(np.exp(1j * np.interp(t, ts, np.unwrap(a))))


def _sorted(cols: np.ndarray, t: np.ndarray):
    order = np.argsort(t, kind="stable")
    return cols[order], t[order]


def _hold(t, ts, v):
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1)
    return v[k]


def build_series(sysid: int, groups: dict[int, list[bytes]]) -> VehicleSeries:
    """Series of one vehicle from its payloads grouped by message id."""
    if ID_LOCAL_POSITION_NED not in groups:
        raise ReviewError(f"system {sysid}: no LOCAL_POSITION_NED in the log")
    if ID_POSITION_TARGET not in groups:
        raise ReviewError(f"system {sysid}: no POSITION_TARGET_LOCAL_NED (reference) in the log")
    if ID_ATTITUDE not in groups:
        raise ReviewError(f"system {sysid}: no ATTITUDE in the log")
    pos = decode_column(groups[ID_LOCAL_POSITION_NED], ID_LOCAL_POSITION_NED)
    pos, tp = _sorted(pos, pos["time_boot_ms"] * 1e-3)
    tgt = decode_column(groups[ID_POSITION_TARGET], ID_POSITION_TARGET)
    tgt, tt = _sorted(tgt, tgt["time_boot_ms"] * 1e-3)
    att = decode_column(groups[ID_ATTITUDE], ID_ATTITUDE)
    att, ta = _sorted(att, att["time_boot_ms"] * 1e-3)
    keep = (tp >= max(tt[0], ta[0])) & (tp <= min(tt[-1], ta[-1]))
    if np.count_nonzero(keep) < 2:
        raise ReviewError(f"system {sysid}: fewer than 2 position samples overlap the reference")
    pos, tp = pos[keep], tp[keep]
    p = np.column_stack([pos["x"], pos["y"], pos["z"]]).astype(float)
    v = np.column_stack([pos["vx"], pos["vy"], pos["vz"]]).astype(float)
    p_d = np.column_stack([np.interp(tp, tt, tgt[k].astype(float)) for k in ("x", "y", "z")])
    psi_d = _interp_angle(tp, tt, tgt["yaw"].astype(float))
    eta = np.column_stack([np.interp(tp, ta, att["roll"].astype(float)),
                           np.interp(tp, ta, att["pitch"].astype(float)),
                           _interp_angle(tp, ta, att["yaw"].astype(float))])
    actuators = None
    if ID_ACTUATOR_OUTPUT_STATUS in groups:
        act = decode_column(groups[ID_ACTUATOR_OUTPUT_STATUS], ID_ACTUATOR_OUTPUT_STATUS)
        act = act[act["active"] >= 4]
        if act.size:
            act, tu = _sorted(act, act["time_usec"] * 1e-6)
            a4 = act["actuator"][:, :4].astype(float)
            actuators = np.column_stack([np.interp(tp, tu, a4[:, k]) for k in range(4)])
    named: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if ID_NAMED_VALUE_FLOAT in groups:
        nv = decode_column(groups[ID_NAMED_VALUE_FLOAT], ID_NAMED_VALUE_FLOAT)
        names = np.char.decode(np.char.rstrip(nv["name"], b"\0"), "ascii", "replace")
        for name in np.unique(names):
            sel, tn = _sorted(nv[names == name], nv["time_boot_ms"][names == name] * 1e-3)
            named[str(name)] = (tn, sel["value"].astype(float))
    saturated = None
    if "SAT" in named:
        saturated = _hold(tp, *named["SAT"])
    return VehicleSeries(sysid, tp - tp[0], tp, p, v, p_d, psi_d, eta, actuators, saturated,
                         named)


def _events(records, t_shift: dict[int, float]) -> list[tuple[float, int, str]]:
    """STATUSTEXT, MISSION_ITEM_REACHED and HEARTBEAT changes as (t_s, sysid, text)."""
    out = []
    last_hb: dict[int, tuple] = {}
    for r in records:
        if r.msgid not in (ID_STATUSTEXT, ID_MISSION_ITEM_REACHED, ID_HEARTBEAT):
            continue
        if r.sysid not in t_shift:
            continue
        t = r.t_us * 1e-6 - t_shift[r.sysid]
        row = decode_column([r.payload], r.msgid)[0]
        if r.msgid == ID_STATUSTEXT:
            text = row["text"].split(b"\0")[0].decode("utf-8", "replace")
            out.append((t, r.sysid, f"STATUSTEXT severity {int(row['severity'])}: {text}"))
        elif r.msgid == ID_MISSION_ITEM_REACHED:
            out.append((t, r.sysid, f"MISSION_ITEM_REACHED seq {int(row['seq'])}"))
        else:
            state = (int(row["base_mode"]), int(row["custom_mode"]), int(row["system_status"]))
            if last_hb.get(r.sysid) != state:
                armed = "armed" if state[0] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED else "disarmed"
                out.append((t, r.sysid, f"HEARTBEAT {armed}, base_mode {state[0]}, "
                                        f"custom_mode {state[1]}, system_status {state[2]}"))
                last_hb[r.sysid] = state
    return out


def _clock_offsets(records, series: dict[int, VehicleSeries]) -> dict[int, float]:
    """Per vehicle: log stamp (s) minus review time t_s, median over position messages."""
    out = {}
    for sysid, s in series.items():
        stamps = np.array([r.t_us * 1e-6 for r in records
                           if r.sysid == sysid and r.msgid == ID_LOCAL_POSITION_NED])
        boot = np.array([int.from_bytes(r.payload[:4].ljust(4, b"\0"), "little") * 1e-3
                         for r in records
                         if r.sysid == sysid and r.msgid == ID_LOCAL_POSITION_NED])
        out[sysid] = float(np.median(stamps - boot)) + float(s.t_boot_s[0])
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    return html.escape(str(v))


def write_html(path: Path, log_path: Path, result: ReviewResult) -> Path:
    """The self-contained report: log health, a metrics table, figures, events."""
    rep = result.report
    e = html.escape
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>Flight review: {e(log_path.name)}</title><style>",
        "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
        "td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}"
        ".bad{color:#b00;font-weight:bold}img{max-width:48%;margin:4px}",
        f"</style></head><body><h1>Flight review: {e(log_path.name)}</h1>",
        f"<p>{rep.records} records, {rep.bytes_total} bytes.</p>",
    ]
    if rep.bytes_skipped:
        parts.append(f"<p class='bad'>Corrupted log: skipped {rep.bytes_skipped} bytes in "
                     f"{rep.skip_events} place(s) (truncated tail {rep.truncated_tail_bytes} "
                     "bytes).</p>")
    else:
        parts.append("<p>No bytes skipped.</p>")
    for sysid in result.sysids:
        m = result.metrics[sysid]
        parts.append(f"<h2>System {sysid}</h2><table><tr><th>metric</th><th>value</th></tr>")
        parts += [f"<tr><td style='text-align:left'>{e(k)}</td><td>{_fmt(v)}</td></tr>"
                  for k, v in m.items()]
        parts.append("</table><p>")
        parts += [f"<img src='{e(p.name)}' alt='{e(name)}'>"
                  for name, p in result.figures[sysid].items()]
        parts.append("</p>")
    parts.append("<h2>Events</h2><table><tr><th>t [s]</th><th>sysid</th><th>event</th></tr>")
    parts += [f"<tr><td>{t:.2f}</td><td>{s}</td><td style='text-align:left'>{e(x)}</td></tr>"
              for t, s, x in result.events]
    parts.append("</table></body></html>\n")
    path.write_text("\n".join(parts))
    return path


def review(log_path, out_dir, *, sysid: int | None = None, after_s: float = 10.0,
           write_json: bool = False, write_csv: bool = False, limits=None,
           figures: bool = True) -> ReviewResult:
    """Review ``log_path`` into ``out_dir`` (see module doc); raises ReviewError on bad input.

    ``limits``: actuator limits for the input figure (e.g. ``glmav.params.VehicleParams``).
    """
    log_path = Path(log_path)
    if not log_path.is_file():
        raise ReviewError(f"{log_path}: no such log file")
    records, report = read_tlog_set(log_path)
    groups: dict[int, dict[int, list[bytes]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        groups[r.sysid][r.msgid].append(r.payload)
    vehicles = sorted(s for s, g in groups.items() if ID_LOCAL_POSITION_NED in g)
    if sysid is not None:
        if sysid not in vehicles:
            raise ReviewError(f"{log_path}: no LOCAL_POSITION_NED from system {sysid} "
                              f"(vehicles in log: {vehicles or 'none'})")
        vehicles = [sysid]
    if not vehicles:
        raise ReviewError(f"{log_path}: no vehicle telemetry (LOCAL_POSITION_NED) in "
                          f"{report.records} records; {report.bytes_skipped} bytes skipped")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    series = {s: build_series(s, groups[s]) for s in vehicles}
    result = ReviewResult(out, out / "report.html", report, vehicles, {}, {}, series)
    for s, vs in series.items():
        result.metrics[s] = tracking_metrics(vs.t_s, vs.p, vs.p_d, vs.eta[:, 2], vs.psi_d, vs.eta,
                                             vs.saturated, after_s)
        figs = {}
        if figures:
            inputs = None if vs.actuators is None else tuple(vs.actuators.T)
            figs = tracking_figures(out, vs.t_s, vs.p, vs.p_d, vs.eta[:, 2], vs.psi_d,
                                    inputs=inputs, limits=limits, prefix=f"sys{s}_",
                                    title=f"system {s}")
        result.figures[s] = figs
        extra = {"sysid": s, "log": str(log_path), "bytes_skipped": report.bytes_skipped}
        if write_json:
            name = "metrics.json" if len(vehicles) == 1 else f"metrics_sys{s}.json"
            result.json[s] = write_metrics_json(out / name, result.metrics[s], **extra)
        if write_csv:
            result.csv[s] = out / f"series_sys{s}.csv"
            np.savetxt(result.csv[s], vs.table(), delimiter=",", fmt="%.9g",
                       header=",".join(SERIES_COLUMNS), comments="")
    result.events = _events(records, _clock_offsets(records, series))
    write_html(result.html, log_path, result)
    return result


def write_synthetic_log(path, *, duration_s: float = 60.0, rate_hz: float = 50.0,
                        sysids=(1,), offset_m=(0.03, 0.0, 0.0), e0_m: float = 1.0,
                        tau_s: float = 0.5, yaw_offset_rad: float = 0.05,
                        tilt_rad=(0.1, 0.2), sat_window_s=(20.0, 30.0),
                        start_us: int = 1_700_000_000_000_000, overwrite: bool = False,
                        rotate_bytes: int | None = None) -> dict:
    """A known flight for tests and benchmarks, encoded with pymavlink, written as a tlog.

    Reference: x_d = 0.5 t, y_d = 2 sin(0.3 t), z_d = -10 - 0.1 t (m), psi_d = 0.4 t (wraps).
    Measured p = p_d + offset_m + e0 exp(-t/tau) e_x (per vehicle k the offset is scaled by
    k + 1), psi = psi_d + yaw_offset, (phi, theta) = tilt_rad, SAT = 1 inside sat_window_s. The
    target stream lags the position stream by half a period (to exercise interpolation).
    Returns the arguments, for the caller's expected values.
    """
    from gcs_tools.logs.tlog import TlogWriter

    n = int(round(duration_s * rate_hz)) + 1
    dt_us = 1e6 / rate_hz
    boot_ms0 = 5000
    with TlogWriter(path, rotate_bytes=rotate_bytes, overwrite=overwrite) as w:
        links = {s: mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in sysids}
        for k in range(n):
            t = k / rate_hz
            stamp = start_us + int(k * dt_us)
            for j, mav in enumerate(links.values()):
                scale = j + 1
                xd, yd, zd = 0.5 * t, 2.0 * math.sin(0.3 * t), -10.0 - 0.1 * t
                ex = scale * offset_m[0] + e0_m * math.exp(-t / tau_s)
                ms = boot_ms0 + int(round(1e3 * t))
                psi_d = 0.4 * t
                frames = [
                    mav.local_position_ned_encode(ms, xd + ex, yd + scale * offset_m[1],
                                                  zd + scale * offset_m[2], 0.5, 0.0, -0.1),
                    mav.attitude_encode(ms, tilt_rad[0], tilt_rad[1],
                                        math.remainder(psi_d + yaw_offset_rad, 2 * math.pi),
                                        0.0, 0.0, 0.4),
                    mav.actuator_output_status_encode(
                        ms * 1000, 4, [225.0, 238.0, 0.01, -0.02] + [0.0] * 28),
                ]
                th = t + 0.5 / rate_hz
                frames.append(mav.position_target_local_ned_encode(
                    ms + int(round(500 / rate_hz)), 1, 0, 0.5 * th, 2.0 * math.sin(0.3 * th),
                    -10.0 - 0.1 * th, 0, 0, 0, 0, 0, 0, math.remainder(0.4 * th, 2 * math.pi), 0))
                if k % 5 == 0:
                    sat = 1.0 if sat_window_s[0] <= t < sat_window_s[1] else 0.0
                    frames.append(mav.named_value_float_encode(ms, b"SAT", sat))
                if k % int(rate_hz) == 0:
                    frames.append(mav.heartbeat_encode(2, 12, 129 if t > 1.0 else 1, 0, 4, 3))
                if k == n // 2:
                    frames.append(mav.statustext_encode(6, b"halfway <there>"))
                    frames.append(mav.mission_item_reached_encode(3))
                for f in frames:
                    w.write(f.pack(mav), stamp)
    return {"duration_s": duration_s, "rate_hz": rate_hz, "sysids": tuple(sysids),
            "offset_m": tuple(offset_m), "e0_m": e0_m, "tau_s": tau_s,
            "yaw_offset_rad": yaw_offset_rad, "tilt_rad": tuple(tilt_rad),
            "sat_window_s": tuple(sat_window_s)}


def main(argv=None) -> int:
    """``glmav-gcs review LOG [-o DIR] [--sysid N] [--after S] [--csv] [--json]``."""
    ap = argparse.ArgumentParser(prog="glmav-gcs review", description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path,
                    help=".tlog file (its rotated segments LOG.1, LOG.2, ... are read too)")
    ap.add_argument("-o", "--out", type=Path, default=None,
                    help="output directory (default: LOG without suffix + '_review')")
    ap.add_argument("--sysid", type=int, default=None, help="review only this system id")
    ap.add_argument("--after", type=float, default=10.0, help="metrics window start [s]")
    ap.add_argument("--csv", action="store_true", help="export the series as CSV")
    ap.add_argument("--json", action="store_true", help="write metrics.json")
    ap.add_argument("--vehicle", type=Path, default=None,
                    help="vehicle TOML for the actuator limits (default: the nominal model)")
    args = ap.parse_args(argv)
    out = args.out if args.out is not None else args.log.with_name(args.log.stem + "_review")
    try:
        limits = load_nominal_vehicle(args.vehicle)
        res = review(args.log, out, sysid=args.sysid, after_s=args.after,
                     write_json=args.json, write_csv=args.csv, limits=limits)
    except (ReviewError, ConfigError, OSError) as exc:
        print(f"glmav-gcs review: {exc}", file=sys.stderr)
        return 2
    rep = res.report
    if rep.bytes_skipped:
        print(f"warning: {rep.summary()}", file=sys.stderr)
    for s in res.sysids:
        m = res.metrics[s]
        print(f"system {s}: rms position error {m['rms_position_error_m']:.4g} m, "
              f"settling {m['settling_time_5pct_s']:.3g} s, max tilt {m['max_tilt_rad']:.3g} rad")
    print(f"report: {res.html}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
