"""The package's structure, checked from its source: every subpackage in a layer, one-way layers,
no two subpackages of one layer importing each other, no import cycles, no module over ~600 lines,
a control layer that knows no particular robot, the physics stepped in one place.

The import graph is read with :mod:`ast` from every module of ``mjmanip/`` and ``envs/`` (installed
as ``mjmanip.envs``): ``import`` and ``from … import`` at any depth (function-level included),
``importlib.import_module("mjmanip…")`` and ``__import__`` with a literal name; ``if TYPE_CHECKING:``
blocks are left out (annotations only). docs/architecture.md draws the same graph. Each check is a
function of a source tree, and the last tests inject each kind of violation into a copy of the tree
and see the check report it.
"""
from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Layer of each subpackage, lowest first: a module may import its own layer and the ones below.
LAYERS = {
    "util": 0, "optim": 1, "model": 2, "kinematics": 3, "vision": 4, "control": 5, "servo": 6,
    "envs": 7, "design": 7, "plant": 8, "pipeline": 9, "codesign": 9, "servobench": 9, "cli": 10, "benchmarks": 10,
}
MAX_LINES = 600
#: the MuJoCo calls that advance the simulation
STEP_CALLS = {"mj_step", "mj_step1", "mj_step2"}
#: who may call them: the servo loop's physics step, and the benchmarks' raw anchors
STEP_ALLOWED_PREFIXES = ("mjmanip.servo.loop", "mjmanip.servo.physics", "mjmanip.benchmarks.")
#: one concept, one place: the classes built by one module only — the one loop builder
#: (:func:`mjmanip.servo.plant.build_loop`) and the one servo builder
#: (:func:`mjmanip.control.servo_spec.make_servo`)
BUILT_ONLY_BY = {"ServoLoop": "mjmanip.servo.plant", "SampledServo": "mjmanip.control.servo_spec"}


class Tree:
    """The modules of one source tree (``mjmanip/`` and ``envs/`` below ``root``) and their imports."""

    def __init__(self, root: Path):
        self.modules: dict[str, Path] = {}
        for pkg, folder in {"mjmanip": root / "mjmanip", "mjmanip.envs": root / "envs"}.items():
            for path in sorted(folder.rglob("*.py")):
                parts = [p for p in path.relative_to(folder).with_suffix("").parts if p != "__init__"]
                if pkg == "mjmanip" and parts[:1] == ["envs"]:
                    continue  # not a folder of the source tree (envs/ is mapped onto it)
                self.modules[".".join([pkg, *parts]) if parts else pkg] = path
        self.trees = {name: ast.parse(path.read_text()) for name, path in self.modules.items()}
        self.graph = {name: self._imports(name) for name in self.modules}

    def _is_package(self, name: str) -> bool:
        return self.modules[name].name == "__init__.py"

    def _resolve(self, module: str, level: int, target: str | None) -> str:
        base = module if self._is_package(module) else module.rsplit(".", 1)[0]
        for _ in range(level - 1):
            base = base.rsplit(".", 1)[0]
        return f"{base}.{target}" if target else base

    def _imports(self, name: str) -> set[str]:
        """mjmanip modules that ``name`` imports at run time."""
        tree = self.trees[name]
        skip = _type_checking_lines(tree)
        found: set[str] = set()
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skip:
                continue
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                mod = self._resolve(name, node.level, node.module) if node.level else (node.module or "")
                for alias in node.names:  # `from pkg import submodule` imports the submodule
                    sub = f"{mod}.{alias.name}"
                    found.add(sub if sub in self.modules else mod)
            elif isinstance(node, ast.Call) and _called_name(node.func) in ("import_module", "__import__"):
                if node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
                    found.add(node.args[0].value)
        return {m for m in found if m in self.modules and m != name}

    # ---- the checks: each returns its violations ----------------------------------------------
    def unlayered(self) -> list[str]:
        return sorted({sub for name in self.modules if (sub := _subpackage(name)) and sub not in LAYERS})

    def upward_imports(self) -> list[tuple[str, str]]:
        bad = []
        for name, deps in self.graph.items():
            mine = _layer(name)
            for dep in deps:
                if dep == "mjmanip":  # the top-level package (GL first, registration) is above every layer
                    if mine is not None and mine < LAYERS["cli"]:
                        bad.append((name, dep))
                    continue
                theirs = _layer(dep)
                if mine is not None and theirs is not None and theirs > mine:
                    bad.append((name, dep))
        return bad

    def two_way_within_a_layer(self) -> list[tuple[str, str]]:
        edges = {(_subpackage(a), _subpackage(b)) for a, deps in self.graph.items() for b in deps}
        return sorted((a, b) for a, b in edges if a and b and a < b and (b, a) in edges
                      and LAYERS.get(a) is not None and LAYERS.get(a) == LAYERS.get(b))

    def cycles(self) -> list[list[str]]:
        """Tarjan's strongly connected components with more than one module."""
        index: dict[str, int] = {}
        low: dict[str, int] = {}
        stack: list[str] = []
        on: set[str] = set()
        out: list[list[str]] = []

        def visit(v: str) -> None:
            index[v] = low[v] = len(index)
            stack.append(v)
            on.add(v)
            for w in self.graph[v]:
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

        for v in self.graph:
            if v not in index:
                visit(v)
        return out

    def step_callers(self) -> set[str]:
        """Modules that reach ``mj_step``/``mj_step1``/``mj_step2`` in any spelling: ``mujoco.mj_step(…)``,
        ``from mujoco import mj_step [as s]``, ``step = mujoco.mj_step``, ``getattr(mujoco, "mj_step")``."""
        callers = set()
        for name, tree in self.trees.items():
            for node in ast.walk(tree):
                hit = ((isinstance(node, ast.Attribute) and node.attr in STEP_CALLS)
                       or (isinstance(node, ast.ImportFrom) and any(a.name in STEP_CALLS for a in node.names))
                       or (isinstance(node, ast.Constant) and node.value in STEP_CALLS))
                if hit:
                    callers.add(name)
        return callers


    def constructors(self, cls: str) -> set[str]:
        """Modules that call ``cls`` by name (``cls(…)``, ``module.cls(…)``) or alias it
        (``make = cls``, ``from m import cls as make``)."""
        found = set()
        for name, tree in self.trees.items():
            for node in ast.walk(tree):
                if ((isinstance(node, ast.Call) and _called_name(node.func) == cls)
                        or (isinstance(node, ast.Assign) and _called_name(node.value) == cls)
                        or (isinstance(node, ast.ImportFrom) and any(a.name == cls and a.asname for a in node.names))):
                    found.add(name)
        return found


