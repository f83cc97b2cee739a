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
   [V §3.2] (:func:`fit_rig`: :func:`mjmanip.vision.thesis_model.thesis_placement` with the longest lens that
   keeps every waypoint in both images), the scene MJCF, the gain transfer (:func:`transfer_gains`:
   Kp so the image-space loop gain equals test one's), the indices at the task poses.
4. **Servo** (:func:`servo_waypoints`, on the one loop :class:`mjmanip.servo.loop.ServoLoop`): the
   thesis' observer / sliding-PID law (:func:`mjmanip.control.laws.thesis_law` under
   :class:`mjmanip.control.sampled.SampledServo`, multirate sampling) drives the robot in MuJoCo
   from one image-space goal (the waypoint projected with the rig) to the next
   (:class:`mjmanip.servo.loop.GoalSchedule`: switching when the measured point stays within
   ``tolerance_px`` for ``hold_s`` — and, for pose tasks, the tool orientation within
   ``tolerance_rad`` — or after ``time_limit_s``). For a pose task and n ≥ 6 joints the tool
   carries three markers and the law servoes their 12 image coordinates, orientation included
   (:func:`mjmanip.control.laws.marker_law`, :mod:`mjmanip.plant.pose`); for n > 3 joints on a
   position task it uses the position rows of the Jacobian, τ = −Kp J_pᵀ R_θ'ᵀ s0, plus a
   joint-space hold in the null space of J_p (:class:`mjmanip.control.laws.NullSpaceLaw`).
5. **Report** (:mod:`mjmanip.pipeline.report`): DIR/report.json, DIR/report.md, figures, the designed
   robot's MJCF (bare, as a scene with cameras and motors, and as a robot file) and an MP4 of both
   camera views.
