"""Independent models of a DH table for the oracle tests: Pinocchio and Robotics Toolbox.

Both are built from the table values (θ/d/a/α, offset, flip, mass, COM, inertia, armature, base,
tool) with the oracle library's own primitives — never from mjmanip's MJCF or transforms — so that
agreement with MuJoCo checks the emitter, not the emitter against itself.

A helper of the oracle tests (tests/test_oracles.py and others) and of
:mod:`mjmanip.benchmarks.model`, not a benchmark itself. Pinocchio and Robotics Toolbox are test
dependencies only: they are imported inside the functions that need them.
"""
from __future__ import annotations

import warnings

import mujoco
import numpy as np

from ..model.dh import DHRobot, Link
from ..util.compat import full_inertia

#: The quantities :func:`mujoco_quantities`, :func:`pinocchio_quantities` and :func:`rtb_quantities`
#: return, in order.
NAMES = ("pose", "jacobian", "mass matrix", "gravity bias", "bias with velocity")


def rel(a, b) -> float:
    """Relative error ‖a − b‖ / ‖b‖ (‖b‖ floored at 1e-12)."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


def random_robot(rng: np.random.Generator, n: int | None = None, *, prismatic: bool = True) -> DHRobot:
    """A random chain: mixed joint types, offsets, flips, full inertias, armature, base and tool."""
    n = int(rng.integers(2, 8)) if n is None else n
    links = []
    for i in range(n):
        kind = "prismatic" if prismatic and rng.random() < 0.3 else "revolute"
        dims = rng.uniform(0.02, 0.4, 3)  # a box: its principal moments always meet the triangle inequality
        mass = float(rng.uniform(0.3, 6.0))
        moments = mass / 12.0 * np.array([dims[1] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[2] ** 2,
                                          dims[0] ** 2 + dims[1] ** 2])
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        inertia = Q @ np.diag(moments) @ Q.T
        common = dict(a=rng.uniform(-0.5, 0.5), alpha=rng.uniform(-np.pi, np.pi), offset=rng.uniform(-1, 1),
                      flip=bool(rng.random() < 0.3), mass=mass, com=rng.uniform(-0.25, 0.25, 3),
                      inertia=inertia, armature=float(rng.uniform(0, 0.3)) if rng.random() < 0.7 else 0.0)
        if kind == "revolute":
            links.append(Link("revolute", d=rng.uniform(-0.5, 0.5), **common))
        else:
            links.append(Link("prismatic", theta=rng.uniform(-np.pi, np.pi), **common))
    return DHRobot(links, base=random_transform(rng), tool=random_transform(rng), name=f"random{n}")


def random_transform(rng: np.random.Generator, scale: float = 0.5) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Q, rng.uniform(-scale, scale, 3)
    return T


def random_q(rng: np.random.Generator, robot: DHRobot) -> np.ndarray:
    lim = robot.qlim
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    return rng.uniform(lo, hi)


# ---------------------------------------------------------------------------------------------
# MuJoCo (the model under test)
# ---------------------------------------------------------------------------------------------
def mujoco_quantities(model, data, q, v):
    """The :data:`NAMES` quantities from MuJoCo at site "ee": fk (4x4), [jacp; jacr], M, bias(q, 0),
    bias(q, v)."""
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
    data.qpos[:], data.qvel[:] = q, 0.0
    mujoco.mj_forward(model, data)
    T = np.eye(4)
    T[:3, :3] = data.site_xmat[sid].reshape(3, 3)
    T[:3, 3] = data.site_xpos[sid]
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, sid)
    M = full_inertia(model, data)
    bias0 = data.qfrc_bias.copy()
    data.qvel[:] = v
    mujoco.mj_forward(model, data)
    return T, np.vstack([jacp, jacr]), M, bias0, data.qfrc_bias.copy()


# ---------------------------------------------------------------------------------------------
# Pinocchio
# ---------------------------------------------------------------------------------------------
def pinocchio_model(robot: DHRobot):
    """(model, ee_frame_id): joint i rotates/slides about z of DH frame i-1, placements composed
    from the table with pinocchio.SE3 (Rz(θ) · Tz(d) · Tx(a) · Rx(α))."""
    import pinocchio as pin

    def rz(t):
        return pin.SE3(pin.utils.rotate("z", t), np.zeros(3))

    def rx(t):
        return pin.SE3(pin.utils.rotate("x", t), np.zeros(3))

    def tr(x, y, z):
        return pin.SE3(np.eye(3), np.array([x, y, z], dtype=float))

    model = pin.Model()
    model.gravity = pin.Motion(np.r_[robot.gravity, 0.0, 0.0, 0.0])
    parent = 0
    placement = pin.SE3(robot.base[:3, :3].copy(), robot.base[:3, 3].copy())
    armature = []
    for i, L in enumerate(robot.links):
        axis = np.array([0.0, 0.0, -1.0 if L.flip else 1.0])
        joint = pin.JointModelRevoluteUnaligned(axis) if L.is_revolute else pin.JointModelPrismaticUnaligned(axis)
        jid = model.addJoint(parent, joint, placement, f"j{i + 1}")
        if L.is_revolute:  # joint frame → DH frame i at q = 0
            X = rz(L.offset) * tr(0, 0, L.d) * tr(L.a, 0, 0) * rx(L.alpha)
        else:
            X = rz(L.theta) * tr(0, 0, L.offset) * tr(L.a, 0, 0) * rx(L.alpha)
        inertia_i = pin.Inertia(L.mass, np.array(L.com), np.array(L.inertia))  # in DH frame i
        model.appendBodyToJoint(jid, X.act(inertia_i), pin.SE3.Identity())
        armature.append(L.armature)
        parent, placement = jid, X
    tool = pin.SE3(robot.tool[:3, :3].copy(), robot.tool[:3, 3].copy())
    fid = model.addFrame(pin.Frame("ee", parent, placement * tool, pin.FrameType.OP_FRAME))
    model.armature = np.array(armature)
    return model, fid


def pinocchio_quantities(model, fid, q, v):
    """fk (4x4), world-aligned Jacobian at the ee point ([v; ω]), M (with armature), bias(q, v)."""
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    T = data.oMf[fid].homogeneous.copy()
    pin.computeJointJacobians(model, data, q)
    J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    bias0 = pin.rnea(model, data, q, np.zeros(model.nv), np.zeros(model.nv)).copy()
    bias = pin.rnea(model, data, q, v, np.zeros(model.nv)).copy()
    return T, J, M, bias0, bias


# ---------------------------------------------------------------------------------------------
# Robotics Toolbox for Python
# ---------------------------------------------------------------------------------------------
def rtb_model(robot: DHRobot):
    """A roboticstoolbox DHRobot of the same table (Jm = armature with G = 1, no friction).

    Two defects of the toolbox's dynamics (roboticstoolbox-python 1.5.0, found by these tests; its
    kinematics are right in both cases):

    * ``inertia``/``rne`` ignore a link's ``flip``. So the toolbox model is built unflipped and
      :func:`rtb_quantities` maps q → S q (S = diag(±1), −1 for flipped joints): J → J S,
      M → S M S, bias → S bias(S q, S v) — an exact change of variables.
    * the C extension behind ``rne`` gets the gravity torques wrong when the base is rotated
      (relative error ~1 against MuJoCo and Pinocchio, whatever frame gravity is given in);
      the toolbox's pure-Python ``rne_python`` is right, so the oracle uses it.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb
        from spatialmath import SE3

    links = []
    for L in robot.links:
        dyn = dict(m=L.mass, r=np.array(L.com), I=np.array(L.inertia), Jm=L.armature, G=1.0, B=0.0,
                   Tc=[0.0, 0.0])
        if L.is_revolute:
            links.append(rtb.RevoluteDH(d=L.d, a=L.a, alpha=L.alpha, offset=L.offset, **dyn))
        else:
            links.append(rtb.PrismaticDH(theta=L.theta, a=L.a, alpha=L.alpha, offset=L.offset, **dyn))
    r = rtb.DHRobot(links, base=SE3(robot.base.copy(), check=False), tool=SE3(robot.tool.copy(), check=False),
                    gravity=np.array(robot.gravity))
    r.mjmanip_signs = np.array([L.sign for L in robot.links])
    return r


def rtb_quantities(r, q, v):
    S = r.mjmanip_signs
    q, v = S * q, S * v
    T = np.asarray(r.fkine(q).A)
    J = np.asarray(r.jacob0(q)) * S
    M = np.asarray(r.inertia(q)) * np.outer(S, S)
    bias0 = S * np.asarray(r.rne_python(q, np.zeros_like(q), np.zeros_like(q)))
    bias = S * np.asarray(r.rne_python(q, v, np.zeros_like(q)))
    return T, J, M, bias0, bias
