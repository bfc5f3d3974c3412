"""camgeo.estimate_gravity: rooms rendered with known poses through every camera family, the pitch / roll
convention against camgeo.rotation, the prior, and the images that hold no gravity (EstimationError)."""

from __future__ import annotations

import math
from typing import Any, Dict, Optional

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.calib._room import render_room_scene
from camgeo.calib.gravity import GravityEstimate, estimate_gravity, pitch_roll_from_up, up_from_pitch_roll
from camgeo.examples import load_example

pytest.importorskip("cv2")

DEG = math.pi / 180.0


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, float(np.dot(a, b)) / float(np.linalg.norm(a) * np.linalg.norm(b)))))


def _kb190(size: int = 320) -> Any:
    f = size / 2 / (95 * DEG)  # equidistant: the 95-degree ray at the frame's inscribed circle
    return camgeo.KannalaBrandt(size, size, fx=f, fy=f, cx=size / 2 - 0.5, cy=size / 2 - 0.5,
                                k1=0.01, k2=-0.002, k3=0.0, k4=0.0)


#: one camera of every model family, small images; (camera, black outside this angle from the axis)
CAMERAS: Dict[str, Any] = {
    "pinhole": (camgeo.Pinhole(320, 240, fx=260.0, fy=260.0, cx=159.5, cy=119.5), None),
    "opencv": (camgeo.OpenCV(320, 240, fx=240.0, fy=240.0, cx=161.0, cy=118.0, k1=-0.25, k2=0.07,
                             p1=0.001, p2=-0.0005), None),
    "kannala_brandt": (_kb190(), 95 * DEG),
    "mei": (camgeo.Mei(320, 320, fx=230.0, fy=230.0, cx=159.5, cy=159.5, xi=1.1, k1=-0.05, k2=0.01,
                       p1=0.0, p2=0.0), 95 * DEG),
    "unified": (camgeo.UnifiedCamera(320, 320, fx=120.0, fy=120.0, cx=159.5, cy=159.5, alpha=0.6), 95 * DEG),
    "double_sphere": (camgeo.DoubleSphere(320, 320, fx=100.0, fy=100.0, cx=159.5, cy=159.5, xi=-0.2,
                                          alpha=0.6), 95 * DEG),
    "extended_unified": (camgeo.ExtendedUnified(320, 320, fx=110.0, fy=110.0, cx=159.5, cy=159.5, alpha=0.6,
                                                beta=1.1), 95 * DEG),
    "field_of_view": (camgeo.FieldOfView(320, 320, fx=110.0, fy=110.0, cx=159.5, cy=159.5, w=0.9), None),
    "division": (camgeo.Division(320, 240, fx=220.0, fy=220.0, cx=159.5, cy=119.5, k=-0.3), None),
    "equirectangular": (camgeo.Equirectangular(480, 240, fx=240 / math.pi, fy=240 / math.pi, cx=239.5,
                                               cy=119.5), None),
}


def _scene(name: str, pitch: float, roll: float, seed: int = 0, **kw: Any) -> Any:
    cam, max_angle = CAMERAS[name]
    return cam, render_room_scene(cam, pitch=pitch, roll=roll, yaw=0.4 * seed - 0.5, seed=seed,
                                  max_angle=max_angle, **kw)