"""
from __future__ import annotations

import dataclasses
import math
import pickle
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..control.sampling import SAMPLINGS
from ..design.case_studies import default_design, dh_table, run_design
from ..design.task_file import Task, load_task
from ..kinematics.indices import HOMOGENIZED_INDICES, THESIS_INDICES
from ..model import robots
from ..model.dh import DHRobot
from ..util.checks import choice
from ..util.files import atomic_write_bytes
from ..util.jsonio import to_builtin, write_json
from ..util.parallel import executor_for
from ..util.progress import progress_bar
from ..vision.sensors import MEASUREMENTS
from ..control.gains import THESIS_GAINS
from ..plant.gains import nested_gains
from ..plant.servo import servo_waypoints
from ..plant.motors import CRS_PLANT
from ..plant.setup import PREDEFINED, TOLERANCE_PX, RobotSetup, crs_task, prepare, reference_loop_gain
from ..servo.plant import ServoRun
from .report import report_markdown, write_outputs

__all__ = ["PipelineConfig", "run_pipeline", "DECISIONS"]


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of :func:`run_pipeline` (``None`` = the default for ``quick``).

    task : a :class:`~mjmanip.design.task_file.Task` (or a name/file for :func:`~mjmanip.design.task_file.load_task`).
    quick : smaller design budget, shorter time limits, a lighter video (`--quick`: < 5 min on 2 cores).
    seed : EvoNorm seed.   population, generations : EvoNorm budget (quick 60 × 30, else 100 × 100).
    fitness : ``"weighted"`` / ``"discriminant"`` (default: the task's design table, else weighted).
    robots : which robots to compare: any of ``"designed"``, ``"crs_a465"``, the predefined robots'
        names and robot files (paths) — default: on the thesis' tasks all of the task kind's, on a
        task of your own the designed robot and the CRS A465 (the predefined robots are sized for the
        thesis' tasks; name them to compare them).
    measurement : ``"rendered"`` (segmented camera frames) or ``"closed-form"`` (closed-form
        projection); :data:`mjmanip.vision.sensors.MEASUREMENTS`.
    sampling : :data:`mjmanip.control.SAMPLINGS` name (``"multirate"``: 22 frames/s cameras).
    time_limit_s : per waypoint (quick 10 s, else 20 s).   tolerance_px, hold_s : the switching rule.
    video : write the MP4 of the designed robot's run (rendered measurement).   video_fps : (quick 5, else 10).
    progress : progress bars on standard error.
    co_design : also co-design a robot with the servo loop and cameras in the fitness
        (:mod:`mjmanip.codesign`; position tasks), compared as the ``"co-designed"`` robot.
    optimizer : the co-design's optimiser, ``"evonorm"`` or ``"cmaes"``.
    scheduler : a dask scheduler address to evaluate the co-design's candidates on (else local).
    workers : local worker processes for the co-design's candidates (1: serial).
    co_population, co_generations : the co-design's surrogate budget (quick 16 × 10, else 32 × 25).
    nested_gains : also servo every robot with its own nested gains (:func:`mjmanip.plant.gains.nested_gains`,
        tuned with closed-form cameras, run with the pipeline's measurement) beside the transferred ones
        (default: with ``co_design``).
    nested_budget : the nested search's closed-loop runs per robot (quick 12, else 16).
    co_nested_budget : the co-design scores each candidate with its own nested gains from this many
        runs (default 4 with ``co_design``; 0: the transferred gains).
    co_motors : the co-design's decision vector includes the motors (gear per joint, motor size;
        :class:`~mjmanip.codesign.space.CoDesignSpace`), default True.
    """

    task: Task | str = "weld-line"
    quick: bool = False
    seed: int = 0
    population: int | None = None
    generations: int | None = None
    fitness: str | None = None
    robots: tuple[str, ...] | None = None
    measurement: str = "rendered"
    sampling: str = "multirate"
    time_limit_s: float | None = None
    tolerance_px: float = TOLERANCE_PX
    hold_s: float = 0.2
    video: bool = True
    video_fps: float | None = None
    progress: bool = True
    co_design: bool = False
    optimizer: str = "evonorm"
    scheduler: str | None = None
    workers: int = 1
    co_population: int | None = None
    co_generations: int | None = None
    nested_gains: bool | None = None
    nested_budget: int | None = None
    co_nested_budget: int | None = None
    co_motors: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.task, Task):
            object.__setattr__(self, "task", load_task(self.task))
        if self.nested_gains is None:  # the co-design compares every robot with its own gains
            object.__setattr__(self, "nested_gains", bool(self.co_design))
        if self.co_nested_budget is None:
            object.__setattr__(self, "co_nested_budget", 4 if self.co_design else 0)
        for key in ("nested_gains", "co_motors"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"{key} must be True or False, got {getattr(self, key)!r}")
        choice(self.measurement, "measurement", MEASUREMENTS)
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {', '.join(SAMPLINGS)}, got {self.sampling!r}")
        if self.fitness is not None and self.fitness not in ("weighted", "discriminant"):
            raise ValueError(f"fitness must be 'weighted' or 'discriminant', got {self.fitness!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        # co_population: the search starts from 4 seeds (template and designed robot, each with two lenses)
        for key, lo in (("population", 8), ("generations", 1), ("co_population", 4), ("co_generations", 1),
                        ("nested_budget", 1), ("co_nested_budget", 0)):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, int) and v >= lo):
                raise ValueError(f"{key} must be an integer >= {lo}, got {v!r}")
        for key in ("time_limit_s", "tolerance_px", "hold_s", "video_fps"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a positive number, got {v!r}")
        if self.optimizer not in ("evonorm", "cmaes"):
            raise ValueError(f"optimizer must be 'evonorm' or 'cmaes', got {self.optimizer!r}")
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"workers must be an integer >= 1, got {self.workers!r}")
        if self.co_design and self.task.kind != "position":
            raise ValueError(f"co-design servoes position tasks only (its surrogate runs the one-marker law); "
                             f"{self.task.name!r} is a {self.task.kind} task")
        if self.robots is not None:
            allowed = ("designed", "crs_a465", *PREDEFINED[self.task.kind])
            if not self.robots:
                raise ValueError(f"robots must be a non-empty selection of {', '.join(allowed)} or robot files")
            for r in self.robots:
                if r not in allowed:
                    if not r.endswith((".toml", ".yaml", ".yml")) and not Path(r).is_file():
                        raise ValueError(f"robots: {r!r} is neither one of {', '.join(allowed)} (for a "
                                         f"{self.task.kind} task) nor a robot file")
                    try:
                        robots.resolve(r)
                    except ValueError as exc:  # a bad robot file: its error names the file and the field
                        raise ValueError(f"robots: {exc}") from None

    def budget(self) -> tuple[int, int]:
        return (self.population or (60 if self.quick else 100), self.generations or (30 if self.quick else 100))

    @property
    def limit(self) -> float:
        return self.time_limit_s or (10.0 if self.quick else 20.0)

    @property
    def fps(self) -> float:
        return self.video_fps or (5.0 if self.quick else 10.0)

    def selected(self) -> tuple[str, ...]:
        if self.robots:
            return self.robots
        if self.task.source == "builtin":  # the thesis' tasks: its predefined robots too
            return ("designed", *PREDEFINED[self.task.kind], "crs_a465")
        return ("designed", "crs_a465")


