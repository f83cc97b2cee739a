"""Marker measurement rates: full frame vs region of interest, at the resolutions of [V Table 4.2].

    python -m mjmanip.benchmarks.vision [--full N] [--roi N]

For each resolution, both thesis cameras (CRS A465, a slow motion about home) are measured with a
full-frame render + segmentation and with the region-of-interest mode (window around the previous
centroid), plus the cost of the segmentation alone on a full frame and on a window. Prints a
markdown table (times per measurement of one camera, mean over both cameras) and the largest
difference between the two modes' centroids.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import mjmanip  # noqa: F401  (selects the GL backend before mujoco loads)
import mujoco
from mjmanip.model.robots import crs_a465
from mjmanip.vision.cameras import THESIS_RESOLUTIONS, CameraRig
from mjmanip.vision.gl import renderer_info
from mjmanip.vision.segmentation import find_marker
from mjmanip.vision.sensors import RigSensor


def _poses(robot, n: int) -> np.ndarray:
    t = np.arange(n) / 22.0
    return robot.qhome + 0.04 * np.stack([np.sin(2.1 * t), np.sin(1.3 * t + 1), np.sin(1.7 * t + 2)], axis=1)


def bench(resolution: tuple[int, int], n_full: int, n_roi: int) -> dict:
    robot = crs_a465()
    rig = CameraRig.thesis(resolution=resolution)
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    out = {"resolution": resolution}
    with RigSensor(model, rig) as sensor:
        data.qpos[:] = robot.qhome
        mujoco.mj_forward(model, data)
        sensor.segment(data)  # warm-up
        full_t, roi_t, diffs, sides = [], [], [], []
        for q in _poses(robot, n_full):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            for s in sensor.sensors:
                t0 = time.perf_counter()
                m_full = s.segment(data)
                full_t.append(time.perf_counter() - t0)
                m_roi = s.segment(data, m_full.centroid)
                diffs.append(np.abs(m_roi.centroid - m_full.centroid).max())
        poses = _poses(robot, n_roi)
        data.qpos[:] = poses[0]
        mujoco.mj_forward(model, data)
        predicted = [m.centroid for m in sensor.segment(data)]
        for q in poses:
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            for i, s in enumerate(sensor.sensors):
                t0 = time.perf_counter()
                m = s.segment(data, predicted[i])
                roi_t.append(time.perf_counter() - t0)
                assert m.visible and m.roi is not None and not m.fallback, m
                predicted[i] = m.centroid
                sides.append(m.roi[2])
        frames = sensor.render(data)
        seg_full = []
        for img in frames:
            for _ in range(max(3, n_full)):
                t0 = time.perf_counter()
                find_marker(img)
                seg_full.append(time.perf_counter() - t0)
        seg_roi = []
        for s, p in zip(sensor.sensors, predicted):
            side = s.roi_side(s.expected_area(data))
            x0, y0 = s.roi_origin(p, side)
            win = s.render_window(data, x0, y0, side, side)
            for _ in range(200):
                t0 = time.perf_counter()
                find_marker(win, offset=(x0, y0), full_size=s.camera.resolution)
                seg_roi.append(time.perf_counter() - t0)
    out.update(full=np.mean(full_t), roi=np.mean(roi_t), seg_full=np.mean(seg_full), seg_roi=np.mean(seg_roi),
               diff=float(np.max(diffs)), side=(min(sides), max(sides)))
    return out


def roi_rows(n_roi: int = 300, n_full: int = 6) -> list[dict]:
    """``roi_measurement_ms``: one frame of both thesis cameras at the thesis resolution measured in
    ROI mode (:meth:`RigSensor.segment`: both windows in one render pass, then segmentation), ms
    per camera, against a full-frame render + segmentation per camera in the same run; and
    ``roi_measurement_one_window_ms``: the same windows rendered one camera at a time (the
    per-camera path). Medians over a slow motion about home; the centroids of the three paths are
    compared (``max_centroid_diff_px``)."""
    robot = crs_a465()
    rig = CameraRig.thesis()
    model = rig.to_model(robot)
    data = mujoco.MjData(model)
    clock = time.perf_counter
    with RigSensor(model, rig) as sensor:
        poses = _poses(robot, n_roi)
        data.qpos[:] = poses[0]
        mujoco.mj_forward(model, data)
        predicted = [m.centroid for m in sensor.segment(data)]
        both, one, full, diff = [], [], [], 0.0
        for k, q in enumerate(poses):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            t0 = clock()
            ms = sensor.segment(data, predicted)
            t1 = clock()
            singles = [s.segment(data, p) for s, p in zip(sensor.sensors, predicted)]
            t2 = clock()
            both.append((t1 - t0) / len(ms))
            one.append((t2 - t1) / len(ms))
            for a, b in zip(ms, singles):
                if not (a.visible and b.visible) or a.fallback or b.fallback:
                    raise RuntimeError(f"roi benchmark: the marker must stay in view, got {a} / {b}")
                diff = max(diff, float(np.abs(a.centroid - b.centroid).max()))
            if k < n_full:
                for s, a in zip(sensor.sensors, ms):
                    t3 = clock()
                    m = s.segment(data)
                    full.append(clock() - t3)
                    diff = max(diff, float(np.abs(a.centroid - m.centroid).max()))
            predicted = [m.centroid for m in ms]
    W, H = rig[0].resolution
    med = lambda v: float(np.median(v)) * 1e3  # noqa: E731
    anchor = f"full-frame render + segmentation at {W}x{H}, same run"
    rows = []
    for name, what, v in (("roi_measurement_ms", "ROI measurement, both cameras' windows in one render pass", both),
                          ("roi_measurement_one_window_ms", "ROI measurement, one render per camera's window", one)):
        rows.append({"name": name, "what": f"{what} (thesis {W}x{H}, segmentation included)", "value": med(v),
                     "unit": "ms per camera", "anchor": anchor, "anchor_value": med(full), "ratio": med(v) / med(full),
                     "max_centroid_diff_px": diff})
    return rows


def rows(quick: bool = False) -> list[dict]:
    """This benchmark's rows for ``mjmanip bench all``."""
    return roi_rows(100 if quick else 300, 4 if quick else 8)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--full", type=int, default=8, help="full-frame measurements per camera and resolution")
    ap.add_argument("--roi", type=int, default=200, help="ROI measurements per camera and resolution")
    args = ap.parse_args(argv)
    print(renderer_info())
    rows = [bench(res, args.full, args.roi) for res in sorted(THESIS_RESOLUTIONS, key=lambda r: r[0] * r[1])]
    print()
    print("| resolution | full frame: render + segment | ROI: render + segment | speed-up "
          "| segmentation alone, full frame | segmentation alone, ROI | ROI window | max \\|ROI − full\\| |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        w, h = r["resolution"]
        print(f"| {w}×{h} | {1e3 * r['full']:.1f} ms ({1 / r['full']:.1f} Hz) | {1e3 * r['roi']:.2f} ms "
              f"({1 / r['roi']:.0f} Hz) | {r['full'] / r['roi']:.0f}× | {1e3 * r['seg_full']:.2f} ms "
              f"| {1e3 * r['seg_roi']:.3f} ms | {r['side'][0]}–{r['side'][1]} px | {r['diff']:.1e} px |")
    print("\nTimes per measurement of one camera (mean over both cameras); ROI window = side of the square "
          "window rendered, grown from 64 px to fit the expected marker plus a 12 px margin.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
