"""numba for the project's compiled kernels: one place that decides how they are compiled, and
the one switch between a hot path's reference and its compiled form.

The kernels (``sitl.model_kernel``, ``autopilot.control.controller_kernel``,
``autopilot.navigation.horner_kernel`` and the batched loops of ``sitl.batch`` and
``autopilot.control.batch``) are plain Python functions that mirror a reference implementation
operation for operation; :func:`njit` compiles one without fastmath (no reassociation, no fused
multiply-add, so the floats are the reference's) and with numba's on-disk cache, or in memory
with a warning where no cache directory is writable (numba refuses ``cache=True`` at decoration
time then: a read-only package and user cache). docs/architecture.md lists every pair.

The cache is keyed on the kernels' sources. numba invalidates a cached function when ITS file
changes, but a caller compiled against a callee of another file (``sitl.batch``'s loop calls
``sitl.model_kernel``'s step) keeps the callee's old code inlined: a developer editing the
callee would test a stale caller. :func:`njit` therefore names each function's cache entry by a
hash of its own module's source and of the kernels it calls in other modules (found in its
globals, transitively: their keys include their own callees), so an edit anywhere below a
kernel gives it a new entry; the entries of other keys of the same function are removed.

:func:`choose` is the switch every hot path takes: ``kernel="auto" | "compiled" | "reference"``.

The batched loops (``sitl.batch``, ``autopilot.control.batch``, the laws' ``batch_update``) are
:class:`BatchLoop` s: a loop over runs whose ``numba.prange`` iterations each touch one run's
column only, compiled serial and parallel; a call runs the parallel form for a batch of at least
:data:`PARALLEL_MIN_RUNS` when more than one thread is set, the serial one otherwise (a parallel
call hands work to the pool's threads and waits for them each step: worth it for big batches,
and a stall on a machine whose CPUs are busy elsewhere). Either gives the same bits
(``tests/twins/test_batch_threads.py``). :func:`set_threads` sets the thread count for the
calling thread (a Dask worker runs one: its process is the unit of parallelism there).

Every kernel releases the GIL while it runs (``nogil=True``), so that Python threads each
flying a batch (``experiments.campaign.runner.run_local`` with ``jobs`` > 1) run their kernels
at once and only take turns for the Python between them.
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
import types
import warnings

KERNEL_CHOICES = ("auto", "compiled", "reference")

#: a compiled function -> its cache key; module name -> the keys its functions depend on
_KEYS: dict[int, str] = {}
_MODULE_DEPS: dict[str, set[str]] = {}


@functools.cache
def _file_hash(path: str) -> str:
    """The sha256 of a source file; '' for none (code typed at a prompt: numba cannot cache it
    either, so :func:`njit` compiles it in memory)."""
    try:
        with open(path, "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()
    except OSError:
        return ""


def _module_key(name: str) -> str | None:
    """The key of a kernel module: its source and every cross-file kernel it calls."""
    deps = _MODULE_DEPS.get(name)
    mod = sys.modules.get(name)
    if deps is None or mod is None or not getattr(mod, "__file__", None):
        return None
    h = hashlib.sha256(_file_hash(mod.__file__).encode())
    for d in sorted(deps):
        h.update(d.encode())
    return h.hexdigest()


def _names(code: types.CodeType):
    yield from code.co_names
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _names(c)


def _dependency_keys(fn) -> set[str]:
    """The keys of the kernels of OTHER modules that ``fn`` refers to by a global name (a
    compiled function, or a kernel module whose attribute it reads)."""
    from numba.core.registry import CPUDispatcher

    keys = set()
    for name in set(_names(fn.__code__)):
        obj = fn.__globals__.get(name)
        if isinstance(obj, CPUDispatcher) and id(obj) in _KEYS \
                and obj.py_func.__module__ != fn.__module__:
            keys.add(_KEYS[id(obj)])
        elif isinstance(obj, types.ModuleType) and obj.__name__ != fn.__module__:
            k = _module_key(obj.__name__)
            if k is not None:
                keys.add(k)
    return keys


def source_key(fn) -> str:
    """A hash of ``fn``'s module source and of the kernels of other modules it calls."""
    deps = _dependency_keys(fn)
    _MODULE_DEPS.setdefault(fn.__module__, set()).update(deps)
    h = hashlib.sha256(_file_hash(fn.__code__.co_filename).encode())
    for d in sorted(deps):
        h.update(d.encode())
    return h.hexdigest()


def _renamed(fn, qualname: str):
    """A copy of ``fn`` under another qualified name (numba names a function's cache entry by
    it)."""
    f = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                           fn.__closure__)
    f.__kwdefaults__ = fn.__kwdefaults__
    f.__module__, f.__doc__ = fn.__module__, fn.__doc__
    f.__qualname__ = qualname
    return f


def _keyed(fn, key: str):
    """A copy of ``fn`` whose qualified name carries ``key``: a new key is a new cache entry."""
    return _renamed(fn, f"{fn.__qualname__}__src{key[:16]}")


#: LLVM's limits on the run-time overlap checks its loop vectoriser may emit (defaults 8 and
#: 128): a batched loop reads a dozen arrays row by row (each row an address of its own) and
#: writes one, and must not be left scalar for want of checks that cost once a call
VECTORISER_OPTIONS = ("-runtime-memory-check-threshold=4096",
                      "-memory-check-merge-threshold=4096",
                      "-vectorize-memory-check-threshold=4096")


