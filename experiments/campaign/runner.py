"""Run a campaign in chunks: in this process or as Dask tasks, rows back as chunks finish.

A task is :func:`run_chunk` ``(spec, run indices, controller, intensity) -> ChunkResult``: pure
(the runs are rebuilt from the spec and their indices, :mod:`experiments.campaign.sampling`), so
any worker can fly it, and a task whose worker dies is simply flown again by another one (the
Dask scheduler does this by itself) with the same result. The table is therefore the same for
any chunk size, any number of workers and any failures along the way.

:class:`Table` holds the results as numeric arrays (one row per run and controller: the drawn
values, the world seed, the metrics, crash and success flags), filled by run index as chunks
arrive, so memory is a few hundred bytes per row whatever the number of runs, and the rows
finished so far survive a Ctrl-C. A run whose flight diverged or raised is a ``crashed`` row with
its reason (``experiments.campaign.engine``), never the campaign's end.

Dask: ``dask.distributed``; :func:`run_dask` takes a ``Client``; :func:`local_client` starts a
``LocalCluster(n_workers=cores, threads_per_worker=1)`` (scheduler on a free port, no dashboard).
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from experiments.campaign.engine import METRIC_KEYS, fly
from experiments.campaign.sampling import load_base, run_inputs
from experiments.campaign.spec import Spec, Variable
from glmav import jit


@dataclass
class ChunkResult:
    """What one task returns for its runs and controller."""

    controller: str
    indices: np.ndarray  # (n,) run indices
    seeds: np.ndarray  # (n,) world seeds
    values: np.ndarray  # (n, n_value_columns)
    metrics: np.ndarray  # (n, len(METRIC_KEYS))
    crashed: np.ndarray  # (n,) bool
    engine: str
    reasons: tuple[str, ...] = ()  # (n,) why each crashed run did ("" for the others)


def variables_at(spec: Spec, intensity: float | None) -> tuple[Variable, ...]:
    """The spec's variables, the sweep variable scaled by ``intensity`` (None: as written)."""
    if intensity is None or spec.sweep is None:
        return spec.variables
    return tuple(v.scaled(intensity) if v.name == spec.sweep.variable else v
                 for v in spec.variables)


def value_columns(spec: Spec) -> list[str]:
    return [c for v in spec.variables for c in v.columns()]


def run_chunk(spec: Spec, indices, controller: str, intensity: float | None = None
              ) -> ChunkResult:
    """Fly runs ``indices`` of ``spec`` with ``controller`` (a Dask task; pure). In a Dask
    worker the parallel kernels run on one thread (the workers are the parallelism there)."""
    if _in_dask_worker():
        jit.set_threads(1)
    base = load_base(spec)
    vs = variables_at(spec, intensity)
    runs, rows, seeds = [], [], []
    for run, vals in run_inputs(spec, base, indices, vs):
        runs.append(run)
        seeds.append(run.scenario.seed)
        row = []
        for v in vs:
            x = vals[v.name]
            row += list(x) if isinstance(x, tuple) else [x]
        rows.append(row)
    metrics, crashed, engine, reasons = fly(runs, controller, base.duration_s,
                                            after_s=spec.after_s)
    m = np.column_stack([metrics[k] for k in METRIC_KEYS])
    return ChunkResult(controller, np.asarray(indices, dtype=np.int64),
                       np.asarray(seeds, dtype=np.int64),
                       np.asarray(rows, dtype=float).reshape(len(runs), -1), m, crashed, engine,
                       tuple(reasons))


def _in_dask_worker() -> bool:
    try:
        from distributed import get_worker

        get_worker()
    except (ImportError, ValueError):
        return False
    return True


def chunks(n_runs: int, size: int) -> list[np.ndarray]:
    return [np.arange(a, min(a + size, n_runs)) for a in range(0, n_runs, size)]


class Table:
    """Every (run, controller) row of a campaign (module doc)."""

    def __init__(self, spec: Spec, n_runs: int | None = None) -> None:
        self.spec = spec
        self.n = spec.samples if n_runs is None else n_runs
        self.controllers = spec.controllers
        self.value_columns = value_columns(spec)
        nc = len(self.controllers)
        self.done = np.zeros((nc, self.n), dtype=bool)
        self.seeds = np.zeros((nc, self.n), dtype=np.int64)
        self.values = np.full((nc, self.n, len(self.value_columns)), np.nan)
        self.metrics = np.full((nc, self.n, len(METRIC_KEYS)), np.nan)
        self.crashed = np.zeros((nc, self.n), dtype=bool)
        self.reasons = np.full((nc, self.n), "", dtype=object)  # why a crashed run did
        self.engines: dict[str, str] = {}

    def add(self, r: ChunkResult) -> int:
        c = self.controllers.index(r.controller)
        self.done[c, r.indices] = True
        self.seeds[c, r.indices] = r.seeds
        self.values[c, r.indices] = r.values
        self.metrics[c, r.indices] = r.metrics
        self.crashed[c, r.indices] = r.crashed
        if r.reasons:
            self.reasons[c, r.indices] = list(r.reasons)
        self.engines[r.controller] = r.engine
        return r.indices.size

    def metric(self, c: int, key: str) -> np.ndarray:
        return self.metrics[c, :, METRIC_KEYS.index(key)]

    def success(self) -> np.ndarray:
        """(controllers, runs): not crashed and every criterion met (NaN fails)."""
        ok = ~self.crashed
        for key, bound in self.spec.criteria.items():
            with np.errstate(invalid="ignore"):
                ok = ok & (self.metrics[:, :, METRIC_KEYS.index(key)] <= bound)
        return ok

    def failed_criteria(self, c: int, i: int) -> list[str]:
        out = ["crashed"] if self.crashed[c, i] else []
        for key, bound in self.spec.criteria.items():
            v = self.metrics[c, i, METRIC_KEYS.index(key)]
            if not v <= bound:
                out.append(key)
        return out

    def status(self, c: int, i: int) -> str:
        """``crashed`` (a diverging, raising or grounded flight), ``failed`` (a criterion
        missed) or ``ok``."""
        if self.crashed[c, i]:
            return "crashed"
        return "failed" if self.failed_criteria(c, i) else "ok"

    def rows_done(self) -> int:
        return int(self.done.sum())


