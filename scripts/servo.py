#!/usr/bin/env python
"""The thesis' servo experiments: ``scripts/servo.py --test one|two [--sampling continuous|thesis|multirate]
[--output torque|volts] [--measurement rendered|closed-form] [--seconds S] --out DIR`` — the same as
``mjmanip servo`` (see ``mjmanip servo --help``): DIR/summary.json, the figure set, log.npz and (rendered) cameras.mp4.
"""
from __future__ import annotations

import sys

from mjmanip.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["servo", *sys.argv[1:]]))
