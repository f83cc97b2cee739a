"""Motors as part of a design (mjmanip.plant.motors.MotorChoice): the gear and motor size on the DC
motor's torque–speed line, the mass a larger motor adds (checked against MuJoCo's mass matrix), the
rule unchanged without a choice, and the co-design's decision vector with the motors."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjmanip.codesign.space import CoDesignSpace
from mjmanip.design.case_studies import WELD_FREE
from mjmanip.design.space import DesignSpace
from mjmanip.model import robots
from mjmanip.model.tasks import WELD_LINE
from mjmanip.plant.motors import MOTOR_MASS_KG, MotorChoice, scaled_crs_motors
from mjmanip.plant.setup import prepare
from mjmanip.util.compat import full_inertia

TASK = WELD_LINE[:3]


def _origin_inertia(mass, com, inertia_c):
    """Inertia about the frame origin (parallel-axis theorem)."""
    c = np.asarray(com, float)
    return np.asarray(inertia_c) + mass * (c @ c * np.eye(3) - np.outer(c, c))


def test_a_point_mass_adds_mass_moment_and_inertia_about_the_origin():
    link = robots.angular3().links[1]
    p = np.array([0.3, -0.2, 0.1])
    heavy = link.with_point_mass(0.7, p)
    assert heavy.mass == pytest.approx(link.mass + 0.7)
    assert heavy.mass * np.asarray(heavy.com) == pytest.approx(link.mass * np.asarray(link.com) + 0.7 * p)
    # first and second moments about the frame origin add: the identity the COM-frame inertia must keep
    expect = _origin_inertia(link.mass, link.com, link.inertia) + _origin_inertia(0.7, p, np.zeros((3, 3)))
    assert _origin_inertia(heavy.mass, heavy.com, heavy.inertia) == pytest.approx(expect, abs=1e-12)
    assert link.with_point_mass(0.0) is link
    with pytest.raises(ValueError, match="mass"):
        link.with_point_mass(-0.1)


def test_larger_motors_add_their_mass_at_their_joints_in_mujocos_mass_matrix():
    """M(q) of the arm with 3× motors = M(q) of the plain arm + Σ_j m_j J_jᵀ J_j, J_j the positional
    Jacobian of frame j's origin, where joint j+1's motor rides (m_j = 2 × MOTOR_MASS_KG)."""
    robot = robots.angular3()
    heavy = MotorChoice(motor_size=3.0).with_masses(robot)
    light_m, heavy_m = robot.to_model(scene=False, marker=False), heavy.to_model(scene=False, marker=False)
    ld, hd = mujoco.MjData(light_m), mujoco.MjData(heavy_m)
    rng = np.random.default_rng(3)
    for q in rng.uniform(-np.pi, np.pi, (5, 3)):
        ld.qpos[:] = hd.qpos[:] = q
        mujoco.mj_forward(light_m, ld)
        mujoco.mj_forward(heavy_m, hd)
        M_l, M_h = full_inertia(light_m, ld), full_inertia(heavy_m, hd)
        extra = np.zeros((3, 3))
        # the motors of joints 2 and 3, carried by links 1 and 2 at the next joint's axis (MuJoCo's
        # body "link{j+1}" frame is DH frame j)
        for carrier, at in (("link1", "link2"), ("link2", "link3")):
            b = mujoco.mj_name2id(light_m, mujoco.mjtObj.mjOBJ_BODY, carrier)
            p = ld.xpos[mujoco.mj_name2id(light_m, mujoco.mjtObj.mjOBJ_BODY, at)]
            jac = np.zeros((3, 3))
            mujoco.mj_jac(light_m, ld, jac, None, p, b)
            extra += 2 * MOTOR_MASS_KG * jac.T @ jac
        assert M_h == pytest.approx(M_l + extra, rel=1e-9, abs=1e-9)


def test_gear_and_motor_size_move_the_torque_speed_line():
    robot = robots.angular3()
    s = prepare("a", "a", "a", robot, TASK, measurement="closed-form", n_starts=4)
    rule = s.motors
    _, geared = scaled_crs_motors(robot, s.Q, choice=MotorChoice(gear_factor=(0.5, 1.0, 2.0)))
    assert geared.stall_torque == pytest.approx(rule.stall_torque * [0.5, 1.0, 2.0])
    assert geared.no_load_speed == pytest.approx(rule.no_load_speed / [0.5, 1.0, 2.0])
    assert geared.armature == pytest.approx(rule.armature * [0.25, 1.0, 4.0])
    heavy_robot = MotorChoice(motor_size=2.0).with_masses(robot)
    _, sized = scaled_crs_motors(heavy_robot, s.Q, choice=MotorChoice(motor_size=2.0))
    # a motor twice the size behind the rule's gear for the heavier arm: twice the torque per volt
    # and the back-EMF damping, the no-load speed kept
    assert sized.gear == pytest.approx(rule.gear / rule.k * sized.k * 2.0)
    assert sized.no_load_speed == pytest.approx(rule.no_load_speed * rule.k / sized.k)
    assert sized.added_mass == pytest.approx([MOTOR_MASS_KG] * 3)
    # joints 1 and 2 carry the heavier motors' gravity; joint 3's motor sits on joint 3's own axis
    assert np.all(sized.moment[:2] > rule.moment[:2]) and sized.moment[2] == pytest.approx(rule.moment[2])
    assert sized.as_dict()["choice"] == {"gear_factor": [1.0], "motor_size": [2.0]}


def test_no_choice_and_the_neutral_choice_set_up_the_same_robot():
    robot = robots.angular3()
    a = prepare("a", "a", "a", robot, TASK, measurement="closed-form", n_starts=4)
    b = prepare("a", "a", "a", robot, TASK, measurement="closed-form", n_starts=4, motors=MotorChoice())
    assert a.xml == b.xml and a.gains == b.gains and a.motors.choice is None and b.motors.choice == MotorChoice()


@pytest.mark.parametrize("kwargs, match", [
    ({"gear_factor": 0.1}, r"gear_factor must be one number or one per joint, each in \[0.25, 4\], got 0.1"),
    ({"motor_size": 0.5}, r"motor_size .* in \[1, 4\], got 0.5"),
    ({"gear_factor": (1.0, float("nan"), 1.0)}, r"gear_factor .* got \(1.0, nan, 1.0\)"),
    ({"motor_size": "big"}, r"motor_size .* got 'big'"),
])
def test_a_bad_motor_choice_is_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MotorChoice(**kwargs)


def test_a_motor_choice_for_another_number_of_joints_is_refused():
    with pytest.raises(ValueError, match="motor_size has 2 values; the robot has 3 joints"):
        prepare("a", "a", "a", robots.angular3(), TASK, measurement="closed-form", n_starts=4,
                motors=MotorChoice(motor_size=(1.0, 2.0)))


def test_the_codesign_vector_carries_the_motors():
    space = CoDesignSpace(DesignSpace(robots.angular3(), WELD_FREE["angular3"]), motors=True)
    assert space.names[-4:] == ("log2_gear1", "log2_gear2", "log2_gear3", "motor_size")
    assert space.bound("log2_gear2") == (-2.0, 2.0) and space.bound("motor_size") == (1.0, 4.0)
    choice = MotorChoice(gear_factor=(0.5, 2.0, 1.0), motor_size=1.5)
    x = space.encode(robots.angular3(), motors=choice)
    assert space.decode(x).motors == MotorChoice(gear_factor=(0.5, 2.0, 1.0), motor_size=1.5)
    assert space.decode(space.encode(robots.angular3())).motors == MotorChoice((1.0, 1.0, 1.0), 1.0)
    x[-1] = 5.0
    with pytest.raises(ValueError, match="motor_size = 5 is outside its bounds"):
        space.check(x)
    plain = CoDesignSpace(DesignSpace(robots.angular3(), WELD_FREE["angular3"]))
    assert plain.decode(plain.encode(robots.angular3())).motors is None
    with pytest.raises(ValueError, match="motors must be True or False"):
        CoDesignSpace(DesignSpace(robots.angular3(), WELD_FREE["angular3"]), motors="yes")
