"""The fair baselines of the servo benchmark: ``estimated-calibration`` (the calibrated law on a
calibration estimated before the perturbation) against ``calibrated-oracle``, and the robust
uncalibrated ``ibvs-rls`` (:class:`mjmanip.envs.ibvs.RLSIBVS`)."""
from __future__ import annotations

import numpy as np
import pytest

from mjmanip.envs.ibvs import RLSIBVS
from mjmanip.envs.reference import triangulate
from mjmanip.servobench.controllers import CONTROLLERS, estimated_calibration
from mjmanip.servobench.plant import plant
from mjmanip.servobench.runner import Episode, run_episode
from mjmanip.vision.calibrate import calibration_errors


def test_the_estimated_calibration_is_cached_and_close_to_the_nominal_rig():
    rig = plant("crs_a465").rig
    est = estimated_calibration(rig)
    assert estimated_calibration(rig) is est  # once per nominal rig
    for cal, cam in zip(est, rig):
        err = calibration_errors(cal, cam.calibration())
        assert abs(err["fx_rel"]) < 0.005 and err["position_mm"] < 2.0 and err["rotation_deg"] < 0.1
    # the goal's world point through the estimate: within a millimetre of the truth's
    rng = np.random.default_rng(0)
    for p in rng.uniform([0.3, -0.2, 0.2], [0.6, 0.2, 0.5], (5, 3)):
        y = np.array([*rig[0].project(p), rig[1].project(p)[1]])
        assert np.linalg.norm(triangulate(est, y) - p) < 1e-3
        assert np.linalg.norm(triangulate(rig, y) - p) < 1e-9


def test_the_oracle_is_renamed_and_the_new_controllers_are_built_in():
    assert "calibrated-reference" not in CONTROLLERS
    assert {"calibrated-oracle", "estimated-calibration", "ibvs-rls", "ibvs-broyden"} <= set(CONTROLLERS)


def test_a_camera_bumped_after_calibrating_reaches_the_estimate_not_the_oracle():
    ok = run_episode(Episode("estimated-calibration", "none", "none", 0, time_limit_s=4.0))
    assert ok["success"] and ok["time_s"] < 2.5
    bumped = run_episode(Episode("estimated-calibration", "camera_pose", "severe", 0, time_limit_s=3.0))
    oracle = run_episode(Episode("calibrated-oracle", "camera_pose", "severe", 0, time_limit_s=3.0))
    assert oracle["success"] and not bumped["success"]


def test_rls_ibvs_holds_the_goal_under_pixel_noise():
    r = run_episode(Episode("ibvs-rls", "pixel_noise", "moderate", 1, time_limit_s=10.0))
    assert r["success"] and r["stop"] is None


def test_rls_ibvs_refuses_a_forgetting_factor_above_one():
    with pytest.raises(ValueError, match="forgetting"):
        RLSIBVS(plant("crs_a465").robot, 1e-3, forgetting=1.5)
