"""The interactive flight review: one self-contained HTML file (Bokeh, inline resources).

Like PX4 Flight Review: every time plot shares one zoomable time axis (wheel zoom, box zoom,
pan, hover values), a mode / phase timeline with the events on it, the top view and a 3-D path
(turned with the azimuth / elevation sliders, projected in the page) coloured by mode, altitude,
position, attitude and body rates against their setpoints, actuator outputs, GPS and battery
when present; then the tracking metrics (whole flight and per mode segment), the events, the
vehicle's identity and parameters, and one line for each thing the log lacks. With a comparison
flight, its curves are drawn dashed on the same axis and the metric deltas tabled. BokehJS is
inlined (no CDN, no network): the file opens offline. Series are decimated to
:data:`MAX_POINTS` per curve for the page (metrics use every sample).

Times are the vehicle's clock; when that clock is an absolute one (PX4 SITL's hrt counts from
the Unix epoch) the axis starts at the log's first sample and the page says so.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field

import numpy as np
from bokeh.embed import components
from bokeh.layouts import column, row
from bokeh.models import ColumnDataSource, CustomJS, HoverTool, Slider
from bokeh.palettes import Category10_10
from bokeh.plotting import figure
from bokeh.resources import INLINE

from gcs_tools.logs.flightlog import FlightLog
from gcs_tools.logs.modes import Segment, segments

MAX_POINTS = 4000
ABSOLUTE_CLOCK_S = 1e5  # a clock starting later than this is not a boot clock
_TOOLS = "xpan,xwheel_zoom,box_zoom,reset,save"
_COLORS = Category10_10


@dataclass
class Flight:
    """One reviewed vehicle for the page: its log, metric series (or None) and metrics."""

    name: str
    log: FlightLog
    series: object | None  # gcs_tools.logs.review.VehicleSeries
    metrics: dict
    segment_metrics: list[tuple[Segment, dict]] = field(default_factory=list)
    shift_s: float = 0.0  # added to this flight's times on the page (comparison alignment)


def _dec(n: int) -> slice:
    return slice(None, None, max(1, math.ceil(n / MAX_POINTS)))


def _mode_colors(flights: list[Flight]) -> dict[str, str]:
    names: list[str] = []
    for f in flights:
        for _, n in f.log.modes:
            if n not in names:
                names.append(n)
    return {n: _COLORS[k % len(_COLORS)] for k, n in enumerate(names)}


def _time_fig(title: str, y_label: str, x_range, t_label: str):
    kw = {} if x_range is None else {"x_range": x_range}
    p = figure(title=title, height=230, sizing_mode="stretch_width", tools=_TOOLS,
               active_scroll="xwheel_zoom", x_axis_label=t_label, y_axis_label=y_label, **kw)
    p.add_tools(HoverTool(tooltips=[("", "$name"), ("t", "$x{0.000} s"), ("value", "$y{0.0000}")]))
    return p


def _line(p, t, y, name: str, color, *, dashed=False, alpha=1.0):
    t, y = np.asarray(t, float), np.asarray(y, float)
    s = _dec(t.size)
    p.line(t[s], y[s], legend_label=name, name=name, color=color, line_width=1.5,
           line_dash="dashed" if dashed else "solid", alpha=alpha)


def _finish(p):
    if p.legend:
        p.legend.click_policy = "hide"
        p.legend.location = "top_left"
        p.legend.label_text_font_size = "8pt"
    return p


class _Page:
    def __init__(self, flights: list[Flight], t0: float, t_label: str):
        self.flights = flights
        self.t0 = t0
        self.t_label = t_label
        self.x_range = None
        self.plots = []
        self.missing: list[str] = []
        self.colors = _mode_colors(flights)

    def t(self, f: Flight, t):
        return np.asarray(t, float) + f.shift_s - self.t0

    def fig(self, title: str, y_label: str):
        p = _time_fig(title, y_label, self.x_range, self.t_label)
        if self.x_range is None:
            self.x_range = p.x_range
        self.plots.append(p)
        return p

    def flight_style(self, k: int) -> dict:
        return {"dashed": k > 0, "alpha": 1.0 if k == 0 else 0.8}

    # -- plots ---------------------------------------------------------------------------
    def timeline(self):
        p = self.fig("Modes and events", "")
        p.yaxis.visible = False
        for k, f in enumerate(self.flights):
            y0 = -1.6 * k
            t_end = f.log.time_span()[1]
            segs = segments(f.log.modes, t_end)
            if segs:
                src = ColumnDataSource({
                    "left": self.t(f, [s.t0_s for s in segs]),
                    "right": self.t(f, [s.t1_s for s in segs]),
                    "mode": [s.name for s in segs], "color": [self.colors[s.name] for s in segs],
                    "x": self.t(f, [s.t0_s for s in segs])})
                r = p.quad(left="left", right="right", bottom=y0, top=y0 + 1.0, color="color",
                           alpha=0.55, source=src, name=f"{f.name} modes")
                span = max(segs[-1].t1_s - segs[0].t0_s, 1e-9)
                wide = [k for k, s in enumerate(segs) if s.t1_s - s.t0_s >= 0.06 * span]
                labels = ColumnDataSource({"x": self.t(f, [segs[k].t0_s for k in wide]),
                                           "mode": [segs[k].name for k in wide]})
                p.text(x="x", y=y0 + 0.35, text="mode", source=labels, text_font_size="8pt",
                       x_offset=3)  # narrow segments: the hover names them
                p.add_tools(HoverTool(renderers=[r], tooltips=[("mode", "@mode"),
                                                               ("from", "@left{0.000} s"),
                                                               ("to", "@right{0.000} s")]))
            arm = [(t, a) for t, a in f.log.armed]
            for j, (ta, a) in enumerate(arm):
                if a:
                    tb = arm[j + 1][0] if j + 1 < len(arm) else t_end
                    p.quad(left=self.t(f, ta), right=self.t(f, tb), bottom=y0 - 0.25,
                           top=y0 - 0.05, color="#2a2", alpha=0.8)
            if f.log.events:
                ev = ColumnDataSource({"t": self.t(f, [t for t, _ in f.log.events]),
                                       "y": np.full(len(f.log.events), y0 + 1.25),
                                       "text": [x for _, x in f.log.events]})
                r = p.scatter("t", "y", source=ev, marker="inverted_triangle", size=9,
                              color="#c00" if k == 0 else "#f80")
                p.add_tools(HoverTool(renderers=[r], tooltips=[("t", "@t{0.000} s"),
                                                               ("event", "@text")]))
            if not segs:
                self.missing.append(f"{f.name}: no mode information (HEARTBEAT / vehicle_status)")
        p.height = 120 + 70 * len(self.flights)

    def _xyz(self, title, y_label, track, setpoint, keys, labels, transform=None):
        have = [f for f in self.flights if f.log.has(track)]
        if not have:
            return False
        p = self.fig(title, y_label)
        tf = transform or (lambda v: v)
        for k, f in enumerate(self.flights):
            sty = self.flight_style(k)
            if f.log.has(track):
                tr = f.log.tracks[track]
                for j, (key, lab) in enumerate(zip(keys, labels, strict=True)):
                    if key in tr.cols:
                        _line(p, self.t(f, tr.t), tf(tr[key]), f"{lab} ({f.name})",
                              _COLORS[j], **sty)
            if setpoint and f.log.has(setpoint):
                sp = f.log.tracks[setpoint]
                for j, (key, lab) in enumerate(zip(keys, labels, strict=True)):
                    if key in sp.cols and np.isfinite(sp[key]).any():
                        _line(p, self.t(f, sp.t), tf(sp[key]), f"{lab} setpoint ({f.name})",
                              _COLORS[j], dashed=True, alpha=0.6)
        _finish(p)
        return True

    def time_plots(self):
        if not self._xyz("Altitude", "altitude -z [m]", "position", "position_setpoint",
                         ["z"], ["altitude"], transform=lambda v: -np.asarray(v, float)):
            self.missing.append("no position (LOCAL_POSITION_NED / vehicle_local_position)")
        self._xyz("Local position", "[m]", "position", "position_setpoint", ["x", "y"],
                  ["north x", "east y"])
        self._xyz("Velocity", "[m/s]", "position", None, ["vx", "vy", "vz"], ["vx", "vy", "vz"])
        if not any(f.log.has("position_setpoint") for f in self.flights):
            self.missing.append("no position setpoint (POSITION_TARGET_* / trajectory_setpoint)"
                                ": no position tracking metrics")
        for key, lab in (("roll", "Roll"), ("pitch", "Pitch"), ("yaw", "Yaw")):
            if not self._xyz(f"{lab} and its setpoint", "[deg]", "attitude",
                             "attitude_setpoint", [key], [lab.lower()], transform=np.degrees):
                self.missing.append("no attitude (ATTITUDE / vehicle_attitude)")
                break
        if not any(f.log.has("attitude_setpoint") for f in self.flights):
            self.missing.append("no attitude setpoint (ATTITUDE_TARGET / NAV_CONTROLLER_OUTPUT /"
                                " vehicle_attitude_setpoint)")
        self._body_rates()
        self._tracking_error()
        self._actuators()
        if not self._xyz("Navigation errors", "[m]", "nav_error", None,
                         ["alt_error", "xtrack_error"], ["altitude error", "cross-track error"]):
            pass
        if not self._xyz("GPS", "", "gps", None, ["satellites", "fix_type"],
                         ["satellites", "fix type"]):
            self.missing.append("no GPS (GPS_RAW_INT / vehicle_gps_position)")
        if not self._xyz("Battery", "", "battery", None, ["voltage", "remaining"],
                         ["voltage [V]", "remaining [0..1]"]):
            self.missing.append("no battery (SYS_STATUS / battery_status)")
        names = sorted({k for f in self.flights for k in f.log.tracks if k.startswith("named.")})
        if names:
            p = self.fig("Named values (NAMED_VALUE_FLOAT / debug_key_value)", "")
            for k, f in enumerate(self.flights):
                for j, n in enumerate(names):
                    if n in f.log.tracks:
                        tr = f.log.tracks[n]
                        _line(p, self.t(f, tr.t), tr["value"], f"{n[6:]} ({f.name})",
                              _COLORS[j % 10], **self.flight_style(k))
            _finish(p)

    def _body_rates(self):
        if not any(f.log.has("attitude") and "rollspeed" in f.log.tracks["attitude"].cols
                   for f in self.flights):
            self.missing.append("no body rates")
            return
        p = self.fig("Body rates", "[deg/s]")
        for k, f in enumerate(self.flights):
            if f.log.has("attitude") and "rollspeed" in f.log.tracks["attitude"].cols:
                a = f.log.tracks["attitude"]
                for j, key in enumerate(("rollspeed", "pitchspeed", "yawspeed")):
                    _line(p, self.t(f, a.t), np.degrees(a[key]), f"{key} ({f.name})",
                          _COLORS[j], **self.flight_style(k))
            if f.log.has("rates_setpoint"):
                s = f.log.tracks["rates_setpoint"]
                for j, key in enumerate(("roll", "pitch", "yaw")):
                    _line(p, self.t(f, s.t), np.degrees(s[key]), f"{key} rate setpoint "
                          f"({f.name})", _COLORS[j], dashed=True, alpha=0.6)
        _finish(p)

    def _tracking_error(self):
        have = [f for f in self.flights if f.series is not None]
        if not have:
            return
        p = self.fig("Position tracking error", "[m]")
        for k, f in enumerate(self.flights):
            s = f.series
            if s is None:
                continue
            e = s.p - s.p_d
            sty = self.flight_style(k)
            for j, ax in enumerate("xyz"):
                _line(p, self.t(f, s.t_boot_s), e[:, j], f"e_{ax} ({f.name})", _COLORS[j], **sty)
            _line(p, self.t(f, s.t_boot_s), np.linalg.norm(e, axis=1), f"|e| ({f.name})",
                  "black", **sty)
        _finish(p)

    def _actuators(self):
        if not any(f.log.has("actuators") for f in self.flights):
            self.missing.append("no actuator outputs (ACTUATOR_OUTPUT_STATUS / SERVO_OUTPUT_RAW /"
                                " actuator_outputs)")
            return
        for k, f in enumerate(self.flights):
            if not f.log.has("actuators"):
                continue
            a = f.log.tracks["actuators"]
            labels = f.log.actuator_labels or list(a.cols)
            p = self.fig(f"Actuator outputs ({f.name}): {f.log.actuator_unit}", "")
            for j, key in enumerate(a.cols):
                lab = labels[j] if j < len(labels) else key
                _line(p, self.t(f, a.t), a[key], lab, _COLORS[j % 10], **self.flight_style(k))
            _finish(p)

    # -- paths ---------------------------------------------------------------------------
    def _segments_of(self, f: Flight):
        pos = f.log.tracks["position"]
        segs = segments(f.log.modes, f.log.time_span()[1]) or [
            Segment("(no mode)", pos.t[0], pos.t[-1])]
        if segs[0].t0_s > pos.t[0]:
            segs.insert(0, Segment("(before first mode)", pos.t[0], segs[0].t0_s))
        for s in segs:
            if s.name not in self.colors:
                self.colors[s.name] = "#777"
        return pos, segs

    def paths(self):
        flights = [f for f in self.flights if f.log.has("position")]
        if not flights:
            return None
        top = figure(title="Top view (north up), coloured by mode", height=480, width=480,
                     match_aspect=True, tools="pan,wheel_zoom,box_zoom,reset,save",
                     active_scroll="wheel_zoom", x_axis_label="east y [m]",
                     y_axis_label="north x [m]")
        top.add_tools(HoverTool(tooltips=[("", "$name"), ("east", "$x{0.00}"),
                                          ("north", "$y{0.00}")]))
        side = figure(title="3-D path (turn it with the sliders)", height=480, width=480,
                      match_aspect=True, tools="pan,wheel_zoom,box_zoom,reset,save",
                      active_scroll="wheel_zoom")
        side.xaxis.visible = side.yaxis.visible = False
        sources = []
        centre = np.nanmean(flights[0].log.tracks["position"].stack("x", "y", "z"), axis=0)
        for k, f in enumerate(flights):
            pos, segs = self._segments_of(f)
            dash = "dashed" if k else "solid"
            for s in segs:
                sel = (pos.t >= s.t0_s) & (pos.t <= s.t1_s)
                if not sel.any():
                    continue
                idx = np.flatnonzero(sel)[_dec(int(sel.sum()))]
                top.line(pos["y"][idx], pos["x"][idx], color=self.colors[s.name], line_width=2,
                         line_dash=dash, legend_label=s.name, name=f"{s.name} ({f.name})")
                src = self._proj_source(pos, idx, centre)
                sources.append(src)
                side.line("u", "v", source=src, color=self.colors[s.name], line_width=2,
                          line_dash=dash, legend_label=s.name)
            if f.log.has("position_setpoint"):
                sp = f.log.tracks["position_setpoint"]
                idx = np.flatnonzero(np.isfinite(sp["x"]) & np.isfinite(sp["y"]))
                if idx.size:
                    idx = idx[_dec(idx.size)]
                    top.line(sp["y"][idx], sp["x"][idx], color="red", line_dash="dotted",
                             legend_label=f"setpoint ({f.name})", name="setpoint")
                    src = self._proj_source(sp, idx, centre)
                    sources.append(src)
                    side.line("u", "v", source=src, color="red", line_dash="dotted",
                              legend_label=f"setpoint ({f.name})")
        axes = self._axes_source(flights[0].log.tracks["position"], centre)
        sources.append(axes)
        side.multi_line("us", "vs", source=axes, color="#555")
        side.text("tu", "tv", text="label", source=axes, text_font_size="9pt")
        az = Slider(start=-180, end=180, value=30, step=5, title="azimuth [deg]")
        el = Slider(start=-90, end=90, value=25, step=5, title="elevation [deg]")
        cb = CustomJS(args={"sources": sources, "az": az, "el": el}, code=_PROJECT_JS)
        az.js_on_change("value", cb)
        el.js_on_change("value", cb)
        self._project_py(sources, 30.0, 25.0)
        for p in (top, side):
            _finish(p)
        return row(top, column(side, az, el))

    @staticmethod
    def _proj_source(track, idx, centre):
        n = track["x"][idx] - centre[0]
        e = track["y"][idx] - centre[1]
        h = -(track["z"][idx] - centre[2])
        return ColumnDataSource({"n": n, "e": e, "h": h, "u": e, "v": h})

    @staticmethod
    def _axes_source(pos, centre):
        span = float(np.nanmax(np.ptp(pos.stack("x", "y", "z"), axis=0))) or 1.0
        a = 0.3 * span
        ends = {"N": (a, 0, 0), "E": (0, a, 0), "Up": (0, 0, a)}
        src = ColumnDataSource({"n": [[0, v[0]] for v in ends.values()],
                                "e": [[0, v[1]] for v in ends.values()],
                                "h": [[0, v[2]] for v in ends.values()],
                                "us": [[0, 0]] * 3, "vs": [[0, 0]] * 3,
                                "tu": [0.0] * 3, "tv": [0.0] * 3, "label": list(ends)})
        src.tags = ["axes"]
        return src

    @staticmethod
    def _project_py(sources, az_deg, el_deg):
        """The page's projection (``_PROJECT_JS``) for the initial view."""
        az, el = math.radians(az_deg), math.radians(el_deg)

        def proj(n, e, h):
            n, e, h = (np.asarray(x, float) for x in (n, e, h))
            u = e * math.cos(az) - n * math.sin(az)
            w = e * math.sin(az) + n * math.cos(az)
            return u, h * math.cos(el) + w * math.sin(el)

        for src in sources:
            d = dict(src.data)
            if "axes" in src.tags:
                uv = [proj(n, e, h) for n, e, h in zip(d["n"], d["e"], d["h"], strict=True)]
                d["us"] = [list(u) for u, _ in uv]
                d["vs"] = [list(v) for _, v in uv]
                d["tu"] = [float(u[1]) for u, _ in uv]
                d["tv"] = [float(v[1]) for _, v in uv]
            else:
                d["u"], d["v"] = proj(d["n"], d["e"], d["h"])
            src.data = d


