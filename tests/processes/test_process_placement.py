"""glmav.process in child processes: the lockstep placement (one CPU, the frozen collector) and
a signal's clean stop of both servers."""

from __future__ import annotations

import subprocess
import sys

import pytest

from glmav.process import available_cpus
from tests.glmav.test_process import linux_only
from tests.procs import ROOT

pytestmark = pytest.mark.processes


def _run(code: str) -> str:
    cp = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                        timeout=60)
    assert cp.returncode == 0, cp.stderr
    return cp.stdout.strip()


@linux_only
def test_pinning_leaves_one_cpu_in_the_affinity_mask():
    cpu = available_cpus()[-1]
    out = _run("import os; from glmav.process import settle_for_lockstep as s; "
               f"s({cpu}); import gc; print(sorted(os.sched_getaffinity(0)), "
               "gc.get_freeze_count() > 0)")
    assert out == f"[{cpu}] True"


@linux_only
def test_no_cpu_leaves_placement_alone():
    out = _run("import os; from glmav.process import settle_for_lockstep as s; "
               "before = os.sched_getaffinity(0); s(None); "
               "print(os.sched_getaffinity(0) == before)")
    assert out == "True"


@pytest.mark.processes
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
@pytest.mark.parametrize(("module", "args", "ready"), [
    ("sitl.server", ("--scenario", "hover", "--port", "0"), "waiting for the autopilot"),
    ("autopilot.server", ("--scenario", "hover", "--sim-port", "1", "--no-gcs"),
     "waiting for the simulator"),
])
def test_a_signal_stops_the_process_cleanly(module, args, ready, sig):
    """stop_on_signals: SIGTERM / SIGINT unwind the main loop (exit 0, 'stopped: SIG...')."""
    import signal

    from tests.procs import Proc

    p = Proc(module, *args)
    try:
        assert p.wait_for(ready, 30) is not None, p.text()
        p.p.send_signal(getattr(signal, sig))
        assert p.wait(10) == 0, p.text()
        assert f"stopped: {sig}" in p.text()
    finally:
        p.kill()
