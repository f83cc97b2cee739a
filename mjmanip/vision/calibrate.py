"""Calibrating the rig's cameras from rendered ChArUco boards, the way a real rig is calibrated:
a board shown to each camera in N poses, its corners detected with OpenCV, ``cv2.calibrateCamera``
per camera, then each camera's pose in the world (robot base) frame from the board poses.

1. **Board** (:class:`Board`): an OpenCV ChArUco board (default 9 × 6 squares of 35 mm, 26 mm
   DICT_5X5_100 markers) drawn by ``cv2.aruco.CharucoBoard.generateImage`` and put on a mocap body
   as an MJCF texture on a thin box mesh whose texture coordinates map the image exactly onto the
   board's face (:func:`board_scene_xml`; 64 texels per square: the rendered corners are then within
   ~0.01 px of the true ones on a fronto-parallel board, ~0.05 px tilted by 35°; 128 texels per square
   gave a 0.1 px row-alternating bias on llvmpipe — measured, docs/calibration.md).
2. **Poses** (:func:`board_poses`): for each camera N poses whose board centre lies on a ray
   through a random image point at a random depth, facing the camera and tilted 20–50° about a
   random in-plane axis, all corners inside the image. Planned from the rig the calibration
   starts from (a nominal rig: as a person holds the board where the camera should see it).
3. **Detection** (:func:`render_observations`): each pose rendered offscreen by MuJoCo, the corners
   found by ``cv2.aruco.CharucoDetector`` (sub-pixel: its ``cornerSubPix`` refinement); optional
   Gaussian noise σ on the detected corners (``noise_px``, a detector worse than OpenCV's on clean
   renders). :func:`projected_observations` is the same from the closed-form projection of the
   corners (no rendering; the servo benchmark's fast path).
4. **Intrinsics**: ``cv2.calibrateCamera`` on the planar views (f_x, f_y, c_x, c_y, k1, k2, p1, p2;
   k3 fixed at 0).
5. **Extrinsics**: the board's pose in the world is known for every view (the mocap body's — in
   a real rig, a board held by the robot's tool at known poses), so every detected corner is a
   known world point; one ``cv2.solvePnP`` (+ ``solvePnPRefineLM``) over all views' points gives
   the camera's world → camera R, t.

Pixel convention: OpenCV's (pixel centres at integers), as :mod:`mjmanip.vision.calibration` —
so the estimate is compared with :meth:`mjmanip.vision.cameras.Camera.calibration` directly (its K
already carries the −0.5 px offset). The renderer's image rows are top-down (``mujoco.Renderer``).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .calibration import CameraCalibration
from .cameras import CameraRig

__all__ = ["Board", "BoardView", "CameraEstimate", "board_scene_xml", "board_poses", "render_observations",
           "projected_observations", "calibrate_camera", "calibrate_rig", "calibration_errors", "write_opencv_yaml",
           "read_opencv_yaml", "SOURCES"]

#: Where the corners come from: rendered and detected, or the closed-form projection.
SOURCES = ("rendered", "closed-form")


@dataclass(frozen=True)
class Board:
    """A ChArUco board: ``squares`` (columns, rows), ``square_m`` and ``marker_m`` side lengths (m),
    an OpenCV predefined ``dictionary``, ``texels_per_square`` of its texture, ``thickness_m``."""

    squares: tuple[int, int] = (9, 6)
    square_m: float = 0.035
    marker_m: float = 0.026
    dictionary: str = "DICT_5X5_100"
    texels_per_square: int = 64
    thickness_m: float = 0.003

    def __post_init__(self) -> None:
        sx, sy = self.squares
        if not (int(sx) == sx >= 3 and int(sy) == sy >= 3):
            raise ValueError(f"Board: squares must be two integers >= 3, got {self.squares}")
        if not (0 < self.marker_m < self.square_m):
            raise ValueError(f"Board: need 0 < marker_m < square_m, got {self.marker_m}, {self.square_m}")
        import cv2

        if not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(f"Board: unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_5X5_100)")

    def cv_board(self):
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(tuple(int(v) for v in self.squares), self.square_m, self.marker_m, d)

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares[0] * self.square_m, self.squares[1] * self.square_m

    @property
    def corners(self) -> np.ndarray:
        """The inner chessboard corners in the board frame (x right, y down in the board's image,
        z into the board; origin at the board's top-left corner), (N, 3) m, in OpenCV's id order."""
        return np.asarray(self.cv_board().getChessboardCorners(), float).reshape(-1, 3)

    def image(self) -> np.ndarray:
        """The board's texture (grey, uint8), exactly the board's face."""
        s = int(self.texels_per_square)
        return self.cv_board().generateImage((self.squares[0] * s, self.squares[1] * s), marginSize=0, borderBits=1)


@dataclass(frozen=True)
class BoardView:
    """One view: the camera's index in the rig, the board's pose in the world (``R_wb``, ``p_wb``:
    x_world = R_wb x_board + p_wb), the detected corners' ids, their board points (N, 3) and image
    points (N, 2, OpenCV px)."""

    camera: int
    R_wb: np.ndarray
    p_wb: np.ndarray
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    object_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    image_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def world_points(self) -> np.ndarray:
        return self.object_points @ self.R_wb.T + self.p_wb


@dataclass(frozen=True)
class CameraEstimate:
    """A camera's estimated calibration (:class:`~mjmanip.vision.calibration.CameraCalibration`),
    ``calibrateCamera``'s reprojection RMS, the RMS of all world points through the final pose, and
    the number of views and corners used."""

    calibration: CameraCalibration
    rms_px: float
    world_rms_px: float
    views: int
    corners: int


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def board_scene_xml(rig: CameraRig, board: Board = Board()) -> tuple[str, dict]:
    """An MJCF scene with ``rig``'s cameras and ``board`` on a mocap body named ``board`` (no robot:
    the cameras are calibrated on their own), and its assets (the texture PNG) for
    ``mujoco.MjModel.from_xml_string(xml, assets)``."""
    import cv2

    ok, png = cv2.imencode(".png", board.image())
    if not ok:  # pragma: no cover
        raise RuntimeError("board_scene_xml: could not encode the board texture")
    W, H = board.size_m
    t = board.thickness_m
    verts = [(0, 0, 0), (W, 0, 0), (W, H, 0), (0, H, 0), (0, 0, t), (W, 0, t), (W, H, t), (0, H, t)]
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)] * 2  # texture row 0 at the board's top (y = 0), measured
    faces = [(0, 3, 2), (0, 2, 1), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5), (2, 3, 7),
             (2, 7, 6), (3, 0, 4), (3, 4, 7)]  # the board's face (z = 0) faces −z
    cams = "".join(ET.tostring(e, encoding="unicode") for e in rig.elements())
    ow, oh = rig.max_resolution
    xml = f"""<mujoco model="charuco_calibration">
  <visual><global offwidth="{ow}" offheight="{oh}"/>
    <headlight ambient=".5 .5 .5" diffuse=".5 .5 .5" specular="0 0 0"/></visual>
  <asset>
    <texture name="board" type="2d" file="board.png"/>
    <material name="board" texture="board" specular="0" shininess="0"/>
    <mesh name="board" vertex="{_fmt(verts)}" texcoord="{_fmt(uv)}" face="{_fmt(faces)}"/>
  </asset>
  <worldbody>{cams}
    <body name="board" mocap="true"><geom type="mesh" mesh="board" material="board" contype="0" conaffinity="0"/></body>
  </worldbody>
