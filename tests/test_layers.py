"""The package layering, read from the import graph (ast): imports only go down, no circles.

Layers (docs/architecture.md): ``glmav`` (frames, parameters, MAVLink codec and links) at the
bottom; ``sitl`` (the physical world) and ``autopilot`` (the vehicle's software) above it, never
importing each other; ``gcs_tools`` (ground tools and the process launcher) above them;
``experiments`` (the in-process closed loop, the paper's scenarios, campaigns) on top. Inside
``autopilot`` the roles are ranked too: control and navigation (pure math) < navigator (the
modes' references) < commander (modes, failsafes) < runtime (the control loop, and its steady
steps compiled: lockstep, lockstep_loop) < mavlink (the ground-station surface) < server.

Every import counts, a function-level (lazy) one too: a circle held together by lazy imports is
still a circle (:func:`cycles`).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("glmav", "sitl", "autopilot", "gcs_tools", "experiments")
LAYER = {"glmav": 0, "sitl": 1, "autopilot": 1, "gcs_tools": 2, "experiments": 3}
AUTOPILOT_RANK = {"control": 0, "navigation": 0, "navigator": 1, "commander": 2, "runtime": 3,
                  "lockstep": 3, "lockstep_loop": 3, "mavlink": 4, "server": 5}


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


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module -> the project modules it imports (anywhere in its body), each import resolved to
    the module that defines it (``from pkg.mod import name`` -> ``pkg.mod``)."""
    paths = {_module_name(p, root): p
             for pkg in PACKAGES for p in sorted((root / pkg).rglob("*.py"))}

    def resolve(target: str) -> str | None:
        while target and target not in paths:
            target = target.rpartition(".")[0]
        return target or None

    graph = {}
    for me, path in paths.items():
        found = {resolve(t) for _, t in _imports(path, root)}
        graph[me] = {t for t in found if t is not None and t != me}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph``: its strongly connected components of more than one
    module (a self-import counts as one), each sorted, in sorted order (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, successors = work[-1]
            for w in successors:
                if w not in graph:
                    continue
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.append(w)
                        if w == v:
                            break
                    if len(component) > 1 or v in graph[v]:
                        found.append(sorted(component))
    return sorted(found)


def test_no_import_circle():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize("graph, expected", [
    ({"a": {"b"}, "b": {"c"}, "c": set()}, []),  # a chain
    ({"a": {"b", "c"}, "b": {"d"}, "c": {"d"}, "d": set()}, []),  # a diamond is no circle
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
    ({"a": {"a"}, "b": set()}, [["a"]]),
    ({"a": {"b"}, "b": {"a", "c"}, "c": {"d"}, "d": {"c"}, "e": {"a", "c"}},
     [["a", "b"], ["c", "d"]]),
    ({"a": {"b"}, "b": {"c"}, "c": {"b", "d"}, "d": {"a"}}, [["a", "b", "c", "d"]]),
])
def test_the_cycle_finder_on_known_graphs(graph, expected):
    assert cycles(graph) == expected


def test_the_cycle_check_sees_a_lazy_import(tmp_path):
    # paper.py <-> scenario5.py, the back edge inside a function (the circle this check caught)
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
    (tmp_path / "experiments" / "paper.py").write_text(
        "def main():\n    from experiments import scenario5\n\n    return scenario5\n")
    (tmp_path / "experiments" / "scenario5.py").write_text(
        "from experiments.paper import main\n")
    (tmp_path / "experiments" / "tuning.py").write_text("from experiments import paper\n")
    graph = import_graph(tmp_path)
    assert graph == {"experiments.paper": {"experiments.scenario5"},
                     "experiments.scenario5": {"experiments.paper"},
                     "experiments.tuning": {"experiments.paper"}}
    assert cycles(graph) == [["experiments.paper", "experiments.scenario5"]]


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


# --- the bottom layer names no upper package at run time ------------------------------------------
# An import is not the only way down-to-up knowledge creeps in: glmav once found the vehicle files
# with importlib.resources.files("sitl") / ("autopilot"), which the import graph cannot see.

UPPER = tuple(pkg for pkg, layer in LAYER.items() if layer > 0)
# callables that take a package or module name (importlib, importlib.resources, pkgutil)
LOADERS = {"files", "as_file", "import_module", "__import__", "find_spec", "open_text",
           "open_binary", "read_text", "read_binary", "is_resource", "contents", "path",
           "get_data", "iter_modules", "walk_packages", "resource_filename", "resource_string",
           "resource_stream"}


def _callee(call: ast.Call) -> str:
    f = call.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""


def _upper(text: str) -> str | None:
    """The upper package ``text`` names as a package, module path or file path, else None."""
    head = text.replace("\\", "/").split("/")[0].split(":")[0].split(".")[0]
    return head if head in UPPER else None


def _wrappers(tree) -> dict[str, list[str]]:
    """Functions of a module that hand one of their parameters to a loader: name -> params."""
    out: dict[str, list[str]] = {}
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        params = [a.arg for a in fn.args.args]
        for node in ast.walk(fn):
            if isinstance(node, ast.Call) and _callee(node) in LOADERS:
                for arg in [*node.args, *(k.value for k in node.keywords)]:
                    if isinstance(arg, ast.Name) and arg.id in params:
                        out.setdefault(fn.name, params)
    return out


def _docstrings(tree) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
                and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)):
            ids.add(id(body[0].value))
    return ids


