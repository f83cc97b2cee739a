"""Robots from files: a small TOML format (YAML too when PyYAML is installed), read by :func:`load_robot`.

One top-level table (``name``, ``angles``, ``lengths``, ``base``, ``gravity``, ``qhome``) and one
``[[link]]`` table per joint, base to tip (DH constants, limits, mass, COM, inertia, motor terms).
Every field, its unit and default, and examples: docs/formats.md (``assets/examples/arm3.toml``).
Every error is a :class:`RobotFileError` (a ``ValueError``) naming the file and the field, e.g.
``my_arm.toml: link[2].alpha: must be a number, got 'ninety'``. Task files are read by
:mod:`mjmanip.design.task_file` with the same field readers.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..util.checks import choice, fail, flag, known_keys, number
from .dh import DHRobot, Link

__all__ = ["RobotFileError", "load_mapping", "robot_from_mapping", "load_robot", "robot_to_toml",
           "ROBOT_FIELDS", "LINK_FIELDS", "field_number", "field_vector", "field_choice", "check_fields",
           "field_base"]

#: Top-level fields of a robot file.
ROBOT_FIELDS = ("name", "angles", "lengths", "base", "gravity", "qhome", "link")
#: Fields of a ``[[link]]`` table.
LINK_FIELDS = ("type", "d", "a", "alpha", "offset", "theta", "flip", "qlim", "mass", "com", "inertia",
               "armature", "damping", "frictionloss", "gear", "ctrlrange", "name")
_TYPES = {"r": "revolute", "revolute": "revolute", "p": "prismatic", "prismatic": "prismatic"}


class RobotFileError(ValueError):
    """A robot or task file that cannot be used; the message names the file and the field."""


def load_mapping(path: str | os.PathLike) -> dict:
    """Read a TOML (``.toml``) or YAML (``.yaml``/``.yml``, needs PyYAML) file into a dict.

    Raises
    ------
    RobotFileError : missing file, unknown extension, syntax error (with the parser's position),
        or YAML without PyYAML.
    """
    p = Path(path)
    if not p.is_file():
        raise RobotFileError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".toml":
        import tomllib

        raw = p.read_bytes()
        try:
            text = raw.decode()
        except UnicodeDecodeError as exc:
            raise RobotFileError(f"{p}: not valid TOML: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise RobotFileError(f"{p}: not valid TOML: {_toml_error(text, str(exc))}") from None
    if suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise RobotFileError(f"{p}: reading YAML needs PyYAML (pip install pyyaml), which is not installed; "
                                 "use the TOML format instead") from None
        try:
            doc = yaml.safe_load(p.read_text())
        except yaml.YAMLError as exc:
            raise RobotFileError(f"{p}: not valid YAML: {exc}") from None
        if not isinstance(doc, dict):
            raise RobotFileError(f"{p}: the document must be a mapping of fields, got {type(doc).__name__}")
        return doc
    raise RobotFileError(f"{p}: unknown file type {suffix!r}; use .toml (or .yaml/.yml with PyYAML)")


def _toml_error(text: str, msg: str) -> str:
    """tomllib's message, with the line of the mistake where tomllib names a later one.

    Only "Unclosed array" is reported late: tomllib skips the blank lines and comments after an
    array's last value and reports the next thing it reads (``q = [0, 1`` then ``[[link]]`` is
    "at line 3"). The mistake, a missing ``,`` or ``]``, is after that last value: on the last line
    before that position that is neither blank nor a comment. A comment-like line holding a triple
    quote could be the end of a multi-line string value; then tomllib's message is left as it is.
    """
    m = re.fullmatch(r"Unclosed array \(at (?:line (\d+), column (\d+)|end of document)\)", msg)
    if not m:
        return msg
    src = text.replace("\r\n", "\n")  # as tomllib.loads counts
    if m.group(1) is None:
        pos, at = len(src), "the end of the document"
    else:
        starts = [0] + [i + 1 for i, c in enumerate(src) if c == "\n"]
        pos, at = starts[int(m.group(1)) - 1] + int(m.group(2)) - 1, f"line {m.group(1)}, column {m.group(2)}"
    lines = src[:pos].split("\n")
    if lines[-1].strip():  # the last value is on the line tomllib names
        return msg
    for k in range(len(lines) - 2, -1, -1):
        s = lines[k].strip()
        if not s:
            continue
        if s.startswith("#"):
            if '"""' in s or "'''" in s:
                return msg
            continue
        return f"Unclosed array at line {k + 1}: ',' or ']' missing after its last value (tomllib noticed at {at})"
    return msg


