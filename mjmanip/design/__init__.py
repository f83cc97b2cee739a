"""Robot design with EvoNorm on MuJoCo performance indices [D §3.3, ch. 4].

* :mod:`~mjmanip.design.space` — :class:`DesignSpace`, the decision variables;
* :mod:`~mjmanip.design.editor` — :class:`ModelEditor`, :class:`SlotModel`: models edited in place;
* :mod:`~mjmanip.design.evaluator` — :class:`DesignProblem`, :class:`DesignEvaluator`,
  :func:`evaluate_population`, :func:`evaluate_robot`;
* :mod:`~mjmanip.design.fitness` — the discriminant and weighted-sum fitnesses, :func:`pareto_front`;
* :mod:`~mjmanip.design.loop` — :func:`design`, the EvoNorm loop;
* :mod:`~mjmanip.design.reach` — the one reach tolerance;
* :mod:`~mjmanip.design.task_file` — task files and their ``[design]`` table;
* :mod:`~mjmanip.design.case_studies` — the thesis' case studies [D ch. 4], tables and figures.
"""
from .editor import ModelEditor, ModelState, SlotModel
from .evaluator import SLOTS, DesignEvaluator, DesignProblem, Evaluation, evaluate_population, evaluate_robot
from .fitness import DEFAULT_WEIGHTS, DiscriminantFitness, WeightedSumFitness, pareto_front
from .loop import DesignResult, design
from .reach import REACH_TOLERANCE_M, REACH_TOLERANCE_RAD, reached
from .space import BASE_FIELDS, INERTIA_MODELS, LINK_FIELDS, DesignParameter, DesignSpace
from .task_file import DesignSpec, Task, load_task

__all__ = ["ModelEditor", "ModelState", "SlotModel", "SLOTS", "DesignEvaluator", "DesignProblem", "Evaluation",
           "evaluate_population", "evaluate_robot", "DEFAULT_WEIGHTS", "DiscriminantFitness", "WeightedSumFitness",
           "pareto_front", "DesignResult", "design", "BASE_FIELDS", "INERTIA_MODELS", "LINK_FIELDS",
           "DesignParameter", "DesignSpace", "DesignSpec", "Task", "load_task", "REACH_TOLERANCE_M",
           "REACH_TOLERANCE_RAD", "reached"]
