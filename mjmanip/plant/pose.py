"""Pose tasks servoed from the images (the pipeline's step 3 for a robot that orients the tool).

* the tool's markers — :func:`pose_markers` (the triad of :meth:`ToolMarkers.triad`, half the
  one-marker radius, in the mountings the search tries), :func:`pose_chain` (the mounting and IK
  branch along which no marker hides another and the robot hides none: ray casts
  (:func:`robot_hides`), then rendering (:func:`marker_visibility`));
* the goals — :func:`marker_goals`, the markers' image points at each waypoint pose;
* the gains — :func:`relative_weight` (β of :func:`mjmanip.control.laws.marker_law`) and
  :func:`transfer_joint_gains` (Kp per joint) from the loop map :func:`loop_map`.

docs/pipeline.md ("Pose tasks") explains every choice and what was measured for it.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Callable

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..control.gains import THESIS_GAINS, Gains
from ..kinematics.markers import MarkerKinematics
from ..model.dh import DHRobot
from ..model.markers import ToolMarkers
from ..model.transforms import rpy_from_matrix, rpy_to_matrix
from ..vision.cameras import CameraRig
from ..vision.features import ImageFeatures, marker_in_frame
from ..vision.sensors import ClosedFormSensor, RigSensor

#: The slowest mode of the pose law's loop is set to this many times test one's loop gain. Measured
#: on the tube weld with closed-form cameras (FANUC Arc Mate 100, the designed 6R of seeds 1–3):
#: at 1× a waypoint times out (seed 2) and others take 4.7–7.7 s; at 2× all are reached, the slowest
#: in 7.0 s; at 4× all in ≤ 2.3 s with ≤ 18 px overshoot; at 8× in ≤ 2.1 s but with 33–78 px.
POSE_LOOP_SCALE = 4.0

__all__ = ["POSE_LOOP_SCALE", "POSE_MARKER_SCALE", "POSE_SPREAD", "MOUNT_ROTATIONS", "MOUNT_SHIFT", "pose_markers",
           "mounting_extent", "robot_hides", "marker_points", "marker_goals", "marker_visibility", "pose_chain",
           "loop_map", "mode_spread", "relative_weight", "transfer_joint_gains"]


def _separation(rig: CameraRig, markers: ToolMarkers, poses: np.ndarray) -> float:
    """The smallest image separation of two markers, in units of their summed image radii, over the
    poses (P, 6) and the cameras (< 1: one hides the other somewhere)."""
    pts = marker_points(markers, poses)  # (P, k, 3)
    worst = np.inf
    for cam in rig:
        uv = cam.project(pts)  # (P, k, 2)
        r = cam.focal_pixels * markers.radius / cam.depth(pts)  # (P, k)
        for i in range(markers.k):
            for j in range(i + 1, markers.k):
                sep = np.linalg.norm(uv[:, i] - uv[:, j], axis=1) / (r[:, i] + r[:, j])
                worst = min(worst, float(sep.min()))
    return worst


def _task_poses(waypoints: np.ndarray) -> np.ndarray:
    """The waypoints and the poses halfway between consecutive ones (orientation by slerp)."""
    W = np.asarray(waypoints, dtype=float)
    R = Rotation.from_matrix(np.stack([rpy_to_matrix(w[3:]) for w in W]))
    out = [W[0]]
    for a in range(1, len(W)):
        mid = Slerp([0.0, 1.0], R[a - 1:a + 1])([0.5])
        out.append(np.concatenate([0.5 * (W[a - 1, :3] + W[a, :3]), rpy_from_matrix(mid.as_matrix()[0])]))
        out.append(W[a])
    return np.array(out)


#: The pose triad's markers: radius this fraction of the one-marker radius of
#: :func:`mjmanip.plant.setup.marker_radius` (≈ 17 px in the tube weld's images — centroids stay
#: sub-pixel), spread :data:`POSE_SPREAD` one-marker radii (12 of their own): three full-size
#: markers 6 radii apart overlap in some view along the task for most mountings.
POSE_MARKER_SCALE = 0.5
POSE_SPREAD = 6.0
#: The triad's mountings the pose search tries: the identity and this many random turns (seeded),
#: each at the tool point and moved by :data:`MOUNT_SHIFT` one-marker radii in 8 directions across
#: the tool.
MOUNT_ROTATIONS = 63
MOUNT_SHIFT = 4.0


def pose_markers(marker_r: float, *, rotations: int = MOUNT_ROTATIONS, seed: int = 0) -> list[tuple[ToolMarkers, dict]]:
    """The tools a pose task may carry: the triad of :meth:`ToolMarkers.triad` (marker radius
    :data:`POSE_MARKER_SCALE` × ``marker_r``, spread :data:`POSE_SPREAD` × ``marker_r``) untilted at
    the tool point first, then turned by ``rotations`` random rotations (seeded) and moved across
    the tool by :data:`MOUNT_SHIFT` × ``marker_r`` in 8 directions — every
    mounting whose markers are not ahead of the tool point (tool z ≤ 0). Each comes with
    {"rotation": tool ← triad, "offset_m": the move}. The placement rule's cameras look along world
    axes and a task turns the tool about them: an untilted triad then lines two markers up along a
    line of sight, and one at the tool point sits inside a compact wrist; :func:`pose_chain`
    chooses among these."""
    shifts = [np.zeros(3)] + [MOUNT_SHIFT * marker_r * np.array([np.cos(a), np.sin(a), 0.0])
                              for a in np.arange(8) * np.pi / 4]
    rots = [np.eye(3), *Rotation.random(rotations, random_state=seed).as_matrix()]
    out = []
    for R in rots:
        for t in shifts:
            m = ToolMarkers.triad(POSE_MARKER_SCALE * marker_r, spread=POSE_SPREAD * marker_r, rotation=R, offset=t)
            if np.all(m.offsets[:, 2] <= 1e-12):
                out.append((m, {"rotation": np.asarray(R).round(6).tolist(), "offset_m": t.round(6).tolist()}))
    return out


def mounting_extent(marker_r: float) -> float:
    """How far from the tool point a marker of any :func:`pose_markers` mounting reaches, m."""
    return (MOUNT_SHIFT + POSE_SPREAD + POSE_MARKER_SCALE) * marker_r


def robot_hides(model: mujoco.MjModel, data: mujoco.MjData, rig: CameraRig, points: np.ndarray, radius: float,
                *, rim: int = 12) -> np.ndarray:
    """(cams, k) whether the robot (any geom outside the marker group 1) lies on a line of sight
    from a camera to a marker sphere's centre or to ``rim`` points at 0.95 of its radius around it
    — ray casts (``mj_multiRay``) on the positions in ``data``: a cheap, conservative stand-in for
    rendering and segmenting."""
    groups = np.array([1, 0, 1, 1, 1, 1], np.uint8)
    pts = np.asarray(points, dtype=float)
    out = np.zeros((len(rig), len(pts)), dtype=bool)
    ang = 2 * np.pi * np.arange(rim) / rim
    for i, cam in enumerate(rig):
        c = np.asarray(cam.position, dtype=float)
        for j, p in enumerate(pts):
            v = p - c
            dist = float(np.linalg.norm(v))
            v /= dist
            e1 = np.cross(v, [0.0, 0.0, 1.0] if abs(v[2]) < 0.9 else [1.0, 0.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(v, e1)
            targets = np.vstack([p, p + 0.95 * radius * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)])
            vec = targets - c
            lens = np.linalg.norm(vec, axis=1)
            vec /= lens[:, None]
            hit = np.zeros(len(vec))
            gid = np.zeros(len(vec), np.int32)
            mujoco.mj_multiRay(model, data, c, vec.ravel(), groups, 1, -1, gid, hit, None, len(vec), dist + radius)
            out[i, j] = bool(np.any((hit >= 0) & (hit < lens - radius)))
    return out


def marker_points(markers: ToolMarkers, waypoints: np.ndarray) -> np.ndarray:
    """(P, k, 3) the marker centres with the tool at each waypoint pose (x, y, z, roll, pitch, yaw)."""
    W = np.atleast_2d(np.asarray(waypoints, dtype=float))
    if W.shape[1] != 6:
        raise ValueError(f"marker_points: waypoints must be poses (P, 6), got shape {W.shape}")
    R = np.stack([rpy_to_matrix(w[3:]) for w in W])
    return markers.world_points(W[:, :3], R)


def marker_goals(rig: CameraRig, markers: ToolMarkers, waypoints: np.ndarray,
                 features: ImageFeatures | None = None) -> np.ndarray:
    """(P, m) the image features of the tool at each waypoint pose through the rig's projection —
    the law's goals (the thesis computes its goal image point the same way from the goal position)."""
    features = features or ImageFeatures(markers.k, len(rig))
    pts = marker_points(markers, waypoints)
    uv = np.stack([rig.project(p) for p in pts])  # (P, cams, k, 2)
    return features.from_uv(uv)


