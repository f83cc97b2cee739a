"""Inverse kinematics (mjmanip.kinematics.ik, .dls): DLS/LM and EvoNorm on the thesis robots and tasks.

Task A (weld line, positions, [D] Table 4.2.1) and Task B (tube weld, poses, [D] Table 4.4.22,
converted to metres and radians) as in [D ch. 4]. Every solution is checked against the closed-form
DH forward kinematics (DHRobot.fk), independent of MuJoCo.

Reachability found (and asserted below):

* Task A, positions: angular3 (4 branches), SCARA (2 branches; q3 free), angular6 (redundant:
  a continuum) reach all 5 points; FANUC Arc Mate 100 and Puma 560 reach none (≈ 2 m short).
* Task B, full poses: FANUC and angular6 reach all 5; Puma 560 (with its joint limits) only the
  first (q5's ±100° limit); SCARA (tool axis always vertical) and angular3 (3 DOF) none.
"""
from __future__ import annotations

import numpy as np
import pytest

from mjmanip.model import robots
from mjmanip.kinematics.dls import IKTarget, dls_solve, dls_step, ik_target
from mjmanip.kinematics.ik import IKResult, IKSolver, solve_ik, solve_ik_evonorm
from mjmanip.model.transforms import rpy_to_matrix

from mjmanip.model.tasks import TUBE_WELD as TASK_B, WELD_LINE as TASK_A  # noqa: E402

TOL = 1e-7


def check_solution(robot, res: IKResult, target) -> None:
    """Closed-form FK (numpy DH, not MuJoCo) meets the target within the tolerances."""
    tgt = ik_target(target)
    T = robot.fk(res.q)
    assert np.linalg.norm(T[:3, 3] - tgt.position) <= TOL * 1.01
    assert res.position_error == pytest.approx(np.linalg.norm(T[:3, 3] - tgt.position), abs=1e-12)
    if tgt.rotation is not None:
        c = np.clip((np.trace(tgt.rotation @ T[:3, :3].T) - 1) / 2, -1, 1)
        assert np.arccos(c) <= TOL * 1.01 + 1e-7  # arccos loses half the digits near 0
    lim = robot.qlim
    assert np.all(res.q >= lim[:, 0] - 1e-12) and np.all(res.q <= lim[:, 1] + 1e-12)


@pytest.fixture(scope="module")
def solvers():
    out = {name: (robots.get(name), IKSolver(robots.get(name)))
           for name in ("angular3", "scara", "angular6", "fanuc_arc_mate_100", "puma560")}
    floor6 = robots.angular6(base_height=0.0)  # the tube (z ≈ 0.3 m) is out of reach 3 m up
    out["angular6 on the floor"] = (floor6, IKSolver(floor6))
    return out


# ---------------------------------------------------------------------------------------------
# thesis tasks
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["angular3", "scara", "angular6"])
def test_task_a_positions_reached(solvers, name):
    robot, solver = solvers[name]
    results = solver.solve_many(TASK_A)
    for res, target in zip(results, TASK_A):
        assert res.success and res.status == "converged", res.message
        assert res.orientation_error is None and res.target.kind == "position"
        check_solution(robot, res, target)
    if name == "scara":  # the thesis' IK (Table 4.2.7): q4 = 1 m at every point with the base at 3 m
        assert all(r.q[3] == pytest.approx(1.0, abs=1e-7) for r in results)


@pytest.mark.parametrize("name", ["fanuc_arc_mate_100", "puma560"])
def test_task_a_out_of_reach_for_the_small_arms(solvers, name):
    _, solver = solvers[name]
    for target in TASK_A[[0, 2]]:
        res = solver.solve(target)
        assert not res.success and res.unreachable and res.status == "unreachable"
        assert res.position_error > 1.5 and "unreachable" in res.message and res.solutions == ()


@pytest.mark.parametrize("name", ["fanuc_arc_mate_100", "angular6 on the floor"])
def test_task_b_full_poses_reached(solvers, name):
    robot, solver = solvers[name]
    for res, target in zip(solver.solve_many(TASK_B), TASK_B):
        assert res.success, res.message
        assert res.target.kind == "pose" and res.orientation_error <= TOL
        check_solution(robot, res, target)


