"""Tests of mjmanip.design: design space, in-place model editing, evaluation, fitness, EvoNorm design."""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import mujoco
import numpy as np
import pytest

import mjmanip  # noqa: F401  (GL backend before mujoco)
from mjmanip import design as D
from mjmanip.design.fitness import _log_score as log_score
from mjmanip.model import robots
from mjmanip.kinematics.site import site_kinematics
from mjmanip.kinematics.index_evaluator import IndexEvaluator
from mjmanip.kinematics.indices import HOMOGENIZED_INDICES, THESIS_INDICES
from mjmanip.model.mjcf import to_model
from mjmanip.model.tasks import TUBE_WELD, WELD_LINE

PI = np.pi
FREE3 = {"d?": (0, 3), "a?": (0, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3, 3), "m?": (0.5, 3)}
FREE6 = {"theta?": (-2, 2), "d?": (0, 0.8), "a?": (0, 0.8), "alpha?": (-PI, PI), "m[xyz]?": (-0.3, 0.3),
         "m?": (0.5, 8), "base_*": (-0.2, 0.2)}
# arrays derived from the visual geoms (not edited in place; visuals are rebuilt by to_model)
GEOM_DERIVED = ("geom_", "body_geomadr", "body_geomnum", "body_bvh", "bvh_", "dof_length")


def _random_designs(space, k, seed):
    b = space.bounds
    return np.random.default_rng(seed).uniform(b[:, 0], b[:, 1], size=(k, space.dim))


# --------------------------------------------------------------------------------------------
# design space
# --------------------------------------------------------------------------------------------
def test_encode_decode_roundtrip():
    r = robots.fanuc_arc_mate_100()
    sp = D.DesignSpace(r, FREE6, inertia="scaled")
    x = sp.encode(r)
    assert x.shape == (sp.dim,) and sp.dim == 6 * 8 + 3
    back = sp.decode(x)
    for a, b in zip(r.links, back.links):
        for f in ("theta", "d", "a", "alpha", "offset", "mass", "flip", "kind"):
            assert getattr(a, f) == getattr(b, f)
        np.testing.assert_array_equal(a.com, b.com)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(back.base, r.base)
    X = _random_designs(sp, 5, 0)
    for xx in X:
        np.testing.assert_allclose(sp.encode(sp.decode(xx)), xx, rtol=1e-15, atol=1e-15)
    # the prismatic joint: theta is the constant θ, d the d offset
    s = D.DesignSpace(robots.scara(), {"d4": (-1, 1), "theta4": (-1, 1)})
    rob = s.decode([0.25, -0.5])
    assert rob.links[3].kind == "prismatic" and rob.links[3].offset == -0.5 and rob.links[3].theta == 0.25


def test_pinning_and_names():
    r = robots.angular3()
    sp = D.DesignSpace(r, FREE3, pin={"alpha1": 0.3, "m1": 2.0})
    assert "alpha1" not in sp.names and "m1" not in sp.names and "a2" in sp.names
    rob = sp.decode(sp.encode(r, clip=True, strict=False))
    assert rob.links[0].alpha == 0.3 and rob.links[0].mass == 2.0
    sp2 = D.DesignSpace(r, {"a?": (0, 4)}, pin=["a1"])
    assert sp2.names == ("a2", "a3")
    assert all(p.free == (p.name in sp2.names) for p in sp2.parameters)
    with pytest.raises(ValueError, match="alpha1"):
        sp.encode(r)  # r's alpha1 = -π/2 differs from the pinned 0.3
    assert sp.clipped(r) == {}
    assert D.DesignSpace(r, FREE3).clipped(r) == {"m1": (r.links[0].mass, 0.5)}
    np.testing.assert_array_equal(sp.bounds[sp.names.index("a2")], [0, 3.5])
    assert "| a2 |" in sp.describe()


@pytest.mark.parametrize("kwargs, match", [
    (dict(free={"zz9": (0, 1)}), "zz9"),
    (dict(free={"a2": (1, 1)}), "a2"),
    (dict(free={"a2": (0, math.inf)}), "a2"),
    (dict(free={"a2": "wide"}), "a2"),
    (dict(free={"m?": (0, 3)}), "m1"),
    (dict(free={}, pin={"m2": 0.0}), "m2"),
    (dict(free={}, pin=["nope"]), "nope"),
    (dict(free={}, inertia="sphere"), "inertia"),
])
def test_space_bad_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        D.DesignSpace(robots.angular3(), **kwargs)


