"""Review a flight log: any vehicle's whole flight -> metrics, an interactive HTML report, figures.

``glmav-gcs review LOG [--compare LOG2]``: LOG is a MAVLink ``.tlog`` (PX4, ArduPilot or this
project; rotated segments ``LOG.1``, ... read too) or a PX4 ULog ``.ulg``
(:mod:`gcs_tools.logs.readers`). Every vehicle (system id) with telemetry is reviewed unless
``sysid`` picks one. What is reviewed:

- the whole flight, every track on the vehicle's own clock (:mod:`gcs_tools.logs.flightlog`),
  modes named as the autopilot names them (:mod:`gcs_tools.logs.modes`), events at the vehicle
  time they happened (:mod:`gcs_tools.logs.mavlog`);
- tracking metrics (:func:`gcs_tools.logs.metrics.tracking_metrics`) wherever a position
  reference exists: on the position samples the reference covers (``t_s`` zero at the first
  one; a reference gap longer than :data:`MAX_REFERENCE_GAP_S` is no reference), for the whole
  flight (after ``after_s``) and per mode segment; the attitude setpoint and
  NAV_CONTROLLER_OUTPUT errors add ``rms_roll_error_rad``, ``rms_pitch_error_rad``,
  ``rms_alt_error_m``, ``rms_xtrack_error_m``. Without a reference the report says so and
  reviews the rest;
- ``report.html`` (:mod:`gcs_tools.logs.report_html`: interactive, self-contained, offline),
  the PNG figures of the referenced stretch (``sys{N}_*.png``, for papers), ``metrics.json``
  (one vehicle) or ``metrics_sys{N}.json`` with ``write_json``, ``series_sys{N}.csv`` with
  ``write_csv``.

``compare``: a second log (a SITL replay, another controller) on the same time axis, shifted so
that its first referenced sample (else its first position sample) meets the first log's; the
page tables the metric deltas. Bad input raises ReviewError with one line; every output file is
written to a staging folder first and moved into ``out_dir`` only when all are done, so a
failed review leaves nothing half written.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot.vehicle import load_nominal_vehicle
from gcs_tools.logs.figures import tracking_figures
from gcs_tools.logs.flightlog import FlightLog
from gcs_tools.logs.mavlog import LogFormatError
from gcs_tools.logs.metrics import tracking_metrics, wrap_angle, write_metrics_json
from gcs_tools.logs.modes import Segment, segments
from gcs_tools.logs.readers import read_log
from gcs_tools.logs.report_html import Flight, render
from gcs_tools.logs.tlog import TlogReport
from glmav.config import ConfigError

__all__ = ["SERIES_COLUMNS", "ReviewError", "ReviewResult", "VehicleSeries", "main",
           "metric_series", "review", "write_synthetic_log"]

MAX_REFERENCE_GAP_S = 1.0
PNG_MAX_POINTS = 20000  # samples per PNG curve (every k-th beyond; metrics use them all)
SERIES_COLUMNS = ("t_s", "t_boot_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                  "x_d_m", "y_d_m", "z_d_m", "psi_d_rad", "phi_rad", "theta_rad", "psi_rad",
                  "omega1_rad_s", "omega2_rad_s", "delta_cx_rad", "delta_cy_rad", "sat")
SEGMENT_KEYS = ("rms_position_error_m", "max_position_error_m", "rms_yaw_error_rad",
                "duration_s", "samples")


class ReviewError(ValueError):
    """The log cannot be reviewed (missing, empty, unreadable, no vehicle ...); one line."""


@dataclass
class VehicleSeries:
    """One vehicle's position samples that have a reference (SI, NED); absent sources None."""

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
    series: dict[int, VehicleSeries | None]
    json: dict[int, Path] = field(default_factory=dict)
    csv: dict[int, Path] = field(default_factory=dict)
    events: list[tuple[float, int, str]] = field(default_factory=list)  # vehicle clock
    logs: dict[int, FlightLog] = field(default_factory=dict)
    segment_metrics: dict[int, list[tuple[Segment, dict]]] = field(default_factory=dict)
    compare: ReviewResult | None = None


def _interp_angle(t, ts, a):
    return np.angle(np.exp(1j * np.interp(t, ts, np.unwrap(a))))


def _hold(t, ts, v):
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1)
    return v[k]


