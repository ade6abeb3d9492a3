"""GLMAV_HOME in the compose entry point (docker/entrypoint.sh, run by sh with glmav-sitl and
glmav-autopilot replaced by echo): passed on as ``--home``, and nothing when unset."""

from __future__ import annotations

import subprocess

import pytest

from tests.procs import ROOT

pytestmark = pytest.mark.processes


def test_entrypoint_passes_glmav_home(tmp_path):
    # run the entry point with glmav-sitl / glmav-autopilot replaced by echo
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name in ("glmav-sitl", "glmav-autopilot"):
        (bin_dir / name).write_text("#!/bin/sh\necho \"$0 $*\"\n")
        (bin_dir / name).chmod(0o755)
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "GLMAV_HOME": "46.5191,6.5668,375"}
    for role in ("sitl", "autopilot"):
        out = subprocess.run(["sh", str(ROOT / "docker" / "entrypoint.sh"), role], env=env,
                             capture_output=True, text=True, check=True).stdout
        assert "--home 46.5191,6.5668,375" in out, out
        env_unset = {"PATH": env["PATH"]}
        out = subprocess.run(["sh", str(ROOT / "docker" / "entrypoint.sh"), role],
                             env=env_unset, capture_output=True, text=True, check=True).stdout
        assert "--home" not in out
