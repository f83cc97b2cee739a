"""Environment step costs, side by side in one run.

* raw ``mujoco.mj_step(nstep=frame_skip)`` on the same model as Reach-v0 (the floor of any
  environment running that physics);
* ``mjmanip/Reach-v0`` step (unwrapped, and through ``gymnasium.make``'s wrappers);
* ``mjmanip/VisualServo-v0`` step with the closed-form projection, with ROI rendering and with
  full-frame rendering at the thesis' 2452 × 1026 px (CRS A465, thesis rig, 0.05 s per step,
  cameras at 22 frames/s), and its real-time factor — driven by a joint PD around home so that
  the marker stays in view (see :func:`servo_stepper`);
* Gymnasium's own ``Reacher-v5`` against its own raw physics, for reference.

    python -m mjmanip.benchmarks.env [--steps 2000] [--markdown FILE]

Random actions (except VisualServo-v0, above); medians of 3 repeats.
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

import mjmanip  # noqa: F401  (headless GL, registers the environments)


def timed(fn, n: int, repeats: int = 3) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` batches of ``n`` calls."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        out.append((time.perf_counter() - t0) / n)
    return statistics.median(out)


def env_stepper(env, seed: int = 0):
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(64)]
    k = [0]

    def step():
        k[0] += 1
        _, _, term, trunc, _ = env.step(actions[k[0] % 64])
        if term or trunc:
            env.reset()

    return step


def servo_stepper(env, seed: int = 0):
    """VisualServo-v0 driven by a joint-space PD with gravity feed-forward around a slowly moving
    reference near home, so the marker stays in both views (random volts throw it out of view,
    and a lost marker is not what the rendering cost should be measured on)."""
    from mjmanip.model import crs_a465

    env.reset(seed=seed, options={"preset": "test-one"})
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 3)
    home = env.robot.qhome

    def step():
        t, q, qd = env.data.time, env.data.qpos, env.data.qvel
        ref = home + 0.08 * np.sin(0.7 * t + phase)
        tau = crs_a465.gravity(q) + 400.0 * (ref - q) - 20.0 * qd
        _, _, term, trunc, _ = env.step(np.clip(tau / crs_a465.VOLT_TO_TORQUE, -70, 70))
        if term or trunc:
            env.reset(options={"preset": "test-one"})

    return step


def raw_stepper(model, nstep: int, seed: int = 0):
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    rng = np.random.default_rng(seed)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    controls = [rng.uniform(lo, hi) if model.actuator_ctrllimited.all() else rng.uniform(-1, 1, model.nu)
                for _ in range(64)]
    k = [0]

    def step():
        k[0] += 1
        data.ctrl[:] = controls[k[0] % 64]
        mujoco.mj_step(model, data, nstep=nstep)
        if k[0] % 500 == 0:
            mujoco.mj_resetDataKeyframe(model, data, key) if key >= 0 else mujoco.mj_resetData(model, data)

    return step


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args(argv)
    n = args.steps
    rows = []

    reach = gym.make("mjmanip/Reach-v0")
    base = reach.unwrapped
    raw = timed(raw_stepper(base.model, base.frame_skip), n)
    rows.append(("raw mj_step, Reach-v0's model (CRS A465, 9.81 m/s²)", base.dt, raw, 1.0))
    t = timed(env_stepper(base), n)
    rows.append(("Reach-v0, unwrapped", base.dt, t, t / raw))
    t = timed(env_stepper(reach), n)
    rows.append(("Reach-v0 via gymnasium.make (wrappers)", base.dt, t, t / raw))
    reach.close()

    servo_raw = None
    for label, kw in (("projection", dict(measurement="projection")),
                      ("ROI rendering", dict(measurement="rendered")),
                      ("full-frame rendering", dict(measurement="rendered", roi=False))):
        env = gym.make("mjmanip/VisualServo-v0", **kw).unwrapped
        if servo_raw is None:
            servo_raw = timed(raw_stepper(env.model, env.frame_skip), max(n // 4, 50))
            rows.append(("raw mj_step, VisualServo-v0's model (thesis CRS A465)", env.dt, servo_raw, 1.0))
        steps = n // 4 if label == "projection" else max(n // 40, 20)
        t = timed(servo_stepper(env), steps)
        rows.append((f"VisualServo-v0, {label}", env.dt, t, t / servo_raw))
        env.close()

    ref = gym.make("Reacher-v5").unwrapped
    ref_raw = timed(raw_stepper(ref.model, ref.frame_skip), n)
    rows.append(("raw mj_step, Reacher-v5's model", ref.dt, ref_raw, 1.0))
    t = timed(env_stepper(ref), n)
    rows.append(("Gymnasium Reacher-v5, unwrapped", ref.dt, t, t / ref_raw))
    ref.close()

    lines = ["| what | simulated s per step | µs per step | × its raw physics | real-time factor |",
             "|---|---|---|---|---|"]
    for what, dt, sec, ratio in rows:
        lines.append(f"| {what} | {dt:g} | {sec * 1e6:.1f} | {ratio:.2f} | {dt / sec:.1f}× |")
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
