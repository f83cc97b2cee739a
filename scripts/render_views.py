"""Render both thesis camera views: a PNG snapshot at the home pose and an MP4 of a scripted motion.

    python scripts/render_views.py --robot crs_a465 --out DIR [--theta1 22.5] [--no-video]

A thin wrapper of ``mjmanip render`` (:mod:`mjmanip.cli.render`, :mod:`mjmanip.vision.views`). Writes
DIR/views_home.png and DIR/views_motion.mp4; the CRS A465 gets the cameras of [V Table 4.3],
other robots the placement rule of [V §3.2].
"""
from __future__ import annotations

import sys

import mjmanip  # noqa: F401  (selects the GL backend before mujoco loads)
from mjmanip.cli.render import main

if __name__ == "__main__":
    sys.exit(main())
