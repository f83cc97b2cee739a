"""The environments' trajectories against stored ones, beside Pinocchio's dynamics along them.

``data/step_reference.npz`` (regenerate: ``python tests/data/make_step_reference.py``) was
recorded before the hot paths were rewritten for speed (environment step, the loop's physics
step, the thesis law's signals, ROI rendering of both cameras in one pass; commit 1d9be0e): the
thesis policy driving VisualServo-v0 (closed-form and rendered cameras) and random torques on
Reach-v0. It guards that what they compute did not change.

MuJoCo promises bit-reproducibility only within one version and architecture, so the tolerances
are what the closed loop lets round-off grow to, with margin: the loop contracts (a stable
servo), and against the stored file MuJoCo 4.0.0 and 4.2.0 differ by at most 3.3e-15 rad in q,
1.1e-12 px in y, 3.4e-13 V in the voltages and 2.1e-13 in Reach's observations (docs/testing.md).
The tolerances (1e-9 rad, 1e-6 px and V, 1e-9 for Reach) sit three to six orders above that.

The oracle beside the golden: at the sampled states of the same runs, Pinocchio's articulated-
body algorithm, fed the DH table (never the MJCF) and MuJoCo's applied joint forces, gives the
joint accelerations MuJoCo integrated, to 1e-9 relative (tests/test_oracles.py's tolerance).
"""
from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

import mujoco
import numpy as np
import pytest

DATA = Path(__file__).parent / "data"
spec = importlib.util.spec_from_file_location("make_step_reference", DATA / "make_step_reference.py")
ref = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ref)
RTOL_ORACLE = 1e-9


@pytest.fixture(scope="module")
def expected():
    return np.load(DATA / "step_reference.npz")


class PinocchioDynamics:
    """Called at the recorded states: the worst relative gap between MuJoCo's qacc and Pinocchio's
    ABA(q, v, τ), τ everything MuJoCo applies at the joints (actuators, passive — damping and
    gravity compensation —, constraints — friction loss and limits —, and applied forces)."""

    def __init__(self):
        self.worst, self.calls, self._model = 0.0, 0, None

    def __call__(self, env):
        import pinocchio as pin

        from mjmanip.benchmarks.oracles import pinocchio_model

        if self._model is None:
            self._model, _ = pinocchio_model(env.robot)
            self._data = self._model.createData()
        d = copy.copy(env.data)  # a copy: the run's own data stays untouched
        mujoco.mj_forward(env.model, d)
        tau = d.qfrc_actuator + d.qfrc_passive + d.qfrc_constraint + d.qfrc_applied
        acc = pin.aba(self._model, self._data, d.qpos.copy(), d.qvel.copy(), tau)
        self.worst = max(self.worst, float(np.abs(acc - d.qacc).max() / max(1.0, np.abs(d.qacc).max())))
        self.calls += 1


@pytest.mark.parametrize("measurement,steps", ref.RUNS)
def test_thesis_policy_trajectory_unchanged(expected, measurement, steps):
    oracle = PinocchioDynamics()
    q, y, v = ref.thesis_policy(measurement, steps, each=oracle)
    np.testing.assert_allclose(q, expected[f"{measurement}_q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, expected[f"{measurement}_v"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(y, expected[f"{measurement}_y"], rtol=0, atol=1e-6)
    assert oracle.calls == steps // 10 and oracle.worst <= RTOL_ORACLE


def test_reach_observations_unchanged(expected):
    oracle = PinocchioDynamics()
    obs, rew = ref.reach(ref.REACH_STEPS, each=oracle)
    np.testing.assert_allclose(obs, expected["reach_obs"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rew, expected["reach_reward"], rtol=0, atol=1e-9)
    assert oracle.calls == ref.REACH_STEPS and oracle.worst <= RTOL_ORACLE
