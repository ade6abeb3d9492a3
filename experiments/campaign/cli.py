"""``glmav-campaign``: Monte Carlo robustness campaigns (spec format: experiments.campaign.spec).

    glmav-campaign SPEC.toml --out DIR               # LocalCluster on this machine's cores
    glmav-campaign SPEC.toml --out DIR --scheduler tcp://HOST:8786   # an existing cluster
    glmav-campaign SPEC.toml --out DIR --no-dask     # in this process
    glmav-campaign SPEC.toml --out DIR --sweep       # raise [sweep] variable until it fails
    glmav-campaign --replay DIR/worst/run000003-robust --controller robust

Writes runs.csv, summary.json/csv, report.html (figures/, worst/ replays) into DIR; a sweep
also sweep.csv, sweep.png and levels/<k>/. Progress (runs done, runs/s, ETA) on stderr. Ctrl-C
stops the campaign and keeps the rows finished so far (exit 130). A bad spec or option: one
line naming the key and the problem, exit 2.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path

from autopilot.control import registry
from autopilot.control.contract import ContractError
from experiments.campaign.report import (
    sweep_figure,
    wilson_interval,
    write_report,
    write_summary,
    write_table,
)
from experiments.campaign.runner import (
    Progress,
    Table,
    close_client,
    local_client,
    run_dask,
    run_local,
    variables_at,
)
from experiments.campaign.sampling import load_base
from experiments.campaign.spec import SpecError, load_spec

PROG = "glmav-campaign"


def _fail(msg: str) -> int:
    print(f"{PROG}: {msg}", file=sys.stderr)
    return 2


def _run(spec, table, args, client, intensity=None, label=""):
    progress = Progress(table.n * len(spec.controllers), label)
    chunk = args.chunk_runs or spec.chunk_runs
    try:
        if client is None:
            run_local(spec, table, intensity=intensity, chunk_runs=chunk,
                      on_chunk=lambda r: progress.update(r.indices.size), jobs=args.jobs,
                      threads=args.threads)
        else:
            run_dask(spec, table, client, intensity=intensity, chunk_runs=chunk,
                     on_chunk=lambda r: progress.update(r.indices.size))
    finally:
        progress.close()


def _replay(args) -> int:
    from experiments.campaign.engine import fly_scalar_one
    from experiments.campaign.replay import read_replay

    if not args.controller:
        return _fail("--replay needs --controller NAME")
    try:
        run = read_replay(args.replay)
    except (OSError, ValueError) as exc:
        return _fail(str(exc))
    m, crashed, _ = fly_scalar_one(run, args.controller, run.scenario.duration_s)
    print(f"{args.replay}: {args.controller}, {run.scenario.duration_s:g} s"
          + (", CRASHED" if crashed else ""))
    for k, v in m.items():
        print(f"  {k:<24} {v:.6g}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n")[0])
    ap.add_argument("spec", nargs="?", type=Path, help="campaign spec (TOML)")
    ap.add_argument("--out", type=Path, default=None, help="output directory")
    ap.add_argument("--scheduler", default=None, metavar="ADDR",
                    help="Dask scheduler address (tcp://HOST:PORT) of an existing cluster")
    ap.add_argument("--workers", type=int, default=None,
                    help="LocalCluster worker processes (default: the machine's cores)")
    ap.add_argument("--no-dask", action="store_true", help="fly every chunk in this process")
    ap.add_argument("--jobs", type=int, default=None,
                    help="with --no-dask: chunks flown at once, on threads of this process "
                         "(default: every CPU, or 1 with --threads)")
    ap.add_argument("--threads", type=int, default=None,
                    help="with --no-dask: numba threads of each chunk's batched kernels "
                         "(default: 1, or every CPU with --jobs 1)")
    ap.add_argument("--samples", type=int, default=None, help="override campaign.samples")
    ap.add_argument("--chunk-runs", type=int, default=None, help="override campaign.chunk_runs")
    ap.add_argument("--sweep", action="store_true", help="sweep mode ([sweep] table)")
    ap.add_argument("--worst", type=int, default=5, help="worst runs kept per controller")
    ap.add_argument("--replay", type=Path, default=None, help="fly one replay directory")
    ap.add_argument("--controller", default=None, help="controller of --replay")
    args = ap.parse_args(argv)
    if args.replay is not None:
        return _replay(args)
    if args.spec is None or args.out is None:
        return _fail("need SPEC.toml and --out DIR (or --replay DIR --controller NAME)")
    for name in ("samples", "chunk_runs", "workers", "worst", "threads", "jobs"):
        v = getattr(args, name)
        if v is not None and v < (0 if name == "worst" else 1):
            return _fail(f"--{name.replace('_', '-')}: must be >= 1, got {v}")
    try:
        spec = load_spec(args.spec)
        if args.samples is not None:
            import dataclasses

            spec = dataclasses.replace(spec, samples=args.samples)
        if args.sweep and spec.sweep is None:
            raise SpecError("sweep: --sweep needs a [sweep] table in the spec")
        base = load_base(spec)
        from experiments.campaign.sampling import run_input

        run_input(spec, base, 0, variables_at(spec, spec.sweep.intensities[-1]
                                              if args.sweep else None))  # checks the keys
        for name in spec.controllers:  # a gain file or a law that breaks the contract: now
            registry.select(name).build(base.vehicle_nominal)
    except (SpecError, ValueError) as exc:
        return _fail(str(exc))
    for name in ("threads", "jobs"):
        if getattr(args, name) is not None and not args.no_dask:
            return _fail(f"--{name}: with --no-dask only (a Dask worker runs one chunk on one "
                         "thread)")
    if args.jobs is None:
        args.jobs = 1 if args.threads is not None else (os.cpu_count() or 1)
    if args.threads is not None:
        from glmav import jit

        try:
            jit.set_threads(args.threads)  # validated here; each chunk's thread sets it too
        except ValueError as exc:
            return _fail(f"--{exc}")
    args.out.mkdir(parents=True, exist_ok=True)
    client = None
    interrupted = False
    try:
        if not args.no_dask:
            if args.scheduler:
                from distributed import Client

                try:
                    client = Client(args.scheduler, timeout=10)
                except (OSError, TimeoutError) as exc:
                    print(f"{PROG}: cannot reach scheduler {args.scheduler}: {exc}",
                          file=sys.stderr)
                    return 1
            else:
                client = local_client(args.workers)
        if args.sweep:
            interrupted = _sweep(spec, base, args, client)
        else:
            table = Table(spec)
            try:
                _run(spec, table, args, client)
            except KeyboardInterrupt:
                interrupted = True
                print(f"{PROG}: interrupted; keeping {table.rows_done()} finished rows",
                      file=sys.stderr)
            path = write_report(table, args.out, base, worst=args.worst)
            _print_summary(table)
            print(f"runs.csv, summary.json and {path.name} in {args.out}/")
    except (SpecError, ContractError) as exc:  # a later run drew an invalid value, or a law
        return _fail(str(exc))                 # broke the contract at its first update
    finally:
        if client is not None:
            if args.scheduler:
                client.close()
            else:
                close_client(client)
    return 130 if interrupted else 0


def _print_summary(table: Table) -> None:
    from experiments.campaign.report import summarise

    for name, s in summarise(table).items():
        print(f"{name:>10}: {s['successes']}/{s['runs']} succeeded = {s['success_rate']:.3f} "
              f"(Wilson 95 % [{s['wilson95_low']:.3f}, {s['wilson95_high']:.3f}]), "
              f"rms_position_error_m p50 {s['metrics']['rms_position_error_m']['p50']:.4g} "
              f"p95 {s['metrics']['rms_position_error_m']['p95']:.4g} [{s['engine']}]")


def _sweep(spec, base, args, client) -> bool:
    """Raise the sweep variable's intensity level by level until every controller's success
    rate is below the bound; returns True if interrupted."""
    sw = spec.sweep
    rates: dict[str, list[tuple[float, float, float]]] = {c: [] for c in spec.controllers}
    levels: list[float] = []
    rows = []
    table = None
    interrupted = False
    for k, s in enumerate(sw.intensities):
        table = Table(spec)
        try:
            _run(spec, table, args, client, intensity=s, label=f"{sw.variable} x{s:g} ")
        except KeyboardInterrupt:
            interrupted = True
        lvl = args.out / "levels" / f"{k:02d}"
        lvl.mkdir(parents=True, exist_ok=True)
        write_table(table, lvl / "runs.csv")
        from experiments.campaign.report import summarise

        summ = summarise(table)
        write_summary(summ, lvl)
        levels.append(s)
        below = True
        for name, sm in summ.items():
            lo, hi = wilson_interval(sm["successes"], sm["runs"])
            rates[name].append((sm["success_rate"], lo, hi))
            rows.append([s, name, sm["runs"], sm["successes"], sm["success_rate"], lo, hi])
            below &= sm["success_rate"] < sw.min_success
            print(f"{sw.variable} x{s:g}: {name} success {sm['success_rate']:.3f}")
        if interrupted or below:
            break
    with (args.out / "sweep.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["intensity", "controller", "runs", "successes", "success_rate",
                    "wilson95_low", "wilson95_high"])
        w.writerows(rows)
    png = sweep_figure(levels, rates, sw.variable, sw.min_success, args.out / "sweep.png")
    write_report(table, args.out, base, worst=args.worst, sweep_png=png,
                 variables=variables_at(spec, levels[-1]))
    print(f"sweep.csv, sweep.png and report.html (last level) in {args.out}/")
    return interrupted


if __name__ == "__main__":
    sys.exit(main())
