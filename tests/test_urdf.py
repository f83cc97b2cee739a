"""URDF export: Pinocchio's own URDF parser reads what DHRobot.to_urdf writes, and the model it
builds has the MJCF model's forward kinematics, site Jacobian and mass matrix (armature added, as
URDF cannot carry it) to 1e-9, for every predefined robot and random DH chains (prismatic joints,
offsets, flips, full inertias, armature, base and tool)."""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from mjmanip.benchmarks.oracles import mujoco_quantities, random_q, random_robot
from mjmanip.cli import main
from mjmanip.model import robots

pin = pytest.importorskip("pinocchio")

CASES = list(robots.ROBOTS) + [f"random-{s}" for s in range(8)]


def _robot(case: str):
    if case.startswith("random-"):
        return random_robot(np.random.default_rng(100 + int(case.split("-")[1])))
    return robots.get(case)


def _pin_config(model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of joint angles q: a continuous joint is (cos q, sin q)."""
    out = []
    for k, joint in enumerate(model.joints[1:]):
        out += [np.cos(q[k]), np.sin(q[k])] if joint.nq == 2 else [q[k]]
    return np.array(out)


@pytest.mark.parametrize("case", CASES)
def test_urdf_round_trip_through_pinocchio_matches_the_mjcf_model(case):
    robot = _robot(case)
    urdf = robot.to_urdf()
    pm = pin.buildModelFromXML(urdf)
    assert pm.nv == robot.n and [pm.names[j] for j in range(1, pm.njoints)] == [robot.joint_name(i) for i in range(robot.n)]
    pm.armature = np.array([l.armature for l in robot.links])
    pd = pm.createData()
    fid = pm.getFrameId("ee")
    model = robot.to_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q = random_q(rng, robot)
        fk, J, M, _, _ = mujoco_quantities(model, data, q, np.zeros(robot.n))
        qp = _pin_config(pm, q)
        pin.forwardKinematics(pm, pd, qp)
        pin.updateFramePlacements(pm, pd)
        T = pd.oMf[fid]
        np.testing.assert_allclose(T.translation, fk[:3, 3], rtol=0, atol=1e-9 * max(1.0, np.abs(fk[:3, 3]).max()))
        np.testing.assert_allclose(T.rotation, fk[:3, :3], atol=1e-9)
        Jp = pin.computeFrameJacobian(pm, pd, qp, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(Jp, J, rtol=0, atol=1e-9 * max(1.0, np.abs(J).max()))
        Mp = pin.crba(pm, pd, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        np.testing.assert_allclose(Mp, M, rtol=0, atol=1e-9 * np.abs(M).max())


def test_urdf_structure_names_limits_and_dynamics():
    robot = robots.crs_a465()
    root = ET.fromstring(robot.to_urdf())
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert list(joints) == ["base_joint", "joint1", "joint2", "joint3", "ee_joint"]
    j1 = joints["joint1"]
    assert j1.get("type") == "revolute" and j1.find("axis").get("xyz") == "0 0 1"
    lo, hi = (float(j1.find("limit").get(k)) for k in ("lower", "upper"))
    assert (lo, hi) == pytest.approx(tuple(robot.links[0].qlim))
    assert float(j1.find("dynamics").get("damping")) == robot.links[0].damping
    # an unlimited hinge is continuous, a slide prismatic
    scara = ET.fromstring(robots.scara().to_urdf())
    kinds = [j.get("type") for j in scara.iter("joint")]
    assert kinds == ["fixed", "continuous", "continuous", "continuous", "prismatic", "fixed"]
    assert {l.get("name") for l in root.iter("link")} == {"world", "base", "link1", "link2", "link3", "ee"}


def test_model_command_writes_urdf(tmp_path, capsys):
    out = tmp_path / "crs.urdf"
    assert main(["model", "crs_a465", "--format", "urdf", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["format"] == "urdf" and pin.buildModelFromUrdf(str(out)).nv == 3
    assert main(["model", "crs_a465", "--format", "urdf", "--out", str(tmp_path / "crs.xml")]) == 2
    assert "must end in .urdf" in capsys.readouterr().err
