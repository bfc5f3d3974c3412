"""detect_image_circle: centre and radius of a circular fisheye's image from its dark border.

Images are rendered with a known circle: an area-antialiased disc (4x4 samples per pixel) holding a
texture, with noise, vignetting, text overlays and frames that clip the circle; and the synthetic room
(camgeo.calib._room) seen through a Kannala-Brandt fisheye whose image ends at 95 degrees, where the
circle is ``f * 95 deg`` about the principal point (pixels whose centre ray lies inside are lit).

Tolerances, from measurements on 40 random circles of each kind (2-core AMD EPYC): clean discs wholly
inside the frame are found to 0.04 px (centre and radius, worst case), with noise (sigma 4 grey levels)
and vignetting (-50 % at the rim) to 0.09 px; clipped circles with radius <= 0.9 of the half-diagonal to
0.16 px.  The tests allow 0.15 px / 0.3 px, and 0.25 px on the room (hard-edged, pixel-centre
quantised border, measured 0.05 px).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.calib._room import render_room, render_room_scene
from camgeo.calib.circle import ImageCircle, detect_image_circle
from camgeo.calib.errors import EstimationError


def disc_image(w: int, h: int, cx: float, cy: float, r: float, *, noise: float = 0.0, vignette: float = 0.0,
               seed: int = 0, dark: float = 3.0) -> np.ndarray:
    """A textured disc on a dark frame; edge pixels hold their covered fraction (4x4 samples)."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    cover = np.zeros((h, w))
    offs = (np.arange(4) + 0.5) / 4 - 0.5
    for a in offs:
        for b in offs:
            cover += (u + a - cx) ** 2 + (v + b - cy) ** 2 <= r * r
    cover /= 16.0
    tex = 120.0 + 80.0 * np.sin(u / 7.0 + seed) * np.cos(v / 11.0)
    tex *= 1.0 - vignette * np.clip(np.hypot(u - cx, v - cy) / r, 0.0, 1.0) ** 2
    img = cover * tex + dark + rng.normal(0.0, noise, (h, w))
    return np.clip(img, 0.0, 255.0)


def assert_circle(c: ImageCircle, cx: float, cy: float, r: float, tol: float) -> None:
    err = max(abs(c.centre[0] - cx), abs(c.centre[1] - cy), abs(c.radius - r))
    assert err < tol, (c, (cx, cy, r))


@pytest.mark.parametrize("w, h, cx, cy, r", [
    (480, 480, 239.5, 239.5, 200.0),
    (640, 480, 331.3, 228.7, 215.4),   # off-centre
    (320, 240, 150.2, 125.9, 96.3),
])
def test_clean_disc(w: int, h: int, cx: float, cy: float, r: float) -> None:
    c = detect_image_circle(disc_image(w, h, cx, cy, r))
    assert_circle(c, cx, cy, r, 0.15)
    assert not c.clipped and c.confidence > 0.95 and c.rms < 0.3
    assert c.image_size == (w, h) and c.n_points > 300


def test_noise_and_vignetting() -> None:
    c = detect_image_circle(disc_image(640, 480, 331.3, 228.7, 215.4, noise=4.0, vignette=0.6, seed=3))
    assert_circle(c, 331.3, 228.7, 215.4, 0.15)
    assert c.confidence > 0.8


@pytest.mark.parametrize("r", [300.0, 360.0])
def test_circle_clipped_by_the_frame(r: float) -> None:
    # a "full-frame" fisheye: the circle leaves the 640x480 frame at the top and bottom (r = 300) or on all
    # four sides (r = 360, the corners alone dark)
    img = disc_image(640, 480, 320.4, 241.2, r, noise=2.0, vignette=0.3)
    c = detect_image_circle(img)
    assert_circle(c, 320.4, 241.2, r, 0.3)
    assert c.clipped


