"""Headless GL backend selection (runs in a subprocess: the choice happens at import)."""
from __future__ import annotations

import os
import subprocess
import sys


def _run(code: str, **env) -> str:
    full = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    full.update(env)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=full, check=True).stdout


def test_auto_selects_a_headless_backend_and_reports_the_renderer():
    out = _run("import os, mjmanip.vision.gl as g; print(g.BACKEND, g.BACKEND_SOURCE, os.environ['MUJOCO_GL']);"
               "print(g.renderer_info())")
    first, second = out.splitlines()[:2]
    backend, source = first.split()[:2]
    assert backend in ("egl", "osmesa") and source == "auto"
    assert "OpenGL renderer:" in second and f"MUJOCO_GL={backend}" in second


def test_user_choice_is_respected():
    out = _run("import mjmanip.vision.gl as g; print(g.BACKEND, g.BACKEND_SOURCE)", MUJOCO_GL="egl")
    assert out.split() == ["egl", "user"]


def test_mujoco_imported_first_is_rebound_to_a_headless_backend():
    code = ("import mujoco, mjmanip.vision.gl as g\n"
            "r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); r.close()\n"
            "print(g.BACKEND, '|', g.BACKEND_SOURCE, '|', g.renderer_info().renderer)\n")
    backend, source, renderer = (s.strip() for s in _run(code).split("|"))
    assert backend in ("egl", "osmesa") and source.startswith("auto (rebound")
    assert renderer


def test_unusable_backend_gives_a_clear_error():
    code = ("import mjmanip.vision.gl as g\n"
            "try:\n    g.renderer_info()\nexcept g.RenderingUnavailableError as e:\n    print('ERR', e)\n")
    out = _run(code, MUJOCO_GL="glfw")
    assert out.startswith("ERR cannot create an OpenGL context with MUJOCO_GL='glfw' (user)")