def marker_visibility(model: mujoco.MjModel, rig: CameraRig, names, Q: np.ndarray) -> np.ndarray:
    """(len(Q), cams, k) whether each camera sees each marker geom of ``names`` (rendered and
    segmented, the windows placed by the closed-form projection: out of view, cut by the border or
    occluded by the robot → False) at each configuration."""
    names = list(names)
    data = mujoco.MjData(model)
    out = []
    truth = ClosedFormSensor(model, rig, names)
    with RigSensor(model, rig, marker_geom=names) as rs:
        for q in Q:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            uv, _ = truth.project_markers(data.geom_xpos[truth.gids])
            ms = rs.segment_markers(data, [list(uv[i]) for i in range(len(rig))])
            out.append([[m.visible for m in row] for row in ms])
    return np.array(out, dtype=bool)


def pose_chain(s, robot: DHRobot, scene: Callable[[ToolMarkers | None], mujoco.MjModel], chains: list,
               W: np.ndarray, solve, *, confirm: int = 24):
    """The markers' mounting and the IK chain for a pose task.

    Every (mounting of :func:`pose_markers`, IK chain) pair is scored along the task's waypoints:
    how many (marker, camera, waypoint) triples the robot hides (:func:`robot_hides`) or the image
    border cuts, then the markers' smallest image separation over the waypoints and the poses
    halfway between them (:func:`_separation`). The ``confirm`` best pairs are rendered and
    segmented (:func:`marker_visibility`); the first along which both cameras see every marker at
    every waypoint is kept, else the one hiding the fewest, preferring those that show every
    marker at the start (the law's initial conditions need every coordinate, [V Table 4.7]) and
    then those whose visible features determine the pose at every waypoint — ``s.hidden`` then
    says per waypoint what is hidden. The rendered cameras are kept either way (the law degrades to the visible features).
    Returns (branch label, Q, IK errors).

    ``s`` is the robot's :class:`~mjmanip.plant.setup.RobotSetup` (its rig, marker radius and
    features are read; ``markers``, ``camera["marker_mounting"]``, ``visibility``, ``hidden`` and
    ``task_note`` are set), ``scene(markers)`` the scene model with those markers, ``chains`` the
    candidate IK chains (label, (Q, errors) or None, start q), ``W`` the waypoint poses and
    ``solve(robot, W, q0) -> (Q, errors)`` the chain IK."""
    mountings = pose_markers(s.marker_r)
    poses = _task_poses(W)
    seps = [_separation(s.rig, m, poses) for m, _ in mountings]
    geometry = scene(None)
    data = mujoco.MjData(geometry)
    site = mujoco.mj_name2id(geometry, mujoco.mjtObj.mjOBJ_SITE, "ee")
    Qs = [c[1] if c[1] is not None else solve(robot, W, c[2]) for c in chains]
    scored = []
    for ci, (Q, _) in enumerate(Qs):
        hidden = np.zeros(len(mountings), int)
        for q in Q:
            data.qpos[:] = q
            mujoco.mj_kinematics(geometry, data)
            p, R = data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()
            for mi, (m, _) in enumerate(mountings):
                pts = m.world_points(p, R)
                hidden[mi] += int((robot_hides(geometry, data, s.rig, pts, m.radius) | ~_in_frame(s.rig, pts, m.radius)).sum())
        scored += [(int(hidden[mi]), -seps[mi], ci, mi) for mi in range(len(mountings))]
    scored.sort()
    G = s.features.image_map([c.rotation for c in s.rig])
    best = None
    for _, _, ci, mi in scored[:confirm]:
        markers, mount = mountings[mi]
        Q, err = Qs[ci]
        vis = marker_visibility(scene(markers), s.rig, markers.names, Q)  # (P, cams, k)
        s.visibility.append({"branch": chains[ci][0], "mounting": mount, "visible": [
            "|".join("".join("1" if v else "0" for v in cam) for cam in p) for p in vis]})
        kin = MarkerKinematics(robot, markers)
        ranks = []
        for q, v in zip(Q, vis):
            A = (G @ kin.jacobian(q))[s.features.visibility(v)]
            sv = np.linalg.svd(A, compute_uv=False) if A.shape[0] >= robot.n else np.zeros(1)
            ranks.append(bool(sv[0] > 0 and sv[-1] > 1e-3 * sv[0]))
        key = (bool(vis[0].all()), all(ranks), -int((~vis).sum()))  # the law starts from a complete frame
        if best is None or key > best[0]:
            best = (key, (chains[ci][0], Q, err), vis, ranks, markers, {**mount, "separation": seps[mi]})
        if vis.all():
            break
    _, chosen, vis, ranks, s.markers, s.camera["marker_mounting"] = best
    names = s.markers.colour_names
    for p, (v, ok) in enumerate(zip(vis, ranks)):
        if v.all():
            continue
        pairs = [f"marker {j + 1} ({names[j]}) from camera {'one' if i == 0 else 'two'}"
                 for i in range(v.shape[0]) for j in range(v.shape[1]) if not v[i, j]]
        s.hidden.append({"waypoint": p + 1, "hidden": pairs, "pose_determined": ok})
    if s.hidden:
        s.task_note["cameras"] = "rendered; " + "; ".join(
            f"at waypoint {h['waypoint']} the robot hides {', '.join(h['hidden'])} (the law runs on the other "
            f"features{'' if h['pose_determined'] else ', which do NOT determine the pose there'})" for h in s.hidden)
    return chosen