def _covered(t, ts, max_gap_s: float) -> np.ndarray:
    """Samples ``t`` inside the span of ``ts`` and not inside a gap longer than ``max_gap_s``."""
    k = np.searchsorted(ts, t, side="right")
    inside = (k > 0) & (k < ts.size) | (t == ts[-1])
    lo = ts[np.clip(k - 1, 0, ts.size - 1)]
    hi = ts[np.clip(k, 0, ts.size - 1)]
    return inside & ((hi - lo <= max_gap_s) | (t == lo))


def metric_series(log: FlightLog) -> VehicleSeries | None:
    """The position samples a reference covers, with the reference on them (module doc);
    None without position or reference, or with fewer than 2 such samples."""
    if not (log.has("position") and log.has("position_setpoint")):
        return None
    pos, sp = log.tracks["position"], log.tracks["position_setpoint"]
    tp, tt = pos.t, sp.t
    keep = _covered(tp, tt, MAX_REFERENCE_GAP_S)
    att = log.tracks.get("attitude") if log.has("attitude") else None
    if att is not None:
        keep &= (tp >= att.t[0]) & (tp <= att.t[-1])
    if np.count_nonzero(keep) < 2:
        return None
    tp = tp[keep]
    p_d = np.column_stack([np.interp(tp, tt, sp[k]) for k in ("x", "y", "z")])
    ok = np.all(np.isfinite(p_d), axis=1)
    if np.count_nonzero(ok) < 2:
        return None
    idx = np.flatnonzero(keep)[ok]
    tp, p_d = tp[ok], p_d[ok]
    yaw = sp["yaw"]
    fin = np.isfinite(yaw)
    psi_d = (_interp_angle(tp, tt[fin], yaw[fin]) if np.count_nonzero(fin) >= 2
             else np.full(tp.size, np.nan))
    if att is not None:
        eta = np.column_stack([np.interp(tp, att.t, att["roll"]),
                               np.interp(tp, att.t, att["pitch"]),
                               _interp_angle(tp, att.t, att["yaw"])])
    else:
        eta = np.full((tp.size, 3), np.nan)
    actuators = None
    if log.has("actuators") and len(log.tracks["actuators"].cols) >= 4:
        a = log.tracks["actuators"]
        actuators = np.column_stack([np.interp(tp, a.t, a[k]) for k in list(a.cols)[:4]])
    named = {k[6:]: (tr.t, tr["value"]) for k, tr in log.tracks.items() if k.startswith("named.")}
    saturated = _hold(tp, *named["SAT"]) if "SAT" in named else None
    return VehicleSeries(log.sysid, tp - tp[0], tp, pos.stack("x", "y", "z")[idx],
                         pos.stack("vx", "vy", "vz")[idx], p_d, psi_d, eta, actuators,
                         saturated, named)


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def _max_abs(x):
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else math.nan


def extra_metrics(log: FlightLog) -> dict:
    """Attitude-setpoint and NAV_CONTROLLER_OUTPUT tracking errors (module doc)."""
    out = {}
    if log.has("attitude") and log.has("attitude_setpoint"):
        a, s = log.tracks["attitude"], log.tracks["attitude_setpoint"]
        inside = _covered(a.t, s.t, MAX_REFERENCE_GAP_S)
        for k in ("roll", "pitch"):
            fin = np.isfinite(s[k])
            if np.count_nonzero(fin) >= 2 and inside.any():
                err = wrap_angle(a[k][inside] - np.interp(a.t[inside], s.t[fin], s[k][fin]))
                out[f"rms_{k}_error_rad"] = _rms(err)
                out[f"max_{k}_error_rad"] = _max_abs(err)
    if log.has("nav_error"):
        n = log.tracks["nav_error"]
        for k in ("alt_error", "xtrack_error"):
            out[f"rms_{k}_m"] = _rms(n[k])
            out[f"max_{k}_m"] = _max_abs(n[k])
    return out


