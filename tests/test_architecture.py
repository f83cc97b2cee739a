"""The package's structure, checked from its source: one-way layers, no import cycles, no module
over ~600 lines, a control layer that knows no particular robot, the physics stepped in one place.

The import graph is read with :mod:`ast` from every module of ``mjmanip/`` and ``envs/`` (installed
as ``mjmanip.envs``), function-level imports included and ``if TYPE_CHECKING:`` blocks left out
(annotations only). docs/architecture.md draws the same graph.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"mjmanip": ROOT / "mjmanip", "mjmanip.envs": ROOT / "envs"}

#: Layer of each subpackage, lowest first: a module may import its own layer and the ones below.
LAYERS = {
    "util": 0, "optim": 1, "model": 2, "kinematics": 3, "vision": 4, "control": 5, "servo": 6,
    "envs": 7, "design": 7, "pipeline": 8, "codesign": 8, "servobench": 8, "cli": 9, "benchmarks": 9,
}
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in SOURCES.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts]) if parts else pkg
            if pkg == "mjmanip" and parts[:1] == ["envs"]:
                continue  # not a folder of the source tree (envs/ is mapped onto it)
            out[name] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(module: str, level: int, target: str | None) -> str:
    base = module if _is_package(module) else module.rsplit(".", 1)[0]
    for _ in range(level - 1):
        base = base.rsplit(".", 1)[0]
    return f"{base}.{target}" if target else base


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def _imports(name: str) -> set[str]:
    """mjmanip modules that ``name`` imports at run time."""
    tree = ast.parse(MODULES[name].read_text())
    skip = _type_checking_lines(tree)
    found: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
            found.update(t for t in targets if t == "mjmanip" or t.startswith("mjmanip."))
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(name, node.level, node.module) if node.level else (node.module or "")
            if not (mod == "mjmanip" or mod.startswith("mjmanip.")):
                continue
            for alias in node.names:  # `from pkg import submodule` imports the submodule
                sub = f"{mod}.{alias.name}"
                found.add(sub if sub in MODULES else mod)
    return {m for m in found if m in MODULES and m != name}


GRAPH = {name: _imports(name) for name in MODULES}


def _layer(name: str) -> int | None:
    parts = name.split(".")
    return LAYERS.get(parts[1]) if len(parts) > 1 else None


def test_the_graph_covers_every_module():
    assert {"mjmanip.servo.loop", "mjmanip.envs.visual_servo", "mjmanip.control.laws"} <= set(MODULES)
    assert "mjmanip.kinematics.site" in GRAPH["mjmanip.control.laws"]  # the reader sees relative imports


def test_no_import_cycles():
    """Tarjan's strongly connected components: every one is a single module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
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
                cycles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_lower_layers_never_import_higher_ones():
    bad = []
    for name, deps in GRAPH.items():
        mine = _layer(name)
        for dep in deps:
            if dep == "mjmanip":  # the top-level package (GL first, registration) is above every layer
                if mine is not None and mine < LAYERS["cli"]:
                    bad.append((name, dep))
                continue
            theirs = _layer(dep)
            if mine is not None and theirs is not None and theirs > mine:
                bad.append((name, dep))
    assert not bad, f"imports of a higher layer: {bad}"


def test_control_imports_no_robot():
    robots = {"mjmanip.model.robots", "mjmanip.model.crs_a465", "mjmanip.model.robot_file"}
    for name, deps in GRAPH.items():
        if name.startswith("mjmanip.control"):
            assert not deps & robots, f"{name} imports {deps & robots}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_module_over_600_lines(name):
    n = len(MODULES[name].read_text().splitlines())
    assert n <= MAX_LINES, f"{MODULES[name]} has {n} lines"


def test_the_physics_is_stepped_in_the_servo_loop_only():
    """``mj_step`` is called by the servo loop's physics step and by the benchmarks' raw anchors;
    everything else (environments, experiments, the pipeline, the demo) goes through it."""
    callers = set()
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "mj_step":
                callers.add(name)
    allowed = {"mjmanip.servo.loop"} | {m for m in MODULES if m.startswith("mjmanip.benchmarks.")}
    assert callers <= allowed, f"mj_step called in {sorted(callers - allowed)}"
    assert "mjmanip.servo.loop" in callers
