"""One robot driven through its waypoints on the servo loop: :func:`servo_waypoints` (the
pipeline's step 4, used by the pipeline and co-design), on the plant :func:`servo_plant` describes."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..control.servo_spec import ServoSpec
from ..model.transforms import rpy_to_matrix
from ..servo.goals import Goal, GoalResult, GoalSchedule
from ..servo.loop import StopRules
from ..servo.observers import VideoObserver
from ..servo.plant import Plant, ServoRun, build_loop
from ..util.checks import choice
from ..util.progress import advance, tqdm
from ..vision.sensors import MEASUREMENTS
from .setup import TOLERANCE_PX, TOLERANCE_RAD, RobotSetup

__all__ = ["servo_plant", "servo_waypoints", "MASK_AFTER_S"]

#: A feature of a pose task's law not seen for longer than this is left out of its output
#: (:class:`~mjmanip.control.sampled.SampledServo` ``mask_lost_after``): 0, at the first frame that
#: misses it — a held, stale coordinate fed to the law while the robot moves drove it off (the
#: FANUC's first step diverged in 0.4 s with 0.1 s of grace).
MASK_AFTER_S = 0.0


def servo_plant(setup: RobotSetup, *, measurement: str = "rendered", sampling: str = "multirate",
                stops: StopRules = StopRules(), log_every: int = 10) -> Plant:
    """``setup``'s robot as a :class:`~mjmanip.servo.plant.Plant` at waypoint 1: its scene, cameras and
    marker(s), and its law on its own kinematic model — for a pose task the law on the three markers'
    stacked features (:func:`~mjmanip.control.laws.marker_law`, features lost for :data:`MASK_AFTER_S`
    left out), else the thesis law for 3 joints and :class:`~mjmanip.control.laws.NullSpaceLaw` (its
    joint hold ``k_null``, ``d_null``) for more."""
    choice(measurement, "measurement", MEASUREMENTS, where="servo_plant")
    if setup.refused is not None or setup.Q is None:
        raise ValueError(f"servo_plant: {setup.name} was refused: {setup.refused}")
    marker_law = setup.markers is not None and setup.markers.k > 1
    spec = ServoSpec(setup.robot_m, setup.gains, sampling,
                     null_space=(setup.k_null, setup.d_null) if setup.robot_m.n > 3 and not marker_law else None,
                     markers=setup.markers if marker_law else None,
                     camera_rotations=tuple(c.rotation for c in setup.rig) if marker_law else None,
                     features=setup.features if marker_law else None, relative_weight=setup.relative_weight,
                     mask_lost_after=MASK_AFTER_S if marker_law else None)
    names = tuple(setup.markers.names) if setup.markers is not None else ("ee_marker",)
    return Plant(setup.xml, setup.rig, tuple(setup.Q[0]), spec, markers=names, features=setup.features,
                 measurement=measurement, stops=stops, latency_steps=1, log_every=log_every)


def servo_waypoints(setup: RobotSetup, *, measurement: str = "rendered", sampling: str = "multirate",
                    time_limit_s: float = 10.0, tolerance_px: float = TOLERANCE_PX, tolerance_rad: float = TOLERANCE_RAD,
                    hold_s: float = 0.2, video: str | Path | None = None, video_fps: float = 5.0,
                    max_lost_s: float = 0.5, max_saturated_s: float = 1.0, error_bound_px: float | None = None,
                    log_every: int = 10, progress: tqdm | None = None) -> ServoRun:
    """Drive ``setup``'s robot from waypoint 1 through the others with its law (:func:`servo_plant`)
    on the servo loop; never raises for a bad run: it stops (controls zeroed) and says why in
    ``summary["stop_reason"]`` (:class:`~mjmanip.servo.loop.StopRules`: the marker lost for
    ``max_lost_s``, an actuator saturated for ``max_saturated_s``, the image error past
    ``error_bound_px`` — default 1.5 × the largest step + 100 px: a pose task's image steps are
    small while re-orienting the tool moves the marker by tens of pixels —, anything non-finite).
    ``measurement``: ``"rendered"`` (segmented frames) or ``"closed-form"`` (the projection of the
    marker centres; :data:`mjmanip.vision.sensors.MEASUREMENTS`)."""
    stops = StopRules(max_lost_s=max_lost_s, max_saturated_s=max_saturated_s, error_bound_px=error_bound_px,
                      bound_margin_px=100.0)
    plant = servo_plant(setup, measurement=measurement, sampling=sampling, stops=stops, log_every=log_every)
    redundant = setup.robot_m.n > 3 and setup.markers is None
    goals = [Goal(np.asarray(setup.goals_px[i], float), point=setup.waypoints[i, :3],
                  rotation=rpy_to_matrix(setup.waypoints[i, 3:]) if setup.orientation else None,
                  law_kwargs={"q_ref": setup.Q[i]} if redundant else {}) for i in range(1, len(setup.goals_px))]
    stacked = setup.features.style == "stacked"
    schedule = GoalSchedule(goals, start=setup.goals_px[0], tolerance_px=tolerance_px, hold_s=hold_s,
                            time_limit_s=time_limit_s, tolerance_rad=tolerance_rad,
                            groups=setup.features.groups if stacked else None)
    writer = None
    if video is not None and measurement == "rendered":
        from ..vision.video import SideBySideVideo

        writer = SideBySideVideo(video, fps=video_fps, labels=["camera one", "camera two"])

    def on_goal(loop, res: GoalResult) -> None:
        if progress is not None:
            advance(progress, progress.n, note=f"waypoint {res.index} {'reached' if res.reached else 'timed out'}")

    loop = build_loop(plant, schedule, observers=[VideoObserver(writer, video_fps)] if writer is not None else [],
                      progress=None if progress is None else (lambda t: advance(progress, t)), on_goal=on_goal)
    servo, sensor = loop.servo, loop.sensor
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
        "measurement": measurement, "sampling": sampling, "tolerance_px": tolerance_px, "hold_s": hold_s,
        "tolerance_rad": tolerance_rad if setup.orientation else None, "time_limit_s": time_limit_s,
        "waypoints_reached": int(sum(r.reached for r in results)), "goals": P - 1,
        "all_reached": res.stop_reason is None and len(results) == P - 1 and all(r.reached for r in results),
        # mean over the waypoints after the first; a waypoint not reached counts the time it was given
        "time_per_waypoint_s": float(np.mean([r.time_s for r in results])) if results else None,
        "stop_reason": res.stop_reason, "sim_time_s": res.sim_time_s, "wall_time_s": res.wall_time_s,
        "frames": res.frames, "controller_updates": res.updates,
        "renders": getattr(sensor, "renders", None), "roi_fallbacks": getattr(sensor, "fallbacks", None),
        "video": str(video) if writer is not None else None,
        "video_frames": writer.frames_written if writer is not None else None,
    }
    if servo.predictor is not None and servo.predictor.M is not None:
        summary["image_jacobian_estimate_px_per_m"] = servo.predictor.M.round(1).tolist()
    if stacked:
        summary["features"] = {"markers": setup.markers.describe(), "m": setup.features.m,
                               "tolerance": f"each marker's image point in each camera within {tolerance_px:g} px"}
        summary["masked_s"] = getattr(servo, "masked_time", 0.0)
        summary["mask_events"] = [{"t": t, "left_out": sensor.features.describe(idx, list(setup.markers.colour_names))
                                   if idx else "none", "pose_determined": ok} for t, idx, ok in getattr(servo, "events", [])]
        ori = [r.orientation_error_rad for r in results if r.orientation_error_rad is not None]
        summary["max_orientation_error_deg"] = float(np.degrees(max(ori))) if ori else None
        summary["max_feature_error_px"] = max((r.feature_error_px for r in results), default=None)
    return ServoRun(summary, log, results)