def _plain(v: Any) -> str:
    """A number as the file wrote it (``200``, ``0.5``), not numpy's ``np.float64(0.5)``."""
    return repr(v.item() if isinstance(v, np.generic) else v)


def _valid_name(name: Any) -> bool:
    return isinstance(name, str) and bool(name) and all(c.isalnum() or c in "_-" for c in name)


# --------------------------------------------------------------------------------------------
# field readers: the checks of mjmanip.util.checks, with ``where`` the file and field path
# --------------------------------------------------------------------------------------------
def field_number(where: str, value: Any) -> float:
    """A finite number (``"{where}: must be a number, got 'ninety'"``; ``"…: must be finite, got inf"``)."""
    v = number(value, "", where=where, finite=False, error=RobotFileError)
    if not math.isfinite(v):
        raise fail(where, "", "finite", value, error=RobotFileError)
    return v


def field_vector(where: str, value: Any, n: int | tuple[int, ...]) -> np.ndarray:
    """A list of ``n`` numbers (any of the lengths when ``n`` is a tuple); an entry's error names it,
    ``"{where}[2]: must be a number, …"``."""
    sizes = (n,) if isinstance(n, int) else n
    if not isinstance(value, (list, tuple)) or len(value) not in sizes:
        raise fail(where, "", f"a list of {' or '.join(str(s) for s in sizes)} numbers", value, error=RobotFileError)
    return np.array([field_number(f"{where}[{i}]", v) for i, v in enumerate(value)])


def field_choice(where: str, value: Any, allowed: tuple[str, ...]) -> str:
    """One of ``allowed`` (lower-case strings), case-insensitively; returned lower-cased."""
    return choice(value, "", allowed, where=where, ignore_case=True, error=RobotFileError)


def check_fields(where: str, table: Mapping, known: tuple[str, ...]) -> None:
    """Refuse unknown keys (``where`` ends in ``": "`` or ``"."``: ``"{where}{key}: unknown field; …"``)."""
    known_keys(table, known, where=where, error=RobotFileError)


def field_base(where: str, value: Any) -> np.ndarray:
    """A base position (3 numbers) as a 4x4 transform, or a 4x4 matrix given as 4 rows of 4."""
    if isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
        rows = [field_vector(f"{where}[{i}]", r, 4) for i, r in enumerate(value)]
        if len(rows) != 4:
            raise fail(where, "", "a 4x4 matrix (4 rows of 4 numbers)", value, error=RobotFileError)
        return np.array(rows)
    T = np.eye(4)
    T[:3, 3] = field_vector(where, value, 3)
    return T