def _in_frame(rig: CameraRig, points: np.ndarray, radius: float) -> np.ndarray:
    """(cams, k) whether each camera's image holds each marker's whole disc (in front of it)."""
    out = np.zeros((len(rig), len(points)), dtype=bool)
    for i, cam in enumerate(rig):
        d = cam.depth(points)
        uv = cam.project(points)
        (W, H) = cam.resolution
        for j in range(len(points)):
            out[i, j] = bool(d[j] > radius and marker_in_frame(uv[j, 0], uv[j, 1], cam.focal_pixels * radius / d[j], W, H))
    return out


def loop_map(robot: DHRobot, q, rig: CameraRig, markers: ToolMarkers, features: ImageFeatures | None = None,
             relative_weight: float = 1.0) -> np.ndarray:
    """(n, n) ``D⁻¹ Jᵀ Gᵀ L J`` at ``q``: the joint-space loop of the law on the stacked features per
    unit Kp (J the markers' Jacobian, G the law's image map — with its ``relative_weight`` —, L the
    cameras' true image Jacobian, D the joint damping): with the plant dominated by its damping, as
    the thesis' κ (:func:`mjmanip.plant.setup.loop_gain`) assumes, δq̇ ≈ −Kp (D⁻¹ Jᵀ Gᵀ L J) δq ×
    (the law's gains on the image error)."""
    features = features or ImageFeatures(markers.k, len(rig))
    kin = MarkerKinematics(robot, markers)
    q = np.asarray(q, dtype=float)
    J = kin.jacobian(q)
    P = kin.points(q).reshape(markers.k, 3)
    L = np.zeros((features.m, 3 * markers.k))
    for i, (c, j, a) in enumerate(features.source):
        L[i, 3 * j:3 * j + 3] = rig[c].image_jacobian(P[j])[a]
    G = features.image_map([c.rotation for c in rig])
    if relative_weight != 1.0:
        G = features.relative_weighting(relative_weight) @ G
    D = np.array([l.damping for l in robot.links])
    if np.any(D <= 0):
        raise ValueError(f"loop_map: {robot.name} needs joint damping > 0 on every joint (its motor terms)")
    return (J.T @ G.T @ L @ J) / D[:, None]


