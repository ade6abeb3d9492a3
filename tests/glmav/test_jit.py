"""glmav.jit: how the project's kernels are compiled (numba's cache keyed on the kernels'
sources, or in memory), and the one switch between a hot path's reference and compiled form."""

from __future__ import annotations

import pytest

from glmav import jit


def _hyp(a, b):
    return (a * a + b * b) ** 0.5


def test_compiled_function_gives_the_python_numbers():
    f = jit.njit(_hyp)
    assert f is not _hyp and f.py_func.__code__ is _hyp.__code__
    for a, b in ((3.0, 4.0), (0.1, 0.2), (-1e-300, 1e-300)):
        assert repr(f(a, b)) == repr(_hyp(a, b))


def test_decorator_form_takes_options():
    @jit.njit(inline="always")
    def inner(a):
        return a + 1.0

    @jit.njit
    def outer(a):
        return inner(a) * 2.0

    assert outer(1.5) == 5.0


def test_kernels_release_the_gil_and_their_options_name_their_cache_entry():
    """Every kernel is compiled without the GIL (threads fly batches at once), and a function
    compiled with other options gets another cache entry (numba's index does not tell them
    apart: a cached entry compiled with the GIL must not be loaded for a nogil one)."""
    f, g = jit.njit(_hyp), jit.njit(_hyp, nogil=False)
    assert f.targetoptions["nogil"] is True and g.targetoptions["nogil"] is False
    assert f.py_func.__qualname__ != g.py_func.__qualname__
    assert repr(f(3.0, 4.0)) == repr(g(3.0, 4.0)) == "5.0"
    loop = jit.batch_loop(_hyp)
    assert loop.serial.targetoptions["nogil"] and loop.parallel.targetoptions["nogil"]


def test_choose_names_the_form_and_why_not():
    assert jit.choose("auto") == "compiled" and jit.choose("compiled") == "compiled"
    assert jit.choose("reference") == "reference"
    assert jit.choose("auto", why_not="not this case") == "reference"
    assert jit.choose("reference", why_not="x") == "reference"
    with pytest.raises(ValueError, match="kernel 'compiled': not this case"):
        jit.choose("compiled", why_not="not this case")
    for old in ("numba", "numpy", "python", "fast"):  # the words of the old switches too
        with pytest.raises(ValueError,
                           match=f"kernel: 'auto', 'compiled' or 'reference', got '{old}'"):
            jit.choose(old)


def test_source_key_follows_cross_file_callees():
    from sitl import batch, model_kernel

    # the batched loop calls model_kernel's step: its key depends on that module's
    assert jit._module_key(model_kernel.__name__) in jit._MODULE_DEPS[batch.__name__]
    for form in (batch._rk4_mixed.serial, batch._rk4_mixed.parallel,  # a BatchLoop's two forms
                 batch._rk4_uniform.serial, batch._rk4_uniform.parallel):
        assert jit._KEYS[id(form)] != jit._KEYS[id(model_kernel._step)]


def test_code_without_a_source_file_compiles_in_memory():
    """A function typed at a prompt has no file to key on or to cache beside: njit warns and
    compiles it in memory, as numba alone would refuse to cache it."""
    ns: dict = {}
    exec(compile("def twice(x):\n    return x * 2.0\n", "<prompt>", "exec"), ns)
    with pytest.warns(UserWarning, match="numba cache unavailable"):
        f = jit.njit(ns["twice"])
    assert f(2.5) == 5.0