</mujoco>"""
    return xml, {"board.png": png.tobytes()}


def board_poses(rig: CameraRig, n: int, board: Board = Board(), *, seed: int = 0, depth_m=(1.2, 1.7),
                tilt_deg=(20.0, 50.0), margin_px: float = 20.0) -> list[BoardView]:
    """``n`` board poses per camera of ``rig`` (module docstring, step 2), as views without corners."""
    if int(n) != n or n < 3:
        raise ValueError(f"board_poses: need at least 3 poses per camera (calibrateCamera), got {n!r}")
    rng = np.random.default_rng(seed)
    W, H = board.size_m
    centre = np.array([W / 2, H / 2, 0.0])
    corners = np.array([[0, 0, 0], [W, 0, 0], [W, H, 0], [0, H, 0]], float)
    views = []
    for k, cam in enumerate(rig):
        cal = cam.calibration()
        Kinv = np.linalg.inv(cal.K)
        w, h = cal.resolution
        made = 0
        for _ in range(5000 * n):
            if made == n:
                break
            uv = rng.uniform([0.2 * w, 0.25 * h], [0.8 * w, 0.75 * h])
            ray = Kinv @ [uv[0], uv[1], 1.0]
            x_c = ray / ray[2] * rng.uniform(*depth_m)
            axis_angle = rng.uniform(0, 2 * math.pi)
            tilt = math.radians(rng.uniform(*tilt_deg)) * np.array([math.cos(axis_angle), math.sin(axis_angle), 0.0])
            roll = math.radians(rng.uniform(-20, 20))
            R_cb = Rotation.from_rotvec(tilt).as_matrix() @ Rotation.from_rotvec([0, 0, roll]).as_matrix()
            p_cb = x_c - R_cb @ centre
            pix = cal.K @ (corners @ R_cb.T + p_cb).T
            pix = (pix[:2] / pix[2]).T
            if np.all(pix > margin_px) and np.all(pix < np.array([w, h]) - margin_px):
                R_wb = cal.R.T @ R_cb
                views.append(BoardView(k, R_wb, cal.R.T @ (p_cb - cal.t)))
                made += 1
        if made < n:
            raise ValueError(f"board_poses: could not place {n} boards fully inside camera {cam.name}'s image; "
                             "use a smaller board or a larger depth range")
    return views


def _with_corners(view: BoardView, ids, image_points, board: Board, noise_px: float, rng) -> BoardView:
    ids = np.asarray(ids, int).ravel()
    pts = np.asarray(image_points, float).reshape(-1, 2)
    if noise_px > 0:
        pts = pts + rng.normal(scale=noise_px, size=pts.shape)
    return BoardView(view.camera, view.R_wb, view.p_wb, ids, board.corners[ids], pts)


def render_observations(rig: CameraRig, views: list[BoardView], board: Board = Board(), *, noise_px: float = 0.0,
                        seed: int = 0) -> list[BoardView]:
    """Render every view with MuJoCo and detect the board's corners (module docstring, step 3)."""
    import cv2
    import mujoco

    from . import gl

    gl.require_rendering()
    xml, assets = board_scene_xml(rig, board)
    model = mujoco.MjModel.from_xml_string(xml, assets=assets)
    data = mujoco.MjData(model)
    detector = cv2.aruco.CharucoDetector(board.cv_board())
    rng = np.random.default_rng(seed)
    renderers = {}
    out = []
    try:
        for v in views:
            cam = rig[v.camera]
            if v.camera not in renderers:
                renderers[v.camera] = mujoco.Renderer(model, height=cam.resolution[1], width=cam.resolution[0])
            data.mocap_pos[0] = v.p_wb
            data.mocap_quat[0] = Rotation.from_matrix(v.R_wb).as_quat(scalar_first=True)
            mujoco.mj_forward(model, data)
            ren = renderers[v.camera]
            ren.update_scene(data, camera=cam.name)
            gray = cv2.cvtColor(ren.render(), cv2.COLOR_RGB2GRAY)
            cc, ci, _, _ = detector.detectBoard(gray)
            if ci is None or len(ci) < 6:
                continue  # a view without a usable detection is dropped, as a person would
            out.append(_with_corners(v, ci, cc, board, noise_px, rng))
    finally:
        for r in renderers.values():
            r.close()
    return out


