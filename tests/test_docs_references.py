"""Every dotted ``mjmanip.…`` name in the source and the docs must resolve.

The text of every ``.py`` file under ``mjmanip/`` and ``envs/`` (docstrings, comments and strings
alike) and of ``README.md`` and ``docs/*.md`` is scanned for names like ``mjmanip.servo.loop`` or
``mjmanip.servo.loop.ServoLoop.step``. Each one is resolved by importing the longest prefix that is
a module and taking the rest as attributes, so a module that was moved or renamed, or a function
that was dropped, fails here with the file and line of every stale reference.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import inspect
import re
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

NAME_RE = re.compile(r"\bmjmanip(?:\.[A-Za-z_][A-Za-z0-9_]*)+")

# Matches that are not references to Python objects. Keep this short; each entry says why.
EXCLUDED = {
    # a placeholder in `python -m mjmanip.benchmarks.NAME` (mjmanip/benchmarks/__init__.py), not a name
    "mjmanip.benchmarks.NAME",
}


def _source_files() -> list[Path]:
    files = sorted((ROOT / "mjmanip").rglob("*.py")) + sorted((ROOT / "envs").rglob("*.py"))
    files += [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
    return [f for f in files if f.is_file()]


def references(text: str) -> list[tuple[int, str]]:
    """``(line, name)`` for every ``mjmanip.…`` name in ``text``, minus the explicit exclusions."""
    found = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        for m in NAME_RE.finditer(line):
            if m.group(0) not in EXCLUDED:
                found.append((lineno, m.group(0)))
    return found


def _is_package(obj: object) -> bool:
    return isinstance(obj, types.ModuleType) and hasattr(obj, "__path__")


def _instance_attribute(cls: type, name: str) -> bool:
    """Whether instances of ``cls`` have attribute ``name`` the class itself lacks: a dataclass field
    or annotation without a default, a slot, or an assignment ``self.name = …`` in the class body."""
    assign = re.compile(rf"\bself\.{re.escape(name)}\s*(?::[^=\n]+)?=(?!=)")
    for c in cls.__mro__:
        if c is object:
            continue
        if name in getattr(c, "__annotations__", {}) or name in (getattr(c, "__slots__", ()) or ()):
            return True
        try:
            if assign.search(inspect.getsource(c)):
                return True
        except (OSError, TypeError):  # built-in or source-less class
            pass
    return False


@functools.lru_cache(maxsize=None)
def resolve(name: str) -> str | None:
    """``None`` if ``name`` resolves, else why not.

    Walks the dotted name left to right: a part that is an attribute of the current object is taken
    with ``getattr`` (so attributes of classes are fine); otherwise, below a package, it is imported
    as a submodule. An import that fails for another reason (e.g. a missing dependency) is reported,
    not mistaken for a missing name.
    """
    parts = name.split(".")
    try:
        obj: object = importlib.import_module(parts[0])
    except ImportError as e:  # pragma: no cover - mjmanip itself is installed
        return f"cannot import {parts[0]}: {e}"
    for i in range(1, len(parts)):
        prefix, part = ".".join(parts[:i]), parts[i]
        if hasattr(obj, part):
            obj = getattr(obj, part)
            continue
        full = f"{prefix}.{part}"
        if _is_package(obj) and importlib.util.find_spec(full) is not None:
            try:
                obj = importlib.import_module(full)
            except Exception as e:  # a real module that fails to import
                return f"importing {full} failed: {type(e).__name__}: {e}"
            continue
        if isinstance(obj, type) and i == len(parts) - 1 and _instance_attribute(obj, part):
            return None  # e.g. a dataclass field; nothing below it can be checked
        kind = "module" if isinstance(obj, types.ModuleType) else type(obj).__name__
        return f"{kind} {prefix} has no {part!r}"
    return None


FILES = [f for f in _source_files() if NAME_RE.search(f.read_text(encoding="utf-8"))]


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_references_resolve(path: Path):
    rel = path.relative_to(ROOT)
    bad = [
        f"{rel}:{line}: {name} ({why})"
        for line, name in references(path.read_text(encoding="utf-8"))
        if (why := resolve(name)) is not None
    ]
    assert not bad, "unresolved mjmanip references:\n" + "\n".join(bad)


def test_scan_finds_references():
    # Guard against a broken scan (wrong root, regex) passing vacuously.
    assert len(FILES) > 20
    assert sum(len(references(f.read_text(encoding="utf-8"))) for f in FILES) > 200


def test_resolver():
    assert resolve("mjmanip.servo.loop.ServoLoop") is None
    assert resolve("mjmanip.servo.loop.ServoLoop.step") is None
    assert resolve("mjmanip.envs") is None
    assert resolve("mjmanip.no_such_module.thing") is not None
    assert resolve("mjmanip.servo.loop.NoSuchThing") is not None
    assert resolve("mjmanip.servo.loop.ServoLoop.no_such_method") is not None
    # instance attributes: a dataclass field without a class default, and one set in __init__
    assert resolve("mjmanip.codesign.search.CoDesignResult.spearman") is None
    assert resolve("mjmanip.vision.features.ImageFeatures.groups") is None
    assert resolve("mjmanip.vision.features.ImageFeatures.no_such_attribute") is not None
    assert references("`python -m mjmanip.benchmarks.ik`, mjmanip.benchmarks.NAME; mjmanip.x.") == [
        (1, "mjmanip.benchmarks.ik"), (1, "mjmanip.x")
    ]
