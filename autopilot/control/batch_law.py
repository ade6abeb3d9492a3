"""Every law over a batch of runs: the :class:`BatchLaw` contract, and :class:`KernelBatchLaw`,
the one batched form of a law whose update is compiled per vehicle.

A batched law flies N runs at once over a trailing batch axis: measurements are
:class:`glmav.signals.Measurement` whose fields hold three ``(N,)`` rows each (a ``(3, N)``
array, or a tuple of three arrays), the reference is one
:class:`glmav.signals.Reference` of floats shared by every run, the state is the law's own
(arrays over runs), and ``update`` returns :class:`BatchOutput`
(command (4, N), the allocated T_z, the saturation and guard flags). Each run has its own
NOMINAL vehicle; the gains are shared. The paper law's is
:class:`autopilot.control.batch.BatchController`; every other built-in law is a
:class:`CompiledLaw` (its scalar update runs a compiled kernel, ``autopilot/control/*_kernel.py``)
and :class:`KernelBatchLaw` runs that kernel's batched loop: the scalar law's compiled body per
vehicle, so run i gets the bits the scalar law gives it (``tests/twins/test_batch_<law>.py``).

A kernel module of a :class:`CompiledLaw` provides ``batch_update(p, v, eta, w, x, refp, refpsi,
veh, gk, new_x, cmd, tz, sat, sing) -> int``: p, v, eta, w (3, N); x and new_x the state
vectors (S, N); refp the reference's (5, 3) array and refpsi its (3,); veh the vehicle rows
(N, V); gk the gains row (G,); cmd (4, N), tz (N,), sat and sing (N,) bool written; it returns
-1, or the first run whose update the kernel cannot take (where the scalar law's reference
raises: the caller raises, and a campaign flies such a batch run by run, which makes that run's
flight the one that fails). It is a ``glmav.jit.BatchLoop`` over spans of
``glmav.jit.SPAN_RUNS`` runs (``numba.prange``), each span a serial function that reads and
writes its runs' columns only and hands the per-run update tuples, not arrays (an array
argument costs two atomic reference-count updates a call), so the result does not depend on
the thread count or on where the spans fall (``tests/twins/test_batch_threads.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from glmav.signals import Measurement, Reference

__all__ = ["BatchLaw", "BatchOutput", "CompiledLaw", "KernelBatchLaw", "KernelDeclined",
           "NoBatchForm", "column"]


class BatchOutput(NamedTuple):
    """One update's result for N runs."""

    command: np.ndarray  # (4, N) Omega1, Omega2, delta_cx, delta_cy
    t_z_N: np.ndarray  # allocated thrust
    saturated: np.ndarray  # bool (N,): any allocation limit active
    singular: np.ndarray  # bool (N,): the guard tripped, safe command


class NoBatchForm(ValueError):
    """A law (or a preset of it) that has no batched form: fly it run by run."""


class KernelDeclined(ValueError):
    """A run's update the compiled kernel cannot take (its scalar law's reference raises
    there): ``run`` is its index. The campaign flies that run on the scalar loop, whose
    exception is the run's reason."""

    def __init__(self, law: str, run: int) -> None:
        super().__init__(f"{law}: run {run}: the compiled update cannot take this state (its "
                         "scalar law raises)")
        self.run = run


@runtime_checkable
class BatchLaw(Protocol):
    """A law over N runs (module doc)."""

    name: str
    rate_hz: float
    dt: float
    n_runs: int

    def initial_state(self, measurement: Measurement, reference: Reference) -> Any: ...

    def update(self, state: Any, measurement: Measurement, reference: Reference
               ) -> tuple[Any, BatchOutput]: ...


@runtime_checkable
class CompiledLaw(Protocol):
    """A scalar law whose update is a compiled kernel that :class:`KernelBatchLaw` batches."""

    name: str
    rate_hz: float
    dt: float
    kernel: ModuleType  # the module with batch_update (module doc)

    def kernel_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(vehicle row (V,), gains row (G,)): the kernel's constants for this law."""
        ...

    def state_vector(self, state: Any) -> tuple[float, ...]:
        """The law's state as the kernel's state vector (S floats)."""
        ...

    def initial_state(self, measurement: Measurement, reference: Reference) -> Any: ...


def column(meas: Measurement, i: int) -> Measurement:
    """Run ``i``'s measurement (floats) of a batched one."""
    def c(v):
        return (float(v[0][i]), float(v[1][i]), float(v[2][i]))
    return Measurement(float(meas.t_s), c(meas.p_ned_m), c(meas.v_ned_m_s), c(meas.eta_rad),
                       c(meas.omega_frd_rad_s))


class KernelBatchLaw:
    """N :class:`CompiledLaw` s of one kind and gains as one batched law (module doc). ``laws``
    holds each run's scalar law (on its nominal vehicle); runs may share one object."""

    def __init__(self, laws: Sequence[CompiledLaw]) -> None:
        if not laws:
            raise ValueError("KernelBatchLaw: no runs")
        first = laws[0]
        self.name, self.rate_hz, self.dt = first.name, first.rate_hz, first.dt
        self.kernel = first.kernel
        rows: dict[int, np.ndarray] = {}
        gk = None
        # each distinct law once, in order (a campaign's runs share their nominal vehicle's)
        for law in {id(law): law for law in laws}.values():
            if law.kernel is not self.kernel or law.rate_hz != self.rate_hz:
                raise ValueError("KernelBatchLaw: the runs' laws differ in kind or rate")
            if id(law) not in rows:
                vr, g = law.kernel_rows()
                if gk is None:
                    gk = np.ascontiguousarray(g, dtype=np.float64)
                elif not np.array_equal(g, gk):
                    raise ValueError("KernelBatchLaw: the runs' laws differ in their gains")
                rows[id(law)] = vr
        self._laws = list(laws)
        self._veh = np.ascontiguousarray(np.array([rows[id(law)] for law in laws],
                                                  dtype=np.float64))
        self._gk = gk
        self.n_runs = len(laws)

    def initial_state(self, measurement: Measurement, reference: Reference) -> np.ndarray:
        """Each run's scalar initial state, as state vectors (S, N)."""
        cols = [law.state_vector(law.initial_state(column(measurement, i), reference))
                for i, law in enumerate(self._laws)]
        return np.ascontiguousarray(np.array(cols, dtype=np.float64).T)

    def update(self, state: np.ndarray, measurement: Measurement, reference: Reference
               ) -> tuple[np.ndarray, BatchOutput]:
        nr = self.n_runs
        new = np.empty_like(state)
        cmd, tz = np.empty((4, nr)), np.empty(nr)
        sat, sing = np.empty(nr, dtype=np.bool_), np.empty(nr, dtype=np.bool_)
        rows = np.ascontiguousarray  # no copy of the (3, N) rows a BatchWorld measures
        bad = self.kernel.batch_update(
            rows(measurement.p_ned_m, dtype=np.float64),
            rows(measurement.v_ned_m_s, dtype=np.float64),
            rows(measurement.eta_rad, dtype=np.float64),
            rows(measurement.omega_frd_rad_s, dtype=np.float64), state,
            np.array(reference.p, dtype=np.float64), np.array(reference.psi, dtype=np.float64),
            self._veh, self._gk, new, cmd, tz, sat, sing)
        if bad >= 0:
            raise KernelDeclined(self.name, int(bad))
        return new, BatchOutput(cmd, tz, sat, sing)
