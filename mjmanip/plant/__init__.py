"""A robot made ready to servo a task, shared by the pipeline, the co-design and the servo
benchmark (which import it, not each other).

* :mod:`~mjmanip.plant.motors` — the motor terms: the CRS-motor rule and a design's motor choice;
* :mod:`~mjmanip.plant.setup` — one robot made ready: IK, motors, cameras, scene, gains, goals;
* :mod:`~mjmanip.plant.pose` — the three-marker tool and the pose task's features and gains;
* :mod:`~mjmanip.plant.servo` — one robot through its waypoints on the servo loop.
* :mod:`~mjmanip.plant.gains` — a robot's own gains for its task (the nested gain search).
"""
from .motors import MotorChoice, MotorScaling, crs_motors, gravity_moments, scaled_crs_motors
from .servo import servo_plant, servo_waypoints
from .setup import (NULL_SAG, PREDEFINED, TOLERANCE_PX, TOLERANCE_RAD, RobotSetup, crs_task, fit_rig, ik_chain,
                    image_goals, image_jacobian, loop_gain, marker_radius, prepare, reference_loop_gain, scene_xml,
                    transfer_gains)

__all__ = ["servo_plant", "servo_waypoints", "NULL_SAG", "PREDEFINED", "TOLERANCE_PX", "TOLERANCE_RAD",
           "MotorChoice", "MotorScaling", "RobotSetup", "crs_motors", "crs_task", "fit_rig", "gravity_moments",
           "ik_chain", "image_goals", "image_jacobian", "loop_gain", "marker_radius", "prepare", "reference_loop_gain",
           "scaled_crs_motors", "scene_xml", "transfer_gains"]
