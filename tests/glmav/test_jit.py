"""glmav.jit: how the project's kernels are compiled (numba's cache, or in memory, or not)."""

from __future__ import annotations

import pytest

from glmav import jit

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")


def _hyp(a, b):
    return (a * a + b * b) ** 0.5


def test_compiled_function_gives_the_python_numbers():
    f = jit.njit(_hyp)
    assert f is not _hyp and f.py_func is _hyp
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


def test_without_numba_the_function_itself(monkeypatch):
    monkeypatch.setattr(jit, "numba", None)
    assert not jit.available()
    assert jit.njit(_hyp) is _hyp
    assert jit.njit(inline="always")(_hyp) is _hyp


def test_choose_names_the_path_and_why_not():
    def pick(kernel, available=True, why_not=None):
        return jit.choose(kernel, "numba", "numpy", available=available, why_not=why_not)

    assert pick("auto") == "numba" and pick("numba") == "numba" and pick("numpy") == "numpy"
    assert pick("auto", available=False) == "numpy"
    assert pick("auto", why_not="not this case") == "numpy"
    assert pick("numpy", available=False, why_not="x") == "numpy"
    with pytest.raises(ValueError, match="kernel 'numba': numba is not installed"):
        pick("numba", available=False)
    with pytest.raises(ValueError, match="kernel 'numba': not this case"):
        pick("numba", why_not="not this case")
    with pytest.raises(ValueError, match="kernel: 'auto', 'numba' or 'numpy', got 'fast'"):
        pick("fast")
