"""Edge chains, their lift to the sphere and great circles (camgeo.calib.lines), and the synthetic room renderer."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from camgeo.calib._room import render_room_scene, room_up
from camgeo.calib.lines import (
    edge_chains,
    fit_great_circle,
    fit_lines,
    grey_image,
    lift_chains,
    split_great_circles,
)

pytest.importorskip("cv2")


def _arc(normal: np.ndarray, start: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Unit rays on the great circle of ``normal``, from ``start`` (made perpendicular) through ``angles``."""
    n = normal / np.linalg.norm(normal)
    a = start - (start @ n) * n
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    return np.cos(angles)[:, None] * a + np.sin(angles)[:, None] * b


def _edge_image(x0: float, size: int = 64, angle: float = 0.0) -> np.ndarray:
    """An antialiased step edge (dark left, bright right) through ``(x0, size/2)``, tilted by ``angle``."""
    s = 8
    g = (np.arange(size * s) + 0.5) / s - 0.5
    uu, vv = np.meshgrid(g, g)
    side = (uu - x0) * math.cos(angle) + (vv - size / 2) * math.sin(angle) > 0
    return (side.reshape(size, s, size, s).mean(axis=(1, 3)) * 160 + 40).astype(np.float64)


# ------------------------------------------------------------------ great circles
def test_fit_great_circle_recovers_the_plane_and_its_orientation(rng: np.random.Generator) -> None:
    n_true = np.array([0.3, -0.8, 0.5])
    n_true /= np.linalg.norm(n_true)
    rays = _arc(n_true, np.array([0.0, 0.0, 1.0]), np.linspace(-0.4, 0.6, 80))
    noisy = rays + rng.normal(0, 1e-4, rays.shape)
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    n, res = fit_great_circle(noisy)
    assert math.degrees(math.acos(min(1.0, abs(n @ n_true)))) < 0.02
    assert n @ np.cross(noisy[0], noisy[-1]) > 0  # oriented along the traversal
    assert 3e-5 < res < 3e-4
    n_rev, _ = fit_great_circle(noisy[::-1])
    np.testing.assert_allclose(n_rev, -n, atol=1e-12)


def test_fit_great_circle_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="rays"):
        fit_great_circle(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="weights"):
        fit_great_circle(np.eye(3), weights=[1.0, -1.0, 1.0])


def test_split_great_circles_cuts_a_corner_at_the_corner() -> None:
    a = _arc(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.linspace(-0.5, 0.0, 60))
    corner = a[-1]
    b = _arc(np.array([1.0, 0.0, 0.0]), corner, np.linspace(0.0, 0.5, 61))[1:]
    pieces = split_great_circles(np.vstack([a, b]), tol=1e-4, min_points=5)
    assert len(pieces) == 2
    assert abs(pieces[0][1] - 60) <= 1 and abs(pieces[1][0] - 59) <= 1
    assert split_great_circles(a, tol=1e-4) == [(0, 60)]


def test_split_great_circles_handles_arcs_beyond_120_degrees() -> None:
    rays = _arc(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0]), np.linspace(-1.5, 1.5, 400))
    assert split_great_circles(rays, tol=1e-6) == [(0, 400)]


# ------------------------------------------------------------------ edges
@pytest.mark.parametrize("x0", [30.0, 30.3, 30.5, 31.25])
def test_edge_chains_are_subpixel_accurate_on_a_step(x0: float) -> None:
    chains = edge_chains(_edge_image(x0))
    assert len(chains) == 1
    c = chains[0]
    assert len(c) > 40 and c.dtype == np.float64 and c.shape[1] == 2
    assert abs(float(np.median(c[:, 0])) - x0) < 0.08  # camgeo pixel centres: pixel i covers [i-0.5, i+0.5]
    assert np.all(np.linalg.norm(np.diff(c, axis=0), axis=1) < 1.6)  # ordered, neighbours ~1 px apart


def test_edge_chains_are_cut_at_corners_and_short_chains_dropped() -> None:
    img = np.full((80, 80), 40.0)
    img[20:60, 20:60] = 200.0  # a square: four straight sides
    chains = edge_chains(img, min_length=12)
    assert 4 <= len(chains) <= 6
    for c in chains:  # every piece is one straight side (horizontal or vertical)
        spread = np.ptp(c, axis=0)
        assert min(spread) < 1.5
    assert edge_chains(img, min_length=200) == []


def test_edge_chains_ignore_the_border_of_nan_and_masked_regions() -> None:
    img = _edge_image(30.3)
    img[:, 45:] = np.nan  # an invalid region: its border is no edge
    chains = edge_chains(img)
    assert len(chains) == 1 and np.all(np.abs(chains[0][:, 0] - 30.3) < 0.5)
    mask = np.ones(img.shape, bool)
    mask[:, :36] = False
    assert edge_chains(img, mask=mask) == []
    assert edge_chains(np.full((64, 64), np.nan)) == []
    assert edge_chains(np.zeros((5, 5))) == []


