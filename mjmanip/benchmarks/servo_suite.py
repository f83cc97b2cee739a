"""The eye-to-hand visual-servoing benchmark (``mjmanip bench servo-suite``; docs/benchmark.md).

    mjmanip bench servo-suite [--quick] [--controllers NAME|MODULE:CALLABLE,…] [--families F,G,…]
                              [--goals N] [--robot NAME|FILE] [--measurement {closed-form,rendered}]
                              [--workers N | --scheduler ADDRESS] [--no-throughput] --out DIR

``--controllers`` takes built-in names or ``module:callable`` factories of your own. Writes
``DIR/results.json`` (a row per controller × family × level, every episode, the rendered
``throughput``), ``DIR/results.md`` and ``DIR/success.png``; docs/benchmark.md says what each holds.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mjmanip.servobench.controllers import CONTROLLERS
from mjmanip.servobench.plant import plant
from mjmanip.servobench.runner import (episodes_for, plot_success, results_markdown, run_suite, summarize)
from mjmanip.servobench.scenarios import FAMILIES, LEVEL_VALUES, LEVELS
from mjmanip.util.files import check_output_dir
from mjmanip.util.journal import RunJournal
from mjmanip.util.jsonio import write_json
from mjmanip.util.parallel import executor_for

from .common import check_scheduler, cwd_on_path, parse_run, start_journal
from mjmanip.util.progress import advance, progress_bar
from mjmanip.util.signals import interrupt_status, sigterm_as_interrupt
from mjmanip.vision.sensors import MEASUREMENTS

__all__ = ["main", "throughput", "one_core_throughput", "throughput_rows", "default_controllers"]


def _rendering_floor(sensor, data, frames: int) -> float:
    """Wall seconds of ``frames`` renders and segmentations of both cameras at the current pose
    (the ROI windows at the tracked prediction): what a rendered loop cannot avoid."""
    t = time.perf_counter()
    for _ in range(frames):
        sensor.measure(data)
    return time.perf_counter() - t


def _physics_floor(model, qpos, steps: int) -> float:
    """Wall seconds of ``steps`` bare ``mj_step`` from ``qpos``."""
    import mujoco

    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    t = time.perf_counter()
    mujoco.mj_step(model, d, nstep=steps)
    return time.perf_counter() - t


def _throughput_record(seconds: float, wall: float, render: float, physics: float, setup: str) -> dict:
    return {"simulated_s": seconds, "wall_s": wall, "realtime_factor": seconds / wall,
            "render_floor_factor": seconds / render, "physics_factor": seconds / physics,
            "of_floor": render / wall, "setup": setup}


def throughput(seconds: float = 3.0, path: str = "env") -> dict:
    """The rendered thesis loop (thesis resolution, 22 frames/s, ROI; the multirate law at 1 kHz):
    simulated seconds per wall second, against the rendering floor measured in the same process —
    the same frames' renders and segmentation and nothing else — and the physics alone.

    ``path="env"``: VisualServo-v0 stepped at 1 ms by the thesis policy on its observations
    (:class:`mjmanip.envs.policies.ThesisServo`); ``path="loop"``: the law inside the servo loop
    (:func:`mjmanip.servo.plant.build_loop` of the thesis plant, as ``mjmanip servo`` runs it, its
    log included)."""
    if path == "env":
        return _env_throughput(seconds)
    if path == "loop":
        return _loop_throughput(seconds)
    raise ValueError(f"throughput: path must be 'env' or 'loop', got {path!r}")


def _env_throughput(seconds: float) -> dict:
    import gymnasium as gym

    import mjmanip  # noqa: F401  (registers the environments)
    from mjmanip.envs.policies import ThesisServo, env_kwargs
    from mjmanip.model import robots

    env = gym.make("mjmanip/VisualServo-v0", measurement="rendered", **env_kwargs("multirate")).unwrapped
    policy = ThesisServo(robots.crs_a465(), env.dt, sampling="multirate")
    obs, _ = env.reset(seed=0, options={"preset": "test-one"})
    policy.reset(obs)
    steps = int(round(seconds / env.dt))
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, *_ = env.step(policy(obs))
    wall = time.perf_counter() - t0
    render = _rendering_floor(env.loop.sensor, env.data, int(round(seconds / env.frame_period)))
    physics = _physics_floor(env.model, env.data.qpos, steps)
    env.close()
    return _throughput_record(seconds, wall, render, physics, "VisualServo-v0 rendered, 2452x1026, 22 frames/s, ROI, "
                              "thesis policy at 1 kHz, one process")


def _loop_throughput(seconds: float) -> dict:
    import numpy as np

    from mjmanip.servo.experiments import THESIS_Y_GOAL, ServoConfig, thesis_plant
    from mjmanip.servo.loop import Goal, GoalSchedule
    from mjmanip.servo.plant import build_loop

    plant = thesis_plant(ServoConfig(sampling="multirate", measurement="rendered"))
    loop = build_loop(plant, GoalSchedule([Goal(np.asarray(THESIS_Y_GOAL, dtype=float))], advance=False))
    try:
        loop.start()
        t0 = time.perf_counter()
        res = loop.run(until=seconds)
        wall = time.perf_counter() - t0
        render = _rendering_floor(loop.sensor, loop.data, res.frames - 1)  # the run's frames after the first
        physics = _physics_floor(loop.model, loop.data.qpos, int(round(seconds / loop.dt)))
    finally:
        loop.sensor.close()
    return _throughput_record(seconds, wall, render, physics, "the thesis loop (mjmanip servo's), rendered, 2452x1026, "
                              "22 frames/s, ROI, multirate law at 1 kHz, log every 5 ms, one process")


def one_core_throughput(seconds: float = 3.0, path: str = "env") -> dict:
    """:func:`throughput` on one core: in a child process pinned to one CPU
    (``sched_setaffinity``) with Mesa's llvmpipe rasterising on the calling thread
    (``LP_NUM_THREADS=0``), so that simulation, control and rendering share that core. On
    llvmpipe this is also the faster setting for small ROI renders: each read-back otherwise waits
    for a hand-off to the rasteriser threads (≈ 0.1 ms), while full frames render about 1.6×
    slower (docs/benchmarks.md)."""
    import json
    import os
    import subprocess

    from ..util.jsonio import from_jsonable

    code = ("import os\n"
            "if hasattr(os, 'sched_setaffinity'):\n"
            "    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
            "from mjmanip.benchmarks.servo_suite import throughput\n"
            "from mjmanip.util.jsonio import dumps\n"
            f"print(dumps(throughput({float(seconds)!r}, {path!r}), indent=None))\n")
    env = dict(os.environ, LP_NUM_THREADS="0")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"one-core throughput run failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
    out = from_jsonable(json.loads(proc.stdout.strip().splitlines()[-1]))
    out["setup"] += "; one CPU (sched_setaffinity), LP_NUM_THREADS=0"
    return out


def throughput_rows(seconds: float = 3.0) -> list[dict]:
    """:func:`throughput` as rows of ``mjmanip bench all`` (simulated s per wall s; anchor: the
    rendering floor measured in the same process): ``thesis_policy_rendered_realtime`` (the
    environment under the thesis policy, one core), ``..._default_gl`` (the same in this process,
    Mesa's default rasteriser threads), and the law inside the servo loop on one core:
    ``thesis_policy_rendered_floor_fraction`` (the fraction of the rendering floor) and
    ``thesis_loop_rendered_realtime`` (its real-time factor), one measurement."""
    rows = []
    for name, tp, how in (("thesis_policy_rendered_realtime", one_core_throughput(seconds), "one core"),
                          ("thesis_policy_rendered_realtime_default_gl", throughput(seconds),
                           "this process, default llvmpipe threads")):
        rows.append({"name": name,
                     "what": "VisualServo-v0 rendered (2452x1026, both cameras at 22 frames/s, ROI) under the thesis "
                             f"policy (multirate, 1 kHz), {how}", "value": tp["realtime_factor"],
                     "unit": "simulated s per wall s", "anchor": "the same frames' rendering and segmentation alone",
                     "anchor_value": tp["render_floor_factor"], "ratio": tp["of_floor"],
                     "physics_alone": tp["physics_factor"], "setup": tp["setup"]})
    tp = one_core_throughput(seconds, "loop")
    what = ("the thesis loop (multirate law at 1 kHz inside the servo loop, rendered 2452x1026, 22 frames/s, ROI), "
            "one core")
    common = {"anchor": "the same frames' rendering and segmentation alone (simulated s per wall s)",
              "anchor_value": tp["render_floor_factor"], "ratio": tp["of_floor"], "physics_alone": tp["physics_factor"],
              "setup": tp["setup"]}
    rows.append({"name": "thesis_policy_rendered_floor_fraction", "what": what, "value": tp["of_floor"],
                 "unit": "of the rendering floor", **common})
    rows.append({"name": "thesis_loop_rendered_realtime", "what": what, "value": tp["realtime_factor"],
                 "unit": "simulated s per wall s", **common})
    return rows


def default_controllers(measurement: str = "closed-form") -> list[str]:
    """Every registered controller; with ``measurement="rendered"`` all but ``thesis-continuous`` (a
    frame every millisecond: 1000 renders per simulated second)."""
    return [c for c in CONTROLLERS if not (measurement == "rendered" and c == "thesis-continuous")]


def _interrupted(args, journal: RunJournal, episodes, families, goals: int, measurement: str, exc) -> int:
    """Ctrl-C or SIGTERM: the table of what finished (written as a partial result), the resume command."""
    finished = journal.finished()
    results = [finished[k] for k in sorted(finished)]
    rows = summarize(results, families)
    meta = {"title": f"interrupted after {len(results)} of {len(episodes)} episodes ({measurement} cameras, "
                     f"{goals} goal{'' if goals == 1 else 's'} per scenario)",
            "description": "Partial: the rows hold the episodes that finished; resume to complete the table."}
    write_json(args.out / "results.json", {"rows": rows, "episodes": results, "meta": meta, "partial": True,
                                          "families": families, "goals": goals, "robot": args.robot})
    (args.out / "results.md").write_text(results_markdown(rows, meta) + "\n")
    if rows:
        print(results_markdown(rows, meta))
    print(f"\nservo suite interrupted: {len(results)} of {len(episodes)} episodes finished and kept in "
          f"{args.out / 'journal'}; resume with: mjmanip bench servo-suite --resume {args.out}", file=sys.stderr)
    return interrupt_status(exc)


def _parser() -> argparse.ArgumentParser:
    """The suite's options (``mjmanip bench servo-suite --help``)."""
    ap = argparse.ArgumentParser(prog="mjmanip bench servo-suite", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("out/servo_suite"),
                    help="output folder: results.json, results.md, success.png and the journal (default out/servo_suite)")
    ap.add_argument("--quick", action="store_true", help="3 goals per scenario (closed-form cameras unless --measurement rendered)")
    ap.add_argument("--controllers", default=None, help=f"comma-separated, of {', '.join(CONTROLLERS)} or "
                    "module:callable, a controller factory of your own imported by name in every worker (e.g. "
                    "mymodule:make; the rows are named by the spec) (default all built-in; with --measurement "
                    "rendered all but thesis-continuous, whose camera takes a frame every millisecond: 1000 "
                    "rendered frames per simulated second; docs/benchmark.md)")
    ap.add_argument("--families", default=",".join(FAMILIES), help=f"comma-separated, of {', '.join(FAMILIES)}")
    ap.add_argument("--goals", type=int, default=None, help="seeded goals per scenario (quick 3, else 20)")
    ap.add_argument("--robot", default="crs_a465", help="the plant: crs_a465 (the thesis' case, default), another "
                    "predefined robot or a robot file (CRS motors scaled, placement-rule cameras, gains transferred)")
    ap.add_argument("--measurement", choices=MEASUREMENTS, default="closed-form",
                    help="closed-form: the closed-form projection of the marker (default); rendered: rendered, "
                         "segmented frames")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 1: serial)")
    ap.add_argument("--scheduler", default=None, help="dask scheduler address, e.g. tcp://10.0.0.5:8786")
    ap.add_argument("--no-throughput", action="store_true", help="skip the rendered throughput measurement")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar on standard error")
    ap.add_argument("--resume", type=Path, default=None, metavar="DIR",
                    help="continue the interrupted run in DIR (its journal): the episodes it finished are kept, "
                         "the rest run; alone, it takes the options the run was started with")
    return ap


