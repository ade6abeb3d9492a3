"""Campaign outputs: the run table (CSV), the summary (JSON + CSV), the HTML report, the worst
runs' replay files and the sweep plot.

- ``runs.csv``: one row per (run, controller): ``run``, ``controller``, ``engine``, ``seed``,
  the drawn values (``section.key`` columns), every metric, ``crashed``, ``success``, ``failed``
  (the criteria it missed, ``;``-separated), ``status`` (ok, failed or crashed) and ``reason``
  (why a crashed run did: ground, divergence, an exception). Rows not flown (a Ctrl-C) are left
  out.
- ``summary.json`` / ``summary.csv``: per controller the success rate with its Wilson 95 %
  interval, and p50 / p95 / p99 of each metric (NaN values, e.g. a never-settled run, left out
  of the percentiles and counted in ``nan``).
- ``report.html``: the summary, per metric a histogram and an empirical CDF of every controller
  (PNG, matplotlib's object API on the Agg canvas), success rate against each sampled variable
  (runs binned by the variable's quantiles), and the worst runs with links to their replays.
"""

from __future__ import annotations

import csv
import html
import json
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from experiments.campaign.engine import METRIC_KEYS
from experiments.campaign.replay import write_replay
from experiments.campaign.runner import Table
from gcs_tools.logs.metrics import json_safe

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (E. B. Wilson, 1927); (nan, nan) if n = 0.

    centre = (p + z^2 / 2n) / (1 + z^2 / n), half width = z sqrt(p (1 - p) / n + z^2 / 4n^2)
    / (1 + z^2 / n), with p = successes / n. The bounds are clipped to [0, 1] and to contain p:
    at p = 0 or 1 the exact bound equals p, and round-off would otherwise put it past p (a
    negative error bar).
    """
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / den
    return min(max(0.0, centre - half), p), max(min(1.0, centre + half), p)


def summarise(table: Table) -> dict:
    """Per controller: runs, successes, rate, Wilson 95 % bounds, metric percentiles."""
    ok = table.success()
    out = {}
    for c, name in enumerate(table.controllers):
        done = table.done[c]
        n = int(done.sum())
        s = int((ok[c] & done).sum())
        lo, hi = wilson_interval(s, n)
        metrics = {}
        for key in METRIC_KEYS:
            v = table.metric(c, key)[done]
            f = v[np.isfinite(v)]
            p = (np.percentile(f, [50, 95, 99]) if f.size else [math.nan] * 3)
            metrics[key] = {"p50": float(p[0]), "p95": float(p[1]), "p99": float(p[2]),
                            "nan": int(v.size - f.size)}
        out[name] = {"runs": n, "successes": s, "success_rate": s / n if n else math.nan,
                     "wilson95_low": lo, "wilson95_high": hi,
                     "engine": table.engines.get(name, ""),
                     "crashed": int(table.crashed[c][done].sum()),
                     "metrics": metrics}
    return out


def write_table(table: Table, path: Path) -> Path:
    """``runs.csv`` (module doc), rows by run then controller."""
    ok = table.success()
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "controller", "engine", "seed", *table.value_columns, *METRIC_KEYS,
                    "crashed", "success", "failed", "status", "reason"])
        for i in range(table.n):
            for c, name in enumerate(table.controllers):
                if not table.done[c, i]:
                    continue
                w.writerow([i, name, table.engines.get(name, ""), int(table.seeds[c, i]),
                            *(repr(float(x)) for x in table.values[c, i]),
                            *(repr(float(x)) for x in table.metrics[c, i]),
                            int(table.crashed[c, i]), int(ok[c, i]),
                            ";".join(table.failed_criteria(c, i)), table.status(c, i),
                            table.reasons[c, i]])
    return path


def read_table_csv(path: Path) -> list[dict[str, str]]:
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


def write_summary(summary: dict, out_dir: Path) -> tuple[Path, Path]:
    pj = out_dir / "summary.json"
    pj.write_text(json.dumps(json_safe(summary), indent=2) + "\n")
    pc = out_dir / "summary.csv"
    with pc.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", "runs", "successes", "success_rate", "wilson95_low",
                    "wilson95_high", "metric", "p50", "p95", "p99", "nan"])
        for name, s in summary.items():
            for key, m in s["metrics"].items():
                w.writerow([name, s["runs"], s["successes"], s["success_rate"],
                            s["wilson95_low"], s["wilson95_high"], key, m["p50"], m["p95"],
                            m["p99"], m["nan"]])
    return pj, pc


# --- figures -----------------------------------------------------------------------------------


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=90)
    return path


def metric_figure(table: Table, key: str, path: Path) -> Path:
    """Histogram and empirical CDF of one metric, one colour per controller."""
    fig = Figure(figsize=(9.0, 3.4), layout="constrained")
    ah, ac = fig.subplots(1, 2)
    vals = [np.sort(v[np.isfinite(v)]) for v in
            (table.metric(c, key)[table.done[c]] for c in range(len(table.controllers)))]
    every = np.concatenate(vals) if vals else np.zeros(0)
    nb = min(40, max(5, every.size // (5 * max(len(vals), 1))))
    log = every.size > 0 and every.min() > 0.0 and every.max() / every.min() > 50.0
    if log:  # controllers decades apart: log axes, so that each shows its shape
        bins = np.geomspace(every.min(), every.max(), nb + 1)
        for a in (ah, ac):
            a.set_xscale("log")
    else:
        bins = nb if every.size == 0 or every.min() == every.max() else \
            np.linspace(every.min(), every.max(), nb + 1)
    for name, v in zip(table.controllers, vals, strict=True):
        if v.size == 0:
            continue
        ah.hist(v, bins=bins, alpha=0.5, label=name)
        ac.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=name)
    bound = table.spec.criteria.get(key)
    for a in (ah, ac):
        if bound is not None:
            a.axvline(bound, color="tab:red", linestyle="--", linewidth=1.0, label="criterion")
        a.set_xlabel(key)
    ah.set_ylabel("runs")
    ac.set_ylabel("fraction of runs <= x")
    if ac.get_legend_handles_labels()[0]:
        ac.legend(fontsize=8)
    return _save(fig, path)


def success_vs_variable_figure(table: Table, col: int, path: Path, bins: int = 8) -> Path:
    """Success rate against one sampled value, runs binned by its quantiles."""
    fig = Figure(figsize=(5.0, 3.2), layout="constrained")
    ax = fig.subplots()
    ok = table.success()
    for c, name in enumerate(table.controllers):
        d = table.done[c]
        x = table.values[c, d, col]
        y = ok[c, d]
        if x.size == 0:
            continue
        edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, bins + 1)))
        if edges.size < 2:
            ax.plot([x[0]], [y.mean()], "o", label=name)
            continue
        k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
        rate = np.array([y[k == j].mean() if np.any(k == j) else np.nan
                         for j in range(edges.size - 1)])
        ax.plot(0.5 * (edges[1:] + edges[:-1]), rate, "o-", label=name)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(table.value_columns[col])
    ax.set_ylabel("success rate")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return _save(fig, path)


def sweep_figure(levels: list[float], rates: dict[str, list[tuple[float, float, float]]],
                 variable: str, min_success: float, path: Path) -> Path:
    """Success rate (Wilson 95 % bars) against the sweep intensity, per controller."""
    fig = Figure(figsize=(6.0, 3.6), layout="constrained")
    ax = fig.subplots()
    for name, rs in rates.items():
        x = levels[:len(rs)]
        r = np.array(rs)
        yerr = np.clip([r[:, 0] - r[:, 1], r[:, 2] - r[:, 0]], 0.0, None)  # NaN bounds: 0
        ax.errorbar(x, r[:, 0], yerr=np.nan_to_num(yerr), marker="o",
                    capsize=3, label=name)
    ax.axhline(min_success, color="tab:red", linestyle="--", linewidth=1.0, label="bound")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel(f"intensity of {variable} (x its distribution)")
    ax.set_ylabel("success rate")
    ax.legend(fontsize=8)
    return _save(fig, path)


# --- worst runs and the HTML -------------------------------------------------------------------


def worst_runs(table: Table, k: int = 5) -> list[tuple[int, int, float]]:
    """Up to ``k`` worst (controller, run, score) per controller: failed first, then by the
    largest ratio metric / bound over the criteria (rms_position_error_m if there are none)."""
    crit = table.spec.criteria or {"rms_position_error_m": 1.0}
    out = []
    ok = table.success()
    for c in range(len(table.controllers)):
        idx = np.flatnonzero(table.done[c])
        if idx.size == 0:
            continue
        score = np.zeros(idx.size)
        for key, bound in crit.items():
            v = table.metric(c, key)[idx]
            r = np.where(np.isfinite(v), v / bound if bound > 0 else v, np.inf)
            score = np.maximum(score, r)
        score = np.where(table.crashed[c, idx], np.inf, score)
        order = np.lexsort((-score, ok[c, idx]))
        out += [(c, int(idx[j]), float(score[j])) for j in order[:k]]
    return out


#: crashed runs given a replay directory besides the worst ones, per controller (at most)
CRASHED_REPLAYS = 50


def replay_runs(table: Table, k: int = 5) -> list[tuple[int, int, float]]:
    """The runs that get a replay directory: :func:`worst_runs`, then every crashed run not
    among them (up to :data:`CRASHED_REPLAYS` per controller), crashed first."""
    out = worst_runs(table, k)
    seen = {(c, i) for c, i, _ in out}
    for c in range(len(table.controllers)):
        extra = [int(i) for i in np.flatnonzero(table.done[c] & table.crashed[c])
                 if (c, int(i)) not in seen]
        out += [(c, i, math.inf) for i in extra[:CRASHED_REPLAYS]]
    return out


def write_report(table: Table, out_dir: Path, base, *, worst: int = 5,
                 sweep_png: Path | None = None, variables=None) -> Path:
    """Every output of the module doc into ``out_dir``; returns report.html."""
    from experiments.campaign.sampling import run_input

    out_dir.mkdir(parents=True, exist_ok=True)
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    write_table(table, out_dir / "runs.csv")
    summary = summarise(table)
    write_summary(summary, out_dir)
    spec = table.spec
    e = html.escape
    parts = [f"<html><head><meta charset='utf-8'><title>{e(spec.name)}</title><style>"
             "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
             "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}</style></head><body>",
             f"<h1>Campaign {e(spec.name)}</h1>",
             f"<p>Base scenario <code>{e(spec.scenario)}</code>, {table.n} runs per controller, "
             f"seed {spec.seed}, duration {base.duration_s:g} s, metrics after "
             f"{spec.after_s:g} s. Success: not crashed and "
             + (", ".join(f"<code>{e(k)}</code> &le; {v:g}" for k, v in spec.criteria.items())
                or "no criteria") + ".</p>"]
    if sweep_png is not None:
        parts.append(f"<h2>Sweep</h2><img src='{e(sweep_png.name)}'>")
    parts.append("<h2>Success rate</h2><table><tr><th>controller</th><th>engine</th>"
                 "<th>runs</th><th>successes</th><th>rate</th><th>Wilson 95 %</th>"
                 "<th>crashed</th></tr>")
    for name, s in summary.items():
        parts.append(f"<tr><td>{e(name)}</td><td>{e(s['engine'])}</td><td>{s['runs']}</td>"
                     f"<td>{s['successes']}</td><td>{s['success_rate']:.3f}</td>"
                     f"<td>[{s['wilson95_low']:.3f}, {s['wilson95_high']:.3f}]</td>"
                     f"<td>{s['crashed']}</td></tr>")
    parts.append("</table><h2>Metrics (p50 / p95 / p99)</h2><table><tr><th>metric</th>"
                 + "".join(f"<th>{e(n)}</th>" for n in summary) + "</tr>")
    for key in METRIC_KEYS:
        parts.append(f"<tr><td>{e(key)}</td>" + "".join(
            "<td>{p50:.4g} / {p95:.4g} / {p99:.4g}</td>".format(**s["metrics"][key])
            for s in summary.values()) + "</tr>")
    parts.append("</table><h2>Distributions</h2>")
    for key in METRIC_KEYS:
        p = metric_figure(table, key, fig_dir / f"metric_{key}.png")
        parts.append(f"<h3>{e(key)}</h3><img src='figures/{p.name}'>")
    if table.value_columns:
        parts.append("<h2>Success rate against each sampled variable</h2>")
        for j, col in enumerate(table.value_columns):
            safe = "".join(ch if ch.isalnum() else "_" for ch in col)
            p = success_vs_variable_figure(table, j, fig_dir / f"success_{safe}.png")
            parts.append(f"<img src='figures/{p.name}'>")
    worst_dir = out_dir / "worst"
    if worst_dir.is_dir():  # replays of an earlier campaign in the same directory
        for old in worst_dir.glob("run*-*"):
            if old.is_dir() and (old / "scenario.toml").exists():
                for f in old.iterdir():
                    f.unlink()
                old.rmdir()
    parts.append("<h2>Worst and crashed runs</h2><p>Each directory holds the scenario and "
                 "vehicle files that replay the run alone (README.txt: the commands).</p><table>"
                 "<tr><th>controller</th><th>run</th><th>score</th><th>failed</th>"
                 "<th>rms_position_error_m</th><th>reason</th><th>replay</th></tr>")
    for c, i, score in replay_runs(table, worst):
        name = table.controllers[c]
        run, _ = run_input(spec, base, i, variables)
        d = write_replay(out_dir / "worst" / f"run{i:06d}-{name}", run, name,
                         title=f"campaign {spec.name}, run {i}, controller {name}")
        rms = table.metric(c, "rms_position_error_m")[i]
        parts.append(f"<tr><td>{e(name)}</td><td>{i}</td><td>{score:.3g}</td>"
                     f"<td>{e(';'.join(table.failed_criteria(c, i)) or '-')}</td>"
                     f"<td>{rms:.4g}</td><td>{e(table.reasons[c, i]) or '-'}</td>"
                     f"<td><a href='worst/{d.name}/README.txt'>"
                     f"worst/{e(d.name)}</a></td></tr>")
    parts.append("</table></body></html>\n")
    path = out_dir / "report.html"
    path.write_text("\n".join(parts))
    return path
