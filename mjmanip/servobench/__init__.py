"""An uncalibrated eye-to-hand visual-servoing benchmark on ``VisualServo-v0``: scenarios
(perturbation families × levels × seeded goals), controllers behind one interface, the runner
and its table (``mjmanip bench servo-suite``; docs/benchmark.md).

* :mod:`~mjmanip.servobench.scenarios` — the families, their levels and numbers;
* :mod:`~mjmanip.servobench.controllers` — the built-in controllers and how to add one;
* :mod:`~mjmanip.servobench.runner` — episodes, metrics, the table and the figure.
"""
from .controllers import CONTROLLERS, Context, from_callable, make_controller, register
from .runner import Episode, episodes_for, results_markdown, run_episode, run_suite, summarize
from .scenarios import FAMILIES, LEVEL_VALUES, LEVELS, scenario

__all__ = ["CONTROLLERS", "Context", "from_callable", "make_controller", "register", "Episode", "episodes_for",
           "results_markdown", "run_episode", "run_suite", "summarize", "FAMILIES", "LEVEL_VALUES", "LEVELS",
           "scenario"]
