"""Goals of a servo run and the rule that moves from one to the next (the pipeline's waypoints, an
experiment's single goal, an environment's goal hold)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

__all__ = ["Goal", "GoalResult", "GoalSchedule", "rotation_angle"]


@dataclass(frozen=True)
class Goal:
    """One image-space goal.

    Attributes
    ----------
    y : (m,) the goal image point, px.
    point : (3,) the Cartesian point it stands for (for the Cartesian error), or None.
    rotation : (3, 3) a tool orientation the switching rule also requires, or None.
    law_kwargs : passed to the law's ``set_goal`` at the switch (e.g. a null-space reference).
    """

    y: np.ndarray
    point: np.ndarray | None = None
    rotation: np.ndarray | None = None
    law_kwargs: dict = field(default_factory=dict)


@dataclass
class GoalResult:
    """One goal of a run (``index`` 1-based over the schedule's goals, the start counting as 1 when
    the schedule has one).

    time_s : from the switch to this goal until it was reached (or timed out, or the run ended).
    reached : the latest frame stayed within the tolerance (and the orientation within its) for
        the hold time before the time limit.
    overshoot_px : per image coordinate, the largest excursion past the goal in the direction of
        the step (true image point, logged rows).
    final_error_px : ‖y − goal‖ at the end of the segment (true point); cartesian_error_m : tool
        position error then (None without a Cartesian point); orientation_error_rad : for goals
        with a rotation.
    peak_control : largest |ctrl| per actuator (V for voltage motors); peak_torque_nm : |τ|.
    step_px : ‖goal − previous goal‖ (or from the start point).
    feature_error_px : for features in groups (several markers: each marker's image point in each
        camera), the largest group's ‖y − goal‖ at the end (true point); else ``final_error_px``.
    """

    index: int
    goal_px: list
    time_s: float
    reached: bool
    overshoot_px: list
    final_error_px: float
    cartesian_error_m: float | None
    orientation_error_rad: float | None
    peak_control: list
    peak_torque_nm: list
    step_px: float
    feature_error_px: float | None = None


def rotation_angle(R_now: np.ndarray, R_goal: np.ndarray) -> float:
    """Angle of the rotation R_goal R_nowᵀ, rad."""
    c = (np.trace(R_goal @ R_now.T) - 1.0) / 2.0
    return float(math.acos(min(1.0, max(-1.0, c))))


class GoalSchedule:
    """Goals pursued in order, and the rule that moves to the next.

    A goal is reached when the latest frame is complete (every coordinate visible — or, as the caller
    judges, its visible coordinates determine the pose) and within ``tolerance_px`` of the goal —
    and, for a goal with a rotation, the tool within ``tolerance_rad`` of it — continuously for ``hold_s`` since the first such frame. After
    ``time_limit_s`` on one goal the schedule moves on (not reached). With ``advance=False`` the
    goal is kept whatever happens (a single-goal experiment that runs for a set time: its result
    is taken when the run ends).

    Parameters
    ----------
    goals : the goals; ``start`` optionally the image point the robot starts at (for ``step_px``
        and the index of the first goal: 2 when a start is given, as the pipeline's waypoints).
    groups : None (the tolerance bounds ‖y − goal‖), or index arrays of y's coordinates that make
        one feature each (:attr:`mjmanip.vision.features.ImageFeatures.groups`): the tolerance then
        bounds every feature's error — each marker's image point in each camera within
        ``tolerance_px``.
    """

    def __init__(self, goals: Sequence[Goal], *, start: np.ndarray | None = None, tolerance_px: float = 5.0,
                 hold_s: float = 0.2, time_limit_s: float = math.inf, tolerance_rad: float = math.radians(2.0),
                 advance: bool = True, groups=None) -> None:
        goals = [g if isinstance(g, Goal) else Goal(np.asarray(g, dtype=float)) for g in goals]
        if not goals:
            raise ValueError("GoalSchedule: goals must hold at least one goal")
        for name, v in (("tolerance_px", tolerance_px), ("hold_s", hold_s), ("time_limit_s", time_limit_s),
                        ("tolerance_rad", tolerance_rad)):
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"GoalSchedule: {name} must be a positive number, got {v!r}")
        self.goals = goals
        self.start_point = None if start is None else np.asarray(start, dtype=float)
        self.tolerance_px, self.hold_s = float(tolerance_px), float(hold_s)
        self.time_limit_s, self.tolerance_rad = float(time_limit_s), float(tolerance_rad)
        self.advance_goals = bool(advance)
        self.groups = None if groups is None else [np.asarray(g, dtype=int) for g in groups]
        self.index = 0
        self.t_start = 0.0
        self.inside_since: float | None = None
        self.done = False

    @property
    def offset(self) -> int:
        """Index (1-based) of the first goal: 2 when a start point is given."""
        return 2 if self.start_point is not None else 1

    @property
    def current(self) -> Goal:
        return self.goals[min(self.index, len(self.goals) - 1)]

    def steps_px(self, y0: np.ndarray | None = None) -> np.ndarray:
        """‖goal − previous‖ per goal (the first from ``start`` or ``y0``)."""
        first = self.start_point if self.start_point is not None else y0
        pts = [first] + [g.y for g in self.goals]
        return np.array([float(np.linalg.norm(b - a)) if a is not None else math.nan for a, b in zip(pts, pts[1:])])

    def begin(self, t0: float) -> None:
        self.index, self.t_start, self.inside_since, self.done = 0, float(t0), None, False

    def update(self, t: float, frame_time: float | None, y_frame: np.ndarray | None, complete: bool,
               rotation: np.ndarray | None = None, *, error: float | None = None) -> str | None:
        """Evaluate the rule at time ``t`` with the latest frame (its time, y and whether complete)
        and the tool rotation; returns ``"reached"``, ``"timeout"`` or None. ``error``: the
        frame's :meth:`error` to the current goal, when the caller already has it."""
        if self.done:
            return None
        g = self.current
        if complete and y_frame is not None:
            ok = (self.error(y_frame, g.y) if error is None else error) <= self.tolerance_px
        else:
            ok = False
        if ok and g.rotation is not None:
            ok = rotation is not None and rotation_angle(rotation, g.rotation) <= self.tolerance_rad
        if ok:
            if self.inside_since is None:  # the hold starts with the frame that showed it (not before the goal did)
                self.inside_since = max(frame_time if frame_time is not None else t, self.t_start)
        else:
            self.inside_since = None
        if self.inside_since is not None and t - self.inside_since >= self.hold_s:
            return "reached"
        if t - self.t_start >= self.time_limit_s:
            return "timeout"
        return None

    def error(self, y, goal) -> float:
        """What the tolerance bounds: ‖y − goal‖, or the largest feature's (``groups``; features not
        measured — NaN — are not counted, inf when none is), px."""
        e = y - goal
        if self.groups is None:
            return math.sqrt(float(e @ e))  # np.linalg.norm's arithmetic, without its cost
        errs = [math.sqrt(float(e[g] @ e[g])) for g in self.groups]
        errs = [v for v in errs if v == v]
        return max(errs) if errs else math.inf

    def reached(self, t: float) -> bool:
        """Whether the current goal has been held long enough at ``t`` (no state change)."""
        return self.inside_since is not None and t - self.inside_since >= self.hold_s

    def next(self, t: float) -> Goal | None:
        """Move to the next goal at ``t``; None (and :attr:`done`) when there is none."""
        if self.index + 1 >= len(self.goals):
            self.done = True
            return None
        self.index += 1
        self.t_start, self.inside_since = float(t), None
        return self.current
