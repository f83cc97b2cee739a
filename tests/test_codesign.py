"""Co-design: the decision vector, one candidate's closed loop, the fitness, the optimisers, the
search (serial = process pool = dask LocalCluster), and the pipeline's co-designed robot."""
from __future__ import annotations

import json
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy.stats import rankdata

from mjmanip.codesign import (CoDesignFitness, CoDesignProblem, CoDesignSpace, co_design, evaluate_candidate,
                              make_optimizer, spearman)
from mjmanip.design import DesignSpace
from mjmanip.design.case_studies import WELD_FREE
from mjmanip.kinematics.indices import THESIS_INDICES
from mjmanip.model import robots
from mjmanip.model.tasks import WELD_LINE

SEED = robots.angular3()


@pytest.fixture(scope="module")
def problem():
    space = CoDesignSpace(DesignSpace(SEED, WELD_FREE["angular3"]))
    return CoDesignProblem(space, WELD_LINE[:4], THESIS_INDICES, time_limit_s=6.0, short_time_limit_s=6.0, n_starts=4)


@pytest.fixture(scope="module")
def seed_scores(problem):
    x0 = problem.space.encode(SEED)
    return x0, evaluate_candidate(problem, x0, "short"), evaluate_candidate(problem, x0, "full")


def test_space_adds_the_two_camera_parameters(problem):
    sp = problem.space
    assert sp.names[-2:] == ("clearance", "lens_fraction") and sp.dim == sp.design.dim + 2
    x = sp.encode(SEED, {"clearance": 2.0, "lens_fraction": 0.7})
    cand = sp.decode(x)
    assert cand.cameras == {"clearance": 2.0, "lens_fraction": 0.7} and cand.robot.kinds == "RRR"
    np.testing.assert_allclose(sp.encode(cand.robot, cand.cameras), x, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"lens_fraction = 1.5 is outside its bounds \[0.4, 1\]"):
        sp.decode(np.r_[x[:-1], 1.5])
    with pytest.raises(ValueError, match="lens_fraction bounds must satisfy 0 < lower < upper <= 1"):
        CoDesignSpace(sp.design, lens_fraction=(0.5, 1.2))
    pinned = CoDesignSpace(sp.design, clearance=None, lens_fraction=None)
    assert pinned.dim == sp.design.dim and pinned.decode(pinned.encode(SEED)).cameras == {"clearance": 1.089,
                                                                                           "lens_fraction": 1.0}


def test_a_candidate_is_scored_by_the_pipelines_own_closed_loop(problem, seed_scores):
    """The seed's full run is the pipeline's fast servo of angular3 (same set-up, same numbers);
    the surrogate is its first two steps; both deterministic."""
    from mjmanip.plant.servo import servo_waypoints
    from mjmanip.plant.setup import prepare

    x0, short, full = seed_scores
    assert short.feasible and full.feasible and full.all_reached and short.goals == 2 and full.goals == 3
    s = prepare("a", "a", "predefined", space_robot(problem, x0), WELD_LINE[:4], measurement="closed-form", n_starts=4)
    run = servo_waypoints(s, measurement="closed-form", time_limit_s=6.0)
    assert full.time_per_waypoint_s == pytest.approx(run.summary["time_per_waypoint_s"], abs=1e-12)
    assert short.time_per_waypoint_s == pytest.approx(np.mean([w.time_s for w in run.goals[:2]]), abs=1e-12)
    again = evaluate_candidate(problem, x0, "short")
    assert again.time_per_waypoint_s == short.time_per_waypoint_s and again.indices == short.indices
    assert 0 < full.peak_v < 70 and not full.saturated and full.visibility_margin_px > 0 and full.qep < 1e-12
    assert set(full.indices) == set(THESIS_INDICES) and full.camera["lens_fraction"] == 1.0


def space_robot(problem, x):
    return problem.space.decode(x).robot


def test_the_rendered_horizon_is_the_pipelines_rendered_run(problem, seed_scores):
    """horizon="rendered": the set-up and servo the pipeline's comparison runs (rendered,
    segmented frames; ``validation_starts`` IK starts), the same numbers; closed form and
    rendering close at the rule's lens, where the marker is 13-25 px across."""
    import dataclasses

    from mjmanip.plant.servo import servo_waypoints
    from mjmanip.plant.setup import prepare

    x0, _, full = seed_scores
    prob = dataclasses.replace(problem, validation_starts=4)
    rend = evaluate_candidate(prob, x0, "rendered")
    assert rend.horizon == "rendered" and rend.feasible and rend.all_reached and rend.goals == 3
    s = prepare("a", "a", "predefined", space_robot(prob, x0), WELD_LINE[:4], measurement="rendered", n_starts=4)
    run = servo_waypoints(s, measurement="rendered", time_limit_s=6.0)
    assert run.summary["measurement"] == "rendered"
    assert rend.time_per_waypoint_s == pytest.approx(run.summary["time_per_waypoint_s"], abs=1e-12)
    assert rend.time_per_waypoint_s == pytest.approx(full.time_per_waypoint_s, abs=0.15)
    assert rend.qep == full.qep and rend.indices == full.indices
    with pytest.raises(ValueError, match="validation_starts"):
        dataclasses.replace(problem, validation_starts=0)