def test_edge_and_image_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="image"):
        edge_chains(np.zeros((10, 10, 2)))
    with pytest.raises(TypeError, match="image"):
        edge_chains(np.zeros((10, 10), dtype=bool))
    with pytest.raises(ValueError, match="mask"):
        edge_chains(np.zeros((10, 10)), mask=np.ones((5, 5), bool))
    with pytest.raises(ValueError, match="low"):
        edge_chains(np.zeros((10, 10)), low=50, high=10)
    grey, finite = grey_image(np.array([[0.0, 1.0], [0.5, np.nan]]))
    np.testing.assert_allclose(grey, [[0.0, 255.0], [127.5, 0.0]])
    assert finite.tolist() == [[True, True], [True, False]]


# ------------------------------------------------------------------ lifting
def test_lift_chains_cut_at_invalid_points_and_keep_pixels() -> None:
    cam = camgeo.Pinhole(100, 80, fx=80.0, fy=80.0, cx=49.5, cy=39.5)
    line = np.stack([np.linspace(-30, 90, 121), np.full(121, 20.0)], axis=1)  # starts left of the image
    lifted = lift_chains([line], cam, min_points=5)
    assert len(lifted) == 1 and lifted[0].chain == 0
    np.testing.assert_array_equal(lifted[0].pixels, line[30:])
    rays = lifted[0].rays
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    back, ok = cam.project(rays)
    assert ok.all()
    np.testing.assert_allclose(back, line[30:], atol=1e-9)
    _, res = fit_great_circle(rays)  # a straight pixel line of a pinhole is a great circle
    assert res < 1e-12
    with pytest.raises(ValueError, match=r"chains\[0\]"):
        lift_chains([np.zeros((4, 3))], cam)


# ------------------------------------------------------------------ the room renderer
KB190 = camgeo.KannalaBrandt(320, 320, fx=96.0, fy=96.0, cx=159.5, cy=159.5, k1=0.0, k2=0.0, k3=0.0, k4=0.0)


def test_room_render_ground_truth_follows_camgeo_rotation() -> None:
    p, r = math.radians(20.0), math.radians(-5.0)
    scene = render_room_scene(camgeo.Pinhole(64, 48, fx=50.0, fy=50.0, cx=31.5, cy=23.5), pitch=p, roll=r,
                              supersample=1)
    R = camgeo.rotation_from_pitch_roll(p, r)
    np.testing.assert_allclose(scene.R_world_from_cam, R, atol=1e-12)
    np.testing.assert_allclose(scene.up, R.T @ [0.0, -1.0, 0.0], atol=1e-12)
    assert scene.up[2] > 0  # pitched up: the world's up leans towards the optical axis
    np.testing.assert_allclose(room_up(np.eye(3)), [0.0, -1.0, 0.0])
    assert scene.image.shape == (48, 64) and scene.image.dtype == np.uint8


def test_room_render_blackens_rays_outside_the_image_circle() -> None:
    scene = render_room_scene(KB190, max_angle=math.radians(95.0), supersample=1, color=True)
    rays, _ = KB190.rays()
    outside = rays[..., 2] < math.cos(math.radians(95.0))
    assert outside.any() and not scene.valid[outside].any() and scene.valid[~outside].all()
    assert np.all(scene.image[outside] == 0) and scene.image.shape == (320, 320, 3)
    assert scene.image[~outside].mean() > 40


def test_room_lines_are_manhattan_great_circles() -> None:
    """Most lines found in a rendered fisheye room are perpendicular to a world axis (Manhattan lines)."""
    scene = render_room_scene(KB190, pitch=0.3, roll=0.05, seed=0, max_angle=math.radians(95.0))
    lines = fit_lines(lift_chains(edge_chains(scene.image, mask=scene.valid), KB190))
    assert len(lines) > 60
    axes = scene.R_world_from_cam  # rows: the world axes in the camera frame (R.T @ e_k)
    normals = np.array([ln.normal for ln in lines])
    dist = np.abs(normals @ axes.T).min(axis=1)
    weights = np.array([ln.span for ln in lines])
    # about 0.6 degrees per pixel here: 90 % of the arc length lies within 1 degree of a Manhattan circle
    assert np.sum(weights * (dist < math.sin(math.radians(1.0)))) / weights.sum() > 0.9
    assert all(ln.residual < 0.01 for ln in lines)


def test_room_render_checks_its_arguments() -> None:
    with pytest.raises(ValueError, match="supersample"):
        render_room_scene(KB190, supersample=0)
    with pytest.raises(ValueError, match="R_world_from_cam"):
        render_room_scene(KB190, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="position"):
        render_room_scene(KB190, position=(100.0, 0.0, 0.0))
