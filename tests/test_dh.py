"""Link / DHRobot: construction, validation errors, closed-form kinematics."""
from __future__ import annotations

import numpy as np
import pytest

from mjmanip import DHRobot, Link
from mjmanip.model.dh import check_inertia, repair_inertia, rod_inertia
from mjmanip.model.transforms import rpy_from_matrix, rpy_to_matrix


# --- construction and defaults -----------------------------------------------------------------
def test_six_value_inertia_is_ixx_iyy_izz_ixy_ixz_iyz():
    L = Link(mass=1.0, inertia=[3, 4, 5, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(L.inertia, [[3, 0.1, 0.2], [0.1, 4, 0.3], [0.2, 0.3, 5]])


def test_default_inertia_is_a_rod_between_frame_origins():
    L = Link(a=2.0, mass=3.0)
    assert L.inertia_default
    # rod along x_i from frame i-1's origin (-2, 0, 0) to the origin; radius L/20 = 0.1
    np.testing.assert_allclose(np.diag(L.inertia), [0.5 * 3 * 0.01, 3 * (0.03 + 4) / 12, 3 * (0.03 + 4) / 12])
    assert check_inertia(L.inertia, 3.0) is None


def test_rod_inertia_of_a_point_link_is_a_sphere():
    np.testing.assert_allclose(rod_inertia(2.0, np.zeros(3), np.zeros(3)), np.eye(3) * 0.4 * 2 * 0.05**2)


def test_frozen_link_and_copy_with_changes():
    L = Link(a=1.0, mass=1.0)
    with pytest.raises(Exception):
        L.a = 2.0  # type: ignore[misc]
    L2 = L.with_(a=2.0)
    assert L2.a == 2.0 and L.a == 1.0
    assert L2.inertia_default and not np.allclose(L2.inertia, L.inertia)  # default recomputed
    with pytest.raises(ValueError, match="read-only"):
        L.inertia[0, 0] = 1.0


def test_replace_keeps_home_when_the_chain_length_is_unchanged():
    r = DHRobot([Link(mass=1), Link(a=1, mass=1)], qhome=[0.1, 0.2], name="r")
    r2 = r.replace(name="r2")
    assert r2.name == "r2" and np.array_equal(r2.qhome, [0.1, 0.2])
    r3 = r.replace(links=[Link(mass=1)])
    assert r3.n == 1 and np.array_equal(r3.qhome, [0.0])
    r4 = r.replace(links=[Link(mass=1, qlim=(0.5, 1.0)), Link(a=1, mass=1)])
    assert np.array_equal(r4.qhome, [0.5, 0.2])


def test_home_defaults_to_zero_clipped_into_limits():
    r = DHRobot([Link(qlim=(0.5, 1.0), mass=1), Link("prismatic", qlim=(-1.0, -0.2), mass=1)])
    np.testing.assert_array_equal(r.qhome, [0.5, -0.2])


# --- validation: clear, specific errors ---------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kind="spherical"), "kind must be one of"),
        (dict(a=np.nan), "a must be finite"),
        (dict(alpha=np.inf), "alpha must be finite"),
        (dict(d="x"), "d must be a real number"),
        (dict(theta=0.3), "ambiguous"),
        (dict(kind="prismatic", d=0.3), "ambiguous"),
        (dict(mass=-1.0), "mass must be >= 0"),
        (dict(damping=-0.1), "damping must be >= 0"),
        (dict(armature=-0.1), "armature must be >= 0"),
        (dict(frictionloss=-1), "frictionloss must be >= 0"),
        (dict(gear=0.0), "gear must be non-zero"),
        (dict(qlim=(1.0, -1.0)), "lower <= upper"),
        (dict(qlim=(0.0, 1.0, 2.0)), r"qlim must have shape \(2,\)"),
        (dict(qlim=(0.0, np.nan)), "qlim must be finite"),
        (dict(ctrlrange=(1.0, 1.0)), "lower < upper"),
        (dict(com=(0, 0)), r"com must have shape \(3,\)"),
        (dict(com=(0, 0, np.nan)), "com must be finite"),
        (dict(mass=1.0, inertia=[1, 2]), "3x3 array or 6 values"),
        (dict(mass=1.0, inertia=np.full((3, 3), np.nan)), "inertia must be finite"),
        (dict(mass=1.0, inertia=np.diag([1.0, 1.0, -1.0])), "not positive definite"),
        (dict(mass=1.0, inertia=np.diag([1.0, 1.0, 3.0])), "triangle inequality"),
        (dict(mass=1.0, inertia=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "not symmetric"),
        (dict(mass=0.0, inertia=np.eye(3)), "non-zero on a massless link"),
    ],
)
def test_link_refuses_bad_input(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        Link(**kwargs)


def test_link_error_names_the_link():
    with pytest.raises(ValueError, match=r"Link\(elbow\)"):
        Link(name="elbow", a=np.nan)


def test_explicit_inertia_repair():
    bad = np.diag([0.066, 0.086, 0.0125])
    L = Link(mass=4.8, inertia=bad, repair_inertia=True)
    assert L.inertia_repaired
    assert check_inertia(L.inertia, 4.8) is None
    np.testing.assert_allclose(np.diag(L.inertia), [0.06975, 0.086, 0.01625], rtol=1e-8)
    # a physical inertia is left exactly as it is
    good = Link(mass=1.0, inertia=np.diag([1.0, 1.0, 1.5]), repair_inertia=True)
    assert not good.inertia_repaired
    np.testing.assert_array_equal(good.inertia, np.diag([1.0, 1.0, 1.5]))


def test_repair_keeps_principal_axes():
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    I = Q @ np.diag([1.0, -0.5, 4.0]) @ Q.T
    fixed = repair_inertia(I)
    w, v = np.linalg.eigh(fixed)
    assert check_inertia(fixed, 1.0) is None
    assert w[2] == pytest.approx(4.0)
    assert abs(abs(v[:, 2] @ Q[:, 2]) - 1) < 1e-9


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: DHRobot([]), "empty chain"),
        (lambda: DHRobot([Link(), "link"]), r"links\[1\] must be a mjmanip.Link"),
        (lambda: DHRobot([Link()], base=np.eye(3)), r"base must have shape \(4, 4\)"),
        (lambda: DHRobot([Link()], tool=np.diag([2.0, 1, 1, 1])), "tool must be a rigid transform"),
        (lambda: DHRobot([Link()], base=np.full((4, 4), np.nan)), "base must be finite"),
        (lambda: DHRobot([Link()], name="my robot"), "name must be"),
        (lambda: DHRobot([Link(name="j"), Link(name="j")]), "joint names must be unique"),
        (lambda: DHRobot([Link(qlim=(0, 1))], qhome=[2.0]), "outside the joint limits"),
        (lambda: DHRobot([Link()], qhome=[0.0, 1.0]), r"qhome must have shape \(1,\)"),
        (lambda: DHRobot([Link()], gravity=(0, 0)), r"gravity must have shape \(3,\)"),
    ],
)
def test_robot_refuses_bad_input(build, match):
    with pytest.raises((ValueError, TypeError), match=match):
        build()


