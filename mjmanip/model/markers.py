"""The markers a tool carries for the cameras: one (the thesis' point) or several, so that two
cameras see the tool's orientation as well as its position.

A :class:`ToolMarkers` is k emissive spheres fixed in the tool frame (the ``ee`` site), each in its
own pure colour (segmented apart, :mod:`mjmanip.vision.segmentation`);
:func:`mjmanip.model.mjcf.to_mjcf` writes them as geoms ``ee_marker``, ``ee_marker_1``, … of the last
link's body. :meth:`ToolMarkers.single` is the thesis' marker at the tool point;
:meth:`ToolMarkers.triad` three markers whose image points in two cameras fix the tool's pose.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MARKER_COLOURS", "TRIAD_SPREAD", "ToolMarkers", "marker_geom_names"]

#: The pure colours markers may have, in order: no material of the scene (greys, the bluish joint
#: colour) gets a segmentation weight above the threshold in them. Cyan and blue are left out: the
#: joint material (0.22, 0.3, 0.45), lit, comes close to cyan's weight threshold.
MARKER_COLOURS = ((1.0, 0.0, 1.0, 1.0), (1.0, 1.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0), (1.0, 0.0, 0.0, 1.0))
#: Distance of the triad's offset markers from the centre one, in marker radii.
TRIAD_SPREAD = 6.0
_COLOUR_NAMES = {(1.0, 0.0, 1.0): "magenta", (1.0, 1.0, 0.0): "yellow", (0.0, 1.0, 0.0): "green",
                 (1.0, 0.0, 0.0): "red"}


def marker_geom_names(k: int) -> tuple[str, ...]:
    """The geom names of a k-marker tool: ``ee_marker`` (the thesis' marker), ``ee_marker_1``, …"""
    return ("ee_marker",) + tuple(f"ee_marker_{j}" for j in range(1, k))


@dataclass(frozen=True)
class ToolMarkers:
    """k marker spheres fixed in the tool frame.

    Attributes
    ----------
    offsets : (k, 3) marker centres in the tool (``ee`` site) frame, m; the first is the marker
        whose image point a one-point law follows (the tool point for the built-in layouts).
    radius : sphere radius, m (one for all: the cameras' expected blob areas use it).
    colours : one RGBA per marker, each a distinct colour of :data:`MARKER_COLOURS`.

    Raises
    ------
    ValueError : no markers, more than :data:`MARKER_COLOURS` holds, non-finite offsets, a
        non-positive radius, colours not distinct or not among the allowed ones, or two markers
        closer than two radii (their spheres would overlap).
    """

    offsets: np.ndarray
    radius: float
    colours: tuple

    def __post_init__(self) -> None:
        off = np.array(self.offsets, dtype=float)
        if off.ndim != 2 or off.shape[1] != 3 or not 1 <= len(off) <= len(MARKER_COLOURS):
            raise ValueError(f"ToolMarkers: offsets must be (k, 3) with 1 <= k <= {len(MARKER_COLOURS)} (one "
                             f"distinct colour per marker), got shape {off.shape}")
        if not np.all(np.isfinite(off)):
            raise ValueError(f"ToolMarkers: offsets must be finite (m), got {off.tolist()}")
        r = float(self.radius)
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"ToolMarkers: radius must be a positive length in metres, got {self.radius!r}")
        cols = tuple(tuple(float(v) for v in c) for c in self.colours)
        if len(cols) != len(off) or any(len(c) != 4 for c in cols):
            raise ValueError(f"ToolMarkers: colours must hold one RGBA per marker ({len(off)}), got {self.colours!r}")
        allowed = [c[:3] for c in MARKER_COLOURS]
        bad = [c for c in cols if c[:3] not in allowed]
        if bad or len({c[:3] for c in cols}) != len(cols):
            raise ValueError(f"ToolMarkers: colours must be distinct colours among "
                             f"{', '.join(_COLOUR_NAMES[c] for c in allowed)} (RGB {allowed}), got {list(cols)}")
        if len(off) > 1:
            d = np.linalg.norm(off[:, None] - off[None], axis=2)[np.triu_indices(len(off), 1)]
            if d.min() < 2 * r:
                raise ValueError(f"ToolMarkers: markers must be at least two radii ({2 * r:.4g} m) apart, the "
                                 f"closest pair is {d.min():.4g} m apart")
        off.setflags(write=False)
        object.__setattr__(self, "offsets", off)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "colours", cols)

    # -- layouts -------------------------------------------------------------------------------
    @classmethod
    def single(cls, radius: float = 0.01) -> "ToolMarkers":
        """The thesis' one marker, at the tool point, magenta."""
        return cls(np.zeros((1, 3)), radius, MARKER_COLOURS[:1])

    @classmethod
    def triad(cls, radius: float = 0.01, spread: float | None = None, rotation=None, offset=None) -> "ToolMarkers":
        """Three markers: at the tool point (magenta), at ``spread`` along the tool's x axis (yellow)
        and along its y axis (green); ``spread`` defaults to :data:`TRIAD_SPREAD` radii.
        ``rotation`` (3 × 3, tool ← triad) and ``offset`` (3,, m, tool frame) mount the triad turned
        and moved on the tool — e.g. so that no two markers line up along a camera's line of sight
        and the wrist hides none during a task (:func:`mjmanip.plant.pose.pose_markers`)."""
        a = TRIAD_SPREAD * float(radius) if spread is None else float(spread)
        off = np.array([[0.0, 0.0, 0.0], [a, 0.0, 0.0], [0.0, a, 0.0]])
        if rotation is not None:
            R = np.asarray(rotation, dtype=float)
            if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
                raise ValueError(f"ToolMarkers.triad: rotation must be a proper 3 × 3 rotation matrix, got {R.tolist()}")
            off = off @ R.T
        if offset is not None:
            t = np.asarray(offset, dtype=float)
            if t.shape != (3,) or not np.all(np.isfinite(t)):
                raise ValueError(f"ToolMarkers.triad: offset must be 3 finite coordinates (m), got {offset!r}")
            off = off + t
        return cls(off, radius, MARKER_COLOURS[:3])

    # -- what the rest of the package asks ---------------------------------------------------------
    @property
    def k(self) -> int:
        """Number of markers."""
        return len(self.offsets)

    @property
    def names(self) -> tuple[str, ...]:
        """Their geom names (:func:`marker_geom_names`)."""
        return marker_geom_names(self.k)

    @property
    def colour_names(self) -> tuple[str, ...]:
        return tuple(_COLOUR_NAMES[c[:3]] for c in self.colours)

    @property
    def spread(self) -> float:
        """Largest distance of a marker from the first, m (0 for one marker)."""
        return float(np.linalg.norm(self.offsets - self.offsets[0], axis=1).max())

    @property
    def determines_pose(self) -> bool:
        """Whether the markers fix the tool's orientation: at least three, not on one line."""
        if self.k < 3:
            return False
        d = self.offsets[1:] - self.offsets[0]
        return bool(np.linalg.matrix_rank(d, tol=1e-9 * max(self.spread, 1e-300)) >= 2)

    def world_points(self, position, rotation) -> np.ndarray:
        """(k, 3) marker centres for the tool frame at ``position`` (3,) with ``rotation`` (3, 3)
        (world ← tool); leading batch dimensions of both are kept: (..., k, 3)."""
        p = np.asarray(position, dtype=float)
        R = np.asarray(rotation, dtype=float)
        return p[..., None, :] + np.einsum("...ij,kj->...ki", R, self.offsets)

    def describe(self) -> dict:
        """A JSON-ready description (for reports)."""
        return {"k": self.k, "radius_m": self.radius, "offsets_m": self.offsets.tolist(),
                "colours": list(self.colour_names), "spread_m": self.spread}