def test_an_infeasible_candidate_scores_inf_with_its_reason(problem, seed_scores):
    x0, short, _ = seed_scores
    x = x0.copy()
    names = problem.space.names
    for nm in ("a1", "a2", "a3", "d1", "d2", "d3"):  # shrink the arm so it cannot reach the weld line
        if nm in names:
            x[names.index(nm)] = problem.space.bounds[names.index(nm), 0]
    bad = evaluate_candidate(problem, x, "short")
    assert not bad.feasible and bad.reason.startswith("out of reach") and math.isnan(bad.time_per_waypoint_s)
    fit = CoDesignFitness(THESIS_INDICES, reference=short.indices)
    assert fit(bad) == math.inf
    # the seed against itself: index terms 0, so f = time + overshoot/step + visibility terms
    f = fit(short)
    assert f >= short.time_per_waypoint_s and fit.index_term(short) == 0.0


@pytest.mark.parametrize("name", ["evonorm", "cmaes"])
def test_optimizers_share_the_ask_tell_interface(name):
    bounds = np.array([[0.0, 1.0], [-2.0, 2.0]])
    opt = make_optimizer(name, bounds, pop_size=6, seed=3, x0=np.array([[0.5, 0.0]]))
    for _ in range(4):
        X = opt.ask()
        assert X.shape == (6, 2) and np.all(X >= bounds[:, 0]) and np.all(X <= bounds[:, 1])
        f = (X[:, 0] - 0.2) ** 2 + (X[:, 1] - 1.0) ** 2
        f[0] = np.inf  # an infeasible candidate does not break either optimiser
        opt.tell(X, f)
    assert opt.nfev == 24 and opt.best_f < 0.5
    with pytest.raises(ValueError, match="integer parameters are not supported"):
        make_optimizer(name, bounds, pop_size=6, seed=0, integer=np.array([True, False]))
    with pytest.raises(ValueError, match="optimizer must be one of"):
        make_optimizer("pso", bounds, pop_size=6, seed=0)


def _search(problem, fit, executor=None, optimizer="evonorm"):
    return co_design(problem, fit, optimizer=optimizer, pop_size=4, generations=2, seed=5,
                     x0=problem.space.encode(SEED)[None], finalists=2, sample=2, executor=executor, progress=False)


def test_search_serial_equals_process_pool_and_validates_its_finalists(problem, seed_scores):
    _, short, _ = seed_scores
    fit = CoDesignFitness(THESIS_INDICES, reference=short.indices)
    a = _search(problem, fit)
    with ProcessPoolExecutor(2) as ex:
        b = _search(problem, fit, ex)
    np.testing.assert_array_equal(a.archive_x, b.archive_x)
    np.testing.assert_array_equal(a.archive_f, b.archive_f)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.nfev == 8 and len(a.validated_full) == len(a.validated_short) >= 2
    assert all(v.horizon == "full" for v in a.validated_full) and a.full.horizon == "full"
    assert a.full.time_per_waypoint_s == min(v.time_per_waypoint_s for v in a.validated_full[:2]
                                             if v.all_reached) or not a.full.all_reached
    # ρ is the rank correlation of the validated short and full times (ties ranked by their mean,
    # as Spearman's definition has it), over the pairs where both are finite
    short = np.array([v.time_per_waypoint_s for v in a.validated_short])
    full = np.array([v.time_per_waypoint_s for v in a.validated_full])
    ok = np.isfinite(short) & np.isfinite(full)
    assert a.spearman["n"] == ok.sum() >= 3
    if np.ptp(short[ok]) == 0 or np.ptp(full[ok]) == 0:
        assert math.isnan(a.spearman["rho"])
    else:
        ranks = [rankdata(v[ok]) for v in (short, full)]
        assert a.spearman["rho"] == pytest.approx(np.corrcoef(*ranks)[0, 1], abs=1e-12)
    assert set(a.summary()) >= {"optimizer", "nfev", "spearman", "cameras", "full", "validated"}
    json.dumps(a.summary())  # report.json-ready