def json_writers(root: Path) -> list[str]:
    """Files of ``mjmanip/``, ``envs/`` and ``scripts/`` that call ``json.dump``/``json.dumps``
    themselves: JSON is written by :mod:`mjmanip.util.jsonio` only (it refuses NaN/∞ spelt
    ``NaN``/``Infinity``, which are not JSON)."""
    out = []
    for folder in ("mjmanip", "envs", "scripts"):
        for path in sorted((root / folder).rglob("*.py")):
            if path == root / "mjmanip" / "util" / "jsonio.py":
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Attribute) and node.attr in ("dump", "dumps")
                        and isinstance(node.value, ast.Name) and node.value.id == "json"):
                    out.append(str(path.relative_to(root)))
                    break
    return out


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def _called_name(func: ast.expr) -> str | None:
    return func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None


def _subpackage(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] not in ("__main__",)) else None


def _layer(name: str) -> int | None:
    sub = _subpackage(name)
    return LAYERS.get(sub) if sub else None


TREE = Tree(ROOT)


# --------------------------------------------------------------------------------------------
# the source tree as it is
# --------------------------------------------------------------------------------------------
def test_the_graph_covers_every_module():
    assert {"mjmanip.servo.loop", "mjmanip.envs.visual_servo", "mjmanip.control.laws"} <= set(TREE.modules)
    assert "mjmanip.kinematics.site" in TREE.graph["mjmanip.control.laws"]  # the reader sees relative imports


def test_every_subpackage_has_a_layer():
    assert not TREE.unlayered(), f"subpackages missing from LAYERS: {TREE.unlayered()}"


def test_no_import_cycles():
    assert not TREE.cycles(), f"import cycles: {TREE.cycles()}"


def test_lower_layers_never_import_higher_ones():
    assert not TREE.upward_imports(), f"imports of a higher layer: {TREE.upward_imports()}"


def test_no_two_subpackages_of_one_layer_import_each_other():
    assert not TREE.two_way_within_a_layer(), f"imported both ways: {TREE.two_way_within_a_layer()}"


def test_control_imports_no_robot():
    robots = {"mjmanip.model.robots", "mjmanip.model.crs_a465", "mjmanip.model.robot_file"}
    for name, deps in TREE.graph.items():
        if name.startswith("mjmanip.control"):
            assert not deps & robots, f"{name} imports {deps & robots}"


@pytest.mark.parametrize("name", sorted(TREE.modules))
def test_no_module_over_600_lines(name):
    n = len(TREE.modules[name].read_text().splitlines())
    assert n <= MAX_LINES, f"{TREE.modules[name]} has {n} lines"