def test_task_b_reachability_of_the_other_robots(solvers):
    robot, puma = solvers["puma560"]
    reached = [puma.solve(t, n_starts=32).success for t in TASK_B]
    assert reached == [True, False, False, False, False]  # q5 = ±100° limit
    res = puma.solve(TASK_B[0], n_starts=32)
    check_solution(robot, res, TASK_B[0])
    for name in ("scara", "angular3"):  # orientation out of reach (vertical tool / 3 DOF)
        _, solver = solvers[name]
        res = solver.solve(TASK_B[2])
        assert res.unreachable and res.orientation_error > 0.1
        assert solver.solve(TASK_B[2, :3]).success  # the position alone is reachable


# ---------------------------------------------------------------------------------------------
# random reachable targets
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, kind", [("angular3", "position"), ("scara", "position"),
                                        ("angular6 on the floor", "pose"), ("fanuc_arc_mate_100", "pose"),
                                        ("puma560", "pose")])
def test_random_reachable_targets(solvers, name, kind):
    robot, solver = solvers[name]
    rng = np.random.default_rng(11)
    lo, hi = solver.q_range.T
    solved = 0
    for _ in range(12):
        T = robot.fk(rng.uniform(lo, hi))
        target = T[:3, 3] if kind == "position" else T
        res = solver.solve(target, n_starts=16, seed=int(rng.integers(1 << 30)))
        if res.success:
            solved += 1
            check_solution(robot, res, target)
    assert solved == 12


def test_rpy_and_matrix_targets_agree(solvers):
    _, solver = solvers["fanuc_arc_mate_100"]
    x = TASK_B[1]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rpy_to_matrix(x[3:]), x[:3]
    a, b = solver.solve(x), solver.solve(T)
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    assert isinstance(ik_target(x), IKTarget) and ik_target(x).kind == "pose"


# ---------------------------------------------------------------------------------------------
# branches and joint limits
# ---------------------------------------------------------------------------------------------
def test_angular3_branches(solvers):
    robot, solver = solvers["angular3"]
    res = solver.solve(TASK_A[2], n_starts=24, all_branches=True)
    assert res.success and len(res.solutions) == 4  # shoulder front/back × elbow up/down
    for s in res.solutions:
        check_solution(robot, IKResult(s.q, True, "converged", s.position_error, None, 0, 0, (), 1, "dls",
                                       res.target, ""), TASK_A[2])
    q = np.array([s.q for s in res.solutions])
    assert len({round(np.sin(v), 6) for v in q[:, 2]}) == 2  # elbow: q3 and -q3
    assert len({round(v, 6) for v in np.cos(q[:, 0])}) == 2  # shoulder: q1 and q1 + π
    # the solutions are distinct (no duplicates from the 24 starts)
    d = np.abs(q[:, None] - q[None])
    d = np.minimum(d, 2 * np.pi - d).max(axis=2)
    assert np.all(d[np.triu_indices(4, 1)] > 1e-3)


def test_scara_branches_ignore_the_free_joint(solvers):
    _, solver = solvers["scara"]
    res = solver.solve(TASK_A[0], n_starts=16, all_branches=True)
    assert len(res.solutions) == 2  # elbow left/right; q3 does not move the tool point


def test_joint_limits_respected():
    robot = robots.angular3()
    limited = robot.replace(links=[robot.links[0], robot.links[1], robot.links[2].with_(qlim=(0.05, np.pi))],
                            qhome=[0.0, 0.0, 0.5])
    solver = IKSolver(limited)
    res = solver.solve(TASK_A[2], n_starts=24, all_branches=True)
    assert res.success and len(res.solutions) == 2  # elbow branch q3 < 0 is excluded
    for s in res.solutions:
        assert 0.05 <= s.q[2] <= np.pi
    # a target that needs q3 < 0.05 (nearly stretched arm) is unreachable within the limits
    stretched = robot.fk([0.2, -0.3, 0.01])[:3, 3]
    assert solver.solve(stretched, n_starts=16).unreachable
    assert IKSolver(robot).solve(stretched).success


def test_beyond_reach_reports_best_residual(solvers):
    _, solver = solvers["angular3"]
    res = solver.solve([10.0, 0.0, 3.0])  # 10 m from the base, which stands 3 m up
    assert res.unreachable and res.status == "unreachable"
    assert res.position_error == pytest.approx(4.0, abs=1e-6)  # reach 6 m: the arm points at it
    assert res.q.shape == (3,) and np.all(np.isfinite(res.q)) and res.iterations > 0


