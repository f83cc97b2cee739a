"""The thesis' experiments [V ch. 4]: the CRS A465 (thesis plant) servoed to an image goal by the
observer / sliding-PID law, watched by the thesis rig — on the one servo loop
(:class:`mjmanip.servo.loop.ServoLoop`).

One physics step per loop iteration (1 ms, ``implicitfast``); the image point comes from rendered,
segmented frames (``measurement="rendered"``, region-of-interest rendering) or from the closed-form
projection of the marker centre (``measurement="closed-form"``); the voltages go to ``data.ctrl``. The cameras see
the scene of the previous physics step (the loop's ``latency_steps=1``).

Safety (the loop's stop rules): the run stops (voltages zeroed, ``stop_reason`` set, ``diverged``
true) when the marker has not been seen by a camera for ``max_lost_s``, when ‖ỹ‖ grows past
``error_bound_px``, when a voltage stays saturated for ``max_saturated_s``, or on a non-finite
state. Nothing raises for a diverging loop. Metrics: :mod:`mjmanip.servo.metrics`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..control.gains import THESIS_GAINS, THESIS_Y_GOAL, Gains
from ..control.sampling import Sampling, make_sampling
from ..control.servo_spec import OUTPUTS, ServoSpec
from ..model.crs_a465 import Q_HOME, Q_LIMITS, crs_a465
from ..util.checks import choice, number, vector
from ..util.jsonio import to_builtin
from ..vision.cameras import THESIS_OC1, THESIS_OC2, THESIS_RESOLUTION, CameraRig
from ..vision.channel import FrameChannel
from ..vision.sensors import MEASUREMENTS, ChannelSensor, ClosedFormSensor
from .loop import Goal, GoalSchedule, StopRules
from .metrics import SETTLING_BAND_PX, condition_346, overshoot, settling_time
from .observers import VideoObserver
from .plant import Plant, ServoRun, build_loop

__all__ = ["TESTS", "ServoConfig", "thesis_plant", "run_servo", "summarize"]

#: The thesis' tests [V §4.1, §4.2]: physical camera-one angle θ1 (rad); the controller assumes 0.
TESTS = {"one": 0.0, "two": math.radians(22.5)}


@dataclass(frozen=True)
class ServoConfig:
    """One closed-loop experiment.

    Attributes
    ----------
    test : ``"one"`` (θ1 = 0) or ``"two"`` (θ1 = 22.5°, controller assumes 0) [V §4].
    sampling : a name of :data:`mjmanip.control.SAMPLINGS` or a :class:`Sampling`.
    output : ``"torque"`` (τ/16.95 → volts) or ``"volts"`` (the law's number read as volts).
    measurement : ``"rendered"`` (segmented camera frames) or ``"closed-form"`` (closed-form
        projection); :data:`mjmanip.vision.sensors.MEASUREMENTS`.
    seconds : simulated time, s.
    y_goal : y_f, px.   theta1 : physical camera-one angle, rad (None → from ``test``).
    theta1_assumed : θ'1, rad.   theta2 : physical roll of camera two, rad.
    oc1_offset, oc2_offset : physical camera position errors (m) added to Table 4.3's o_c.
    resolution : camera resolution.   gains : :class:`Gains`.   boundary_layer : for sgn (px/s).
    pixel_noise_px, drop_prob, blackout : the frame channel (:class:`~mjmanip.vision.channel.FrameChannel`):
        Gaussian σ (px) on each seen coordinate, the probability that a frame is lost (every camera),
        ``(camera index, t_start, t_end)`` — that camera sees nothing in [t_start, t_end).
    seed : random seed of the channel.
    max_lost_s : stop when some coordinate has not been measured for this long.
    error_bound_px : stop (diverged) when ‖ỹ‖ exceeds this (None: 1.5 ‖ỹ(0)‖ + 50 px).
    max_saturated_s : stop (diverged) when a joint's voltage stays saturated this long.
    variant : CRS A465 variant (``"thesis"`` reproduces [V ch. 4]).
    timestep : physics step, s (≤ 1 ms).   log_every : physics steps between log rows.
    control_period : overrides the sampling's controller period (s), e.g. 0.005 for 200 Hz.
    q_start : the joints at the start, rad (None: the thesis' home [V §4.1]); the marker must be
        inside both images there.
    """

    test: str = "one"
    sampling: str | Sampling = "continuous"
    output: str = "torque"
    measurement: str = "closed-form"
    seconds: float = 20.0
    y_goal: tuple = THESIS_Y_GOAL
    theta1: float | None = None
    theta1_assumed: float = 0.0
    theta2: float = 0.0
    oc1_offset: tuple = (0.0, 0.0, 0.0)
    oc2_offset: tuple = (0.0, 0.0, 0.0)
    resolution: tuple = THESIS_RESOLUTION
    gains: Gains = THESIS_GAINS
    boundary_layer: float = 0.0
    pixel_noise_px: float = 0.0
    drop_prob: float = 0.0
    blackout: tuple | None = None
    seed: int = 0
    max_lost_s: float = 0.5
    error_bound_px: float | None = None
    max_saturated_s: float = 1.0
    variant: str = "thesis"
    timestep: float = 0.001
    log_every: int = 5
    control_period: float | None = None
    q_start: tuple | None = None

    def __post_init__(self) -> None:
        where = "ServoConfig"
        choice(self.test, "test", TESTS, where=where)
        choice(self.measurement, "measurement", MEASUREMENTS, where=where)
        choice(self.output, "output", OUTPUTS, where=where)
        make_sampling(self.sampling)  # raises for an unknown name
        for key in ("seconds", "timestep", "max_lost_s", "max_saturated_s"):
            number(getattr(self, key), key, where=where, positive=True)
        number(self.error_bound_px, "error_bound_px", where=where, positive=True, allow=(None,))
        if self.timestep > 1e-3 + 1e-12:
            raise ValueError(f"ServoConfig: timestep must be ≤ 1 ms, got {self.timestep}")
        try:  # the channel checks its settings
            FrameChannel(pixel_noise_px=self.pixel_noise_px, drop_prob=self.drop_prob, blackout=self.blackout)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        vector(self.y_goal, "y_goal", 3, where=where, what="3 finite pixel coordinates")
        number(self.log_every, "log_every", where=where, integer=True, positive=True)
        if self.q_start is not None:
            q = vector(self.q_start, "q_start", 3, where=where, what="3 finite joint angles (rad)")
            lo, hi = Q_LIMITS.T
            if np.any(q < lo) or np.any(q > hi):
                raise ValueError(f"ServoConfig: q_start {q.tolist()} is outside the joint limits of the CRS A465, "
                                 f"{np.round(Q_LIMITS, 4).tolist()} rad")
            plant = thesis_plant(self)
            model, data = plant.scene()
            sensor = ClosedFormSensor(model, plant.rig)
            _, seen = sensor.project(data.geom_xpos[sensor.gid])
            if not seen.all():
                raise ValueError(f"ServoConfig: q_start {q.tolist()} puts the marker outside the image of camera "
                                 f"{' and '.join(('one', 'two')[i] for i in np.flatnonzero(~seen))}")

    @property
    def theta1_physical(self) -> float:
        return TESTS[self.test] if self.theta1 is None else float(self.theta1)

    @property
    def sampling_config(self) -> Sampling:
        s = make_sampling(self.sampling)
        return replace(s, control_period=self.control_period) if self.control_period is not None else s


def thesis_plant(config: ServoConfig) -> Plant:
    """The plant of ``config``: the CRS A465 (``config.variant``) with the thesis rig as its physical
    cameras (moved and rolled as the config says), the thesis law on the CRS A465 as designed."""
    oc1 = np.add(THESIS_OC1, config.oc1_offset)
    oc2 = np.add(THESIS_OC2, config.oc2_offset)
    rig = CameraRig.thesis(config.theta1_physical, config.theta2, tuple(config.resolution), oc1=oc1, oc2=oc2)
    robot = crs_a465(config.variant)
    servo = ServoSpec(robot, config.gains, config.sampling_config, theta1_assumed=config.theta1_assumed,
                      output=config.output, boundary_layer=config.boundary_layer)
    stops = StopRules(max_lost_s=config.max_lost_s, max_saturated_s=config.max_saturated_s,
                      error_bound_px=config.error_bound_px)
    return Plant(rig.to_mjcf(robot, timestep=config.timestep), rig,
                 tuple(Q_HOME if config.q_start is None else config.q_start), servo, measurement=config.measurement,
                 pixel_noise_px=config.pixel_noise_px, drop_prob=config.drop_prob, blackout=config.blackout,
                 seed=config.seed, stops=stops, latency_steps=1, log_every=config.log_every)


def run_servo(config: ServoConfig, *, video: str | Path | None = None, video_fps: float = 10.0,
              progress: Callable[[float], None] | None = None) -> ServoRun:
    """Run one closed-loop experiment; never raises for a diverging or lost loop (module docstring).

    ``video``: MP4 path for both camera views with overlays (rendered measurement only).
    """
    plant = thesis_plant(config)
    writer = None
    if video is not None and config.measurement == "rendered":
        from ..vision.video import SideBySideVideo

        writer = SideBySideVideo(video, fps=video_fps, labels=["camera one", "camera two"])
    goals = GoalSchedule([Goal(np.asarray(config.y_goal, dtype=float))], tolerance_px=SETTLING_BAND_PX, advance=False)
    loop = build_loop(plant, goals, observers=[VideoObserver(writer, video_fps)] if writer is not None else [],
                      progress=progress)
    try:
        loop.start()
        res = loop.run(until=config.seconds)
    finally:
        if writer is not None:
            writer.close()
        loop.sensor.close()
    log = dict(res.log)
    log["v"] = log.pop("u")
    log["margin346"] = condition_346(log["x"], plant.rig) if len(log["t"]) else np.zeros(0)
    extra = dict(stop_reason=res.stop_reason, first_saturation_s=res.first_saturation_s,
                 peak_voltage_v=res.peak_control.tolist(), max_error_px=res.max_error_px,
                 min_margin_346_m=float(log["margin346"].min()) if len(log["t"]) else None,
                 frames=res.frames, controller_updates=res.updates, wall_time_s=res.wall_time_s)
    servo, sensor = loop.servo, loop.sensor
    if servo.predictor is not None:
        extra["broyden_updates"] = servo.predictor.updates
        extra["image_jacobian_estimate_px_per_m"] = servo.predictor.M.round(1).tolist()
    if sensor.measurement == "rendered":
        extra["renders"] = sensor.renders
        extra["roi_fallbacks"] = sensor.fallbacks
    if isinstance(sensor, ChannelSensor):
        extra["dropped_frames"] = sensor.dropped
    summary = summarize(config, log, np.asarray(config.y_goal, dtype=float), extra)
    return ServoRun(summary, log, res.goals, config=config)


def summarize(config: ServoConfig, log: dict, y_goal: np.ndarray, extra: dict) -> dict:
    """The summary dict of a run (definitions: :mod:`mjmanip.servo.metrics`)."""
    t, y, yd = log["t"], log["y"], log["y_d"]
    sim = float(t[-1]) if len(t) else 0.0
    ok = len(t) > 0
    e = y - y_goal if ok else np.zeros((0, 3))
    y0 = y[0] if ok else np.full(3, np.nan)
    settle = [settling_time(t, e[:, i]) if ok else None for i in range(3)]
    norm = np.linalg.norm(e, axis=1) if ok else np.zeros(0)
    stop = extra.get("stop_reason")
    wall = extra.pop("wall_time_s")
    s = make_sampling(config.sampling_config)
    summary = dict(
        test=config.test,
        sampling=s.name,
        sampling_detail=dict(camera_period_s=s.camera_period, control_period_s=s.control_period, predict=s.predict),
        output=config.output,
        measurement=config.measurement,
        robot_variant=config.variant,
        theta1_deg=math.degrees(config.theta1_physical),
        theta1_assumed_deg=math.degrees(config.theta1_assumed),
        theta2_deg=math.degrees(config.theta2),
        q_start_rad=list(Q_HOME if config.q_start is None else config.q_start),
        y_initial_px=y0,
        y_goal_px=y_goal,
        final_error_px=float(norm[-1]) if ok else None,
        final_tracking_error_px=float(np.linalg.norm(y[-1] - yd[-1])) if ok else None,
        final_y_px=y[-1] if ok else None,
        settling_band_px=SETTLING_BAND_PX,
        settling_time_s=settle,
        settling_time_norm_s=settling_time(t, norm) if ok else None,
        overshoot_px=overshoot(y, y_goal) if ok else [None] * 3,
        peak_tracking_error_px=float(np.nanmax(np.linalg.norm(y - yd, axis=1))) if ok else None,
        diverged=stop is not None,
        sim_time_s=sim,
        wall_time_s=wall,
        sim_per_wall=sim / wall if wall > 0 else None,
        **extra,
    )
    if stop is not None:
        summary["message"] = f"stopped safely: {stop}"
    return to_builtin(summary)
