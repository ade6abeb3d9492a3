"""The suite's guards and shared fixtures.

The guards (tests/hermetic.py): a sentinel on the default ports and an in-process socket guard
prove no test touches them, and a test that starts a process must carry the ``processes``
marker. The fixtures below are the set-ups several test files share; the first test that
starts a process first warms the numba cache (``warm_kernels``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from tests.hermetic import (  # noqa: F401  (pytest takes the hooks from this module)
    pytest_report_header,
    pytest_runtest_makereport,
    pytest_runtest_protocol,
    pytest_sessionfinish,
    pytest_sessionstart,
    pytest_terminal_summary,
)

# --- the numba cache, warm before a process starts ---------------------------------------------

@pytest.fixture(scope="session")
def warm_kernels(request):
    """Compile the kernels the processes load into the numba cache once a session
    (docker/warm.sh, which the image build runs too), before the first test that starts a
    process. On an empty cache (a clean clone) each process would otherwise compile them before
    it listens or connects, minutes on a slow machine, and the process tests' budgets are for
    starting and flying, not compiling. A test about the compile itself gives its processes an
    empty cache of their own (tests/processes/test_lockstep.py, test_jit_cache.py)."""
    from tests.procs import ROOT

    plugins = request.config.pluginmanager
    tr, capman = plugins.get_plugin("terminalreporter"), plugins.get_plugin("capturemanager")

    def say(line: str) -> None:  # past the capture of the test's set-up, to the terminal
        if tr is not None and capman is not None:
            with capman.global_and_fixture_disabled():
                tr.write_line(line)

    say("")
    say("warming the numba cache for the process tests (docker/warm.sh; compiles on a first "
        "run) ...")
    t0 = time.monotonic()
    cp = subprocess.run(["sh", str(ROOT / "docker" / "warm.sh")], cwd=ROOT,
                        env=dict(os.environ, PYTHON=sys.executable), capture_output=True,
                        text=True, timeout=3600)
    if cp.returncode != 0:
        pytest.fail(f"docker/warm.sh failed ({cp.returncode}): {cp.stdout}{cp.stderr}",
                    pytrace=False)
    say(f"numba cache warm after {time.monotonic() - t0:.0f} s")


@pytest.fixture(autouse=True)
def _warm_before_processes(request):
    if request.node.get_closest_marker("processes") is not None:
        request.getfixturevalue("warm_kernels")


# --- shared set-ups ----------------------------------------------------------------------------

@pytest.fixture
def gcs_client():
    """(client, link, surface, flight manager): a gcs_tools VehicleClient on the autopilot's
    real GcsSurface in memory (tests/gcs_link.py), heartbeats on a fake clock."""
    from tests.gcs_link import surface_client

    return surface_client()


@pytest.fixture
def flying_client():
    """(client, link, flight manager): a VehicleClient whose in-memory vehicle flies (position =
    reference, clamped at the ground; tests/gcs_link.py), its first heartbeat heard."""
    from tests.gcs_link import plant_client

    return plant_client()


@pytest.fixture
def vehicle():
    """A real vehicle on loopback (tests/e2e_vehicle.Vehicle: glmav-sitl + glmav-autopilot at
    real time, ground start, a pymavlink script link on a free instance), closed afterwards.
    Only for tests marked ``processes``."""
    from tests.e2e_vehicle import Vehicle

    v = Vehicle()
    try:
        yield v
    finally:
        v.close()
