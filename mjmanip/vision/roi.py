"""Region-of-interest windows of several cameras rendered in one pass (:func:`render_windows`).

Each window is rendered by giving its MuJoCo camera the intrinsics of the pixel window
(:func:`mjmanip.vision.cameras.write_intrinsics`); the windows are drawn side by side into one
renderer's offscreen buffer and read back with one ``mjr_readPixels``. A window's render leaves out
the geoms that cannot reach it (:func:`outside_window`) and the skybox where an opaque finite plane
fills it (:func:`plane_fills_window`), neither of which changes its pixels. Cost and accuracy:
docs/vision.md §8.
"""
from __future__ import annotations

from typing import Sequence

import mujoco
import numpy as np

from .cameras import Camera, write_intrinsics

__all__ = ["Window", "render_windows", "renderer_internals", "RENDERER_INTERNALS", "fits", "outside_window",
           "bounding_radius", "plane_fills_window"]

#: The private ``mujoco.Renderer`` attributes that ROI rendering draws with: the class has no public
#: way to render a viewport into its buffer. tests/test_mujoco_version.py checks them on every
#: supported release.
RENDERER_INTERNALS = ("_scene", "_scene_option", "_mjr_context", "_gl_context")


def renderer_internals(renderer: mujoco.Renderer) -> tuple:
    """``(scene, scene_option, mjr_context, gl_context)`` of ``renderer``; a RuntimeError naming
    the attribute when the installed MuJoCo has renamed or removed one."""
    for key in RENDERER_INTERNALS:
        if not hasattr(renderer, key):
            raise RuntimeError(
                f"mujoco.Renderer (MuJoCo {mujoco.__version__}) has no attribute {key!r}: region-of-interest "
                "rendering (mjmanip.vision.roi) needs updating for this MuJoCo release")
    return tuple(getattr(renderer, key) for key in RENDERER_INTERNALS)

#: (MuJoCo camera id, the camera, x0, y0, width, height): one pixel window of one camera.
Window = tuple[int, Camera, int, int, int, int]


def fits(renderer: mujoco.Renderer, windows: Sequence[Window]) -> bool:
    """Whether the windows fit side by side in the renderer's offscreen buffer."""
    model = renderer.model
    return (sum(w[4] for w in windows) <= model.vis.global_.offwidth
            and max(w[5] for w in windows) <= model.vis.global_.offheight)


_G = mujoco.mjtGeom
_RADIUS_CACHE: dict[tuple[bytes, bytes, bytes], np.ndarray] = {}  # keyed by the geoms' types and sizes


def bounding_radius(model: mujoco.MjModel) -> np.ndarray:
    """(ngeom,) radius of a sphere about each geom's centre that holds it, from its type and size
    *now* (the model's ``geom_rbound`` is fixed at compile time, and geom sizes are edited in
    place, e.g. by a test's occluder or the design editor); ``inf`` for planes and height fields
    (never culled by a sphere), the compiled bound for meshes (their vertices are fixed)."""
    key = (model.geom_type.tobytes(), model.geom_size.tobytes(), model.geom_rbound.tobytes())
    hit = _RADIUS_CACHE.get(key)
    if hit is not None:
        return hit
    t, size = model.geom_type, model.geom_size
    r = np.full(model.ngeom, np.inf)
    r = np.where(t == _G.mjGEOM_SPHERE, size[:, 0], r)
    r = np.where(t == _G.mjGEOM_CAPSULE, size[:, 0] + size[:, 1], r)
    r = np.where(t == _G.mjGEOM_CYLINDER, np.hypot(size[:, 0], size[:, 1]), r)
    r = np.where((t == _G.mjGEOM_BOX) | (t == _G.mjGEOM_ELLIPSOID), np.linalg.norm(size, axis=1), r)
    r = np.where(t == _G.mjGEOM_MESH, model.geom_rbound, r)
    r.flags.writeable = False
    if len(_RADIUS_CACHE) > 32:
        _RADIUS_CACHE.clear()
    _RADIUS_CACHE[key] = r
    return r


def _finite_planes(model: mujoco.MjModel, data: mujoco.MjData):
    """(geom id, world rotation, centre, half sizes) of every plane geom with a finite size."""
    for g in np.flatnonzero(model.geom_type == _G.mjGEOM_PLANE):
        sx, sy = model.geom_size[g, :2]
        if sx > 0 and sy > 0:  # size 0: an infinite plane
            yield g, data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g], sx, sy


