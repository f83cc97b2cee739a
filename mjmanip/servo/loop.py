"""The closed visual-servo loop — the one loop every experiment, the pipeline, the environments and
the stability analysis drive (modelled on dm_control's ``rl.control.Environment``: one loop, hooks
around the physics step).

Per physics step (:meth:`ServoLoop.step`):

1. **sense** — when the servo's camera clock says a frame is due, the sensor measures the scene
   (:mod:`mjmanip.vision.sensors`: rendered or closed-form, optionally perturbed) and gives the image
   point y and its visibility (:func:`mjmanip.vision.features.image_point`). The scene the cameras
   see is ``latency_steps`` physics steps old: 1 (default) measures the positions the last physics
   step computed — a 1 ms camera latency, what the thesis experiments and the pipeline were
   measured with — 0 refreshes them first (the environments);
2. **control** — the servo (a law under its sampling, :class:`~mjmanip.control.sampled.SampledServo`,
   or an agent's held action, :class:`ExternalControl`) turns encoders and frame into controls;
3. **check** — stop rules (:class:`StopRules`: non-finite controls or state, marker lost,
   actuator saturated, image error past its bound), peaks, the log row (every ``log_every`` steps),
   the video frame, the goal schedule (:class:`GoalSchedule`: reached or timed out → next goal);
4. **physics** — ``data.ctrl`` ← controls, ``mj_step``; a non-finite state or a MuJoCo
   instability reset stops the run.

:meth:`ServoLoop.run` repeats this until a time, the end of the goals or a stop;
:meth:`ServoLoop.advance` runs the physics in chunks between camera frames for controls held by the
caller (an environment step); nothing is simulated twice.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import mujoco
import numpy as np

from ..control.frames import LatestFrame
from ..control.sampling import Clock
from .goals import Goal, GoalResult, GoalSchedule, rotation_angle
from .physics import PhysicsStepper, SimulationDiverged, step_physics
from .protocols import LoopGoals, LoopObserver, LoopSensor, LoopServo, check_part

__all__ = ["Goal", "GoalSchedule", "GoalResult", "StopRules", "ExternalControl", "LoopResult", "ServoLoop",
           "SimulationDiverged", "PhysicsStepper", "step_physics"]

#: Log columns: name → width (1 = scalar).
LOG_COLUMNS = ("t", "goal", "y", "y_in", "y_hat", "y_d", "u", "tau", "q", "x", "y1p")


# --------------------------------------------------------------------------------------------
# stop rules
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StopRules:
    """When a run stops safely (controls zeroed, the reason recorded) instead of carrying on.

    max_lost_s : some coordinate not seen for longer than this (None: never stop for it).
    max_saturated_s : an actuator at its control limit for longer than this (None: never).
    error_bound_px : stop when ‖y − goal‖ (true image point, at log rows) exceeds this; None:
        ``bound_scale`` × the largest step the schedule asks for (from the start) + ``bound_margin_px``.
    """

    max_lost_s: float | None = 0.5
    max_saturated_s: float | None = 1.0
    error_bound_px: float | None = None
    bound_scale: float = 1.5
    bound_margin_px: float = 50.0

    def bound(self, steps_px: np.ndarray) -> float:
        if self.error_bound_px is not None:
            return float(self.error_bound_px)
        finite = steps_px[np.isfinite(steps_px)]
        return self.bound_scale * float(finite.max() if finite.size else 0.0) + self.bound_margin_px

    def lost(self, lost_time: float) -> bool:
        return self.max_lost_s is not None and lost_time > self.max_lost_s


# --------------------------------------------------------------------------------------------
# an agent's controls as the loop's servo
# --------------------------------------------------------------------------------------------
class ExternalControl:
    """Controls set from outside (an environment's action), held between settings, with the camera
    clock and the held frame of :class:`~mjmanip.control.sampled.SampledServo` (one
    :class:`~mjmanip.control.frames.LatestFrame`: held image point, last sightings, lost time) so
    that :class:`ServoLoop` treats both alike.

    ``inner`` (optional): an inner motor loop, ``inner(t, data) -> u``, called at every physics step
    of :meth:`ServoLoop.advance` after ``mj_step1`` (the state's ``qfrc_bias`` is current) — the
    robot's servo amplifier tracking the held action as a set-point; without it the held action is
    the control itself (the chunked ``mj_step(nstep)`` path)."""

    def __init__(self, n_controls: int, camera_period: float | None, dt: float, inner: Callable | None = None) -> None:
        self.dt = float(dt)
        self.inner = inner
        self.frame_clock = Clock(camera_period, dt)
        self.action = np.zeros(int(n_controls))
        self.v = self.action
        self.predictor = None
        self.law = None
        self.frame: LatestFrame | None = None
        self.determined = False  # no law to degrade: a frame counts only when complete
        self.updates = 0
        self.lost_time = 0.0
        self._t: float | None = None

    def reset(self, y0, y_goal, q0, t0: float = 0.0) -> None:
        self.frame = LatestFrame(len(y0))
        self.frame.reset(y0, t0)
        self.lost_time = 0.0
        self.frame_clock.reset(t0)
        self.updates, self._t = 0, float(t0)

    @property
    def frames(self) -> int:
        return 0 if self.frame is None else self.frame.frames

    @property
    def y_held(self) -> np.ndarray:
        """The image point held from each coordinate's last sighting."""
        return self.frame.held

    @property
    def last_seen(self) -> np.ndarray:
        """Time of each coordinate's last sighting, s."""
        return self.frame.last_seen

    def set_action(self, action: np.ndarray) -> None:
        self.action = np.asarray(action, dtype=float)
        self.v = self.action
        self.updates += 1

    def frame_due(self, t: float) -> bool:
        return self.frame_clock.due(t)

    @property
    def y_input(self) -> np.ndarray:
        return self.y_held

    def step(self, t: float, q, frame: tuple | None = None) -> np.ndarray:
        if frame is not None:
            self.take_frame(t, *frame)
        self.at(t)
        return self.v

    def take_frame(self, t: float, y, visible) -> None:
        """A camera frame at time ``t`` (the camera clock moves on to the next one)."""
        self.frame.update(t, y, visible)
        self.frame_clock.advance(t)

    def at(self, t: float) -> None:
        """The time is now ``t`` (the lost time counts on)."""
        self._t = float(t)
        self.lost_time = self.frame.lost_time(t)


# --------------------------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------------------------
@dataclass
class LoopResult:
    """What :meth:`ServoLoop.run` observed: the log (arrays, one row per ``log_every`` steps), the
    goals' results, why it stopped (None: it did not), and run totals."""

    log: dict[str, np.ndarray]
    goals: list[GoalResult]
    stop_reason: str | None
    first_saturation_s: float | None
    peak_control: np.ndarray
    max_error_px: float
    error_bound_px: float
    sim_time_s: float
    wall_time_s: float
    frames: int
    updates: int


class ServoLoop:
    """The closed loop of one robot, its cameras and a servo (module docstring).

    Parameters
    ----------
    model, data : the scene (robot with its motors, cameras, marker) and its state.
    servo : a :class:`~mjmanip.servo.protocols.LoopServo`: a
        :class:`~mjmanip.control.sampled.SampledServo` or an :class:`ExternalControl`.
    sensor : a :class:`~mjmanip.servo.protocols.LoopSensor`, ``measure(data) -> (y, visible)``
        (:mod:`mjmanip.vision.sensors`).
    goals : a :class:`GoalSchedule` (or None: no goal logic, e.g. an environment).
    truth : a :class:`~mjmanip.vision.sensors.ClosedFormSensor` for the true image point of the logs
        and metrics (default: the sensor itself when its measurement is closed-form).
    stops : :class:`StopRules`.
    log_every : physics steps between log rows (0: no log).
    latency_steps : 0 or 1, how old the scene the cameras see is (module docstring).
    observers : :class:`~mjmanip.servo.protocols.LoopObserver` s, e.g. a
        :class:`~mjmanip.servo.observers.VideoObserver` (rendered sensors only).
    progress : called with the simulated time every 500 steps.
    on_frame : called with ``(loop, y, visible)`` after every camera frame.
    on_goal : called with ``(loop, GoalResult)`` when a goal is reached or times out.
    rendering : whether anything renders the scene (cameras then need their poses refreshed at
        latency 0); default: a rendered sensor or an observer that renders.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, servo, sensor, goals: GoalSchedule | None = None,
                 *, truth=None, stops: StopRules = StopRules(), log_every: int = 5, latency_steps: int = 1,
                 observers: Sequence = (), progress: Callable[[float], None] | None = None,
                 on_frame: Callable | None = None, on_goal: Callable | None = None,
                 rendering: bool | None = None) -> None:
        if latency_steps not in (0, 1):
            raise ValueError(f"ServoLoop: latency_steps must be 0 or 1 (physics steps), got {latency_steps!r}")
        if not (isinstance(log_every, int) and log_every >= 0):
            raise ValueError(f"ServoLoop: log_every must be an integer >= 0, got {log_every!r}")
        check_part(servo, LoopServo, "servo")
        check_part(sensor, LoopSensor, "sensor")
        if goals is not None:
            check_part(goals, LoopGoals, "goal schedule")
        for obs in observers:
            check_part(obs, LoopObserver, "observer")
        self.model, self.data, self.servo, self.sensor, self.goals = model, data, servo, sensor, goals
        self.truth = truth if truth is not None else (sensor if sensor.measurement == "closed-form" else None)
        self.stops, self.log_every, self.latency_steps = stops, log_every, latency_steps
        self.observers, self.progress = tuple(observers), progress
        self.on_frame, self.on_goal = on_frame, on_goal
        self.dt = float(model.opt.timestep)
        self.nu = model.nu
        limited = model.actuator_ctrllimited.astype(bool)
        self._sat_level = np.where(limited, np.abs(model.actuator_ctrlrange).max(axis=1), np.inf) * (1 - 1e-9)
        self._sat_levels = self._sat_level.tolist()
        self._site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._stepper = PhysicsStepper(model, data)
        if rendering is None:
            rendering = sensor.measurement == "rendered" or any(o.renders for o in self.observers)
        self._rendering = bool(rendering)
        self.stop_reason: str | None = None
        self.started = False

    # -- the pieces of one step ------------------------------------------------------------------
    def _scene_now(self, t: float) -> None:
        """Positions of the current state at time ``t`` (latency 0): what cameras and truth read."""
        if self.latency_steps == 0 and self._scene_time != t:
            mujoco.mj_kinematics(self.model, self.data)
            if self._rendering:
                mujoco.mj_camlight(self.model, self.data)
            self._scene_time = t

    def sense(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The frame due now (y, visible), or None; records the latest frame."""
        t = self.data.time
        if not self.servo.frame_due(t):
            return None
        return self._take_frame(t)

    def _take_frame(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Measure the frame at ``t`` (due now) and record it."""
        self._scene_now(t)
        y, vis = self.sensor.measure(self.data)
        self.frame_time, self.frame_y, self.frame_vis = t, y, vis
        self._frame_complete = None  # whether every coordinate was seen: computed when the goal rule asks
        if self.on_frame is not None:
            self.on_frame(self, y, vis)
        return y, vis

    def physics(self, nstep: int = 1) -> None:
        """``nstep`` physics steps with the current controls (:class:`PhysicsStepper`)."""
        self._stepper(nstep)

    # -- lifecycle ------------------------------------------------------------------------------------
    def start(self, *, y0=None, law_kwargs: dict | None = None) -> bool:
        """Take the first frame and reset the servo for the first goal at the current time (with
        the frame's y, or ``y0`` when given — e.g. an equilibrium to linearise about; keywords
        ``law_kwargs`` for the law's reset). Returns whether the marker was visible in every camera
        (for a law, a run cannot start otherwise: :attr:`stop_reason` says so)."""
        d = self.data
        self._scene_time = -math.inf
        self.stop_reason = None
        self._scene_now(float(d.time))
        y_meas, vis0 = self.sensor.measure(d)
        y0 = y_meas if y0 is None else np.asarray(y0, dtype=float)
        t0 = float(d.time)
        self.frame_time, self.frame_y, self.frame_vis = t0, y0, vis0
        self._frame_complete = None
        if self.on_frame is not None:
            self.on_frame(self, y0, vis0)
        goal = self.goals.current if self.goals is not None else None
        self._y_start = self.truth.true_y(d)[0] if self.truth is not None else y0
        visible = bool(np.all(vis0))
        if isinstance(self.servo, ExternalControl):
            self.servo.reset(y0, None if goal is None else goal.y, d.qpos.copy(), t0)
        elif not visible:
            self.stop_reason = f"the marker is not visible at the start (visible={np.asarray(vis0).tolist()})"
        else:
            kw = dict(goal.law_kwargs if goal is not None else {})
            kw.update(law_kwargs or {})
            self.servo.reset(y0, goal.y, d.qpos.copy(), t0, **kw)
        if self.goals is not None:
            self.goals.begin(t0)
            self.bound = self.stops.bound(self.goals.steps_px(self._y_start))
        else:
            self.bound = math.inf
        self._k = 0
        self._rows: dict[str, list] = {c: [] for c in LOG_COLUMNS}
        self._seg_row = 0
        # per-joint bookkeeping as Python floats (_track_controls); since: None while not saturated
        self._peak = [0.0] * self.nu
        self._seg_peak_u = [0.0] * self.nu
        self._seg_peak_tau = [0.0] * self.nu
        self._sat_since: list[float | None] = [None] * self.nu
        self.first_saturation: float | None = None
        self.max_error = 0.0
        for obs in self.observers:
            obs.start(self, t0)
        self.goal_results: list[GoalResult] = []
        self._wall0 = time.perf_counter()
        self.started = True
        return visible

    def _law_signal(self, name: str, size: int) -> np.ndarray:
        v = getattr(self.servo.law, name, None)  # laws differ in the signals they keep
        return np.full(size, np.nan) if v is None or np.size(v) != size else np.asarray(v, dtype=float)

    def _log(self, t: float, q: np.ndarray, u: np.ndarray) -> float:
        """One log row; returns the true image error to the current goal."""
        d = self.data
        y_true, y1p = self.truth.true_y(d) if self.truth is not None else (np.full_like(self.frame_y, np.nan), math.nan)
        goal = self.goals.current.y if self.goals is not None else np.full_like(y_true, np.nan)
        err = float(np.linalg.norm(y_true - goal))
        if math.isfinite(err):
            self.max_error = max(self.max_error, err)
        else:
            self.max_error = math.inf
        m = len(y_true)
        tau = np.asarray(getattr(self.servo.law, "tau", np.full(self.nu, np.nan)), dtype=float)
        row = {"t": t, "goal": float(self.goals.index + self.goals.offset) if self.goals is not None else math.nan,
               "y": y_true, "y_in": np.asarray(self.servo.y_input, dtype=float), "y_hat": self._law_signal("y_hat", m),
               "y_d": self._law_signal("y_d", m), "u": np.array(u, dtype=float), "tau": tau if tau.size == self.nu
               else np.full(self.nu, np.nan), "q": q, "x": d.site_xpos[self._site].copy(), "y1p": y1p}
        for key, val in row.items():
            self._rows[key].append(np.array(val, dtype=float))
        return err

    def _close_goal(self, t: float, reached: bool) -> GoalResult:
        """The result of the current goal at ``t`` (its segment of the log)."""
        g, d = self.goals.current, self.data
        y_true = self.truth.true_y(d)[0] if self.truth is not None else np.full(len(g.y), np.nan)
        seg = self._rows["y"][self._seg_row:]
        ys = np.array(seg) if seg else y_true[None]
        direction = np.sign(g.y - ys[0])
        over = np.maximum(0.0, np.max(direction * (ys - g.y), axis=0))
        x = d.site_xpos[self._site]
        ori = None
        if g.rotation is not None:
            ori = rotation_angle(d.site_xmat[self._site].reshape(3, 3), g.rotation)
        steps = self.goals.steps_px(self._y_start)
        res = GoalResult(self.goals.index + self.goals.offset, g.y.tolist(), t - self.goals.t_start, bool(reached),
                         over.tolist(), float(np.linalg.norm(y_true - g.y)),
                         None if g.point is None else float(np.linalg.norm(x - g.point[:3])), ori,
                         list(self._seg_peak_u), list(self._seg_peak_tau), float(steps[self.goals.index]),
                         self.goals.error(y_true, g.y))
        self.goal_results.append(res)
        self._seg_row = len(self._rows["t"])
        self._seg_peak_u = [0.0] * self.nu
        self._seg_peak_tau = [0.0] * self.nu
        if self.on_goal is not None:
            self.on_goal(self, res)
        return res

    def _lost_reason(self, t: float) -> str:
        lost = [i for i in range(len(self.servo.last_seen)) if t - self.servo.last_seen[i] > self.stops.max_lost_s]
        feats = self.sensor.features
        if feats.k == 1:
            return f"marker not seen by {feats.describe(lost)} for {self.servo.lost_time:.2f} s (t = {t:.3f} s)"
        return (f"the visible features lost rank for {self.servo.lost_time:.2f} s (t = {t:.3f} s; "
                f"not seen: {feats.describe(lost, getattr(self.sensor, 'marker_names', None))})")

    def _track_controls(self, t: float, ul: list) -> bool:
        """Saturation times and peak |u|, |τ| of the step's controls ``ul``; True (and
        :attr:`stop_reason`) when a joint has been saturated longer than the stop rule allows.
        Python floats: a few joints cost less than numpy's per-call overhead at 1 kHz."""
        since = self._sat_since
        worst, worst_j = 0.0, -1
        mags = [-uj if uj < 0.0 else uj for uj in ul]
        for j, (a, level) in enumerate(zip(mags, self._sat_levels)):
            if a >= level:
                if since[j] is None:
                    since[j] = t
                    if self.first_saturation is None:
                        self.first_saturation = t
                if t - since[j] > worst:
                    worst, worst_j = t - since[j], j
            else:
                since[j] = None
        limit = self.stops.max_saturated_s
        if limit is not None and worst > limit:
            self.stop_reason = (f"joint {worst_j + 1} control saturated at ±{self._sat_level[worst_j] / (1 - 1e-9):g} "
                                f"for more than {limit:g} s (t = {t:.3f} s): loss of control")
            return True
        peak, seg = self._peak, self._seg_peak_u
        for j, a in enumerate(mags):
            if a > peak[j]:
                peak[j] = a
            if a > seg[j]:
                seg[j] = a
        tau = getattr(self.servo.law, "tau", None)
        taus = None if tau is None else (tau.tolist() if isinstance(tau, np.ndarray) and tau.ndim == 1
                                         else np.asarray(tau, dtype=float).ravel().tolist())
        if taus is not None and len(taus) == self.nu:
            seg_tau = self._seg_peak_tau
            for j, v in enumerate(taus):
                a = -v if v < 0.0 else v
                if a > seg_tau[j]:
                    seg_tau[j] = a
        return False

    def step(self, *, last: bool = False) -> np.ndarray | None:
        """One physics step of the closed loop (module docstring); ``last``: the final step of a
        run (logged, not simulated). Returns the controls applied, or None when the run stopped."""
        d = self.data
        t = float(d.time)
        q = d.qpos.copy()
        frame = self.sense()
        try:
            u = self.servo.step(t, q, frame)
        except ValueError as exc:  # a non-finite input reached the controller
            self.stop_reason = f"controller input rejected at t = {t:.3f} s: {exc}"
            return None
        ul = np.asarray(u, dtype=float).tolist()  # any sequence a LoopServo returns
        total = sum(ul)  # NaN if any control is NaN or infinite
        if total - total != 0.0:
            self.stop_reason = f"non-finite control at t = {t:.3f} s"
            return None
        if self.stops.lost(self.servo.lost_time):
            self.stop_reason = self._lost_reason(t)
            return None
        if self._track_controls(t, ul):
            return None
        if self.log_every and (self._k % self.log_every == 0 or last):
            err = self._log(t, q, u)
            if not math.isfinite(err):
                self.stop_reason = f"non-finite image point at t = {t:.3f} s"
                return None
            if err > self.bound:
                self.stop_reason = f"‖ỹ‖ = {err:.0f} px exceeded the bound {self.bound:.0f} px at t = {t:.3f} s"
                return None
        for obs in self.observers:
            obs.after_step(self, t)
        if self.goals is not None:
            rot = d.site_xmat[self._site].reshape(3, 3) if self.goals.current.rotation is not None else None
            # a frame is judged when complete — or, for a law that degrades to the visible features, when
            # those determine the pose (the schedule then bounds the visible features' errors)
            if self._frame_complete is None:  # once per frame, not per physics step
                self._frame_complete = bool(np.all(self.frame_vis))
            usable = self._frame_complete or self.servo.determined
            event = self.goals.update(t, self.frame_time, self.frame_y, usable, rot)
            if event is not None and self.goals.advance_goals:
                self._close_goal(t, event == "reached")
                nxt = self.goals.next(t)
                if nxt is not None:
                    u = self.servo.retarget(nxt.y, **nxt.law_kwargs)
        if last or (self.goals is not None and self.goals.done):
            return u
        d.ctrl[:] = u
        self.physics(1)
        self._k += 1
        if self.progress is not None and self._k % 500 == 0:
            self.progress(float(d.time))
        return u

    def run(self, until: float = math.inf) -> LoopResult:
        """Step until simulated time ``until`` (that instant logged, not simulated), the end of the
        goals, or a stop; the controls are zeroed at the end. Never raises for a diverging or lost
        loop: :attr:`LoopResult.stop_reason` says why it stopped."""
        if not self.started:
            self.start()
        n_steps = int(round((until - self.data.time) / self.dt)) if math.isfinite(until) else None
        try:
            while self.stop_reason is None:
                last = n_steps is not None and self._k >= n_steps
                try:
                    u = self.step(last=last)
                except SimulationDiverged as exc:
                    self.stop_reason = str(exc)
                    break
                if u is None or last or (self.goals is not None and self.goals.done):
                    break
        finally:
            self.data.ctrl[:] = 0.0
        if self.goals is not None and not self.goals.advance_goals and self._rows["t"]:
            t = float(self._rows["t"][-1])  # a goal pursued for a set time: its result at the end
            self._close_goal(t, self.goals.reached(t))
        return self.result()

    def result(self) -> LoopResult:
        log = {k: np.array(v) for k, v in self._rows.items()}
        return LoopResult(log=log, goals=list(self.goal_results), stop_reason=self.stop_reason,
                          first_saturation_s=self.first_saturation, peak_control=np.array(self._peak),
                          max_error_px=self.max_error, error_bound_px=self.bound, sim_time_s=float(self.data.time),
                          wall_time_s=time.perf_counter() - self._wall0, frames=self.servo.frames,
                          updates=self.servo.updates)

    def advance(self, t_end: float) -> None:
        """Run the physics to ``t_end`` with the controls an :class:`ExternalControl` holds, taking
        the camera frames on their clock (the one at ``t_end`` included); between frames the
        physics runs in one ``mj_step(nstep)`` call — or, with the servo's ``inner`` loop, one
        ``mj_step1``/``inner``/``mj_step2`` per physics step. Raises :class:`SimulationDiverged`
        (the environments' contract)."""
        d, servo = self.data, self.servo
        if not isinstance(servo, ExternalControl):
            raise TypeError(f"ServoLoop.advance runs the controls an ExternalControl holds; this loop's servo is a "
                            f"{type(servo).__name__} (use step() or run())")
        clock = servo.frame_clock
        t = d.time
        n_left = n_total = int(round((t_end - t) / self.dt))
        d.ctrl[:] = servo.v
        # one divergence check for the whole call (PhysicsStepper.check covers several mj_step calls),
        # made before the frame at t_end is taken
        stepper, mj_step, model = self._stepper, mujoco.mj_step, self.model
        before = stepper.snapshot()
        while n_left > 0:
            n = clock.steps_until_due(t)
            if n == 0:  # a frame is due: take it, then run to the next one
                servo.take_frame(t, *self._take_frame(t))
                n = clock.steps_until_due(t)
            if n > n_left:
                n = n_left
            if servo.inner is None:
                mj_step(model, d, nstep=n)
            else:  # the inner loop's controls, one physics step at a time
                stepper.steps_with(n, servo.inner)
            n_left -= n
            t = d.time
        stepper.check(before, n_total)
        if clock.due(t):
            servo.take_frame(t, *self._take_frame(t))  # the frame at t_end
        servo.at(t)
        if self._scene_time != t:  # positions of the new state (cameras and lights: at the next frame)
            mujoco.mj_kinematics(model, d)
