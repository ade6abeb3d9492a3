"""The package layering, read from the import graph (ast): imports only go down.

Layers (docs/architecture.md): ``glmav`` (frames, parameters, MAVLink codec and links) at the
bottom; ``sitl`` (the physical world) and ``autopilot`` (the vehicle's software) above it, never
importing each other; ``gcs_tools`` (ground tools and process launchers) on top. Inside
``autopilot`` the roles are ranked too: control and navigation (pure math) < commander (modes,
failsafes) < runtime (the control loop) < mavlink (the ground-station surface) < server.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("glmav", "sitl", "autopilot", "gcs_tools", "experiments")
LAYER = {"glmav": 0, "sitl": 1, "autopilot": 1, "gcs_tools": 2, "experiments": 3}
AUTOPILOT_RANK = {"control": 0, "navigation": 0, "commander": 1, "runtime": 2, "mavlink": 3,
                  "server": 4}


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import of a project package in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _module_name(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # "from pkg import mod" imports pkg.mod when mod is a module of pkg
            for a in node.names:
                sub = root / Path(*mod.split("."), a.name)
                found.append((node.lineno, f"{mod}.{a.name}"
                              if sub.with_suffix(".py").exists() or sub.is_dir() else mod))
    return [(line, m) for line, m in found if m.split(".")[0] in PACKAGES]


def _rank(module: str) -> tuple[int, int]:
    parts = module.split(".")
    sub = AUTOPILOT_RANK.get(parts[1], 0) if parts[0] == "autopilot" and len(parts) > 1 else 0
    return LAYER[parts[0]], sub


def violations(root: Path = ROOT) -> list[str]:
    bad: list[str] = []
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            me = _module_name(path, root)
            for line, target in _imports(path, root):
                mine, theirs = me.split(".")[0], target.split(".")[0]
                where = f"{path.relative_to(root)}:{line}: {me} imports {target}"
                if mine != theirs:
                    if LAYER[theirs] >= LAYER[mine]:
                        bad.append(where)
                elif mine == "autopilot" and _rank(target) > _rank(me):
                    bad.append(where + " (a higher autopilot role)")
    return list(dict.fromkeys(bad))


def test_no_import_goes_up_or_sideways():
    assert violations() == []


@pytest.mark.parametrize("source, expected", [
    ("from gcs_tools.logs import tlog\n",
     "sitl/probe.py:1: sitl.probe imports gcs_tools.logs.tlog"),
    ("import autopilot.control.gains\n",
     "sitl/probe.py:1: sitl.probe imports autopilot.control.gains"),
])
def test_the_check_sees_an_upward_import(tmp_path, source, expected):
    # A copy of the layout with one offending module: the checker must name it.
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
    (tmp_path / "gcs_tools" / "logs").mkdir()
    (tmp_path / "gcs_tools" / "logs" / "tlog.py").write_text("")
    (tmp_path / "sitl" / "probe.py").write_text(source)
    assert violations(tmp_path) == [expected]


def test_the_check_sees_a_higher_autopilot_role(tmp_path):
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
    (tmp_path / "autopilot" / "control").mkdir()
    (tmp_path / "autopilot" / "mavlink").mkdir()
    (tmp_path / "autopilot" / "mavlink" / "surface.py").write_text("")
    (tmp_path / "autopilot" / "control" / "law.py").write_text(
        "from autopilot.mavlink import surface\n")
    assert violations(tmp_path) == [
        "autopilot/control/law.py:1: autopilot.control.law imports autopilot.mavlink.surface "
        "(a higher autopilot role)"]
