"""Design evaluations against stored results, each with the tolerance its method implies, and
against Pinocchio as an independent oracle at the same configurations.

``tests/data/design_reference.npz`` (regenerate: ``python tests/data/make_design_reference.py``)
holds 40 designs of each benchmark problem — the 3-DOF angular arm on the weld line and the
FANUC-seeded 6-DOF arm on the tube weld, the seed perturbed by N(0, σ²) (σ = 12 % / 7 % of the
bound widths, seed 7), warm-started from the seed's IK solutions — with poses that need random
restarts or stay unreached, and what the evaluator returned for them.

What the method guarantees, and so what is compared:

* the same poses reached (a pose is reached when the IK meets ``tol_position``/``tol_orientation``);
* a reached pose's residual is below the IK tolerance — its value below that is round-off of one
  build (1e-12…1e-9 m), so it is checked against the tolerance, not against the stored residual;
* a reached pose's q within 2·tol/σ_min(J) of the stored one: two solutions of one branch, each
  within tol of the target, differ by at most that to first order;
* an unreached pose's miss to 1e-6 relative: the solver stops where three accepted steps in a row
  lower ‖e‖² by under 1e-8 relative (kinematics/dls.py), so another build may stop a few steps
  apart; its q is not compared (flat directions at a stationary point: 1.7e-7 rad seen between
  MuJoCo 4.0.1 and 4.2.0);
* the QEP to P·tol² absolute (the reached poses' squares lie anywhere in [0, tol²]) plus 1e-6
  relative (the misses);
* index values at fully reached designs to 1e-6 relative (q within the bound above), and the
  weighted fitness's ranking equal.

Beside the stored results, the oracle: Pinocchio's Jacobian and CRBA mass matrix of each designed
robot at the evaluator's own q equal MuJoCo's to 1e-9 relative, and the index values computed from
Pinocchio's J and M equal the evaluator's to 1e-9 (every pose reached) / 1e-6 (near-singular
unreached poses carry κ₂ ε of noise in their small singular values, κ₂ up to ~5e7).
"""
from __future__ import annotations

import dataclasses
import functools
import importlib.util
from pathlib import Path

import numpy as np
import pytest

import mjmanip  # noqa: F401
from mjmanip import design as D
from mjmanip.kinematics import homogenization, index_evaluator

DATA = Path(__file__).parent / "data"
_spec = importlib.util.spec_from_file_location("make_design_reference", DATA / "make_design_reference.py")
make = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make)
REF = np.load(DATA / "design_reference.npz")


@functools.lru_cache(maxsize=None)
def _problem(key: str) -> D.DesignProblem:
    return make.problem(key)


@functools.lru_cache(maxsize=None)
def _evaluate(key: str) -> D.Evaluation:
    return D.DesignEvaluator(_problem(key)).evaluate(REF[f"{key}_x"], REF[f"{key}_warm"])


def _stored(key: str, ev: D.Evaluation) -> D.Evaluation:
    return dataclasses.replace(ev, **{f: REF[f"{key}_{f}"] for f in make.FIELDS})


@pytest.mark.parametrize("key", ["three", "six"])
def test_evaluation_equals_the_stored_results_to_the_ik_tolerance(key):
    pr = _problem(key)
    ev = _evaluate(key)
    ref = _stored(key, ev)
    ok = ev.success
    np.testing.assert_array_equal(ok, ref.success)
    assert 0 < (~ok).sum() < ok.size // 4  # the data exercise unreached poses
    # reached: within the IK tolerance, and on the stored solution to its first-order image
    for e in (ev, ref):
        assert e.position_error[ok].max() <= pr.tol_position
        assert e.orientation_error[ok].max() <= pr.tol_orientation
    rows = slice(None) if pr.rows == "pose" else slice(0, 3)
    sigma_min = np.linalg.svd(ev.jacobian[..., rows, :], compute_uv=False)[..., -1]
    bound = 2 * np.hypot(pr.tol_position, pr.tol_orientation) / sigma_min
    dq = np.abs(ev.q - ref.q).max(axis=-1)
    assert np.all(dq[ok] <= bound[ok]), (dq[ok].max(), bound[ok].min())
    # unreached: the miss, to the solver's stopping rule
    np.testing.assert_allclose(ev.position_error[~ok], ref.position_error[~ok], rtol=1e-6)
    n_poses = ok.shape[1]
    tol2 = pr.tol_position ** 2 + (pr.qep_orientation_weight * pr.tol_orientation) ** 2
    np.testing.assert_allclose(ev.qep, ref.qep, rtol=1e-6, atol=n_poses * tol2)
    # index values where every pose is reached, and what the design loop ranks by
    full = ok.all(axis=1)
    np.testing.assert_allclose(ev.values[full], ref.values[full], rtol=1e-6)
    np.testing.assert_allclose(ev.aggregate[full], ref.aggregate[full], rtol=1e-6)
    fit = D.WeightedSumFitness()
    np.testing.assert_array_equal(np.argsort(fit(ev), kind="stable"), np.argsort(fit(ref), kind="stable"))


@pytest.mark.parametrize("key", ["three", "six"])
def test_evaluation_equals_pinocchio_at_its_own_configurations(key):
    """The oracle: each designed robot rebuilt in Pinocchio from its DH table (never from the
    MJCF); J and M at the evaluator's q, and the indices from them."""
    from mjmanip.benchmarks.oracles import pinocchio_model, pinocchio_quantities

    pr, ev = _problem(key), _evaluate(key)
    J = np.empty_like(ev.jacobian)
    M = np.empty_like(ev.mass)
    for i, x in enumerate(ev.x):
        model, fid = pinocchio_model(pr.space.decode(x))
        for p, q in enumerate(ev.q[i]):
            _, J[i, p], M[i, p], _, _ = pinocchio_quantities(model, fid, q, np.zeros(len(q)))
    scale_j = np.abs(J).max(axis=(-2, -1), keepdims=True)
    scale_m = np.abs(M).max(axis=(-2, -1), keepdims=True)
    assert np.all(np.abs(ev.jacobian - J) <= 1e-9 * scale_j)
    assert np.all(np.abs(ev.mass - M) <= 1e-9 * scale_m)
    values = D.DesignEvaluator(pr).indices.values_from(J, M)
    full = ev.success.all(axis=1)
    np.testing.assert_allclose(ev.values[full], values[full], rtol=1e-9)
    np.testing.assert_allclose(ev.values, values, rtol=1e-6)


def test_six_dof_evaluation_equals_the_reference_length_fit(monkeypatch):
    """The fast characteristic-length path against the reference one, in-process on the same J."""
    ev = _evaluate("six")
    reference = functools.partial(homogenization.characteristic_lengths, fast=False)
    monkeypatch.setattr(homogenization, "characteristic_lengths", reference)
    monkeypatch.setattr(index_evaluator, "characteristic_lengths", reference)
    slow = D.DesignEvaluator(_problem("six"))
    vals = slow.indices.values_from(ev.jacobian, ev.mass)
    reached = ev.success.all(axis=1)
    np.testing.assert_allclose(ev.values[reached], vals[reached], rtol=1e-10)
    np.testing.assert_allclose(ev.values, vals, rtol=1e-6)