def _contenders(config: PipelineConfig, designed: DHRobot | None, template: DHRobot, co_designed=None):
    """(name, label, role, robot, waypoints, note, own motors, camera keywords, motor choice) per selected robot."""
    W = config.task.waypoints
    out = []
    if co_designed is not None:
        out.append((co_designed.robot.name, f"Co-designed ({co_designed.robot.kinds}, servo and cameras in the "
                    f"fitness, seed {template.name})", "co-designed", co_designed.robot, W,
                    {"transform": "none (as given)"}, False, co_designed.cameras,
                    co_designed.motors))
    for name in config.selected():
        if name == "designed":
            out.append((designed.name, f"EvoNorm-designed ({designed.kinds}, seed {template.name})", "designed",
                        designed, W, {"transform": "none (as given)"}, False, None, None))
        elif name == "crs_a465":
            Wc, note = crs_task(W, template)
            out.append(("crs_a465", "CRS A465 (thesis plant)", "reference", CRS_PLANT, Wc, note, True, None, None))
        elif name in PREDEFINED[config.task.kind]:
            r = robots.get(name)
            out.append((name, f"{name} (predefined, [D] ch. 4)", "predefined", r, W, {"transform": "none (as given)"},
                        False, None, None))
        else:  # a robot file
            r = robots.resolve(name)
            out.append((r.name, f"{r.name} ({r.kinds}, robot file {name})", "user", r, W,
                        {"transform": "none (as given)"}, False, None, None))
    return out


