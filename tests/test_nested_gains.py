"""Nested gains (mjmanip.plant.gains): a robot's own gains for its task under constraints that are
the same for every robot — never saturating, never losing the marker, deterministic, no worse than
the gain transfer on its own objective."""
from __future__ import annotations

import dataclasses

import pytest

from mjmanip.control.gains import Gains
from mjmanip.model import robots
from mjmanip.model.tasks import WELD_LINE
from mjmanip.plant.gains import GainConstraints, apply_factors, nested_gains, score_gains
from mjmanip.plant.setup import prepare

TASK = WELD_LINE[:3]
LIMIT = 5.0


@pytest.fixture(scope="module")
def setup():
    return prepare("angular3", "angular3", "predefined", robots.angular3(), TASK, measurement="closed-form", n_starts=4)


@pytest.fixture(scope="module")
def searched(setup):
    return nested_gains(setup, budget=6, time_limit_s=LIMIT)


def test_the_search_is_feasible_and_no_worse_than_the_transfer(setup, searched):
    g, rec = searched
    assert rec.evaluations[0].factors == {"k_p": 0.0, "k1": 0.0} and rec.transferred is rec.evaluations[0]
    assert len(rec.evaluations) <= 6 and rec.chosen.objective <= rec.transferred.objective
    ch = rec.chosen
    assert ch.feasible and ch.stop_reason is None and ch.waypoints_reached == ch.goals == 2
    assert ch.peak_v <= 0.9 * ch.v_limit and ch.worst_overshoot_px <= 10.0 and ch.visibility_margin_px >= 0
    assert rec.improvement < 1.0  # the transfer leaves the loop far from its voltage limit
    expect = apply_factors(setup.gains, rec.log2_factors, 3)
    assert g == expect and g.k1 == pytest.approx(2.0 * 2 ** rec.log2_factors["k1"])
    # every candidate that saturated or overshot was judged infeasible
    for e in rec.evaluations:
        assert e.feasible == (e.peak_v <= 0.9 * e.v_limit and e.worst_overshoot_px <= 10.0
                              and e.waypoints_reached == e.goals and e.stop_reason is None)


def test_the_search_is_deterministic(setup, searched):
    g, rec = searched
    again = score_gains(setup, g, time_limit_s=LIMIT)
    assert again.time_per_waypoint_s == rec.chosen.time_per_waypoint_s and again.peak_v == rec.chosen.peak_v
    g2, rec2 = nested_gains(setup, budget=3, time_limit_s=LIMIT)
    assert [e.factors for e in rec2.evaluations] == [e.factors for e in rec.evaluations[:3]]
    assert [e.objective for e in rec2.evaluations] == [e.objective for e in rec.evaluations[:3]]


def test_a_tight_voltage_bound_is_never_exceeded(setup, searched):
    """With the bound below what the faster gains need, the search returns gains within it."""
    _, rec = searched
    frac = 0.5 * rec.chosen.peak_v / rec.chosen.v_limit
    tight = GainConstraints(v_fraction=max(frac, 1.05 * rec.transferred.peak_v / rec.transferred.v_limit))
    g, r = nested_gains(setup, budget=4, time_limit_s=LIMIT, constraints=tight)
    assert r.chosen.feasible and r.chosen.peak_v <= tight.v_fraction * r.chosen.v_limit
    assert score_gains(setup, g, time_limit_s=LIMIT, constraints=tight).feasible


def test_per_joint_factors_and_refusals(setup):
    g = apply_factors(Gains(k_p=0.1), {"k_p2": 1.0, "k1": -1.0}, 3)
    assert g.k_p == (0.1, 0.2, 0.1) and g.k1 == 1.0
    with pytest.raises(ValueError, match="not a gain"):
        nested_gains(setup, params=("k_q",), budget=1)
    with pytest.raises(ValueError, match="refused"):
        nested_gains(dataclasses.replace(setup, refused="out of reach"), budget=1)
    with pytest.raises(ValueError, match="budget"):
        nested_gains(setup, budget=0)


def test_the_pipeline_reports_nested_gains_beside_the_transferred(tmp_path):
    from mjmanip.pipeline.run import PipelineConfig, run_pipeline

    rep = run_pipeline(PipelineConfig(task="weld-line", quick=True, robots=("angular3",), measurement="closed-form",
                                      video=False, progress=False, nested_gains=True, nested_budget=1),
                       tmp_path, say=lambda m: None)
    r = rep["robots"][0]
    ng = r["nested_gains"]
    assert rep["config"]["nested_gains"] and len(ng["search"]["evaluations"]) == 1
    assert ng["search"]["transferred"]["time_per_waypoint_s"] == pytest.approx(r["servo"]["summary"]["time_per_waypoint_s"])
    assert ng["servo"]["summary"]["time_per_waypoint_s"] <= r["servo"]["summary"]["time_per_waypoint_s"]
    md = (tmp_path / "report.md").read_text()
    assert "### Nested gains" in md and "| angular3 (predefined, [D] ch. 4) |" in md
    with pytest.raises(ValueError, match="nested_budget"):
        PipelineConfig(task="weld-line", nested_budget=0)