# ------------------------------------------------------------------ conventions
@pytest.mark.parametrize("pitch_deg, roll_deg", [(0, 0), (25, 0), (-30, 4), (10, -6), (60, 30), (-80, 170)])
def test_pitch_roll_match_camgeo_rotation(pitch_deg: float, roll_deg: float) -> None:
    p, r = pitch_deg * DEG, roll_deg * DEG
    R = camgeo.rotation_from_pitch_roll(p, r)  # R_erp_from_cam
    up = up_from_pitch_roll(p, r)
    np.testing.assert_allclose(up, R.T @ [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pitch_roll_from_up(up), camgeo.pitch_roll_from_rotation(R), atol=1e-12)
    np.testing.assert_allclose(pitch_roll_from_up(3.0 * up), (p, r), atol=1e-12)
    # a camera pitched up by p has its optical axis at latitude -p (latitude positive downward)
    axis = R @ [0.0, 0.0, 1.0]
    assert math.isclose(math.asin(axis[1]), -p, abs_tol=1e-12)


def test_level_camera_has_up_minus_y() -> None:
    np.testing.assert_allclose(up_from_pitch_roll(0.0, 0.0), [0.0, -1.0, 0.0], atol=1e-15)
    with pytest.raises(ValueError, match="up"):
        pitch_roll_from_up([0.0, 0.0, 0.0])


def test_roll_sign_from_tilted_vertical_lines() -> None:
    """Independent of the renderer: vertical 3-D lines seen by a level pinhole rolled by r are image lines
    along (sin r, cos r) (the down direction R_z(r)^T (0, 1, 0)), so the estimate must give roll = r."""
    r = 8 * DEG
    cam = camgeo.Pinhole(320, 240, fx=250.0, fy=250.0, cx=159.5, cy=119.5)
    g = (np.arange(320 * 4) + 0.5) / 4 - 0.5
    uu, vv = np.meshgrid(g, (np.arange(240 * 4) + 0.5) / 4 - 0.5)
    across = (uu - 159.5) * math.cos(r) - (vv - 119.5) * math.sin(r)  # distance across the lines
    widths = np.cumsum(np.random.default_rng(1).uniform(7, 15, 60)) - 300
    stripes = (np.searchsorted(widths, across) % 2).astype(float)
    img = (stripes.reshape(240, 4, 320, 4).mean(axis=(1, 3)) * 150 + 50).astype(np.uint8)
    est = estimate_gravity(img, cam)
    assert est.method == "vertical"
    assert abs(est.roll - r) < 0.2 * DEG and abs(est.pitch) < 0.2 * DEG


# ------------------------------------------------------------------ rendered rooms
@settings(max_examples=6, deadline=None)
@given(pitch=st.floats(-30.0, 30.0), roll=st.floats(-6.0, 6.0), seed=st.integers(0, 3))
@example(pitch=0.0, roll=0.625, seed=1)
@example(pitch=2.0, roll=0.0, seed=1)
def test_pinhole_room_gravity_over_pitch_and_roll(pitch: float, roll: float, seed: int) -> None:
    # antialiased (2x2 rays per pixel) as a lens and sensor are: without it a near-vertical edge of a level
    # pinhole view is quantised to a pixel column, and pitch 0-2 deg came out up to 1.7 deg off (seed 1)
    cam, scene = _scene("pinhole", pitch * DEG, roll * DEG, seed, supersample=2)
    est = estimate_gravity(scene.image, cam)
    assert _angle(est.up, scene.up) < 0.5
    assert abs(est.pitch - pitch * DEG) < 0.5 * DEG and abs(est.roll - roll * DEG) < 0.5 * DEG


@settings(max_examples=4, deadline=None)
@given(pitch=st.floats(-30.0, 30.0), roll=st.floats(-6.0, 6.0))
def test_fisheye_room_gravity_over_pitch_and_roll(pitch: float, roll: float) -> None:
    cam, scene = _scene("kannala_brandt", pitch * DEG, roll * DEG, 2, supersample=1)
    est = estimate_gravity(scene.image, cam)
    assert abs(est.pitch - pitch * DEG) < 0.5 * DEG and abs(est.roll - roll * DEG) < 0.5 * DEG


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_every_camera_family(name: str) -> None:
    p, r = 17 * DEG, -4 * DEG
    cam, scene = _scene(name, p, r, seed=1)
    est = estimate_gravity(scene.image, cam)
    assert isinstance(est, GravityEstimate)
    assert _angle(est.up, scene.up) < 0.5, (name, est.up, scene.up)
    assert est.method == "manhattan" and est.manhattan_frame is not None
    F = est.manhattan_frame
    np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-9)
    assert np.linalg.det(F) > 0 and np.allclose(F[:, 1], -est.up)
    np.testing.assert_allclose(est.vanishing_directions[0], est.up)
    # the frame's other axes are the room's horizontal axes (up to order and sign)
    world_in_cam = scene.R_world_from_cam  # rows: world x, y, z in the camera frame
    for k in (0, 2):
        assert max(abs(float(F[:, k] @ world_in_cam[j])) for j in (0, 2)) > math.cos(1 * DEG)
    assert 0.5 < est.confidence <= 1.0
    assert est.inliers == len(est.lines) == len(est.labels) and est.inliers <= est.candidates
    vertical = [ln for ln, k in zip(est.lines, est.labels) if k == 0]
    assert len(vertical) == est.vertical_inliers > 0
    off = np.abs([float(ln.normal @ est.up) for ln in vertical])  # each vertical circle passes through up
    assert np.median(off) < math.sin(0.5 * DEG) and np.percentile(off, 90) < math.sin(2 * DEG)


def test_equirectangular_panorama_at_full_size() -> None:
    cam = load_example("erp_full").scaled(0.25)  # a 512x256 ERP panorama
    scene = render_room_scene(cam, pitch=-12 * DEG, roll=3 * DEG, seed=5, supersample=1)
    est = estimate_gravity(scene.image, cam)
    assert _angle(est.up, scene.up) < 0.5
    np.testing.assert_allclose(est.R_erp_from_cam, camgeo.rotation_from_pitch_roll(est.pitch, est.roll))


def test_colour_float_and_uint16_images_and_nan_pixels() -> None:
    cam, scene = _scene("pinhole", 12 * DEG, 3 * DEG, seed=2, color=True)
    ref = estimate_gravity(scene.image, cam)
    for img in (scene.image.astype(np.float32) / 255.0, scene.image.astype(np.uint16) * 257):
        assert _angle(estimate_gravity(img, cam).up, ref.up) < 0.05
    holed = scene.image.astype(np.float64)
    holed[60:180, 100:220] = np.nan  # a hole of invalid pixels: its border is no line
    est = estimate_gravity(holed, cam)
    assert _angle(est.up, scene.up) < 0.5


