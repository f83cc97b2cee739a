"""The design thesis' tasks, in metres and radians [D ch. 4].

Each task is an array of waypoints: ``(k, 3)`` positions for position tasks, ``(k, 6)``
positions + RPY (μ about x, β about y, γ about z; [D] p. 11) for pose tasks.
"""
from __future__ import annotations

import numpy as np

__all__ = ["WELD_LINE", "TUBE_WELD", "TASKS", "get"]

#: Task A, weld line on a plate, positions only (orientation free), m [D Table 4.2.1].
WELD_LINE = np.array([(3.0, 1.0, 2.0), (2.5, 1.5, 2.0), (2.0, 2.0, 2.0), (1.5, 2.5, 2.0), (1.0, 3.0, 2.0)])
WELD_LINE.setflags(write=False)

_TUBE_MM_DEG = np.array([(600.00, 0, 302.50, 0, 89, 0), (598.23, 0, 301.76, 0, 45, 0), (597.50, 0, 300.00, 0, 0, 0),
                         (598.23, 0, 298.23, 0, -45, 0), (600.00, 0, 297.50, 0, -89, 0)], float)
#: Task B, weld around a tube, full poses (x, y, z m; μ, β, γ rad) [D Table 4.4.22].
TUBE_WELD = np.column_stack([_TUBE_MM_DEG[:, :3] / 1000.0, np.deg2rad(_TUBE_MM_DEG[:, 3:])])
TUBE_WELD.setflags(write=False)

TASKS = {"weld-line": WELD_LINE, "tube-weld": TUBE_WELD}


def get(name: str) -> np.ndarray:
    """A task's waypoints by name (``weld-line`` or ``tube-weld``)."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; available: {', '.join(TASKS)}") from None