def _link(row, w: str, ka: float, kl: float) -> Link:
    """One ``[[link]]`` table as a :class:`Link` (``w`` names it in errors; ``ka``, ``kl``: the file's
    angle and length units in rad and m)."""
    if not isinstance(row, Mapping):
        raise RobotFileError(f"{w}: must be a table of fields, got {row!r}")
    check_fields(f"{w}.", row, LINK_FIELDS)
    if "type" not in row:
        raise RobotFileError(f"{w}.type: missing; give \"R\" (revolute) or \"P\" (prismatic)")
    kind = _TYPES[field_choice(f"{w}.type", row["type"], tuple(_TYPES))]
    rev = kind == "revolute"
    var = "theta" if rev else "d"  # the joint variable's DH parameter: no constant value
    if var in row and field_number(f"{w}.{var}", row[var]) != 0.0:
        raise RobotFileError(f"{w}.{var}: must be 0 on a {kind} joint (its {'θ' if rev else 'd'} is the joint "
                             f"variable q), got {_plain(row[var])}; use offset for a constant added to q")
    kw: dict[str, Any] = {}
    for key, scale in (("d", kl), ("a", kl), ("alpha", ka), ("offset", ka if rev else kl),
                       ("theta", ka), ("mass", 1.0), ("armature", 1.0), ("damping", 1.0),
                       ("frictionloss", 1.0), ("gear", 1.0)):
        if key in row:
            kw[key] = field_number(f"{w}.{key}", row[key]) * scale
    if "flip" in row:
        kw["flip"] = flag(row["flip"], "", where=f"{w}.flip", error=RobotFileError)
    if "qlim" in row:
        lim = field_vector(f"{w}.qlim", row["qlim"], 2) * (ka if rev else kl)
        if lim[0] >= lim[1]:
            raise RobotFileError(f"{w}.qlim: lower must be < upper, got {row['qlim']!r}"
                                 + (" (equal limits would make a fixed joint; every [[link]] is a moving joint)"
                                    if lim[0] == lim[1] else ""))
        kw["qlim"] = tuple(lim)
    if "ctrlrange" in row:
        cr = field_vector(f"{w}.ctrlrange", row["ctrlrange"], 2)
        if cr[0] >= cr[1]:
            raise RobotFileError(f"{w}.ctrlrange: lower must be < upper, got {row['ctrlrange']!r}")
        kw["ctrlrange"] = tuple(cr)
    if "com" in row:
        kw["com"] = field_vector(f"{w}.com", row["com"], 3) * kl
    if "inertia" in row:  # kg·(length unit)²
        val = row["inertia"]
        if isinstance(val, list) and val and isinstance(val[0], list):
            kw["inertia"] = np.array([field_vector(f"{w}.inertia[{r}]", v, 3) for r, v in enumerate(val)]) * kl ** 2
        else:
            kw["inertia"] = field_vector(f"{w}.inertia", val, 6) * kl ** 2
    if "name" in row:
        if not isinstance(row["name"], str) or not row["name"]:
            raise RobotFileError(f"{w}.name: must be a non-empty string, got {row['name']!r}")
        kw["name"] = row["name"]
    for key in ("mass", "armature", "damping", "frictionloss"):
        if key in kw and kw[key] < 0:
            raise fail(f"{w}.{key}", "", ">= 0", row[key], error=RobotFileError)
    try:
        return Link(kind, **kw)
    except (TypeError, ValueError) as exc:
        # Link's own checks (inertia not physical, gear 0, ...)
        msg = str(exc).split(": ", 1)[-1].replace(" (pass repair_inertia=True to repair it explicitly)", "")
        head = re.match(r"(\w+)(?:: | (?=must |is |breaks ))(.*)", msg)  # "inertia is not symmetric", ...
        if head and head[1] in LINK_FIELDS:
            raise RobotFileError(f"{w}.{head[1]}: {head[2]}") from None
        raise RobotFileError(f"{w}: {msg}") from None