def test_vector_and_problem_bad_inputs():
    sp = D.DesignSpace(robots.angular3(), {"a?": (0, 3.5)})
    with pytest.raises(ValueError, match="a2"):
        sp.check([1.0, 4.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        sp.check([1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        sp.check([1.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="structure"):
        sp.encode(robots.scara())
    for kw, match in [(dict(task=np.zeros((3, 4))), "task"), (dict(ik="newton"), "ik"),
                      (dict(branch="all"), "branch"), (dict(indices=("cn", "xx")), "indices"),
                      (dict(n_starts=0), "n_starts"), (dict(tol_position=-1.0), "tol_position"),
                      (dict(aggregate="median"), "aggregate"), (dict(branch_weights={"cn": -1}), "branch_weights")]:
        args = {"task": WELD_LINE, **kw}
        with pytest.raises(ValueError, match=match):
            D.DesignProblem(sp, **args)
    with pytest.raises(ValueError, match="penalty"):
        D.DiscriminantFitness(penalty=-1.0)
    with pytest.raises(ValueError, match="weights"):
        D.WeightedSumFitness({"km": math.nan})
    with pytest.raises(ValueError, match="executor"):
        D.evaluate_population(D.DesignProblem(sp, WELD_LINE), sp.encode(robots.angular3(), clip=True), executor=4)
    with pytest.raises(ValueError, match="fitness"):
        D.design(D.DesignProblem(sp, WELD_LINE), fitness="pareto")
    with pytest.raises(ValueError, match="Q0"):
        D.DesignEvaluator(D.DesignProblem(sp, WELD_LINE)).evaluate(sp.encode(robots.angular3()), Q0=np.zeros((2, 3)))


# --------------------------------------------------------------------------------------------
# in-place model == fresh compile
# --------------------------------------------------------------------------------------------
def _compare_models(m1, m2, tol):
    checked = 0
    for name in dir(m1):
        if name.startswith("_") or not name.startswith(("body_", "jnt_", "dof_", "site_", "actuator_", "qpos")):
            continue
        if name.startswith(GEOM_DERIVED):
            continue
        a1, a2 = getattr(m1, name), getattr(m2, name)
        if not isinstance(a1, np.ndarray) or a1.dtype.kind not in "fiub" or a1.size == 0:
            continue
        assert a1.shape == a2.shape, name
        if name in ("body_quat", "body_iquat", "site_quat"):  # q and −q are the same rotation
            d = np.minimum(np.abs(a1 - a2).max(axis=1), np.abs(a1 + a2).max(axis=1))
            if name == "body_iquat":  # principal axes of repeated moments are not unique: compare tensors
                continue
            assert d.max() <= tol, name
        else:
            scale = np.maximum(1.0, np.abs(a2.astype(float)))
            assert np.max(np.abs(a1.astype(float) - a2.astype(float)) / scale) <= tol, name
        checked += 1
    # the inertia tensors in body frame
    for b in range(m1.nbody):
        t = []
        for m in (m1, m2):
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, m.body_iquat[b])
            R = R.reshape(3, 3)
            t.append(R @ np.diag(m.body_inertia[b]) @ R.T)
        assert np.max(np.abs(t[0] - t[1])) <= tol * max(1.0, np.abs(t[1]).max())
    assert checked > 30
    # m.stat (extent, center, meansize from the visual geoms; meaninertia, a solver scale) is not
    # compared: the compiler's meaninertia differs from mj_setConst's by ~3e-6 relative.
    assert m1.stat.meanmass == pytest.approx(m2.stat.meanmass, rel=1e-12)


@pytest.mark.parametrize("name, free, inertia", [
    ("angular3", FREE3, "rod"),
    ("scara", {"d?": (-1, 3), "a?": (0, 3.5), "alpha?": (-PI, PI), "theta4": (-1, 1), "m[xyz]?": (-3, 3),
               "m?": (0.5, 3)}, "point"),
    ("fanuc_arc_mate_100", FREE6, "rod"),
    ("angular6", {"d?": (-0.5, 3.5), "a?": (-0.5, 3.5), "m?": (0.5, 3), "base_z": (2, 4)}, "scaled"),
])
def test_inplace_model_equals_fresh_compile(name, free, inertia):
    sp = D.DesignSpace(robots.get(name), free, inertia=inertia)
    ed = D.ModelEditor(sp)
    rng = np.random.default_rng(3)
    X = _random_designs(sp, 4, 1)
    X[0] = sp.encode(sp.template, clip=True, strict=False)
    X[1, sp.names.index("a2")] = 0.0 if "a2" in sp.names else X[1, 0]  # degenerate lengths too
    d1 = mujoco.MjData(ed.model)
    for x in X:
        m1 = ed.set(x)
        m2 = to_model(sp.decode(x), scene=False)
        _compare_models(m1, m2, 1e-12)
        d2 = mujoco.MjData(m2)
        J1, J2 = np.zeros((6, m1.nv)), np.zeros((6, m1.nv))
        M1, M2 = np.zeros((m1.nv, m1.nv)), np.zeros((m1.nv, m1.nv))
        for _ in range(5):
            q = rng.uniform(-PI, PI, m1.nq)
            q = np.clip(q, np.where(m1.jnt_limited, m1.jnt_range[:, 0], -PI), np.where(m1.jnt_limited, m1.jnt_range[:, 1], PI))
            for m, d, J, M in ((m1, d1, J1, M1), (m2, d2, J2, M2)):
                d.qpos[:] = q
                mujoco.mj_forward(m, d)
                mujoco.mj_jacSite(m, d, J[:3], J[3:], 0)
                mujoco.mj_fullM(m, d, M) if mjmanip.util.compat._FULLM_NEW else mujoco.mj_fullM(m, M, d.qM)
            np.testing.assert_allclose(J1, J2, rtol=0, atol=1e-12)
            np.testing.assert_allclose(M1, M2, rtol=1e-12, atol=1e-12 * np.abs(M2).max())
            np.testing.assert_allclose(d1.site_xpos, d2.site_xpos, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name, free, inertia", [
    ("angular3", FREE3, "rod"),
    ("scara", {"d?": (-1, 3), "a?": (0, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3, 3), "m?": (0.5, 3)}, "point"),
    ("fanuc_arc_mate_100", FREE6, "rod"),
])
def test_slot_model_equals_the_one_robot_model(name, free, inertia):
    """Each slot computes what the edited one-robot model computes: poses and M bit for bit, J
    (formed from cdof with mj_jac's arithmetic) to the last bit on x86-64 builds of MuJoCo."""
    sp = D.DesignSpace(robots.get(name), free, inertia=inertia)
    ed, slots = D.ModelEditor(sp), D.SlotModel(sp, 4)
    st = ed.states(_random_designs(sp, 6, 2))
    rng = np.random.default_rng(4)
    owner = np.array([0, 0, 3, 5, 1, 1, 1, 4, 2, 5, 0])  # 11 configurations: three passes of 4 slots
    m = ed.model
    Q = np.clip(rng.uniform(-PI, PI, (len(owner), sp.n)), np.where(m.jnt_limited, m.jnt_range[:, 0], -PI),
                np.where(m.jnt_limited, m.jnt_range[:, 1], PI))
    P, R, J, M = slots.kinematics(st, owner, Q, mass=True)
    for c, k in enumerate(owner):
        ed.apply(st, int(k))
        p, r, j, mm = site_kinematics(ed.model, ed.data, ed.site_id, Q[c:c + 1], mass=True)
        np.testing.assert_array_equal(P[c], p[0])
        np.testing.assert_array_equal(R[c], r[0])
        np.testing.assert_array_equal(M[c], mm[0])
        np.testing.assert_allclose(J[c], j[0], rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="slots"):
        D.SlotModel(sp, 0)


def test_slot_model_reloads_slots_left_by_an_earlier_state():
    """Slots past a short load hold the designs of whatever state was loaded before: a later,
    longer load of a new state with the same design numbers must write them (a stale slot once
    made one-design-per-call evaluations differ from batch ones)."""
    sp = D.DesignSpace(robots.angular3(), FREE3)
    ed, slots = D.ModelEditor(sp), D.SlotModel(sp, 4)
    X = _random_designs(sp, 2, 9)
    st_a, st_b = ed.states(X[:1]), ed.states(X[1:])
    Q = np.random.default_rng(5).uniform(-1, 1, (4, sp.n))
    slots.kinematics(st_a, np.zeros(4, int), Q)
    slots.kinematics(st_b, np.zeros(1, int), Q[:1])
    P = slots.kinematics(st_b, np.zeros(4, int), Q)[0]
    ed.apply(st_b, 0)
    np.testing.assert_array_equal(P, site_kinematics(ed.model, ed.data, ed.site_id, Q)[0])


# --------------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------------
def test_known_robot_matches_index_evaluator():
    r = robots.angular3()
    ev = D.evaluate_robot(r, WELD_LINE, branch="best", n_starts=16)
    assert ev.success.all() and ev.qep[0] < 1e-12
    np.testing.assert_allclose(ev.position_error, np.sqrt(ev.qep_pose), rtol=1e-12)
    ref = IndexEvaluator(r, rows="position", indices=THESIS_INDICES).values(ev.q[0])
    np.testing.assert_allclose(ev.values[0], ref, rtol=1e-10)
    np.testing.assert_allclose([r.fk(q)[:3, 3] for q in ev.q[0]], WELD_LINE, atol=1e-7)
    assert ev.names == THESIS_INDICES  # all-revolute position task: units do not mix, raw indices
    # pose task: the FANUC reaches the tube poses, 6 rows of J; translation and rotation rows mix
    # units, so the problem's indices are the homogenised ones, L fitted over the task
    evf = D.evaluate_robot(robots.fanuc_arc_mate_100(), TUBE_WELD)
    assert evf.success.all() and evf.qep[0] < 1e-12
    assert evf.names == HOMOGENIZED_INDICES
    ref = IndexEvaluator(robots.fanuc_arc_mate_100(), rows="pose", indices=HOMOGENIZED_INDICES).values(evf.q[0])
    np.testing.assert_allclose(evf.values[0], ref, rtol=1e-10)
    raw = D.evaluate_robot(robots.fanuc_arc_mate_100(), TUBE_WELD, indices=THESIS_INDICES)
    ref = IndexEvaluator(robots.fanuc_arc_mate_100(), rows="pose", indices=THESIS_INDICES).values(raw.q[0])
    np.testing.assert_allclose(raw.values[0], ref, rtol=1e-10)


def test_best_branch_scores_no_worse_than_first():
    r = robots.angular3()
    first = D.evaluate_robot(r, WELD_LINE, n_starts=16)
    best = D.evaluate_robot(r, WELD_LINE, branch="best", n_starts=16)
    s_first = log_score(first.values[0], THESIS_INDICES, D.DEFAULT_WEIGHTS)
    s_best = log_score(best.values[0], THESIS_INDICES, D.DEFAULT_WEIGHTS)
    assert np.all(s_best <= s_first + 1e-9)


def test_unreachable_design_reports_residual():
    sp = D.DesignSpace(robots.angular3(), {"a?": (0.1, 3.5)})
    ev = D.DesignEvaluator(D.DesignProblem(sp, WELD_LINE)).evaluate([0.1, 0.2, 0.2])
    assert not ev.success.any() and ev.qep[0] > 1.0
    assert np.all(np.isfinite(ev.values[..., THESIS_INDICES.index("km")]))


def test_evonorm_ik_option():
    sp = D.DesignSpace(robots.angular3(), {"a2": (2.5, 3.5)})
    pr = D.DesignProblem(sp, WELD_LINE[:2], ik="evonorm", evonorm_ik={"pop_size": 60, "generations": 150})
    ev = D.DesignEvaluator(pr).evaluate([3.0])
    assert ev.qep[0] < 1e-10


def test_results_do_not_depend_on_batch_size():
    # 30 designs × 5 poses: chunks of the 64-slot model; one design per call: the 8-slot model
    sp = D.DesignSpace(robots.fanuc_arc_mate_100(), FREE6)
    pr = D.DesignProblem(sp, TUBE_WELD)
    X = _random_designs(sp, 30, 8) * 0.02 + sp.encode(sp.template, clip=True, strict=False) * 0.98
    ev = D.DesignEvaluator(pr)
    warm = ev.evaluate(X[:1]).q[0]
    batch = ev.evaluate(X, warm)
    single = D.Evaluation.concat([ev.evaluate(x, warm) for x in X])
    for f in ("q", "qep", "values", "jacobian", "mass", "success"):
        np.testing.assert_array_equal(getattr(batch, f), getattr(single, f), err_msg=f)


def test_the_quality_checks_rule():
    """mjmanip.benchmarks.design.quality_verdict: median best fitness no worse (to round-off),
    every pose reached as often, QEP no worse or within what converged IK allows."""
    from mjmanip.benchmarks.design import FITNESS_RTOL, quality_summary, quality_verdict

    def runs(fs, qeps, reached):
        return quality_summary([{"best_fitness": f, "qep": q, "reached": r, "nfev": 100, "seconds": 1.0}
                                for f, q, r in zip(fs, qeps, reached)])

    full = [[True] * 5] * 3
    old = runs([-4.0, -3.9, -3.8], [1e-15, 2e-15, 3e-15], full)
    same = runs([-4.0, -3.9 * (1 - 0.1 * FITNESS_RTOL), -3.8], [1e-15, 2e-15, 3e-15], full)
    assert quality_verdict(same, old, 5e-14)["passed"]
    assert not quality_verdict(runs([-4.0, -3.85, -3.8], [1e-15] * 3, full), old, 5e-14)["fitness"]
    missed = [[True] * 5, [True] * 5, [True, True, False, True, True]]
    assert not quality_verdict(runs([-4.0, -3.9, -3.8], [1e-15] * 3, missed), old, 5e-14)["reach"]
    # a QEP above the old one but under the converged-IK ceiling is no worse; above both it is
    assert quality_verdict(runs([-4.0, -3.9, -3.8], [4e-14] * 3, full), old, 5e-14)["qep"]
    assert not quality_verdict(runs([-4.0, -3.9, -3.8], [1e-12] * 3, full), old, 5e-14)["qep"]


def test_executor_path_equals_serial():
    sp = D.DesignSpace(robots.angular3(), FREE3)
    pr = D.DesignProblem(sp, WELD_LINE)
    X = _random_designs(sp, 12, 5)
    X[0] = sp.encode(sp.template, clip=True)
    warm = D.evaluate_population(pr, X[:1]).q[0]
    serial = D.evaluate_population(pr, X, warm)
    with ProcessPoolExecutor(2) as ex:
        par = D.evaluate_population(pr, X, warm, executor=ex, n_chunks=3)
    for f in ("q", "qep", "values", "aggregate", "success"):
        np.testing.assert_array_equal(getattr(par, f), getattr(serial, f), err_msg=f)
    # split differently in-process: same numbers
    parts = D.Evaluation.concat([D.evaluate_population(pr, X[:5], warm), D.evaluate_population(pr, X[5:], warm)])
    np.testing.assert_array_equal(parts.values, serial.values)


# --------------------------------------------------------------------------------------------
# fitness and Pareto
# --------------------------------------------------------------------------------------------
def _fake_eval(qep, agg, names=("km", "cn")):
    k = len(qep)
    z = np.zeros((k, 1))
    agg = np.asarray(agg, float)
    return D.Evaluation(x=z, q=z[:, None], position_error=z, orientation_error=z, success=z > -1,
                        qep_pose=np.asarray(qep)[:, None], qep=np.asarray(qep, float), names=names,
                        values=agg[:, None], aggregate=agg, jacobian=z, mass=z)


def test_discriminant_fitness_hand_made_sequence():
    fit = D.DiscriminantFitness(("km", "cn"))
    # km higher-better, cn lower-better; err = QEP / 2
    ev = _fake_eval([6.0, 6.0, 6.0, 6.0], [[1.0, 5.0], [2.0, 6.0], [1.5, 4.0], [2.0, 4.0]])
    f = fit(ev)
    # 1st sets BV (no penalty); 2nd improves km, not cn; 3rd improves cn, not km; 4th ties both (a tie is not better)
    np.testing.assert_array_equal(f, [6.0, 9.0, 9.0, 12.0])
    assert fit.best == {"km": 2.0, "cn": 4.0}
    # order-dependent: reversed population, fresh BVs
    fit2 = D.DiscriminantFitness(("km", "cn"))
    np.testing.assert_array_equal(fit2(_fake_eval([6.0] * 4, [[2.0, 4.0], [1.5, 4.0], [2.0, 6.0], [1.0, 5.0]])),
                                  [6.0, 12.0, 12.0, 12.0])
    # BVs persist across calls (generations); the penalty vanishes with QEP as printed
    np.testing.assert_array_equal(fit(_fake_eval([0.0], [[0.1, 10.0]])), [0.0])
    const = D.DiscriminantFitness(("km", "cn"), penalty=1.0)
    np.testing.assert_array_equal(const(_fake_eval([0.0, 0.0], [[1.0, 1.0], [0.5, 2.0]])), [0.0, 2.0])
    nan = D.DiscriminantFitness(("km", "cn"))
    np.testing.assert_array_equal(nan(_fake_eval([2.0, 2.0], [[1.0, 1.0], [np.nan, 0.5]])), [2.0, 3.0])


def test_weighted_fitness():
    fit = D.WeightedSumFitness({"km": 1.0, "cn": 2.0}, reference={"km": 2.0, "cn": 4.0}, qep_scale=1e-6)
    f = fit(_fake_eval([0.0, 1e-6, 0.0], [[2.0, 4.0], [2.0, 4.0], [4.0, 2.0]]))
    np.testing.assert_allclose(f, [0.0, 1.0, -3 * math.log(2)])
    capped = D.WeightedSumFitness({"km": 1.0}, cap=math.log(10))
    np.testing.assert_allclose(capped(_fake_eval([0.0], [[1e9, 1.0]])), [-math.log(10)])


def test_pareto_front():
    F = np.array([[1, 5], [2, 2], [3, 1], [2, 3], [1, 5], [4, 4], [np.nan, 0]])
    np.testing.assert_array_equal(D.pareto_front(F), [0, 1, 2, 6])  # NaN → inf: [inf, 0] is not dominated
    np.testing.assert_array_equal(D.pareto_front(np.zeros((3, 2))), [0])
    with pytest.raises(ValueError, match="F"):
        D.pareto_front(np.zeros(3))


# --------------------------------------------------------------------------------------------
# the design loop
# --------------------------------------------------------------------------------------------
def test_short_design_run_improves_and_reaches_the_task():
    r = robots.angular3()
    sp = D.DesignSpace(r, FREE3)
    pr = D.DesignProblem(sp, WELD_LINE)
    res = D.design(pr, fitness="weighted", pop_size=30, generations=15, seed=0, x0=r)
    h = res.history.best_f
    assert res.nfev == 450 and res.nit == 15 and np.all(np.diff(h) <= 0)
    assert h[-1] < h[0] - 1.0  # at least one natural-log unit of index improvement over the seed
    assert res.evaluation.success.all() and res.evaluation.qep[0] < 1e-12
    assert res.seed_clipped == {"m1": (r.links[0].mass, 0.5)}
    front = res.pareto()
    assert front.size >= 1 and np.all(res.archive_qep[front] <= D.REACH_TOLERANCE_M ** 2)
    model = res.robot.to_model()  # the designed robot is a valid MuJoCo model
    assert model.nv == 3
    # the thesis' fitness: non-increasing, reaches the task
    res2 = D.design(pr, fitness="discriminant", pop_size=20, generations=5, seed=1, x0=r)
    assert np.all(np.diff(res2.history.best_f) <= 0) and res2.evaluation.qep[0] < 1e-12
    assert set(res2.fitness.best) == set(THESIS_INDICES)


def test_one_reach_tolerance_for_the_fitness_the_tables_and_the_pipeline():
    """A waypoint is reached within REACH_TOLERANCE_M (and _RAD for a pose): the Evaluation's
    ``reached``, the weighted fitness's QEP scale and the Pareto set's default all say the same."""
    assert D.reached([0.0, 0.99e-4, 1.01e-4, np.nan, np.inf]).tolist() == [True, True, False, False, False]
    assert D.reached([0.0, 0.0], [0.5e-3, 2e-3]).tolist() == [True, False]
    assert D.WeightedSumFitness().qep_scale == D.REACH_TOLERANCE_M ** 2
    # a 3-joint arm whose waypoint lies 5 µm beyond its reach: the IK does not converge (10⁻⁷ m), the
    # waypoint is reached; 1 mm beyond, it is not
    robot = robots.angular3()
    tip = robot.fk(np.zeros(3))[:3, 3]
    out = (tip - robot.base[:3, 3]) / np.linalg.norm(tip - robot.base[:3, 3])  # stretched out: radial
    for extra, expect in ((5e-6, True), (1e-3, False)):
        ev = D.evaluate_robot(robot, (tip + extra * out)[None], branch="best", n_starts=8)
        assert not ev.success[0, 0] and ev.reached[0, 0] == expect, (extra, ev.position_error)
