"""Kinematics of the tool's markers: their stacked positions and Jacobian, from the end-effector
site's (:class:`~mjmanip.kinematics.site.SiteKinematics`).

Marker j sits at offset ``o_j`` in the tool frame: ``p_j = p + R o_j`` and
``J_j = J_v − [R o_j]× J_ω`` (the velocity of a point fixed to the tool). Stacked over the k
markers: ``P(q)`` (3k,) and ``J(q)`` (3k, n) — what a law on several markers' image points needs
(:func:`mjmanip.control.laws.marker_law`).
"""
from __future__ import annotations

import numpy as np

from ..model.dh import DHRobot
from ..model.markers import ToolMarkers
from .site import SiteKinematics

__all__ = ["MarkerKinematics"]


class MarkerKinematics:
    """The stacked marker points and their Jacobian for one robot (module docstring).

    Parameters
    ----------
    robot : a :class:`DHRobot` or its :class:`SiteKinematics` (the law's own model of the robot).
    markers : the tool's markers (their offsets in the ``ee`` site frame).
    """

    def __init__(self, robot: "DHRobot | SiteKinematics", markers: ToolMarkers) -> None:
        if not isinstance(markers, ToolMarkers):
            raise ValueError(f"MarkerKinematics: markers must be a mjmanip ToolMarkers, got {type(markers).__name__}")
        self.site = robot if isinstance(robot, SiteKinematics) else SiteKinematics(robot)
        self.robot = self.site.robot
        self.markers = markers
        self.n = self.site.n
        self.k = markers.k
        self._off = markers.offsets

    def points(self, q) -> np.ndarray:
        """The marker centres, stacked (3k,), m."""
        p, R = self.site.position(q), self.site.rotation(q)
        return (p + self._off @ R.T).ravel()

    def jacobian(self, q) -> np.ndarray:
        """∂P/∂q (3k, n): per marker ``J_v − [R o_j]× J_ω``."""
        J = self.site.jacobian(q)
        Jv, Jw = J[:3], J[3:]
        R = self.site.rotation(q)
        r = self._off @ R.T  # (k, 3) world offsets
        out = np.empty((3 * self.k, self.n))
        for j in range(self.k):
            rx, ry, rz = r[j]
            # [r]× Jw, written out (three rows)
            out[3 * j] = Jv[0] - (ry * Jw[2] - rz * Jw[1])
            out[3 * j + 1] = Jv[1] - (rz * Jw[0] - rx * Jw[2])
            out[3 * j + 2] = Jv[2] - (rx * Jw[1] - ry * Jw[0])
        return out
