#!/usr/bin/env python
"""Regenerate the committed assets (Menagerie's split: a robot file and a scene file per CRS A465
variant) — assets/crs_a465.xml, assets/scene_crs_a465.xml, assets/crs_a465_physical.xml,
assets/scene_crs_a465_physical.xml — from :mod:`mjmanip.vision.scenes` (or into the folder given).
tests/test_crs_a465.py fails while the repository's copies are stale.

    python scripts/make_assets.py [DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

from mjmanip.vision.scenes import write_assets

if __name__ == "__main__":
    target = sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "assets"
    for path in write_assets(target):
        print(path)
