"""The MuJoCo versions mjmanip claims: the fast kinematic path (``mj_kinematics`` + ``mj_comPos`` +
``mj_jacSite`` + ``mj_crb`` + ``mj_fullM``, used by IK, the indices, the design evaluator and the
laws) computes exactly what ``mj_forward`` computes. On MuJoCo 3.3.7 its mass matrix missed the
armature and more (up to 5.2 kg·m² on the Puma 560), which is why ``pyproject.toml`` requires
MuJoCo 4; a future release that changes it fails here, loudly. The private ``mujoco.Renderer``
layout that ROI rendering and the GL rebinding rely on is checked here too, by name."""
from __future__ import annotations

from importlib.metadata import requires

import mujoco
import numpy as np
import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from mjmanip.kinematics.site import site_kinematics
from mjmanip.model import robots
from mjmanip.util.compat import MUJOCO_VERSION, full_inertia


def test_the_installed_mujoco_is_one_the_package_declares():
    (declared,) = [Requirement(r) for r in requires("mjmanip") if Requirement(r).name == "mujoco"]
    assert declared.specifier == SpecifierSet(">=4.0,<4.3")  # the tested range (docs/testing.md)
    assert declared.specifier.contains(mujoco.__version__) and MUJOCO_VERSION >= (4, 0, 0)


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


# --------------------------------------------------------------------------------------------
# the private MuJoCo attributes mjmanip relies on, by name
# --------------------------------------------------------------------------------------------
def test_the_renderer_has_the_internals_roi_rendering_draws_with():
    """ROI rendering (mjmanip.vision.roi) uses mujoco.Renderer's private scene, option, context
    and GL context; a release that renames one fails here, naming it."""
    from mjmanip.vision import roi

    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    with mujoco.Renderer(model, 8, 8) as renderer:
        scene, option, ctx, gl_context = roi.renderer_internals(renderer)
        assert isinstance(scene, mujoco.MjvScene) and isinstance(option, mujoco.MjvOption)
        assert isinstance(ctx, mujoco.MjrContext) and hasattr(gl_context, "make_current")


def test_a_missing_renderer_internal_is_named():
    from mjmanip.vision import roi

    class Renamed:
        _scene = _scene_option = _mjr_context = None

    with pytest.raises(RuntimeError, match=r"no attribute '_gl_context'.*mjmanip.vision.roi"):
        roi.renderer_internals(Renamed())


def test_the_renderer_reads_its_gl_context_where_vision_gl_rebinds_it():
    """vision.gl re-points GLContext when mujoco was imported before mjmanip; that works only if
    mujoco.Renderer reads the class from one of the modules it patches."""
    import sys

    from mjmanip.vision import gl

    renderer_module = sys.modules[mujoco.Renderer.__module__]
    holder = getattr(renderer_module, "gl_context", None)
    where = getattr(holder, "__name__", None)
    assert where in gl.GL_CONTEXT_HOLDERS and hasattr(holder, "GLContext"), (
        f"mujoco {mujoco.__version__}: mujoco.Renderer ({mujoco.Renderer.__module__}) reads GLContext from "
        f"{where!r}, not one of mjmanip.vision.gl.GL_CONTEXT_HOLDERS {gl.GL_CONTEXT_HOLDERS}")