_PROJECT_JS = """
const az = az.value * Math.PI / 180, el = el.value * Math.PI / 180;
const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el), se = Math.sin(el);
const proj = (n, e, h) => [e * ca - n * sa, h * ce + (e * sa + n * ca) * se];
for (const src of sources) {
  const d = src.data;
  if (src.tags.includes("axes")) {
    const us = [], vs = [], tu = [], tv = [];
    for (let k = 0; k < d.n.length; k++) {
      const a = proj(d.n[k][0], d.e[k][0], d.h[k][0]), b = proj(d.n[k][1], d.e[k][1], d.h[k][1]);
      us.push([a[0], b[0]]); vs.push([a[1], b[1]]); tu.push(b[0]); tv.push(b[1]);
    }
    src.data = Object.assign({}, d, {us: us, vs: vs, tu: tu, tv: tv});
  } else {
    const m = d.n.length, u = new Float64Array(m), v = new Float64Array(m);
    for (let i = 0; i < m; i++) {
      const p = proj(d.n[i], d.e[i], d.h[i]); u[i] = p[0]; v[i] = p[1];
    }
    src.data = Object.assign({}, d, {u: u, v: v});
  }
}
"""


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.4g}"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return html.escape(str(v))


def _table(head: list[str], rows: list[list], cls: str = "") -> str:
    e = html.escape
    out = [f"<table class='{cls}'><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{c if isinstance(c, _Raw) else _fmt(c)}</td>"
                                    for c in r) + "</tr>")
    out.append("</table>")
    return "".join(out)


