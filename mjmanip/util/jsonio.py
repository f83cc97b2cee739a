"""The one JSON writer of mjmanip (results.json, report.json, summary.json, ``--json``).

Non-finite numbers are not valid JSON. They are written as the strings ``"inf"``, ``"-inf"`` and
``"nan"`` — a singular pose's condition number is ∞, and that is a result, not a missing value —
and :func:`from_jsonable` reads them back as floats. numpy scalars and arrays become Python
numbers and lists, tuples lists, dict keys strings, :class:`pathlib.Path` strings.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .files import atomic_write_text

__all__ = ["to_builtin", "to_jsonable", "from_jsonable", "dumps", "write_json", "read_json"]

_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def to_builtin(value: Any) -> Any:
    """``value`` with numpy scalars and arrays, tuples and paths turned into Python numbers, lists
    and strings; non-finite floats stay floats (for results handed to Python callers)."""
    if isinstance(value, dict):
        return {str(k): to_builtin(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_builtin(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_builtin(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, Path):
        return str(value)
    return value


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy types, tuples and paths converted and non-finite floats as strings."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isfinite(f):
            return f
        return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf")
    if isinstance(value, complex):
        return {"re": to_jsonable(value.real), "im": to_jsonable(value.imag)}
    if isinstance(value, Path):
        return str(value)
    return value


def from_jsonable(value: Any) -> Any:
    """Inverse of the non-finite encoding: ``"inf"``, ``"-inf"``, ``"nan"`` back to floats."""
    if isinstance(value, dict):
        return {k: from_jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_jsonable(v) for v in value]
    if isinstance(value, str) and value in _NONFINITE:
        return _NONFINITE[value]
    return value


def dumps(value: Any, *, indent: int | None = 1) -> str:
    """JSON text of :func:`to_jsonable` (``allow_nan=False``: nothing non-standard is written)."""
    return json.dumps(to_jsonable(value), indent=indent, ensure_ascii=False, allow_nan=False)


def write_json(path: str | Path, value: Any, *, indent: int | None = 1) -> Path:
    """Write :func:`dumps` of ``value`` to ``path`` (parent folders created) atomically
    (:func:`~mjmanip.util.files.atomic_write_text`); returns the path."""
    return atomic_write_text(path, dumps(value, indent=indent) + "\n")


def read_json(path: str | Path) -> Any:
    """The value :func:`write_json` wrote to ``path`` (non-finite numbers back as floats)."""
    return from_jsonable(json.loads(Path(path).read_text(encoding="utf-8")))
