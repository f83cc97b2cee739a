"""MuJoCo (through mjmanip's MJCF) and the closed forms against Pinocchio and Robotics Toolbox.

Every quantity is compared at >= 20 random configurations per robot, to 1e-9 relative:
site pose, site Jacobian (mj_jacSite), mass matrix (mj_fullM) and bias forces (qfrc_bias,
with and without joint velocity). The oracles are built from the DH table itself
(mjmanip/benchmarks/oracles.py), not from the emitted MJCF.

The stock Robotics Toolbox Puma 560 has two link inertias that are not rigid bodies (link 1
massless with a non-zero inertia; link 3 breaking the triangle inequality, which MuJoCo
rejects). ``mjmanip.model.robots.puma560`` repairs them, and all three models of the comparison are
built from that one repaired table; the test below also checks that the repaired table equals
the toolbox's stock parameters everywhere else.
"""
from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest

from mjmanip.benchmarks.oracles import (NAMES, mujoco_quantities, pinocchio_model, pinocchio_quantities, random_q,
                                        random_robot, rel, rtb_model, rtb_quantities)
from mjmanip.model import robots

RTOL = 1e-9
N_CONFIGS = 20


ROBOT_CASES = [("puma560", None)] + [(f"random-{s}", s) for s in range(6)]


def build(case):
    name, seed = case
    if seed is None:
        return robots.puma560()
    return random_robot(np.random.default_rng(seed))


@pytest.fixture(scope="module", params=ROBOT_CASES, ids=[c[0] for c in ROBOT_CASES])
def setup(request):
    robot = build(request.param)
    model = robot.to_model()
    data = mujoco.MjData(model)
    pin_model, fid = pinocchio_model(robot)
    rtb = rtb_model(robot)
    rng = np.random.default_rng(1234)
    configs = [(random_q(rng, robot), rng.normal(size=robot.n)) for _ in range(N_CONFIGS)]
    return robot, model, data, pin_model, fid, rtb, configs


def test_mujoco_against_pinocchio(setup):
    robot, model, data, pin_model, fid, _, configs = setup
    worst = dict.fromkeys(NAMES, 0.0)
    for q, v in configs:
        ours = mujoco_quantities(model, data, q, v)
        ref = pinocchio_quantities(pin_model, fid, q, v)
        for name, a, b in zip(NAMES, ours, ref):
            worst[name] = max(worst[name], rel(a, b))
    assert max(worst.values()) <= RTOL, worst


def test_mujoco_against_robotics_toolbox(setup):
    robot, model, data, _, _, rtb, configs = setup
    worst = dict.fromkeys(NAMES, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for q, v in configs:
            ours = mujoco_quantities(model, data, q, v)
            ref = rtb_quantities(rtb, q, v)
            for name, a, b in zip(NAMES, ours, ref):
                worst[name] = max(worst[name], rel(a, b))
    assert max(worst.values()) <= RTOL, worst


def test_closed_forms_against_mujoco(setup):
    robot, model, data, _, _, _, configs = setup
    Q = np.array([q for q, _ in configs])
    T_batch, J_batch = robot.fk(Q), robot.jacobian(Q)
    for k, (q, v) in enumerate(configs):
        T, J, *_ = mujoco_quantities(model, data, q, v)
        assert rel(robot.fk(q), T) <= RTOL
        assert rel(robot.jacobian(q), J) <= RTOL
        assert np.array_equal(T_batch[k], robot.fk(q))
        assert np.array_equal(J_batch[k], robot.jacobian(q))


def test_puma_table_is_the_toolbox_one_apart_from_the_repairs():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb

        stock = rtb.models.DH.Puma560()
    ours = robots.puma560()
    for i, (L, S) in enumerate(zip(ours.links, stock.links)):
        assert (L.a, L.d, L.alpha, L.offset) == pytest.approx((S.a, S.d, S.alpha, S.offset), abs=1e-15)
        assert L.qlim == pytest.approx(tuple(S.qlim), abs=1e-12)
        assert L.armature == pytest.approx(S.Jm * S.G**2, rel=1e-12)
        if i == 0:  # repaired: massless turret
            assert S.m == 0 and L.mass == 1e-3
            continue
        assert L.mass == S.m
        np.testing.assert_allclose(L.com, S.r, atol=1e-15)
        if i == 2:  # repaired: triangle inequality (0.066 + 0.0125 < 0.086)
            assert L.inertia_repaired
            assert np.diag(L.inertia) == pytest.approx([0.06975, 0.086, 0.01625], rel=1e-8)
            continue
        np.testing.assert_allclose(L.inertia, S.I, atol=1e-15)


def test_random_robots_cover_the_features():
    """The random chains really exercise prismatic joints, flips, offsets, full inertias, armature."""
    rs = [build(c) for c in ROBOT_CASES[1:]]
    links = [L for r in rs for L in r.links]
    assert any(not L.is_revolute for L in links)
    assert any(L.flip for L in links)
    assert all(abs(L.offset) > 0 for L in links)
    assert any(L.armature > 0 for L in links)
    assert all(np.count_nonzero(L.inertia - np.diag(np.diag(L.inertia))) for L in links)
    assert all(not np.allclose(r.base, np.eye(4)) and not np.allclose(r.tool, np.eye(4)) for r in rs)