def projected_observations(rig: CameraRig, views: list[BoardView], board: Board = Board(), *, noise_px: float = 0.0,
                           seed: int = 0) -> list[BoardView]:
    """The views' corners by closed-form projection through ``rig`` (+ Gaussian noise σ ``noise_px``)."""
    rng = np.random.default_rng(seed)
    ids = np.arange(len(board.corners))
    out = []
    for v in views:
        cal = rig[v.camera].calibration()
        out.append(_with_corners(v, ids, cal.project(board.corners @ v.R_wb.T + v.p_wb), board, noise_px, rng))
    return out


def calibrate_camera(views: list[BoardView], resolution: tuple[int, int], name: str) -> CameraEstimate:
    """One camera's intrinsics and world pose from its views (module docstring, steps 4–5)."""
    import cv2

    if len(views) < 3:
        raise ValueError(f"calibrate_camera({name}): need at least 3 views with detected corners, got {len(views)}")
    obj = [v.object_points.astype(np.float32) for v in views]
    img = [v.image_points.astype(np.float32) for v in views]
    flags = cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, tuple(int(r) for r in resolution), None, None, flags=flags,
                                             criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))
    dist = np.asarray(dist, float).ravel()[:5]
    Xw = np.concatenate([v.world_points for v in views])
    uv = np.concatenate([v.image_points for v in views])
    ok, rvec, tvec = cv2.solvePnP(Xw, uv, K, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:  # pragma: no cover
        raise RuntimeError(f"calibrate_camera({name}): solvePnP failed")
    rvec, tvec = cv2.solvePnPRefineLM(Xw, uv, K, dist, rvec, tvec,
                                      criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-14))
    proj, _ = cv2.projectPoints(Xw, rvec, tvec, K, dist)
    world_rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - uv) ** 2, axis=1))))
    R = Rotation.from_rotvec(np.ravel(rvec)).as_matrix()
    arrays = [np.array(K, float), R, np.ravel(tvec).astype(float), dist]
    for a in arrays:
        a.setflags(write=False)
    cal = CameraCalibration(name, arrays[0], arrays[1], arrays[2], tuple(int(r) for r in resolution), arrays[3])
    return CameraEstimate(cal, float(rms), world_rms, len(views), int(len(uv)))


