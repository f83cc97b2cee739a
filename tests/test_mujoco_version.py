"""The MuJoCo versions mjmanip claims: the fast kinematic path (``mj_kinematics`` + ``mj_comPos`` +
``mj_jacSite`` + ``mj_crb`` + ``mj_fullM``, used by IK, the indices, the design evaluator and the
laws) computes exactly what ``mj_forward`` computes. On MuJoCo 3.3.7 its mass matrix missed the
armature and more (up to 5.2 kg·m² on the Puma 560), which is why ``pyproject.toml`` requires
MuJoCo 4; a future release that changes it fails here, loudly."""
from __future__ import annotations

from importlib.metadata import requires

import mujoco
import numpy as np
import pytest

from mjmanip.kinematics.site import site_kinematics
from mjmanip.model import robots
from mjmanip.util.compat import MUJOCO_VERSION, full_inertia


def test_the_installed_mujoco_is_one_the_package_declares():
    floor = [r for r in requires("mjmanip") if r.startswith("mujoco")]
    assert floor == ["mujoco>=4.0"]
    assert MUJOCO_VERSION >= (4, 0, 0)


@pytest.mark.parametrize("name", ["crs_a465", "puma560", "scara", "angular6", "fanuc_arc_mate_100"])
def test_fast_path_equals_mj_forward(name):
    robot = robots.get(name)
    model = robot.to_model()
    fast, full = mujoco.MjData(model), mujoco.MjData(model)
    site = model.site("ee").id
    rng = np.random.default_rng(7)
    lo, hi = np.nan_to_num(robot.qlim[:, 0], neginf=-np.pi), np.nan_to_num(robot.qlim[:, 1], posinf=np.pi)
    Q = rng.uniform(lo, hi, size=(8, robot.n))
    P, R, J, M = site_kinematics(model, fast, site, Q, mass=True)
    for k, q in enumerate(Q):
        full.qpos[:] = q
        full.qvel[:] = rng.normal(size=robot.n)  # velocities must not matter
        mujoco.mj_forward(model, full)
        jp, jr = np.zeros((3, robot.n)), np.zeros((3, robot.n))
        mujoco.mj_jacSite(model, full, jp, jr, site)
        Mf = full_inertia(model, full)
        scale = max(1.0, float(np.abs(Mf).max()))
        np.testing.assert_allclose(P[k], full.site_xpos[site], atol=1e-12)
        np.testing.assert_allclose(R[k], full.site_xmat[site].reshape(3, 3), atol=1e-12)
        np.testing.assert_allclose(J[k], np.vstack([jp, jr]), atol=1e-12)
        np.testing.assert_allclose(M[k], Mf, atol=1e-12 * scale)
