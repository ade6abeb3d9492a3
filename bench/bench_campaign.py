"""Campaign throughput: closed-loop vehicle-steps/s of the batched engine.

Prints seven tables (each rate the median of three chunks, with [min-max]):

1. against the batch size (1, 64, 1024, 4096, 16384 runs in one process) and the numba threads
   of the batched loops (1, and every CPU): the ``robust`` controller on Scenario 2 with a
   sampled true vehicle (mass, inertia, rotor lag) and load phase; vehicle-steps/s of the whole
   chunk (setup included) and of the time loop alone (the steps after the first compiled
   whole, ``experiments.campaign.fused``, as a campaign flies them);
1b. the flight compiled whole against the per-step loop, alternated in one sitting;
2. against the number of Dask workers (LocalCluster, one thread each) at one batch size, and
   the in-process runner's two ways of using every core (one chunk over the numba threads, or
   a chunk per core at once on threads of the process);
3. where the time of one step goes at that batch size (measurement, controller, metrics, world
   step: loads + wind, RK4), the per-step loop instrumented (the compiled flight runs the same
   stages without the Python and the waits between them);
4. resident memory: the peak RSS of this process flying campaigns of 1 000 and 100 000 very
   short runs in chunks (the run table plus one chunk in flight), and the table's own size;
5. every registered law batched (``autopilot.control.registry.build_batch``): its best batch
   size's rate on one thread and on every thread, with the sitting's two-core scaling before and
   after (:func:`core_scaling`: two threads of a compiled floating-point loop against one, 2.0
   on two free cores; on this VM it read 1.7-2.1x, as the host's other tenants allow);
6. where one thread's CPU goes in each law's flight (``perf`` samples: libm, the compiled
   kernels, the interpreter and numpy between them, the OS), when perf is installed.

Targets: every law >= 1 M vehicle-steps/s at its best batch size on this 2-core machine;
``robust`` >= 2 M on one core and >= 4 M on two, every law >= 2 M on two (table 3 says where the
time goes when a figure is not reached). ``--quick`` runs smaller versions (a smoke test).
"""

from __future__ import annotations

import argparse
import resource
import time
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

from autopilot.control import registry
from experiments.campaign import engine
from experiments.campaign.metrics import MetricAccumulator
from experiments.campaign.runner import Table, close_client, local_client, run_chunk, run_local
from experiments.campaign.sampling import load_base, run_inputs
from experiments.campaign.spec import parse_spec
from glmav import jit

SPEC = {
    "campaign": {"controllers": ["robust"], "scenario": "scenario2", "samples": 1, "seed": 1,
                 "duration_s": 1.0, "after_s": 0.5, "chunk_runs": 4096},
    "criteria": {"rms_position_error_m": 0.05},
    "vary": {"vehicle": {"mass_kg": {"dist": "uniform", "low": -0.1, "high": 0.1},
                         "jxx_kg_m2": {"dist": "uniform", "low": -0.1, "high": 0.1},
                         "rotor_time_constant_s": {"dist": "uniform", "low": 0.002,
                                                   "high": 0.02, "mode": "absolute"}},
             "loads": {"phase_rad": {"dist": "uniform", "low": 0.0, "high": 6.28}}},
}


def spec_for(samples: int, duration_s: float, chunk: int, controller: str = "robust"):
    t = {k: dict(v) for k, v in SPEC.items()}
    t["campaign"] = {**SPEC["campaign"], "samples": samples, "duration_s": duration_s,
                     "chunk_runs": chunk, "controllers": [controller]}
    return parse_spec(t, "bench.toml")


def steps_for(batch: int, budget: float) -> int:
    """Steps per flight so that a chunk is about ``budget`` vehicle-steps (>= 200)."""
    return int(max(200, min(5000, budget / batch)))