def run_pipeline(config: PipelineConfig, out: str | Path, *, say: Callable[[str], None] = print,
                 units: Path | None = None) -> dict:
    """Run the pipeline (module docstring) and write its outputs to ``out``; returns the report.
    ``units``: a folder (a run's journal, :class:`mjmanip.util.journal.RunJournal`) where the design
    keeps its state after every generation, the co-design its generations and validation runs, and
    each robot's servo run is kept when it finishes; a run given the folder of an interrupted one
    continues from what it finished."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    task = config.task
    spec = default_design(task)
    pop, gens = config.budget()
    report: dict = {"task": {"name": task.name, "kind": task.kind, "source": task.source,
                             "waypoints": task.waypoints.tolist()},
                    "config": {"quick": config.quick, "seed": config.seed, "population": pop, "generations": gens,
                               "fitness": config.fitness or spec.fitness, "measurement": config.measurement,
                               "sampling": config.sampling, "time_limit_s": config.limit,
                               "tolerance_px": config.tolerance_px, "hold_s": config.hold_s,
                               "reference_loop_gain": reference_loop_gain(), "nested_gains": config.nested_gains,
                               "co_nested_budget": config.co_nested_budget, "co_motors": config.co_motors},
                    "robots": []}
    designed = None
    if "designed" in config.selected():
        designed, report["design"] = _design(config, spec, say, units)
    co = _co_design(config, spec, designed, say, units) if config.co_design else None
    if co is not None:
        report["co_design"] = co.summary()
    setups: list[RobotSetup] = []
    runs: dict[str, ServoRun] = {}
    nested: dict[str, dict] = {}
    for contender in _contenders(config, designed, spec.template, None if co is None else co.candidate):
        s, run = _prepare_and_servo(config, contender, out, say, units)
        setups.append(s)
        if run is not None:
            runs[s.name] = run
            if config.nested_gains:
                nested[s.name] = _nested_servo(config, s, say)
    report["robots"] = [_robot_record(s, runs.get(s.name)) for s in setups]
    for r in report["robots"]:
        if r["name"] in nested:
            r["nested_gains"] = nested[r["name"]]
    # one set of indices for every robot: homogenised if any robot's rows or joints mix units
    mixed = any(s.mixed_units for s in setups if s.indices)
    report["indices"] = list(HOMOGENIZED_INDICES if mixed else THESIS_INDICES)
    _warn_unreached(setups, len(task.waypoints))
    report["decisions"] = DECISIONS
    report["wall_time_s"] = time.perf_counter() - t0
    figures = write_outputs(report, setups, runs, designed, out, co_designed=_co_designed_robot(co, setups))
    if co is not None:
        from ..codesign.run import plot_tradeoff

        full = next((r["servo"]["summary"]["time_per_waypoint_s"] for r in report["robots"]
                     if r["role"] == "co-designed" and "servo" in r), None)
        figures.append(plot_tradeoff(co, out / "co_design_tradeoff.png", chosen_full_time=full))
    report["figures"] = [str(Path(f).relative_to(out)) for f in figures]
    report["wall_time_s"] = time.perf_counter() - t0
    write_json(out / "report.json", report)
    (out / "report.md").write_text(report_markdown(report) + "\n")
    return to_builtin(report)


def _co_designed_robot(co, setups: list[RobotSetup]) -> DHRobot | None:
    """The co-designed robot its files describe: with a motor choice its motors are part of the design,
    so the robot as set up (its motors' masses, gears, armatures, damping); else the bare robot."""
    if co is None:
        return None
    if co.candidate.motors is not None:
        return next((s.robot_m for s in setups if s.role == "co-designed" and s.robot_m is not None), co.candidate.robot)
    return co.candidate.robot


def _design(config: PipelineConfig, spec, say, units: Path | None = None) -> tuple[DHRobot, dict]:
    """Step 1: EvoNorm on the task; the designed robot and the report's design section."""
    pop, gens = config.budget()
    say(f"design: EvoNorm {pop} × {gens}, {config.fitness or spec.fitness} fitness, seed robot {spec.label}")
    res = run_design(spec, config.task.waypoints, fitness=config.fitness, pop_size=pop, generations=gens,
                     seed=config.seed, name=f"{spec.template.name}_designed", progress=config.progress, label="design",
                     checkpoints=units)
    return res.robot, {"seed_robot": spec.label, "nfev": res.nfev, "generations": res.nit, "seconds": res.seconds,
                       "qep_m2": float(res.evaluation.qep[0]), "fitness": res.fitness.__class__.__name__,
                       "history_best_f": res.history.best_f, "best_qep": res.best_qep,
                       "bounds": {p.name: [p.lower, p.upper] for p in res.problem.space.parameters if p.free}}


def _co_design(config: PipelineConfig, spec, designed: DHRobot | None, say, units: Path | None = None):
    """``--co-design``: the servo loop and the cameras in the fitness (:mod:`mjmanip.codesign`);
    its generations and validation runs kept in ``units/codesign/`` and continued from there."""
    # imported here: co-design is built on this package's set-up and servo (mjmanip.codesign)
    from ..codesign.run import co_design_budget, run_co_design

    cpop, cgens = co_design_budget(config.quick)
    cpop, cgens = config.co_population or cpop, config.co_generations or cgens
    say(f"co-design: {config.optimizer} {cpop} × {cgens} on the two-step surrogate (closed-form cameras), "
        "then the finalists over the whole task" + (", closed-form and rendered" if config.measurement == "rendered"
                                                    else ""))
    with executor_for(config.workers, config.scheduler) as executor:
        return run_co_design(spec, config.task.waypoints, designed=designed, optimizer=config.optimizer,
                             seed=config.seed, quick=config.quick, time_limit_s=config.limit, executor=executor,
                             population=config.co_population, generations=config.co_generations,
                             render_finalists=config.measurement == "rendered", progress=config.progress,
                             nested_budget=config.co_nested_budget, motors=config.co_motors,
                             journal=None if units is None else Path(units) / "codesign")


def _prepare_and_servo(config: PipelineConfig, contender: tuple, out: Path, say,
                       units: Path | None = None) -> tuple[RobotSetup, ServoRun | None]:
    """Steps 3 and 4 for one robot: its set-up (:func:`prepare`; a robot the rendered cameras cannot see
    at some waypoint is set up again for the closed-form projection, and labelled so) and, unless
    refused, its servo run through the waypoints — kept in ``units`` when it finishes, and taken from
    there by a resumed run (the set-up is deterministic and made again)."""
    name, label, role, robot, W, note, own, cams, motors = contender
    starts = 16 if config.quick else 32
    say(f"{name}: IK, motors, cameras, gains")
    s = prepare(name, label, role, robot, W, task_note=note, measurement=config.measurement, own_motors=own,
                n_starts=starts, cameras=cams, motors=motors)
    if s.occluded:  # still compared, through the closed-form projection, and labelled so
        say(f"  {name}: {s.refused}; servoed with the closed-form projection instead")
        why = s.refused
        s = prepare(name, label, role, robot, W, task_note=note, measurement="closed-form", own_motors=own,
                    n_starts=starts, cameras=cams, motors=motors)
        s.task_note["cameras"] = f"closed-form projection, occlusion ignored: in the rendered views {why}"
    if s.refused:
        say(f"  {name} refused: {s.refused}")
        return s, None
    kept = None if units is None else Path(units) / f"servo_{_file_safe(s.name)}.pkl"
    if kept is not None and kept.is_file():
        say(f"  {name}: servo run kept from the interrupted run")
        with open(kept, "rb") as f:
            return s, pickle.load(f)  # written by this function, in this run's own folder
    video = out / f"{role.replace('-', '_')}_cameras.mp4" if role in ("designed", "co-designed") and config.video else None
    bar = progress_bar(config.limit * (len(W) - 1), f"  servo {name}", unit="sim s", enabled=config.progress)
    run = servo_waypoints(s, measurement=s.measurement, sampling=config.sampling, time_limit_s=config.limit,
                          tolerance_px=config.tolerance_px, hold_s=config.hold_s, video=video, video_fps=config.fps,
                          progress=bar)
    bar.set_postfix_str(f"{run.summary['waypoints_reached']}/{run.summary['goals']} reached"
                        + (f", stopped: {run.summary['stop_reason']}" if run.summary["stop_reason"] else ""))
    bar.close()
    if kept is not None:
        atomic_write_bytes(kept, pickle.dumps(run))
    return s, run


def _file_safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name)


