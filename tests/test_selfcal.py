"""self_calibrate: a fisheye's focal length and distortion from the straight lines of rendered rooms.

The rooms (camgeo.calib._room) are seen by circular fisheyes whose image ends at 95 degrees (190-degree
lenses) at 480x480 pixels.  Each recovery starts from the true model with the focal length 10 % off
(or from the image circle alone) and must meet issue #25's targets: the focal length at the principal
point within 2 % and the field of view (twice the incidence at the true image circle's radius) within
2 degrees.  Measured on these scenes (2-core AMD EPYC): KB 0.2 %, double sphere 0.2 %, unified 0.02 %;
field of view within 0.25 degrees.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.calib._room import render_room_scene
from camgeo.calib.errors import CalibrationWarning, EstimationError
from camgeo.calib.selfcal import SelfCalibrationResult, focal_at_centre, self_calibrate

pytest.importorskip("cv2")

HALF_FOV = math.radians(95.0)
KB = camgeo.KannalaBrandt(width=480, height=480, fx=125, fy=125, cx=241.3, cy=236.8,
                          k1=0.004, k2=0.0007, k3=-0.002, k4=0.0002)
DS = camgeo.DoubleSphere(width=480, height=480, fx=105, fy=105, cx=241.3, cy=236.8, xi=-0.2, alpha=0.6)
UCM = camgeo.UnifiedCamera(width=480, height=480, fx=140, fy=140, cx=241.3, cy=236.8, alpha=0.6)


def _scene(cam: camgeo.CameraModel, seed: int, yaw: float, pitch: float, roll: float = 0.05):
    return render_room_scene(cam, seed=seed, yaw=yaw, pitch=pitch, roll=roll, max_angle=HALF_FOV)


@pytest.fixture(scope="module")
def kb_scene():
    return _scene(KB, 10, 0.7, 0.3)


@pytest.fixture(scope="module")
def ds_image():
    return _scene(DS, 11, -1.1, -0.2).image


@pytest.fixture(scope="module")
def ucm_images():
    return [_scene(UCM, 12, 2.0, 0.25).image, _scene(UCM, 13, -0.4, -0.3).image]


def fov_error_deg(true: camgeo.CameraModel, cam: camgeo.CameraModel) -> float:
    """Field-of-view error: twice the incidence difference at the true image circle's radius."""
    uv, _ = true.project(np.array([math.sin(HALF_FOV), 0.0, math.cos(HALF_FOV)]))
    ray, ok = cam.unproject(np.array([cam.cx + (uv[0] - true.cx), cam.cy]))
    assert ok
    return 2.0 * (math.degrees(math.acos(ray[2])) - 95.0)


def start(true: camgeo.CameraModel, s: float) -> camgeo.CameraModel:
    return true.replace(fx=true.fx * s, fy=true.fy * s)


def assert_recovered(res: SelfCalibrationResult, true: camgeo.CameraModel) -> None:
    err = res.focal / focal_at_centre(true) - 1.0
    assert abs(err) < 0.02, (err, res.camera)
    assert abs(fov_error_deg(true, res.camera)) < 2.0
    assert res.rms < 0.3 and res.converged


@pytest.mark.parametrize("s", [1.1, 0.9])
def test_kannala_brandt_from_a_focal_10_percent_off(kb_scene, s: float) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", CalibrationWarning)
        res = self_calibrate(kb_scene.image, init=start(KB, s))
    assert_recovered(res, KB)
    assert res.camera.model == "kannala_brandt" and (res.camera.cx, res.camera.cy) == (KB.cx, KB.cy)
    assert res.init == start(KB, s)
    # the result's records agree with each other
    assert res.n_lines == len(res.lines) == len(res.line_images) == len(res.line_axes) >= 30
    assert set(res.line_images) == {0} and all(line.shape[1] == 2 for line in res.lines)
    assert res.rms_rad == pytest.approx(res.rms / res.focal, rel=0.3)
    # the Manhattan frame found is the room's: every direction along a world axis (either sign)
    frame = res.frames[0]
    assert frame is not None and np.allclose(frame.T @ frame, np.eye(3), atol=1e-9)
    axes_in_cam = kb_scene.R_world_from_cam.T  # columns: the world's axes in the camera frame
    cosines = np.abs(frame.T @ axes_in_cam)
    assert np.all(cosines.max(axis=1) > math.cos(math.radians(1.0)))
    assert np.mean(np.array(res.line_axes) >= 0) > 0.7