def named_upper_packages(root: Path = ROOT, package: str = "glmav") -> list[str]:
    """Where ``package`` names an upper package in a string: passed to a loader (or to a
    function of its module that hands that argument to one), or any literal that is a module
    path (``sitl.server``, ``autopilot.server:main``) or a file path (``sitl/data/...``) in one.
    A bare word elsewhere (a zenoh role called "sitl") is not a package name."""
    bad: list[str] = []
    for path in sorted((root / package).rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        rel = path.relative_to(root)
        wrappers, docs, seen = _wrappers(tree), _docstrings(tree), set()
        for node in ast.walk(tree):
            if not isinstance(node, ast.Call):
                continue
            name = _callee(node)
            if name in LOADERS:
                args = [*node.args, *(k.value for k in node.keywords)]
            elif name in wrappers:
                params = wrappers[name]
                args = [a for k, a in enumerate(node.args) if k < len(params)]
                args += [k.value for k in node.keywords if k.arg in params]
            else:
                continue
            for arg in args:
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    seen.add(id(arg))
                    if _upper(arg.value):
                        bad.append(f"{rel}:{arg.lineno}: {name}({arg.value!r}) names the upper "
                                   f"package {_upper(arg.value)}")
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                    and id(node) not in seen and id(node) not in docs
                    and any(c in node.value for c in "./:") and " " not in node.value
                    and _upper(node.value)):
                bad.append(f"{rel}:{node.lineno}: {node.value!r} names the upper package "
                           f"{_upper(node.value)}")
    return bad


def test_the_bottom_layer_names_no_upper_package():
    assert named_upper_packages() == []


@pytest.mark.parametrize("source, expected", [
    ('from importlib import resources\nresources.files("sitl")\n',
     "glmav/probe.py:2: files('sitl') names the upper package sitl"),
    ('import importlib\nimportlib.import_module("autopilot.vehicle")\n',
     "glmav/probe.py:2: import_module('autopilot.vehicle') names the upper package autopilot"),
    ('from importlib import resources\n\n\ndef packaged(package, name):\n'
     '    return resources.files(package).joinpath("data", name)\n\n\n'
     'PATH = packaged("autopilot", "vehicle.toml")\n',
     "glmav/probe.py:8: packaged('autopilot') names the upper package autopilot"),
    ('ENTRY = "sitl.server:main"\n',
     "glmav/probe.py:1: 'sitl.server:main' names the upper package sitl"),
    ('DATA = "autopilot/data/vehicle.toml"\n',
     "glmav/probe.py:1: 'autopilot/data/vehicle.toml' names the upper package autopilot"),
])
def test_the_name_check_sees_an_upper_package_in_a_string(tmp_path, source, expected):
    (tmp_path / "glmav").mkdir()
    (tmp_path / "glmav" / "probe.py").write_text(source)
    assert named_upper_packages(tmp_path) == [expected]


def test_the_name_check_leaves_words_and_docstrings_alone(tmp_path):
    (tmp_path / "glmav").mkdir()
    (tmp_path / "glmav" / "probe.py").write_text(
        '"""Loads what sitl.vehicle gives it."""\nROLES = ("sitl", "autopilot-sim")\n'
        'HELP = "the simulator (sitl.server) and the autopilot"\n')
    assert named_upper_packages(tmp_path) == []
