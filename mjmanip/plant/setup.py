"""One robot made ready to servo a task (steps 3 of :mod:`mjmanip.pipeline`): IK through the
waypoints, motor terms, the two cameras by the thesis' placement rule, the scene, the gain transfer,
the indices at the task poses, the image goals. docs/pipeline.md explains every decision."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import mujoco
import numpy as np

from ..control.gains import THESIS_GAINS, Gains
from ..control.observer_pid import rotation_assumed
from ..design.evaluator import evaluate_robot
from ..design.reach import REACH_TOLERANCE_M, REACH_TOLERANCE_RAD
from ..kinematics.ik import IKSolver
from ..kinematics.index_evaluator import IndexEvaluator
from ..kinematics.indices import HOMOGENIZED_INDICES, THESIS_INDICES
from ..kinematics.site import SiteKinematics
from ..model import crs_a465 as crs
from ..model.dh import DHRobot
from ..model.markers import ToolMarkers
from ..model.mjcf import MARKER_RADIUS
from ..util.checks import choice, number
from ..servo.metrics import SETTLING_BAND_PX
from ..vision.cameras import THESIS_FOCAL_LENGTH, CameraRig
from ..vision.features import ImageFeatures, image_point
from ..vision.sensors import MEASUREMENTS
from ..vision.thesis_model import reach, thesis_placement
from .motors import CRS_PLANT, MotorChoice, MotorScaling, crs_motors, scaled_crs_motors
from .pose import (loop_map, marker_goals, marker_visibility, mounting_extent, pose_chain, pose_markers, relative_weight,
                   transfer_joint_gains)

__all__ = ["PREDEFINED", "TOLERANCE_PX", "TOLERANCE_RAD", "NULL_SAG", "marker_radius", "fit_rig", "scene_xml", "image_jacobian", "loop_gain",
           "reference_loop_gain", "transfer_gains", "crs_task", "ik_chain", "RobotSetup", "image_goals", "prepare"]

#: The thesis' predefined robots per task kind ([D] Tables 4.2.2–4.2.4 for the weld line,
#: 4.4.23 for the tube weld).
PREDEFINED = {"position": ("angular3", "scara", "angular6"), "pose": ("fanuc_arc_mate_100",)}
#: A waypoint is reached when the measured image point stays this close to its goal (px) — the
#: settling band of docs/control.md.
TOLERANCE_PX = SETTLING_BAND_PX
#: ... and, for pose tasks, the tool orientation this close to the waypoint's (rad).
TOLERANCE_RAD = math.radians(2.0)
#: Gravity sag allowed by the null-space hold (rad for revolute joints, m for prismatic ones).
NULL_SAG = 0.01



# --------------------------------------------------------------------------------------------
def marker_radius(robot: DHRobot) -> float:
    """Marker radius scaled with the robot: 10 mm (:data:`mjmanip.model.mjcf.MARKER_RADIUS`, the CRS A465's)
    × reach / the CRS's reach, so it covers a similar part of the images under the placement rule."""
    return MARKER_RADIUS * reach(robot) / reach(CRS_PLANT)


def fit_rig(robot: DHRobot, q0, points: np.ndarray, marker_r: float, *, margin: float = 0.1,
            lens_fraction: float = 1.0, **placement) -> tuple[CameraRig, dict]:
    """The thesis' two cameras placed for ``robot`` starting at ``q0`` (:func:`thesis_placement`),
    with the longest lens (≤ the thesis' 12 mm) that keeps every point of ``points`` (and the
    marker around it) inside both images with ``margin`` of each half-image to spare.

    The placement rule fixes the positions (camera one centred on the start, camera two at
    o_c22 = 0, both "a bit more than one metre" beyond the reach); the lens is not part of the rule:
    for a task off the base's xz-plane (the weld line spans y = 1…3 m) the thesis' lens cannot see it.
    Projections scale linearly with the focal length, so one scale factor fits. ``lens_fraction``
    (0, 1] takes that fraction of the fitted lens: a wider view, smaller image steps, the same
    cameras (co-design chooses it, :mod:`mjmanip.codesign`).
    """
    lens_fraction = number(lens_fraction, "lens_fraction", where="fit_rig", positive=True, maximum=1.0,
                           what="a fraction in (0, 1] of the longest lens that keeps the task in view")
    rig = thesis_placement(robot, q0, **placement)
    pts = np.atleast_2d(np.asarray(points, float))[:, :3]
    worst = 0.0
    for cam in rig:
        d = cam.depth(pts)
        if np.any(d <= 0):
            raise ValueError(f"fit_rig: a waypoint is behind camera {cam.name}")
        uv = cam.project(pts)
        r = cam.focal_pixels * marker_r / d
        (W, H), (cx, cy) = cam.resolution, cam.principal_point
        worst = max(worst, float(np.max((np.abs(uv[:, 0] - cx) + r) / ((1 - margin) * W / 2))),
                    float(np.max((np.abs(uv[:, 1] - cy) + r) / ((1 - margin) * H / 2))))
    lens = lens_fraction * THESIS_FOCAL_LENGTH / max(worst, 1.0)
    if lens != THESIS_FOCAL_LENGTH:
        rig = thesis_placement(robot, q0, focal_length=lens, **placement)
    return rig, {"focal_length_mm": 1e3 * lens, "thesis_focal_length_mm": 1e3 * THESIS_FOCAL_LENGTH,
                 "fill": min(worst, 1.0) if worst <= 1 else 1.0, "positions_m": [c.image_plane_point.tolist() for c in rig],
                 "focal_px": rig[0].focal_pixels, "margin": margin, "lens_fraction": lens_fraction,
                 "clearance_m": placement.get("clearance", 1.089)}


def scene_xml(robot: DHRobot, rig: CameraRig, marker_r: float, *, floor_z: float | None = None,
              markers: ToolMarkers | None = None) -> str:
    """The servo scene: ``robot`` (with its motors), the rig's cameras and the tool's marker(s)
    (``markers``: a multi-marker tool, else one marker of radius ``marker_r``), MJCF text.

    Visual link capsules get half the marker's radius (they carry no mass: visual geoms have
    density 0), so the forearm does not hide the marker from camera two; the floor sits one reach
    below the base.
    """
    base_z = float(robot.base[2, 3])
    fz = base_z - reach(robot) - 2 * marker_r if floor_z is None else floor_z
    return rig.to_mjcf(robot, marker_radius=marker_r, link_radius=0.5 * marker_r, floor_z=fz,
                       markers=markers)


# --------------------------------------------------------------------------------------------
# gain transfer
# --------------------------------------------------------------------------------------------
def image_jacobian(rig: CameraRig, x: np.ndarray) -> np.ndarray:
    """∂(y1, y2, y3)/∂x at the world point ``x`` (px/m): camera one's (u, v), camera two's v."""
    return np.vstack([rig[0].image_jacobian(x), rig[1].image_jacobian(x)[1:2]])


def loop_gain(robot: DHRobot, q, rig: CameraRig, *, theta1_assumed: float = 0.0) -> float:
    """The image-space velocity gain per unit Kp at ``q``: κ = tr(M_y J_p D⁻¹ J_pᵀ R_θ'ᵀ)/3.

    With the law τ = −Kp J_pᵀ R_θ'ᵀ s0 and a plant dominated by its joint damping D (the CRS A465's
    mechanical time constants are 0.08–0.34 s, far below the loop's), the image velocity is
    ẏ = M_y J_p q̇ ≈ −Kp M_y J_p D⁻¹ J_pᵀ R_θ'ᵀ s0, M_y the cameras' image Jacobian
    (:func:`image_jacobian`). κ (px·s/(N·s)… per px/s) is the mean eigenvalue of that map without Kp.
    """
    q = np.asarray(q, float)
    kin = SiteKinematics(robot)
    x, Jp = kin.position(q), kin.position_jacobian(q)
    D = np.array([l.damping for l in robot.links])
    if np.any(D <= 0):
        raise ValueError(f"loop_gain: {robot.name} needs joint damping > 0 on every joint (its motor terms)")
    G = image_jacobian(rig, x) @ Jp @ np.diag(1.0 / D) @ Jp.T @ rotation_assumed(theta1_assumed).T
    return float(np.trace(G) / 3.0)


@lru_cache(maxsize=1)
def reference_loop_gain() -> float:
    """κ of the loop the thesis' gains were tuned on: the CRS A465 (thesis plant) at home with the
    Table 4.3 cameras (test one)."""
    return loop_gain(CRS_PLANT, crs.Q_HOME, CameraRig.thesis())


def transfer_gains(kappa: float, gains: Gains = THESIS_GAINS) -> tuple[Gains, float]:
    """The thesis gains for a loop whose image-space gain per unit Kp is ``kappa``: Kp scaled by
    κ_ref / κ so that Kp·κ equals test one's (every other gain is in image space — px, 1/s — and is
    kept). Returns (gains, factor)."""
    if not (math.isfinite(kappa) and kappa > 0):
        raise ValueError(f"transfer_gains: the loop gain must be positive, got {kappa} (is J_p singular at the "
                         "start, or the cameras' image Jacobian degenerate?)")
    factor = reference_loop_gain() / kappa
    return gains.scaled(k_p=factor), factor


# --------------------------------------------------------------------------------------------
# the task for the CRS A465, IK
# --------------------------------------------------------------------------------------------
def _reachable(robot: DHRobot, waypoints: np.ndarray, *, n_starts: int = 16) -> bool:
    ik = IKSolver(robot)
    return all(ik.solve(p, n_starts=n_starts).position_error <= REACH_TOLERANCE_M for p in waypoints)


def crs_task(waypoints: np.ndarray, reference: DHRobot) -> tuple[np.ndarray, dict]:
    """The task for the CRS A465 (positions; a pose task's orientations are kept but the 3-joint
    CRS cannot follow them).

    As given if every waypoint lies within 80 % of the CRS's reach of its shoulder (and IK reaches
    it); otherwise scaled about the ``reference`` robot's base (the robot the task was set for) by
    s = CRS reach / reference reach onto the CRS base — the task as it sits relative to the robot's
    size — then raised so the waypoints' mean height is the CRS's home tool height (0.305 m, where
    the thesis' experiments work; below the shoulder its forearm hides the marker from camera two).
    """
    W = np.array(waypoints, float)
    dist = np.linalg.norm(W[:, :3] - CRS_PLANT.base[:3, 3], axis=1)
    if np.all(dist <= 0.8 * reach(CRS_PLANT)) and _reachable(CRS_PLANT, W[:, :3]):
        return W, {"transform": "none (within 80 % of the CRS's reach as given)", "scale": 1.0, "offset_m": [0, 0, 0]}
    s = reach(CRS_PLANT) / reach(reference)
    P = CRS_PLANT.base[:3, 3] + s * (W[:, :3] - reference.base[:3, 3])
    dz = float(CRS_PLANT.fk(crs.Q_HOME)[2, 3] - P[:, 2].mean())
    P[:, 2] += dz
    W[:, :3] = P
    return W, {"transform": f"scaled by s = {s:.4f} (CRS reach / {reference.name} reach) about the {reference.name}'s "
                            f"base onto the CRS base, raised by {dz:+.4f} m to the CRS home tool height",
               "scale": s, "offset_m": [0.0, 0.0, dz], "reference_robot": reference.name}


def ik_chain(robot: DHRobot, waypoints: np.ndarray, q_first, *, n_starts: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """IK through the waypoints from ``q_first`` at the first one, each warm-started from the
    previous solution (so a redundant arm moves little in its null space). Returns (Q, errors m)."""
    ik = IKSolver(robot)
    # unlimited revolute joints: the solver returns angles modulo 2π; take the turn nearest the
    # previous solution, or the joint-space reference would ask for a full revolution
    free = np.array([l.is_revolute and l.qlim is None for l in robot.links])

    def unwrap(q, prev):
        q = np.array(q, float)
        q[free] = prev[free] + (q[free] - prev[free] + np.pi) % (2 * np.pi) - np.pi
        return q

    Q, err = [np.asarray(q_first, float)], []
    r = ik.solve(waypoints[0], q0=Q[0], n_starts=1)
    err.append(r.position_error)
    Q[0] = unwrap(r.q, Q[0])
    for p in waypoints[1:]:
        r = ik.solve(p, q0=Q[-1], n_starts=n_starts)
        Q.append(unwrap(r.q, Q[-1]))
        err.append(r.position_error)
    return np.array(Q), np.array(err)


# --------------------------------------------------------------------------------------------
# one robot, ready to servo
# --------------------------------------------------------------------------------------------
@dataclass
class RobotSetup:
    """Everything :func:`servo_waypoints` needs for one robot, and what the report says about it.

    ``refused`` is None, or why this robot is not servoed (fewer than 3 joints, a waypoint out of
    reach, the marker hidden at every IK branch). ``reached`` / ``miss_m``: whether the IK reaches
    every waypoint, and by how much it misses each (m; None for a robot with fewer than 3 joints).
    ``markers`` / ``features``: the tool's markers and the law's features — one marker and the
    thesis' y, or for a pose task the triad and its 12 stacked features (:mod:`mjmanip.plant.pose`);
    ``hidden`` then says, per waypoint, which markers the cameras do not see (the law runs on the
    rest) and whether the rest still determine the pose. ``measurement``: the measurement it was
    prepared for (:data:`mjmanip.vision.sensors.MEASUREMENTS`; ``"rendered"`` checked that the
    cameras see the marker(s) at every waypoint).
    """

    name: str
    label: str
    role: str
    robot: DHRobot
    waypoints: np.ndarray
    task_note: dict
    orientation: bool = False
    refused: str | None = None
    Q: np.ndarray | None = None
    ik_error: np.ndarray | None = None
    branch: str = ""
    robot_m: DHRobot | None = None
    motors: MotorScaling | None = None
    marker_r: float = MARKER_RADIUS
    rig: CameraRig | None = None
    camera: dict = field(default_factory=dict)
    xml: str = ""
    gains: Gains = THESIS_GAINS
    gain_factor: float = 1.0
    kappa: float = float("nan")
    k_null: np.ndarray | None = None
    d_null: np.ndarray | None = None
    goals_px: np.ndarray | None = None
    reached: bool | None = None
    reached_per_pose: np.ndarray | None = None
    miss_m: np.ndarray | None = None
    indices: dict = field(default_factory=dict)
    rows_label: str = ""
    index_lengths: dict = field(default_factory=dict)
    mixed_units: bool = False
    visibility: list = field(default_factory=list)
    occluded: bool = False
    measurement: str = ""
    markers: ToolMarkers | None = None
    features: ImageFeatures = field(default_factory=ImageFeatures)
    hidden: list = field(default_factory=list)
    k_p_factors: np.ndarray | None = None
    loop_modes: dict | None = None
    relative_weight: float = 1.0


def _visible_chain(model: mujoco.MjModel, rig: CameraRig, Q: np.ndarray) -> list[str]:
    """Per configuration: "11" when both cameras see the marker (rendered, segmented), "10", …"""
    vis = marker_visibility(model, rig, ["ee_marker"], Q)[:, :, 0]
    return ["".join("1" if v else "0" for v in p) for p in vis]


def _point_chain(s: RobotSetup, geometry: mujoco.MjModel, chains: list, W_ik: np.ndarray):
    """The first IK chain along which both cameras see the one marker at every waypoint, or None
    (``s`` refused and marked occluded)."""
    robot = s.robot
    for c in chains:
        Q, err = c[1] if c[1] is not None else ik_chain(robot, W_ik, c[2])
        vis = _visible_chain(geometry, s.rig, Q)
        s.visibility.append({"branch": c[0], "visible": vis})
        if all(v == "11" for v in vis):
            return c[0], Q, err
    hidden = sorted({("camera one" if v[0] == "0" else "camera two") for c in s.visibility
                     for v in c["visible"] if v != "11"})
    s.refused = (f"the robot hides the marker from {' and '.join(hidden)} at some waypoint on every IK "
                 f"branch tried ({len(s.visibility)}; per waypoint, 1 = seen by camera one/two: "
                 f"{[''.join(v['visible']) for v in s.visibility]})")
    s.occluded = True
    return None


def image_goals(rig: CameraRig, points: np.ndarray) -> np.ndarray:
    """The image point y [V 2.49] of each Cartesian point (k, 3+) through the rig's projection."""
    p = np.atleast_2d(points)[:, :3]
    return image_point(np.stack([rig[0].project(p), rig[1].project(p)], axis=1))


def prepare(name: str, label: str, role: str, robot: DHRobot, waypoints: np.ndarray, *, task_note: dict | None = None,
            measurement: str = "rendered", own_motors: bool = False, n_starts: int = 16,
            cameras: dict | None = None, motors: MotorChoice | None = None) -> RobotSetup:
    """Steps 3 of the pipeline for one robot (see the module docstring); never raises for a robot
    that cannot do the task — ``refused`` says why. ``cameras``: keywords of :func:`fit_rig` beyond
    the placement rule's defaults (``clearance``, ``lens_fraction``), e.g. a co-design's. ``motors``:
    a design's :class:`MotorChoice` on top of the CRS-motor rule (the robot carries its motors' mass
    from the start: IK, indices and servo all see it).
    ``measurement``: ``"rendered"`` (the cameras must see the marker(s) at every waypoint: other IK
    branches are tried) or ``"closed-form"`` (:data:`mjmanip.vision.sensors.MEASUREMENTS`)."""
    choice(measurement, "measurement", MEASUREMENTS, where="prepare")
    if motors is not None:
        if own_motors:
            raise ValueError("prepare: motors (a MotorChoice) and own_motors=True exclude each other")
        robot = motors.with_masses(robot)
    W = np.asarray(waypoints, float)
    pose_task = W.shape[1] == 6
    s = RobotSetup(name, label, role, robot, W, dict(task_note or {}))
    if robot.n < 3:
        s.refused = (f"{robot.n} joints: the thesis controller servoes a 3-D image point (y1, y2, y3) and needs "
                     "at least 3 joints")
        return s
    s.orientation = pose_task and robot.n >= 6
    W_ik = W if s.orientation else W[:, :3]
    if pose_task and not s.orientation:
        s.task_note["orientation"] = f"not controlled: {robot.n} joints cannot follow the tool orientation (positions only)"
    ev = _check_reach(s, robot, W_ik, n_starts)
    if ev is None:
        return s
    chosen = _choose_chain(s, robot, W, W_ik, ev, measurement, n_starts, cameras)
    if chosen is None:
        return s
    s.branch, s.Q, s.ik_error = chosen
    s.measurement = measurement
    _motors_and_gains(s, robot, W, own_motors, motors)
    _task_indices(s, robot)
    return s


def _check_reach(s: RobotSetup, robot: DHRobot, W_ik: np.ndarray, n_starts: int):
    """The robot's evaluation on the task (best-index IK branch per waypoint), or None with
    ``s.refused`` saying which waypoints are out of reach (:mod:`mjmanip.design.reach`)."""
    ev = evaluate_robot(robot, W_ik, branch="best", n_starts=n_starts)
    s.reached_per_pose, s.miss_m = ev.reached[0].copy(), ev.position_error[0].copy()
    s.reached = bool(np.all(s.reached_per_pose))
    if s.reached:
        return ev
    bad = np.flatnonzero(~s.reached_per_pose)
    s.refused = (f"out of reach (tolerance {REACH_TOLERANCE_M:g} m, {REACH_TOLERANCE_RAD:g} rad): the IK misses " + ", ".join(
        f"waypoint {int(i) + 1} by {s.miss_m[i]:.3g} m" + (f" and {ev.orientation_error[0, i]:.3g} rad"
                                                          if s.orientation and ev.orientation_error[0, i] > 0 else "")
        for i in bad))
    return None


def _choose_chain(s: RobotSetup, robot: DHRobot, W, W_ik, ev, measurement: str, n_starts: int, cameras):
    """The cameras (:func:`fit_rig`), the tool's markers for a pose task, and the IK chain through the
    waypoints: the design's best-index branch at waypoint 1, warm-started along the task — with
    rendered cameras the first of the branches whose marker(s) both cameras see at every waypoint
    (None, with ``s.refused`` set, when none does). Returns (branch note, Q, IK errors)."""
    chains = [("best-index IK branch at waypoint 1 (as the design evaluates it), warm-started along the task",
               ik_chain(robot, W_ik, ev.q[0, 0]))]
    s.marker_r = marker_radius(robot)
    extent = mounting_extent(s.marker_r) if s.orientation else 0.0  # the lens keeps any mounting's markers in view
    s.rig, s.camera = fit_rig(robot, chains[0][1][0][0], W[:, :3], max(s.marker_r, extent), **dict(cameras or {}))
    if s.orientation:  # the tool's pose from the images: three markers (the untilted triad unless pose_chain mounts it)
        s.markers, s.camera["marker_mounting"] = pose_markers(s.marker_r)[0]
        s.features = ImageFeatures(s.markers.k, 2)
    if measurement == "rendered":  # the marker(s) must be seen at every waypoint: try the other branches
        others = [sol for sol in IKSolver(robot).solve(W_ik[0], n_starts=n_starts, all_branches=True).solutions
                  if not np.allclose(sol.q, chains[0][1][0][0], atol=1e-4)]
        why = ("the (mounting, branch) pairs ranked by occlusion and marker separation" if s.markers is not None
               else "the best-index branch hides the marker")
        for k, sol in enumerate(others[:8]):
            chains.append((f"IK branch {k + 1} of the {len(others)} other branches at waypoint 1 (least residual "
                           f"first; {why}), warm-started along the task", None, sol.q))
        if s.markers is not None:
            return pose_chain(s, robot, lambda m: mujoco.MjModel.from_xml_string(
                scene_xml(robot, s.rig, s.marker_r, markers=m)), chains, W_ik, ik_chain)
        return _point_chain(s, mujoco.MjModel.from_xml_string(scene_xml(robot, s.rig, s.marker_r)), chains, W_ik)
    return (chains[0][0], *chains[0][1])


def _motors_and_gains(s: RobotSetup, robot: DHRobot, W, own_motors: bool, motors: MotorChoice | None = None) -> None:
    """The motor terms (the robot's own, or the CRS A465's scaled, :func:`scaled_crs_motors`), the
    scene, the gains (the transfer to test one's loop gain; per joint for the markers' law) with the
    null-space hold, and the image goals."""
    if own_motors:
        s.robot_m, s.motors = robot, crs_motors(robot)
    else:
        s.robot_m, s.motors = scaled_crs_motors(robot, s.Q, choice=motors)
    s.xml = scene_xml(s.robot_m, s.rig, s.marker_r, markers=s.markers)
    D = np.array([l.damping for l in s.robot_m.links])
    if s.markers is not None:  # the law on the stacked features: no joint-space term, Kp per joint
        s.relative_weight, _ = relative_weight(s.robot_m, s.Q[0], s.rig, s.markers, s.features)
        A = loop_map(s.robot_m, s.Q[0], s.rig, s.markers, s.features, s.relative_weight)
        s.gains, s.k_p_factors, s.loop_modes = transfer_joint_gains(A, reference_loop_gain())
        s.kappa = float(np.mean(np.diag(A)))
        s.gain_factor = float(np.exp(np.mean(np.log(s.k_p_factors))))  # geometric mean, for the tables
        s.k_null = s.d_null = np.zeros(robot.n)
        s.goals_px = marker_goals(s.rig, s.markers, W, s.features)
    else:
        s.kappa = loop_gain(s.robot_m, s.Q[0], s.rig)
        s.gains, s.gain_factor = transfer_gains(s.kappa)
        s.k_null = np.maximum(s.motors.moment / NULL_SAG, 2.0 * D)
        s.d_null = np.maximum(0.0, 2.0 * np.sqrt(s.k_null * np.diag(SiteKinematics(s.robot_m).mass_matrix(s.Q[0])))
                              - D)
        s.goals_px = image_goals(s.rig, W)


def _task_indices(s: RobotSetup, robot: DHRobot) -> None:
    """The indices at the chosen configurations, raw and homogenised."""
    rows = "pose" if s.orientation else "position"
    rep = IndexEvaluator(robot, rows=rows, indices=THESIS_INDICES + HOMOGENIZED_INDICES).evaluate(s.Q)
    s.indices, s.rows_label, s.mixed_units = rep.as_dict(), rep.rows_label, rep.mixed_units
    s.index_lengths = {"cn_h": rep.lengths["cn_h"].describe(), "J_bar": rep.lengths["km_h"].describe()}
