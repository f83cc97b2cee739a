#!/usr/bin/env python
"""Regenerate assets/crs_a465.xml (thesis variant) and assets/crs_a465_physical.xml from
:func:`mjmanip.model.crs_a465.crs_a465` (or into the folder given). tests/test_crs_a465.py fails
while the repository's copies are stale.

    python scripts/make_assets.py [DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

from mjmanip.model.crs_a465 import write_assets

if __name__ == "__main__":
    target = sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "assets"
    for path in write_assets(target):
        print(path)