@functools.cache
def _vectoriser() -> None:
    """Set :data:`VECTORISER_OPTIONS` in this process's LLVM, once, before anything compiles.
    Vectorising never reorders a loop's arithmetic without fastmath (each vehicle's lane does
    the scalar operations), so it changes speed only, not bits."""
    import llvmlite.binding as llvm

    for opt in VECTORISER_OPTIONS:
        llvm.set_option("glmav", opt)


def njit(fn=None, /, *args, **options):
    """``numba.njit(*args, cache=True, **options)(fn)`` (``args``: an optional signature), its
    cache entry keyed on the kernels' sources (module doc), in memory when the cache is
    unavailable. Usable as a decorator with or without options."""
    if fn is None:
        return lambda f: njit(f, *args, **options)
    import numba  # here, not at the top: choose() needs no numba (~0.3 s to import)

    _vectoriser()
    options.setdefault("nogil", True)  # other Python threads run meanwhile (module doc)
    # the options are part of the entry's name: numba's cache index does not tell a function
    # compiled with the GIL from one without, nor serial from parallel
    key = hashlib.sha256(f"{source_key(fn)} {sorted(options.items())!r}".encode()).hexdigest()
    try:
        out = numba.njit(*args, cache=True, **options)(_keyed(fn, key))
    except RuntimeError as exc:  # "cannot cache function ...: no locator available ..."
        warnings.warn(f"numba cache unavailable ({exc}); compiling {fn.__name__} in memory",
                      stacklevel=2)
        out = numba.njit(*args, **options)(fn)
    _KEYS[id(out)] = key
    _prune(out, fn, key)
    return out


def cache_key(dispatcher) -> str | None:
    """The source key :func:`njit` gave ``dispatcher`` (None: not compiled by it)."""
    return _KEYS.get(id(dispatcher))


def _prune(dispatcher, fn, key: str) -> None:
    """Remove the cache files of ``fn`` under other source keys (stale: never loaded again)."""
    path = getattr(getattr(dispatcher, "_cache", None), "_cache_path", None)
    if not path or not os.path.isdir(path):
        return
    stem = os.path.splitext(os.path.basename(fn.__code__.co_filename))[0]
    prefix = f"{stem}.{fn.__qualname__}__src"
    try:
        for name in os.listdir(path):
            if name.startswith(prefix) and not name.startswith(prefix + key[:16]):
                os.remove(os.path.join(path, name))
    except OSError:  # a read-only or shared cache: leave it
        pass


#: the smallest batch a :class:`BatchLoop` spreads over the threads
PARALLEL_MIN_RUNS = 512
#: runs per task of a batched law's parallel loop: the task calls one compiled function that
#: steps its runs with the per-run body inlined. A call that takes arrays adds to and takes
#: from each array's reference count (an atomic instruction, a cache line the threads share):
#: once a run, for a law of ~15 arrays, that was ~10 % of one thread's time and most of what
#: a second thread lost; once a span it is nothing.
SPAN_RUNS = 64


class BatchLoop:
    """A loop over runs (its first argument's last axis), compiled serial and parallel
    (module doc); call it as the function."""

    def __init__(self, fn, **options) -> None:
        self.serial = njit(fn, **options)
        self.parallel = njit(_renamed(fn, f"{fn.__qualname__}__parallel"), parallel=True,
                             **options)  # its own cache entry
        self.__doc__ = fn.__doc__

    def __call__(self, *args):
        import numba

        if args[0].shape[-1] >= PARALLEL_MIN_RUNS and numba.get_num_threads() > 1:
            return self.parallel(*args)
        return self.serial(*args)


def batch_loop(fn=None, /, **options):
    """:class:`BatchLoop` of ``fn`` (usable as a decorator, with or without options)."""
    if fn is None:
        return lambda f: BatchLoop(f, **options)
    return BatchLoop(fn, **options)


def set_threads(n: int | None = None) -> int:
    """Use ``n`` numba threads (None: every CPU numba sees) in the parallel kernels called from
    this thread; returns the number set. ValueError outside 1 .. that number."""
    import numba

    most = numba.config.NUMBA_NUM_THREADS
    n = most if n is None else int(n)
    if not 1 <= n <= most:
        raise ValueError(f"threads: between 1 and {most}, got {n}")
    numba.set_num_threads(n)
    return n


def choose(kernel: str, *, why_not: str | None = None) -> str:
    """The form a hot path runs, ``'compiled'`` or ``'reference'``: ``kernel`` is ``'auto'``
    (the compiled form unless ``why_not``, the caller's reason it does not cover this case),
    ``'compiled'`` (a ValueError saying why when it cannot run) or ``'reference'``; anything
    else is a ValueError that lists the choices."""
    if kernel not in KERNEL_CHOICES:
        raise ValueError(f"kernel: 'auto', 'compiled' or 'reference', got {kernel!r}")
    if kernel == "reference":
        return "reference"
    if why_not is None:
        return "compiled"
    if kernel == "compiled":
        raise ValueError(f"kernel 'compiled': {why_not}")
    return "reference"
