"""The one home of the end-effector site's kinematics on MuJoCo (``mj_kinematics``, ``mj_comPos``,
``mj_jacSite``, ``mj_crb`` + ``mj_fullM``): the IK solvers, the performance indices, the design
evaluator, the controllers' Jacobians and the policies all take it from here.

* :class:`SiteKinematics` — one compiled model of a robot and its ``MjData``: the site position,
  rotation, geometric Jacobian ``[v; ω]`` and the joint-space inertia at a configuration.
* :func:`site_kinematics` — the same over a batch of configurations, into caller buffers.
* :func:`jacobian_from_cdof` — the site Jacobian from MuJoCo's ``cdof`` with ``mj_jac``'s
  arithmetic, for models holding several robots (:class:`mjmanip.design.editor.SlotModel`).
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..model.dh import DHRobot
from ..util.compat import full_inertia

__all__ = ["serial_site_model", "site_kinematics", "jacobian_from_cdof", "SiteKinematics"]


def serial_site_model(robot: "DHRobot | mujoco.MjModel", site: str = "ee"
                      ) -> tuple["DHRobot | None", mujoco.MjModel, int]:
    """(robot or None, compiled model, site id) for a :class:`DHRobot` (compiled here) or an
    already compiled serial-chain model (hinge and slide joints only).

    Raises
    ------
    ValueError : not a DHRobot/MjModel, joints other than hinge/slide, or no such site.
    """
    if isinstance(robot, DHRobot):
        dh, model = robot, robot.to_model()
    elif isinstance(robot, mujoco.MjModel):
        dh, model = None, robot
    else:
        raise ValueError(f"robot must be a mjmanip.DHRobot or a mujoco.MjModel, got {type(robot).__name__}")
    types = set(int(t) for t in model.jnt_type)
    if model.nq != model.nv or not types <= {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}:
        raise ValueError("robot: the MuJoCo model must have hinge and slide joints only (nq == nv)")
    site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if site_id < 0:
        raise ValueError(f"site {site!r} does not exist in the model")
    return dh, model, site_id


def site_kinematics(model: mujoco.MjModel, data: mujoco.MjData, site_id: int, Q: np.ndarray, *,
                    jacobian: bool = True, mass: bool = False, out: tuple | None = None):
    """Site poses, Jacobians and mass matrices at a batch of joint configurations.

    Per configuration ``mj_kinematics`` (site pose); with ``jacobian`` or ``mass`` also
    ``mj_comPos`` (``cdof``, subtree COMs, ``cinert``), then ``mj_jacSite`` and/or ``mj_crb`` +
    ``mj_fullM`` (joint armature included) — the values ``mj_forward`` gives, bit for bit, without
    the rest of the pipeline.

    Parameters
    ----------
    model, data : a model with hinge/slide joints only (``nq == nv``) and its data (overwritten).
    site_id : the site.
    Q : (k, nq) joint positions.
    jacobian, mass : whether to compute J and M.
    out : ``(P, R, J, M)`` C-contiguous arrays to fill instead of new ones (J, M may be None when
        not computed), e.g. slices of the caller's buffers.

    Returns
    -------
    P : (k, 3) site positions. R : (k, 3, 3) site rotations. J : (k, 6, nv) geometric Jacobians
    ``[v; ω]`` (world frame) or None. M : (k, nv, nv) joint-space inertia matrices or None.
    """
    k, nv = len(Q), model.nv
    if out is None:
        out = (np.empty((k, 3)), np.empty((k, 3, 3)), np.empty((k, 6, nv)) if jacobian else None,
               np.empty((k, nv, nv)) if mass else None)
    P, R, J, M = out
    qpos, xpos, xmat = data.qpos, data.site_xpos[site_id], data.site_xmat[site_id].reshape(3, 3)
    kin, com, jac, crb = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_jacSite, mujoco.mj_crb
    Jp, Jr = (J[:, :3], J[:, 3:]) if jacobian else (None, None)
    for i in range(k):
        qpos[:] = Q[i]
        kin(model, data)
        P[i] = xpos
        R[i] = xmat
        if jacobian or mass:
            com(model, data)
        if jacobian:
            jac(model, data, Jp[i], Jr[i], site_id)
        if mass:
            crb(model, data)
            full_inertia(model, data, M[i])
    return P, R, J, M



def jacobian_from_cdof(cdof: np.ndarray, offset: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Site Jacobians ``[v; ω]`` (c, 6, n) of serial chains from MuJoCo's ``cdof`` (c, n, 6) and
    ``offset`` = site position − subtree COM of the chain's root (c, 3): per dof ω = cdof_ang,
    v = cdof_lin + cdof_ang × offset — ``mj_jac``'s arithmetic, so what ``mj_jacSite`` returns."""
    a, lin, o = cdof[..., :3], cdof[..., 3:], offset[:, None, :]
    out[:, 0] = lin[..., 0] + (a[..., 1] * o[..., 2] - a[..., 2] * o[..., 1])
    out[:, 1] = lin[..., 1] + (a[..., 2] * o[..., 0] - a[..., 0] * o[..., 2])
    out[:, 2] = lin[..., 2] + (a[..., 0] * o[..., 1] - a[..., 1] * o[..., 0])
    out[:, 3:] = np.swapaxes(a, 1, 2)
    return out


class SiteKinematics:
    """One compiled MuJoCo model of a serial robot and its own ``MjData``: the end-effector site's
    position, Jacobian and the joint-space inertia at any joint configuration.

    Parameters
    ----------
    robot : a :class:`~mjmanip.model.dh.DHRobot` (compiled here, without the scene) or a compiled
        ``mujoco.MjModel`` with hinge and slide joints only.
    site : the end-effector site.

    This is a model of the robot owned by whoever uses it — a controller's kinematic model, a
    policy's — never the simulation's state: it writes only its own ``data``. Not thread-safe.
    """

    def __init__(self, robot: "DHRobot | mujoco.MjModel", site: str = "ee") -> None:
        dh = robot if isinstance(robot, DHRobot) else None
        if dh is not None:
            robot = dh.to_model(scene=False, marker=False)
        _, self.model, self.site_id = serial_site_model(robot, site)
        self.robot: DHRobot | None = dh
        self.data = mujoco.MjData(self.model)
        self.n = self.model.nv
        self._jp = np.zeros((3, self.n))
        self._jr = np.zeros((3, self.n))
        self._q: list[float] | None = None  # the configuration data holds

    def _at(self, q) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"SiteKinematics: q must have shape ({self.n},), got {q.shape}")
        key = q.tolist()
        if key != self._q:  # one MuJoCo pass per configuration (a list compare: cheaper than numpy's)
            self.data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jacSite(self.model, self.data, self._jp, self._jr, self.site_id)
            self._q = key

    def position(self, q) -> np.ndarray:
        """Site position (3,), m."""
        self._at(q)
        return self.data.site_xpos[self.site_id].copy()

    def rotation(self, q) -> np.ndarray:
        """Site rotation (3, 3), world ← site."""
        self._at(q)
        return self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def position_jacobian(self, q) -> np.ndarray:
        """Geometric position Jacobian of the site (3, n), m/rad (m/m for prismatic joints)."""
        self._at(q)
        return self._jp.copy()

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian ``[v; ω]`` of the site (6, n), world frame."""
        self._at(q)
        return np.vstack([self._jp, self._jr])

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia M(q) (n, n), armature included."""
        self._at(q)
        mujoco.mj_crb(self.model, self.data)
        return full_inertia(self.model, self.data)