class Progress:
    """Runs done, runs/s and ETA on one stderr line."""

    def __init__(self, total: int, label: str = "", stream=None, min_interval_s: float = 0.2):
        self.total, self.label = total, label
        self.stream = sys.stderr if stream is None else stream
        self.t0 = time.perf_counter()
        self.done = 0
        self._last = -math.inf
        self.min_interval_s = min_interval_s

    def update(self, n: int, force: bool = False) -> None:
        self.done += n
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval_s and self.done < self.total:
            return
        self._last = now
        el = max(now - self.t0, 1e-9)
        rate = self.done / el
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 24
        fill = int(width * self.done / max(self.total, 1))
        bar = "#" * fill + "." * (width - fill)
        eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ? s"
        print(f"\r{self.label}[{bar}] {self.done}/{self.total} runs  {rate:8.1f} runs/s  "
              f"ETA {eta_s}", end="", file=self.stream, flush=True)

    def close(self) -> None:
        print(file=self.stream, flush=True)


def tasks(spec: Spec, n_runs: int, chunk_runs: int) -> list[tuple[np.ndarray, str]]:
    """Every (indices, controller) task, chunk-major so that controllers finish together."""
    return [(idx, c) for idx in chunks(n_runs, chunk_runs) for c in spec.controllers]


def run_local(spec: Spec, table: Table, *, intensity: float | None = None,
              chunk_runs: int | None = None,
              on_chunk: Callable[[ChunkResult], None] | None = None, jobs: int = 1,
              threads: int | None = None) -> Table:
    """Every task in this process (tests, small campaigns, ``--no-dask``): in order, or
    ``jobs`` at once on threads of this process, each chunk's kernels then on ``threads``
    numba threads (default 1). The kernels release the GIL (``glmav.jit``), so the chunks'
    kernels run at once and only the Python between them takes turns: on two cores, two chunks
    at once go faster than one chunk over two numba threads, whose Python between the kernels
    runs on one core while the other waits. The table is the same either way; on an exception
    (KeyboardInterrupt included) the chunks not started are cancelled, those in flight finish
    and their rows are added, and it propagates with every finished row in ``table``."""
    todo = tasks(spec, table.n, chunk_runs or spec.chunk_runs)
    if jobs <= 1:
        for idx, c in todo:
            _add(table, run_chunk(spec, idx, c, intensity), on_chunk)
        return table
    from concurrent.futures import ThreadPoolExecutor, as_completed

    def task(idx, c):
        jit.set_threads(threads or 1)  # per thread: this pool thread's kernels
        return run_chunk(spec, idx, c, intensity)

    pool = ThreadPoolExecutor(jobs, thread_name_prefix="campaign-chunk")
    futs = [pool.submit(task, idx, c) for idx, c in todo]
    added = set()
    try:
        for fut in as_completed(futs):
            _add(table, fut.result(), on_chunk)
            added.add(fut)
    except BaseException:
        for f in futs:
            f.cancel()
        pool.shutdown(wait=True)  # the chunks in flight finish: their rows are kept
        for f in futs:
            if f not in added and not f.cancelled() and f.exception() is None:
                _add(table, f.result(), on_chunk)
        raise
    pool.shutdown(wait=True)
    return table


def _add(table: Table, r: ChunkResult, on_chunk) -> None:
    table.add(r)
    if on_chunk is not None:
        on_chunk(r)


def run_dask(spec: Spec, table: Table, client, *, intensity: float | None = None,
             chunk_runs: int | None = None,
             on_chunk: Callable[[ChunkResult], None] | None = None) -> Table:
    """Every task on a Dask cluster; rows land in ``table`` as tasks finish. On an exception
    (KeyboardInterrupt included) the pending tasks are cancelled and it propagates; the rows
    already in ``table`` stay."""
    from distributed import as_completed

    futs = [client.submit(run_chunk, spec, idx, c, intensity, pure=False)
            for idx, c in tasks(spec, table.n, chunk_runs or spec.chunk_runs)]
    try:
        for fut in as_completed(futs):
            r = fut.result()
            table.add(r)
            if on_chunk is not None:
                on_chunk(r)
    finally:
        client.cancel([f for f in futs if not f.done()])
    return table


def local_client(n_workers: int | None = None, *, processes: bool = True):
    """A Client on a fresh LocalCluster: ``n_workers`` (default: the machine's cores) worker
    processes of one thread, scheduler on a free port, no dashboard."""
    import dask
    from distributed import Client, LocalCluster

    n = (os.cpu_count() or 1) if n_workers is None else n_workers
    # the workers' statistical profiler samples every thread every 10 ms, holding the GIL that
    # the compute thread needs: off for these one-task-at-a-time workers
    with dask.config.set({"distributed.worker.profile.enabled": False}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes,
                               scheduler_port=0, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
    return Client(cluster)


def close_client(client) -> None:
    cluster = getattr(client, "cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()

