"""Argument checks shared by every module: one place for "which parameter, what was wrong, what is
allowed".

Every check raises ``error`` (``ValueError`` by default) with ``"{where}: {name} must be {what is
allowed}, got {value}"`` — ``where`` (e.g. ``"Camera(cam1)"``) or ``name`` may be empty, ``what``
replaces the generated description — and returns the value in canonical form (:func:`number` a
``float`` or ``int``, :func:`vector` a fresh float array, …). ``bool`` is never a number;
``finite=False`` skips only the finiteness test (a bound still refuses NaN). :func:`fail` builds
the same message for a rule no check covers.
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
    return f"{where}:" if where else name


def _show(value: Any) -> str:
    if isinstance(value, np.generic):
        value = value.item()
    text = repr(value.tolist() if isinstance(value, np.ndarray) and value.size <= 16 else value)
    return text if len(text) <= 120 else text[:117] + "..."


def fail(where: str, name: str, requirement: str, value: Any = None, *, error: type[Exception] = ValueError,
         show: bool = True) -> Exception:
    """The exception (to ``raise``) for a bad value: ``"{where}: {name} must be {requirement}, got
    {value}"``; ``show=False`` leaves out ``", got …"``."""
    tail = f", got {_show(value)}" if show else ""
    return error(f"{_head(where, name)} must be {requirement}{tail}")


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _bounds_text(kind: str, lo: float | None, lo_open: bool, hi: float | None, hi_open: bool) -> str:
    """``"a positive finite number"``, ``"an integer >= 1"``, ``"a finite number in (0, 1]"``, ..."""
    noun = kind.split(" ", 1)[1]
    if lo is not None and hi is not None:
        return f"{kind} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo == 0 and hi is None:
        return f"a {'positive' if lo_open else 'non-negative'} {noun}"
    if lo is not None:
        return f"{kind} {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{kind} {'<' if hi_open else '<='} {hi:g}"
    return kind


def number(value: Any, name: str, *, where: str = "", positive: bool = False, nonneg: bool = False,
           minimum: float | None = None, maximum: float | None = None, below: float | None = None,
           integer: bool = False, whole: bool = False, finite: bool = True, allow: tuple = (),
           what: str | None = None, type_error: type[Exception] | None = None,
           error: type[Exception] = ValueError) -> Any:
    """A real number: > 0 (``positive``), >= 0 (``nonneg``) or >= ``minimum``; <= ``maximum`` or
    < ``below``; finite unless ``finite=False``. ``integer``: an ``int`` (numpy's included);
    ``whole``: any number with an integral value (``640`` or ``640.0``, e.g. a pixel count); both
    return an ``int``. Values in ``allow`` (e.g. ``None``, ``"fit"``) are returned as they are.
    ``type_error`` is raised for a value that is not a number at all (default ``error``)."""
    if any(value is a or (type(value) is type(a) and value == a) for a in allow):
        return value
    lo, lo_open = (0.0, True) if positive else (0.0, False) if nonneg else (minimum, False)
    hi, hi_open = (below, True) if below is not None else (maximum, False)
    kind = "an integer" if integer or whole else "a finite number" if finite else "a number"
    requirement = what or " or ".join([repr(a) for a in allow] + [_bounds_text(kind, lo, lo_open, hi, hi_open)])
    if not _is_real(value) or (integer and not isinstance(value, numbers.Integral)):
        raise fail(where, name, requirement, value, error=type_error or error)
    if whole and not (math.isfinite(value) and float(value).is_integer()):
        raise fail(where, name, requirement, value, error=error)
    v = int(value) if integer or whole else float(value)
    if ((finite and not math.isfinite(v)) or (lo is not None and not (v > lo if lo_open else v >= lo))
            or (hi is not None and not (v < hi if hi_open else v <= hi))):
        raise fail(where, name, requirement, value, error=error)
    return v


def _shapes(shape: Any) -> list:
    """The accepted shapes of :func:`vector`: an int n is (n,), None a vector of any length >= 1."""
    alts = shape if isinstance(shape, list) else [shape]
    return [(int(s),) if isinstance(s, numbers.Integral) else s if s is None else tuple(s) for s in alts]


