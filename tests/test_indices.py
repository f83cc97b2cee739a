"""Performance indices (mjmanip.kinematics.indices, .index_evaluator) against Robotics Toolbox, Pinocchio and closed forms.

* kinematic indices vs roboticstoolbox ``manipulability`` (yoshikawa, invcondition, minsingular)
  on its Puma 560 and on random chains (tests/oracles.py), for position and pose rows;
* the planar 2-link arm's closed forms (KM = |a1 a2 sin q2|, σ's, Frobenius CN);
* dynamic indices from Pinocchio's CRBA mass matrix (armature included);
* singular configurations: exact 0 / inf, no NaN, no RuntimeWarning;
* homogenisation: the fitted L minimises the condition number over the task poses;
* a batch equals the loop over its poses.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from mjmanip import DHRobot, Link
from mjmanip.model import robots
from mjmanip.kinematics.homogenization import characteristic_length
from mjmanip.kinematics.index_evaluator import IndexEvaluator, evaluate_indices
from mjmanip.kinematics.indices import (INDICES, THESIS_INDICES, condition_number, dynamic_isotropy,
                                       dynamic_manipulability, homogenize, kinematic_manipulability,
                                       min_singular_value, singular_values, task_rows)
from mjmanip.benchmarks.oracles import pinocchio_model, pinocchio_quantities, random_q, random_robot

RTOL = 1e-9


@pytest.fixture(scope="module")
def rtb():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox

    return roboticstoolbox


def rel(a, b) -> float:
    return float(abs(a - b) / max(abs(b), 1e-300))


def two_link(a1: float = 1.0, a2: float = 0.7) -> DHRobot:
    return DHRobot([Link(a=a1, mass=1.0, com=(-a1 / 2, 0, 0)), Link(a=a2, mass=0.5, com=(-a2 / 2, 0, 0))],
                   name="planar2")


# ---------------------------------------------------------------------------------------------
# Robotics Toolbox
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rows, axes", [("pose", "all"), ("position", "trans")])
def test_puma560_against_rtb_manipulability(rtb, rows, axes):
    stock = rtb.models.DH.Puma560()
    ev = IndexEvaluator(robots.puma560(), rows=rows, indices=("km", "cn", "sv", "fm"))
    rng = np.random.default_rng(1)
    Q = np.array([random_q(rng, robots.puma560()) for _ in range(25)])
    rep = ev.evaluate(Q)
    worst = {}
    for k, q in enumerate(Q):
        km = stock.manipulability(q, method="yoshikawa", axes=axes)
        inv_cn = stock.manipulability(q, method="invcondition", axes=axes)
        sv = stock.manipulability(q, method="minsingular", axes=axes)
        for name, ours, ref in (("km", rep["km"][k], km), ("cn", 1 / rep["cn"][k], inv_cn),
                                ("sv", rep["sv"][k], sv), ("fm", 1 / rep["fm"][k], km)):
            worst[name] = max(worst.get(name, 0.0), rel(ours, ref))
    assert max(worst.values()) < RTOL, worst


@pytest.mark.parametrize("seed", range(5))
def test_random_robots_against_rtb(rtb, seed):
    from mjmanip.benchmarks.oracles import rtb_model

    rng = np.random.default_rng(100 + seed)
    robot = random_robot(rng, n=int(rng.integers(6, 8)))  # n >= 6: pose rows are not over-determined
    r = rtb_model(robot)
    S = r.mjmanip_signs  # the toolbox model is built unflipped: q_rtb = S q (indices invariant)
    for rows, axes in (("pose", "all"), ("position", "trans")):
        if rows == "pose" and robot.kinds.count("R") < 3:
            continue  # singular for the pose everywhere: ours is exactly 0, the toolbox's round-off
        ev = IndexEvaluator(robot, rows=rows, indices=("km", "cn", "sv"))
        for _ in range(8):
            q = random_q(rng, robot)
            km, cn, sv = ev.values(q)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                assert rel(km, r.manipulability(S * q, method="yoshikawa", axes=axes)) < 1e-8
                assert rel(1 / cn, r.manipulability(S * q, method="invcondition", axes=axes)) < 1e-8
                assert rel(sv, r.manipulability(S * q, method="minsingular", axes=axes)) < 1e-8


# ---------------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------------
def test_planar_two_link_closed_forms():
    a1, a2 = 1.0, 0.7
    ev = IndexEvaluator(two_link(a1, a2), rows=(0, 1), indices=("km", "fm", "cn", "cn_fro", "sv"))
    assert ev.rows == (0, 1) and "vx" in ev.rows_label
    rng = np.random.default_rng(2)
    for q1, q2 in rng.uniform(-3, 3, (20, 2)):
        if abs(np.sin(q2)) < 0.05:
            continue
        D = a1 * a2 * np.sin(q2)  # det J
        T = a1**2 + 2 * a2**2 + 2 * a1 * a2 * np.cos(q2)  # ‖J‖_F²
        s_max = np.sqrt((T + np.sqrt(T**2 - 4 * D**2)) / 2)
        s_min = abs(D) / s_max
        km, fm, cn, cnf, sv = ev.values([q1, q2])
        assert km == pytest.approx(abs(D), rel=RTOL)
        assert fm == pytest.approx(1 / abs(D), rel=RTOL)
        assert cn == pytest.approx(s_max / s_min, rel=RTOL)
        assert cnf == pytest.approx(T / (2 * abs(D)), rel=RTOL)  # sqrt(T · T/D²) / m, m = 2
        assert sv == pytest.approx(s_min, rel=RTOL)


def test_array_functions_on_known_matrices():
    J = np.diag([3.0, 2.0, 0.5])
    assert condition_number(J) == pytest.approx(6.0)
    assert condition_number(J, norm="fro") == pytest.approx(np.sqrt(13.25 * (1 / 9 + 1 / 4 + 4)) / 3)
    assert kinematic_manipulability(J) == pytest.approx(3.0)
    assert min_singular_value(J) == pytest.approx(0.5)
    M = np.diag([1.0, 2.0, 4.0])
    assert dynamic_manipulability(J, M) == pytest.approx(3.0 / 8.0)  # Π σ(J M⁻¹) = det J / det M
    # σ = tr(M²)/tr(M) = 5/3 for diag(1, 2): E = diag(-2/5, 1/5) → WI = ½ (4 + 1)/25
    assert dynamic_isotropy(np.diag([1.0, 2.0])) == pytest.approx(0.1)
    assert dynamic_isotropy(2.5 * np.eye(4)) == 0.0
    # off-diagonal entries count once (upper triangle), weights apply per entry
    M2 = np.array([[2.0, 1.0], [1.0, 2.0]])
    sigma = 10.0 / 4.0
    e = np.array([(2 - sigma) / sigma, 1 / sigma, (2 - sigma) / sigma])
    assert dynamic_isotropy(M2) == pytest.approx(0.5 * e @ e)
    assert dynamic_isotropy(M2, W=[1, 0, 1]) == pytest.approx(0.5 * (e[0] ** 2 + e[2] ** 2))
    assert singular_values(np.ones((3, 2))).tolist() == pytest.approx([np.sqrt(6), 0.0, 0.0])


# ---------------------------------------------------------------------------------------------
# dynamics: Pinocchio
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["puma560", "planar2", "random-0", "random-1", "random-2"])
def test_dynamic_indices_against_pinocchio(case):
    if case == "puma560":
        robot = robots.puma560()
    elif case == "planar2":
        robot = two_link()
    else:
        robot = random_robot(np.random.default_rng(int(case[-1])))
    rows = (0, 1) if case == "planar2" else "position"
    model, fid = pinocchio_model(robot)
    ev = IndexEvaluator(robot, rows=rows, indices=("dm", "wi", "km"))
    idx, _ = task_rows(rows)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = random_q(rng, robot)
        _, J, M, _, _ = pinocchio_quantities(model, fid, q, np.zeros(robot.n))
        Jt = J[list(idx)]
        np.testing.assert_allclose(ev.mass_matrix(q), M, rtol=1e-9, atol=1e-12 * np.abs(M).max())
        dm, wi, km = ev.values(q)
        # reference values straight from the definitions, with Pinocchio's J and M
        ref_dm = np.sqrt(abs(np.linalg.det(Jt @ np.linalg.inv(M.T @ M) @ Jt.T))) if len(idx) <= robot.n else 0.0
        sigma = np.trace(M @ M) / np.trace(M)
        E = (M - sigma * np.eye(robot.n)) / sigma
        e = E[np.triu_indices(robot.n)]
        assert wi == pytest.approx(0.5 * e @ e, rel=1e-9)
        if ref_dm == 0.0:
            assert dm == 0.0 and km == 0.0
        else:
            assert dm == pytest.approx(ref_dm, rel=1e-7)


# ---------------------------------------------------------------------------------------------
# singular configurations
# ---------------------------------------------------------------------------------------------
SINGULAR = [
    ("planar2 stretched", two_link(), (0, 1), [0.4, 0.0]),
    ("planar2 folded", two_link(), (0, 1), [-1.2, np.pi]),
    ("angular3 elbow", robots.angular3(), "position", [0.3, -0.7, 0.0]),
    # tip on the z0 axis (cos q2 + cos(q2 + q3) = 0 with equal links): shoulder singularity
    ("angular3 over the base axis", robots.angular3(), "position", [0.3, -np.pi / 2 + 0.4, -0.8]),
    ("puma560 wrist", robots.puma560(), "pose", [0.2, 0.5, -1.0, 0.3, 0.0, 0.7]),
    ("angular3 pose rows (n < m)", robots.angular3(), "pose", [0.3, 0.2, 0.9]),
]


@pytest.mark.parametrize("label, robot, rows, q", SINGULAR, ids=[s[0] for s in SINGULAR])
def test_singular_configurations_are_exact_and_silent(label, robot, rows, q):
    if "over the base" in label:
        assert np.linalg.norm(robot.fk(q)[:2, 3]) < 1e-12
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rep = IndexEvaluator(robot, rows=rows).evaluate(q)
    v = rep.as_dict()
    assert v["km"][0] == 0.0 and v["sv"][0] == 0.0 and v["dm"][0] == 0.0
    assert v["cn"][0] == np.inf and v["cn_fro"][0] == np.inf and v["fm"][0] == np.inf
    assert v["cn_h"][0] == np.inf and v["cn_fro_h"][0] == np.inf
    assert np.all(np.isfinite(v["wi"])) and not np.any(np.isnan(rep.values))


def test_near_singular_is_finite_and_continuous():
    ev = IndexEvaluator(two_link(), rows=(0, 1), indices=("km", "cn", "fm"))
    for q2 in (1e-3, 1e-6, 1e-9):
        km, cn, fm = ev.values([0.4, q2])
        assert km == pytest.approx(0.7 * np.sin(q2), rel=1e-6)
        assert np.isfinite(cn) and cn > 1e2
        assert fm == pytest.approx(1 / km)


def test_zero_jacobian_and_functions_are_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Z = np.zeros((2, 3, 3))
        assert condition_number(Z).tolist() == [np.inf, np.inf]
        assert condition_number(Z, norm="fro").tolist() == [np.inf, np.inf]
        assert kinematic_manipulability(Z).tolist() == [0.0, 0.0]


# ---------------------------------------------------------------------------------------------
# homogenisation
# ---------------------------------------------------------------------------------------------
def _task_b_poses():
    from mjmanip.kinematics.ik import IKSolver

    solver = IKSolver(robots.fanuc_arc_mate_100())
    tb = np.array([(600, 0, 302.5, 0, 89, 0), (598.23, 0, 301.76, 0, 45, 0), (597.5, 0, 300, 0, 0, 0),
                   (598.23, 0, 298.23, 0, -45, 0), (600, 0, 297.5, 0, -89, 0)], float)
    tb[:, :3] /= 1000
    tb[:, 3:] = np.deg2rad(tb[:, 3:])
    res = solver.solve_many(tb)
    assert all(r.success for r in res)
    return np.array([r.q for r in res])


@pytest.mark.parametrize("index", ["cn", "cn_fro"])
def test_characteristic_length_minimises_the_condition_number(index):
    robot = robots.fanuc_arc_mate_100()
    Q = _task_b_poses()
    ev = IndexEvaluator(robot, rows="pose", indices=(index, index + "_h"))
    cl = ev.fit_length(Q, index=index)
    assert cl.effective and cl.bounds[0] < cl.L < cl.bounds[1] and cl.n_singular == 0
    J = ev.jacobian(Q)
    norm = "2" if index == "cn" else "fro"

    def mean_cn(L):
        return float(np.mean(condition_number(homogenize(J, L), norm=norm)))

    assert cl.value == pytest.approx(mean_cn(cl.L), rel=1e-12)
    grid = np.geomspace(cl.bounds[0], cl.bounds[1], 2001)
    assert cl.value <= min(mean_cn(L) for L in grid) * (1 + 1e-9)
    assert cl.value < mean_cn(1.0)  # homogenising helps against metres
    # the evaluator's cn_h with L="fit" uses exactly this L
    rep = ev.evaluate(Q)
    assert rep.lengths[index + "_h"].L == pytest.approx(cl.L, rel=1e-12)
    assert np.mean(rep[index + "_h"]) == pytest.approx(cl.value, rel=1e-12)
    assert np.all(rep[index + "_h"] >= 1.0)


def test_homogenisation_only_where_units_are_mixed():
    # all-revolute, position rows: units already homogeneous → L has no effect, cn_h == cn
    rng = np.random.default_rng(4)
    robot = robots.angular3()
    Q = rng.uniform(-2, 2, (5, 3))
    rep = IndexEvaluator(robot, rows="position").evaluate(Q)
    assert not rep.lengths["cn_h"].effective and rep.lengths["cn_h"].L == 1.0
    np.testing.assert_array_equal(rep["cn_h"], rep["cn"])
    # SCARA (RRRP), position rows: revolute columns in m/rad, the prismatic one in m/m → mixed
    scara = robots.scara()
    Qs = np.column_stack([rng.uniform(-2, 2, (5, 3)), rng.uniform(0.5, 2.5, 5)])
    ev = IndexEvaluator(scara, rows=(0, 1, 2), indices=("cn", "cn_h"))
    cl = ev.fit_length(Qs)
    assert cl.effective
    J = ev.jacobian(Qs)
    Jh = homogenize(J, cl.L, ev.prismatic)
    np.testing.assert_allclose(Jh[:, :3, :3], J[:, :3, :3] / cl.L)  # revolute columns: ÷ L
    np.testing.assert_allclose(Jh[:, :3, 3], J[:, :3, 3])  # prismatic: (÷ L) × L


# ---------------------------------------------------------------------------------------------
# evaluator behaviour
# ---------------------------------------------------------------------------------------------
def test_batch_equals_loop_and_registry_functions():
    robot = robots.fanuc_arc_mate_100()
    ev = IndexEvaluator(robot, rows="pose", L=0.3)
    rng = np.random.default_rng(5)
    Q = rng.uniform(-2, 2, (7, 6))
    batch = ev.values(Q)
    loop = np.array([ev.values(q) for q in Q])
    np.testing.assert_allclose(batch, loop, rtol=1e-14, atol=0)  # einsum may reorder sums by 1 ulp
    rep = ev.evaluate(Q)
    np.testing.assert_array_equal(rep.values, batch)
    J6, M = ev.jacobian(Q), ev.mass_matrix(Q)
    for name, spec in INDICES.items():
        assert spec.better in ("higher", "lower") and spec.symbol
        Jt = homogenize(J6, 0.3) if spec.homogenized else J6
        np.testing.assert_allclose(spec.function(Jt, M), rep[name], rtol=1e-12)
    assert rep.rows_label.startswith("pose") and "geometric" in rep.jacobian
    assert INDICES["km"].is_better(2.0, 1.0) and INDICES["cn"].is_better(1.0, 2.0)
    table = rep.table()
    assert table.count("\n") == 8 and "KM (max)" in table and "CN (min)" in table


def test_values_from_supplied_jacobians_batched_over_groups():
    robot = robots.scara()  # revolute + prismatic: cn_h fits L
    ev = IndexEvaluator(robot, rows="position")
    rng = np.random.default_rng(9)
    Q = rng.uniform(-2, 2, (3, 4, 4))  # 3 groups (e.g. designs) of 4 poses
    J6, M = ev.jacobian(Q.reshape(-1, 4)), ev.mass_matrix(Q.reshape(-1, 4))
    np.testing.assert_array_equal(ev.values_from(J6, M), ev.values(Q.reshape(-1, 4)))  # the same code path
    grouped = ev.values_from(J6.reshape(3, 4, 6, 4), M.reshape(3, 4, 4, 4))
    assert grouped.shape == (3, 4, len(ev.names))
    for g in range(3):  # each group fits its own characteristic length
        np.testing.assert_allclose(grouped[g], ev.evaluate(Q[g]).values, rtol=1e-12)
    fixed = ev.values_from(J6, M, L=0.5)
    np.testing.assert_allclose(fixed, ev.evaluate(Q.reshape(-1, 4), L=0.5).values, rtol=1e-12)
    kin = IndexEvaluator(robot, rows="position", indices=("km", "cn"))
    np.testing.assert_array_equal(kin.values_from(J6), kin.values(Q.reshape(-1, 4)))  # no M needed
    with pytest.raises(ValueError, match="M is needed"):
        ev.values_from(J6)
    with pytest.raises(ValueError, match="J must have shape"):
        ev.values_from(J6[:, :3], M)
    with pytest.raises(ValueError, match="M must have shape"):
        ev.values_from(J6, M[:-1])
    with pytest.raises(ValueError, match="finite"):
        ev.values_from(np.full_like(J6, np.nan), M)
    with pytest.raises(ValueError, match="L"):
        ev.values_from(J6, M, L=0.0)


def test_thesis_subset_and_single_pose_shape():
    ev = IndexEvaluator(robots.angular3(), indices=THESIS_INDICES)
    v = ev.values([0.3, -0.5, 1.0])
    assert v.shape == (6,) and ev.names == THESIS_INDICES
    assert v[THESIS_INDICES.index("fm")] == pytest.approx(1 / v[THESIS_INDICES.index("km")])


def test_analytic_jacobian_matches_closed_form():
    robot = robots.fanuc_arc_mate_100()
    ev = IndexEvaluator(robot, rows="pose", jacobian="analytic")
    rng = np.random.default_rng(6)
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 6)
        np.testing.assert_allclose(ev.jacobian(q), robot.jacobian(q, kind="analytic"), atol=1e-12)
    assert "analytic" in ev.evaluate(q).jacobian


def test_jacobian_and_mass_matrix_match_mj_forward():
    import mujoco

    from mjmanip.util.compat import full_inertia

    robot = random_robot(np.random.default_rng(7), n=6)
    ev = IndexEvaluator(robot, rows="pose")
    q = random_q(np.random.default_rng(8), robot)
    d = mujoco.MjData(ev.model)
    d.qpos[:] = q
    mujoco.mj_forward(ev.model, d)
    jp, jr = np.zeros((3, 6)), np.zeros((3, 6))
    mujoco.mj_jacSite(ev.model, d, jp, jr, ev.site_id)
    np.testing.assert_array_equal(ev.jacobian(q), np.vstack([jp, jr]))
    np.testing.assert_array_equal(ev.mass_matrix(q), full_inertia(ev.model, d))


def test_bad_inputs_name_the_parameter():
    robot = robots.angular3()
    with pytest.raises(ValueError, match="rows"):
        IndexEvaluator(robot, rows="wrist")
    with pytest.raises(ValueError, match="rows"):
        IndexEvaluator(robot, rows=(0, 7))
    with pytest.raises(ValueError, match="indices"):
        IndexEvaluator(robot, indices=("km", "nope"))
    with pytest.raises(ValueError, match="L"):
        IndexEvaluator(robot, L=-1.0)
    with pytest.raises(ValueError, match="jacobian"):
        IndexEvaluator(robot, jacobian="numeric")
    with pytest.raises(ValueError, match="site"):
        IndexEvaluator(robot, site="tool0")
    with pytest.raises(ValueError, match="robot"):
        IndexEvaluator("angular3")
    ev = IndexEvaluator(robot)
    with pytest.raises(ValueError, match="q"):
        ev.values([0.1, 0.2])
    with pytest.raises(ValueError, match="q"):
        ev.values([0.1, np.nan, 0.2])
    with pytest.raises(ValueError, match="J"):
        condition_number(np.array([[1.0, np.inf]]))
    with pytest.raises(ValueError, match="norm"):
        condition_number(np.eye(2), norm="1")
    with pytest.raises(ValueError, match="M"):
        dynamic_manipulability(np.eye(2), np.eye(3))
    with pytest.raises(ValueError, match="W"):
        dynamic_isotropy(np.eye(2), W=np.ones(4))
    with pytest.raises(ValueError, match="index"):
        characteristic_length(np.ones((6, 3)), index="km")
    with pytest.raises(ValueError, match="bounds"):
        characteristic_length(np.ones((6, 3)), bounds=(1.0, 0.5))


def test_one_shot_helper():
    rep = evaluate_indices(robots.scara(), [0.3, 1.0, 0.0, 1.0], rows="position", indices=("km",))
    # SCARA position rows: KM = |a1 a2 sin q2| × |dz/dq4| = 9 sin(1)
    assert rep["km"][0] == pytest.approx(9 * np.sin(1.0), rel=1e-12)


def test_thesis_condition_number_reproduces_table_4_2_6():
    """At the thesis' own IK solutions ([D] Tables 4.2.5, 4.2.7) the reconstructed thesis CN gives its
    printed CN column: exactly (4 digits) for the 3-DOF arm, within 0.7 % for the SCARA."""
    from mjmanip.kinematics.homogenization import thesis_condition_number

    q3 = np.deg2rad([[18.435, 321.1057, 112.8854], [30.96, 319.84, 118.17], [45, 319.47, 120],
                     [59.0362, 319.8425, 118.1786], [71.565, 73.9911, 247.1146]])
    printed = [0.5708, 0.5556, 0.5516, 0.5556, 0.5708]
    J = IndexEvaluator(robots.angular3(), rows="pose").jacobian(q3)
    np.testing.assert_allclose(thesis_condition_number(J), printed, atol=6e-5)
    qs = np.column_stack([np.deg2rad([[76.628, 243.6122, 63.054], [91.89, 238.14, 217.45],
                                      [106.87, 236.25, 352.31], [119.96, 238.14, 349.16],
                                      [129.75, 243.61, 215.03]]), np.ones(5)])
    J = IndexEvaluator(robots.scara(), rows="pose").jacobian(qs)
    np.testing.assert_allclose(thesis_condition_number(J), [1.1878, 1.158, 1.148, 1.158, 1.187], rtol=7e-3)
    # and it is not a condition number: it drops below 1, down to 1/2 for three joints
    assert np.all(thesis_condition_number(J) < condition_number(J[:, :3]))


def test_thesis_condition_number_against_table_4_2_10():
    """The 6-DOF arm at [D] Table 4.2.9's joint solutions, analytic Jacobian: [D] Table 4.2.10's CN
    column within 4.2 % (measured: 0.86, 1.39, 4.15, 3.51, 0.29 % at points 1–5)."""
    from mjmanip.kinematics.homogenization import thesis_condition_number

    q = np.deg2rad([[237.071, 337.103, 20.412, 16.82, 136.49, 0], [353.4604, 23.378, 156.13, 188.58, 179.707, 334.599],
                    [252.34, 158.48, 150.7, 171.6, 17.74, 359.8], [267.39, 158.59, 152.61, 4.46, 340.05, 2.01],
                    [285.12, 155.70, 156.69, 290.09, 66.78, 122.8]])
    printed = np.array([1.7743, 179.98, 3.691, 3.519, 1.88])
    J = IndexEvaluator(robots.angular6(), rows="pose", jacobian="analytic").jacobian(q)
    rel = np.abs(thesis_condition_number(J) - printed) / printed
    assert rel.max() < 0.042 and rel.argmax() == 2


# ---------------------------------------------------------------------------------------------
# unit consistency: every length × 1000
# ---------------------------------------------------------------------------------------------
def _scaled(robot, s: float):
    """The robot with every length × s and the masses kept: DH lengths, prismatic offsets and
    limits, COMs, base and tool translations; inertias and revolute armatures × s²."""
    links = []
    for l in robot.links:
        rev = l.is_revolute
        links.append(l.with_(d=l.d * s, a=l.a * s, offset=l.offset if rev else l.offset * s,
                             qlim=l.qlim if (rev or l.qlim is None) else (l.qlim[0] * s, l.qlim[1] * s),
                             com=np.asarray(l.com) * s, inertia=np.asarray(l.inertia) * s * s,
                             armature=l.armature * (s * s if rev else 1.0)))
    base, tool = robot.base.copy(), robot.tool.copy()
    base[:3, 3] *= s
    tool[:3, 3] *= s
    return robot.replace(links=links, base=base, tool=tool)


@pytest.mark.parametrize("case", ["weld-line", "tube-weld"])
def test_scaling_every_length_by_1000_leaves_the_verdict_indices_unchanged(case):
    """Robots and task in millimetres instead of metres: the indices a comparison rests on do not
    change (to 1e-9), but for dm_h, which is (kg·m²)^−m and changes by exactly s^−2m for every
    robot alike. On an all-revolute position task the raw indices are the verdict ones; they
    change by the documented powers of s; where units mix the raw ones do not follow any power."""
    from mjmanip.design import evaluate_robot
    from mjmanip.kinematics.indices import HOMOGENIZED_INDICES, mixes_units, verdict_indices
    from mjmanip.model.tasks import TUBE_WELD, WELD_LINE

    s = 1000.0
    task, rows, names = ((WELD_LINE, "position", ("angular3", "scara", "angular6")) if case == "weld-line"
                         else (TUBE_WELD, "pose", ("fanuc_arc_mate_100", "puma560")))
    m = 3 if rows == "position" else 6
    chain = {nm: robots.get(nm) for nm in names}
    mixed = any(mixes_units(rows, [not l.is_revolute for l in r.links]) for r in chain.values())
    verdict = verdict_indices(rows, mixed=mixed)
    assert verdict == HOMOGENIZED_INDICES  # the SCARA's prismatic joint, or the pose rows
    powers = {nm: 0.0 for nm in verdict} | {"dm_h": -2.0 * m}
    best = {}
    for nm, robot in chain.items():
        q = evaluate_robot(robot, task, n_starts=4).q[0]
        big = _scaled(robot, s)
        qs = q * np.where([l.is_revolute for l in robot.links], 1.0, s)
        np.testing.assert_allclose(big.fk(qs)[:, :3, 3], robot.fk(q)[:, :3, 3] * s, rtol=1e-12, atol=1e-9)
        names_all = verdict + THESIS_INDICES
        a = IndexEvaluator(robot, rows=rows, indices=names_all).evaluate(q)
        b = IndexEvaluator(big, rows=rows, indices=names_all).evaluate(qs)
        for ix in verdict:
            np.testing.assert_allclose(b[ix], a[ix] * s ** powers[ix], rtol=1e-9, err_msg=f"{nm} {ix}")
            assert b.lengths[ix].L == pytest.approx(a.lengths[ix].L * (s if a.lengths[ix].how != "no effect" else 1),
                                                    rel=1e-9)
        best[nm] = {ix: (a[ix], b[ix]) for ix in verdict}
        if rows == "position" and robot.kinds == "R" * robot.n:  # raw indices: pure powers of s
            for ix, pw in {"cn": 0, "wi": 0, "km": m, "fm": -m, "sv": 1, "dm": -m}.items():
                np.testing.assert_allclose(b[ix], a[ix] * s ** pw, rtol=1e-9, err_msg=f"{nm} raw {ix}")
        elif "P" in robot.kinds:  # the raw CN of the SCARA changes with the unit: not a verdict index
            assert np.max(np.abs(b["cn"] / a["cn"] - 1.0)) > 0.01
    # and so the verdict — the best robot per pose and index — is the same in metres and millimetres
    for ix in verdict:
        pick = np.argmin if INDICES[ix].better == "lower" else np.argmax
        A = np.array([best[nm][ix][0] for nm in names])
        B = np.array([best[nm][ix][1] for nm in names])
        np.testing.assert_array_equal(pick(A, axis=0), pick(B, axis=0))


def test_homogenised_indices_use_jbar_and_mbar_with_one_length():
    from mjmanip.kinematics.indices import (HOMOGENIZED_INDICES, dynamic_manipulability, homogenize_mass,
                                            kinematic_manipulability, mixes_units, verdict_indices)

    assert not mixes_units("position", [False] * 3) and not mixes_units("orientation")
    assert mixes_units("pose") and mixes_units("position", [False, False, False, True])
    assert mixes_units("orientation", [False, True])  # M mixes kg·m² and kg
    assert verdict_indices("position", [False] * 6) == THESIS_INDICES
    assert verdict_indices("position", [False] * 6, mixed=True) == HOMOGENIZED_INDICES
    assert verdict_indices("pose") == HOMOGENIZED_INDICES
    scara = robots.scara()
    rng = np.random.default_rng(11)
    Q = np.column_stack([rng.uniform(-2, 2, (6, 3)), rng.uniform(0.5, 2.5, 6)])
    ev = IndexEvaluator(scara, rows="position", indices=HOMOGENIZED_INDICES + ("wi",))
    rep = ev.evaluate(Q)
    L = rep.lengths["km_h"]
    assert L.how == "fitted" and L.index == "cn_fro" and rep.mixed_units
    assert all(rep.lengths[nm] is L for nm in ("fm_h", "sv_h", "dm_h", "wi_h"))  # one L for J̄ and M̄
    J, M = ev.jacobian(Q), ev.mass_matrix(Q)
    Jh, Mh = homogenize(J, L.L, ev.prismatic)[:, :3], homogenize_mass(M, L.L, ev.prismatic)
    np.testing.assert_allclose(Mh[:, 3, 3], M[:, 3, 3] * L.L ** 2)  # the slide's kg → kg·m²
    np.testing.assert_allclose(Mh[:, :3, 3], M[:, :3, 3] * L.L)
    np.testing.assert_allclose(rep["km_h"], kinematic_manipulability(Jh), rtol=1e-12)
    np.testing.assert_allclose(rep["dm_h"], dynamic_manipulability(Jh, Mh), rtol=1e-12)
    np.testing.assert_allclose(rep["wi_h"], dynamic_isotropy(Mh), rtol=1e-12)
    assert np.all(np.abs(rep["wi_h"] / rep["wi"] - 1) > 1e-3)  # the raw WI mixes kg and kg·m²
    # all-revolute position rows: no L changes any CN, so J̄ uses the RMS lever arm (dimensionless KM)
    a3 = IndexEvaluator(robots.angular3(), rows="position", indices=("km", "km_h", "cn_h")).evaluate(Q[:, :3])
    assert a3.lengths["km_h"].how == "lever arm" and a3.lengths["cn_h"].how == "no effect"
    np.testing.assert_allclose(a3["km_h"], a3["km"] / a3.lengths["km_h"].L ** 3, rtol=1e-12)
