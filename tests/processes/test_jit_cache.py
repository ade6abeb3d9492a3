"""glmav.jit in fresh interpreters (child processes, so their numba state and environment are
their own): with no writable cache directory njit warns and compiles in memory; a callee edited
in another file recompiles its caller (the cache is keyed on the kernels' sources)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.procs import ROOT

pytestmark = pytest.mark.processes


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


