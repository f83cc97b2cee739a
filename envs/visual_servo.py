"""``mjmanip/VisualServo-v0``: servo a robot's end-effector marker to an image-space goal seen by
two fixed cameras, with motor voltages (the set-up of the vision thesis [V ch. 4]), on the one
servo loop (:func:`mjmanip.servo.plant.build_loop`). Spaces, reward and episode end:
:class:`VisualServoEnv`.
"""
from __future__ import annotations

import math
import os
import weakref
from collections import deque
from dataclasses import replace

import gymnasium as gym
import mujoco
import numpy as np

from mjmanip.control.frames import LatestFrame
from mjmanip.model import robots
from mjmanip.model.dh import DHRobot
from mjmanip.servo.loop import ExternalControl, Goal, GoalSchedule, ServoLoop, StopRules
from mjmanip.servo.plant import Plant, build_loop
from mjmanip.util.checks import choice, number
from mjmanip.vision.cameras import CameraRig, write_pose
from mjmanip.vision.channel import FrameChannel
from mjmanip.vision.features import image_point
from mjmanip.vision.sensors import MEASUREMENTS, RigSensor
from mjmanip.vision.thesis_model import thesis_placement

from .actuation import (DEFAULT_MAX_DELTA_Q, DEFAULT_MAX_JOINT_SPEED, DEFAULT_SERVO_HZ, JointServo,
                        check_action_mode)
from .base import MjManipEnv, action_box, joint_bounds, wrap_hinges, wrapped_joints

__all__ = ["VisualServoEnv", "PRESETS", "NoGoalInView"]

#: The thesis' experiments [V §4]: start at home, goal (1850, 100, 200) px, camera one rolled.
PRESETS = {
    "test-one": {"goal": (1850.0, 100.0, 200.0), "theta1": 0.0},
    "test-two": {"goal": (1850.0, 100.0, 200.0), "theta1": math.radians(22.5)},
}
_OBS_MODES = ("state", "pixels", "both")
REWARD_MODES = ("pixels", "normalized", "precision")
# "human" is offered only where a window can open (so env checkers don't try it headless)
_HAS_DISPLAY = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class NoGoalInView(RuntimeError):
    """No configuration near home puts the marker inside both images (and, rendering, unoccluded):
    the cameras do not see the workspace, so there is no goal to servo to."""


