"""The co-design decision vector: a robot's free DH parameters and masses (a
:class:`~mjmanip.design.space.DesignSpace`) followed by the two camera parameters the thesis'
placement rule leaves to the designer.

* ``clearance`` (m) — how far beyond the robot's reach both cameras stand along the rule's axes
  [V §3.2]: camera one along y, camera two along z (the thesis' "a bit more than one metre",
  1.089 m for Table 4.3);
* ``lens_fraction`` — the focal length as a fraction of the longest lens that keeps every waypoint
  (and the marker) inside both images with the pipeline's 10 % margin
  (:func:`mjmanip.plant.setup.fit_rig`): a shorter lens sees the task smaller, so an image
  step is fewer pixels — and a pixel more millimetres.

With ``motors=True`` the motors follow (:class:`~mjmanip.plant.motors.MotorChoice`): ``log2_gear1`` …
``log2_gearN``, each joint's transmission as a log₂ factor on the CRS-motor rule's (−2 … 2: ¼× to
4×, speed against torque on the DC motor's torque–speed line), and ``motor_size``, every motor × the
CRS's (1 … 4; a larger motor adds its mass at its joint).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design.space import DesignSpace
from ..model.dh import DHRobot
from ..plant.motors import GEAR_FACTOR_RANGE, MOTOR_SIZE_RANGE, MotorChoice
from ..util.checks import vector

__all__ = ["CAMERA_PARAMETERS", "CoDesignSpace", "Candidate"]

#: The camera parameters, in decision-vector order after the robot's.
CAMERA_PARAMETERS = ("clearance", "lens_fraction")
#: Their defaults: the thesis rule's clearance and the longest lens (the pipeline's choice).
CAMERA_DEFAULTS = {"clearance": 1.089, "lens_fraction": 1.0}


@dataclass(frozen=True)
class Candidate:
    """One decoded co-design: the robot (without motors: the pipeline's motor rule gives them),
    the keywords of :func:`~mjmanip.plant.setup.fit_rig` for its cameras, and its
    :class:`~mjmanip.plant.motors.MotorChoice` on top of the rule (None: the rule alone)."""

    robot: DHRobot
    cameras: dict
    motors: MotorChoice | None = None


class CoDesignSpace:
    """Robot parameters × camera parameters.

    Parameters
    ----------
    design : the robot's :class:`~mjmanip.design.space.DesignSpace`.
    clearance : (lower, upper) bounds, m, or None to pin it at 1.089 m.
    lens_fraction : (lower, upper) within (0, 1], or None to pin it at 1.
    motors : also the motors (module docstring), or False for the rule's.
    """

    def __init__(self, design: DesignSpace, *, clearance: tuple[float, float] | None = (0.6, 3.0),
                 lens_fraction: tuple[float, float] | None = (0.4, 1.0), motors: bool = False) -> None:
        if not isinstance(design, DesignSpace):
            raise ValueError(f"design must be a mjmanip.design.DesignSpace, got {type(design).__name__}")
        self.design = design
        cams = []
        for name, bnd, lo_min, hi_max in (("clearance", clearance, 0.0, np.inf), ("lens_fraction", lens_fraction, 0.0, 1.0)):
            if bnd is None:
                continue
            lo, hi = vector(bnd, name, 2, where="CoDesignSpace", what="a (lower, upper) pair of finite numbers")
            if not (lo_min < lo < hi <= hi_max):
                raise ValueError(f"CoDesignSpace: {name} bounds must satisfy {lo_min:g} < lower < upper <= {hi_max:g}, "
                                 f"got ({lo:g}, {hi:g})")
            cams.append((name, float(lo), float(hi)))
        if not isinstance(motors, bool):
            raise ValueError(f"CoDesignSpace: motors must be True or False, got {motors!r}")
        n = design.template.n
        self.motor_free = (tuple(f"log2_gear{j + 1}" for j in range(n)) + ("motor_size",)) if motors else ()
        g = np.log2(GEAR_FACTOR_RANGE)
        mot = [list(g)] * n + [list(MOTOR_SIZE_RANGE)] if motors else []
        self.camera_free = tuple(c[0] for c in cams)
        self._extra_bounds = np.array([[c[1], c[2]] for c in cams] + mot).reshape(-1, 2)

    @property
    def names(self) -> tuple[str, ...]:
        return self.design.names + self.camera_free + self.motor_free

    @property
    def dim(self) -> int:
        return self.design.dim + len(self.camera_free) + len(self.motor_free)

    @property
    def bounds(self) -> np.ndarray:
        """(dim, 2) lower and upper bounds."""
        return np.vstack([self.design.bounds.reshape(-1, 2), self._extra_bounds])

    def bound(self, name: str) -> tuple[float, float]:
        """(lower, upper) of the decision variable ``name``."""
        if name not in self.names:
            raise ValueError(f"CoDesignSpace: no variable {name!r}; it has {', '.join(self.names)}")
        lo, hi = self.bounds[self.names.index(name)]
        return float(lo), float(hi)

    @property
    def _extra(self) -> tuple[str, ...]:
        return self.camera_free + self.motor_free

    def check(self, x, name: str = "x") -> np.ndarray:
        """Validate decision vector(s) (dim,) or (k, dim): finite, inside the bounds."""
        X = np.atleast_2d(np.asarray(x, dtype=float)) if np.ndim(x) else np.asarray(x, float)
        if X.ndim != 2 or X.shape[-1] != self.dim:
            raise ValueError(f"{name} must have shape ({self.dim},) or (k, {self.dim}) — {', '.join(self.names)} — "
                             f"got shape {np.shape(x)}")
        self.design.check(X[:, :self.design.dim], name)
        C = X[:, self.design.dim:]
        if not np.all(np.isfinite(C)):
            raise ValueError(f"{name} must be finite (no NaN or inf)")
        bad = (C < self._extra_bounds[:, 0]) | (C > self._extra_bounds[:, 1])
        if np.any(bad):
            j = int(np.flatnonzero(bad.any(axis=0))[0])
            raise ValueError(f"{name}: parameter {self._extra[j]} = {C[bad[:, j], j][0]:.6g} is outside "
                             f"its bounds [{self._extra_bounds[j, 0]:.6g}, {self._extra_bounds[j, 1]:.6g}]")
        return X[0] if np.ndim(x) == 1 else X

    def decode(self, x, name: str | None = None) -> Candidate:
        """The robot, camera keywords and motor choice of one decision vector."""
        x = np.asarray(self.check(x), float)
        robot = self.design.decode(x[:self.design.dim], name=name)
        cams = dict(CAMERA_DEFAULTS)
        extra = x[self.design.dim:]
        cams.update({k: float(v) for k, v in zip(self.camera_free, extra)})
        motors = None
        if self.motor_free:
            m = extra[len(self.camera_free):]
            motors = MotorChoice(tuple((2.0 ** m[:-1]).tolist()), float(m[-1]))
        return Candidate(robot, cams, motors)

    def encode(self, robot: DHRobot, cameras: dict | None = None, *, motors: MotorChoice | None = None,
               clip: bool = True) -> np.ndarray:
        """Decision vector of a robot (clipped into the bounds by default), camera keywords
        (default: the placement rule's clearance and the longest lens, clipped too) and motors
        (default: the rule's, γ = σ = 1; per-joint motor sizes give their mean, the space's one size)."""
        xr = self.design.encode(robot, clip=clip, strict=False)
        cams = dict(CAMERA_DEFAULTS)
        cams.update(cameras or {})
        xc = [cams[k] for k in self.camera_free]
        if self.motor_free:
            gamma, sigma = (motors or MotorChoice()).per_joint(robot.n)
            xc += np.log2(gamma).tolist() + [float(np.mean(sigma))]
        xc = np.array(xc, float)
        if clip:
            xc = np.clip(xc, self._extra_bounds[:, 0], self._extra_bounds[:, 1])
        return np.concatenate([xr, xc])