def test_rendered_finalists_decide_the_choice(problem, seed_scores):
    """With render_finalists the finalists run once more with rendered cameras, the choice is the
    best rendered fitness among those that reach every waypoint, and the report carries both."""
    import dataclasses

    _, short, _ = seed_scores
    prob = dataclasses.replace(problem, validation_starts=4)
    fit = CoDesignFitness(THESIS_INDICES, reference=short.indices)
    r = co_design(prob, fit, pop_size=4, generations=1, seed=5, x0=prob.space.encode(SEED)[None], finalists=2,
                  sample=1, render_finalists=True, progress=False)
    assert len(r.validated_rendered) == 2 and all(v.horizon == "rendered" for v in r.validated_rendered)
    reached = [v for v in r.validated_rendered if v.all_reached]
    assert reached and r.rendered is not None and r.rendered.all_reached
    assert fit(r.rendered) == min(fit(v) for v in reached)
    k = next(i for i, v in enumerate(r.validated_rendered) if v is r.rendered)
    np.testing.assert_array_equal(r.x, r.validated_x[k])
    assert r.full is r.validated_full[k]
    again = evaluate_candidate(prob, r.x, "rendered")
    assert again.time_per_waypoint_s == r.rendered.time_per_waypoint_s
    sm = r.summary()
    assert sm["rendered"]["horizon"] == "rendered" and sm["spearman"]["n_rendered"] <= 2
    assert all(("rendered_time_s" in v) == (i < 2) for i, v in enumerate(sm["validated"]))
    json.dumps(sm)
    # without rendering the closed-form full fitness decides, as before
    plain = co_design(prob, fit, pop_size=4, generations=1, seed=5, x0=prob.space.encode(SEED)[None], finalists=2,
                      sample=1, progress=False)
    assert plain.rendered is None and plain.validated_rendered == () and "rho_rendered" not in plain.spearman


def test_local_workers_render_after_the_parent_has_rendered(problem, seed_scores):
    """executor_for's worker processes are spawned: a forked one hangs in its first render once
    the parent has rendered (llvmpipe's threads). The worker's rendered run equals the parent's."""
    import dataclasses

    from mjmanip.util.parallel import executor_for

    x0 = seed_scores[0]
    prob = dataclasses.replace(problem, validation_starts=4)
    here = evaluate_candidate(prob, x0, "rendered")  # the parent renders first
    with executor_for(2) as ex:
        there = ex.submit(evaluate_candidate, prob, x0, "rendered").result(timeout=300)
    a, b = here.as_dict(), there.as_dict()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b and here.all_reached


def test_search_on_a_dask_local_cluster_equals_serial(problem, seed_scores):
    distributed = pytest.importorskip("distributed")
    _, short, _ = seed_scores
    fit = CoDesignFitness(THESIS_INDICES, reference=short.indices)
    serial = _search(problem, fit, optimizer="cmaes")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        dask = _search(problem, fit, client.get_executor(), optimizer="cmaes")
    np.testing.assert_array_equal(serial.archive_x, dask.archive_x)
    np.testing.assert_array_equal(serial.archive_f, dask.archive_f)
    np.testing.assert_array_equal(serial.x, dask.x)


