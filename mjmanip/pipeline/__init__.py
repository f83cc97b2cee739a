"""Design-then-servo (``mjmanip pipeline``, ``mjmanip demo``): EvoNorm designs a robot for a task,
then the vision thesis' controller drives it — and the robots it is compared with — through the
task's waypoints with two rendered cameras (each robot made ready by :mod:`mjmanip.plant`).

* :mod:`~mjmanip.pipeline.run` — the pipeline;
* :mod:`~mjmanip.pipeline.report` — report.md, the comparison table, figures.
"""
from .report import comparison_table, report_markdown, write_outputs
from .run import DECISIONS, PipelineConfig, run_pipeline

__all__ = ["comparison_table", "report_markdown", "write_outputs", "DECISIONS", "PipelineConfig", "run_pipeline"]
