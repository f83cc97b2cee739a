"""Robots as data: DH chains, their MuJoCo models, the theses' robots and tasks, robot files.

* :mod:`~mjmanip.model.dh` — :class:`Link`, :class:`DHRobot` (standard DH, closed-form FK and J);
* :mod:`~mjmanip.model.layout` — the body layout of a chain's MuJoCo model (one rule);
* :mod:`~mjmanip.model.mjcf` — DH robot → MJCF, in MuJoCo Menagerie's style;
* :mod:`~mjmanip.model.robots`, :mod:`~mjmanip.model.crs_a465` — the theses' robots;
  :func:`robots.resolve` turns a name, a file or a robot into a :class:`DHRobot`;
* :mod:`~mjmanip.model.robot_file` — robot files (TOML; YAML with PyYAML);
* :mod:`~mjmanip.model.tasks` — the design thesis' tasks;
* :mod:`~mjmanip.model.transforms` — rigid-transform helpers.
"""
from . import robots, tasks
from .dh import DHRobot, Link

__all__ = ["DHRobot", "Link", "robots", "tasks"]
