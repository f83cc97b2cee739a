"""From the scene to image features: cameras, the thesis' camera model, rendering and OpenCV
segmentation of the end-effector marker, the sensors the servo loop reads, video.

* :mod:`~mjmanip.vision.gl` — the headless OpenGL backend (chosen before mujoco is imported);
* :mod:`~mjmanip.vision.cameras` — :class:`Camera`, :class:`CameraRig` (MuJoCo intrinsics);
* :mod:`~mjmanip.vision.calibration` — each camera's K, R, t in OpenCV's convention;
* :mod:`~mjmanip.vision.calibrate` — the cameras calibrated from rendered ChArUco boards (OpenCV);
* :mod:`~mjmanip.vision.thesis_model` — the thesis' analytic camera model and placement rule;
* :mod:`~mjmanip.vision.segmentation` — the marker in an image, :class:`Measurement`;
* :mod:`~mjmanip.vision.features` — the image point y and the one visibility rule;
* :mod:`~mjmanip.vision.sensors` — rendered and closed-form sensors (:data:`MEASUREMENTS`);
* :mod:`~mjmanip.vision.roi` — several cameras' region-of-interest windows in one render pass;
* :mod:`~mjmanip.vision.video` — side-by-side views with overlays, MP4 and PNG;
* :mod:`~mjmanip.vision.views` — snapshots and motion videos of a robot's two views;
* :mod:`~mjmanip.vision.scenes` — the committed robot + scene files of the thesis set-up.
"""
from . import gl  # noqa: F401  (first: MUJOCO_GL must be set before mujoco is imported)
from .calibration import CameraCalibration
from .cameras import Camera, CameraRig
from .features import image_point
from .segmentation import Measurement, find_marker
from .camera_sensor import CameraSensor, RigSensor
from .channel import FrameChannel
from .sensors import MEASUREMENTS, ChannelSensor, ClosedFormSensor, RenderedSensor
from .thesis_model import thesis_placement

__all__ = ["gl", "Camera", "CameraRig", "CameraCalibration", "image_point", "Measurement", "find_marker", "CameraSensor",
           "ChannelSensor", "ClosedFormSensor", "FrameChannel", "MEASUREMENTS", "RenderedSensor", "RigSensor", "thesis_placement"]
