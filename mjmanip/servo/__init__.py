"""The one closed visual-servo loop and what is built on it.

* :mod:`~mjmanip.servo.loop` — :class:`ServoLoop`: sensing, control, stop rules, logging, goals,
  physics — one step, one implementation;
* :mod:`~mjmanip.servo.physics` — :class:`~mjmanip.servo.physics.PhysicsStepper`, the physics steps
  and their divergence check (:class:`SimulationDiverged`);
* :mod:`~mjmanip.servo.plant` — :class:`Plant`, a servo plant described once, and :func:`build_loop`,
  the one builder from it to a loop; :class:`ServoRun`, every run's result;
* :mod:`~mjmanip.servo.experiments` — the thesis' experiments [V ch. 4] (:func:`run_servo`);
* :mod:`~mjmanip.servo.metrics` — settling, overshoot, the thesis' gain condition (3.46);
* :mod:`~mjmanip.servo.figures` — the thesis' figure set of a run;
* :mod:`~mjmanip.servo.stability` — the loop linearised at the goal.
"""
from .experiments import TESTS, ServoConfig, run_servo, thesis_plant
from .loop import ExternalControl, Goal, GoalResult, GoalSchedule, LoopResult, ServoLoop, StopRules
from .metrics import SETTLING_BAND_PX
from .physics import SimulationDiverged
from .plant import Plant, ServoRun, build_loop
from .stability import goal_configuration, linearised_stability

__all__ = ["TESTS", "ServoConfig", "run_servo", "thesis_plant", "Plant", "ServoRun", "build_loop", "ExternalControl", "Goal",
           "GoalResult", "GoalSchedule", "LoopResult", "ServoLoop", "SimulationDiverged", "StopRules",
           "SETTLING_BAND_PX", "goal_configuration", "linearised_stability"]