def test_q_shape_and_finiteness_are_checked():
    r = DHRobot([Link(mass=1), Link(a=1, mass=1)])
    with pytest.raises(ValueError, match=r"q must have shape \(2,\) or \(batch, 2\)"):
        r.fk([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="q must be finite"):
        r.jacobian([0.0, np.nan])
    with pytest.raises(ValueError, match="kind must be 'geometric' or 'analytic'"):
        r.jacobian([0.0, 0.0], kind="spatial")


# --- kinematics ----------------------------------------------------------------------------------
def test_planar_two_link_closed_form():
    r = DHRobot([Link(a=1.0, mass=1), Link(a=0.5, mass=1)])
    q = np.array([0.3, -0.7])
    T = r.fk(q)
    assert T[0, 3] == pytest.approx(np.cos(0.3) + 0.5 * np.cos(-0.4))
    assert T[1, 3] == pytest.approx(np.sin(0.3) + 0.5 * np.sin(-0.4))
    J = r.jacobian(q)
    np.testing.assert_allclose(J[:2], [[-np.sin(0.3) - 0.5 * np.sin(-0.4), -0.5 * np.sin(-0.4)],
                                       [np.cos(0.3) + 0.5 * np.cos(-0.4), 0.5 * np.cos(-0.4)]], atol=1e-15)
    np.testing.assert_allclose(J[5], [1, 1])


def test_offset_and_flip_semantics():
    base = DHRobot([Link(a=1.0, mass=1)])
    off = DHRobot([Link(a=1.0, offset=0.5, mass=1)])
    flipped = DHRobot([Link(a=1.0, offset=0.5, flip=True, mass=1)])
    np.testing.assert_allclose(off.fk([0.2]), base.fk([0.7]))
    np.testing.assert_allclose(flipped.fk([0.2]), base.fk([0.3]))
    np.testing.assert_allclose(flipped.jacobian([0.2]), -base.jacobian([0.3]))
    slide = DHRobot([Link("prismatic", theta=0.4, offset=0.1, flip=True, mass=1)])
    assert slide.fk([0.3])[2, 3] == pytest.approx(-0.2)
    np.testing.assert_allclose(slide.jacobian([0.3])[:, 0], [0, 0, -1, 0, 0, 0])


def test_jacobian_matches_finite_differences_batched():
    rng = np.random.default_rng(3)
    links = [Link(kind, a=rng.uniform(-1, 1), alpha=rng.uniform(-3, 3), offset=rng.uniform(-1, 1),
                  flip=bool(rng.random() < 0.5), mass=1) for kind in "revolute prismatic revolute revolute".split()]
    r = DHRobot(links, tool=np.array([[1, 0, 0, 0.1], [0, 1, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1.0]]))
    Q = rng.uniform(-2, 2, (5, 4))
    J = r.jacobian(Q)
    assert J.shape == (5, 6, 4)
    h = 1e-6
    for k, q in enumerate(Q):
        for i in range(4):
            dq = np.zeros(4)
            dq[i] = h
            Tp, Tm = r.fk(q + dq), r.fk(q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h)
            W = dR @ r.fk(q)[:3, :3].T
            omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
            np.testing.assert_allclose(J[k, :3, i], v, atol=1e-8)
            np.testing.assert_allclose(J[k, 3:, i], omega, atol=1e-8)


def test_analytic_jacobian_differentiates_rpy():
    rng = np.random.default_rng(5)
    r = DHRobot([Link(alpha=rng.uniform(-3, 3), a=rng.uniform(-1, 1), mass=1) for _ in range(4)])
    q = rng.uniform(-1, 1, 4)
    Ja = r.jacobian(q, kind="analytic")
    h = 1e-6
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        rate = (rpy_from_matrix(r.fk(q + dq)) - rpy_from_matrix(r.fk(q - dq))) / (2 * h)
        np.testing.assert_allclose(Ja[3:, i], rate, atol=1e-7)


def test_rpy_roundtrip_and_gimbal():
    rng = np.random.default_rng(0)
    rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3))
    np.testing.assert_allclose(rpy_from_matrix(rpy_to_matrix(rpy)), rpy, atol=1e-12)
    for beta in (np.pi / 2, -np.pi / 2):
        R = rpy_to_matrix([0.4, beta, 0.0])
        out = rpy_from_matrix(R)
        assert out[2] == 0.0 and out[1] == pytest.approx(beta)
        np.testing.assert_allclose(rpy_to_matrix(out), R, atol=1e-12)


