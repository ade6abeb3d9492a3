"""glmav.jit in a fresh interpreter: with no writable cache directory, njit warns and compiles in
memory (a child process, so its numba state and environment are its own)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from glmav import jit
from tests.procs import ROOT

pytestmark = [pytest.mark.processes,
              pytest.mark.skipif(not jit.available(), reason="numba is not installed")]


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