def _metrics(log: FlightLog, s: VehicleSeries | None, after_s: float):
    m: dict = {}
    seg: list[tuple[Segment, dict]] = []
    if s is not None:
        m = tracking_metrics(s.t_s, s.p, s.p_d, s.eta[:, 2], s.psi_d, s.eta, s.saturated, after_s)
        for sg in segments(log.modes, log.time_span()[1]):
            sel = (s.t_boot_s >= sg.t0_s) & (s.t_boot_s < sg.t1_s)
            if np.count_nonzero(sel) >= 2:
                sm = tracking_metrics(s.t_s[sel], s.p[sel], s.p_d[sel], s.eta[sel, 2],
                                      s.psi_d[sel], s.eta[sel], None, 0.0)
                seg.append((sg, {k: sm[k] for k in SEGMENT_KEYS}))
    m.update(extra_metrics(log))
    return m, seg


def _align_s(log: FlightLog, s: VehicleSeries | None) -> float:
    if s is not None:
        return float(s.t_boot_s[0])
    if log.has("position"):
        return float(log.tracks["position"].t[0])
    return log.time_span()[0]


def _load(log_path: Path, sysid: int | None) -> tuple[list[FlightLog], TlogReport]:
    try:
        logs, report = read_log(log_path)
    except LogFormatError as exc:
        raise ReviewError(str(exc)) from None
    if sysid is not None:
        have = [g.sysid for g in logs]
        logs = [g for g in logs if g.sysid == sysid]
        if not logs:
            raise ReviewError(f"{log_path}: no vehicle telemetry from system {sysid} "
                              f"(vehicles in log: {have})")
    return logs, report


def _health(report: TlogReport, kind: str) -> list[str]:
    out = [f"{report.records} {'samples' if kind == 'ulog' else 'records'}, "
           f"{report.bytes_total} bytes."]
    if kind != "ulog":
        out.append("No bytes skipped." if not report.bytes_skipped else
                   f"Corrupted log: skipped {report.bytes_skipped} bytes in "
                   f"{report.skip_events} place(s) (truncated tail "
                   f"{report.truncated_tail_bytes} bytes).")
    return out