def mode_spread(A: np.ndarray) -> float:
    """Largest over smallest eigenvalue (real parts) of the loop map ``A`` with Kp_j ∝ 1/A_jj (inf
    when a mode is not positive)."""
    d = np.diag(A)
    if np.any(d <= 0):
        return np.inf
    lam = np.linalg.eigvals(A / d[:, None]).real
    return float(lam.max() / lam.min()) if lam.min() > 0 else np.inf


def relative_weight(robot: DHRobot, q, rig: CameraRig, markers: ToolMarkers,
                    features: ImageFeatures | None = None) -> tuple[float, float]:
    """The law's relative weight β (:func:`mjmanip.control.laws.marker_law`) that makes the loop's
    modes at ``q`` the least spread (:func:`mode_spread`), from a log grid over [1, 1000];
    returns (β, that spread). Measured on the tube weld (FANUC, designed 6R of seeds 1–3): with β = 1
    the slowest mode is 12–67 times slower than the fastest, with the chosen β = 7.9–20 it is
    6.8–10.8 times slower."""
    betas = np.logspace(0, 3, 31)
    spreads = [mode_spread(loop_map(robot, q, rig, markers, features, b)) for b in betas]
    i = int(np.argmin(spreads))
    return float(betas[i]), float(spreads[i])


