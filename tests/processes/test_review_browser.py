"""The interactive report in a real browser: headless Chromium loads it offline (every name
lookup fails, so a CDN fetch would show as an error) without console errors, and its screenshot
shows the plots drawn. Without a browser the test skips, except in CI (CI=true), where it fails:
.ci/run installs Debian's chromium."""

import os
import shutil
import subprocess

import numpy as np
import pytest
from matplotlib.image import imread

from gcs_tools.logs.review import review
from tests import review_fixtures as F

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
BOKEH_BLUE = np.array([0x1F, 0x77, 0xB4]) / 255.0  # the first curve of every plot

pytestmark = pytest.mark.processes  # starts a headless Chromium


def _browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI") == "true":
        pytest.fail("CI=true but no headless Chromium (apt-get install chromium): the browser "
                    "test must run in CI")
    pytest.skip("no Chromium installed (apt-get install chromium); CI installs it and runs this")


def _console(stderr: str) -> list[str]:
    """The page's console messages from Chromium's stderr log (``INFO:CONSOLE...] "text"``)."""
    return [line.split('] "', 1)[1].rsplit('", source:', 1)[0] for line in stderr.splitlines()
            if ":CONSOLE" in line and '] "' in line]


@pytest.mark.slow
def test_report_loads_without_console_errors_and_draws(tmp_path):
    browser = _browser()
    log = tmp_path / "px4.tlog"
    F.write_flight(log, "px4")
    ap = tmp_path / "ardupilot.tlog"
    F.write_flight(ap, "ardupilot")
    res = review(log, tmp_path / "report", figures=False, compare=ap)
    page = res.html.read_text()
    assert "<script src=" not in page and "cdn.bokeh.org" not in page  # inline BokehJS
    shot = tmp_path / "shot.png"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--host-resolver-rules=MAP * ~NOTFOUND", "--enable-logging=stderr", "--v=0",
           "--virtual-time-budget=20000", "--window-size=1400,1800", f"--screenshot={shot}",
           res.html.as_uri()]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    msgs = _console(run.stderr)
    assert any(m.startswith("[bokeh") for m in msgs), f"BokehJS never ran: {msgs}"
    bad = [m for m in msgs if not m.startswith("[bokeh")
           or any(w in m.lower() for w in ("error", "warn", "fail", "uncaught"))]
    assert not bad, bad
    img = imread(shot)[..., :3]
    blue = np.all(np.abs(img - BOKEH_BLUE) < 0.08, axis=-1)
    assert blue.sum() > 800, f"only {blue.sum()} pixels of drawn curves"
    rows = np.flatnonzero(blue.any(axis=1))
    assert rows[-1] - rows[0] > 800  # curves all down the page, not one plot
    assert len(np.unique((img * 31).astype(int).reshape(-1, 3), axis=0)) > 100
    shutil.copy(shot, os.environ.get("REVIEW_SCREENSHOT", tmp_path / "kept.png"))
