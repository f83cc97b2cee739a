"""The design thesis' case studies [D ch. 4]: predefined and EvoNorm-designed robots on its tasks.

    python scripts/design.py --case predefined-weld-line | evonorm-weld-line | tube-weld
                             [--seed N] [--quick] [--fitness both|discriminant|weighted]
                             [--workers N] [--no-render] --out DIR
    python scripts/design.py --task weld-line | tube-weld | FILE [...] --out DIR

``mjmanip design`` itself (:mod:`mjmanip.cli.design`, :mod:`mjmanip.design.case_studies`, which
documents the cases and the outputs: DIR/results.json, DIR/tables.md, figures, DIR/mjcf/), with its
exit statuses (``mjmanip --help``: 3 when a designed robot does not reach a waypoint).
"""
from __future__ import annotations

import sys

import mjmanip  # noqa: F401  (selects the headless GL backend before mujoco loads)
from mjmanip.cli import main

if __name__ == "__main__":
    sys.exit(main(["design", *sys.argv[1:]]))