def test_downscaled_processing_keeps_the_answer() -> None:
    cam, scene = _scene("kannala_brandt", -20 * DEG, 5 * DEG, seed=3)
    est = estimate_gravity(scene.image, cam, max_side=200)
    assert _angle(est.up, scene.up) < 1.0
    for ln in est.lines[:20]:  # the lines come back in the input image's pixels, next to their rays
        rays, ok = cam.unproject(ln.pixels)
        assert ok.all() and np.all(np.einsum("nc,nc->n", rays, ln.rays) > math.cos(0.05 * DEG))


def test_deterministic_for_a_seed() -> None:
    cam, scene = _scene("mei", 5 * DEG, 1 * DEG, seed=0, supersample=1)
    a, b = estimate_gravity(scene.image, cam), estimate_gravity(scene.image, cam)
    np.testing.assert_array_equal(a.up, b.up)
    assert a.confidence == b.confidence


# ------------------------------------------------------------------ the prior
def test_upside_down_camera_is_resolved_by_the_prior() -> None:
    cam, scene = _scene("pinhole", 10 * DEG, 180 * DEG - 3 * DEG, seed=1)
    blind = estimate_gravity(scene.image, cam)  # the default prior: a camera the right way up
    assert _angle(blind.up, -scene.up) < 0.5
    imu = scene.up + np.array([0.3, 0.1, -0.2])  # a rough prior, ~20 degrees off
    est = estimate_gravity(scene.image, cam, prior_up=imu)
    assert _angle(est.up, scene.up) < 0.5
    assert abs(abs(est.roll) - 177 * DEG) < 0.5 * DEG


def test_prior_picks_the_vertical_of_a_steep_camera() -> None:
    """At pitch 50 degrees the image's forward axis is nearer the default prior than gravity is."""
    cam, scene = _scene("kannala_brandt", 50 * DEG, 0.0, seed=4, supersample=1)
    guess: Optional[np.ndarray] = up_from_pitch_roll(40 * DEG, 0.0)
    est = estimate_gravity(scene.image, cam, prior_up=guess)
    assert _angle(est.up, scene.up) < 0.5
    with pytest.raises(ValueError, match="prior_up"):
        estimate_gravity(scene.image, cam, prior_up=[0.0, np.nan, 1.0])


# ------------------------------------------------------------------ no gravity in the image
@pytest.mark.parametrize("make, match", [
    (lambda: np.full((240, 320), 128, np.uint8), "too few straight lines"),
    (lambda: np.random.default_rng(0).integers(0, 256, (240, 320)).astype(np.uint8), "straight lines"),
    (lambda: np.full((240, 320), np.nan), "no finite"),
])
def test_featureless_noise_and_nan_images_raise(make: Any, match: str) -> None:
    cam = CAMERAS["pinhole"][0]
    with pytest.raises(camgeo.EstimationError, match=match):
        estimate_gravity(make(), cam)


def test_tiny_image_and_a_single_horizontal_direction_raise() -> None:
    tiny = camgeo.Pinhole(12, 10, fx=10.0, fy=10.0, cx=5.5, cy=4.5)
    with pytest.raises(camgeo.EstimationError, match="too small"):
        estimate_gravity(np.zeros((10, 12), np.uint8), tiny)
    cam = CAMERAS["pinhole"][0]
    stripes = np.repeat((np.arange(240) // 12 % 2 * 150 + 50).astype(np.uint8)[:, None], 320, axis=1)
    with pytest.raises(camgeo.EstimationError, match="vertical"):  # one horizontal direction: no vertical
        estimate_gravity(stripes, cam)
    assert issubclass(camgeo.EstimationError, ValueError)


def test_bad_arguments_are_named() -> None:
    cam = CAMERAS["pinhole"][0]
    with pytest.raises(TypeError, match="camera"):
        estimate_gravity(np.zeros((240, 320), np.uint8), "pinhole")
    with pytest.raises(ValueError, match="size"):
        estimate_gravity(np.zeros((200, 320), np.uint8), cam)
    with pytest.raises(ValueError, match="mask"):
        estimate_gravity(np.zeros((240, 320), np.uint8), cam, mask=np.ones((2, 2), bool))


def test_confidence_drops_for_a_degraded_image() -> None:
    cam, clean = _scene("pinhole", 8 * DEG, 2 * DEG, seed=3)
    small = cam.scaled(0.4)
    noisy = render_room_scene(small, pitch=8 * DEG, roll=2 * DEG, seed=3, noise=12.0, clutter=True)
    good = estimate_gravity(clean.image, cam)
    bad = estimate_gravity(noisy.image, small, min_lines=4)
    assert bad.confidence < good.confidence
    assert bad.sigma > good.sigma
