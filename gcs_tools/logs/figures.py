"""Flight figures like the paper's Fig. 3-9, from plain arrays to PNG files.

Uses matplotlib's object API with the Agg canvas (no pyplot, no global backend switch, no
display). Every function writes one PNG and returns its path. Arrays are SI and NED; altitude is
plotted as ``-z``; swashplate angles in degrees; rotor speeds in rad/s. Measured signals are
solid, references and actuator limits dashed.

``limits`` is either any object with ``omega1_min_rad_s``, ``omega1_max_rad_s``,
``omega2_min_rad_s``, ``omega2_max_rad_s`` and ``delta_max_rad`` attributes (e.g.
``glmav.params.VehicleParams``) or a mapping ``{"omega1": (lo, hi), "omega2": (lo, hi),
"delta": (lo, hi)}`` in rad/s and rad.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from gcs_tools.logs.metrics import wrap_angle

DPI = 100
_REF_STYLE = {"linestyle": "--", "color": "tab:red", "linewidth": 1.2}
_LIM_STYLE = {"linestyle": "--", "color": "0.4", "linewidth": 1.0}


def _save(fig: Figure, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(p, dpi=DPI)
    return p


def _grid(nrows: int, ncols: int, title: str | None, size=(9.0, 6.5)):
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    if title:
        fig.suptitle(title)
    return fig, axes.ravel()


def plot_states(path, t, p, p_d, psi, psi_d, *, title: str | None = None) -> Path:
    """Fig. 3a style: x, y, altitude (-z), psi solid; the references dashed."""
    t = np.asarray(t, float)
    p, p_d = np.asarray(p, float), np.asarray(p_d, float)
    fig, ax = _grid(2, 2, title)
    rows = [
        (p[:, 0], p_d[:, 0], "x (north) [m]"),
        (p[:, 1], p_d[:, 1], "y (east) [m]"),
        (-p[:, 2], -p_d[:, 2], "altitude -z [m]"),
        (np.asarray(psi, float), np.asarray(psi_d, float), "psi [rad]"),
    ]
    for a, (y, yd, label) in zip(ax, rows, strict=True):
        a.plot(t, y, label="measured")
        a.plot(t, yd, label="reference", **_REF_STYLE)
        a.set_ylabel(label)
        a.grid(True, alpha=0.3)
    ax[0].legend(loc="best", fontsize="small")
    for a in ax[2:]:
        a.set_xlabel("t [s]")
    return _save(fig, path)


def limit_pairs(limits) -> dict[str, tuple[float, float]]:
    """``{"omega1": (lo, hi), "omega2": (lo, hi), "delta": (lo, hi)}`` from either form."""
    if isinstance(limits, Mapping):
        return {k: (float(limits[k][0]), float(limits[k][1]))
                for k in ("omega1", "omega2", "delta")}
    d = float(limits.delta_max_rad)
    return {"omega1": (limits.omega1_min_rad_s, limits.omega1_max_rad_s),
            "omega2": (limits.omega2_min_rad_s, limits.omega2_max_rad_s), "delta": (-d, d)}


def plot_inputs(path, t, omega1, omega2, delta_cx, delta_cy, *, limits=None,
                title: str | None = None) -> Path:
    """Fig. 3b style: delta_cx, delta_cy (deg), Omega1, Omega2 (rad/s); limits dashed."""
    t = np.asarray(t, float)
    fig, ax = _grid(2, 2, title)
    lim = None if limits is None else limit_pairs(limits)
    dlim = None if lim is None else tuple(np.degrees(lim["delta"]))
    rows = [
        (np.degrees(np.asarray(delta_cx, float)), "delta_cx [deg]", dlim),
        (np.degrees(np.asarray(delta_cy, float)), "delta_cy [deg]", dlim),
        (np.asarray(omega1, float), "Omega1 [rad/s]", None if lim is None else lim["omega1"]),
        (np.asarray(omega2, float), "Omega2 [rad/s]", None if lim is None else lim["omega2"]),
    ]
    for a, (y, label, band) in zip(ax, rows, strict=True):
        a.plot(t, y)
        if band is not None:
            for v in band:
                a.axhline(v, **_LIM_STYLE)
        a.set_ylabel(label)
        a.grid(True, alpha=0.3)
    for a in ax[2:]:
        a.set_xlabel("t [s]")
    return _save(fig, path)


def _paths(p, extra: Mapping[str, np.ndarray] | None):
    out = {"measured": np.asarray(p, float)}
    for k, v in (extra or {}).items():
        out[k] = np.asarray(v, float)
    return out


def plot_path_3d(path, p, p_d, *, extra: Mapping | None = None, title: str | None = None) -> Path:
    """Fig. 8 style: 3-D path (north, east, altitude) with the reference dashed.

    ``extra`` maps labels to more (N, 3) NED paths, e.g. comparison controllers.
    """
    p_d = np.asarray(p_d, float)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    a = fig.add_subplot(projection="3d")
    for label, q in _paths(p, extra).items():
        a.plot(q[:, 0], q[:, 1], -q[:, 2], label=label)
    a.plot(p_d[:, 0], p_d[:, 1], -p_d[:, 2], label="reference", **_REF_STYLE)
    a.set_xlabel("x (north) [m]")
    a.set_ylabel("y (east) [m]")
    a.set_zlabel("altitude -z [m]")
    a.legend(loc="best", fontsize="small")
    if title:
        a.set_title(title)
    return _save(fig, path)


def plot_top_view(path, p, p_d, *, extra: Mapping | None = None,
                  title: str | None = None) -> Path:
    """Fig. 9 style: top view, east to the right and north up (a map), equal scales."""
    p_d = np.asarray(p_d, float)
    fig = Figure(figsize=(6.5, 6.0), layout="constrained")
    a = fig.add_subplot()
    for label, q in _paths(p, extra).items():
        a.plot(q[:, 1], q[:, 0], label=label)
    a.plot(p_d[:, 1], p_d[:, 0], label="reference", **_REF_STYLE)
    a.set_xlabel("y (east) [m]")
    a.set_ylabel("x (north) [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(True, alpha=0.3)
    a.legend(loc="best", fontsize="small")
    if title:
        a.set_title(title)
    return _save(fig, path)


def plot_errors(path, t, p, p_d, psi, psi_d, *, title: str | None = None) -> Path:
    """Tracking errors over time: e_x, e_y, e_z, |e| (m) and the wrapped yaw error (rad)."""
    t = np.asarray(t, float)
    e = np.asarray(p, float) - np.asarray(p_d, float)
    fig, ax = _grid(2, 1, title, size=(9.0, 6.0))
    for k, name in enumerate(("e_x", "e_y", "e_z")):
        ax[0].plot(t, e[:, k], label=name, linewidth=1.0)
    ax[0].plot(t, np.linalg.norm(e, axis=1), label="|e|", color="k", linewidth=1.2)
    ax[0].set_ylabel("position error [m]")
    ax[0].legend(loc="best", fontsize="small", ncol=4)
    ax[1].plot(t, wrap_angle(np.asarray(psi, float) - np.asarray(psi_d, float)))
    ax[1].set_ylabel("yaw error [rad]")
    ax[1].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    return _save(fig, path)


def tracking_figures(out_dir, t, p, p_d, psi, psi_d, *, inputs=None, limits=None,
                     prefix: str = "", title: str | None = None) -> dict[str, Path]:
    """All figures of one flight into ``out_dir``; returns ``{name: path}``.

    ``inputs`` is ``(omega1, omega2, delta_cx, delta_cy)`` arrays on ``t`` (or None to skip).
    Names: states, inputs, path3d, topview, errors; files ``{prefix}{name}.png``.
    """
    d = Path(out_dir)
    out = {
        "states": plot_states(d / f"{prefix}states.png", t, p, p_d, psi, psi_d, title=title),
    }
    if inputs is not None:
        out["inputs"] = plot_inputs(d / f"{prefix}inputs.png", t, *inputs, limits=limits,
                                    title=title)
    out["path3d"] = plot_path_3d(d / f"{prefix}path3d.png", p, p_d, title=title)
    out["topview"] = plot_top_view(d / f"{prefix}topview.png", p, p_d, title=title)
    out["errors"] = plot_errors(d / f"{prefix}errors.png", t, p, p_d, psi, psi_d, title=title)
    return out