def test_warm_start_and_q0(solvers):
    robot, solver = solvers["angular3"]
    first = solver.solve(TASK_A[0])
    nxt = solver.solve(TASK_A[1], q0=first.q, n_starts=1)
    assert nxt.success and nxt.n_starts == 1
    check_solution(robot, nxt, TASK_A[1])


# ---------------------------------------------------------------------------------------------
# batched entry points
# ---------------------------------------------------------------------------------------------
def test_solve_batch_equals_solve_per_target(solvers):
    robot, solver = solvers["fanuc_arc_mate_100"]
    targets = [TASK_B[0], TASK_B[1, :3], TASK_B[2], [9.0, 0.0, 0.0]]  # pose, position, pose, out of reach
    warm = np.array([solver.solve(t).q for t in targets])
    for q0, kw in ((None, {}), (warm, {"n_starts": 4}), (None, {"all_branches": True, "n_starts": 6})):
        batch = solver.solve_batch(targets, q0=q0, seed=7, **kw)
        for i, (res, t) in enumerate(zip(batch, targets)):
            one = solver.solve(t, q0=None if q0 is None else q0[i], seed=7 + i, **kw)
            np.testing.assert_array_equal(res.q, one.q)
            assert (res.success, res.iterations, res.nfev, len(res.solutions)) == \
                   (one.success, one.iterations, one.nfev, len(one.solutions))
            if res.success:
                check_solution(robot, res, t)
    assert not batch[3].success and batch[1].orientation_error is None
    assert solver.solve_batch([]) == []
    with pytest.raises(ValueError, match="q0"):
        solver.solve_batch(targets, q0=np.zeros((2, 6)))
    with pytest.raises(ValueError, match="targets\\[1\\]"):
        solver.solve_batch([TASK_B[0], [np.nan] * 3])


def test_dls_step_and_solve_on_supplied_kinematics():
    rng = np.random.default_rng(3)
    J = rng.standard_normal((5, 3, 3))
    e = rng.standard_normal((5, 3))
    np.testing.assert_allclose(dls_step(J, e, np.full(5, 1e-14)), np.linalg.solve(J, e[..., None])[..., 0],
                               rtol=1e-8, atol=1e-10)  # λ → 0: the Gauss–Newton step
    big = dls_step(J, e, np.full(5, 1e8))  # λ → ∞: a short gradient step
    g = np.einsum("kmi,km->ki", J, e)
    np.testing.assert_allclose(big * 1e8 * np.trace(np.swapaxes(J, 1, 2) @ J, axis1=1, axis2=2)[:, None] / 3, g,
                               rtol=1e-6)
    # a linear "robot" p = A q: every start converges in one undamped-enough step; groups stop together
    A = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.3], [0.1, 0.0, 1.0]])

    def kinematics(Q, rows):
        J6 = np.zeros((len(Q), 6, 3))
        J6[:, :3] = A
        return Q @ A.T, np.broadcast_to(np.eye(3), (len(Q), 3, 3)), J6

    target = np.array([0.3, -0.2, 0.5])
    Q0 = rng.uniform(-1, 1, (6, 3))
    lim = np.full(3, np.inf)
    res = dls_solve(kinematics, Q0, np.tile(target, (6, 1)), lower=-lim, upper=lim)
    assert res.converged.all() and res.orientation_error is None and res.nfev == 6 + res.iterations.sum()
    np.testing.assert_allclose(res.q, np.tile(np.linalg.solve(A, target), (6, 1)), atol=1e-7)
    grouped = dls_solve(kinematics, Q0, np.tile(target, (6, 1)), lower=-lim, upper=lim, group=[0, 0, 0, 1, 1, 1])
    assert grouped.iterations.max() <= res.iterations.max()
    with pytest.raises(ValueError, match="position"):
        dls_solve(kinematics, Q0, target, lower=-lim, upper=lim)


