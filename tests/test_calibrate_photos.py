"""Every model calibrated end to end from photos camgeo renders through it: render -> detect -> calibrate.

For each registered model but the ERP camera, a true camera of that model (a wide Kannala-Brandt lens, or
a perspective OpenCV lens for the perspective models, converted with ``camgeo.fit``) photographs a ChArUco
board at 8 poses from 0 to 95 degrees off-axis (35 for perspective models), with blur and noise.  What
is checked is statistical consistency, not a fixed number: 8 photos of ~20 corners leave every model's
estimate a few tenths of a pixel from the truth (measured 0.16-0.69 px after the best frame rotation),
which is what the result's own covariance predicts; an estimate in a wrong basin, a wrong detection or
a broken Jacobian is far above that prediction.  So: the lens error (``aligned``: dense-ray error after
the best rotation of the camera frame, which boards leave nearly free) stays within 3x the
covariance's prediction plus 0.05 px (measured: 0.22-1.41x), and the rms within 1.5x the detection error
measured against the renderer's truth (measured: 0.88-0.91x).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

pytest.importorskip("cv2")
pytest.importorskip("scipy")

import camgeo  # noqa: E402
from camgeo.calib._calib_synth import dense_error, expected_dense  # noqa: E402
from camgeo.calib.synthetic import board_pose, render_board  # noqa: E402

KB = camgeo.KannalaBrandt(width=480, height=480, fx=140, fy=140.3, cx=240.6, cy=239.2, k1=0.015, k2=-0.006,
                          k3=0.001, k4=-0.0002)
CV = camgeo.OpenCV(width=480, height=360, fx=300, fy=300.5, cx=241, cy=179, k1=-0.2, k2=0.05, p1=5e-4, p2=-3e-4)
BOARD = camgeo.Board.charuco(7, 5, 0.05, 0.037)
PERSPECTIVE = ("pinhole", "opencv", "division")
MODELS = [m for m in camgeo.list_camera_models() if m != "equirectangular"]


def _true(model: str) -> camgeo.CameraModel:
    src = CV if model in PERSPECTIVE else KB
    return src if model == src.model else camgeo.fit(src, model=model).camera


@pytest.mark.parametrize("model", MODELS)
def test_calibrate_every_model_from_rendered_photos(model):
    true = _true(model)
    rng = np.random.default_rng(0)
    persp = model in PERSPECTIVE
    max_off = 35 if persp else 95
    dets, errs = [], []
    for i in range(8):
        R, t = board_pose(BOARD, max_off * i / 7, 0.45 if persp else 0.35, azimuth_deg=rng.uniform(0, 360),
                          tilt_deg=rng.uniform(15, 45), tilt_azimuth_deg=rng.uniform(0, 360),
                          roll_deg=rng.uniform(-30, 30))
        img, truth = render_board(BOARD, true, R, t, blur_px=0.5, noise=1.5, supersample=8, rng=i)
        d = BOARD.detect(img)
        dets.append(d)
        _, a, b = np.intersect1d(d.ids, truth.ids, return_indices=True)
        errs.append(d.image_points[a] - truth.image_points[b])
    e = np.concatenate(errs)
    det_rms = float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", camgeo.CalibrationWarning)
        res = camgeo.calibrate(dets, model=model)
    assert res.camera.model == model and len(res.views_used) == 8
    rays = np.concatenate([true.unproject(d.image_points)[0] for d in dets if d.found])
    cone = float(np.arccos(np.clip(rays[:, 2], -1, 1)).max())
    assert math.degrees(cone) > (40 if persp else 100)  # the far views were found and used
    aligned = dense_error(true, res.camera, cone, align=True)
    predicted = expected_dense(true, res, cone)
    assert aligned < 3 * predicted + 0.05, (aligned, predicted)
    assert res.rms < 1.5 * det_rms, (res.rms, det_rms)
