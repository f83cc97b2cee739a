"""Co-design: robots designed together with their visual-servo loop and cameras.

The design thesis ends by asking for the controller's effects in the design analysis [D ch. 5];
here the fitness of a design is the closed loop it produces — the vision thesis' law [V ch. 3]
with the pipeline's motor and gain-transfer rules, driven through the task's waypoints — and the
cameras' placement is part of the design.

* :mod:`~mjmanip.codesign.space` — robot parameters × camera parameters;
* :mod:`~mjmanip.codesign.evaluate` — one candidate's closed loop (surrogate: the first steps; full);
* :mod:`~mjmanip.codesign.fitness` — servo terms + the design thesis' index terms;
* :mod:`~mjmanip.codesign.optimizers` — EvoNorm and CMA-ES behind one ask/tell interface;
* :mod:`~mjmanip.codesign.search` — the search, validation and the surrogate's rank correlation.
* :mod:`~mjmanip.codesign.ablation` — cameras only / body only / joint, each candidate with its own
  nested gains (:mod:`mjmanip.plant.gains`): the body's own contribution.
"""
from .evaluate import CoDesignProblem, ServoScore, evaluate_candidate
from .fitness import CoDesignFitness
from .optimizers import OPTIMIZERS, make_optimizer
from .search import CoDesignResult, co_design, evaluate_many, spearman
from .space import CAMERA_PARAMETERS, Candidate, CoDesignSpace

__all__ = ["CoDesignProblem", "ServoScore", "evaluate_candidate", "CoDesignFitness", "OPTIMIZERS", "make_optimizer",
           "CoDesignResult", "co_design", "evaluate_many", "spearman", "CAMERA_PARAMETERS", "Candidate",
           "CoDesignSpace"]