def _nested_servo(config: PipelineConfig, s: RobotSetup, say) -> dict:
    """``--nested-gains``: ``s``'s own gains (:func:`mjmanip.plant.gains.nested_gains`, closed-form
    cameras) and its servo run with them at the pipeline's measurement."""
    budget = config.nested_budget or (12 if config.quick else 16)
    say(f"  {s.name}: nested gains ({budget} closed-loop runs, closed-form cameras)")
    gains, rec = nested_gains(s, budget=budget, measurement="closed-form", sampling=config.sampling,
                              time_limit_s=config.limit)
    run = servo_waypoints(dataclasses.replace(s, gains=gains), measurement=s.measurement, sampling=config.sampling,
                          time_limit_s=config.limit, tolerance_px=config.tolerance_px, hold_s=config.hold_s)
    say(f"  {s.name}: nested gains {rec.log2_factors} (log2 factors) → "
        f"{run.summary['time_per_waypoint_s']:.3f} s per waypoint ({s.measurement})")
    search = rec.summary()
    search["evaluations"] = [e.as_dict() for e in rec.evaluations]
    return {"gains": {"k_p": list(gains.k_p), "k1": gains.k1, "k_p_factor_vs_transfer": 2.0 ** rec.log2_factors.get(
                "k_p", 0.0), "k1_factor": 2.0 ** rec.log2_factors.get("k1", 0.0)},
            "search": search, "servo": {"summary": run.summary, "waypoints": [w.__dict__ for w in run.goals]}}


def _warn_unreached(setups: list[RobotSetup], n_waypoints: int) -> None:
    """A warning on standard error per robot that does not reach the task, and per waypoint no robot reaches."""
    for s in setups:
        if s.reached is False:
            print(f"warning: {s.label} does not reach the task: {s.refused}", file=sys.stderr, flush=True)
    tried = [s for s in setups if s.reached_per_pose is not None]
    for p in range(n_waypoints):
        if tried and not any(s.reached_per_pose[p] for s in tried):
            best = min(float(s.miss_m[p]) for s in tried)
            print(f"warning: no robot reaches waypoint {p + 1} (closest miss {best:.3g} m)", file=sys.stderr, flush=True)


