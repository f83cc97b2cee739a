"""Design-then-servo (``mjmanip pipeline``, ``mjmanip demo``): EvoNorm designs a robot for a task,
then the vision thesis' controller drives it — and the robots it is compared with — through the
task's waypoints with two rendered cameras.

* :mod:`~mjmanip.pipeline.setup` — one robot made ready: IK, motors, cameras, scene, gains, goals;
* :mod:`~mjmanip.pipeline.servo` — one robot through its waypoints on the servo loop;
* :mod:`~mjmanip.pipeline.run` — the pipeline;
* :mod:`~mjmanip.pipeline.report` — report.md, the comparison table, figures.
"""
from .report import comparison_table, report_markdown, write_outputs
from .run import DECISIONS, PipelineConfig, run_pipeline
from .servo import ServoRun, make_servo, servo_waypoints
from .setup import (NULL_SAG, PREDEFINED, TOLERANCE_PX, TOLERANCE_RAD, MotorScaling, RobotSetup, crs_experiment,
                    crs_motors, crs_task, fit_rig, gravity_moments, ik_chain, image_goals, image_jacobian, loop_gain,
                    marker_radius, prepare, reference_loop_gain, scaled_crs_motors, scene_xml, transfer_gains)

__all__ = ["comparison_table", "report_markdown", "write_outputs", "DECISIONS", "PipelineConfig", "ServoRun",
           "make_servo", "run_pipeline", "servo_waypoints", "NULL_SAG", "PREDEFINED", "TOLERANCE_PX", "TOLERANCE_RAD",
           "MotorScaling", "RobotSetup", "crs_experiment", "crs_motors", "crs_task", "fit_rig", "gravity_moments",
           "ik_chain", "image_goals", "image_jacobian", "loop_gain", "marker_radius", "prepare", "reference_loop_gain",
           "scaled_crs_motors", "scene_xml", "transfer_gains"]
