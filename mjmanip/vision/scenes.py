"""The committed scenes of the thesis' experiments, in MuJoCo Menagerie's layout: a robot file
(``assets/crs_a465.xml``, :func:`mjmanip.model.crs_a465.asset_xml`) and a scene file that includes
it (``assets/scene_crs_a465.xml``) with the floor, pedestal, light and the two cameras of
[V Tables 4.1–4.4] (:meth:`mjmanip.vision.cameras.CameraRig.thesis`). ``scripts/make_assets.py``
rewrites them; ``tests/test_crs_a465.py`` checks that the committed files are current and that
every asset loads and steps with zero warnings.
"""
from __future__ import annotations

from pathlib import Path

from ..model import crs_a465 as crs
from ..model.mjcf import scene_mjcf
from .cameras import CameraRig

__all__ = ["scene_file", "write_assets"]


def scene_file(variant: str = "thesis", rig: CameraRig | None = None) -> str:
    """The scene file of a CRS A465 variant: includes its robot file, adds the floor, light and
    the cameras of ``rig`` (default the thesis rig) with an offscreen buffer for their frames."""
    rig = CameraRig.thesis() if rig is None else rig
    return scene_mjcf(crs.crs_a465(variant), crs.asset_name(variant), cameras=rig.elements(),
                      offscreen=rig.max_resolution)


def write_assets(directory: str | Path) -> list[Path]:
    """(Re)write the robot and scene file of both variants into ``directory`` (created if needed)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for variant in crs.VARIANTS:
        for part, text in (("robot", crs.asset_xml(variant)), ("scene", scene_file(variant))):
            path = out / crs.asset_name(variant, part)
            path.write_text(text)
            paths.append(path)
    return paths
