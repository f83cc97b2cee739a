"""The predefined robots against the printed models of the design thesis [D]."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
from numpy import cos, sin

from mjmanip.model import robots
from mjmanip.util.compat import full_inertia

rng = np.random.default_rng(42)
Q3 = rng.uniform(-np.pi, np.pi, (25, 3))
Q6 = rng.uniform(-np.pi, np.pi, (25, 6))


def test_angular3_printed_fk():
    """[D] p. 47."""
    T = robots.angular3().fk(Q3)
    q1, q2, q3 = Q3.T
    px = 3 * cos(q1) * cos(q2) + 3 * cos(q1) * cos(q2) * cos(q3) - 3 * cos(q1) * sin(q2) * sin(q3)
    py = 3 * cos(q2) * sin(q1) - 3 * sin(q1) * sin(q2) * sin(q3) + 3 * cos(q2) * cos(q3) * sin(q1)
    pz = -3 * sin(q2) - 3 * cos(q2) * sin(q3) - 3 * cos(q3) * sin(q2)
    np.testing.assert_allclose(T[:, :3, 3], np.stack([px, py, pz + 3.0], 1), atol=1e-13)


def test_thesis_ik_solutions_reach_the_weld_line_with_the_base_3m_high():
    """[D] Table 4.2.5 (degrees), as printed: the tool lands on Task A only with the base at z = 3 m."""
    from mjmanip.model.tasks import WELD_LINE

    q = np.deg2rad([[18.435, 321.1057, 112.8854], [30.96, 319.84, 118.17], [45, 319.47, 120],
                    [59.0362, 319.8425, 118.1786], [71.565, 73.9911, 247.1146]])
    np.testing.assert_allclose(robots.angular3().fk(q)[:, :3, 3], WELD_LINE, atol=5e-3)


def test_angular3_printed_mass_matrix():
    """[D] p. 47: point masses at the printed COMs; ours add a 1 %-of-length sphere inertia."""
    robot = robots.angular3()
    model = robot.to_model()
    data = mujoco.MjData(model)
    m2 = m3 = 1.0
    for q in Q3[:10]:
        q1, q2, q3 = q
        M11 = (81 * m2 * cos(q2) ** 2) / 4 - 27 * m3 + 9 * m3 * cos(q2) ** 2 + 27 * m3 * cos(q2 + q3 / 2) ** 2 \
            + 27 * m3 * cos(q3 / 2) ** 2 + (81 * m3 * cos(q2 + q3) ** 2) / 4
        M22 = 81 * m2 / 4 + 117 * m3 / 4 + 27 * m3 * cos(q3)
        M23 = 27 * m3 * (2 * cos(q3) + 3) / 4
        M33 = 81 * m3 / 4
        printed = np.array([[M11, 0, 0], [0, M22, M23], [0, M23, M33]])
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        M = full_inertia(model, data)
        # the sphere inertias (0.4·m·(0.03 m)²) and the 1 g turret are all that differ
        np.testing.assert_allclose(M, printed, atol=2e-3)


def test_scara_printed_fk_with_raised_base():
    """[D] p. 52: Px, Py as printed, Pz = −q4 + base height (3 m, from the thesis' IK q4 = 1 m)."""
    robot = robots.scara()
    Q = np.column_stack([Q3, rng.uniform(0, 3, 25)])
    T = robot.fk(Q)
    q1, q2, q3, q4 = Q.T
    px = 3 * cos(q1) + 3 * cos(q1) * cos(q2) - 3 * sin(q1) * sin(q2)
    py = 3 * sin(q1) + 3 * cos(q1) * sin(q2) + 3 * cos(q2) * sin(q1)
    np.testing.assert_allclose(T[:, :3, 3], np.stack([px, py, 3.0 - q4], 1), atol=1e-13)
    J = robot.jacobian(Q[0])
    assert J[2, 3] == pytest.approx(-1.0)  # printed J(3,4) = −1
    np.testing.assert_allclose(J[5, :3], [1, 1, 1])  # printed J(6,1..3) = 1 (with the −q3 flip)


def test_scara_reaches_the_weld_line_height_at_q4_one_metre():
    T = robots.scara().fk([0.3, 0.4, 0.0, 1.0])
    assert T[2, 3] == pytest.approx(2.0)


def test_angular6_printed_fk():
    """[D] p. 50: the reconstruction of the garbled Table 4.2.4 reproduces the printed FK."""
    T = robots.angular6().fk(Q6)
    q1, q2, q3, q4, q5, q6 = Q6.T
    px = (3 * sin(q1) * sin(q3) - (cos(q3) * sin(q1)) / 10 - 3 * sin(q1) - 3 * cos(q1) * cos(q2) * cos(q3)
          - (cos(q1) * cos(q2) * sin(q3)) / 10 + (cos(q5) * sin(q1) * sin(q3)) / 5
          - (cos(q1) * cos(q2) * cos(q3) * cos(q5)) / 5 + (cos(q3) * cos(q4) * sin(q1) * sin(q5)) / 5
          + (cos(q1) * sin(q2) * sin(q4) * sin(q5)) / 5 + (cos(q1) * cos(q2) * cos(q4) * sin(q3) * sin(q5)) / 5)
    py = (3 * cos(q1) + (cos(q1) * cos(q3)) / 10 - 3 * cos(q1) * sin(q3) - 3 * cos(q2) * cos(q3) * sin(q1)
          - (cos(q1) * cos(q5) * sin(q3)) / 5 - (cos(q2) * sin(q1) * sin(q3)) / 10
          - (cos(q2) * cos(q3) * cos(q5) * sin(q1)) / 5 - (cos(q1) * cos(q3) * cos(q4) * sin(q5)) / 5
          + (sin(q1) * sin(q2) * sin(q4) * sin(q5)) / 5 + (cos(q2) * cos(q4) * sin(q1) * sin(q3) * sin(q5)) / 5)
    pz = (3 * cos(q3) * sin(q2) + (sin(q2) * sin(q3)) / 10 + (cos(q3) * cos(q5) * sin(q2)) / 5
          + (cos(q2) * sin(q4) * sin(q5)) / 5 - (cos(q4) * sin(q2) * sin(q3) * sin(q5)) / 5)
    np.testing.assert_allclose(T[:, :3, 3], np.stack([px, py, pz + 3.0], 1), atol=1e-13)


def test_fanuc_is_a_spherical_wrist_arm_that_reaches_the_tube():
    robot = robots.fanuc_arc_mate_100()
    F = robot.frames(rng.uniform(-np.pi, np.pi, 6))
    # wrist centre: the origins of frames 4 and 5 coincide (spherical wrist)
    np.testing.assert_allclose(F[4, :3, 3], F[5, :3, 3], atol=1e-12)
    # the tube weld (~0.6 m ahead, 0.3 m up) lies inside the reach sphere around the shoulder
    shoulder = F[1, :3, 3]
    assert np.linalg.norm(np.array([0.6, 0, 0.3]) - shoulder) < 0.6 + 0.64 + 0.1


@pytest.mark.parametrize("convention", ["thesis", "midpoint"])
def test_com_conventions(convention):
    r = robots.angular3(com=convention)
    expected = 1.5 if convention == "thesis" else -1.5
    assert r.links[1].com[0] == expected


def test_unknown_robot_and_convention():
    with pytest.raises(ValueError, match="unknown robot 'ur5'; available: angular3"):
        robots.get("ur5")
    with pytest.raises(ValueError, match="com must be 'thesis' or 'midpoint'"):
        robots.angular3(com="centre")