def main(argv=None) -> int:
    ap = _parser()
    args = parse_run(ap, argv, "servo suite")
    measurement = args.measurement
    if args.controllers is None:
        controllers = default_controllers(measurement)
    else:
        controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    if not families:
        ap.error(f"--families: name at least one of {', '.join(FAMILIES)}")
    if not controllers:
        ap.error(f"--controllers: name at least one of {', '.join(CONTROLLERS)} (or module:callable)")
    goals = args.goals or (3 if args.quick else 20)
    check_scheduler(ap, args.scheduler)
    if any(":" in c and c not in CONTROLLERS for c in controllers):
        cwd_on_path()
    try:
        episodes = episodes_for(controllers, families, goals, measurement=measurement, robot=args.robot)
    except ValueError as exc:
        ap.error(str(exc))
    try:
        check_output_dir(args.out)
        config = {"controllers": controllers, "families": families, "goals": goals, "measurement": measurement,
                  "robot": args.robot, "episodes": len(episodes)}
        journal = start_journal(args, config, argv)
    except ValueError as exc:
        ap.error(str(exc))
    done = {int(k): v for k, v in journal.finished().items()}
    t0 = time.perf_counter()
    bar = progress_bar(len(episodes), "servo suite", unit="episode", enabled=not args.no_progress)
    advance(bar, len(done))
    try:
        with sigterm_as_interrupt(), executor_for(args.workers, args.scheduler) as executor:
            results = run_suite(episodes, executor, on_done=lambda k: advance(bar, k), done=done,
                                on_result=lambda i, r: journal.record(f"{i:06d}", r))
    except KeyboardInterrupt as exc:
        bar.close()
        return _interrupted(args, journal, episodes, families, goals, measurement, exc)
    bar.close()
    wall = time.perf_counter() - t0
    rows = summarize(results, families)
    meta = {"title": (f"quick ({measurement} cameras)" if args.quick else f"{measurement} cameras")
                     + f", {goals} goal{'' if goals == 1 else 's'} per scenario",
            "description": (f"{plant(args.robot).note}, 1 kHz control; success = the true image point "
                            f"held within 5 px for 0.5 s within 30 s. {len(episodes)} episodes in {wall:.0f} s wall "
                            f"({'dask ' + args.scheduler if args.scheduler else str(args.workers) + ' worker process(es)'})."
                            " Levels: " + "; ".join(f"{f} {dict(zip(LEVELS, LEVEL_VALUES[f]))}" for f in families))}
    doc = {"rows": rows, "episodes": results, "meta": meta, "wall_s": wall, "controllers": controllers,
           "families": families, "goals": goals, "robot": args.robot}
    if not args.no_throughput:
        doc["throughput"] = throughput()
        meta["description"] += (f" Throughput (rendered, thesis resolution, thesis policy at 1 kHz, one core): "
                                f"{doc['throughput']['realtime_factor']:.2f}× real time; the rendering alone "
                                f"{doc['throughput']['render_floor_factor']:.2f}×, the physics alone "
                                f"{doc['throughput']['physics_factor']:.0f}×.")
    write_json(args.out / "results.json", doc)
    (args.out / "results.md").write_text(results_markdown(rows, meta) + "\n")
    plot_success(rows, families, args.out / "success.png")
    print(results_markdown(rows, meta))
    print(f"\nwrote {args.out / 'results.json'}, results.md, success.png in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    return 0 if rows else 1


if __name__ == "__main__":
    raise SystemExit(main())
