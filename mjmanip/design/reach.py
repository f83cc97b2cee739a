"""When a robot reaches a waypoint — one tolerance for the design fitness, the design reports and
the pipeline's reach check (docs/design.md, "Reaching a waypoint")."""
from __future__ import annotations

import numpy as np

__all__ = ["REACH_TOLERANCE_M", "REACH_TOLERANCE_RAD", "reached"]

#: A waypoint is reached when the tool point's IK solution is within this of it, m: 0.1 mm, about
#: 0.3 px in the thesis cameras (2-3 px/mm) — a twentieth of the servo's 5 px waypoint band, so a
#: miss the servo could see is never "reached", and one it cannot see is never refused.
REACH_TOLERANCE_M = 1e-4
#: ... and, for a pose waypoint, the tool orientation within this, rad (0.057°: 1/35 of the pose
#: servo's 2° tolerance).
REACH_TOLERANCE_RAD = 1e-3


def reached(position_error, orientation_error=None) -> np.ndarray:
    """Per waypoint, whether the errors (m; rad for pose waypoints, else None) are within the reach
    tolerances (NaN or inf: not reached)."""
    ok = np.asarray(position_error, float) <= REACH_TOLERANCE_M
    if orientation_error is not None:
        ok = ok & (np.asarray(orientation_error, float) <= REACH_TOLERANCE_RAD)
    return ok