def test_spearman():
    assert spearman([1, 2, 3, 4], [10, 20, 30, 45]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert math.isnan(spearman([1, 2], [2, 1]))
    assert math.isnan(spearman([1, 2, 3], [1.25, 1.25, 1.25]))  # constant: no ranking, no warning


def test_the_co_design_compares_every_robot_with_its_own_gains_by_default():
    from mjmanip.pipeline import PipelineConfig

    co = PipelineConfig(co_design=True)
    assert co.nested_gains is True and co.co_nested_budget == 4 and co.co_motors is True
    plain = PipelineConfig()
    assert plain.nested_gains is False and plain.co_nested_budget == 0
    assert PipelineConfig(co_design=True, nested_gains=False, co_nested_budget=0).co_nested_budget == 0
    with pytest.raises(ValueError, match="co_motors must be True or False"):
        PipelineConfig(co_design=True, co_motors="yes")


def test_pipeline_refuses_co_design_on_a_pose_task():
    from mjmanip.pipeline import PipelineConfig

    with pytest.raises(ValueError, match="co-design servoes position tasks"):
        PipelineConfig(task="tube-weld", co_design=True)


@pytest.mark.slow
def test_pipeline_compares_a_co_designed_robot(tmp_path):
    from mjmanip.pipeline import PipelineConfig, run_pipeline

    cfg = PipelineConfig(task="weld-line", quick=True, population=8, generations=2, robots=("designed", "angular3"),
                         measurement="closed-form", time_limit_s=6.0, video=False, progress=False, co_design=True,
                         co_population=4, co_generations=2, co_nested_budget=1, nested_budget=2)
    report = run_pipeline(cfg, tmp_path, say=lambda s: None)
    assert report["co_design"]["motors"]["gear_factor"] and report["config"]["co_motors"] is True
    assert all("nested_gains" in r for r in report["robots"])  # with the co-design, every robot's own gains
    # its motors are part of the design: its robot file carries them as simulated
    saved = robots.resolve(str(tmp_path / "co_designed_robot.toml"))
    assert [l.gear for l in saved.links] == pytest.approx(report["robots"][0]["motors"]["gear"])
    roles = [r["role"] for r in report["robots"]]
    assert roles[0] == "co-designed" and "designed" in roles
    for r in report["robots"]:
        sm = r["servo"]["summary"]
        assert sm["all_reached"] is all(w["reached"] for w in r["servo"]["waypoints"])
        assert sm["time_per_waypoint_s"] > 0
    co = report["robots"][0]
    assert co["cameras"]["lens_fraction"] == report["co_design"]["cameras"]["lens_fraction"]
    for f in ("co_designed_robot.xml", "co_designed_robot.urdf", "co_designed_robot.toml", "co_designed_scene.xml",
              "co_design_tradeoff.png"):
        assert (tmp_path / f).is_file(), f
    md = (tmp_path / "report.md").read_text()
    assert "Co-design: evonorm" in md and "Spearman" in md and "Co-designed (RRR" in md


def test_a_candidate_scored_with_its_own_nested_gains(problem, seed_scores):
    """``nested_budget``: the candidate's Kp and k1 searched on its own closed loop over the horizon;
    the score is the run with the chosen gains, no slower than with the transferred ones."""
    import dataclasses

    x0, short, _ = seed_scores
    nested = evaluate_candidate(dataclasses.replace(problem, nested_budget=3), x0, "short")
    g = nested.gains
    assert g["runs"] == 3 and set(g["log2_factors"]) == {"k_p", "k1"} and g["chosen_feasible"]
    assert g["transferred_time_s"] == pytest.approx(short.time_per_waypoint_s)
    assert nested.all_reached and nested.time_per_waypoint_s <= short.time_per_waypoint_s
    assert nested.peak_v <= 0.9 * 70.0 and short.gains == {}
    with pytest.raises(ValueError, match="nested_budget"):
        dataclasses.replace(problem, nested_budget=-1)


def test_ablation_arms_and_interval():
    from mjmanip.codesign.ablation import arm_space, interval, summarise

    free = {"a2": (0.5, 2.0)}
    assert arm_space("cameras", SEED, free).names == ("clearance", "lens_fraction")
    motors = tuple(f"log2_gear{j}" for j in range(1, SEED.n + 1)) + ("motor_size",)
    assert arm_space("body", SEED, free).names == ("a2", *motors)  # the motors are part of the body
    assert arm_space("joint", SEED, free).names == ("a2", "clearance", "lens_fraction", *motors)
    iv = interval([1.0, 2.0, 3.0])
    assert iv["mean"] == 2.0 and iv["lo"] == pytest.approx(2.0 - 4.302653 / math.sqrt(3), rel=1e-5)
    rows = [{"arm": a, "seed": s, "time_per_waypoint_s": t, "worst_cartesian_mm": 1.0, "peak_v": 1.0,
             "all_reached": True} for a, s, t in (("cameras", 1, 1.0), ("joint", 1, 0.8), ("cameras", 2, 1.2),
                                                   ("joint", 2, 0.9), ("body", 1, 1.5), ("body", 2, 1.5))]
    summ = summarise(rows)
    assert summ["body_contribution_s"]["mean"] == pytest.approx(0.25)
    assert summ["cameras_contribution_s"]["mean"] == pytest.approx(0.65)


def test_the_predicted_accuracy_is_the_band_through_the_cameras_projection():
    """5 px / σ_min of ∂y/∂x at the worst waypoint, ∂y/∂x by central differences of the projection."""
    import numpy as np

    from mjmanip.codesign.evaluate import predicted_accuracy_mm
    from mjmanip.plant.setup import TOLERANCE_PX, image_goals, prepare

    s = prepare("a", "a", "a", SEED, WELD_LINE, measurement="closed-form", n_starts=4)
    worst, h = 0.0, 1e-6
    for w in s.waypoints[:, :3]:
        J = np.column_stack([(image_goals(s.rig, w + h * e) - image_goals(s.rig, w - h * e))[0] / (2 * h)
                             for e in np.eye(3)])
        worst = max(worst, TOLERANCE_PX / np.linalg.svd(J, compute_uv=False)[-1])
    assert predicted_accuracy_mm(s) == pytest.approx(1e3 * worst, rel=1e-6)