def test_refresh_after_editing_the_model_in_place():
    from mjmanip import design as D
    from mjmanip.model.mjcf import to_model

    space = D.DesignSpace(robots.scara(), {"a?": (0.5, 3.5), "d?": (-1, 3)})
    editor = D.ModelEditor(space)
    solver = IKSolver(editor.model)
    fixed = IKSolver(editor.model, q_range=solver.q_range, orientation_weight=0.7)
    x = space.encode(space.template, clip=True) * 0.6 + 0.2
    editor.set(x)
    fresh = IKSolver(to_model(space.decode(x), scene=False))
    assert solver.chain_length != pytest.approx(fresh.chain_length)  # stale until refreshed
    solver.refresh()
    fixed.refresh()
    assert solver.chain_length == pytest.approx(fresh.chain_length, rel=1e-12)
    np.testing.assert_allclose(solver.q_range, fresh.q_range, rtol=1e-12)
    assert solver.orientation_weight == pytest.approx(fresh.orientation_weight, rel=1e-12)
    assert fixed.orientation_weight == 0.7 and fixed.chain_length == solver.chain_length  # explicit values kept
    target = fresh.fk(np.array([0.4, -0.9, 0.3, 0.5]))[:3, 3]
    res = solver.solve(target)
    assert res.success and np.linalg.norm(fresh.fk(res.q)[:3, 3] - target) <= 1e-7


# ---------------------------------------------------------------------------------------------
# EvoNorm IK
# ---------------------------------------------------------------------------------------------
def test_evonorm_ik_reaches_small_errors_on_a_3dof_target(solvers):
    robot, solver = solvers["angular3"]
    res = solver.solve_evonorm(TASK_A[2], pop_size=60, generations=300, seed=3, tol_position=1e-6)
    assert res.method == "evonorm" and res.success, res.message
    assert res.position_error <= 1e-6 and res.nfev <= 60 * 300
    assert np.linalg.norm(robot.fk(res.q)[:3, 3] - TASK_A[2]) <= 1e-6
    # several runs find several branches
    multi = solver.solve_evonorm(TASK_A[2], n_runs=4, seed=0, tol_position=1e-6)
    assert multi.success and len(multi.solutions) >= 2 and multi.n_starts == 4


def test_evonorm_ik_reports_unreachable(solvers):
    _, solver = solvers["angular3"]
    res = solve_ik_evonorm(robots.angular3(), [10.0, 0.0, 3.0], generations=60, seed=0)
    assert res.unreachable and res.position_error == pytest.approx(4.0, abs=1e-2)
    assert isinstance(solver.solve_evonorm(TASK_A[0], generations=5), IKResult)


# ---------------------------------------------------------------------------------------------
# bad inputs
# ---------------------------------------------------------------------------------------------
def test_bad_inputs_name_the_parameter(solvers):
    _, solver = solvers["angular3"]
    with pytest.raises(ValueError, match="target.*shape"):
        solver.solve([1.0, 2.0, 3.0, 4.0, 5.0])
    with pytest.raises(ValueError, match="target.*finite"):
        solver.solve([1.0, np.nan, 2.0])
    with pytest.raises(ValueError, match="target.*rigid"):
        solver.solve(np.ones((4, 4)))
    with pytest.raises(ValueError, match="target"):
        solver.solve("up")
    with pytest.raises(ValueError, match="q0"):
        solver.solve(TASK_A[0], q0=[0.0, 0.0])
    with pytest.raises(ValueError, match="q0"):
        solver.solve(TASK_A[0], q0=[0.0, np.inf, 0.0])
    with pytest.raises(ValueError, match="n_starts"):
        solver.solve(TASK_A[0], n_starts=0)
    with pytest.raises(ValueError, match="tol_position"):
        solver.solve(TASK_A[0], tol_position=-1.0)
    with pytest.raises(ValueError, match="max_iter"):
        solver.solve(TASK_A[0], max_iter=2.5)
    with pytest.raises(ValueError, match="targets\\[1\\]"):
        solver.solve_many([TASK_A[0], [np.nan] * 3])
    with pytest.raises(ValueError, match="pop_size"):
        solver.solve_evonorm(TASK_A[0], pop_size=0)
    with pytest.raises(ValueError, match="q_range"):
        IKSolver(robots.angular3(), q_range=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="orientation_weight"):
        IKSolver(robots.angular3(), orientation_weight=0.0)
    with pytest.raises(ValueError, match="site"):
        IKSolver(robots.angular3(), site="flange")
    with pytest.raises(ValueError, match="robot"):
        solve_ik(None, TASK_A[0])