def test_rotation_helpers_agree_with_scipy_rotation():
    """The thesis' RPY convention (R = Rz(γ) Ry(β) Rx(μ), [D p. 11]) is scipy's extrinsic "xyz";
    the batched quaternions are MuJoCo's (w >= 0). Kept hand-written: the RPY pair handles the
    gimbal case without a warning in the IK loop, and quat_from_rotations repeats mju_mat2Quat's
    arithmetic so that an edited model equals a compiled one bit for bit (tests/test_design.py)."""
    from scipy.spatial.transform import Rotation

    from mjmanip.model.layout import quat_from_rotations
    from mjmanip.model.transforms import rpy_from_matrix, rpy_to_matrix

    rng = np.random.default_rng(5)
    rpy = np.column_stack([rng.uniform(-np.pi, np.pi, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-np.pi, np.pi, 200)])
    R = Rotation.from_euler("xyz", rpy)
    np.testing.assert_allclose(rpy_to_matrix(rpy), R.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(rpy_from_matrix(R.as_matrix()), R.as_euler("xyz"), atol=1e-12)
    q = R.as_quat(canonical=True)  # (x, y, z, w), w >= 0
    np.testing.assert_allclose(quat_from_rotations(R.as_matrix()), q[:, [3, 0, 1, 2]], atol=1e-15)
