"""The house rules of flap_ros, read from the code's own imports (every import, lazy ones included).

- The pure rooms (core, fit, flight, control, bags, studies) never import rclpy or a *_msgs package.
- Rooms import only downward: nodes -> ros -> {studies -> control -> {flight, bags}, fit} -> core, with
  cli on top; nothing outside cli imports cli.
- No import cycles between modules.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "flap_ros"
PURE_ROOMS = ("core", "fit", "flight", "control", "bags", "studies")
FORBIDDEN_EXACT = {"rclpy", "rosidl_runtime_py", "rosbag2_py", "launch", "launch_ros", "ament_index_python"}

#: room -> the rooms it may import (besides itself)
ALLOWED = {
    "core": set(),
    "fit": {"core"},
    "flight": {"core"},
    "bags": {"core"},
    "control": {"core", "flight", "bags"},
    "studies": {"core", "fit", "flight", "bags", "control"},
    "ros": {"core", "fit", "flight", "bags", "control", "studies"},
    "nodes": {"core", "fit", "flight", "bags", "control", "studies", "ros"},
    "cli": {"core", "fit", "flight", "bags", "control", "studies", "ros", "nodes"},
}


def _forbidden(module: str) -> bool:
    top = module.split(".")[0]
    return top in FORBIDDEN_EXACT or top.endswith("_msgs") or top.endswith("_interfaces")


def imports_of(path: Path, package_root: Path = PACKAGE) -> list[tuple[int, str]]:
    """``(line, dotted module)`` of every import in a file: ``import``, ``from ... import`` (the imported
    names too, when they are modules of the package), relative imports resolved, and
    ``import_module('...')`` / ``__import__('...')`` with a literal."""
    tree = ast.parse(path.read_text(), filename=str(path))
    rel = path.relative_to(package_root.parent).with_suffix("")
    here = list(rel.parts[:-1]) if rel.name != "__init__" else list(rel.parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            for a in node.names:
                sub = package_root.parent / (mod.replace(".", "/") + "/" + a.name)
                if sub.with_suffix(".py").is_file() or (sub / "__init__.py").is_file():
                    out.append((node.lineno, f"{mod}.{a.name}"))
        elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                "import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
            out.append((node.lineno, str(node.args[0].value)))
    return out


def module_name(path: Path, package_root: Path = PACKAGE) -> str:
    rel = path.relative_to(package_root.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def room_of(module: str, package: str = "flap_ros") -> str | None:
    parts = module.split(".")
    if parts[0] != package or len(parts) < 2:
        return None
    return parts[1]


def ros_violations(root: Path, package_root: Path = PACKAGE) -> list[str]:
    bad = []
    for path in sorted(root.rglob("*.py")):
        for line, mod in imports_of(path, package_root):
            if _forbidden(mod):
                bad.append(f"{path.relative_to(package_root.parent)}:{line} imports {mod}")
    return bad


def room_violations(package_root: Path = PACKAGE, allowed=ALLOWED) -> list[str]:
    bad = []
    pkg = package_root.name
    for path in sorted(package_root.rglob("*.py")):
        me = room_of(module_name(path, package_root), pkg)
        for line, mod in imports_of(path, package_root):
            other = room_of(mod, pkg)
            if other is None or other == me:
                continue
            if me not in allowed or other not in allowed.get(me, set()):
                bad.append(f"{path.relative_to(package_root.parent)}:{line}: room {me} imports {mod} (room {other})")
    return bad


def import_graph(package_root: Path = PACKAGE) -> dict[str, set[str]]:
    """module -> the package modules it imports (a package's ``__init__`` counts as its dotted name)."""
    files = {module_name(p, package_root): p for p in package_root.rglob("*.py")}
    graph = {}
    for mod, path in files.items():
        deps = set()
        for _line, dep in imports_of(path, package_root):
            while dep and dep not in files:
                dep = dep.rpartition(".")[0]
            if dep and dep != mod:
                deps.add(dep)
        graph[mod] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


@pytest.mark.parametrize("room", PURE_ROOMS)
def test_pure_rooms_do_not_import_ros(room):
    root = PACKAGE / room
    assert root.is_dir()
    assert ros_violations(root) == []


def test_every_room_is_known():
    rooms = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    assert rooms == set(ALLOWED)
    assert [p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py"] == []


def test_rooms_import_only_downward():
    assert room_violations() == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


def test_nothing_outside_cli_imports_cli():
    bad = [v for v in room_violations() if "(room cli)" in v]
    assert bad == []
    # and directly, whatever ALLOWED says
    for path in PACKAGE.rglob("*.py"):
        if room_of(module_name(path)) == "cli":
            continue
        assert not [m for _l, m in imports_of(path) if room_of(m) == "cli"], path


def _write(root: Path, files: dict[str, str]) -> Path:
    pkg = root / "flap_ros"
    for rel, text in files.items():
        f = pkg / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    for d in [pkg, *[p for p in pkg.rglob("*") if p.is_dir()]]:
        (d / "__init__.py").touch()
    return pkg


def test_checker_catches_ros_imports(tmp_path):
    """The ROS check flags all three spellings, and not a relative import of a similar name."""
    pkg = _write(tmp_path, {"core/a.py": "import rclpy\n", "core/b.py": "from geometry_msgs.msg import Twist\n",
                            "core/c.py": "import importlib\nimportlib.import_module('nav_msgs.msg')\n",
                            "core/d.py": "import numpy\nfrom . import rclpy_like\n"})
    assert len(ros_violations(pkg / "core", pkg)) == 3


def test_checker_catches_upward_imports_and_cycles(tmp_path):
    pkg = _write(tmp_path, {
        "core/a.py": "def f():\n    from flap_ros.bags import m\n",        # lazy, upward
        "bags/m.py": "from flap_ros.core import a\n",                        # downward, but a cycle with a
        "control/x.py": "from flap_ros.cli import main\n",                   # a library imports cli
        "cli/main.py": "from ..control import x\n",                          # relative, allowed
        "fit/k.py": "from flap_ros.flight.t import z\n",                     # sideways, not allowed
        "flight/t.py": "z = 1\n",
    })
    bad = room_violations(pkg)
    assert any("core/a.py" in v and "room bags" in v for v in bad), bad
    assert any("control/x.py" in v and "room cli" in v for v in bad), bad
    assert any("fit/k.py" in v and "room flight" in v for v in bad), bad
    assert not any("cli/main.py" in v or "bags/m.py" in v for v in bad), bad
    assert sorted(cycles(import_graph(pkg))) == [["flap_ros.bags.m", "flap_ros.core.a"],
                                                 ["flap_ros.cli.main", "flap_ros.control.x"]]
