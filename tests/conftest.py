"""The suite's guards and shared fixtures.

The guards (tests/hermetic.py): a sentinel on the default ports and an in-process socket guard
prove no test touches them, and a test that starts a process must carry the ``processes``
marker. The fixtures below are the set-ups several test files share.
"""

from __future__ import annotations

from tests.hermetic import (  # noqa: F401  (pytest takes the hooks from this module)
    pytest_report_header,
    pytest_runtest_makereport,
    pytest_runtest_protocol,
    pytest_sessionfinish,
    pytest_sessionstart,
    pytest_terminal_summary,
)
