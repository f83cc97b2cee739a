"""Design evaluations against stored results and against the reference characteristic-length path.

``tests/data/design_reference.npz`` holds what the code before the fast characteristic-length
paths (commit 1d9be0e) returned for 40 designs of each benchmark problem — the 3-DOF angular arm on
the weld line and the FANUC-seeded 6-DOF arm on the tube weld, the seed perturbed by N(0, σ²)
(σ = 12 % / 7 % of the bound widths, seed 7), warm-started from the seed's IK solutions — with
several poses per problem that need random restarts or stay unreached. Regenerate it only for
an intended change of results.
"""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

import mjmanip  # noqa: F401
from mjmanip import design as D
from mjmanip.kinematics import homogenization, index_evaluator
from mjmanip.model import robots
from mjmanip.model.tasks import TUBE_WELD, WELD_LINE

PI = np.pi
REF = np.load(Path(__file__).parent / "data" / "design_reference.npz")
PROBLEMS = {
    "three": (robots.angular3, WELD_LINE,
              {"d?": (0, 3), "a?": (0, 3.5), "alpha?": (-PI, PI), "m[xyz]?": (-3, 3), "m?": (0.5, 3)}),
    "six": (robots.fanuc_arc_mate_100, TUBE_WELD,
            {"d?": (0, 0.8), "a?": (0, 0.8), "alpha?": (-PI, PI), "m[xyz]?": (-0.3, 0.3), "m?": (0.5, 8)}),
}


@functools.lru_cache(maxsize=None)
def _evaluate(key: str) -> D.Evaluation:
    ctor, task, free = PROBLEMS[key]
    problem = D.DesignProblem(D.DesignSpace(ctor(), free), task)
    return D.DesignEvaluator(problem).evaluate(REF[f"{key}_x"], REF[f"{key}_warm"])


def _stored(key: str, ev: D.Evaluation) -> D.Evaluation:
    return dataclasses.replace(ev, **{f: REF[f"{key}_{f}"] for f in
                                      ("q", "values", "success", "position_error", "orientation_error",
                                       "aggregate", "qep")})


@pytest.mark.parametrize("key", ["three", "six"])
def test_evaluation_equals_the_stored_results(key):
    ev = _evaluate(key)
    ref = _stored(key, ev)
    # the same poses reached, by the same IK solutions (to far below the IK tolerance)
    np.testing.assert_array_equal(ev.success, ref.success)
    assert 0 < (~ev.success).sum() < ev.success.size // 4  # the data exercise unreached poses
    np.testing.assert_allclose(ev.q, ref.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ev.position_error, ref.position_error, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ev.qep, ref.qep, rtol=1e-9, atol=1e-24)
    # index values: round-off where every pose is reached; near-singular unreached poses (κ₂ up
    # to ~5e7) carry their own noise of κ₂ ε in the small singular values (dm_h)
    reached = ev.success.all(axis=1)
    np.testing.assert_allclose(ev.values[reached], ref.values[reached], rtol=1e-10)
    np.testing.assert_allclose(ev.values, ref.values, rtol=1e-6)
    np.testing.assert_allclose(ev.aggregate, ref.aggregate, rtol=1e-8)
    # what the design loop ranks by
    fit = D.WeightedSumFitness()
    np.testing.assert_allclose(fit(ev), fit(ref), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(np.argsort(fit(ev), kind="stable"), np.argsort(fit(ref), kind="stable"))


def test_six_dof_evaluation_equals_the_reference_length_fit(monkeypatch):
    ev = _evaluate("six")
    reference = functools.partial(homogenization.characteristic_lengths, fast=False)
    monkeypatch.setattr(homogenization, "characteristic_lengths", reference)
    monkeypatch.setattr(index_evaluator, "characteristic_lengths", reference)
    ctor, task, free = PROBLEMS["six"]
    problem = D.DesignProblem(D.DesignSpace(ctor(), free), task)
    slow = D.DesignEvaluator(problem)
    vals = slow.indices.values_from(ev.jacobian, ev.mass)
    reached = ev.success.all(axis=1)
    np.testing.assert_allclose(ev.values[reached], vals[reached], rtol=1e-10)
    np.testing.assert_allclose(ev.values, vals, rtol=1e-6)