class VisualServoEnv(MjManipEnv):
    """Image-space servoing with two fixed cameras.

    Timing: the environment steps every ``control_period`` (the thesis' 0.05 s), the physics at the
    model's timestep; camera frames arrive every ``1 / camera_fps`` s (the thesis' 22 frames/s),
    on their own clock. Both run on the servo loop (:class:`mjmanip.servo.loop.ServoLoop`, the agent's
    action held by an :class:`~mjmanip.servo.loop.ExternalControl`): one ``step`` advances it one
    control period, the physics in one ``mj_step(nstep)`` call between frames. The image coordinates
    in the observation change only when a frame arrives, and ``frame_age`` says how old the latest
    frame is.

    Observation (Dict; the keys are fixed):

    * ``image_coords`` — (y1, y2, y3, y'1) px of the latest frame: camera one's column and row, camera
      two's row and column [V 2.49] (continuous image coordinates, :mod:`mjmanip.vision.cameras`). Where a
      camera does not see the marker its two values are held from its last sighting and its
      ``visible`` flag is 0: a held value is never presented as fresh;
    * ``visible`` — one flag per camera for the latest frame;
    * ``qpos`` — joint positions (the encoders);
    * ``goal`` — y_f = (y1, y2, y3) px;
    * ``frame_age`` — seconds since the latest frame was taken;
    * ``pixels_<camera>`` (``obs_mode="pixels"`` or ``"both"``) — one image per camera, named after
      it (``pixels_cam1``, ``pixels_cam2`` for the thesis rig), (H, W, 3) uint8 each, at
      ``image_width`` px wide (height by the cameras' aspect ratio): what an image policy takes as it
      is (Stable-Baselines3's ``MultiInputPolicy`` runs its CNN on each).

    Every Box is bounded (an image coordinate or goal by its image, ``qpos`` by the joint limits ±
    0.25 — an unlimited hinge observed wrapped into [−π, π) —, ``frame_age`` by the time limit). ``env.unwrapped.calibration()`` gives each camera's K, R,
    t in OpenCV's convention (:mod:`mjmanip.vision.calibration`) for a calibrated baseline.

    Action (float32): the motor voltages within the actuators' ``ctrlrange`` (±70 V for the CRS
    A465), or in [−1, 1] with ``normalize_action=True``. Reward: −‖y − y_f‖ (px, the latest frame, the three
    thesis coordinates) when both cameras see the marker in it; while a camera does not (before the
    first sighting too) a fixed penalty, −``lost_penalty_px`` (default: the image diagonal of camera
    one, larger than any image error); the step that ends an episode for a lost marker pays that
    penalty for every step left to the time limit too, so that losing the marker on purpose never
    beats keeping it in view — ``info["reward_kind"]`` says which (``"pixel_error"``,
    ``"marker_lost_penalty"``, ``"marker_lost_terminal"``); held coordinates never make a reward.
    With ``reward_mode="normalized"`` (the default of the set-point action modes) the same rule
    in units of D = √(W1² + H1² + H2²), the largest possible ‖y − y_f‖ (the diagonal of the box the
    three coordinates live in): −‖y − y_f‖ / D ∈ [−1, 0] while both cameras see the marker, −1
    (the worst per-step reward) while one does not, + ``success_bonus`` (≥ 0) on the step that
    reaches the goal; the step that ends the episode for a lost marker pays −(1 + k), k the steps
    left to the time limit. Losing the marker never pays: every continuation of those k steps
    earns at least −1 a step, so its return is ≥ −(1 + k); and every reward lies in [−(1 + N),
    ``success_bonus``] (N = time_limit / control_period, the episode length in steps).
    ``reward_mode="precision"``: the same rule with −ln(1 + ‖y − y_f‖/σ) / ln(1 + D/σ) ∈ [−1, 0]
    while both cameras see the marker (σ = ``precision_px``, default ``goal_tolerance_px``): halving
    the error pays as much at 10 px as at 1000 px, where −‖y − y_f‖/D pays 0.002 between 10 and
    5 px (the log-distance cost of guided policy search, Levine et al. 2016); the same bounds.
    ``action_mode``: ``"voltage"`` (the default, as above), ``"joint_velocity"`` or ``"delta_q"``
    — set-points in [−1, 1] tracked by the robot's servo amplifier at the physics rate
    (:mod:`mjmanip.envs.actuation`; ``max_joint_speed`` rad/s, ``max_delta_q`` rad per step,
    ``servo_hz``); ``info["voltage"]`` is then the last physics step's motor voltages.
    ``terminated`` when the goal is held within ``goal_tolerance_px`` for ``hold_time``
    s (``info["termination"] = "goal_reached"``; the loop's :class:`~mjmanip.servo.loop.GoalSchedule`
    rule) or a camera has not seen the marker for longer than ``lost_timeout`` s (``"marker_lost"``;
    its :class:`~mjmanip.servo.loop.StopRules` rule); ``truncated`` after ``time_limit`` simulated seconds
    (in seconds, so it does not depend on the control period).

    Parameters
    ----------
    robot : a :class:`~mjmanip.DHRobot`, a predefined robot's name or a robot file
        (:func:`mjmanip.model.robots.resolve`); default the CRS A465, thesis variant (the plant
        the thesis' controller was tuned on).
    rig : the :class:`~mjmanip.vision.cameras.CameraRig` (two cameras: front, overhead). Default: the
        thesis rig for the CRS A465, else the thesis' placement rule for ``robot`` at its home.
    measurement : ``"rendered"`` (render and segment each frame; region-of-interest rendering
        keeps it fast) or ``"closed-form"`` (the closed-form projection of the marker centre; the
        marker is visible when its whole disc lies inside an image with a pixel to spare —
        :func:`mjmanip.vision.features.marker_in_frame`, the rule the rendered segmentation agrees
        with — and occlusion is not modelled).
    control_period, camera_fps : environment step and camera frame rate.
    lost_penalty_px : the reward while a camera does not see the marker is −this (default: the
        diagonal of camera one's image, px).
    obs_mode, image_width : add the camera images to the observation.
    time_limit : episode length, simulated s.
    pixel_noise_px, drop_prob, latency_frames : what stands between the cameras and the agent
        (:class:`mjmanip.vision.channel.FrameChannel`): Gaussian noise σ on each seen coordinate (clipped
        to the image), frames lost with this probability, frames delivered this many frames late.
        The observation goes through it; the lost-marker stop judges the cameras themselves.
    terminate_on_goal : end the episode when the goal is held (the benchmark judges success on
        the true image point itself and sets this False).
    render_mode : ``"rgb_array"`` (both views side by side with overlays) or ``"human"``.
    action_mode : ``"voltage"`` (default), ``"joint_velocity"`` or ``"delta_q"`` (set-points in
        [−1, 1] for the servo amplifier, :mod:`mjmanip.envs.actuation`; ``normalize_action`` is then moot).
    reward_mode : ``"pixels"``, ``"normalized"`` or ``"precision"``; default ``"pixels"`` for voltages,
        else ``"normalized"``.
    success_bonus : added to the normalized or precision reward on the step that reaches the goal (≥ 0).
    precision_px : σ of ``reward_mode="precision"``, px (> 0; default ``goal_tolerance_px``).
    max_joint_speed, max_delta_q, servo_hz : the set-point modes' scales (rad/s; rad per step) and
        the inner loop's natural frequency (Hz).
    goal_spread : the widest goal draw, in (0, 1]: goals are the marker of q_home + s·u/2, u uniform
        in [q_lo − q_home, q_hi − q_home], s = goal_spread · min(1, 0.2 + failed draws / 200); 1 (the
        default) as always; smaller draws goals nearer home (a curriculum: :meth:`set_goal_spread`).
    """

    metadata = {"render_modes": ["rgb_array"] + (["human"] if _HAS_DISPLAY else []), "render_fps": 20}

    def __init__(
        self,
        robot: str | DHRobot | None = None,
        *,
        rig: CameraRig | None = None,
        measurement: str = "rendered",
        roi: bool = True,
        control_period: float = 0.05,
        camera_fps: float = 22.0,
        obs_mode: str = "state",
        image_width: int = 128,
        normalize_action: bool = False,
        goal_tolerance_px: float = 5.0,
        hold_time: float = 0.5,
        lost_timeout: float = 1.0,
        goal_margin_px: float = 60.0,
        time_limit: float = 30.0,
        render_mode: str | None = None,
        render_scale: float = 0.25,
        lost_penalty_px: float | None = None,
        pixel_noise_px: float = 0.0,
        drop_prob: float = 0.0,
        latency_frames: int = 0,
        terminate_on_goal: bool = True,
        action_mode: str = "voltage",
        reward_mode: str | None = None,
        success_bonus: float = 1.0,
        max_joint_speed: float | np.ndarray = DEFAULT_MAX_JOINT_SPEED,
        max_delta_q: float | np.ndarray = DEFAULT_MAX_DELTA_Q,
        servo_hz: float = DEFAULT_SERVO_HZ,
        goal_spread: float = 1.0,
        precision_px: float | None = None,
    ) -> None:
        self._check_arguments(measurement=measurement, obs_mode=obs_mode, render_mode=render_mode,
                              control_period=control_period, camera_fps=camera_fps,
                              goal_tolerance_px=goal_tolerance_px, hold_time=hold_time, lost_timeout=lost_timeout,
                              time_limit=time_limit, image_width=image_width)
        self.robot = robots.resolve("crs_a465" if robot is None else robot)
        if rig is None:
            rig = (CameraRig.thesis() if self.robot.name == "crs_a465"
                   else thesis_placement(self.robot, self.robot.qhome))
        if len(rig) != 2:
            raise ValueError(f"rig must have 2 cameras (front, overhead), got {len(rig)}")
        self.rig = rig
        self.action_mode = check_action_mode(action_mode)
        self.reward_mode = choice("pixels" if reward_mode is None and action_mode == "voltage" else
                                  reward_mode or "normalized", "reward_mode", REWARD_MODES)
        self.success_bonus = number(success_bonus, "success_bonus", nonneg=True)
        self.precision_px = float(goal_tolerance_px if precision_px is None else
                                  number(precision_px, "precision_px", positive=True, what="a positive error in px"))
        self.set_goal_spread(goal_spread)
        xml = rig.to_mjcf(self.robot)
        model = mujoco.MjModel.from_xml_string(xml)
        steps = control_period / model.opt.timestep
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(f"control_period must be a multiple of the physics timestep "
                             f"{model.opt.timestep} s, got {control_period}")
        super().__init__(model, frame_skip=int(round(steps)))
        self.measurement = measurement
        self.roi = bool(roi)
        self.frame_period = 1.0 / float(camera_fps)
        self.obs_mode, self.render_mode, self.render_scale = obs_mode, render_mode, float(render_scale)
        self.goal_tolerance_px, self.hold_time, self.lost_timeout = goal_tolerance_px, hold_time, lost_timeout
        self.goal_margin_px = float(goal_margin_px)
        self.time_limit = float(time_limit)
        self.lost_penalty_px = (math.hypot(*rig[0].resolution) if lost_penalty_px is None
                                else number(lost_penalty_px, "lost_penalty_px", nonneg=True))
        self.normalize_action = bool(normalize_action)
        self.terminate_on_goal = bool(terminate_on_goal)
        self._channel = FrameChannel(pixel_noise_px=pixel_noise_px, drop_prob=drop_prob, latency_frames=latency_frames)
        self._image_size = np.array([c.resolution for c in rig], float)  # (W, H) per camera; a roll keeps it
        self.goal_point: np.ndarray | None = None
        self._marker = model.geom("ee_marker").id
        self._wrap_idx = np.flatnonzero(wrapped_joints(self.robot))
        self._cam_ids = [model.camera(c.name).id for c in rig]
        self._theta1_default = rig[0].roll
        self._scratch = mujoco.MjData(model)
        self._sensor = RigSensor(model, rig) if measurement == "rendered" or render_mode else None
        self._amp = None
        if self.action_mode != "voltage":
            if not model.actuator_ctrllimited.all():
                raise ValueError("VisualServo needs voltage (or torque) limits on every actuator: give each Link a ctrlrange")
            self._amp = JointServo(model, self.robot.qhome, self.robot.qlim, model.actuator_ctrlrange[:, 0],
                                   model.actuator_ctrlrange[:, 1], mode=self.action_mode,
                                   max_joint_speed=max_joint_speed, max_delta_q=max_delta_q, servo_hz=servo_hz)
        self._control = ExternalControl(model.nu, self.frame_period, float(model.opt.timestep), inner=self._amp)
        # the agent's plant: its scene and cameras, measured as asked, seen at once (latency 0); the
        # frame channel acts on the observation (_on_frame), the loop's frames are the cameras'
        self.plant = Plant(xml, rig, tuple(self.robot.qhome), None, measurement=measurement,
                           roi="projection" if self.roi else "none", latency_steps=0, log_every=0,
                           stops=StopRules(max_lost_s=self.lost_timeout, max_saturated_s=None))
        self._make_loop()
        self._make_spaces(model, obs_mode, int(image_width))
        self._t_end = self.time_limit - 0.5 * float(model.opt.timestep)
        self._step_s = self.dt
        self._no_episode_yet()

    def _no_episode_yet(self) -> None:
        """The episode's state before the first reset."""
        self.goal = np.zeros(3)
        self._err = 0.0
        # the observed frame's coordinates (y1, y2, y3, y'1), each held from its camera's last sighting
        self._seen = LatestFrame(4)
        self._seen.reset([0.0] * 4)
        self._vis = [False, False]
        self._g = [0.0, 0.0, 0.0]
        self._both = False
        self._measurements: list = [None, None]
        self._trail = [deque(maxlen=300), deque(maxlen=300)]  # the video overlay's last sightings

    @classmethod
    def _check_arguments(cls, *, measurement, obs_mode, render_mode, control_period, camera_fps, goal_tolerance_px,
                         hold_time, lost_timeout, time_limit, image_width) -> None:
        """The constructor's choices and positive numbers, each refused with its name."""
        choice(measurement, "measurement", MEASUREMENTS)
        choice(obs_mode, "obs_mode", _OBS_MODES)
        if render_mode == "human" and not _HAS_DISPLAY:
            raise ValueError("render_mode='human' needs a display (DISPLAY is not set); use 'rgb_array'")
        if render_mode is not None and render_mode not in cls.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {cls.metadata['render_modes']}, got {render_mode!r}")
        for name, value in (("control_period", control_period), ("camera_fps", camera_fps),
                            ("goal_tolerance_px", goal_tolerance_px), ("hold_time", hold_time),
                            ("lost_timeout", lost_timeout), ("time_limit", time_limit)):
            number(value, name, positive=True)
        number(image_width, "image_width", whole=True, minimum=8, what="an integer >= 8 px")

    def _make_spaces(self, model: mujoco.MjModel, obs_mode: str, image_width: int) -> None:
        """The action space (the actuators' control ranges) and the observation space (the class
        docstring), with the renderers of the pixel observations."""
        rig = self.rig
        self._pixel_renderers: list[mujoco.Renderer] = []
        if obs_mode != "state":
            W, H = rig[0].resolution
            h = max(8, int(round(image_width * H / W)))
            self._pixel_renderers = [mujoco.Renderer(model, h, image_width) for _ in rig]
        lo, hi = model.actuator_ctrlrange[:, 0].copy(), model.actuator_ctrlrange[:, 1].copy()
        if not model.actuator_ctrllimited.all():
            raise ValueError("VisualServo needs voltage (or torque) limits on every actuator: give each Link a ctrlrange")
        self._ctrl_lo, self._ctrl_hi = lo, hi
        self.action_space = action_box(lo, hi, self.normalize_action or self._amp is not None)
        (W1, H1), (W2, H2) = rig[0].resolution, rig[1].resolution
        self._diag = math.sqrt(W1 * W1 + H1 * H1 + H2 * H2)  # the largest ‖y − y_f‖ (normalized rewards)
        self._log_diag = math.log1p(self._diag / self.precision_px)  # the precision reward's −1
        qlo, qhi = joint_bounds(self.robot)
        # a coordinate is only ever taken from a frame that sees the marker inside the image
        spaces = {
            "image_coords": gym.spaces.Box(np.zeros(4), np.array([W1, H1, H2, W2], float), dtype=np.float64),
            "visible": gym.spaces.MultiBinary(2),
            "qpos": gym.spaces.Box(qlo, qhi, dtype=np.float64),
            "goal": gym.spaces.Box(np.zeros(3), np.array([W1, H1, H2], float), dtype=np.float64),
            "frame_age": gym.spaces.Box(0.0, self.time_limit, shape=(1,), dtype=np.float64),
        }
        for r, cam in zip(self._pixel_renderers, rig):
            spaces[f"pixels_{cam.name}"] = gym.spaces.Box(0, 255, shape=(r.height, r.width, 3), dtype=np.uint8)
        self.observation_space = gym.spaces.Dict(spaces)
        self._q_lo, self._q_hi = spaces["qpos"].low, spaces["qpos"].high
        self._q_lo_list, self._q_hi_list = self._q_lo.tolist(), self._q_hi.tolist()
        # the "visible" observation per (camera one, camera two) flag, copied per step
        self._vis_obs = [[np.array([a, b], dtype=np.int8) for b in (0, 1)] for a in (0, 1)]

    # -- the loop -----------------------------------------------------------------------------------
    def _make_loop(self) -> None:
        """The servo loop of :attr:`plant` on the compiled model (its sensor rendered with ROI
        windows placed by the closed-form projection, or the projection itself) with the agent's
        held action."""
        env = weakref.ref(self)  # no env ↔ loop reference cycle: the env is freed as soon as it is dropped

        def on_frame(loop: ServoLoop, y: np.ndarray, visible: np.ndarray) -> None:
            e = env()
            if e is not None:
                e._on_frame(loop, y, visible)

        self.loop = build_loop(self.plant, None, model=self.model, data=self.data, servo=self._control,
                               rig_sensor=self._sensor, on_frame=on_frame, rendering=self._sensor is not None)
        self.goals = GoalSchedule([Goal(np.zeros(3))], tolerance_px=self.goal_tolerance_px, hold_s=self.hold_time,
                                  advance=False)

    def _on_frame(self, loop: ServoLoop, y: np.ndarray, visible: np.ndarray) -> None:
        sensor = loop.sensor
        fp = getattr(sensor, "frame_points", None)  # the closed-form sensor's Python values: no arrays
        if fp is not None and not self._channel.active:
            (u1, v1), (u2, v2), a, b = fp
        else:
            uv, seen = sensor.frame_uv, sensor.frame_visible
            if self._channel.active:
                uv, seen = self._channel(uv, seen)
                uv = np.clip(uv, 0.0, self._image_size)  # noise never moves a coordinate off its image
            (u1, v1), (u2, v2) = uv.tolist()
            a, b = seen.tolist()
        self._seen.update(self.data.time, (u1, v1, v2, u2), (a, a, b, b))  # y = (u1, v1, v2), y'1 = u2
        if self.render_mode is not None:  # the overlay's trails: only a rendering env draws them
            for k, (seen_k, uv_k) in enumerate(((a, (u1, v1)), (b, (u2, v2)))):
                if seen_k:
                    self._trail[k].append(np.array(uv_k))
        self._vis = [a, b]
        self._both = a and b
        self._err = self._error()  # the image error changes only with a frame
        self._measurements = sensor.last if sensor.last is not None else [None, None]

    def set_goal_spread(self, spread: float) -> None:
        """The widest goal draw from the next reset on, in (0, 1] (:attr:`goal_spread`): a goal
        curriculum widens it during training (e.g. ``VecEnv.env_method("set_goal_spread", s)``)."""
        s = number(spread, "goal_spread", positive=True)
        if s > 1.0:
            raise ValueError(f"goal_spread must be in (0, 1], got {spread!r}")
        self.goal_spread = float(s)

    @property
    def servo_amplifier(self):
        """The set-point modes' inner loop (:class:`mjmanip.envs.actuation.JointServo`), or None."""
        return self._amp

    def marker_position(self) -> np.ndarray:
        """World position of the end-effector marker now (m)."""
        return self.data.geom_xpos[self._marker].copy()

    def true_image_point(self) -> np.ndarray:
        """y = (y1, y2, y3) of the marker now, through the true cameras' closed-form projection
        (what the benchmark judges success by, whatever the channel did to the frames)."""
        return image_point(self._marker_uv(self.data))

    def _positions(self, data: mujoco.MjData) -> None:
        """Body, geom, camera and light poses of ``data.qpos`` (all a render needs)."""
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)

    def _marker_uv(self, data: mujoco.MjData) -> np.ndarray:
        """Closed-form projection of the marker centre into both cameras, (2, 2)."""
        return self.rig.project(data.geom_xpos[self._marker])

    def _in_view(self, uv: np.ndarray, margin: float) -> np.ndarray:
        return np.array([cam.in_image(p, margin=margin) for cam, p in zip(self.rig, uv)], dtype=bool)

    # -- template hooks ----------------------------------------------------------------------------
    def _reset_task(self, options: dict) -> None:
        unknown = set(options) - {"qpos", "goal", "preset", "theta1"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: 'qpos', 'goal', 'preset', 'theta1'")
        preset = options.get("preset")
        if preset is not None and preset not in PRESETS:
            raise ValueError(f"options['preset'] must be one of {list(PRESETS)}, got {preset!r}")
        theta1 = PRESETS[preset]["theta1"] if preset else self._theta1_default
        if "theta1" in options:
            theta1 = number(options["theta1"], "options['theta1']", what="camera one's roll in rad, finite")
        if theta1 != self.rig[0].roll:  # roll camera one in the compiled model (no recompilation)
            self.rig = CameraRig([self.rig[0].replace(roll=theta1), self.rig[1]])
            self.plant = replace(self.plant, rig=self.rig, xml=self.rig.to_mjcf(self.robot))
            write_pose(self.model, self.rig[0], self._cam_ids[0])
            if self._sensor is not None:
                self._sensor.rig = self.rig
                self._sensor.sensors[0].camera = self.rig[0]
            self._make_loop()
        if "qpos" in options:
            q = np.asarray(options["qpos"], dtype=float)
            lim = self.robot.qlim
            if q.shape != (self.robot.n,) or not np.all(np.isfinite(q)):
                raise ValueError(f"options['qpos'] must be {self.robot.n} finite joint positions, got {options['qpos']!r}")
            if np.any(q < lim[:, 0]) or np.any(q > lim[:, 1]):
                raise ValueError(f"options['qpos'] {q.tolist()} is outside the joint limits {lim.tolist()}")
            self.data.qpos[:] = q
        goal = options.get("goal", PRESETS[preset]["goal"] if preset else None)
        if goal is not None:
            g = np.asarray(goal, dtype=float)
            if g.shape != (3,) or not np.all(np.isfinite(g)):
                raise ValueError(f"options['goal'] must be (y1, y2, y3) in pixels, 3 finite values, got {goal!r}")
            box = self.observation_space["goal"]
            if np.any(g < box.low) or np.any(g > box.high):
                raise ValueError(f"options['goal'] {g.tolist()} must lie inside the images: 0 <= y1 <= {box.high[0]:g}, "
                                 f"0 <= y2 <= {box.high[1]:g}, 0 <= y3 <= {box.high[2]:g} px")
            self.goal = g.copy()
            self.goal_point = None
        else:
            self.goal = self._sample_goal()
        self.goals.goals[0] = Goal(self.goal.copy())
        self._g = self.goal.tolist()
        self._seen.reset([math.nan] * 4, float(self.data.time))  # never seen yet: 0, not NaN
        self._trail = [deque(maxlen=300), deque(maxlen=300)]
        self._measurements = [None, None]
        self._control.set_action(np.zeros(self.model.nu))
        if self._amp is not None:
            self._amp.reset(self.data.qpos)
        if self._channel.active:  # drawn after the goal: a seed gives the same goal with or without a channel
            self._channel.reset(self.np_random)
        self.loop.start()  # the first frame, at the reset time
        self.goals.begin(float(self.data.time))
        self._err = self._error()

    def _sample_goal(self) -> np.ndarray:
        """y_f of a random configuration whose marker is inside both images (with a margin)
        and — when rendering — seen unoccluded by both cameras."""
        lim = self.robot.qlim
        lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
        hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
        home = self.robot.qhome
        d = self._scratch
        for attempt in range(1000):
            spread = self.goal_spread * min(1.0, 0.2 + attempt / 200)  # start near home, widen if nothing fits
            q = np.clip(home + spread * self.np_random.uniform(lo - home, hi - home) * 0.5, lo, hi)
            d.qpos[:] = q
            self._positions(d)
            uv = self._marker_uv(d)
            if not self._in_view(uv, self.goal_margin_px).all():
                continue
            if self.measurement == "rendered" and not all(m.visible for m in self._sensor.segment(d, list(uv))):
                continue
            self.goal_point = d.geom_xpos[self._marker].copy()
            return image_point(uv)
        raise NoGoalInView("could not sample a goal visible in both cameras in 1000 attempts; check the rig")

    def _apply_action(self, action: np.ndarray) -> None:
        if self._amp is not None:
            self._amp.set_action(action)
            return
        if self.normalize_action:
            action = self._ctrl_lo + (np.clip(action, -1, 1) + 1) * 0.5 * (self._ctrl_hi - self._ctrl_lo)
        self._control.set_action(action)

    def _simulate(self) -> None:
        """One control period on the servo loop (frames on their clock, physics between them)."""
        self.loop.advance(self.data.time + self._step_s)

    def _truncated(self) -> bool:
        return self.data.time >= self._t_end

    def step(self, action):  # the base template, with truncation only where the episode did not end
        self._apply_action(self._check_action(action))
        self._simulate()
        obs = self._observe()
        reward, terminated, info = self._evaluate()
        return obs, reward, terminated, self._truncated() and not terminated, info

    def _observe(self) -> dict:
        d = self.data
        if self._wrap_idx.size:  # as observed_qpos: unlimited hinges wrapped, held within the bounds
            q = d.qpos.copy()
            wrap_hinges(q, self._wrap_idx)
            q = np.minimum(np.maximum(q, self._q_lo, out=q), self._q_hi, out=q)
        else:  # a few joints: Python comparisons cost less than two ufunc calls (NaN stays NaN either way)
            q = np.array([lo if v < lo else hi if v > hi else v
                          for v, lo, hi in zip(d.qpos.tolist(), self._q_lo_list, self._q_hi_list)])
        age = d.time - self.loop.frame_time
        obs = {
            "image_coords": self._seen.held,
            "visible": self._vis_obs[self._vis[0]][self._vis[1]].copy(),
            "qpos": q,
            "goal": self.goal.copy(),
            "frame_age": np.array((0.0 if age < 0.0 else self.time_limit if age > self.time_limit else age,)),
        }
        if self._pixel_renderers:
            mujoco.mj_camlight(self.model, self.data)  # the step refreshed positions only
        for r, cam in zip(self._pixel_renderers, self.rig):
            r.update_scene(self.data, camera=cam.name)
            obs[f"pixels_{cam.name}"] = r.render().copy()
        return obs

    def calibration(self) -> dict:
        """Each camera's calibration in OpenCV's convention, by camera name — K, world → camera R
        and t, resolution (:class:`mjmanip.vision.calibration.CameraCalibration`) — of the rig as it
        is now (a preset's or an option's ``theta1`` rolls camera one at reset)."""
        return self.rig.calibration()

    def _error(self) -> float:
        """‖y − y_f‖ of the latest frame's coordinates, px."""
        (y1, y2, y3, _), (g1, g2, g3) = self._seen.values, self._g
        return math.sqrt((y1 - g1) ** 2 + (y2 - g2) ** 2 + (y3 - g3) ** 2)

    def _evaluate(self) -> tuple[float, bool, dict]:
        err = self._err
        t = self.data.time
        both = self._both
        event = self.goals.update(t, self.loop.frame_time, self._seen.values[:3], both, error=err)
        termination = None
        if event == "reached" and self.terminate_on_goal:
            termination = "goal_reached"
        elif self.loop.stops.lost(self._control.lost_time):
            termination = "marker_lost"
        lost = self.lost_penalty_px if self.reward_mode == "pixels" else 1.0
        if self.reward_mode == "pixels":
            reward, kind = (-err, "pixel_error") if both else (-lost, "marker_lost_penalty")
        else:
            if not both:
                reward, kind = -1.0, "marker_lost_penalty"
            elif self.reward_mode == "normalized":
                reward, kind = -err / self._diag, "pixel_error"
            else:  # "precision": ln(1 + e/σ) ≤ ln(1 + D/σ), since e ≤ D
                reward, kind = -math.log1p(err / self.precision_px) / self._log_diag, "pixel_error"
            if termination == "goal_reached":
                reward += self.success_bonus
        if termination == "marker_lost":  # as if lost for every step left: ending early never pays
            left = max(0, int(round((self.time_limit - t) / self.dt)))
            reward, kind = -lost * (1 + left), "marker_lost_terminal"
        info = {
            "pixel_error": err,
            "reward_kind": kind,
            "visible": both,
            "frame_age": t - self.loop.frame_time,
            "voltage": self.data.ctrl.copy(),
            "termination": termination,
            "is_success": termination == "goal_reached",
        }
        return reward, termination is not None, info

    def _reset_info(self) -> dict:
        return {"pixel_error": self._error(), "visible": bool(all(self._vis)), "termination": None}

    # -- rendering and lifetime ------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from mjmanip.vision.video import compose

        mujoco.mj_camlight(self.model, self.data)  # the step refreshed positions only
        frames = self._sensor.render(self.data)
        desired = [self.goal[:2], (self._seen.values[3], self.goal[2])]
        img = compose(frames, scale=self.render_scale, measurements=self._measurements if self.measurement == "rendered"
                      else None, desired=desired, trails=[np.array(t) if t else None for t in self._trail],
                      labels=["camera one (y1, y2)", "camera two (y'1, y3)"])
        if self.render_mode == "human":  # pragma: no cover - needs a display
            import cv2

            cv2.imshow("mjmanip VisualServo", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            cv2.waitKey(1)
            return None
        return img

    def close(self) -> None:
        if self._sensor is not None:
            self._sensor.close()
            self._sensor = None
        for r in self._pixel_renderers:
            r.close()
        self._pixel_renderers = []
        super().close()