def _fly_rate(b: int, n: int, controller: str, fused: bool = True
              ) -> tuple[float, float, float, float]:
    """One chunk of ``b`` runs of ``n`` steps: (setup s, loop s, rate with setup, loop rate);
    ``fused`` False: the per-step loop throughout (engine.fly_batch)."""
    spec = spec_for(b, (n - 1) * 1e-3, b, controller)
    base = load_base(spec)
    t0 = time.perf_counter()
    runs = [r for r, _ in run_inputs(spec, base, range(b))]  # as run_chunk builds a chunk
    t1 = time.perf_counter()
    res = engine.fly_batch(runs, controller, base.duration_s, after_s=spec.after_s,
                           fused=fused)
    t2 = time.perf_counter()
    assert res.metrics["rms_position_error_m"].shape == (b,)
    vs = b * n
    # the loop includes BatchWorld / batched-law construction (per-run wind, rate check)
    return t1 - t0, t2 - t1, vs / (t2 - t0), vs / (t2 - t1)


def _spread(xs) -> str:
    xs = sorted(xs)
    return f"{xs[len(xs) // 2]:>11,.0f} [{xs[0]:,.0f}-{xs[-1]:,.0f}]"


def table_batch(sizes, budget, controller="robust", threads=(1, None), reps=3
                ) -> tuple[int, float]:
    """Vehicle-steps/s against the batch size and the number of numba threads (median of
    ``reps`` chunks, [min-max]); returns the best (batch, rate) on all threads."""
    print(f"\n1. batch size ({controller}, Scenario 2, sampled vehicle; 1 kHz; median "
          f"[min-max] of {reps})")
    print(f"{'runs':>7} {'steps':>6} {'threads':>7} {'setup s':>8} {'loop s':>8} "
          f"{'vehicle-steps/s':>30} {'loop only':>12}")
    best = (0, 0.0)
    _fly_rate(2, 50, controller)  # compiled code loaded
    for b in sizes:
        n = steps_for(b, budget)
        for th in threads:
            nt = jit.set_threads(th)
            rs = [_fly_rate(b, n, controller) for _ in range(reps)]
            rate = sorted(r[2] for r in rs)[reps // 2]
            setup, loop = sorted(r[0] for r in rs)[reps // 2], sorted(r[1] for r in rs)[reps // 2]
            lo = sorted(r[3] for r in rs)[reps // 2]
            print(f"{b:>7} {n:>6} {nt:>7} {setup:>8.2f} {loop:>8.2f} "
                  f"{_spread([r[2] for r in rs]):>30} {lo:>12,.0f}")
            if th is None and rate > best[1]:
                best = (b, rate)
    jit.set_threads(None)
    return best


def table_fused(batch: int, budget: float, names=("robust", "leso"), reps=3) -> None:
    """The flight compiled whole (experiments.campaign.fused: one call a chunk of runs for all
    its steps) against the per-step loop (a compiled call a stage a step, Python between),
    alternated in one sitting; vehicle-steps/s of the time loop (median [min-max])."""
    n = steps_for(batch, budget)
    print(f"\n1b. the flight compiled whole against the per-step loop ({batch} runs, {n} "
          f"steps; time loop only; median [min-max] of {reps}, the two alternated)")
    print(f"{'law':>7} {'threads':>7} {'compiled whole':>30} {'per-step loop':>30} {'ratio':>6}")
    for name in names:
        _fly_rate(2, 50, name)
        _fly_rate(2, 50, name, fused=False)
        for th in (1, None):
            nt = jit.set_threads(th)
            a, b = [], []
            for _ in range(reps):
                a.append(_fly_rate(batch, n, name)[3])
                b.append(_fly_rate(batch, n, name, fused=False)[3])
            ratio = sorted(a)[reps // 2] / sorted(b)[reps // 2]
            print(f"{name:>7} {nt:>7} {_spread(a):>30} {_spread(b):>30} {ratio:>5.2f}x",
                  flush=True)
    jit.set_threads(None)


def _spin(n: int) -> float:
    """n steps of eight independent multiply-add chains: the core's floating-point throughput
    (no memory, no libm), which a second thread on a shared physical core does not double."""
    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.5
    for _ in range(n):
        a0, a1, a2, a3 = a0 * 0.999999 + 1e-7, a1 * 0.999998 + 1e-7, a2 * 0.999997 + 1e-7, \
            a3 * 0.999996 + 1e-7
        a4, a5, a6, a7 = a4 * 0.999995 + 1e-7, a5 * 0.999994 + 1e-7, a6 * 0.999993 + 1e-7, \
            a7 * 0.999992 + 1e-7
    return a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7


_spin = jit.njit(_spin)


def core_scaling(n: int = 100_000_000) -> float:
    """How much of a second core this process gets right now: two threads' rate of
    :func:`_spin` over one thread's (2.0 on two free cores; less while the host's other tenants
    take a core). The campaign's two-thread figures are read against it."""
    _spin(10)
    t = time.perf_counter()
    _spin(n)
    one = n / (time.perf_counter() - t)
    with ThreadPoolExecutor(2) as pool:  # the compiled call releases the GIL
        t = time.perf_counter()
        list(pool.map(_spin, (n, n)))
        two = 2 * n / (time.perf_counter() - t)
    return two / one


def table_laws(sizes, budget, reps=3) -> None:
    """Every registered law batched: the best batch size's vehicle-steps/s on one thread and on
    all (median of ``reps`` chunks, [min-max]; the chunk's setup included, and the time loop
    alone), against the targets."""
    names = registry.names()
    print(f"\n5. every law batched (Scenario 2, sampled vehicle; best of batch sizes {sizes}, "
          f"~{budget:,.0f} vehicle-steps a chunk; median [min-max] of {reps}; the sitting's "
          f"two cores: {core_scaling():.2f}x one on a compiled floating-point loop)")
    print(f"{'law':>7} {'threads':>7} {'batch':>6} {'steps':>6} {'vehicle-steps/s':>30} "
          f"{'loop only':>12}")
    for name in names:
        _fly_rate(2, 50, name)
        for th in (1, None):
            nt = jit.set_threads(th)
            best = None
            for b in sizes:
                n = steps_for(b, budget)
                rs = [_fly_rate(b, n, name) for _ in range(reps)]
                med = sorted(r[2] for r in rs)[reps // 2]
                if best is None or med > best[0]:
                    best = (med, b, n, rs)
            _, b, n, rs = best
            loop = sorted(r[3] for r in rs)[reps // 2]
            print(f"{name:>7} {nt:>7} {b:>6} {n:>6} {_spread([r[2] for r in rs]):>30} "
                  f"{loop:>12,.0f}", flush=True)
    jit.set_threads(None)
    print(f"the sitting's two cores after: {core_scaling():.2f}x one")
    print("targets: every law >= 1 M (best batch); robust >= 2 M on one thread, >= 4 M on two; "
          "every law >= 2 M on two")


def table_workers(batch: int, workers, tasks_per_worker: int, steps: int) -> None:
    print(f"\n2. Dask workers (LocalCluster, 1 thread each), {batch} runs per task, "
          f"{steps} steps, {tasks_per_worker} tasks per worker")
    print(f"{'workers':>7} {'tasks':>6} {'wall s':>8} {'vehicle-steps/s':>16}")
    for w in workers:
        spec = spec_for(batch * w * tasks_per_worker, (steps - 1) * 1e-3, batch)
        client = local_client(w)
        try:
            warm = spec_for(2, 0.01, 2)  # imports and first calls on every worker
            client.gather([client.submit(run_chunk, warm, [0, 1], "robust", pure=False,
                                         workers=[a]) for a in client.scheduler_info()["workers"]])
            t0 = time.perf_counter()
            futs = [client.submit(run_chunk, spec, np.arange(k * batch, (k + 1) * batch),
                                  "robust", pure=False) for k in range(w * tasks_per_worker)]
            client.gather(futs)
            wall = time.perf_counter() - t0
        finally:
            close_client(client)
        print(f"{w:>7} {w * tasks_per_worker:>6} {wall:>8.2f} "
              f"{batch * w * tasks_per_worker * steps / wall:>16,.0f}")


def table_jobs(batch: int, chunks: int, steps: int, controller: str = "robust") -> None:
    """The in-process runner (``run_local``, ``--no-dask``) on every core: one chunk at a time
    over every numba thread, against ``jobs`` chunks at once (threads of this process, one
    numba thread each, the kernels without the GIL); setup included."""
    import os

    n_cpu = os.cpu_count() or 1
    print(f"\n2b. in-process runner ({controller}, {chunks} chunks of {batch} runs, {steps} "
          f"steps; setup included)")
    print(f"{'jobs':>5} {'threads':>7} {'wall s':>8} {'vehicle-steps/s':>16}")
    spec = spec_for(batch * chunks, (steps - 1) * 1e-3, batch, controller)
    warm = spec_for(2, 0.01, 2, controller)
    run_local(warm, Table(warm), jobs=2)  # the serial kernels (table 1 loads the parallel ones)
    every = jit.set_threads(None)
    for jobs, threads in ((1, every), (n_cpu, 1)):
        t0 = time.perf_counter()
        table = run_local(spec, Table(spec), jobs=jobs, threads=threads)
        wall = time.perf_counter() - t0
        assert table.done.all()
        print(f"{jobs:>5} {threads:>7} {wall:>8.2f} {batch * chunks * steps / wall:>16,.0f}",
              flush=True)


def table_stages(batch: int, steps: int, controller: str = "robust") -> None:
    """Time per stage of the batched loop (fly_batch's loop, instrumented)."""
    from autopilot.control import registry
    from sitl.batch import BatchWorld

    spec = spec_for(batch, (steps - 1) * 1e-3, batch)
    base = load_base(spec)
    runs = [r for r, _ in run_inputs(spec, base, range(batch))]
    ctrl = registry.select(controller).build_batch([r.vehicle_nominal for r in runs])
    dt = ctrl.dt
    world = BatchWorld([r.scenario for r in runs], [r.vehicle_true for r in runs], dt_s=dt)
    refs = engine.reference_table(runs[0].plan, steps, dt)
    p0 = np.array([r.p[0] for r in refs])
    acc = MetricAccumulator(batch, steps, dt, p0, spec.after_s)
    t = dict.fromkeys(("measurement", "controller", "metrics", "loads+wind", "rk4+ground"), 0.0)
    pc = time.perf_counter
    state = None
    for k in range(steps):
        a = pc()
        eta, meas = world.sense()
        b = pc()
        if state is None:
            state = ctrl.initial_state(meas, refs[k])
        state, out = ctrl.update(state, meas, refs[k])
        c = pc()
        acc.update(k, world.x[0:3], refs[k].p[0], eta[2], refs[k].psi[0],
                   np.cos(eta[0]) * np.cos(eta[1]), out.saturated, out.singular)
        d = pc()
        ts = world.t_s
        f_ext, m_ext = world.loads.force_moment(ts) if world.loads.active else (None, None)
        wind = world.wind.wind_ned(ts, world.x[0:3]) if world.wind.active else None
        e = pc()
        xn = world.rk4(out.command, f_ext, m_ext, wind)
        world.crashed |= xn[2] >= world.ground_z
        world.x = xn
        world.k += 1
        f = pc()
        for key, v in zip(t, (b - a, c - b, d - c, e - d, f - e), strict=True):
            t[key] += v
    total = sum(t.values())
    print(f"\n3. where a step goes ({batch} runs, {controller}, {steps} steps, "
          f"{numba.get_num_threads()} threads)")
    print(f"{'stage':>12} {'ms/step':>8} {'share':>6}")
    for key, v in t.items():
        print(f"{key:>12} {v / steps * 1e3:>8.3f} {v / total:>6.1%}")
    print(f"{'total':>12} {total / steps * 1e3:>8.3f}  -> {batch * steps / total:,.0f} "
          "vehicle-steps/s in this process")


def _sample_kind(line: str) -> str:
    """The part of the process a ``perf script`` sample line (ip, sym, dso) falls in."""
    if "libm.so" in line or "numba_fmod" in line:
        return "libm"
    if "libpython" in line or "_multiarray" in line or "libc.so" in line:
        return "interpreter+numpy"
    if "kallsyms" in line:
        return "OS"
    if "openblas" in line:  # its idle threads spin a while after each call (setup's expm)
        return "BLAS"
    if "[unknown]" in line or "JIT" in line:
        return "compiled"
    return "other"


def table_cpu(names, batch: int, steps: int) -> None:
    """Where one thread's CPU goes in a batched flight of every law: ``perf`` attached to this
    process after the warm-up (start-up excluded) samples the flight; shares of the samples in
    libm (the sines, arctangents ... the bit-equality keeps scalar), in the compiled kernels'
    own code, in the interpreter and numpy between them, in OpenBLAS's threads (idle, spinning
    after the setup's calls), in the OS. Skipped without perf."""
    import os
    import shutil
    import signal
    import subprocess
    import tempfile

    print(f"\n6. where one thread's CPU goes ({batch} runs, {steps} steps; perf samples)")
    if shutil.which("perf") is None:
        print("perf is not installed: skipped")
        return
    kinds = ("libm", "compiled", "interpreter+numpy", "BLAS", "OS", "other")
    print(f"{'law':>7} {'vehicle-steps/s':>16} " + " ".join(f"{k:>17}" for k in kinds))
    jit.set_threads(1)
    try:
        for name in names:
            _fly_rate(2, 50, name)
            with tempfile.TemporaryDirectory() as d:
                data = os.path.join(d, "perf.data")
                rec = subprocess.Popen(["perf", "record", "-q", "-F", "999", "-p",
                                        str(os.getpid()), "-o", data],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                time.sleep(0.5)  # perf attached
                rate = _fly_rate(batch, steps, name)[2]
                rec.send_signal(signal.SIGINT)
                rec.wait()
                out = subprocess.run(["perf", "script", "-i", data, "-F", "ip,sym,dso"],
                                     capture_output=True, text=True).stdout.splitlines()
            n = dict.fromkeys(kinds, 0)
            for line in out:
                n[_sample_kind(line)] += 1
            tot = max(1, sum(n.values()))
            print(f"{name:>7} {rate:>16,.0f} " + " ".join(f"{n[k] / tot:>17.0%}" for k in kinds),
                  flush=True)
    finally:
        jit.set_threads(None)


def table_memory(counts, chunk: int) -> None:
    print(f"\n4. resident memory (this process, in-process runner, {chunk} runs per chunk, "
          "0.02 s flights)")
    print(f"{'runs':>8} {'wall s':>8} {'peak RSS MB':>12} {'table MB':>9}")
    for n in counts:
        spec = spec_for(n, 0.02, chunk)
        t0 = time.perf_counter()
        table = run_local(spec, Table(spec))
        wall = time.perf_counter() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        tb = sum(a.nbytes for a in (table.done, table.seeds, table.values, table.metrics,
                                    table.crashed)) / 2**20
        assert table.done.all()
        print(f"{n:>8} {wall:>8.1f} {rss:>12.0f} {tb:>9.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    if args.quick:
        best, _ = table_batch((1, 64, 1024), 2e5, reps=1)
        table_fused(256, 1e5, reps=1)
        table_workers(256, (1, 2), 1, 201)
        table_jobs(256, 4, 101)
        table_stages(256, 101)
        table_memory((1000,), 500)
        table_laws((256,), 5e4, reps=1)
        table_cpu(("robust", "leso"), 256, 400)
        return
    best, rate = table_batch((1, 64, 1024, 4096, 16384), 4e6)
    table_fused(best, 4e6)
    table_workers(best, (1, 2), 2, 1001)
    table_jobs(best, 8, 1001)
    table_jobs(best, 8, 1001, "leso")
    table_stages(best, 501)
    table_memory((1000, 100_000), 4096)
    table_laws((1024, 4096), 8e6)
    table_cpu(registry.names(), 1024, 4000)
    print(f"\nbest batch size {best}: {rate:,.0f} vehicle-steps/s on every thread "
          "(table 2 for Dask workers)")


if __name__ == "__main__":
    main()