#: The decisions the report states (docs/pipeline.md explains them).
DECISIONS = {
    "motor_terms": "CRS A465 motors [V App. A] (voltage input ±70 V) behind a gear k_j = S_j/S_crs,j times the "
                   "CRS's, S the worst-case gravity load of joint j over the task (CRS: at home); gear×k, "
                   "armature×k², damping×k², frictionloss×k. The CRS A465 keeps its own (thesis plant).",
    "gain_transfer": "Kp × κ_ref/κ: the image-space velocity gain Kp·tr(M_y J_p D⁻¹ J_pᵀ R_θ'ᵀ)/3 at the start "
                     "equals test one's (CRS at home, Table 4.3 cameras); every other gain (px, 1/s) as in Tables "
                     "4.6/4.8.",
    "more_than_3_joints": "position tasks: τ = −Kp J_pᵀ R_θ'ᵀ s0 with the 3 position rows J_p, plus a joint-space "
                          "hold to the waypoint's IK solution in the null space of J_p; n = 3 is the thesis law "
                          "exactly; n < 3 refused; a pose task with n < 6 is servoed on positions only.",
    "pose_tasks": "n ≥ 6: the tool carries three markers (magenta, yellow, green; radius ½ of the one-marker rule, "
                  "6 one-marker radii apart), mounted turned and moved on the tool so that no marker hides another "
                  "or is hidden by the robot along the task (ray casts, then rendered); the law is the thesis' on "
                  "the 12 stacked image coordinates, τ = −Kp J(q)ᵀ Gᵀ s0, J the markers' Jacobian, G from the "
                  "cameras' orientations with the markers' relative motion weighted β (least spread of the loop's "
                  "modes), Kp per joint so the slowest mode is 4 × test one's loop gain; features a camera loses "
                  "are left out (the law on the rest while they determine the pose); goals are the markers' image "
                  "points at each waypoint pose; a waypoint is reached when every marker's image point is within "
                  "5 px and the orientation within 2° for 0.2 s (docs/pipeline.md).",
    "cameras": "thesis_placement [V §3.2] at the first waypoint; lens = the longest ≤ 12 mm keeping every "
               "waypoint inside both 2452×1026 images with 10 % margin; marker radius 10 mm × reach/0.711 m.",
    "sampling": "multirate (22 frames/s cameras, 1 kHz law with encoder prediction): the thesis' printed sampling "
                "diverges (docs/control.md).",
    "switching": "next waypoint when the measured image point stays within the tolerance (5 px, the settling "
                 "band of docs/control.md) for 0.2 s, plus the orientation within 2° for pose tasks, or at the "
                 "time limit; the law's states are kept across the switch.",
    "co_design": "(with --co-design) the design space of the index design plus the cameras' clearance and lens "
                 "fraction, scored by the closed loop (this pipeline's set-up and servo, closed-form cameras) over "
                 "the task's first two steps; the best finalists re-run over the whole task, the chosen one servoed "
                 "here with rendered cameras (docs/codesign.md).",
}


def _robot_record(s: RobotSetup, run: ServoRun | None) -> dict:
    rec = {"name": s.name, "label": s.label, "role": s.role, "joints": s.robot.kinds, "n": s.robot.n,
           "refused": s.refused, "task": {"waypoints": s.waypoints.tolist(), **s.task_note},
           "reached": s.reached, "miss_m": None if s.miss_m is None else s.miss_m.tolist(),
           "orientation_controlled": s.orientation, "dh": dh_table(s.robot),
           # n > 3 on a position task: the extra joints are held by a joint PD to IK solutions of the
           # waypoints (null space); a pose task with n >= 6: the law on the tool's three markers
           "control": ("visual servoing" if s.robot.n == 3 else "visual servoing (pose)" if s.markers is not None
                       else "joint-assisted")}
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
                          "d_null": s.d_null.tolist(),
                          "k_p_factors": None if s.k_p_factors is None else s.k_p_factors.tolist(),
                          "loop_modes": s.loop_modes, "relative_weight": s.relative_weight},
                   cameras={**s.camera, "marker_radius_m": s.marker_r},
                   goals_px=s.goals_px.tolist())
        if s.markers is not None:
            rec["markers"] = {**s.markers.describe(), "mounting": s.camera.get("marker_mounting"),
                              "hidden_at_waypoints": s.hidden,
                              "law": (f"τ = −Kp J(q)ᵀ Gᵀ s0 on {s.features.m} features (2 cameras × {s.markers.k} "
                                      f"markers × (u, v)); G from the cameras' orientations only, relative weight "
                                      f"β = {s.relative_weight:.3g}; no joint-space term, no M(q), no IK in the loop")}
    if run is not None:
        rec["servo"] = {"summary": run.summary, "waypoints": [w.__dict__ for w in run.goals]}
    return rec
