"""A servo plant described once — the scene (robot with its motors, the physical cameras, the
marker(s)), the start, the controller (:class:`~mjmanip.control.servo_spec.ServoSpec`), the camera
measurement, the frame channel and the stop rules — and the one builder from it to a
:class:`~mjmanip.servo.loop.ServoLoop` (:func:`build_loop`). The thesis experiments, the
pipeline's waypoint servo (and so co-design), ``VisualServo-v0`` (and so the servo benchmark) and
the stability analysis all build their loop here; every run's result is a :class:`ServoRun`."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import mujoco

from ..control.servo_spec import ServoSpec, make_servo
from ..kinematics.site import SiteKinematics
from ..util.checks import choice
from ..vision.cameras import CameraRig
from ..vision.channel import FrameChannel
from ..vision.features import ImageFeatures
from ..vision.sensors import MEASUREMENTS, ChannelSensor, ClosedFormSensor, RenderedSensor
from .goals import GoalResult, GoalSchedule
from .loop import ServoLoop, StopRules

__all__ = ["Plant", "ServoRun", "build_loop", "ROI_PREDICTIONS"]

#: Where a rendered sensor places its region-of-interest windows (:class:`~mjmanip.vision.sensors.RenderedSensor`).
ROI_PREDICTIONS = ("track", "projection", "none")


@dataclass(frozen=True)
class Plant:
    """One robot, its cameras and its controller, ready to be closed into a loop.

    xml : the scene MJCF (robot with motors, the physical cameras, the marker geom(s)).
    rig : the physical cameras, as in the scene.   q_start : the joints at the start, rad.
    servo : the controller (None: the caller's, e.g. an environment's :class:`~mjmanip.servo.loop.ExternalControl`).
    markers : the marker geom name(s).   features : their image-feature layout (None: the thesis' y).
    measurement : ``"rendered"`` or ``"closed-form"`` (:data:`mjmanip.vision.sensors.MEASUREMENTS`).
    roi : a rendered sensor's window placement (:data:`ROI_PREDICTIONS`).
    pixel_noise_px, drop_prob, latency_frames, blackout, seed : the frame channel
        (:class:`~mjmanip.vision.channel.FrameChannel`) between cameras and controller.
    stops : :class:`~mjmanip.servo.loop.StopRules`.   latency_steps : 0 or 1 (:class:`ServoLoop`).
    log_every : physics steps between log rows (0: none).
    """

    xml: str
    rig: CameraRig
    q_start: tuple
    servo: ServoSpec | None = None
    markers: tuple = ("ee_marker",)
    features: ImageFeatures | None = None
    measurement: str = "closed-form"
    roi: str = "track"
    pixel_noise_px: float = 0.0
    drop_prob: float = 0.0
    latency_frames: int = 0
    blackout: tuple | None = None
    seed: int = 0
    stops: StopRules = StopRules()
    latency_steps: int = 1
    log_every: int = 5

    def __post_init__(self) -> None:
        choice(self.measurement, "measurement", MEASUREMENTS, where="Plant")
        choice(self.roi, "roi", ROI_PREDICTIONS, where="Plant")
        self.channel()  # the channel checks its settings

    def channel(self) -> FrameChannel:
        """A fresh frame channel of this plant's settings."""
        return FrameChannel(pixel_noise_px=self.pixel_noise_px, drop_prob=self.drop_prob,
                            latency_frames=self.latency_frames, blackout=self.blackout, seed=self.seed)

    def scene(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The compiled scene at the start (positions computed)."""
        model = mujoco.MjModel.from_xml_string(self.xml)
        data = mujoco.MjData(model)
        data.qpos[:] = self.q_start
        mujoco.mj_forward(model, data)
        return model, data


@dataclass
class ServoRun:
    """The result of one servo run: ``summary`` (plain Python values), ``log`` (arrays, one row per
    ``log_every`` physics steps), ``goals`` (one :class:`~mjmanip.servo.goals.GoalResult` per goal
    reached or timed out) and the configuration it was run from, when there is one (a
    :class:`~mjmanip.servo.experiments.ServoConfig`)."""

    summary: dict
    log: dict = field(repr=False)
    goals: list[GoalResult] = field(default_factory=list)
    config: object = None


def build_loop(plant: Plant, goals: GoalSchedule | None, *, model: mujoco.MjModel | None = None,
               data: mujoco.MjData | None = None, servo=None, kinematics: SiteKinematics | None = None,
               rig_sensor=None, observers: Sequence = (), progress: Callable[[float], None] | None = None,
               on_frame: Callable | None = None, on_goal: Callable | None = None,
               rendering: bool | None = None) -> ServoLoop:
    """The closed loop of ``plant`` towards ``goals``.

    ``model``/``data``: a compiled scene of ``plant.xml`` to run on (default: :meth:`Plant.scene`);
    ``servo``: the loop's servo instead of ``plant.servo``'s (an environment's held action);
    ``kinematics``: the law's kinematic model when at hand; ``rig_sensor``: a rendered sensor's
    existing :class:`~mjmanip.vision.sensors.RigSensor`; the rest as :class:`ServoLoop`. The
    sensor is the loop's ``sensor`` (close it after the run), the true image point its ``truth``.
    """
    if model is None:
        model, data = plant.scene()
    elif data is None:
        raise ValueError("build_loop: a model needs its data")
    names = list(plant.markers)
    truth = ClosedFormSensor(model, plant.rig, names, features=plant.features)
    if plant.measurement == "rendered":
        sensor = RenderedSensor(model, plant.rig, marker_geom=names, features=plant.features, predict=plant.roi,
                                rig_sensor=rig_sensor)
    else:
        sensor = ClosedFormSensor(model, plant.rig, names, features=plant.features)
    channel = plant.channel()
    if channel.active:
        sensor = ChannelSensor(sensor, channel)
    if servo is None:
        if plant.servo is None:
            raise ValueError("build_loop: the plant has no servo (ServoSpec) and none was given")
        servo = make_servo(plant.servo, float(model.opt.timestep), kinematics=kinematics)
    return ServoLoop(model, data, servo, sensor, goals, truth=truth, stops=plant.stops, log_every=plant.log_every,
                     latency_steps=plant.latency_steps, observers=observers, progress=progress, on_frame=on_frame,
                     on_goal=on_goal, rendering=rendering)
