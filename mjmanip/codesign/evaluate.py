"""Scoring a co-design candidate by the closed loop it produces.

A candidate (robot parameters + camera parameters, :class:`~mjmanip.codesign.space.CoDesignSpace`)
goes through the pipeline's own set-up (:func:`mjmanip.plant.setup.prepare`: IK along the task,
the CRS-motor rule, the placement-rule cameras with the candidate's clearance and lens, the gain
transfer) and is servoed with the thesis law on the servo loop
(:func:`mjmanip.plant.servo.servo_waypoints`). Three horizons:

* ``"short"`` — the surrogate: only the first ``short_steps`` waypoint steps (default 2: waypoint
  1 → 2 → 3), with a shorter time limit per step, closed-form cameras. Its rank correlation with
  the full metric is measured by every search (:attr:`mjmanip.codesign.search.CoDesignResult.spearman`);
* ``"full"`` — every waypoint of the task, closed-form cameras;
* ``"rendered"`` — every waypoint, rendered and segmented camera frames, set up and servoed
  exactly as the pipeline's comparison does it (``validation_starts`` IK starts, the rendered
  set-up's marker-visibility check): the validation whose numbers are results.

With ``nested_budget`` > 0 every candidate is servoed with its own gains
(:func:`mjmanip.plant.gains.nested_gains`: Kp and k1 searched on the candidate's closed loop over
the same horizon, closed-form cameras, under the same constraints for every candidate — no
saturation, overshoot ≤ 10 px, every step reached, the marker in view), so that a body is scored
by the best loop it allows rather than by the gain transfer's common loop.

Nothing here is new control code: the score is what the pipeline would measure.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..kinematics.indices import INDICES
from ..plant.gains import nested_gains, visibility_margin
from ..plant.servo import servo_waypoints
from ..plant.setup import TOLERANCE_PX, RobotSetup, image_jacobian, prepare
from ..util.checks import choice, number
from .space import CoDesignSpace

__all__ = ["CoDesignProblem", "ServoScore", "evaluate_candidate", "predicted_accuracy_mm", "HORIZONS"]

HORIZONS = ("short", "full", "rendered")


@dataclass(frozen=True)
class CoDesignProblem:
    """A co-design space on a position task, with the servo settings of the pipeline.

    Parameters
    ----------
    space : the :class:`CoDesignSpace`.
    task : (P, 3) waypoints, m (P >= 2).
    indices : the index set the index terms and the Pareto set use (the pipeline's comparison set).
    time_limit_s : simulated time allowed per waypoint in a full run (the pipeline's).
    short_time_limit_s : the surrogate's, per step.
    short_steps : how many of the task's steps the surrogate servoes.
    sampling : the law's sampling (``"multirate"``, the pipeline's).
    n_starts : IK random starts per waypoint (the search's horizons).
    validation_starts : IK random starts per waypoint of the ``"rendered"`` horizon: the
        pipeline's own (16 with ``--quick``, else 32), so that its run of the chosen design is the
        one that was validated.
    nested_budget : 0 — the transferred gains; > 0 — each candidate's own nested gains from that
        many closed-loop runs over the horizon (closed-form cameras; module docstring).
    """

    space: CoDesignSpace
    task: np.ndarray
    indices: tuple[str, ...]
    time_limit_s: float = 10.0
    short_time_limit_s: float = 4.0
    sampling: str = "multirate"
    n_starts: int = 8
    short_steps: int = 2
    validation_starts: int = 16
    nested_budget: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.space, CoDesignSpace):
            raise ValueError(f"space must be a CoDesignSpace, got {type(self.space).__name__}")
        task = np.array(self.task, dtype=float)
        if task.ndim != 2 or task.shape[1] != 3 or len(task) < 2 or not np.all(np.isfinite(task)):
            raise ValueError(f"task must be a finite (P, 3) array of positions with P >= 2 (co-design servoes "
                             f"position tasks; a pose task's orientation is refused), got shape {task.shape}")
        task.setflags(write=False)
        object.__setattr__(self, "task", task)
        bad = [n for n in self.indices if n not in INDICES]
        if bad or not self.indices:
            raise ValueError(f"indices must be names from INDICES, got {list(self.indices)}")
        object.__setattr__(self, "indices", tuple(self.indices))
        for name in ("time_limit_s", "short_time_limit_s"):
            number(getattr(self, name), name, positive=True)
        number(self.n_starts, "n_starts", integer=True, minimum=1)
        number(self.validation_starts, "validation_starts", integer=True, minimum=1)
        number(self.short_steps, "short_steps", integer=True, minimum=1)
        number(self.nested_budget, "nested_budget", integer=True, minimum=0)


@dataclass(frozen=True)
class ServoScore:
    """What one closed-loop run of a candidate measured.

    Attributes
    ----------
    feasible : the pipeline set the candidate up (it reaches the task, has >= 3 joints, a
        positive loop gain); else ``reason`` says why and the servo fields are NaN.
    horizon : ``"short"``, ``"full"`` or ``"rendered"`` (module docstring).
    qep : Σ ‖p* − p‖² of the IK at the waypoints, m².
    goals, waypoints_reached : steps servoed and reached (within 5 px, held 0.2 s).
    time_per_waypoint_s : mean time per step, a step not reached counting its time limit.
    worst_overshoot_px, peak_v : over the run (|v| ≤ 70 V by saturation; ``saturated`` says if
        it got there).
    visibility_margin_px : the smallest distance, over the run and both cameras, from the marker's
        disc to an image border (negative: it left an image).
    worst_cartesian_mm : the tool point's distance to the waypoint when each step ended.
    predicted_cartesian_mm : the whole task's accuracy without servoing it: over every waypoint, the
        largest Cartesian displacement an image-point error of the switching band (5 px) can hide,
        5 px / σ_min of the cameras' image Jacobian there (any horizon: the surrogate's too).
    stop_reason : the servo loop's safety stop, or None.
    indices : mean of each index of ``problem.indices`` over the task poses.
    camera : the fitted lens and camera positions.
    gains : with nested gains, their log₂ factors on the transferred ones and the search's
        transferred / chosen times (empty: the transferred gains).
    wall_s : wall time of the evaluation.
    """

    feasible: bool
    horizon: str
    reason: str | None = None
    qep: float = math.inf
    goals: int = 0
    waypoints_reached: int = 0
    time_per_waypoint_s: float = math.nan
    worst_overshoot_px: float = math.nan
    peak_v: float = math.nan
    saturated: bool = False
    visibility_margin_px: float = math.nan
    worst_cartesian_mm: float = math.nan
    predicted_cartesian_mm: float = math.nan
    mean_step_px: float = math.nan
    stop_reason: str | None = None
    indices: dict = field(default_factory=dict)
    camera: dict = field(default_factory=dict)
    wall_s: float = 0.0
    gains: dict = field(default_factory=dict)

    @property
    def all_reached(self) -> bool:
        return self.feasible and self.stop_reason is None and self.waypoints_reached == self.goals > 0

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["all_reached"] = self.all_reached
        return d


def predicted_accuracy_mm(s: RobotSetup) -> float:
    """The largest Cartesian error (mm) an image-point error of the switching band can hide over the
    task's waypoints: TOLERANCE_PX / σ_min(∂y/∂x) at each (:func:`mjmanip.plant.setup.image_jacobian`)."""
    worst = 0.0
    for w in np.asarray(s.waypoints)[:, :3]:
        sigma = np.linalg.svd(image_jacobian(s.rig, w), compute_uv=False)
        worst = max(worst, TOLERANCE_PX / float(sigma[-1]))
    return 1e3 * worst


def _truncate(s: RobotSetup, steps: int) -> RobotSetup:
    """The set-up with only its first ``steps`` + 1 waypoints (the surrogate's horizon)."""
    k = steps + 1
    return dataclasses.replace(s, waypoints=s.waypoints[:k], Q=s.Q[:k], ik_error=s.ik_error[:k],
                               goals_px=s.goals_px[:k])


def evaluate_candidate(problem: CoDesignProblem, x, horizon: str = "short") -> ServoScore:
    """The closed loop of candidate ``x`` over ``horizon`` (module docstring); never raises for a
    candidate the pipeline refuses (``feasible=False``, ``reason``)."""
    choice(horizon, "horizon", HORIZONS)
    t0 = time.perf_counter()
    cand = problem.space.decode(x)
    measurement = "rendered" if horizon == "rendered" else "closed-form"
    s = prepare("candidate", "co-design candidate", "co-designed", cand.robot, problem.task, measurement=measurement,
                n_starts=problem.validation_starts if measurement == "rendered" else problem.n_starts,
                cameras=cand.cameras, motors=cand.motors)
    if s.refused is not None or s.Q is None:
        return ServoScore(False, horizon, reason=s.refused or "no IK", wall_s=time.perf_counter() - t0)
    qep = float(np.sum(np.asarray(s.ik_error) ** 2))
    indices = {n: float(np.mean(s.indices[n])) for n in problem.indices if n in s.indices}
    steps = min(problem.short_steps, len(problem.task) - 1)
    run_setup, limit = ((_truncate(s, steps), problem.short_time_limit_s) if horizon == "short"
                        else (s, problem.time_limit_s))
    gains = {}
    if problem.nested_budget:
        g, rec = nested_gains(run_setup, budget=problem.nested_budget, measurement="closed-form",
                              sampling=problem.sampling, time_limit_s=limit)
        run_setup = dataclasses.replace(run_setup, gains=g)
        gains = {"log2_factors": rec.log2_factors, "k_p": list(g.k_p), "k1": g.k1, "runs": len(rec.evaluations),
                 "transferred_time_s": rec.transferred.time_per_waypoint_s,
                 "chosen_time_s": rec.chosen.time_per_waypoint_s, "chosen_feasible": rec.chosen.feasible}
    run = servo_waypoints(run_setup, measurement=measurement, sampling=problem.sampling, time_limit_s=limit,
                          log_every=10)
    ws = run.goals
    goals = run.summary["goals"]
    times = [w.time_s if w.reached else limit for w in ws] + [limit] * (goals - len(ws))
    peak = max((max(w.peak_control) for w in ws), default=math.nan)
    vmax = float(abs(s.motors.ctrlrange[1])) if s.motors is not None else math.inf
    return ServoScore(
        True, horizon, qep=qep, goals=goals, waypoints_reached=int(sum(w.reached for w in ws)),
        time_per_waypoint_s=float(np.mean(times)) if times else math.nan,
        worst_overshoot_px=max((max(w.overshoot_px) for w in ws), default=math.nan), peak_v=float(peak),
        saturated=bool(peak >= 0.999 * vmax), visibility_margin_px=visibility_margin(s, run.log["x"]),
        worst_cartesian_mm=1e3 * max((w.cartesian_error_m for w in ws), default=math.nan),
        predicted_cartesian_mm=predicted_accuracy_mm(s),
        mean_step_px=float(np.mean([w.step_px for w in ws])) if ws else math.nan,
        stop_reason=run.summary["stop_reason"], indices=indices,
        camera={k: s.camera[k] for k in ("focal_length_mm", "positions_m", "lens_fraction", "clearance_m")},
        wall_s=time.perf_counter() - t0, gains=gains)
