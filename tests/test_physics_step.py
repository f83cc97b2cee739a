"""The one physics step (``mjmanip.servo.loop.PhysicsStepper``) and the environments' action check:
a simulation that MuJoCo had to reset, or that turned non-finite, raises; bad actions get a clear
error; huge finite actions are not mistaken for bad ones."""
from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import mjmanip  # noqa: F401
from mjmanip.model import robots
from mjmanip.servo.physics import PhysicsStepper, SimulationDiverged, step_physics


@pytest.fixture()
def sim():
    model = robots.crs_a465().to_model(scene=False)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    return model, data


def test_steps_like_mj_step(sim):
    model, data = sim
    ref = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, ref, 0)
    data.ctrl[:] = ref.ctrl[:] = [10.0, -5.0, 3.0]
    PhysicsStepper(model, data)(25)
    mujoco.mj_step(model, ref, nstep=25)
    assert np.array_equal(data.qpos, ref.qpos) and np.array_equal(data.qvel, ref.qvel) and data.time == ref.time


@pytest.mark.parametrize("value,what", [(np.nan, "velocity"), (1e11, "velocity")])
@pytest.mark.parametrize("nstep", [1, 20])
def test_a_mujoco_reset_within_the_steps_raises(sim, value, what, nstep):
    # MuJoCo warns about the bad velocity, resets to qpos0 and carries on: the state after the call
    # is finite, so only its warning counters tell (a check of the final state alone misses it)
    model, data = sim
    data.qvel[1] = value
    with pytest.raises(SimulationDiverged, match=f"MuJoCo reset the simulation .*{what}"):
        PhysicsStepper(model, data)(nstep)
    assert np.all(np.isfinite(data.qpos))


def test_a_second_reset_after_a_caught_one_raises_too(sim):
    # MuJoCo's reset clears the counters and then counts itself: a second bad velocity leaves the
    # counter at 1, as the first did; the clock going back tells
    model, data = sim
    stepper = PhysicsStepper(model, data)
    data.qvel[1] = np.nan
    with pytest.raises(SimulationDiverged):
        stepper(5)
    stepper(200)  # carries on from the reset state (time 0.2 s), the counter still 1
    assert data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number == 1 and data.time > 0.1
    data.qvel[1] = np.nan
    with pytest.raises(SimulationDiverged, match="velocity"):
        stepper(5)


def test_bad_position_is_named(sim):
    model, data = sim
    data.qpos[0] = np.inf
    with pytest.raises(SimulationDiverged, match="position"):
        step_physics(model, data, 5)


def test_counters_that_only_go_down_do_not_raise(sim):
    model, data = sim
    data.qvel[1] = np.nan
    with pytest.raises(SimulationDiverged):
        PhysicsStepper(model, data)(1)
    stepper = PhysicsStepper(model, data)
    mujoco.mj_resetDataKeyframe(model, data, 0)  # clears MuJoCo's warning counters
    stepper(10)  # a healthy simulation after the reset
    assert data.time > 0


def test_env_raises_on_a_diverged_simulation():
    env = gym.make("mjmanip/Reach-v0").unwrapped
    env.reset(seed=0)
    env.data.qvel[:] = 1e12
    with pytest.raises(SimulationDiverged):
        env.step(np.zeros(3, np.float32))


@pytest.mark.parametrize("env_id", ["mjmanip/Reach-v0", "mjmanip/VisualServo-v0"])
def test_action_check(env_id):
    kw = {"measurement": "closed-form"} if "Visual" in env_id else {}
    env = gym.make(env_id, **kw).unwrapped
    env.reset(seed=0)
    t = env.data.time
    for bad in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0], [[0, 0, 0]], [1e200, 0, 0], [0, -2e10, 0]):
        with pytest.raises(ValueError, match=r"action must be 3 finite values within ±1e\+10"):
            env.step(np.array(bad, dtype=float))
    assert env.data.time == t  # nothing was simulated
    env.step(np.array([1e9, -1e9, 0.0]))  # huge but not "bad": MuJoCo clamps it to the control range
    assert env.data.time > t and env.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number == 0
    env.close()


def test_one_check_covers_several_mj_step_calls(sim):
    # what ServoLoop.advance does: chunks between camera frames, one check at the end
    model, data = sim
    stepper = PhysicsStepper(model, data)
    before = stepper.snapshot()
    data.qvel[1] = np.nan
    mujoco.mj_step(model, data, nstep=7)  # MuJoCo resets here ...
    mujoco.mj_step(model, data, nstep=13)  # ... and carries on from qpos0
    with pytest.raises(SimulationDiverged, match="velocity"):
        stepper.check(before, 20)
    before = stepper.snapshot()  # the counter stays at 1: only the clock can tell a second reset
    mujoco.mj_step(model, data, nstep=10)
    stepper.check(before, 10)  # healthy
    before = stepper.snapshot()
    data.qvel[1] = np.nan
    mujoco.mj_step(model, data, nstep=4)
    mujoco.mj_step(model, data, nstep=6)
    with pytest.raises(SimulationDiverged):
        stepper.check(before, 10)


def test_visual_servo_step_raises_on_a_reset_between_frames():
    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form").unwrapped
    env.reset(seed=0, options={"preset": "test-one"})
    env.data.qvel[:] = 1e12
    with pytest.raises(SimulationDiverged, match="velocity"):
        env.step(np.zeros(3, np.float32))
    env.close()


def test_action_check_takes_any_numeric_array_like():
    env = gym.make("mjmanip/Reach-v0").unwrapped
    env.reset(seed=0)
    for ok in ([1, 2, 3], (0.5, -0.5, 0.0), np.array([1, 0, -1], dtype=np.int64), np.zeros(3, np.float16)):
        env.step(ok)
    for bad in (3.0, "abc", ["1", None, 2], [[1.0], [2.0], [3.0]], np.zeros(4)):
        with pytest.raises(ValueError, match="action must be 3 finite"):
            env.step(bad)
    env.close()
