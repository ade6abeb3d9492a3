"""glmav.jit: how the project's kernels are compiled (numba's cache keyed on the kernels'
sources, or in memory), and the one switch between a hot path's reference and compiled form."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from glmav import jit

ROOT = Path(__file__).resolve().parents[1]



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


def test_read_only_cache_compiles_in_memory(tmp_path):
    """No writable cache directory (the module's __pycache__ cannot be created, the user cache
    is unusable): numba refuses ``cache=True``; njit warns and compiles in memory."""
    pkg = tmp_path / "ro"
    pkg.mkdir()
    (pkg / "kernels_copy.py").write_text(textwrap.dedent("""
        from glmav import jit

        @jit.njit
        def pymax(a, b):
            return b if b > a else a
    """))
    (pkg / "__pycache__").write_text("not a directory")  # nothing can be written under it
    code = textwrap.dedent(f"""
        import sys, warnings
        sys.path.insert(0, {str(pkg)!r})
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            import kernels_copy as k
        msgs = [str(x.message) for x in w]
        assert any("numba cache unavailable" in m for m in msgs), msgs
        assert k.pymax(1.0, 2.0) == 2.0 and k.pymax(3.0, 2.0) == 3.0
        print("ok")
    """)
    nowhere = str(pkg / "__pycache__" / "x")  # no directory can be made there, root or not
    env = dict(os.environ, NUMBA_CACHE_DIR=nowhere, XDG_CACHE_HOME=nowhere, HOME=nowhere,
               PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stdout + r.stderr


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


_CALLEE = """
from glmav import jit


def f(x):
    return x + {k}


f = jit.njit(f)
"""

_CALLER = """
from glmav import jit
import callee


def g(x):
    return callee.f(x) * 2.0


g = jit.njit(g)
"""

_RUN = """
import sys
sys.path.insert(0, {d!r})
import caller
print(caller.g(1.0), caller.g.stats.cache_hits.get(caller.g.signatures[0], 0))
"""


def _run_caller(d: Path, cache: Path) -> tuple[float, int]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", _RUN.format(d=str(d))], capture_output=True,
                       text=True, env=env, timeout=300, cwd=d)
    assert r.returncode == 0, r.stdout + r.stderr
    value, hits = r.stdout.split()
    return float(value), int(hits)


def test_a_callee_edited_in_another_file_recompiles_its_caller(tmp_path):
    """numba's own cache would load the caller compiled against the old callee (it checks only
    the caller's file): the source key gives the caller a new entry when the callee changes."""
    d, cache = tmp_path / "kernels", tmp_path / "cache"
    d.mkdir()
    (d / "callee.py").write_text(_CALLEE.format(k="1.0"))
    (d / "caller.py").write_text(_CALLER)
    assert _run_caller(d, cache) == (4.0, 0)  # compiled and cached
    assert _run_caller(d, cache) == (4.0, 1)  # loaded from the cache
    (d / "callee.py").write_text(_CALLEE.format(k="2.5"))  # caller.py untouched
    assert _run_caller(d, cache) == (7.0, 0)  # recompiled against the new callee
    assert _run_caller(d, cache) == (7.0, 1)
    (d / "callee.py").write_text(_CALLEE.format(k="1.0"))  # back: compiled again, the
    assert _run_caller(d, cache) == (4.0, 0)                # stale entries were removed
    assert _run_caller(d, cache) == (4.0, 1)
    index = [p.name for p in cache.rglob("*.nbi")]
    assert sorted(n.split("__src")[0] for n in index) == ["callee.f", "caller.g"], index


def test_source_key_follows_cross_file_callees():
    from sitl import batch, model_kernel

    # the batched loop calls model_kernel's step: its key depends on that module's
    assert jit._module_key(model_kernel.__name__) in jit._MODULE_DEPS[batch.__name__]
    assert jit._KEYS[id(batch._rk4)] != jit._KEYS[id(model_kernel._step)]


def test_code_without_a_source_file_compiles_in_memory():
    """A function typed at a prompt has no file to key on or to cache beside: njit warns and
    compiles it in memory, as numba alone would refuse to cache it."""
    ns: dict = {}
    exec(compile("def twice(x):\n    return x * 2.0\n", "<prompt>", "exec"), ns)
    with pytest.warns(UserWarning, match="numba cache unavailable"):
        f = jit.njit(ns["twice"])
    assert f(2.5) == 5.0
