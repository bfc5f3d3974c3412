"""OpenCV 14-coefficient model against cv2.projectPoints / cv2.undistortPoints, domain and properties.

cv2.projectPoints has no domain check (points behind the camera come back
mirrored, and it happily evaluates the folded part of the polynomial), so the
oracle comparisons run inside the valid region only; the domain itself is tested
against closed forms (the monotonic radius of simple polynomials, the tilt
horizon).  cv2.undistortPoints is used with criteria (COUNT|EPS, 100, 1e-12):
its default of 5 fixed-point iterations is not converged.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_cameras_fisheye_family import (
    check_round_trip_pixels,
    check_round_trip_rays,
    directions,
    run_properties,
)

import camgeo

cv2 = pytest.importorskip("cv2")
pytest.importorskip("torch")

CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)

FULL = dict(
    k1=-0.28, k2=0.07, p1=8e-4, p2=-1.2e-3, k3=-0.01, k4=0.02, k5=3e-3, k6=1e-3,
    s1=2e-3, s2=-5e-4, s3=1e-3, s4=3e-4, tau_x=0.03, tau_y=-0.02,
)
CAMS = {
    "full14": FULL,
    "rational8": dict(k1=0.4, k2=-0.05, p1=1e-3, p2=5e-4, k3=0.002, k4=0.6, k5=-0.02, k6=0.004),
    "brown5": dict(k1=-0.3, k2=0.12, p1=-5e-4, p2=7e-4, k3=-0.02),
    "radial": dict(k1=-0.12, k2=0.01),
    "tilt_only": dict(tau_x=0.1, tau_y=0.05),
}


def make(key: str) -> camgeo.OpenCV:
    return camgeo.OpenCV(width=1280, height=960, fx=700.0, fy=702.5, cx=641.3, cy=478.6, **CAMS[key])


def front_points(cam: camgeo.OpenCV, rng: np.random.Generator, n: int) -> np.ndarray:
    """Points in front of the camera inside 0.95 r_max (and the image's neighbourhood)."""
    rmax = min(0.95 * cam.r_max, 1.5)
    r = rmax * np.sqrt(rng.uniform(0, 1, n))
    ph = rng.uniform(0, 2 * math.pi, n)
    z = rng.uniform(0.5, 20.0, n)
    return np.stack([r * np.cos(ph) * z, r * np.sin(ph) * z, z], -1)


@pytest.mark.parametrize("key", list(CAMS))
def test_project_matches_cv2(key: str, rng: np.random.Generator) -> None:
    cam = make(key)
    pts = front_points(cam, rng, 2000)
    uv, ok = cam.project(pts)
    assert ok.all()
    ref, _ = cv2.projectPoints(np.ascontiguousarray(pts), np.zeros(3), np.zeros(3), cam.K, cam.dist_coeffs())
    assert np.abs(uv - ref[:, 0]).max() < 1e-9


@pytest.mark.parametrize("key", list(CAMS))
def test_unproject_matches_cv2_undistort(key: str, rng: np.random.Generator) -> None:
    cam = make(key)
    pts = front_points(cam, rng, 2000)
    uv, _ = cam.project(pts)
    rays, ok = cam.unproject(uv)
    assert ok.all()
    assert np.abs(rays[:, :2] / rays[:, 2:] - pts[:, :2] / pts[:, 2:]).max() < 1e-10
    # cv2's damped fixed point stalls next to the fold (measured: 5e-6 off at 0.95 r_max
    # for "full14" while our result matches the true point to 1e-15), so the oracle
    # comparison stays inside 0.8 r_max
    inner = np.hypot(pts[:, 0], pts[:, 1]) / pts[:, 2] < 0.8 * cam.r_max
    uv, rays, pts = uv[inner], rays[inner], pts[inner]
    ref = cv2.undistortPoints(
        np.ascontiguousarray(uv.reshape(-1, 1, 2)), cam.K, cam.dist_coeffs(), criteria=CRITERIA
    )[:, 0]
    assert np.abs(rays[:, :2] / rays[:, 2:] - ref).max() < 1e-9


def test_tilt_matrix_is_opencv_convention() -> None:
    """Only tau_y: R = R_y(tau_y); T = [[c, 0, s], [0, c, 0], [0, 0, 1]] R (hand-derived)."""
    t = 0.3
    c, s = math.cos(t), math.sin(t)
    r = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
    expect = np.array([[c, 0, s], [0, c, 0], [0, 0, 1]]) @ r
    from camgeo.cameras.opencv import tilt_matrix

    assert np.allclose(tilt_matrix(0.0, t), expect, atol=1e-15)


def test_monotonic_radius_closed_form() -> None:
    """k1 < 0 only: r (1 + k1 r^2) peaks at r = 1 / sqrt(-3 k1); beyond is invalid both ways."""
    cam = camgeo.OpenCV(width=640, height=480, fx=500.0, fy=500.0, cx=320.0, cy=240.0, k1=-0.3)
    rmax = 1 / math.sqrt(0.9)
    assert abs(cam.r_max - rmax) < 1e-12
    pts = np.array([[rmax * (1 - 1e-6), 0, 1.0], [rmax * (1 + 1e-6), 0, 1.0]])
    uv, ok = cam.project(pts)
    assert ok.tolist() == [True, False] and np.all(uv[1] == -1)
    peak = rmax * (1 - 0.3 * rmax**2)  # largest distorted radius
    rays, ok = cam.unproject(np.array([[320 + 500 * peak * 0.999, 240.0], [320 + 500 * peak * 1.001, 240.0]]))
    assert ok.tolist() == [True, False] and np.all(rays[1] == 0)


def test_denominator_bounds_the_domain() -> None:
    """k4 = -1, k1 = 1: g = (1 + s) / (1 - s), f increasing until the pole at r = 1."""
    cam = camgeo.OpenCV(width=640, height=480, fx=500.0, fy=500.0, cx=320.0, cy=240.0, k1=1.0, k4=-1.0)
    assert abs(cam.r_max - 1.0) < 1e-12
    _, ok = cam.project(np.array([[0.999, 0, 1.0], [1.001, 0, 1.0]]))
    assert ok.tolist() == [True, False]


def test_behind_camera_invalid() -> None:
    """cv2 mirrors z < 0; we do not."""
    cam = make("full14")
    uv, ok = cam.project(np.array([[0.1, 0.1, -1.0], [0.1, 0.1, 0.0], [0.0, 0.0, 0.0]]))
    assert not ok.any() and np.all(uv == -1.0)


def test_tilt_horizon() -> None:
    """With tau_y only and no distortion, w_t = sin(tau_y) x + cos(tau_y) must be > 0."""
    t = 1.0
    cam = camgeo.OpenCV(width=640, height=480, fx=500.0, fy=500.0, cx=320.0, cy=240.0, tau_y=t)
    edge = -1 / math.tan(t)
    uv, ok = cam.project(np.array([[edge * 0.999, 0.0, 1.0], [edge * 1.001, 0.0, 1.0]]))
    assert ok.tolist() == [True, False]
    rays, ok = cam.unproject(uv[:1])
    assert ok[0] and abs(rays[0, 0] / rays[0, 2] - edge * 0.999) < 1e-9


def test_fold_from_tangential_terms_invalid() -> None:
    """A strong p1 folds the plane: where the Jacobian determinant is <= 0 the point is invalid."""
    cam = camgeo.OpenCV(width=640, height=480, fx=500.0, fy=500.0, cx=320.0, cy=240.0, p1=0.5)
    # d y'' / d y' = 1 + 6 p1 y' at x' = 0 (g = 1): zero at y' = -1/3
    _, ok = cam.project(np.array([[0.0, -0.3, 1.0], [0.0, -0.4, 1.0]]))
    assert ok.tolist() == [True, False]


@pytest.mark.parametrize("key", list(CAMS))
def test_generic_properties(key: str, rng: np.random.Generator) -> None:
    """NumPy/Torch agreement, batch shapes, float32 bounds and gradcheck (see the fisheye file)."""
    run_properties(make(key), rng, 55.0)


@pytest.mark.parametrize("key", ["full14", "rational8", "radial"])
@settings(max_examples=25)
@given(uv=hnp.arrays(np.float64, (24, 2), elements=st.floats(-300.0, 1580.0)))
def test_round_trip_pixels_hypothesis(key: str, uv: np.ndarray) -> None:
    check_round_trip_pixels(make(key), uv)


@pytest.mark.parametrize("key", ["full14", "rational8", "radial"])
@settings(max_examples=25)
@given(pts=hnp.arrays(np.float64, (24, 3), elements=st.floats(-10.0, 10.0)))
def test_round_trip_rays_hypothesis(key: str, pts: np.ndarray) -> None:
    pts = pts[np.linalg.norm(pts, axis=-1) > 1e-3]
    check_round_trip_rays(make(key), pts)


def test_many_valid_pixels(rng: np.random.Generator) -> None:
    """The inverse converges over the whole image of a strongly distorted full model."""
    cam = make("full14")
    uv = np.stack([rng.uniform(-0.5, 1279.5, 5000), rng.uniform(-0.5, 959.5, 5000)], -1)
    _, ok = cam.unproject(uv)
    # this lens folds at r_max = 1.465 (distorted radius 0.855, smaller than the image
    # corners): everything well inside that radius must be valid, the corners are not.
    # The fold is found here from OpenCV's radial formula by dense sampling, not from the
    # model's own r_max / _radial (which the assertions would otherwise just repeat).
    k = FULL
    r = np.linspace(0.0, 3.0, 300001)
    s = r * r
    f = r * (1 + s * (k["k1"] + s * (k["k2"] + s * k["k3"]))) / (1 + s * (k["k4"] + s * (k["k5"] + s * k["k6"])))
    i = int(np.argmax(np.diff(f) <= 0))
    r_fold, peak = r[i], f[i]
    assert abs(r_fold - 1.465) < 1e-3 and abs(peak - 0.855) < 1e-3
    assert abs(cam.r_max - r_fold) < 2e-5
    rho = np.hypot((uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy)
    assert ok[rho < 0.95 * peak].all()
    assert not ok[rho > 1.05 * peak].any()
    check_round_trip_pixels(cam, uv)
    check_round_trip_rays(cam, directions(rng, 3000, 60.0))


def test_bad_parameters_name_the_parameter() -> None:
    kw = dict(width=640, height=480, fx=500.0, fy=500.0, cx=320.0, cy=240.0)
    for name in ("tau_x", "tau_y"):
        with pytest.raises(ValueError, match=name):
            camgeo.OpenCV(**kw, **{name: 2.0})
    with pytest.raises(ValueError, match="k5"):
        camgeo.OpenCV(**kw, k5=float("nan"))
    with pytest.raises(ValueError, match="fy"):
        camgeo.OpenCV(**{**kw, "fy": 0.0})
    with pytest.raises(TypeError, match="k7"):
        camgeo.OpenCV(**kw, k7=0.1)
