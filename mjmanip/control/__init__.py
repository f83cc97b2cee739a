"""The thesis' image-based controller [V ch. 3] and its sampling, for any robot.

* :mod:`~mjmanip.control.gains` — :class:`Gains` [V Tables 4.6, 4.8];
* :mod:`~mjmanip.control.observer_pid` — :class:`ObserverPID`, the observer / sliding-PID law on
  m image coordinates and n joints [V 3.1–3.17];
* :mod:`~mjmanip.control.sampling` — :class:`Sampling`: continuous, the thesis', multirate;
* :mod:`~mjmanip.control.predictor` — :class:`FramePredictor`, the multirate design's predictor;
* :mod:`~mjmanip.control.frames` — :class:`LatestFrame`, the held frame (value and last sighting
  per coordinate) every servo and environment keeps;
* :mod:`~mjmanip.control.sampled` — :class:`SampledServo`, a law under a sampling;
* :mod:`~mjmanip.control.laws` — laws built for a robot: :func:`thesis_law`, :class:`NullSpaceLaw`.

Nothing here imports a particular robot: motor constants come from the robot the law is built for.
"""
from .frames import LatestFrame
from .gains import THESIS_GAINS, THESIS_Y_GOAL, THESIS_Y_INITIAL, Gains
from .laws import NullSpaceLaw, motor_constants, thesis_law
from .observer_pid import ObserverPID, expm, rotation_assumed, velocity_field
from .predictor import FramePredictor
from .sampled import SampledServo
from .sampling import SAMPLINGS, Clock, Sampling, make_sampling

__all__ = ["THESIS_GAINS", "THESIS_Y_GOAL", "THESIS_Y_INITIAL", "Gains", "NullSpaceLaw", "motor_constants",
           "thesis_law", "LatestFrame", "ObserverPID", "expm", "rotation_assumed", "velocity_field", "FramePredictor",
           "SampledServo", "SAMPLINGS", "Clock", "Sampling", "make_sampling"]
