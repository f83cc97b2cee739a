"""The hot paths were rewritten for speed (environment step, the loop's physics step, the thesis
law's signals, ROI rendering of both cameras in one pass); what they compute was not changed.
``data/step_reference.npz`` holds trajectories recorded with the code before the rewrite
(``data/make_step_reference.py``, commit 1d9be0e): the thesis policy driving VisualServo-v0 (closed
form and rendered cameras) and random torques on Reach-v0. Side by side on one machine the new
code reproduced them bit for bit; the tolerance here only allows for another CPU's BLAS."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"
spec = importlib.util.spec_from_file_location("make_step_reference", DATA / "make_step_reference.py")
ref = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ref)


@pytest.fixture(scope="module")
def expected():
    return np.load(DATA / "step_reference.npz")


@pytest.mark.parametrize("measurement,steps", [("projection", 3000), ("rendered", 1000)])
def test_thesis_policy_trajectory_unchanged(expected, measurement, steps):
    q, y, v = ref.thesis_policy(measurement, steps)
    np.testing.assert_allclose(q, expected[f"{measurement}_q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, expected[f"{measurement}_v"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(y, expected[f"{measurement}_y"], rtol=0, atol=1e-6)


def test_reach_observations_unchanged(expected):
    obs, rew = ref.reach(300)
    np.testing.assert_allclose(obs, expected["reach_obs"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rew, expected["reach_reward"], rtol=0, atol=1e-9)
