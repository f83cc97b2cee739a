"""Camera calibration from ChArUco boards (:mod:`mjmanip.vision.calibrate`, ``mjmanip calibrate``).

Method guarantees checked: exact corners give the exact cameras (calibrateCamera + PnP are
consistent estimators with zero residual); Gaussian corner noise σ gives a reprojection RMS ≈ σ
(the residual of a least-squares fit with 2N observations and few parameters); rendered,
detected corners recover a *perturbed* rig (poses planned on the nominal one) within the
targets. The rendered test uses a half-resolution rig of the same field of view (pixels twice as
large, so twice the pixel tolerances of the thesis-resolution targets of docs/calibration.md,
whose figures were measured at 2452 × 1026) and 16 poses to stay fast.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from mjmanip.cli import main
from mjmanip.servobench.scenarios import perturbed_rig
from mjmanip.util.jsonio import read_json
from mjmanip.vision.calibrate import (Board, board_poses, calibrate_rig, calibration_errors, projected_observations,
                                      read_opencv_yaml)
from mjmanip.vision.cameras import THESIS_PIXEL_DENSITY, CameraRig

HALF = CameraRig.thesis(resolution=(1226, 513), pixel_density=THESIS_PIXEL_DENSITY / 2)


def _perturbed(rig, seed=3):
    return perturbed_rig(rig, 0.02, 2.0, 0.03, np.random.default_rng(seed))


def test_exact_corners_give_the_exact_cameras():
    truth = _perturbed(CameraRig.thesis())
    est = calibrate_rig(truth, poses=8, source="closed-form", plan_rig=CameraRig.thesis())
    for name, e in est.items():
        err = calibration_errors(e.calibration, truth[name].calibration())
        assert e.rms_px < 1e-3 and abs(err["fx_rel"]) < 1e-6 and abs(err["fy_rel"]) < 1e-6
        assert abs(err["cx_px"]) < 0.02 and abs(err["cy_px"]) < 0.02
        assert err["position_mm"] < 0.01 and err["rotation_deg"] < 1e-3
        assert np.all(np.abs(e.calibration.dist) < 1e-4)


def test_corner_noise_shows_as_the_reprojection_rms():
    sigma = 0.5
    est = calibrate_rig(CameraRig.thesis(), poses=20, source="closed-form", noise_px=sigma, seed=4)
    for e in est.values():
        # 2 coordinates per corner: RMS of the 2-D residual ≈ σ √2 · √(1 − p/2N), p ≪ 2N
        assert 0.85 * sigma * np.sqrt(2) < e.rms_px < 1.1 * sigma * np.sqrt(2)


def test_board_poses_keep_the_board_inside_the_image():
    board = Board()
    views = board_poses(HALF, 6, board, seed=2)
    assert len(views) == 12 and {v.camera for v in views} == {0, 1}
    seen = projected_observations(HALF, views, board)
    for v in seen:
        w, h = HALF[v.camera].resolution
        assert np.all(v.image_points > 0) and np.all(v.image_points < [w, h])
    with pytest.raises(ValueError, match="at least 3"):
        board_poses(HALF, 2, board)


def test_rendered_boards_recover_a_perturbed_rig():
    truth = _perturbed(HALF)
    est = calibrate_rig(truth, poses=16, source="rendered", seed=0, plan_rig=HALF)
    for name, e in est.items():
        err = calibration_errors(e.calibration, truth[name].calibration())
        assert e.views >= 14 and e.rms_px < 0.2
        assert abs(err["fx_rel"]) < 0.005 and abs(err["fy_rel"]) < 0.005
        assert abs(err["cx_px"]) < 4.0 and abs(err["cy_px"]) < 4.0
        assert err["position_mm"] < 6.0 and err["rotation_deg"] < 0.2


def test_the_command_writes_opencv_yaml_and_json(tmp_path, capsys):
    out = tmp_path / "cal"
    assert main(["calibrate", "--out", str(out), "--source", "closed-form", "--poses", "8", "--noise-px", "0.1",
                 "--perturb-mm", "10", "--perturb-deg", "1", "--json"]) == 0
    doc = read_json(out / "calibration.json")
    assert set(doc["cameras"]) == {"cam1", "cam2"}
    for name, cam in doc["cameras"].items():
        fs = cv2.FileStorage(str(out / f"{name}.yaml"), cv2.FILE_STORAGE_READ)
        K = fs.getNode("camera_matrix").mat()
        assert K.shape == (3, 3) and fs.getNode("distortion_coefficients").mat().size == 5
        assert fs.getNode("R").mat().shape == (3, 3) and fs.getNode("t").mat().size == 3
        assert fs.getNode("reprojection_rms_px").real() > 0
        fs.release()
        back = read_opencv_yaml(out / f"{name}.yaml")
        np.testing.assert_allclose(back.K, cam["K"], rtol=1e-12)
        np.testing.assert_allclose(back.t, cam["t"], rtol=1e-12)
        assert cam["errors"]["position_mm"] < 20.0 and abs(cam["errors"]["fx_rel"]) < 0.01  # 8 noisy views: coarse


@pytest.mark.parametrize("argv", [["--poses", "2"], ["--noise-px", "-1"], ["--board", "2x2"], ["--square-mm", "0"],
                                  ["--source", "nope"]])
def test_the_command_refuses_bad_input(tmp_path, argv):
    with pytest.raises(SystemExit) as exc:
        code = main(["calibrate", "--out", str(tmp_path / "x"), *argv])
        raise SystemExit(code)
    assert exc.value.code == 2