def test_the_physics_is_stepped_in_the_servo_loop_only():
    """``mj_step`` is called by the servo loop and its physics stepper (:mod:`mjmanip.servo.physics`)
    and by the benchmarks' raw anchors; everything else (environments, experiments, the pipeline,
    the demo) goes through them."""
    callers = TREE.step_callers()
    assert {c for c in callers if not c.startswith(STEP_ALLOWED_PREFIXES)} == set(), callers
    assert {"mjmanip.servo.loop", "mjmanip.servo.physics"} <= set(callers)


def test_json_is_written_by_util_jsonio_only():
    assert json_writers(ROOT) == []


@pytest.mark.parametrize("cls", sorted(BUILT_ONLY_BY))
def test_one_builder_per_concept(cls):
    """Every servo loop is built by :func:`~mjmanip.servo.plant.build_loop` from a plant
    description, every sampled servo by :func:`~mjmanip.control.servo_spec.make_servo`."""
    assert TREE.constructors(cls) == {BUILT_ONLY_BY[cls]}


# --------------------------------------------------------------------------------------------
# each check sees the violation it is for, injected into a copy of the tree
# --------------------------------------------------------------------------------------------
@pytest.fixture()
def copy(tmp_path):
    for folder in ("mjmanip", "envs", "scripts"):
        shutil.copytree(ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def _append(root: Path, rel: str, code: str) -> None:
    path = root / rel
    path.write_text(path.read_text() + "\n" + code + "\n")


STEP_SPELLINGS = [
    "from mujoco import mj_step",
    "from mujoco import mj_step as advance",
    "import mujoco\nadvance = mujoco.mj_step",
    "import mujoco\ndef f(m, d):\n    mujoco.mj_step1(m, d)\n    mujoco.mj_step2(m, d)",
    "import mujoco\nadvance = getattr(mujoco, 'mj_step')",
]


@pytest.mark.parametrize("code", STEP_SPELLINGS, ids=["from-import", "aliased", "attribute", "step1-2", "getattr"])
def test_a_step_in_any_spelling_is_seen(copy, code):
    _append(copy, "mjmanip/design/loop.py", code)
    assert "mjmanip.design.loop" in Tree(copy).step_callers()


@pytest.mark.parametrize("code", ["import importlib\nimportlib.import_module('mjmanip.cli.bench')",
                                  "from importlib import import_module\nimport_module('mjmanip.cli.bench')",
                                  "__import__('mjmanip.cli.bench')",
                                  "def f():\n    from ..cli import bench"])
def test_an_upward_import_in_any_spelling_is_seen(copy, code):
    _append(copy, "mjmanip/vision/features.py", code)
    assert ("mjmanip.vision.features", "mjmanip.cli.bench") in Tree(copy).upward_imports()


def test_a_subpackage_without_a_layer_is_seen(copy):
    (copy / "mjmanip" / "newthing").mkdir()
    (copy / "mjmanip" / "newthing" / "__init__.py").write_text("from ..util import checks\n")
    assert Tree(copy).unlayered() == ["newthing"]


def test_imports_both_ways_within_a_layer_are_seen(copy):
    assert Tree(copy).two_way_within_a_layer() == []
    _append(copy, "mjmanip/codesign/space.py", "def f():\n    from ..pipeline import run")
    _append(copy, "mjmanip/pipeline/report.py", "def g():\n    from ..codesign import space")
    assert ("codesign", "pipeline") in Tree(copy).two_way_within_a_layer()


def test_a_cycle_is_seen(copy):
    _append(copy, "mjmanip/util/checks.py", "def f():\n    from . import jsonio")
    _append(copy, "mjmanip/util/jsonio.py", "def g():\n    from . import checks")
    assert ["mjmanip.util.checks", "mjmanip.util.jsonio"] in Tree(copy).cycles()


def test_a_json_dump_outside_jsonio_is_seen(copy):
    _append(copy, "scripts/servo.py", "import json\ndef f(x):\n    return json.dumps(x)")
    assert json_writers(copy) == ["scripts/servo.py"]


@pytest.mark.parametrize("code", ["from mjmanip.servo.loop import ServoLoop\ndef f(*a):\n    return ServoLoop(*a)",
                                  "from mjmanip.servo import loop\ndef f(*a):\n    return loop.ServoLoop(*a)",
                                  "from mjmanip.servo.loop import ServoLoop as Loop",
                                  "from mjmanip.servo import loop\nLoop = loop.ServoLoop"],
                         ids=["call", "attribute", "alias", "assigned"])
def test_a_second_loop_builder_is_seen(copy, code):
    _append(copy, "mjmanip/pipeline/run.py", code)
    assert Tree(copy).constructors("ServoLoop") == {"mjmanip.servo.plant", "mjmanip.pipeline.run"}