class _Raw(str):
    """Already-escaped HTML for a table cell."""


METRIC_KEYS = ("rms_position_error_m", "max_position_error_m", "rms_error_x_m", "rms_error_y_m",
               "rms_error_z_m", "rms_yaw_error_rad", "settling_time_5pct_s", "max_tilt_rad",
               "saturation_fraction", "rms_roll_error_rad", "rms_pitch_error_rad",
               "rms_alt_error_m", "rms_xtrack_error_m", "duration_s", "samples")


def render(title: str, flights: list[Flight], *, health: list[str], figures: dict[str, str],
           compare_note: str = "") -> str:
    """The whole page as a string (module doc). ``figures``: PNG file names by caption."""
    e = html.escape
    lo = min(f.log.time_span()[0] + f.shift_s for f in flights)
    t0 = lo if lo > ABSOLUTE_CLOCK_S else 0.0
    t_label = "vehicle clock [s]" if t0 == 0.0 else f"vehicle clock - {t0:.3f} s"
    page = _Page(flights, t0, t_label)
    page.timeline()
    paths = page.paths()
    page.time_plots()
    layout = column([*page.plots[:1], *([paths] if paths is not None else []), *page.plots[1:]],
                    sizing_mode="stretch_width")
    script, div = components(layout)
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             f"<title>{e(title)}</title>", INLINE.render(), "<style>",
             "body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse;"
             "margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 8px;text-align:right}"
             "td:first-child{text-align:left}.bad{color:#b00;font-weight:bold}"
             "img{max-width:48%;margin:4px}.ev td:last-child{text-align:left}",
             "</style>", script, "</head><body>", f"<h1>{e(title)}</h1>"]
    for line in health:
        bad = "corrupt" in line or ("skipped" in line and not line.startswith("No "))
        cls = " class='bad'" if bad else ""
        parts.append(f"<p{cls}>{e(line)}</p>")
    if compare_note:
        parts.append(f"<p>{e(compare_note)}</p>")
    if t0:
        parts.append(f"<p>Time axis: the vehicle clock from {t0:.6f} s (its first sample).</p>")
    for f in flights:
        ident = [[k, v] for k, v in f.log.identity.items()]
        parts.append(f"<h2>{e(f.name)}</h2><p>{e(f.log.path)} ({e(f.log.source)}), "
                     f"autopilot {e(f.log.autopilot)}, vehicle {e(f.log.vehicle_type)}</p>")
        if ident:
            parts.append(_table(["identity", "value"], ident))
        for n in f.log.notes:
            cls = " class='bad'" if "corrupt" in n or "skipped" in n else ""
            parts.append(f"<p{cls}>{e(n)}</p>")
    if page.missing:
        parts.append("<h2>Not in this log</h2><ul>" + "".join(
            f"<li>{e(m)}</li>" for m in dict.fromkeys(page.missing)) + "</ul>")
    parts.append(div)
    parts.append("<h2>Tracking metrics</h2>")
    keys = [k for k in METRIC_KEYS if any(k in f.metrics for f in flights)]
    if not keys:
        parts.append("<p>No reference in the log: no tracking metrics.</p>")
    else:
        head = ["metric", *[f.name for f in flights]]
        if len(flights) == 2:
            head.append(f"{flights[1].name} - {flights[0].name}")
        rows = []
        for k in keys:
            vals = [f.metrics.get(k, math.nan) for f in flights]
            r = [k, *vals]
            if len(flights) == 2:
                a, b = (float(x) if x is not None else math.nan for x in vals)
                r.append(b - a)
            rows.append(r)
        parts.append(_table(head, rows))
    for f in flights:
        if f.segment_metrics:
            parts.append(f"<h3>Per mode segment: {e(f.name)}</h3>")
            parts.append(_table(["mode", "from [s]", "to [s]", "rms |e| [m]", "max |e| [m]",
                                 "rms yaw error [rad]", "samples"],
                                [[s.name, s.t0_s + f.shift_s - t0, s.t1_s + f.shift_s - t0,
                                  m["rms_position_error_m"], m["max_position_error_m"],
                                  m["rms_yaw_error_rad"], m["samples"]]
                                 for s, m in f.segment_metrics]))
    parts.append("<h2>Events</h2>")
    for f in flights:
        rows = [[f"{t + f.shift_s - t0:.3f}", "mode", n] for t, n in f.log.modes]
        rows += [[f"{t + f.shift_s - t0:.3f}", "event", x] for t, x in f.log.events]
        rows.sort(key=lambda r: float(r[0]))
        parts.append(f"<h3>{e(f.name)}</h3>")
        parts.append(_table([t_label, "kind", "text"], rows, "ev") if rows else
                     "<p>No events or mode changes in the log.</p>")
    for f in flights:
        if f.log.params:
            parts.append(f"<details><summary>Parameters of {e(f.name)} ({len(f.log.params)})"
                         "</summary>" + _table(["name", "value"], [[k, v] for k, v in
                                                                   sorted(f.log.params.items())])
                         + "</details>")
        else:
            parts.append(f"<p>No parameters in the log of {e(f.name)}.</p>")
    if figures:
        parts.append("<h2>Figures (PNG, for papers)</h2><p>")
        parts += [f"<img src='{e(p)}' alt='{e(name)}'>" for name, p in figures.items()]
        parts.append("</p>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
