"""Task files: waypoints — positions ``[x, y, z]`` or poses ``[x, y, z, μ, β, γ]`` — and, optionally,
what EvoNorm designs for them (``[design]``), read by :func:`load_task` (the named tasks
``weld-line`` and ``tube-weld`` too).

Every field, its unit and default, and examples: docs/formats.md (``assets/examples/position_task.toml``,
``assets/examples/pose_task.toml``). Every error is a :class:`~mjmanip.model.robot_file.RobotFileError`
(a ``ValueError``) naming the file and the field.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from ..model import robots, tasks
from ..model.dh import DHRobot, Link
from ..model.robot_file import (RobotFileError, check_fields, field_base, field_choice, field_number, field_vector,
                                load_mapping, load_robot)
from ..util.checks import fail
from .space import DesignSpace

__all__ = ["TASK_FIELDS", "DESIGN_FIELDS", "DesignSpec", "Task", "load_task", "task_from_mapping"]

#: Top-level fields of a task file.
TASK_FIELDS = ("name", "lengths", "angles", "waypoints", "design")
#: Fields of its ``[design]`` table.
DESIGN_FIELDS = ("seed", "robot_file", "joints", "base", "prismatic_range", "fitness", "bounds", "pin")
_FITNESS = ("weighted", "discriminant")
#: A waypoint's values, for either kind of task.
_POSITION, _POSE = "[x, y, z]", "[x, y, z, μ, β, γ]"


def _space(where: str, template: DHRobot, free: dict, pin: dict, **kw) -> DesignSpace:
    """The design space, its errors under the field they are about (``design.pin`` for a pin)."""
    try:
        return DesignSpace(template, free, pin=pin, **kw)
    except ValueError as exc:
        msg = str(exc)
        head = re.match(r"(free|pin)(?:: |\[(.*?)\]:? )(.*)", msg)  # "pin: pattern 'x' matches ...", "free['m?']: ..."
        if not head:
            raise RobotFileError(f"{where}.bounds: {msg}") from None
        table = "bounds" if head[1] == "free" else "pin"
        key = "." + head[2].strip("'") if head[2] else ""
        raise RobotFileError(f"{where}.{table}{key}: {head[3]}") from None


@dataclass(frozen=True)
class DesignSpec:
    """What EvoNorm designs: a template robot (its joint types are kept), the free parameters'
    bounds (:class:`mjmanip.design.DesignSpace` patterns) and pins, and the fitness."""

    template: DHRobot
    free: dict = field(default_factory=dict)
    pin: dict = field(default_factory=dict)
    fitness: str = "weighted"
    label: str = ""


@dataclass(frozen=True)
class Task:
    """Waypoints in metres and radians: ``(P, 3)`` positions or ``(P, 6)`` poses (x, y, z, μ, β, γ).

    ``design`` is the file's ``[design]`` table, or None (use the default for the task kind).
    """

    name: str
    waypoints: np.ndarray
    source: str = "builtin"
    design: DesignSpec | None = None

    @property
    def kind(self) -> str:
        """``"position"`` or ``"pose"``."""
        return "position" if self.waypoints.shape[1] == 3 else "pose"


def _design_spec(where: str, doc: Mapping, base_dir: Path) -> DesignSpec:
    check_fields(f"{where}.", doc, DESIGN_FIELDS)
    given = [k for k in ("seed", "robot_file", "joints") if k in doc]
    if len(given) != 1:
        raise RobotFileError(f"{where}: give exactly one of seed, robot_file or joints, got "
                             f"{', '.join(given) if given else 'none'}")
    bounds = doc.get("bounds", {})
    if not isinstance(bounds, Mapping):
        raise RobotFileError(f"{where}.bounds: must be a table of pattern = [lower, upper], got {bounds!r}")
    free = {}
    for pat, b in bounds.items():
        lo, hi = field_vector(f"{where}.bounds.{pat}", b, 2)
        if not lo < hi:
            raise RobotFileError(f"{where}.bounds.{pat}: lower must be < upper, got {b!r}")
        free[pat] = (lo, hi)
    pin = doc.get("pin", {})
    if not isinstance(pin, Mapping):
        raise RobotFileError(f"{where}.pin: must be a table of name = value, got {pin!r}")
    pin = {k: field_number(f"{where}.pin.{k}", v) for k, v in pin.items()}
    fitness = field_choice(f"{where}.fitness", doc.get("fitness", "weighted"), _FITNESS)
    if "seed" in doc:
        name = doc["seed"]
        if not isinstance(name, str) or name not in robots.ROBOTS:
            raise RobotFileError(f"{where}.seed: must be one of {', '.join(sorted(robots.ROBOTS))}, got {name!r}")
        template, label = robots.get(name), name
    elif "robot_file" in doc:
        if not isinstance(doc["robot_file"], str):
            raise RobotFileError(f"{where}.robot_file: must be a path string, got {doc['robot_file']!r}")
        path = Path(doc["robot_file"])
        path = path if path.is_absolute() else base_dir / path
        if not path.is_file():
            raise RobotFileError(f"{where}.robot_file: no such file {str(path)!r} (a relative path is read from "
                                 "the task file's folder)")
        try:
            template = load_robot(path)
        except RobotFileError as exc:  # the robot file's own error, naming that file and its field
            raise RobotFileError(f"{where}.robot_file: {exc}") from None
        label = template.name
    else:
        joints = doc["joints"]
        if not isinstance(joints, str) or not joints or set(joints.upper()) - {"R", "P"}:
            raise RobotFileError(f"{where}.joints: must be a string of R and P (e.g. \"RRP\"), got {joints!r}")
        if not free:
            raise RobotFileError(f"{where}.bounds: required with joints (the template sits at their middle)")
        base = field_base(f"{where}.base", doc.get("base", [0.0, 0.0, 0.0]))
        pr = field_vector(f"{where}.prismatic_range", doc.get("prismatic_range", [0.0, 1.0]), 2)
        if not pr[0] < pr[1]:
            raise RobotFileError(f"{where}.prismatic_range: lower must be < upper, got {pr.tolist()}")
        links = [Link("revolute", mass=1.0) if c == "R" else Link("prismatic", qlim=tuple(pr), mass=1.0)
                 for c in joints.upper()]
        raw = DHRobot(links, base=base, name="template", qhome=[0.0 if c == "R" else pr[0] for c in joints.upper()])
        space = _space(where, raw, free, pin, name="template")
        template = space.decode(space.bounds.mean(axis=1), name=f"{joints.upper()}_template")
        label = f"{joints.upper()} template"
    if not free:  # [design] is what EvoNorm designs: `mjmanip design` and `pipeline` need a free parameter
        raise RobotFileError(f"{where}.bounds: required: nothing is free to design; add a [design.bounds] table "
                             "of pattern = [lower, upper] in m, rad and kg (e.g. \"a?\" = [0.2, 1.0])")
    # check the patterns against the template now, so the error names the table
    if _space(where, template, free, pin).dim == 0:
        raise RobotFileError(f"{where}.pin: pins every parameter that design.bounds frees "
                             f"({', '.join(free)}); nothing is left free to design")
    return DesignSpec(template, free, pin, fitness, label)


def task_from_mapping(doc: Mapping, *, source: str = "task", base_dir: str | os.PathLike = ".") -> Task:
    """Build a :class:`Task` from a parsed task file (see the module docstring)."""
    if not isinstance(doc, Mapping):
        raise RobotFileError(f"{source}: the document must be a mapping of fields, got {type(doc).__name__}")
    check_fields(f"{source}: ", doc, TASK_FIELDS)
    ang = field_choice(f"{source}: angles", doc.get("angles", "rad"), ("rad", "deg"))
    lng = field_choice(f"{source}: lengths", doc.get("lengths", "m"), ("m", "mm"))
    wps = doc.get("waypoints")
    if not isinstance(wps, list) or len(wps) < 2:
        raise RobotFileError(f"{source}: waypoints: needs a list of at least 2 waypoints, each {_POSITION} or "
                             f"{_POSE}, got {wps!r}")
    if not isinstance(wps[0], (list, tuple)) or len(wps[0]) not in (3, 6):  # the first sets the kind
        raise fail(f"{source}: waypoints[0]", "", f"a list of 3 numbers {_POSITION} (a position task) or 6 "
                   f"{_POSE} (a pose task; μ, β, γ: roll, pitch, yaw)", wps[0], error=RobotFileError)
    width = len(wps[0])
    for i, w in enumerate(wps[1:], start=1):
        if not isinstance(w, (list, tuple)) or len(w) != width:
            names = _POSE if width == 6 else _POSITION
            raise fail(f"{source}: waypoints[{i}]", "", f"a list of {width} numbers {names}, as long as waypoints[0] "
                       "(the first waypoint sets the task's kind)", w, error=RobotFileError)
    W = np.array([field_vector(f"{source}: waypoints[{i}]", w, width) for i, w in enumerate(wps)])
    W[:, :3] *= 1e-3 if lng == "mm" else 1.0
    if width == 6 and ang == "deg":
        W[:, 3:] = np.deg2rad(W[:, 3:])
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{source}: name: must be a non-empty string, got {name!r}")
    design = None
    if "design" in doc:
        if not isinstance(doc["design"], Mapping):
            raise RobotFileError(f"{source}: design: must be a table, got {doc['design']!r}")
        design = _design_spec(f"{source}: design", doc["design"], Path(base_dir))
    W.setflags(write=False)
    return Task(name, W, source, design)


def load_task(spec: str | os.PathLike) -> Task:
    """A task by name (``weld-line``, ``tube-weld`` — [D] Tables 4.2.1, 4.4.22) or from a task file.

    Raises
    ------
    RobotFileError : unknown name (and no such file), or a bad file (the message names the field).
    """
    if isinstance(spec, str) and spec in tasks.TASKS:
        return Task(spec, tasks.get(spec))
    p = Path(spec)
    if not p.is_file():
        raise RobotFileError(f"{spec}: not a task name ({', '.join(tasks.TASKS)}) and no such file")
    return task_from_mapping(load_mapping(p), source=str(p), base_dir=p.parent)
