"""Argument checks shared by every module: one place for "which parameter, what was wrong, what is
allowed".

Every check raises ``error`` (``ValueError`` by default; the file readers pass their own subclass)
with a message ``"{where}: {name} must be {what is allowed}, got {value}"`` (``where`` may be
empty), and returns the value in canonical form (``float``, ``int``, a fresh numpy array).
"""
from __future__ import annotations

import math
import numbers
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

__all__ = ["number", "vector", "matrices", "choice", "flag", "resolution", "known_keys", "fail"]


def _head(where: str, name: str) -> str:
    if where and name:
        return f"{where}: {name}"
    return where or name


def _show(value: Any) -> str:
    text = repr(value.tolist() if isinstance(value, np.ndarray) and value.size <= 16 else value)
    return text if len(text) <= 120 else text[:117] + "..."


def fail(where: str, name: str, requirement: str, value: Any = None, *, error: type[Exception] = ValueError,
         show: bool = True) -> Exception:
    """The exception for a bad value (to ``raise``): ``"{where}: {name} must be {requirement}, got …"``."""
    tail = f", got {_show(value)}" if show else ""
    return error(f"{_head(where, name)} must be {requirement}{tail}")


def number(value: Any, name: str, *, where: str = "", positive: bool = False, nonneg: bool = False,
           integer: bool = False, minimum: float | None = None, maximum: float | None = None,
           finite: bool = True, error: type[Exception] = ValueError) -> float | int:
    """A real number (``bool`` is refused), optionally an integer, > 0, >= 0 or within
    [``minimum``, ``maximum``]; finite unless ``finite=False``."""
    kind = "an integer" if integer else ("a finite number" if finite else "a number")
    if positive:
        kind += " > 0"
    elif nonneg:
        kind += " >= 0"
    if minimum is not None and maximum is not None:
        kind += f" in [{minimum:g}, {maximum:g}]"
    elif minimum is not None:
        kind += f" >= {minimum:g}"
    elif maximum is not None:
        kind += f" <= {maximum:g}"
    ok_type = numbers.Integral if integer else numbers.Real
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, ok_type):
        if integer and isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) \
                and math.isfinite(value) and float(value).is_integer():
            value = int(value)
        else:
            raise fail(where, name, kind, value, error=error)
    v = int(value) if integer else float(value)
    if (finite and not math.isfinite(v)) or (positive and not v > 0) or (nonneg and not v >= 0) or \
            (minimum is not None and not v >= minimum) or (maximum is not None and not v <= maximum):
        raise fail(where, name, kind, value, error=error)
    return v


def vector(value: Any, name: str, shape: int | tuple[int, ...], *, where: str = "", what: str | None = None,
           finite: bool = True, error: type[Exception] = ValueError) -> np.ndarray:
    """A float array of exactly ``shape`` (an int means a vector of that length), finite unless
    ``finite=False``; ``what`` describes it in the message (default "{shape} numbers")."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    desc = what or (f"{shape[0]} finite numbers" if len(shape) == 1 else f"a finite array of shape {shape}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(where, name, desc, value, error=error) from None
    if arr.shape != shape:
        raise error(f"{_head(where, name)} must be {desc} (shape {shape}), got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise fail(where, name, desc + " (no NaN or inf)", arr, error=error)
    return arr


def matrices(value: Any, name: str, *, square: bool = False, where: str = "",
             error: type[Exception] = ValueError) -> np.ndarray:
    """A finite float array of matrices, shape (..., m, n) with m, n >= 1 (square if asked)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(where, name, "a numeric array of shape (..., m, n)", value, error=error) from None
    if arr.ndim < 2 or arr.shape[-1] == 0 or arr.shape[-2] == 0:
        raise error(f"{_head(where, name)} must have shape (..., m, n) with m, n >= 1, got shape {arr.shape}")
    if square and arr.shape[-1] != arr.shape[-2]:
        raise error(f"{_head(where, name)} must be square (..., n, n), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{_head(where, name)} must be finite everywhere (no NaN or inf)")
    return arr


def choice(value: Any, name: str, allowed: Iterable, *, where: str = "", error: type[Exception] = ValueError):
    """``value`` if it is one of ``allowed``."""
    allowed = tuple(allowed)
    try:
        ok = value in allowed
    except TypeError:
        ok = False
    if not ok:
        raise fail(where, name, f"one of {', '.join(repr(a) for a in allowed)}", value, error=error)
    return value


def flag(value: Any, name: str, *, where: str = "", error: type[Exception] = ValueError) -> bool:
    """A ``bool`` (numpy's included)."""
    if not isinstance(value, (bool, np.bool_)):
        raise fail(where, name, "true or false", value, error=error)
    return bool(value)


def resolution(value: Any, name: str = "resolution", *, where: str = "",
               error: type[Exception] = ValueError) -> tuple[int, int]:
    """Two positive integers (width, height) in pixels."""
    allowed = "two positive integers (width, height) in pixels"
    try:
        w, h = value
    except (TypeError, ValueError):
        raise fail(where, name, allowed, value, error=error) from None
    out = []
    for v in (w, h):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) or not float(v).is_integer() or v <= 0:
            raise fail(where, name, allowed, tuple(value), error=error)
        out.append(int(v))
    return out[0], out[1]


def known_keys(table: Mapping, known: Sequence[str], *, where: str, error: type[Exception] = ValueError) -> None:
    """Refuse keys of ``table`` that are not in ``known`` (``"{where}.{key}: unknown field"``)."""
    unknown = [k for k in table if k not in known]
    if unknown:
        sep = "" if where.endswith((" ", ".")) else "."
        raise error(f"{where}{sep}{unknown[0]}: unknown field; known fields: {', '.join(known)}")