def test_start_from_the_image_circle(kb_scene) -> None:
    res = self_calibrate(kb_scene.image)  # equidistant lens of the circle with a 180-degree field of view
    assert res.image_circle is not None
    assert res.init.model == "kannala_brandt" and res.init.k1 == 0.0
    assert_recovered(res, KB)


def test_double_sphere_from_a_nominal_equidistant_lens(ds_image) -> None:
    # a datasheet-like start of another model: equidistant, focal 10 % off the true one at the centre,
    # converted to the double sphere model before the rounds
    f = 1.1 * focal_at_centre(DS)
    init = camgeo.KannalaBrandt(width=480, height=480, fx=f, fy=f, cx=DS.cx, cy=DS.cy)
    res = self_calibrate(ds_image, model="double_sphere", init=init)
    assert res.camera.model == "double_sphere" and res.init.model == "double_sphere"
    assert_recovered(res, DS)


@settings(max_examples=3, deadline=None)
@given(s=st.floats(0.9, 1.1))
def test_unified_from_random_focal_errors(ucm_images, s: float) -> None:
    res = self_calibrate(ucm_images, init=start(UCM, s))  # two photos
    assert_recovered(res, UCM)
    assert set(res.line_images) == {0, 1} and res.frames[0] is not None and res.frames[1] is not None


def test_straightness_alone_warns_and_a_known_distortion_holds_the_focal(kb_scene) -> None:
    # without the Manhattan directions only the model's shape fixes the focal length: with the distortion
    # terms held (at the lens's values) it does (measured 0.06 %); with all four free it drifts (the gauge
    # of docs/geometry/self_calibration.md: -86 % on this view, too slow to run here)
    with pytest.warns(CalibrationWarning, match="Manhattan"):
        res = self_calibrate(kb_scene.image, init=start(KB, 1.1), manhattan=False,
                             fix=("cx", "cy", "k1", "k2", "k3", "k4"))
    assert all(f is None for f in res.frames) and set(res.line_axes) == {-1}
    assert abs(res.focal / focal_at_centre(KB) - 1.0) < 0.02
    assert res.rms < 0.3


def test_images_without_lines() -> None:
    rng = np.random.default_rng(0)
    init = start(KB, 1.0)
    for img in (np.full((480, 480), 128, np.uint8), rng.integers(0, 256, (480, 480)).astype(np.uint8)):
        with pytest.raises(EstimationError, match="straight lines"):
            self_calibrate(img, init=init)
    with pytest.raises(EstimationError, match="init"):
        self_calibrate(np.full((480, 480), 128, np.uint8))  # no image circle to start from


def test_wrong_inputs(kb_scene) -> None:
    img = kb_scene.image
    with pytest.raises(TypeError, match="images"):
        self_calibrate("photo.png", init=KB)
    with pytest.raises(TypeError, match="images"):
        self_calibrate([], init=KB)
    with pytest.raises(ValueError, match="at least 16x16"):
        self_calibrate(np.zeros((8, 8), np.uint8), init=KB)
    with pytest.raises(ValueError, match=r"images\[1\]"):
        self_calibrate([img, img[:240]], init=KB)
    with pytest.raises(ValueError, match="init is 240x240"):
        self_calibrate(img, init=KB.scaled(0.5))
    with pytest.raises(TypeError, match="init"):
        self_calibrate(img, init={"fx": 125})
    with pytest.raises(ValueError, match="fix names unknown"):
        self_calibrate(img, init=KB, fix=("xi",))
    with pytest.raises(ValueError, match="nothing to calibrate"):
        self_calibrate(img, init=KB, fix=KB.param_names)
    with pytest.raises(ValueError, match="fov_deg"):
        self_calibrate(img, fov_deg=-5)
    with pytest.raises(ValueError, match="max_iterations"):
        self_calibrate(img, init=KB, max_iterations=0)
    with pytest.raises(ValueError, match="no_such_model"):
        self_calibrate(img, model="no_such_model")


def test_public_names() -> None:
    assert camgeo.self_calibrate is self_calibrate
    assert camgeo.calib.SelfCalibrationResult is SelfCalibrationResult
