"""Running the benchmark: one episode per (controller, family, level, goal), the table, the figure.

An episode is ``VisualServo-v0`` (closed-form cameras, or rendered with ``measurement="rendered"``) built
for the scenario, its goal seeded, driven by the controller at 1 kHz. It ends with success when
the *true* image point (the marker through the true cameras, whatever the frames went through)
has stayed within ``tolerance_px`` (5) of the goal for ``hold_s`` (0.5 s); at the time limit
(30 s, the environment's); or with a safe stop: the marker lost for 1 s, the simulation
diverging, or the controller raising (its factory, ``reset`` or a step) or returning anything but
finite volts of the right size (the reason in ``error``) — never a crash of the suite. A
controller is named by a string (:func:`mjmanip.servobench.controllers.resolve_controller`: a
built-in or registered name, or ``module:callable``), resolved in the process that runs the
episode. Episodes are independent: any ``concurrent.futures.Executor`` runs them (a dask
``Client.get_executor()`` with ``--scheduler``); the table does not depend on where they ran.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from ..util.checks import choice, number
from ..util.parallel import run_units
from ..vision.sensors import MEASUREMENTS
from .controllers import CONTROL_PERIOD, CONTROLLERS, THREE_JOINTS, Context, camera_rate, resolve_controller
from .plant import DEFAULT_ROBOT, plant
from .scenarios import FAMILIES, LEVELS, perturbed_kinematics, perturbed_rig, scenario

__all__ = ["Episode", "run_episode", "episodes_for", "run_suite", "summarize", "results_markdown", "plot_success",
           "NOT_APPLICABLE"]

#: Draws of a perturbed rig until both cameras see the marker at the start (then the last is kept).
MAX_RIG_DRAWS = 20

#: (controller, family) pairs without rows: the family does not reach that controller's loop.
NOT_APPLICABLE = {("thesis-continuous", "frame_rate"), ("thesis-continuous", "latency")}


@dataclass(frozen=True)
class Episode:
    """One episode to run (picklable); ``controller``: a built-in or registered name or
    ``"module:callable"`` (:func:`mjmanip.servobench.controllers.resolve_controller`);
    ``measurement``: ``"closed-form"`` or ``"rendered"`` cameras
    (:data:`mjmanip.vision.sensors.MEASUREMENTS`)."""

    controller: str
    family: str
    level: str
    seed: int
    measurement: str = "closed-form"
    time_limit_s: float = 30.0
    tolerance_px: float = 5.0
    hold_s: float = 0.5
    robot: str = DEFAULT_ROBOT
    value: object = None  # the family's value instead of the level's (mjmanip.servobench.breaking)


def _environment(ep: Episode, sc, pl, rng: np.random.Generator, env_kwargs: dict):
    """The episode's environment, reset: ``(env, obs, draws)`` — or ``(None, reason, draws)`` when
    the episode has no task.

    A moved camera may not see the arm's start at all, and then no visual controller can begin:
    such a draw is not a perturbation to be robust to but a set-up without a task, so it is drawn
    again (the same draws for every controller: the generator is the episode's). So is a draw whose
    cameras see no goal region at all; when no draw does (a magnitude past where the cameras lose
    the workspace) the episode has no task: recorded as such, not a success."""
    from ..envs.visual_servo import NoGoalInView, VisualServoEnv

    offset, angle = sc.rig_scale if sc.rig_scale else (0.0, 0.0)
    draws = 0
    while True:
        draws += 1
        true_rig = perturbed_rig(pl.rig, offset, angle, sc.focal_error, rng)
        last = true_rig is pl.rig or draws == MAX_RIG_DRAWS  # an unperturbed rig is drawn once
        env = VisualServoEnv(pl.robot, rig=true_rig, measurement=ep.measurement, control_period=CONTROL_PERIOD,
                             time_limit=ep.time_limit_s + 1.0, terminate_on_goal=False, **env_kwargs)
        try:
            obs, _ = env.reset(seed=ep.seed, options=dict(sc.reset_options))
        except NoGoalInView as exc:
            env.close()
            if last:
                return None, f"{exc} ({draws} camera draw{'s' if draws > 1 else ''})", draws
            continue
        if last or np.all(obs["visible"]):
            return env, obs, draws
        env.close()


def run_episode(ep: Episode) -> dict:
    """Run one episode (module docstring) and return its metrics."""
    from ..envs.base import SimulationDiverged

    t0 = time.perf_counter()
    factory = resolve_controller(ep.controller)  # a name that does not resolve is the set-up's error, not a stop
    sc = scenario(ep.family, ep.level, ep.seed, value=ep.value)
    rng = np.random.default_rng(1_000_003 * ep.seed + 7)
    pl = plant(ep.robot)
    robot = pl.robot
    fps = camera_rate(ep.controller, sc.env_kwargs.get("camera_fps", 22.0))
    # a learned controller's action keywords (learned:PATH): the action mode it was trained with
    env_kwargs = {**sc.env_kwargs, "camera_fps": fps, **getattr(factory, "env_kwargs", {})}
    env, obs, draws = _environment(ep, sc, pl, rng, env_kwargs)
    if env is None:  # obs: why there is no task
        return _without_task(ep, obs, draws, t0)
    try:
        rig_now = env.rig  # the true rig as reset left it (θ1 applied)
        ctx = Context(model=perturbed_kinematics(robot, sc.kinematic_error), true_robot=robot, true_rig=rig_now,
                      gains=pl.gains, motor_scale=pl.motor_scale, nominal_rig=pl.rig)
        goal = env.goal.copy()
        e0 = env.true_image_point() - goal
        d0 = e0 / max(float(np.linalg.norm(e0)), 1e-9)
        hold_steps = int(round(ep.hold_s / CONTROL_PERIOD))
        steps = int(round(ep.time_limit_s / CONTROL_PERIOD))
        held, success_t, stop, error, overshoot, peak = 0, None, None, None, 0.0, 0.0
        err = float(np.linalg.norm(e0))
        shape = env.action_space.shape
        try:  # a factory or reset that fails is the controller's failure too: a safe stop before the first step
            policy = factory(ctx)
            policy.reset(obs)
        except Exception as exc:  # noqa: BLE001  (any user controller's failure)
            stop, error, steps = "controller_error", f"{type(exc).__name__}: {exc}", 0
        for _ in range(steps):
            try:  # a controller that fails ends its episode as a safe stop, with the reason, not the suite
                action = np.asarray(policy(obs), dtype=float)
            except Exception as exc:  # noqa: BLE001  (any user controller's failure)
                stop, error = "controller_error", f"{type(exc).__name__}: {exc}"
                break
            if action.shape != shape or not np.all(np.isfinite(action)):
                stop, error = "invalid_action", f"the controller returned {action.tolist()}; expected {shape[0]} finite volts"
                break
            if env.servo_amplifier is None:  # the action is the volts
                peak = max(peak, float(np.max(np.abs(action))))
            try:
                obs, _, terminated, truncated, info = env.step(action)
            except SimulationDiverged:
                stop = "diverged"
                break
            if env.servo_amplifier is not None:  # set-points: the volts are the inner loop's
                peak = max(peak, float(np.max(env.servo_amplifier.peak_u)))
            e = env.true_image_point() - goal
            err = float(np.linalg.norm(e))
            overshoot = max(overshoot, float(-(e @ d0)))
            held = held + 1 if err <= ep.tolerance_px else 0
            if held >= hold_steps:
                success_t = float(env.data.time)
                break
            if terminated:
                stop = info.get("termination") or "terminated"
                break
        gp = env.goal_point
        mm = float(1e3 * np.linalg.norm(env.marker_position() - gp)) if gp is not None else math.nan
    finally:
        env.close()
    return {"controller": ep.controller, "family": ep.family, "level": ep.level, "seed": ep.seed, "robot": ep.robot,
            "success": success_t is not None, "time_s": success_t, "final_px": err, "final_mm": mm,
            "overshoot_px": overshoot, "peak_v": peak, "stop": stop, "error": error, "rig_draws": draws,
            "measurement": ep.measurement,
            "wall_s": time.perf_counter() - t0}


def episodes_for(controllers, families, goals: int, *, levels=LEVELS, measurement: str = "closed-form",
                 time_limit_s: float = 30.0, robot: str = DEFAULT_ROBOT) -> list[Episode]:
    """Every episode of the suite; the "none" level once per controller (family ``"none"``)."""
    number(goals, "goals", integer=True, minimum=1)
    choice(measurement, "measurement", MEASUREMENTS)
    n = plant(robot).robot.n  # validates the robot
    for c in controllers:
        resolve_controller(c)  # ControllerSpecError (a ValueError) naming the spec and what is wrong
        if c in THREE_JOINTS and n != 3:
            others = [k for k in CONTROLLERS if k not in THREE_JOINTS]
            raise ValueError(f"controller {c!r} needs a 3-joint robot (the thesis law's J is 3 × 3); {robot!r} has "
                             f"{n} joints — choose among {', '.join(others)}")
    for f in families:
        choice(f, "family", FAMILIES)
    eps = []
    for c in controllers:
        for seed in range(goals):
            eps.append(Episode(c, "none", "none", seed, measurement, time_limit_s, robot=robot))
        for f in families:
            if (c, f) in NOT_APPLICABLE:
                continue
            for lev in levels:
                if lev == "none":
                    continue
                for seed in range(goals):
                    eps.append(Episode(c, f, lev, seed, measurement, time_limit_s, robot=robot))
    return eps


def run_suite(episodes: list[Episode], executor: Executor | None = None, on_done=None, *, done=None,
              on_result=None) -> list[dict]:
    """Run the episodes (in order), serially or through ``executor``; ``on_done(k)`` after each, with
    k the number finished. For a long run (:func:`mjmanip.util.parallel.run_units`): ``done``, the
    results already finished (index → result), are not run again; ``on_result(i, result)`` as each
    finishes; an episode whose worker process died runs again on a fresh pool, and is recorded as
    failed (:func:`failed_episode`) if it kills a worker twice."""
    finished = [len(done or {})]

    def record(i: int, r: dict) -> None:
        finished[0] += 1
        if on_result is not None:
            on_result(i, r)
        if on_done is not None:
            on_done(finished[0])

    return run_units(run_episode, episodes, executor=executor, done=done,
                     on_result=record, on_failure=lambda ep, exc: failed_episode(ep, f"{type(exc).__name__}: {exc}"))


def failed_episode(ep: Episode, error: str) -> dict:
    """The record of an episode that could not run to its end (its worker process died twice):
    not a success, ``stop`` = ``"worker_failed"`` and the reason in ``error``."""
    return _not_run(ep, "worker_failed", error, None, 0.0)


def _without_task(ep: Episode, error: str, draws: int, t0: float) -> dict:
    """The record of an episode whose cameras see no goal region (``stop`` = ``"no_goal_in_view"``)."""
    return _not_run(ep, "no_goal_in_view", error, draws, time.perf_counter() - t0)


def _not_run(ep: Episode, stop: str, error: str, draws, wall: float) -> dict:
    return {"controller": ep.controller, "family": ep.family, "level": ep.level, "seed": ep.seed, "robot": ep.robot,
            "success": False, "time_s": None, "final_px": math.nan, "final_mm": math.nan, "overshoot_px": math.nan,
            "peak_v": math.nan, "stop": stop, "error": error, "rig_draws": draws,
            "measurement": ep.measurement, "wall_s": wall}


def _nan_pct(values, q):
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    return float(np.percentile(v, q)) if v.size else None


def summarize(results: list[dict], families) -> list[dict]:
    """One row per controller × family × level (the "none" episodes repeated as each family's
    "none" row) with the suite's metrics."""
    rows = []
    controllers = list(dict.fromkeys(r["controller"] for r in results))
    for c in controllers:
        none = [r for r in results if r["controller"] == c and r["family"] == "none"]
        for f in families:
            if (c, f) in NOT_APPLICABLE:
                continue
            for lev in LEVELS:
                sel = none if lev == "none" else [r for r in results if r["controller"] == c and r["family"] == f
                                                   and r["level"] == lev]
                if not sel:
                    continue
                ok = [r for r in sel if r["success"]]
                rows.append({
                    "controller": c, "family": f, "level": lev, "episodes": len(sel),
                    "success_rate": len(ok) / len(sel),
                    "median_time_s": _nan_pct([r["time_s"] for r in ok], 50),
                    "p90_time_s": _nan_pct([r["time_s"] for r in ok], 90),
                    "median_final_px": _nan_pct([r["final_px"] for r in sel], 50),
                    "median_final_mm": _nan_pct([r["final_mm"] for r in sel], 50),
                    "median_overshoot_px": _nan_pct([r["overshoot_px"] for r in sel], 50),
                    "peak_v": max(r["peak_v"] for r in sel),
                    "safe_stops": {s: sum(1 for r in sel if r["stop"] == s) for s in
                                   sorted({r["stop"] for r in sel if r["stop"]})},
                })
    return rows


def _f(v, spec=".3g"):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def results_markdown(rows: list[dict], meta: dict | None = None) -> str:
    """:func:`summarize`'s rows as a Markdown table. ``meta`` (optional, as are both its keys):
    ``"title"`` — the heading becomes "Servo benchmark: TITLE" — and ``"description"``, a paragraph
    between the heading and the table (the command's: the plant, the success rule, the run)."""
    meta = meta or {}
    title, description = meta.get("title"), meta.get("description")
    lines = [f"# Servo benchmark: {title}" if title else "# Servo benchmark", ""]
    if description:
        lines += [description, ""]
    lines += [
             "| controller | family | level | episodes | success | median time (s) | p90 time (s) | median final "
             "(px) | median final (mm) | median overshoot (px) | peak \\|v\\| (V) | safe stops |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        stops = ", ".join(f"{k}: {v}" for k, v in r["safe_stops"].items()) or "—"
        lines.append(f"| {r['controller']} | {r['family']} | {r['level']} | {r['episodes']} | "
                     f"{100 * r['success_rate']:.0f} % | {_f(r['median_time_s'])} | {_f(r['p90_time_s'])} | "
                     f"{_f(r['median_final_px'])} | {_f(r['median_final_mm'])} | {_f(r['median_overshoot_px'])} | "
                     f"{_f(r['peak_v'])} | {stops} |")
    return "\n".join(lines)


def plot_success(rows: list[dict], families, path) -> None:
    """Success rate against level, one panel per family, one line per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 4
    nrow = math.ceil(len(families) / cols)
    fig, axes = plt.subplots(nrow, cols, figsize=(3.2 * cols, 2.6 * nrow), dpi=90, squeeze=False)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    markers = "osD^vP*X"
    for ax, f in zip(axes.flat, families):
        for k, c in enumerate(controllers):
            pts = [(LEVELS.index(r["level"]), 100 * r["success_rate"]) for r in rows
                   if r["controller"] == c and r["family"] == f]
            if pts:
                x, y = zip(*sorted(pts))
                dodge = 0.08 * (k - (len(controllers) - 1) / 2)  # equal rates stay visible side by side
                ax.plot(np.add(x, dodge), y, "-", marker=markers[k % len(markers)], ms=4, lw=1.2,
                        color=f"C{k}", label=c)
        ax.set_xticks(range(len(LEVELS)))
        ax.set_xticklabels(LEVELS, fontsize=7)
        ax.set_ylim(-5, 105)
        ax.set_title(f, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(families):]:
        ax.axis("off")
    axes.flat[0].set_ylabel("success (%)")
    axes.flat[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
