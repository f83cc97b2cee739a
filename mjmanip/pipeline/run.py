"""Design-then-servo: EvoNorm designs a robot for a task, then the vision thesis' controller drives
it through the task's waypoints with two rendered cameras (``mjmanip pipeline``, ``mjmanip demo``).

Steps (docs/pipeline.md explains every decision):

1. **Design** — :func:`mjmanip.design.case_studies.run_design` (EvoNorm, [D §3.3]) on the task's waypoints
   from the task's design table or the thesis' seed and bounds for the task kind.
2. **Robots to compare** — the designed robot, the thesis' predefined robots for the task kind and
   the CRS A465 (thesis plant) on the task scaled into its workspace (:func:`crs_task`).
3. **Per robot** (:func:`prepare`): IK through the waypoints (the design's best-index branch at the
   first one, then warm-started), motor terms (:func:`scaled_crs_motors`: the CRS A465's motors
   behind a gear scaled by the joint's gravity moment), the two cameras by the placement rule of
   [V §3.2] (:func:`fit_rig`: :func:`mjmanip.cameras.thesis_placement` with the longest lens that
   keeps every waypoint in both images), the scene MJCF, the gain transfer (:func:`transfer_gains`:
   Kp so the image-space loop gain equals test one's), the indices at the task poses.
4. **Servo** (:func:`servo_waypoints`, on the one loop :class:`mjmanip.servo.loop.ServoLoop`): the
   thesis' observer / sliding-PID law (:func:`mjmanip.control.laws.thesis_law` under
   :class:`mjmanip.control.sampled.SampledServo`, multirate sampling) drives the robot in MuJoCo
   from one image-space goal (the waypoint projected with the rig) to the next
   (:class:`mjmanip.servo.loop.GoalSchedule`: switching when the measured point stays within
   ``tolerance_px`` for ``hold_s`` — and, for pose tasks, the tool orientation within
   ``tolerance_rad`` — or after ``time_limit_s``). For n > 3 joints the law uses the position rows
   of the Jacobian, τ = −Kp J_pᵀ R_θ'ᵀ s0, plus a joint-space hold in the null space of J_p
   (:class:`mjmanip.control.laws.NullSpaceLaw`).
5. **Report** (:mod:`mjmanip.pipeline.report`): DIR/report.json, DIR/report.md, figures, the designed
   robot's MJCF (bare, as a scene with cameras and motors, and as a robot file) and an MP4 of both
   camera views.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from ..control.laws import NullSpaceLaw, thesis_law
from ..control.sampled import SampledServo
from ..control.sampling import SAMPLINGS
from ..design.case_studies import default_design, dh_table, run_design
from ..design.task_file import Task, load_task
from ..kinematics.indices import HOMOGENIZED_INDICES, THESIS_INDICES
from ..kinematics.site import SiteKinematics
from ..model import robots
from ..model.dh import DHRobot
from ..model.transforms import rpy_to_matrix
from ..servo.loop import Goal, GoalResult, GoalSchedule, ServoLoop, StopRules
from ..util.jsonio import to_builtin, write_json
from ..util.progress import advance, progress_bar, tqdm
from ..vision.sensors import ClosedFormSensor, RenderedSensor
from .report import report_markdown, write_outputs
from ..control.gains import THESIS_GAINS
from .setup import (PREDEFINED, TOLERANCE_PX, TOLERANCE_RAD, RobotSetup, crs_task, prepare,
                    reference_loop_gain)
from .setup import _CRS as CRS_REFERENCE

__all__ = ["ServoRun", "make_servo", "servo_waypoints", "PipelineConfig", "run_pipeline", "DECISIONS"]


@dataclass
class ServoRun:
    """One robot's run through the waypoints: per-goal results, the log (t, wp (0-based index of the
    goal among the waypoints), y (true image point), y_d, y_hat, ctrl, tau, x, q) and a summary."""

    waypoints: list[GoalResult]
    log: dict
    summary: dict


def make_servo(setup: RobotSetup, sampling: str) -> SampledServo:
    """The law for ``setup``'s robot (with its motors) under ``sampling``: the thesis law for 3
    joints, :class:`~mjmanip.control.laws.NullSpaceLaw` for more — each on its own kinematic model
    of the robot."""
    kin = SiteKinematics(setup.robot_m)
    if setup.robot_m.n > 3:
        law = NullSpaceLaw(thesis_law(kin, setup.gains, torque_out=True), kin, k_null=setup.k_null,
                           d_null=setup.d_null)
    else:
        law = thesis_law(kin, setup.gains)
    dt = float(mujoco.MjModel.from_xml_string(setup.xml).opt.timestep) if setup.xml else 1e-3
    return SampledServo(law, sampling, dt)


def servo_waypoints(setup: RobotSetup, *, mode: str = "rendered", sampling: str = "multirate",
                    time_limit_s: float = 10.0, tolerance_px: float = TOLERANCE_PX, tolerance_rad: float = TOLERANCE_RAD,
                    hold_s: float = 0.2, video: str | Path | None = None, video_fps: float = 5.0,
                    max_lost_s: float = 0.5, max_saturated_s: float = 1.0, error_bound_px: float | None = None,
                    log_every: int = 10, progress: tqdm | None = None) -> ServoRun:
    """Drive ``setup``'s robot from waypoint 1 through the others with the thesis law on the servo
    loop; never raises for a bad run: it stops (controls zeroed) and says why in
    ``summary["stop_reason"]`` (:class:`~mjmanip.servo.loop.StopRules`: the marker lost for
    ``max_lost_s``, an actuator saturated for ``max_saturated_s``, the image error past
    ``error_bound_px`` — default 1.5 × the largest step + 100 px: a pose task's image steps are
    small while re-orienting the tool moves the marker by tens of pixels —, anything non-finite)."""
    if setup.refused is not None or setup.Q is None:
        raise ValueError(f"servo_waypoints: {setup.name} was refused: {setup.refused}")
    model = mujoco.MjModel.from_xml_string(setup.xml)
    data = mujoco.MjData(model)
    data.qpos[:] = setup.Q[0]
    mujoco.mj_forward(model, data)
    truth = ClosedFormSensor(model, setup.rig)
    sensor = RenderedSensor(model, setup.rig) if mode == "rendered" else ClosedFormSensor(model, setup.rig)
    servo = make_servo(setup, sampling)
    redundant = setup.robot_m.n > 3
    goals = [Goal(np.asarray(setup.goals_px[i], float), point=setup.waypoints[i, :3],
                  rotation=rpy_to_matrix(setup.waypoints[i, 3:]) if setup.orientation else None,
                  law_kwargs={"q_ref": setup.Q[i]} if redundant else {}) for i in range(1, len(setup.goals_px))]
    schedule = GoalSchedule(goals, start=setup.goals_px[0], tolerance_px=tolerance_px, hold_s=hold_s,
                            time_limit_s=time_limit_s, tolerance_rad=tolerance_rad)
    writer = None
    if video is not None and mode == "rendered":
        from ..vision.video import SideBySideVideo

        writer = SideBySideVideo(video, fps=video_fps, labels=["camera one", "camera two"])

    def on_goal(loop, res: GoalResult) -> None:
        if progress is not None:
            advance(progress, progress.n, note=f"waypoint {res.index} {'reached' if res.reached else 'timed out'}")

    loop = ServoLoop(model, data, servo, sensor, schedule, truth=truth,
                     stops=StopRules(max_lost_s=max_lost_s, max_saturated_s=max_saturated_s,
                                     error_bound_px=error_bound_px, bound_margin_px=100.0),
                     log_every=log_every, latency_steps=1, video=writer, video_fps=video_fps,
                     progress=None if progress is None else (lambda t: advance(progress, t)), on_goal=on_goal)
    try:
        loop.start()
        res = loop.run()
    finally:
        if writer is not None:
            writer.close()
        sensor.close()
    log = dict(res.log)
    log["wp"] = (log.pop("goal") - 1).astype(int) if len(log["t"]) else np.zeros(0, int)
    log["ctrl"] = log.pop("u")
    P = len(setup.goals_px)
    results = res.goals
    summary = {
        "mode": mode, "sampling": sampling, "tolerance_px": tolerance_px, "hold_s": hold_s,
        "tolerance_rad": tolerance_rad if setup.orientation else None, "time_limit_s": time_limit_s,
        "waypoints_reached": int(sum(r.reached for r in results)), "goals": P - 1,
        "all_reached": res.stop_reason is None and len(results) == P - 1 and all(r.reached for r in results),
        "stop_reason": res.stop_reason, "sim_time_s": res.sim_time_s, "wall_time_s": res.wall_time_s,
        "frames": res.frames, "controller_updates": res.updates,
        "renders": getattr(sensor, "renders", None), "roi_fallbacks": getattr(sensor, "fallbacks", None),
        "video": str(video) if writer is not None else None,
        "video_frames": writer.frames_written if writer is not None else None,
    }
    if servo.predictor is not None:
        summary["image_jacobian_estimate_px_per_m"] = servo.predictor.M.round(1).tolist()
    return ServoRun(results, log, summary)


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of :func:`run_pipeline` (``None`` = the default for ``quick``).

    task : a :class:`~mjmanip.robot_file.Task` (or a name/file for :func:`~mjmanip.robot_file.load_task`).
    quick : smaller design budget, shorter time limits, a lighter video (`--quick`: < 5 min on 2 cores).
    seed : EvoNorm seed.   population, generations : EvoNorm budget (quick 60 × 30, else 100 × 100).
    fitness : ``"weighted"`` / ``"discriminant"`` (default: the task's design table, else weighted).
    robots : which robots to compare: any of ``"designed"``, ``"crs_a465"`` and the predefined
        robots' names (default: all of them for the task kind).
    mode : ``"rendered"`` (segmented camera frames) or ``"fast"`` (closed-form projection).
    sampling : :data:`mjmanip.control.SAMPLINGS` name (``"multirate"``: 22 frames/s cameras).
    time_limit_s : per waypoint (quick 10 s, else 20 s).   tolerance_px, hold_s : the switching rule.
    video : write the MP4 of the designed robot's run (rendered mode).   video_fps : (quick 5, else 10).
    progress : progress bars on standard error.
    """

    task: Task | str = "weld-line"
    quick: bool = False
    seed: int = 0
    population: int | None = None
    generations: int | None = None
    fitness: str | None = None
    robots: tuple[str, ...] | None = None
    mode: str = "rendered"
    sampling: str = "multirate"
    time_limit_s: float | None = None
    tolerance_px: float = TOLERANCE_PX
    hold_s: float = 0.2
    video: bool = True
    video_fps: float | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.task, Task):
            object.__setattr__(self, "task", load_task(self.task))
        if self.mode not in ("rendered", "fast"):
            raise ValueError(f"mode must be 'rendered' or 'fast', got {self.mode!r}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {', '.join(SAMPLINGS)}, got {self.sampling!r}")
        if self.fitness is not None and self.fitness not in ("weighted", "discriminant"):
            raise ValueError(f"fitness must be 'weighted' or 'discriminant', got {self.fitness!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        for key, lo in (("population", 8), ("generations", 1)):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, int) and v >= lo):
                raise ValueError(f"{key} must be an integer >= {lo}, got {v!r}")
        for key in ("time_limit_s", "tolerance_px", "hold_s", "video_fps"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a positive number, got {v!r}")
        if self.robots is not None:
            allowed = ("designed", "crs_a465", *PREDEFINED[self.task.kind])
            bad = [r for r in self.robots if r not in allowed]
            if bad or not self.robots:
                raise ValueError(f"robots must be a non-empty selection of {', '.join(allowed)} for a "
                                 f"{self.task.kind} task, got {list(self.robots)}")

    def budget(self) -> tuple[int, int]:
        return (self.population or (60 if self.quick else 100), self.generations or (30 if self.quick else 100))

    @property
    def limit(self) -> float:
        return self.time_limit_s or (10.0 if self.quick else 20.0)

    @property
    def fps(self) -> float:
        return self.video_fps or (5.0 if self.quick else 10.0)

    def selected(self) -> tuple[str, ...]:
        return self.robots or ("designed", *PREDEFINED[self.task.kind], "crs_a465")


def _contenders(config: PipelineConfig, designed: DHRobot | None, template: DHRobot):
    """(name, label, role, robot, waypoints, note, own motors) per selected robot."""
    W = config.task.waypoints
    out = []
    for name in config.selected():
        if name == "designed":
            out.append((designed.name, f"EvoNorm-designed ({designed.kinds}, seed {template.name})", "designed",
                        designed, W, {"transform": "none (as given)"}, False))
        elif name == "crs_a465":
            Wc, note = crs_task(W, template)
            out.append(("crs_a465", "CRS A465 (thesis plant)", "reference", CRS_REFERENCE, Wc, note, True))
        else:
            r = robots.get(name)
            out.append((name, f"{name} (predefined, [D] ch. 4)", "predefined", r, W, {"transform": "none (as given)"}, False))
    return out


def run_pipeline(config: PipelineConfig, out: str | Path, *, say: Callable[[str], None] = print) -> dict:
    """Run the pipeline (module docstring) and write its outputs to ``out``; returns the report."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    task = config.task
    spec = default_design(task)
    pop, gens = config.budget()
    report: dict = {"task": {"name": task.name, "kind": task.kind, "source": task.source,
                             "waypoints": task.waypoints.tolist()},
                    "config": {"quick": config.quick, "seed": config.seed, "population": pop, "generations": gens,
                               "fitness": config.fitness or spec.fitness, "mode": config.mode,
                               "sampling": config.sampling, "time_limit_s": config.limit,
                               "tolerance_px": config.tolerance_px, "hold_s": config.hold_s,
                               "reference_loop_gain": reference_loop_gain()},
                    "robots": []}
    designed = None
    if "designed" in config.selected():
        say(f"design: EvoNorm {pop} × {gens}, {config.fitness or spec.fitness} fitness, seed robot {spec.label}")
        res = run_design(spec, task.waypoints, fitness=config.fitness, pop_size=pop, generations=gens,
                         seed=config.seed, name=f"{spec.template.name}_designed", progress=config.progress,
                         label="design")
        designed = res.robot
        report["design"] = {"seed_robot": spec.label, "nfev": res.nfev, "generations": res.nit,
                            "seconds": res.seconds, "qep_m2": float(res.evaluation.qep[0]),
                            "fitness": res.fitness.__class__.__name__, "history_best_f": res.history.best_f,
                            "best_qep": res.best_qep,
                            "bounds": {p.name: [p.lower, p.upper] for p in res.problem.space.parameters if p.free}}
    setups: list[RobotSetup] = []
    runs: dict[str, ServoRun] = {}
    for name, label, role, robot, W, note, own in _contenders(config, designed, spec.template):
        say(f"{name}: IK, motors, cameras, gains")
        s = prepare(name, label, role, robot, W, task_note=note, mode=config.mode, own_motors=own,
                    n_starts=16 if config.quick else 32)
        if s.occluded:  # still compared, through the closed-form projection, and labelled so
            say(f"  {name}: {s.refused}; servoed with the closed-form projection instead")
            why = s.refused
            s = prepare(name, label, role, robot, W, task_note=note, mode="fast", own_motors=own,
                        n_starts=16 if config.quick else 32)
            s.task_note["cameras"] = f"closed-form projection, occlusion ignored: in the rendered views {why}"
        setups.append(s)
        if s.refused:
            say(f"  {name} refused: {s.refused}")
            continue
        video = out / "designed_cameras.mp4" if (role == "designed" and config.video) else None
        bar = progress_bar(config.limit * (len(W) - 1), f"  servo {name}", unit="sim s", enabled=config.progress)
        run = servo_waypoints(s, mode=s.servo_mode, sampling=config.sampling, time_limit_s=config.limit,
                              tolerance_px=config.tolerance_px, hold_s=config.hold_s, video=video,
                              video_fps=config.fps, progress=bar)
        bar.set_postfix_str(f"{run.summary['waypoints_reached']}/{run.summary['goals']} reached"
                            + (f", stopped: {run.summary['stop_reason']}" if run.summary["stop_reason"] else ""))
        bar.close()
        runs[name] = run
    report["robots"] = [_robot_record(s, runs.get(s.name)) for s in setups]
    # one set of indices for every robot: homogenised if any robot's rows or joints mix units
    mixed = any(s.mixed_units for s in setups if s.indices)
    report["indices"] = list(HOMOGENIZED_INDICES if mixed else THESIS_INDICES)
    for s in setups:
        if s.reached is False:
            print(f"warning: {s.label} does not reach the task: {s.refused}", file=sys.stderr, flush=True)
    tried = [s for s in setups if s.reached_per_pose is not None]
    for p in range(len(task.waypoints)):
        if tried and not any(s.reached_per_pose[p] for s in tried):
            best = min(float(s.miss_m[p]) for s in tried)
            print(f"warning: no robot reaches waypoint {p + 1} (closest miss {best:.3g} m)", file=sys.stderr, flush=True)
    report["decisions"] = DECISIONS
    report["wall_time_s"] = time.perf_counter() - t0
    figures = write_outputs(report, setups, runs, designed, out)
    report["figures"] = [str(Path(f).relative_to(out)) for f in figures]
    report["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "report.json", report)
    (out / "report.md").write_text(report_markdown(report) + "\n")
    return to_builtin(report)


#: The decisions the report states (docs/pipeline.md explains them).
DECISIONS = {
    "motor_terms": "CRS A465 motors [V App. A] (voltage input ±70 V) behind a gear k_j = S_j/S_crs,j times the "
                   "CRS's, S the worst-case gravity load of joint j over the task (CRS: at home); gear×k, "
                   "armature×k², damping×k², frictionloss×k. The CRS A465 keeps its own (thesis plant).",
    "gain_transfer": "Kp × κ_ref/κ: the image-space velocity gain Kp·tr(M_y J_p D⁻¹ J_pᵀ R_θ'ᵀ)/3 at the start "
                     "equals test one's (CRS at home, Table 4.3 cameras); every other gain (px, 1/s) as in Tables "
                     "4.6/4.8.",
    "more_than_3_joints": "τ = −Kp J_pᵀ R_θ'ᵀ s0 with the 3 position rows J_p, plus (I − J_p⁺J_p) K_n (q_ref − q), "
                          "q_ref the IK solution of the current waypoint (orientation for pose tasks); n = 3 is the "
                          "thesis law exactly; n < 3 refused; a pose task with n < 6 is servoed on positions only.",
    "cameras": "thesis_placement [V §3.2] at the first waypoint; lens = the longest ≤ 12 mm keeping every "
               "waypoint inside both 2452×1026 images with 10 % margin; marker radius 10 mm × reach/0.711 m.",
    "sampling": "multirate (22 frames/s cameras, 1 kHz law with encoder prediction): the thesis' printed sampling "
                "diverges (docs/control.md).",
    "switching": "next waypoint when the measured image point stays within the tolerance (5 px, the settling "
                 "band of docs/control.md) for 0.2 s, plus the orientation within 2° for pose tasks, or at the "
                 "time limit; the law's states are kept across the switch.",
}


def _robot_record(s: RobotSetup, run: ServoRun | None) -> dict:
    rec = {"name": s.name, "label": s.label, "role": s.role, "joints": s.robot.kinds, "n": s.robot.n,
           "refused": s.refused, "task": {"waypoints": s.waypoints.tolist(), **s.task_note},
           "reached": s.reached, "miss_m": None if s.miss_m is None else s.miss_m.tolist(),
           "orientation_controlled": s.orientation, "dh": dh_table(s.robot),
           # n > 3: the extra joints are held by a joint PD to IK solutions of the waypoints (null space)
           "control": "visual servoing" if s.robot.n == 3 else "joint-assisted"}
    if s.Q is not None:
        rec.update(ik={"branch": s.branch, "q_rad": s.Q.tolist(), "position_error_m": s.ik_error.tolist()},
                   indices={"rows": s.rows_label, "per_pose": {k: v.tolist() for k, v in s.indices.items()},
                            "mean": {k: float(np.mean(v)) for k, v in s.indices.items()},
                            "mixed_units": s.mixed_units, "lengths": s.index_lengths},
                   visibility=s.visibility)
    if s.motors is not None:
        rec.update(motors=s.motors.as_dict(),
                   gains={"k_p": list(s.gains.k_p), "k_p_factor": s.gain_factor, "loop_gain_kappa": s.kappa,
                          "thesis_k_p": THESIS_GAINS.k_p[0], "k_null": s.k_null.tolist(),
                          "d_null": s.d_null.tolist()},
                   cameras={**s.camera, "marker_radius_m": s.marker_r},
                   goals_px=s.goals_px.tolist())
    if run is not None:
        rec["servo"] = {"summary": run.summary, "waypoints": [w.__dict__ for w in run.waypoints]}
    return rec
