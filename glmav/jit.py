"""numba for the project's compiled kernels: one place that decides how they are compiled.

The kernels (``sitl.model_kernel``, ``sitl.batch_kernels``, ``autopilot.control.batch_kernels``,
``autopilot.navigation.horner_kernel``) are plain Python functions that mirror a reference
implementation operation for operation; :func:`njit` compiles one without fastmath (no
reassociation, no fused multiply-add, so the floats are the reference's) and with numba's on-disk
cache, or in memory with a warning where no cache directory is writable (numba refuses
``cache=True`` at decoration time then: a read-only package and user cache). Without numba
(:func:`available` False) :func:`njit` returns the function itself, and each caller keeps using
its reference.
"""

from __future__ import annotations

import warnings

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the references stay usable
    numba = None


def available() -> bool:
    """True when numba can be imported (the compiled kernels are in use)."""
    return numba is not None


def njit(fn=None, /, *args, **options):
    """``numba.njit(*args, cache=True, **options)(fn)`` (``args``: an optional signature), in
    memory when the cache is unavailable; ``fn`` unchanged without numba. Usable as a
    decorator with or without options."""
    if fn is None:
        return lambda f: njit(f, *args, **options)
    if numba is None:  # pragma: no cover
        return fn
    try:
        return numba.njit(*args, cache=True, **options)(fn)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available ..."
        warnings.warn(f"numba cache unavailable ({exc}); compiling {fn.__name__} in memory",
                      stacklevel=2)
        return numba.njit(*args, **options)(fn)


def choose(kernel: str, compiled: str, reference: str, *, available: bool,
           why_not: str | None = None) -> str:
    """The path a caller runs, by the names it gives them: ``kernel`` is ``'auto'``,
    ``compiled`` or ``reference``. ``'auto'`` takes the compiled path when it can run
    (``available``: its kernels are there; ``why_not``: the caller's reason it does not cover
    this case, None when it does); asking for the compiled path when it cannot run is a
    ValueError that says why; anything else is a ValueError too."""
    if kernel not in ("auto", compiled, reference):
        raise ValueError(f"kernel: 'auto', '{compiled}' or '{reference}', got {kernel!r}")
    if kernel == reference:
        return reference
    why = "numba is not installed" if not available else why_not
    if why is None:
        return compiled
    if kernel == compiled:
        raise ValueError(f"kernel '{compiled}': {why}")
    return reference