def _shape_text(s: tuple | None) -> str:
    return "(m,) with m >= 1" if s is None else str(s)


def _describe(s: tuple | None, elem: str) -> str:
    if s is None:
        return f"one or more {elem}s"
    if s == ():
        return f"a {elem}"
    return f"{s[0]} {elem}s" if len(s) == 1 else f"an array of shape {s} of {elem}s"


def vector(value: Any, name: str, shape: Any, *, where: str = "", positive: bool = False, nonneg: bool = False,
           finite: bool = True, what: str | None = None, readonly: bool = False,
           type_error: type[Exception] | None = None, error: type[Exception] = ValueError) -> np.ndarray:
    """A fresh float array of ``shape``: an int n (n numbers), a tuple (exactly that shape; ``()`` is
    a single number), None (one or more numbers), or a list of those (any one of them). Every entry
    finite unless ``finite=False``, and > 0 (``positive``) or >= 0 (``nonneg``). ``readonly`` makes
    the result read-only; ``type_error`` is raised for a value that is not numbers at all (default
    ``error``)."""
    shapes = _shapes(shape)
    elem = "finite number" if finite else "number"
    requirement = what or (" or ".join(_describe(s, elem) for s in shapes)
                           + (", each > 0" if positive else ", each >= 0" if nonneg else ""))
    note = f" ({what})" if what else ""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail(where, name, requirement, value, error=type_error or error) from None
    if not any(arr.shape == s if s is not None else (arr.ndim == 1 and arr.size >= 1) for s in shapes):
        want = " or ".join(_shape_text(s) for s in shapes)
        raise error(f"{_head(where, name)} must have shape {want}{note}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise fail(where, name, f"finite{note or ' (no NaN or inf)'}", value, error=error)
    if (positive and not np.all(arr > 0)) or (nonneg and not np.all(arr >= 0)):
        raise fail(where, name, requirement, value, error=error)
    if readonly:
        arr.setflags(write=False)
    return arr


def matrices(value: Any, name: str, *, square: bool = False, where: str = "",
             error: type[Exception] = ValueError) -> np.ndarray:
    """A finite float array of matrices, shape (..., m, n) with m, n >= 1 (square if asked); not
    copied when it already is one (the index functions' hot path)."""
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


def choice(value: Any, name: str, allowed: Iterable, *, where: str = "", ignore_case: bool = False,
           error: type[Exception] = ValueError) -> Any:
    """``value`` if it is one of ``allowed``; with ``ignore_case`` a string is compared (and returned)
    lower-cased."""
    allowed = tuple(allowed)
    key = value.lower() if ignore_case and isinstance(value, str) else value
    try:
        ok = key in allowed
    except (TypeError, ValueError):  # e.g. an array
        ok = False
    if not ok:
        raise fail(where, name, f"one of {', '.join(repr(a) for a in allowed)}", value, error=error)
    return key


def flag(value: Any, name: str, *, where: str = "", error: type[Exception] = ValueError) -> bool:
    """A ``bool`` (numpy's included); numbers and strings are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise fail(where, name, "true or false", value, error=error)
    return bool(value)


def resolution(value: Any, name: str = "resolution", *, where: str = "",
               error: type[Exception] = ValueError) -> tuple[int, int]:
    """Two positive integers (width, height) in pixels; integral floats (``640.0``) are accepted."""
    try:
        w, h = (number(v, name, whole=True, positive=True) for v in tuple(value))
    except (TypeError, ValueError):  # not iterable, not two values, or not positive integers
        raise fail(where, name, "two positive integers (width, height) in pixels", value, error=error) from None
    return w, h


def known_keys(table: Mapping, known: Sequence[str], *, where: str, error: type[Exception] = ValueError) -> None:
    """Refuse keys of ``table`` that are not in ``known``: ``"{where}.{key}: unknown field; known
    fields: …"`` (no ``.`` is added when ``where`` ends in a space or a dot)."""
    unknown = [k for k in table if k not in known]
    if unknown:
        sep = "" if where.endswith((" ", ".")) else "."
        raise error(f"{where}{sep}{unknown[0]}: unknown field; known fields: {', '.join(known)}")
