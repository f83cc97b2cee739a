"""The characteristic-length fit's fast paths (mjmanip.kinematics.length_fit) against its reference
path (an SVD at every grid point, Chandrupatla's root): the same L to round-off, the same values."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mjmanip  # noqa: F401
from mjmanip.kinematics.homogenization import characteristic_lengths
from mjmanip.kinematics.index_evaluator import IndexEvaluator
from mjmanip.kinematics.indices import _task_sv
from mjmanip.kinematics.length_fit import FitSpec, fast_fit, lever_arms
from mjmanip.model import robots


def _fanuc_groups(G=60, k=5, seed=0):
    """Jacobians of the FANUC at random configurations, G groups of k poses (some near-singular)."""
    ev = IndexEvaluator(robots.fanuc_arc_mate_100(), rows="pose")
    rng = np.random.default_rng(seed)
    return ev.jacobian(rng.uniform(-np.pi, np.pi, size=(G * k, 6))).reshape(G, k, 6, 6)


def _lengths(J, **kw):
    cls = characteristic_lengths(J, **kw)
    return np.array([c.L for c in cls]), np.array([c.value for c in cls])


@pytest.mark.parametrize("prismatic", [None, [False, False, True, False, False, False]])
def test_two_norm_curvature_is_the_slopes_derivative(prismatic):
    rng = np.random.default_rng(1)
    J = rng.standard_normal((40, 1, 6, 6))
    p = np.zeros(6, bool) if prismatic is None else np.array(prismatic)
    spec = FitSpec(p, np.arange(6), "cn", "mean", None)
    reg = np.ones((40, 1), bool)
    x = rng.uniform(-1, 1, 40)
    S, dS = spec.slope(J, reg, x, curvature=True)
    h = 1e-5
    fd = (spec.slope(J, reg, x + h) - spec.slope(J, reg, x - h)) / (2 * h)
    np.testing.assert_allclose(dS, fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())
    # the slope itself is the objective's derivative
    v = lambda y: spec.objective(J, reg, y[:, None])[:, 0]  # noqa: E731
    np.testing.assert_allclose(S, (v(x + h) - v(x - h)) / (2 * h), rtol=1e-6)
    with pytest.raises(AssertionError):  # and the check has teeth: a wrong sign is caught
        np.testing.assert_allclose(-dS, fd, rtol=1e-5)


@pytest.mark.parametrize("index", ["cn", "cn_fro"])
def test_fast_fit_equals_reference_on_fanuc_poses(index):
    J = _fanuc_groups()
    Lf, vf = _lengths(J, rows="pose", index=index)
    Lr, vr = _lengths(J, rows="pose", index=index, fast=False)
    s = _task_sv(J, None)
    kappa = (s[..., 0] / s[..., -1]).max(axis=1)
    well = kappa <= 1e6
    assert well.sum() >= 30
    np.testing.assert_allclose(Lf[well], Lr[well], rtol=1e-12)
    np.testing.assert_allclose(vf[well], vr[well], rtol=1e-12)
    # near-singular groups: to the precision their values have at all (κ ε)
    np.testing.assert_allclose(Lf, Lr, rtol=1e-8)
    np.testing.assert_allclose(vf, vr, rtol=1e-7)


@pytest.mark.parametrize("index", ["cn", "cn_fro"])
def test_fast_paths_decide_most_groups_and_agree_with_prismatic_joints(index):
    rng = np.random.default_rng(4)
    J = rng.standard_normal((50, 4, 6, 6)) * np.array([0.3, 0.3, 0.3, 1, 1, 1])[:, None]
    p = np.array([False, True, False, False, True, False])
    spec = FitSpec(p, np.arange(6), index, "mean", None)
    s = _task_sv(J, None)
    reg = np.ones((50, 4), bool)
    arms = lever_arms(J, p)
    grid = np.log(arms * 1e-3)[:, None] + np.linspace(0, 1, 25 if index == "cn" else 7)[None] * np.log(1e6)
    _, _, decided = fast_fit(spec, J, reg, s, grid)
    assert decided.mean() >= 0.8  # the rest take the reference path
    Lf, _ = _lengths(J, rows="pose", prismatic=p, index=index)
    Lr, _ = _lengths(J, rows="pose", prismatic=p, index=index, fast=False)
    np.testing.assert_allclose(Lf, Lr, rtol=1e-11)


def test_groups_without_a_fast_path_take_the_reference():
    J = _fanuc_groups(G=8)
    # position rows of a revolute chain: no homogenisation; position rows of 3 joints: not square
    for kw in (dict(rows="pose", aggregate="max"), dict(rows="position", prismatic=[True, False, False, False, False, False])):
        np.testing.assert_array_equal(_lengths(J, **kw)[0], _lengths(J, fast=False, **kw)[0])
    # a singular pose is left out of the mean on both paths
    Js = J.copy()
    Js[0, 0, :, 0] = 0.0
    np.testing.assert_allclose(_lengths(Js, rows="pose")[0], _lengths(Js, rows="pose", fast=False)[0], rtol=1e-12)


@pytest.mark.parametrize("prismatic", [None, [False, False, True, False, False, False]])
def test_kept_singular_values_are_those_of_the_homogenised_jacobian(prismatic, monkeypatch):
    """The 2-norm fit hands its singular values at the root to the cn_h kernel: they are _task_sv
    of J̄ at exactly the reported L, and cn_h is the same, bit for bit, without them."""
    J = _fanuc_groups(G=40, seed=3)
    p = np.zeros(6, bool) if prismatic is None else np.array(prismatic)
    cls = characteristic_lengths(J, rows="pose", prismatic=p, index="cn")
    kept = [j for j, c in enumerate(cls) if c.task_sv is not None]
    assert len(kept) > len(cls) // 2
    for j in kept:
        Jh = J[j].copy()
        Jh[:, :3, :] /= cls[j].L
        Jh[:, :, p] *= cls[j].L
        np.testing.assert_array_equal(cls[j].task_sv, _task_sv(Jh, None))
    from mjmanip.kinematics import index_evaluator
    ev = IndexEvaluator(robots.fanuc_arc_mate_100(), rows="pose", indices=["cn_h", "km_h"])
    with_sv = ev.values_from(J)
    plain = characteristic_lengths

    def without_sv(*a, **kw):
        return [dataclasses.replace(c, task_sv=None) for c in plain(*a, **kw)]

    monkeypatch.setattr(index_evaluator, "characteristic_lengths", without_sv)
    np.testing.assert_array_equal(ev.values_from(J), with_sv)
