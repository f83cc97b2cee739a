"""Environment step costs against their own raw physics, side by side in one run.

    python -m mjmanip.benchmarks.env [--quick] [--markdown FILE]

``mjmanip/Reach-v0`` (unwrapped and through ``gymnasium.make``), ``mjmanip/VisualServo-v0``
(closed-form projection, ROI and full-frame rendering; :func:`servo_actions`), the projection
step's MuJoCo work alone (:func:`visual_servo_floor_row`) and Gymnasium's ``Reacher-v5``, each timed
call by call beside raw ``mujoco.mj_step`` on the same model and actions (:func:`paired`);
docs/gymnasium.md (*Step costs*) says how and what it found. The vector environment
(:mod:`mjmanip.envs.vector`) is timed the same way beside Gymnasium's ``SyncVectorEnv`` of the
same copies (:func:`vector_row`, :func:`vector_rows`; docs/gymnasium.md, *Vector environments*).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Callable

import gymnasium as gym
import mujoco
import numpy as np

import mjmanip  # noqa: F401  (headless GL, registers the environments)

__all__ = ["paired", "servo_actions", "reach_row", "visual_servo_row", "visual_servo_floor_row", "reacher_row",
           "vector_row", "vector_rows", "rows", "main"]


def paired(env_step: Callable[[int], None], raw_step: Callable[[int], None], n: int) -> tuple[float, float]:
    """Median seconds per call of ``env_step(k)`` and ``raw_step(k)``, k = 0 … n−1, called
    alternately (the environment first)."""
    clock = time.perf_counter_ns
    te, tr = np.empty(n), np.empty(n)
    for k in range(n):
        t0 = clock()
        env_step(k)
        t1 = clock()
        raw_step(k)
        t2 = clock()
        te[k], tr[k] = t1 - t0, t2 - t1
    return float(np.median(te)) * 1e-9, float(np.median(tr)) * 1e-9


def _raw(model: mujoco.MjModel, nstep: int):
    """A second MjData of ``model`` and ``(reset, step(action))`` on it."""
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")

    def reset() -> None:
        mujoco.mj_resetDataKeyframe(model, data, key) if key >= 0 else mujoco.mj_resetData(model, data)
        mujoco.mj_forward(model, data)

    def step(action) -> None:
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=nstep)

    return data, reset, step


def _pair_random(env, n: int, seed: int, episode: int) -> tuple[float, float]:
    """Random actions (64 drawn once), both sides reset every ``episode`` steps or when the
    environment ends an episode."""
    base = env.unwrapped
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(64)]
    _, raw_reset, raw_step = _raw(base.model, base.frame_skip)
    raw_reset()
    state = {"k": 0}

    def e(k: int) -> None:
        _, _, term, trunc, _ = env.step(actions[k % 64])
        state["k"] += 1
        if term or trunc or state["k"] >= episode:
            env.reset()
            raw_reset()
            state["k"] = 0

    return paired(e, lambda k: raw_step(actions[k % 64]), n)


def servo_actions(env, steps: int, seed: int = 0) -> np.ndarray:
    """Motor volts of a joint-space PD with gravity feed-forward around a slowly moving reference
    near home, run on ``env`` (VisualServo-v0, CRS A465) from the ``test-one`` reset: actions that
    keep the marker in both views, to replay."""
    from mjmanip.model import crs_a465

    env.reset(seed=seed, options={"preset": "test-one"})
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 3)
    home = env.robot.qhome
    out = np.empty((steps, env.model.nu), dtype=np.float32)
    for k in range(steps):
        t, q, qd = env.data.time, env.data.qpos, env.data.qvel
        ref = home + 0.08 * np.sin(0.7 * t + phase)
        tau = crs_a465.gravity(q) + 400.0 * (ref - q) - 20.0 * qd
        out[k] = np.clip(tau / crs_a465.VOLT_TO_TORQUE, -70, 70)
        env.step(out[k])
    return out


def _row(name: str, what: str, sec: float, raw: float, dt: float, anchor: str) -> dict:
    return {"name": name, "what": what, "value": sec * 1e6, "unit": "µs per step", "anchor": anchor,
            "anchor_value": raw * 1e6, "ratio": sec / raw, "realtime_factor": dt / sec}


def reach_row(n: int = 3000, *, wrapped: bool = False) -> dict:
    """Reach-v0 (CRS A465, 0.02 s per step, random volts) against raw ``mj_step(nstep=20)``."""
    env = gym.make("mjmanip/Reach-v0") if wrapped else gym.make("mjmanip/Reach-v0").unwrapped
    sec, raw = _pair_random(env, n, 0, 500)
    dt = env.unwrapped.dt
    env.close()
    name = "env_step_reach_wrapped" if wrapped else "env_step_reach"
    what = "Reach-v0 via gymnasium.make (its wrappers)" if wrapped else "Reach-v0 step, unwrapped"
    return _row(name, what, sec, raw, dt, "raw mj_step(nstep=20), same model and actions")


def visual_servo_row(measurement: str = "closed-form", n: int = 600, *, roi: bool = True) -> dict:
    """VisualServo-v0 (thesis CRS A465 and rig, 0.05 s per step) replaying PD actions, against raw
    ``mj_step(nstep=50)`` on the same actions."""
    env = gym.make("mjmanip/VisualServo-v0", measurement=measurement, roi=roi).unwrapped
    actions = servo_actions(env, n)
    env.reset(seed=0, options={"preset": "test-one"})
    _, raw_reset, raw_step = _raw(env.model, env.frame_skip)
    raw_reset()
    sec, raw = paired(lambda k: env.step(actions[k]), lambda k: raw_step(actions[k]), n)
    dt = env.dt
    env.close()
    label = {"closed-form": "projection"}.get(measurement, "ROI rendering" if roi else "full-frame rendering")
    name = {"closed-form": "env_step_visual_servo_projection"}.get(
        measurement, "env_step_visual_servo_roi" if roi else "env_step_visual_servo_full_frame")
    return _row(name, f"VisualServo-v0 step, {label}", sec, raw, dt, "raw mj_step(nstep=50), same model and actions")


def visual_servo_floor_row(n: int = 600) -> dict:
    """What a VisualServo-v0 projection step cannot avoid, against the same raw physics: the
    physics in the chunks the camera clock cuts (one ``mj_step`` per chunk), the positions at each
    frame (``mj_kinematics``) with the closed-form projection of the marker, and the positions of
    the new state — no observation, reward or bookkeeping. The environment's ratio minus this one
    is its Python."""
    from mjmanip.control.sampling import Clock

    env = gym.make("mjmanip/VisualServo-v0", measurement="closed-form").unwrapped
    actions = servo_actions(env, n)
    env.reset(seed=0, options={"preset": "test-one"})
    model, data, sensor = env.model, env.data, env.loop.sensor
    h = float(model.opt.timestep)
    clock = Clock(env.frame_period, h)
    clock.reset(float(data.time))
    nstep = env.frame_skip
    _, raw_reset, raw_step = _raw(model, nstep)
    raw_reset()

    def floor_step(k: int) -> None:
        data.ctrl[:] = actions[k]
        left = nstep
        while left > 0:
            t = data.time
            if clock.due(t):
                mujoco.mj_kinematics(model, data)
                sensor.measure(data)
                clock.advance(t)
            m = min(clock.steps_until_due(t), left)
            mujoco.mj_step(model, data, nstep=m)
            left -= m
        mujoco.mj_kinematics(model, data)

    sec, raw = paired(floor_step, lambda k: raw_step(actions[k]), n)
    dt = env.dt
    env.close()
    return _row("env_step_visual_servo_projection_floor",
                "VisualServo-v0 projection: its unavoidable MuJoCo work alone (physics cut at the frames, kinematics "
                "and projection per frame)", sec, raw, dt, "raw mj_step(nstep=50), same model and actions")


def reacher_row(n: int = 3000) -> dict:
    """Gymnasium's Reacher-v5 against its own raw physics (the reference for a MuJoCo env's cost)."""
    env = gym.make("Reacher-v5").unwrapped
    sec, raw = _pair_random(env, n, 0, 50)
    dt = env.dt
    env.close()
    return _row("env_step_reacher_v5", "Gymnasium Reacher-v5 step, unwrapped (reference)", sec, raw, dt,
                "raw mj_step(nstep=2), Reacher-v5's model and actions")


def vector_row(num_envs: int, n: int, *, nthread: int | None = None, env: str = "reach") -> dict:
    """Copy-steps per second of the vector environment (:class:`mjmanip.envs.vector.ThreadedVectorEnv`,
    ``nthread`` threads, default one per CPU) against Gymnasium's ``SyncVectorEnv`` of the same
    ``num_envs`` copies, seeds and random actions, ``n`` calls each, alternately (:func:`paired`).
    ``env``: ``"reach"`` (Reach-v0) or ``"visual_servo"`` (VisualServo-v0, closed-form cameras).
    ``ratio`` is the speed-up (SyncVectorEnv's time per call ÷ the vector env's)."""
    from mjmanip.envs.vector import make_vector_env

    env_id, kwargs = {"reach": ("mjmanip/Reach-v0", {}),
                      "visual_servo": ("mjmanip/VisualServo-v0", {"measurement": "closed-form"})}[env]
    vec = make_vector_env(env_id, num_envs, nthread=nthread, **kwargs)
    ref = gym.make_vec(env_id, num_envs, vectorization_mode="sync", **kwargs)
    vec.reset(seed=0)
    ref.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(vec.action_space.low, vec.action_space.high, (64, *vec.action_space.shape)).astype(np.float32)
    sec, sync = paired(lambda k: vec.step(actions[k % 64]), lambda k: ref.step(actions[k % 64]), n)
    threads = vec.nthread
    vec.close()
    ref.close()
    suffix = "" if nthread is None else f"_{threads}thread"
    label = "Reach-v0" if env == "reach" else "VisualServo-v0 (closed-form)"
    return {"name": f"vector_env_{env}_steps_per_s_n{num_envs}{suffix}",
            "what": f"{label} vector env, {num_envs} copies on {threads} thread(s)", "value": num_envs / sec,
            "unit": "env steps/s", "anchor": f"SyncVectorEnv of the same {num_envs} copies and actions",
            "anchor_value": num_envs / sync, "ratio": sync / sec, "nthread": threads, "num_envs": num_envs}


def parallel_physics_row(num_envs: int, n: int, nthread: int | None = None) -> dict:
    """How many cores the run had: the physics alone of ``num_envs`` Reach-v0 copies (20 steps
    each, random volts) in one ``mujoco.rollout`` call on ``nthread`` C threads (default one per
    CPU) against the same call on the calling thread, alternately. No Python, no GIL: a ratio near
    1 says the other cores were busy, and bounds what the vector environment could gain."""
    from mujoco import rollout

    from mjmanip.envs.vector import default_nthread

    threads = default_nthread(num_envs) if nthread is None else int(nthread)
    env = gym.make("mjmanip/Reach-v0").unwrapped
    model = env.model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty((num_envs, mujoco.mj_stateSize(model, spec)))
    for i in range(num_envs):
        env.reset(seed=i)
        mujoco.mj_getState(model, env.data, state[i], spec)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(env.action_space.low, env.action_space.high, (num_envs, 1, model.nu)).repeat(env.frame_skip, 1)
    env.close()
    pools = [rollout.Rollout(nthread=threads), rollout.Rollout(nthread=0)]
    datas = [[mujoco.MjData(model) for _ in range(threads)], [mujoco.MjData(model)]]
    outs = [np.empty((num_envs, ctrl.shape[1], state.shape[1])) for _ in pools]

    def call(k: int) -> None:
        pools[k].rollout(model, datas[k], state, ctrl, state=outs[k])

    par, one = paired(lambda _: call(0), lambda _: call(1), n)
    for p in pools:
        p.close()
    return {"name": f"parallel_physics_n{num_envs}", "what": f"the physics alone of {num_envs} Reach-v0 copies, "
            f"mujoco.rollout on {threads} C threads (the cores the run had)", "value": num_envs / par,
            "unit": "env steps/s", "anchor": "the same rollout on the calling thread", "anchor_value": num_envs / one,
            "ratio": one / par, "nthread": threads, "num_envs": num_envs}


def vector_rows(quick: bool = False) -> list[dict]:
    """The vector environment against SyncVectorEnv: Reach-v0 at N = 1, 8, 64 on every CPU, at
    N = 64 on one thread (the scaling with cores), VisualServo-v0 closed-form at N = 64, and the
    cores the run had (:func:`parallel_physics_row`)."""
    scale = 1 if quick else 2
    return [vector_row(1, 1000 * scale), vector_row(8, 250 * scale), vector_row(64, 40 * scale),
            vector_row(64, 40 * scale, nthread=1), vector_row(64, 10 * scale, env="visual_servo"),
            parallel_physics_row(64, 40 * scale)]


def rows(quick: bool = False) -> list[dict]:
    """Every row of this benchmark (``quick``: fewer steps)."""
    n = 1000 if quick else 3000
    out = [reach_row(n), reach_row(n, wrapped=True), visual_servo_row("closed-form", n // 3),
           visual_servo_floor_row(n // 3)]
    out.append(visual_servo_row("rendered", n // 30 if quick else n // 15))
    if not quick:
        out.append(visual_servo_row("rendered", 30, roi=False))
    out.append(reacher_row(n))
    out.extend(vector_rows(quick))
    return out


def markdown(rows_: list[dict]) -> str:
    vector = [r for r in rows_ if r["unit"] == "env steps/s"]
    steps = [r for r in rows_ if r["unit"] != "env steps/s"]
    lines = []
    if steps:
        lines = ["| what | µs per step | anchor | anchor µs | ratio | real-time factor |", "|---|---|---|---|---|---|"]
    for r in steps:
        lines.append(f"| {r['what']} | {r['value']:.1f} | {r['anchor']} | {r['anchor_value']:.1f} | {r['ratio']:.2f} "
                     f"| {r['realtime_factor']:.1f}× |")
    if vector:
        if lines:
            lines.append("")
        lines += ["| what | env steps/s | anchor | anchor steps/s | speed-up |", "|---|---|---|---|---|"]
        lines += [f"| {r['what']} | {r['value']:.0f} | {r['anchor']} | {r['anchor_value']:.0f} | {r['ratio']:.2f}× |"
                  for r in vector]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps")
    ap.add_argument("--vector", action="store_true", help="only the vector environment's rows")
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args(argv)
    text = markdown(vector_rows(args.quick) if args.vector else rows(args.quick))
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
