"""The suite's guards and shared fixtures.

The guards (tests/hermetic.py): a sentinel on the default ports and an in-process socket guard
prove no test touches them, and a test that starts a process must carry the ``processes``
marker. The fixtures below are the set-ups several test files share.
"""

from __future__ import annotations

import pytest

from tests.hermetic import (  # noqa: F401  (pytest takes the hooks from this module)
    pytest_report_header,
    pytest_runtest_makereport,
    pytest_runtest_protocol,
    pytest_sessionfinish,
    pytest_sessionstart,
    pytest_terminal_summary,
)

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