def review(log_path, out_dir, *, sysid: int | None = None, after_s: float = 10.0,
           write_json: bool = False, write_csv: bool = False, limits=None,
           figures: bool = True, compare=None) -> ReviewResult:
    """Review ``log_path`` into ``out_dir`` (module doc); raises ReviewError on bad input.

    ``limits``: actuator limits for the input figure (e.g. ``glmav.params.VehicleParams``);
    ``compare``: a second log's path (its vehicle ``sysid`` if it has it, else its first).
    """
    log_path = Path(log_path)
    logs, report = _load(log_path, sysid)
    out = Path(out_dir)
    vehicles = [g.sysid for g in logs]
    result = ReviewResult(out, out / "report.html", report, vehicles, {}, {}, {})
    flights: list[Flight] = []
    for g in logs:
        s = metric_series(g)
        m, seg = _metrics(g, s, after_s)
        result.logs[g.sysid], result.series[g.sysid] = g, s
        result.metrics[g.sysid], result.segment_metrics[g.sysid] = m, seg
        name = log_path.name if len(logs) == 1 else f"{log_path.name} system {g.sysid}"
        flights.append(Flight(name, g, s, m, seg))
        result.events += [(t, g.sysid, text) for t, text in g.events]
        result.events += [(t, g.sysid, f"Mode {n}") for t, n in g.modes]
    result.events.sort(key=lambda e: (e[0], e[1]))
    compare_note = ""
    if compare is not None:
        compare = Path(compare)
        clogs, crep = _load(compare, None)
        c = next((g for g in clogs if g.sysid == logs[0].sysid), clogs[0])
        cs = metric_series(c)
        cm, cseg = _metrics(c, cs, after_s)
        shift = _align_s(logs[0], result.series[logs[0].sysid]) - _align_s(c, cs)
        name = compare.name if compare.name != log_path.name else f"{compare} (compare)"
        flights = flights[:1] + [Flight(name, c, cs, cm, cseg, shift)]
        compare_note = (f"Comparing with {compare}: its times shifted by {shift:+.3f} s so that "
                        "both flights start their reference (or position) together.")
        result.compare = ReviewResult(out, out / "report.html", crep, [c.sysid], {c.sysid: cm},
                                      {}, {c.sysid: cs}, logs={c.sysid: c},
                                      segment_metrics={c.sysid: cseg})
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        pngs: dict[str, str] = {}
        for g in logs:
            s, sid = result.series[g.sysid], g.sysid
            figs: dict[str, Path] = {}
            if figures and s is not None:
                inputs = (None if s.actuators is None or g.actuator_labels[:1] != ["Omega1 [rad/s]"]
                          else tuple(s.actuators.T))
                d = slice(None, None, max(1, math.ceil(s.t_s.size / PNG_MAX_POINTS)))
                inputs = None if inputs is None else tuple(a[d] for a in inputs)
                figs = tracking_figures(stage, s.t_s[d], s.p[d], s.p_d[d], s.eta[d, 2],
                                        s.psi_d[d], inputs=inputs, limits=limits,
                                        prefix=f"sys{sid}_", title=f"system {sid}")
            result.figures[sid] = {k: out / p.name for k, p in figs.items()}
            pngs.update({f"system {sid} {k}": p.name for k, p in figs.items()})
            extra = {"sysid": sid, "log": str(log_path), "bytes_skipped": report.bytes_skipped}
            if write_json:
                name = "metrics.json" if len(logs) == 1 else f"metrics_sys{sid}.json"
                write_metrics_json(stage / name, result.metrics[sid], **extra)
                result.json[sid] = out / name
            if write_csv and s is not None:
                result.csv[sid] = out / f"series_sys{sid}.csv"
                np.savetxt(stage / result.csv[sid].name, s.table(), delimiter=",", fmt="%.9g",
                           header=",".join(SERIES_COLUMNS), comments="")
        kind = "ulog" if logs[0].source == "ulog" else "tlog"
        page = render(f"Flight review: {log_path.name}", flights,
                      health=_health(report, kind), figures=pngs, compare_note=compare_note)
        (stage / "report.html").write_text(page, encoding="utf-8")
        out.mkdir(parents=True, exist_ok=True)
        for f in stage.iterdir():
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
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
    """``glmav-gcs review LOG [-o DIR] [--sysid N] [--after S] [--csv] [--json]
    [--compare LOG2] [--no-png]``."""
    ap = argparse.ArgumentParser(prog="glmav-gcs review", description=__doc__.splitlines()[0])
    ap.add_argument("log", type=Path,
                    help=".tlog (its rotated segments LOG.1, LOG.2, ... are read too) or .ulg")
    ap.add_argument("-o", "--out", type=Path, default=None,
                    help="output directory (default: LOG without suffix + '_review')")
    ap.add_argument("--sysid", type=int, default=None, help="review only this system id")
    ap.add_argument("--after", type=float, default=10.0, help="metrics window start [s]")
    ap.add_argument("--csv", action="store_true", help="export the series as CSV")
    ap.add_argument("--json", action="store_true", help="write metrics.json")
    ap.add_argument("--compare", type=Path, default=None, metavar="LOG2",
                    help="a second flight on the same time axis, with the metric deltas")
    ap.add_argument("--no-png", action="store_true", help="skip the PNG figures")
    ap.add_argument("--vehicle", type=Path, default=None,
                    help="vehicle TOML for the actuator limits (default: the nominal model)")
    args = ap.parse_args(argv)
    out = args.out if args.out is not None else args.log.with_name(args.log.stem + "_review")
    try:
        limits = load_nominal_vehicle(args.vehicle)
        res = review(args.log, out, sysid=args.sysid, after_s=args.after,
                     write_json=args.json, write_csv=args.csv, limits=limits,
                     figures=not args.no_png, compare=args.compare)
    except (ReviewError, ConfigError, OSError) as exc:
        print(f"glmav-gcs review: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    rep = res.report
    if rep.bytes_skipped:
        print(f"warning: {rep.summary()}", file=sys.stderr)
    for s in res.sysids:
        m = res.metrics[s]
        for note in res.logs[s].notes:
            print(f"note: system {s}: {note}", file=sys.stderr)
        if "rms_position_error_m" in m:
            print(f"system {s}: rms position error {m['rms_position_error_m']:.4g} m, "
                  f"settling {m['settling_time_5pct_s']:.3g} s, "
                  f"max tilt {m['max_tilt_rad']:.3g} rad")
        else:
            print(f"system {s}: no position reference in the log: no tracking metrics")
    if res.compare is not None:
        (cs, cm), = res.compare.metrics.items()
        if "rms_position_error_m" in cm:
            print(f"compare (system {cs}): rms position error "
                  f"{cm['rms_position_error_m']:.4g} m")
    print(f"report: {res.html}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