def transfer_joint_gains(A: np.ndarray, kappa_ref: float, gains: Gains = THESIS_GAINS, *,
                         scale: float = POSE_LOOP_SCALE) -> tuple[Gains, np.ndarray, dict]:
    """The thesis gains with Kp per joint for the loop map ``A`` (:func:`loop_map`) at the start:
    Kp_j ∝ 1/A_jj (every joint's own loop gain alike), scaled so that the *slowest* mode of
    Kp A — its smallest eigenvalue (real part) — is ``scale`` (:data:`POSE_LOOP_SCALE`) times test
    one's loop gain Kp κ_ref: no direction of the pose converges more slowly than the thesis' point.
    The other gains are in image space and kept. Returns (gains, factors vs the thesis Kp,
    {"eigenvalues": of Kp A, "thesis": Kp κ_ref, "scale"})."""
    A = np.asarray(A, dtype=float)
    d = np.diag(A)
    if not np.all(np.isfinite(A)) or np.any(d <= 0):
        bad = np.flatnonzero(~(np.isfinite(d) & (d > 0))) + 1
        raise ValueError(f"transfer_joint_gains: joints {bad.tolist()} move no feature at the start (loop gain "
                         f"{d.tolist()}); the markers' image points do not determine the pose there")
    base = gains.diagonal("k_p", 1)[0]
    target = scale * base * kappa_ref
    shape = 1.0 / d
    lam = np.linalg.eigvals(shape[:, None] * A).real
    if lam.min() <= 0:
        raise ValueError(f"transfer_joint_gains: the law's loop map has a non-positive mode ({lam.min():.3g}) at "
                         "the start: the assumed image map G disagrees with the cameras in sign")
    factors = shape * (target / lam.min()) / base
    return (replace(gains, k_p=tuple(base * factors)), factors,
            {"eigenvalues": np.sort(lam * target / lam.min()).tolist(), "thesis": base * kappa_ref, "scale": scale})
