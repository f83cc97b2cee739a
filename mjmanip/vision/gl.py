"""Headless OpenGL backend selection for MuJoCo rendering; :mod:`mjmanip` imports this module first.

MuJoCo reads ``MUJOCO_GL`` when its rendering module is first imported, so the choice is made
before: a ``MUJOCO_GL`` the user set is kept; otherwise ``egl`` when an EGL device can be enumerated
(Mesa's llvmpipe counts), then ``osmesa`` when ``libOSMesa`` is present, else MuJoCo's default. If
mujoco was imported first without a display, its context class is re-pointed while that is still
possible, or a :class:`GLBackendWarning` says how to fix it. :func:`renderer_info` reports the
OpenGL in use; :func:`require_rendering` raises :class:`RenderingUnavailableError` if there is none.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import importlib
import os
import sys
import warnings
from dataclasses import dataclass

__all__ = [
    "GLBackendWarning",
    "BACKEND",
    "BACKEND_SOURCE",
    "RendererInfo",
    "RenderingUnavailableError",
    "renderer_info",
    "require_rendering",
]


class RenderingUnavailableError(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


class GLBackendWarning(UserWarning):
    """mujoco was imported before mjmanip and its GL backend could not be switched to a headless one."""


def _egl_has_device() -> bool:
    """True when libEGL loads and reports at least one device (EGL_EXT_device_enumeration)."""
    name = ctypes.util.find_library("EGL") or "libEGL.so.1"
    try:
        egl = ctypes.CDLL(name)
    except OSError:
        return False
    try:
        get_proc = egl.eglGetProcAddress
    except AttributeError:
        return False
    get_proc.restype = ctypes.c_void_p
    get_proc.argtypes = [ctypes.c_char_p]
    addr = get_proc(b"eglQueryDevicesEXT")
    if not addr:
        return False
    query = ctypes.CFUNCTYPE(
        ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)
    )(addr)
    count = ctypes.c_int(0)
    try:
        ok = query(0, None, ctypes.byref(count))
    except Exception:  # pragma: no cover - driver-specific failure
        return False
    return bool(ok) and count.value > 0


def _osmesa_present() -> bool:
    return ctypes.util.find_library("OSMesa") is not None


#: Where MuJoCo's bindings keep the ``GLContext`` class that ``mujoco.Renderer`` instantiates (a
#: private layout: 4.x's renderer reads ``mujoco.rendering.classic.gl_context.GLContext``);
#: :func:`_rebind` re-points each. tests/test_mujoco_version.py checks the installed release.
GL_CONTEXT_HOLDERS = ("mujoco.rendering.classic.gl_context", "mujoco.gl_context", "mujoco")


def _rebind(backend: str) -> bool:
    """Point an already-imported mujoco at another GL backend (possible while PyOpenGL is unloaded,
    since ``mujoco.Renderer`` looks ``gl_context.GLContext`` up when it is created)."""
    if "OpenGL" in sys.modules:
        return False
    try:
        os.environ["PYOPENGL_PLATFORM"] = backend
        context = importlib.import_module(f"mujoco.{backend}").GLContext
        for name in GL_CONTEXT_HOLDERS:
            if name in sys.modules:
                setattr(sys.modules[name], "GLContext", context)
        return True
    except Exception:  # pragma: no cover - depends on the installed mujoco layout
        os.environ.pop("PYOPENGL_PLATFORM", None)
        return False


def _select() -> tuple[str | None, str]:
    user = os.environ.get("MUJOCO_GL")
    if user:
        return user.lower(), "user"
    if "mujoco" in sys.modules:  # too late for MUJOCO_GL: mujoco bound its backend on import
        bound = getattr(sys.modules["mujoco"], "GLContext", None)
        current = getattr(bound, "__module__", "mujoco.none").rsplit(".", 1)[-1]
        if current in ("egl", "osmesa") or os.environ.get("DISPLAY"):
            return current, "chosen by mujoco (imported before mjmanip)"
        for backend, available in (("egl", _egl_has_device), ("osmesa", _osmesa_present)):
            if available() and _rebind(backend):
                os.environ["MUJOCO_GL"] = backend
                return backend, "auto (rebound: mujoco was imported before mjmanip)"
        warnings.warn(
            f"mujoco was imported before mjmanip with GL backend {current!r} and no display; "
            "offscreen rendering will fail. Set MUJOCO_GL=egl (or osmesa) before importing mujoco, "
            "or import mjmanip first.",
            GLBackendWarning,
            stacklevel=3,
        )
        return current, "chosen by mujoco (imported before mjmanip)"
    if _egl_has_device():
        os.environ["MUJOCO_GL"] = "egl"
        return "egl", "auto"
    if _osmesa_present():
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        return "osmesa", "auto (EGL unavailable)"
    return None, "none found (MuJoCo default)"


BACKEND, BACKEND_SOURCE = _select()
"""The MuJoCo GL backend in force (``egl``, ``osmesa``, ``glfw`` …) and how it was chosen."""


@dataclass(frozen=True)
class RendererInfo:
    """What OpenGL implementation MuJoCo renders with."""

    backend: str | None
    source: str
    vendor: str
    renderer: str
    version: str

    @property
    def software(self) -> bool:
        """True for CPU rasterisers (llvmpipe, softpipe, swrast, OSMesa)."""
        text = f"{self.renderer} {self.vendor}".lower()
        return any(k in text for k in ("llvmpipe", "softpipe", "swrast", "software", "osmesa"))

    def __str__(self) -> str:
        kind = "software" if self.software else "hardware"
        return (
            f"MUJOCO_GL={self.backend} ({self.source}); OpenGL renderer: {self.renderer} "
            f"[{self.vendor}, {self.version}] ({kind} rendering)"
        )


@functools.lru_cache(maxsize=1)
def renderer_info() -> RendererInfo:
    """Create a 1x1 offscreen context and report the OpenGL implementation behind it.

    Raises:
        RenderingUnavailableError: no context could be created with the selected backend.
    """
    import mujoco

    try:
        ctx = mujoco.GLContext(1, 1)
        ctx.make_current()
    except Exception as exc:  # the bindings raise several types depending on the backend
        raise RenderingUnavailableError(
            f"cannot create an OpenGL context with MUJOCO_GL={BACKEND!r} ({BACKEND_SOURCE}): {exc}. "
            "Tried: EGL device enumeration (libEGL), then libOSMesa. Install Mesa's EGL "
            "(Debian: libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6), or set MUJOCO_GL."
        ) from exc
    try:
        from OpenGL import GL

        strings = [GL.glGetString(key) for key in (GL.GL_VENDOR, GL.GL_RENDERER, GL.GL_VERSION)]
    finally:
        ctx.free()
    if any(not isinstance(s, bytes) for s in strings):  # e.g. glfw without a display fails quietly
        raise RenderingUnavailableError(
            f"cannot create an OpenGL context with MUJOCO_GL={BACKEND!r} ({BACKEND_SOURCE}): the context "
            "reports no OpenGL renderer. Tried: EGL device enumeration (libEGL), then libOSMesa. "
            "Install Mesa's EGL (Debian: libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6), or set MUJOCO_GL."
        )
    return RendererInfo(BACKEND, BACKEND_SOURCE, *(s.decode() for s in strings))


def require_rendering() -> RendererInfo:
    """Like :func:`renderer_info`; named for call sites that need rendering to proceed."""
    return renderer_info()