def robot_from_mapping(doc: Mapping, *, source: str = "robot") -> DHRobot:
    """Build a :class:`DHRobot` from a parsed robot file (see the module docstring).

    ``source`` prefixes every error message (the file name).
    """
    if not isinstance(doc, Mapping):
        raise RobotFileError(f"{source}: the document must be a mapping of fields, got {type(doc).__name__}")
    check_fields(f"{source}: ", doc, ROBOT_FIELDS)
    ang = field_choice(f"{source}: angles", doc.get("angles", "rad"), ("rad", "deg"))
    lng = field_choice(f"{source}: lengths", doc.get("lengths", "m"), ("m", "mm"))
    ka = math.pi / 180.0 if ang == "deg" else 1.0
    kl = 1e-3 if lng == "mm" else 1.0
    links_doc = doc.get("link")
    if not isinstance(links_doc, list) or not links_doc:
        raise RobotFileError(f"{source}: link: needs at least one [[link]] table (one per joint), got {links_doc!r}")
    links = [_link(row, f"{source}: link[{i}]", ka, kl) for i, row in enumerate(links_doc, start=1)]
    kw = {}
    if "name" in doc:
        if not _valid_name(doc["name"]):
            raise RobotFileError(f"{source}: name: must be a non-empty string of letters, digits, '_' or '-', "
                                 f"got {doc['name']!r}")
        kw["name"] = doc["name"]
    elif source != "robot":  # the file's stem, made a valid name: "arm v1.2.toml" is arm_v1_2
        kw["name"] = "".join(c if c.isalnum() or c in "_-" else "_" for c in Path(source).stem) or "robot"
    if "base" in doc:
        base = field_base(f"{source}: base", doc["base"])
        base[:3, 3] *= kl  # the position (or the matrix's translation) is a length; the rotation is not
        kw["base"] = base
    if "gravity" in doc:
        kw["gravity"] = field_vector(f"{source}: gravity", doc["gravity"], 3)
    if "qhome" in doc:
        qh = field_vector(f"{source}: qhome", doc["qhome"], len(links))
        kw["qhome"] = [v * (ka if l.is_revolute else kl) for v, l in zip(qh, links)]
        for i, (v, l) in enumerate(zip(kw["qhome"], links)):
            if l.qlim is not None and not l.qlim[0] <= v <= l.qlim[1]:
                lo, hi = links_doc[i]["qlim"]
                raise RobotFileError(f"{source}: qhome[{i}]: must be within link[{i + 1}].qlim = "
                                     f"[{_plain(lo)}, {_plain(hi)}] {ang if l.is_revolute else lng}, "
                                     f"got {_plain(doc['qhome'][i])}")
    try:
        return DHRobot(links, source=source, **kw)
    except (TypeError, ValueError) as exc:
        msg = str(exc).replace("DHRobot: ", "")
        head = re.match(r"(name|base|gravity|qhome) (must .*)", msg)
        raise RobotFileError(f"{source}: {head[1] + ': ' + head[2] if head else msg}") from None


def load_robot(path: str | os.PathLike) -> DHRobot:
    """Read a robot file (TOML; YAML with PyYAML). Raises :class:`RobotFileError`."""
    return robot_from_mapping(load_mapping(path), source=str(path))


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in np.asarray(v).tolist()) + "]"
    return repr(float(v))


def robot_to_toml(robot: DHRobot) -> str:
    """The robot as a robot file (radians and metres; exact round trip through :func:`load_robot`)."""
    lines = [f"# {robot.name}: {robot.kinds}, written by mjmanip.model.robot_file.robot_to_toml",
             f"name = {_toml_value(robot.name)}", 'angles = "rad"', 'lengths = "m"']
    if not np.allclose(robot.base, np.eye(4)):
        lines.append(f"base = {_toml_value(robot.base)}")
    lines.append(f"gravity = {_toml_value(robot.gravity)}")
    lines.append(f"qhome = {_toml_value(robot.qhome)}")
    for i, l in enumerate(robot.links):
        I = np.asarray(l.inertia)
        lines += ["", "[[link]]", f'type = "{"R" if l.is_revolute else "P"}"']
        if not l.is_revolute:
            lines.append(f"theta = {_toml_value(l.theta)}")
        else:
            lines.append(f"d = {_toml_value(l.d)}")
        lines += [f"a = {_toml_value(l.a)}", f"alpha = {_toml_value(l.alpha)}", f"offset = {_toml_value(l.offset)}"]
        if l.flip:
            lines.append("flip = true")
        if l.qlim is not None:
            lines.append(f"qlim = {_toml_value(l.qlim)}")
        lines += [f"mass = {_toml_value(l.mass)}", f"com = {_toml_value(l.com)}",
                  f"inertia = {_toml_value([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}"]
        for key in ("armature", "damping", "frictionloss"):
            if getattr(l, key):
                lines.append(f"{key} = {_toml_value(getattr(l, key))}")
        if l.gear != 1.0:
            lines.append(f"gear = {_toml_value(l.gear)}")
        if l.ctrlrange is not None:
            lines.append(f"ctrlrange = {_toml_value(l.ctrlrange)}")
        if l.name:
            lines.append(f"name = {_toml_value(l.name)}")
    return "\n".join(lines) + "\n"