def _side_planes(camera: Camera, window: tuple[int, int, int, int], margin_px: float) -> np.ndarray:
    """(3, 5) world-frame normals: the window frustum's four side planes (unit, pointing inwards)
    and the viewing direction; ``(p − camera.position) @`` them gives signed distances and depth."""
    x0, y0, w, h = window
    f = camera.focal_pixels
    cx, cy = camera.principal_point
    # X/d in [a0, a1], Y/d in [b0, b1] inside (camera axes: u right, v down, d = −Z the depth)
    a0, a1 = (x0 - margin_px - cx) / f, (x0 + w + margin_px - cx) / f
    b0, b1 = (cy - (y0 + h + margin_px)) / f, (cy - (y0 - margin_px)) / f
    n = np.array([[1.0, 0.0, a0], [-1.0, 0.0, -a1], [0.0, 1.0, b0], [0.0, -1.0, -b1]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return camera.rotation @ np.vstack([n, [0.0, 0.0, -1.0]]).T


def outside_window(model: mujoco.MjModel, data: mujoco.MjData, camera: Camera, window: tuple[int, int, int, int],
                   margin_px: float = 1.0, radius: np.ndarray | None = None) -> np.ndarray:
    """(ngeom,) bool: the geoms wholly outside the frustum of ``camera``'s pixel ``window``
    (x0, y0, w, h), widened by ``margin_px``: their bounding spheres (:func:`bounding_radius`
    about ``geom_xpos``) lie behind one of its four side planes, or behind the camera; a finite
    plane is outside when its four corners are behind one side plane; an infinite plane never is.
    ``radius``: :func:`bounding_radius` of the model, when the caller has it."""
    W = _side_planes(camera, window, margin_px)
    D = (data.geom_xpos - camera.position) @ W  # (ngeom, 5): side distances, then depth
    r = bounding_radius(model) if radius is None else radius
    out = (D < -r[:, None]).any(axis=1) & np.isfinite(r)
    for g, R, c, sx, sy in _finite_planes(model, data):
        corners = c + np.array([[i * sx, j * sy, 0.0] for i in (-1, 1) for j in (-1, 1)]) @ R.T
        out[g] = bool(((corners - camera.position) @ W < 0).all(axis=0).any())
    return out


def _opaque(model: mujoco.MjModel, g: int) -> bool:
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    if rgba[3] < 1.0:
        return False
    textures = model.mat_texid[mat] if mat >= 0 else ()
    return all(model.tex_nchannel[t] == 3 for t in textures if t >= 0)  # RGB textures have no alpha


def plane_fills_window(model: mujoco.MjModel, data: mujoco.MjData, camera: Camera, window: tuple[int, int, int, int],
                       margin_px: float = 1.0) -> bool:
    """Whether an opaque finite plane fills ``camera``'s pixel ``window`` (widened by
    ``margin_px``): the rays through its four corners all meet the plane's visible side inside its
    rectangle, nearer than the far clipping plane. The window's frustum meets the plane in the
    convex hull of those four points, so every sample ray then ends on the plane."""
    x0, y0, w, h = window
    f = camera.focal_pixels
    cx, cy = camera.principal_point
    zfar = model.vis.map.zfar * model.stat.extent
    rays = []
    for u in (x0 - margin_px, x0 + w + margin_px):
        for v in (y0 - margin_px, y0 + h + margin_px):
            rays.append(camera.rotation @ np.array([(u - cx) / f, -(v - cy) / f, -1.0]))  # world, unit depth
    rays = np.array(rays)
    for g, R, c, sx, sy in _finite_planes(model, data):
        if not _opaque(model, g):
            continue
        n = R[:, 2]
        height = float(n @ (camera.position - c))
        if height <= 0:  # the camera is behind the plane: its back face is not drawn
            continue
        dn = rays @ n
        if np.any(dn >= 0):
            continue  # a corner ray runs parallel to or away from the plane
        depth = -height / dn  # along each ray, in units of depth
        if np.any(depth >= zfar):
            continue
        hit = camera.position + depth[:, None] * rays - c
        local = hit @ R[:, :2]
        if np.all(np.abs(local[:, 0]) <= sx) and np.all(np.abs(local[:, 1]) <= sy):
            return True
    return False


def render_windows(renderer: mujoco.Renderer, data: mujoco.MjData, windows: Sequence[Window],
                   cameras: dict[int, mujoco.MjvCamera], *, cull: bool = True) -> list[np.ndarray]:
    """The RGB pixels (h, w, 3) of every window, rendered side by side in ``renderer``'s buffer
    and read with one call. ``cameras``: one ``MjvCamera`` per camera id (fixed cameras; reused
    across calls). ``cull``: leave out the geoms outside each window (:func:`outside_window`; the
    pixels are the same). The model's camera intrinsics and geom groups are restored before
    returning."""
    model = renderer.model
    if not fits(renderer, windows):
        raise ValueError(f"render_windows: windows {[w[2:] for w in windows]} do not fit side by side in the "
                         f"{model.vis.global_.offwidth}x{model.vis.global_.offheight} offscreen buffer")
    saved = [(cid, model.cam_resolution[cid].copy(), model.cam_sensorsize[cid].copy(), model.cam_intrinsic[cid].copy())
             for cid, *_ in windows]
    scene, option, ctx, gl_context = renderer_internals(renderer)
    if ctx is None:
        raise RuntimeError("render_windows: the renderer is closed")
    hidden = np.flatnonzero(np.asarray(option.geomgroup) == 0) if cull else np.zeros(0, int)  # a group not drawn
    groups = model.geom_group.copy()
    radius = bounding_radius(model) if hidden.size else None
    skybox = bool(scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX])
    try:
        if gl_context:
            gl_context.make_current()
        x = 0
        for cid, cam, x0, y0, w, h in windows:
            write_intrinsics(model, cam, (x0, y0, w, h), cam_id=cid)
            sky = skybox
            if hidden.size:
                culled = outside_window(model, data, cam, (x0, y0, w, h), radius=radius)
                model.geom_group[:] = np.where(culled, hidden[0], groups)
                sky = skybox and not plane_fills_window(model, data, cam, (x0, y0, w, h))
            mujoco.mjv_updateScene(model, data, option, None, cameras[cid], mujoco.mjtCatBit.mjCAT_ALL, scene)
            scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = sky
            mujoco.mjr_render(mujoco.MjrRect(x, 0, w, h), scene, ctx)
            x += w
        H = max(w[5] for w in windows)
        buf = np.empty((H, x, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(buf, None, mujoco.MjrRect(0, 0, x, H), ctx)
    finally:
        model.geom_group[:] = groups
        scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = skybox
        for cid, res, size, intr in saved:
            model.cam_resolution[cid], model.cam_sensorsize[cid], model.cam_intrinsic[cid] = res, size, intr
    out, x = [], 0
    for *_, w, h in windows:  # OpenGL's rows run bottom-up: a window drawn at y = 0 is the last h rows
        out.append(np.ascontiguousarray(buf[h - 1::-1, x:x + w]))
        x += w
    return out