def test_text_overlays_in_the_border() -> None:
    cv2 = pytest.importorskip("cv2")
    img = disc_image(640, 480, 320.0, 240.0, 200.0).astype(np.uint8)
    cv2.putText(img, "2024-05-01 12:34:56", (5, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 250, 2)
    cv2.putText(img, "CAM 01", (500, 460), cv2.FONT_HERSHEY_SIMPLEX, 1.2, 250, 3)
    cv2.putText(img, "GoPro", (5, 440), cv2.FONT_HERSHEY_SIMPLEX, 1.5, 200, 4)
    c = detect_image_circle(img)
    assert_circle(c, 320.0, 240.0, 200.0, 0.15)


def test_room_through_a_fisheye() -> None:
    kb = camgeo.KannalaBrandt(width=480, height=480, fx=130, fy=130, cx=241.3, cy=236.8)
    img = render_room(kb, max_angle=math.radians(95.0), seed=1, color=True, noise=2.0)
    c = detect_image_circle(img)
    assert_circle(c, 241.3, 236.8, 130 * math.radians(95.0), 0.25)
    # the same image in 16 bits and as float with NaN outside the circle
    assert_circle(detect_image_circle(img.astype(np.uint16) * 257), 241.3, 236.8, 130 * math.radians(95.0), 0.25)
    f = img.astype(np.float64)
    f[img.max(axis=2) == 0] = np.nan
    assert_circle(detect_image_circle(f), 241.3, 236.8, 130 * math.radians(95.0), 0.25)


def test_clipped_room_circle_with_nan_outside() -> None:
    # a unified camera whose 95-degree circle leaves the frame at the top and left; NaN outside it.  (A
    # regression: nearly collinear RANSAC samples made huge circles with a tolerance of many pixels that
    # took every border point as an inlier.)
    ucm = camgeo.UnifiedCamera(width=480, height=480, fx=140, fy=140, cx=241.3, cy=236.8, alpha=0.6)
    th = math.radians(95.0)
    uv, _ = ucm.project(np.array([math.sin(th), 0.0, math.cos(th)]))
    scene = render_room_scene(ucm, seed=12, yaw=2.0, pitch=0.25, roll=0.05, max_angle=th)
    img = scene.image.astype(np.float64)
    img[~scene.valid] = np.nan
    for n_rays in (360, 720):
        c = detect_image_circle(img, n_rays=n_rays)
        assert_circle(c, 241.3, 236.8, float(uv[0]) - 241.3, 0.25)
        assert c.clipped


@settings(max_examples=5, deadline=None)
@given(dx=st.floats(-30, 30), dy=st.floats(-20, 20), r=st.floats(110, 190), seed=st.integers(0, 10))
def test_random_circles(dx: float, dy: float, r: float, seed: int) -> None:
    cx, cy = 239.5 + dx, 199.5 + dy
    c = detect_image_circle(disc_image(480, 400, cx, cy, r, noise=2.0, vignette=0.4, seed=seed))
    assert_circle(c, cx, cy, r, 0.3 if c.clipped else 0.15)


def test_mask_and_starting_camera() -> None:
    c = detect_image_circle(disc_image(480, 480, 239.5, 239.5, 200.0))
    m = c.mask()
    assert m.shape == (480, 480) and m.dtype == bool
    assert abs(int(m.sum()) - math.pi * c.radius ** 2) < 2 * math.pi * c.radius  # within a pixel ring
    assert c.mask((100, 120, 3)).shape == (100, 120)
    assert c.mask(margin=10.0).sum() < m.sum()
    for model in ("kannala_brandt", "double_sphere"):
        cam = c.camera(fov_deg=190.0, model=model)
        assert cam.model == model and cam.size == (480, 480)
        th = math.radians(95.0)
        uv, ok = cam.project(np.array([[math.sin(th), 0.0, math.cos(th)], [0.0, -math.sin(th), math.cos(th)]]))
        assert ok.all()
        np.testing.assert_allclose(np.hypot(uv[:, 0] - c.centre[0], uv[:, 1] - c.centre[1]), c.radius, atol=0.05)
    kb = c.camera(fov_deg=180.0)
    assert kb.fx == pytest.approx(c.radius / (math.pi / 2)) and (kb.cx, kb.cy) == c.centre
    with pytest.raises(ValueError, match="fov_deg"):
        c.camera(fov_deg=0.0)
    with pytest.raises(ValueError, match="shape"):
        c.mask((10,))


def test_images_without_a_dark_border() -> None:
    rng = np.random.default_rng(0)
    pin = camgeo.Pinhole(width=320, height=240, fx=200, fy=200, cx=159.5, cy=119.5)
    kb = camgeo.KannalaBrandt(width=320, height=240, fx=150, fy=150, cx=159.5, cy=119.5)  # scene fills the frame
    v, u = np.mgrid[0:240, 0:320]
    vignetted = (120 + 80 * np.sin(u / 7.0) * np.cos(v / 11.0)) * np.clip(1.2 - (np.hypot(u - 160, v - 120) / 200) ** 2,
                                                                          0, 1)
    cases = {
        "pinhole room": render_room(pin, seed=2),
        "full-frame fisheye": render_room(kb, seed=2),
        "noise": rng.uniform(0, 255, (240, 320)),
        "vignetted photo": vignetted,
        "constant": np.full((64, 64), 7.0),
        "black": np.zeros((64, 64, 3), np.uint8),
        "all NaN": np.full((64, 64), np.nan),
    }
    for name, img in cases.items():
        with pytest.raises(EstimationError, match="dark border|constant|no finite|no image circle"):
            detect_image_circle(img)
            pytest.fail(name)


def test_wrong_inputs() -> None:
    img = disc_image(320, 240, 160, 120, 100)
    with pytest.raises(ValueError, match="shape"):
        detect_image_circle(np.zeros((4, 64, 64, 3)))
    with pytest.raises(ValueError, match="too small"):
        detect_image_circle(np.zeros((8, 8)))
    with pytest.raises(TypeError, match="numeric"):
        detect_image_circle(np.array([["a"] * 32] * 32))
    with pytest.raises(ValueError, match="n_rays"):
        detect_image_circle(img, n_rays=10)
    with pytest.raises(ValueError, match="threshold"):
        detect_image_circle(img, threshold=float("nan"))
    with pytest.raises(EstimationError, match="threshold"):
        detect_image_circle(img, threshold=1000.0)
    # an explicit threshold inside the range works
    assert_circle(detect_image_circle(img, threshold=60.0), 160, 120, 100, 0.5)


def test_public_names() -> None:
    assert camgeo.detect_image_circle is detect_image_circle
    assert camgeo.calib.ImageCircle is ImageCircle