def calibrate_rig(rig: CameraRig, *, poses: int = 40, board: Board = Board(), source: str = "rendered",
                  noise_px: float = 0.0, seed: int = 0, plan_rig: CameraRig | None = None) -> dict[str, CameraEstimate]:
    """Calibrate every camera of ``rig`` (the cameras as they are) from ``poses`` board views each,
    rendered or closed-form (``source``, :data:`SOURCES`); the poses planned with ``plan_rig``
    (default ``rig``). Returns the estimates by camera name, in rig order."""
    if source not in SOURCES:
        raise ValueError(f"calibrate_rig: source must be one of {', '.join(SOURCES)}, got {source!r}")
    if not (math.isfinite(noise_px) and noise_px >= 0):
        raise ValueError(f"calibrate_rig: noise_px must be a finite number >= 0, got {noise_px!r}")
    views = board_poses(plan_rig or rig, poses, board, seed=seed)
    observe = render_observations if source == "rendered" else projected_observations
    seen = observe(rig, views, board, noise_px=noise_px, seed=seed + 1)
    return {cam.name: calibrate_camera([v for v in seen if v.camera == k], cam.resolution, cam.name)
            for k, cam in enumerate(rig)}


def calibration_errors(estimate: CameraCalibration, truth: CameraCalibration) -> dict:
    """Estimate − truth: focal lengths (relative), principal point (px), optical centre (mm),
    orientation (the angle of R_est R_trueᵀ, degrees)."""
    K, Kt = estimate.K, truth.K
    dR = estimate.R @ truth.R.T
    angle = math.degrees(Rotation.from_matrix(dR).magnitude())
    return {"fx_rel": float(K[0, 0] / Kt[0, 0] - 1), "fy_rel": float(K[1, 1] / Kt[1, 1] - 1),
            "cx_px": float(K[0, 2] - Kt[0, 2]), "cy_px": float(K[1, 2] - Kt[1, 2]),
            "position_mm": float(1e3 * np.linalg.norm(estimate.position - truth.position)),
            "rotation_deg": float(angle)}


def write_opencv_yaml(path, estimate: CameraEstimate, errors: dict | None = None) -> None:
    """One camera's calibration as OpenCV FileStorage YAML (``camera_matrix``,
    ``distortion_coefficients``, ``R``, ``t``, ``rvec``, ``image_width``/``image_height``,
    ``reprojection_rms_px``; the errors against the true camera when given)."""
    import cv2

    cal = estimate.calibration
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
    try:
        fs.write("camera_name", cal.name)
        fs.write("image_width", int(cal.resolution[0]))
        fs.write("image_height", int(cal.resolution[1]))
        fs.write("camera_matrix", np.array(cal.K))
        fs.write("distortion_coefficients", np.array(cal.dist).reshape(1, -1))
        fs.write("R", np.array(cal.R))
        fs.write("t", np.array(cal.t).reshape(3, 1))
        fs.write("rvec", np.array(cal.rvec).reshape(3, 1))
        fs.write("reprojection_rms_px", float(estimate.rms_px))
        fs.write("world_reprojection_rms_px", float(estimate.world_rms_px))
        for k, v in (errors or {}).items():
            fs.write(f"error_{k}", float(v))
    finally:
        fs.release()


def read_opencv_yaml(path) -> CameraCalibration:
    """A calibration written by :func:`write_opencv_yaml`."""
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise ValueError(f"read_opencv_yaml: cannot open {path}")
        arrays = [np.array(fs.getNode(k).mat(), float) for k in ("camera_matrix", "R", "t", "distortion_coefficients")]
        K, R, t, dist = arrays[0], arrays[1], arrays[2].ravel(), arrays[3].ravel()
        res = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
        return CameraCalibration(fs.getNode("camera_name").string(), K, R, t, res, dist)
    finally:
        fs.release()
