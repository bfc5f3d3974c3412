"""KannalaBrandt, Equirectangular and Pinhole against OpenCV, pycolmap, closed forms and
round trips (including rays past 90 degrees, where the oracles are wrong)."""

from __future__ import annotations

import math

import conftest
import numpy as np
import pytest
from conftest import assert_pixel_round_trip, requires_cv2, requires_pycolmap, requires_torch
from hypothesis import given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.cameras.equirectangular import Equirectangular
from camgeo.cameras.kannala_brandt import KannalaBrandt
from camgeo.cameras.pinhole import Pinhole

W, H = 1000, 800
K4 = dict(fx=300.0, fy=305.0, cx=499.5, cy=401.2)
KB_COEFFS = {
    "equidistant": (0.0, 0.0, 0.0, 0.0),
    "typical": (-0.02, 0.003, -0.0005, 0.00005),
    "strong": (0.05, -0.01, 0.002, -0.0003),
    "folding": (-0.08, 0.0, 0.0, 0.0),  # d'(theta) = 1 - 0.24 theta^2 = 0 at 117.9 deg
}


def kb(name: str) -> KannalaBrandt:
    k1, k2, k3, k4 = KB_COEFFS[name]
    return KannalaBrandt(width=W, height=H, k1=k1, k2=k2, k3=k3, k4=k4, **K4)


def ray_at(theta, phi):
    theta, phi = np.broadcast_arrays(np.asarray(theta, dtype=np.float64), np.asarray(phi, dtype=np.float64))
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)


def ray_lonlat(lon, lat):
    lon, lat = np.broadcast_arrays(np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64))
    return np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)], axis=-1)


def theta_d(coeffs, theta):
    k1, k2, k3, k4 = coeffs
    t2 = theta * theta
    return theta * (1 + k1 * t2 + k2 * t2**2 + k3 * t2**3 + k4 * t2**4)


def random_rays(rng, n, tmax):
    theta = tmax * np.sqrt(rng.uniform(0, 1, n))
    return ray_at(theta, rng.uniform(-math.pi, math.pi, n)), theta


# ------------------------------------------------------------ Kannala-Brandt oracles
@requires_cv2
@pytest.mark.parametrize("name", ["equidistant", "typical", "strong"])
def test_kb_matches_cv2_fisheye_project(name, rng):
    import cv2

    cam = kb(name)
    X, theta = random_rays(rng, 4000, min(cam.theta_max, math.radians(170)))
    X = X * rng.uniform(0.1, 10, (4000, 1))
    uv, ok = cam.project(X)
    assert ok.all()
    ref, _ = cv2.fisheye.projectPoints(
        np.ascontiguousarray(X.reshape(-1, 1, 3)), np.zeros(3), np.zeros(3), cam.K,
        np.array(KB_COEFFS[name]),
    )
    ref = ref.reshape(-1, 2)
    front = X[:, 2] > 0  # OpenCV uses atan(r/z): it mirrors points with z < 0
    np.testing.assert_allclose(uv[front], ref[front], atol=1e-9)
    assert np.abs(uv[~front] - ref[~front]).max() > 1.0  # and really does differ behind


@requires_cv2
@pytest.mark.parametrize("name", ["equidistant", "typical", "strong"])
def test_kb_matches_cv2_fisheye_undistort(name, rng):
    import cv2

    cam = kb(name)
    X, theta = random_rays(rng, 4000, math.radians(85))
    # OpenCV clamps theta_d to pi/2: compare where theta < 85 deg and theta_d < pi/2
    sel = theta_d(KB_COEFFS[name], theta) < math.pi / 2
    assert sel.mean() > 0.9
    X = X[sel]
    uv, ok = cam.project(X)
    rays, ok2 = cam.unproject(uv)
    assert ok.all() and ok2.all()
    ref = cv2.fisheye.undistortPoints(
        np.ascontiguousarray(uv.reshape(-1, 1, 2)), cam.K, np.array(KB_COEFFS[name])
    ).reshape(-1, 2)
    np.testing.assert_allclose(rays[:, :2] / rays[:, 2:], ref, atol=1e-10)
    np.testing.assert_allclose(rays, X, atol=1e-12)


@requires_pycolmap
@pytest.mark.parametrize("name", ["equidistant", "typical", "strong"])
def test_kb_matches_pycolmap_opencv_fisheye(name, rng):
    import pycolmap

    cam = kb(name)
    pc = pycolmap.Camera(
        model="OPENCV_FISHEYE", width=W, height=H,
        params=[K4["fx"], K4["fy"], K4["cx"] + 0.5, K4["cy"] + 0.5, *KB_COEFFS[name]],
    )
    # COLMAP's fisheye uses atan of x/z: right only for rays below 90 deg
    X, _ = random_rays(rng, 3000, math.radians(89.5))
    conftest.assert_matches_pycolmap(cam, pc, X, tol=1e-9)


def test_kb_equidistant_closed_form_full_sphere():
    cam = kb("equidistant")
    theta = np.radians([0.0, 10.0, 45.0, 89.9, 90.0, 120.0, 170.0, 179.0])
    phi = np.linspace(-3.0, 3.0, theta.size)
    X = ray_at(theta, phi)
    uv, ok = cam.project(X * 7.0)
    assert ok.all()
    # k = 0: rho = theta exactly (equidistant), in the azimuth of the ray
    np.testing.assert_allclose(uv[:, 0], K4["fx"] * theta * np.cos(phi) + K4["cx"], atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], K4["fy"] * theta * np.sin(phi) + K4["cy"], atol=1e-9)
    rays, ok2 = cam.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, X, atol=1e-12)
    # the back pole has no azimuth and pixels past rho = pi have no ray
    _, ok = cam.project(np.array([0.0, 0.0, -1.0]))
    rays, ok = cam.unproject(np.array([K4["cx"] + 1.0001 * math.pi * K4["fx"], K4["cy"]]))
    assert not ok and rays.tolist() == [0.0, 0.0, 0.0]


def test_kb_fold_limit():
    cam = kb("folding")
    tmax = math.sqrt(1 / 0.24)  # d'(theta) = 1 + 3 k1 theta^2 = 0
    assert cam.theta_max == pytest.approx(tmax, rel=1e-9)
    inside = ray_at(np.array([tmax - 1e-3, 1.7, 1.0]), np.array([0.3, -2.0, 1.0]))
    uv, ok = cam.project(inside)
    assert ok.all()
    rays, ok2 = cam.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, inside, atol=1e-9)
    uv, ok = cam.project(ray_at(np.array([tmax + 1e-3, 2.5]), 0.3))
    assert not ok.any() and (uv == -1.0).all()
    rho_max = tmax * (1 - 0.08 * tmax * tmax)
    rays, ok = cam.unproject(np.array([K4["cx"], K4["cy"] + 1.001 * rho_max * K4["fy"]]))
    assert not ok and rays.tolist() == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", sorted(KB_COEFFS))
@settings(max_examples=30)
@given(frac=st.floats(0.0, 0.999), phi=st.floats(-math.pi, math.pi), scale=st.floats(1e-3, 1e3))
def test_kb_roundtrip_rays(name, frac, phi, scale):
    cam = kb(name)
    X = ray_at(cam.theta_max * frac, phi)
    uv, ok = cam.project(X * scale)
    assert ok
    rays, ok2 = cam.unproject(uv)
    assert ok2
    assert np.abs(rays - X).max() < 1e-9


@pytest.mark.parametrize("name", sorted(KB_COEFFS))
@settings(max_examples=30)
@given(frac=st.floats(0.0, 0.999), phi=st.floats(-math.pi, math.pi))
def test_kb_roundtrip_pixels(name, frac, phi):
    cam = kb(name)
    r = cam.rho_max * frac
    uv = np.array([K4["cx"] + K4["fx"] * r * math.cos(phi), K4["cy"] + K4["fy"] * r * math.sin(phi)])
    assert_pixel_round_trip(cam, uv)


# ---------------------------------------------------------------- Equirectangular
@requires_pycolmap
def test_erp_matches_pycolmap(rng):
    import pycolmap

    erp = Equirectangular.full(300)
    pc = pycolmap.Camera(model="EQUIRECTANGULAR", width=600, height=300, params=[600.0, 300.0])
    # stay off the +-180 deg seam, where the two pick different edges of the image
    lon = rng.uniform(-math.pi + 1e-6, math.pi - 1e-6, 3000)
    lat = rng.uniform(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6, 3000)
    X = ray_lonlat(lon, lat) * rng.uniform(0.1, 10, (3000, 1))
    uv, ok = erp.project(X)
    assert ok.all()
    np.testing.assert_allclose(uv, pc.img_from_cam(X) - 0.5, atol=1e-9)  # COLMAP = ours + 0.5
    rays, ok2 = erp.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, pc.cam_ray_from_img(uv + 0.5), atol=1e-12)


def test_erp_closed_form(rng):
    erp = Equirectangular(width=640, height=300, fx=110.0, fy=95.0, cx=300.0, cy=160.0)
    lon = rng.uniform(-math.pi + 1e-3, math.pi - 1e-3, 500) + erp.center_lon
    lat = rng.uniform(-math.pi / 2, math.pi / 2, 500)
    uv, ok = erp.project(ray_lonlat(lon, lat) * 3.0)
    assert ok.all()
    # DESIGN.md: u = fx lon + cx, v = fy lat + cy, latitude positive downward
    np.testing.assert_allclose(uv[:, 0], 110.0 * lon + 300.0, atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], 95.0 * lat + 160.0, atol=1e-9)
    rays, ok2 = erp.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, ray_lonlat(lon, lat), atol=1e-12)
    # down (+y) is at the bottom of the image
    uv, _ = erp.project(np.array([0.0, 1.0, 1e-9]))
    assert uv[1] == pytest.approx(95.0 * math.pi / 2 + 160.0)


def test_erp_full_geometry():
    erp = Equirectangular.full(100)
    assert erp.size == (200, 100)
    assert erp.fx == erp.fy == pytest.approx(100 / math.pi)
    assert (erp.cx, erp.cy) == (99.5, 49.5)
    # image edges are lon = -pi / +pi and lat = -pi/2 (up) / +pi/2 (down)
    rays, ok = erp.unproject(np.array([[-0.5, 49.5], [199.5, 49.5], [99.5, -0.5], [99.5, 99.5]]))
    assert ok.all()
    np.testing.assert_allclose(rays, [[0, 0, -1], [0, 0, -1], [0, -1, 0], [0, 1, 0]], atol=1e-12)
    assert erp.center_lon == 0.0 and erp.center_lat == 0.0
    uv, _ = erp.project(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(uv, [[99.5, 49.5], [149.5, 49.5], [49.5, 49.5]], atol=1e-12)


@pytest.mark.parametrize("lat,lon", [(0.0, 0.0), (-0.4, 0.3), (0.7, -2.5), (-0.2, math.pi - 0.05)])
def test_erp_patch_geometry(lat, lon):
    erp_h, h, w = 1400, 500, 700  # the DAC indoor crop
    patch = Equirectangular.patch(erp_h, h, w, lat=lat, lon=lon)
    assert patch.size == (w, h)
    assert patch.fx == patch.fy == pytest.approx(erp_h / math.pi)
    assert patch.center_lat == pytest.approx(lat, abs=1e-12)
    assert patch.center_lon == pytest.approx(lon, abs=1e-12)
    rays, ok = patch.unproject(np.array([(w - 1) / 2, (h - 1) / 2]))
    assert ok
    np.testing.assert_allclose(rays, ray_lonlat(lon, lat), atol=1e-12)
    # DAC angular extent: hFOV = h / erp_h * pi, wFOV = w / (2 erp_h) * 2 pi (pixel edges)
    edge, _ = patch.unproject(np.array([[(w - 1) / 2, -0.5], [(w - 1) / 2, h - 0.5]]))
    lat_edges = np.arcsin(edge[:, 1])
    assert lat_edges[1] - lat_edges[0] == pytest.approx(h / erp_h * math.pi, abs=1e-9)
    uv, _ = patch.project(ray_lonlat(lon + np.array([-w / 2, w / 2]) * math.pi / erp_h, lat))
    np.testing.assert_allclose(uv[:, 0], [-0.5, w - 0.5], atol=1e-9)


def test_erp_patch_is_a_crop_of_the_full_erp():
    full = Equirectangular.full(100)
    left, top, w, h = 50, 20, 60, 40
    crop = full.cropped(left, top, w, h)
    lon = (left + (w - 1) / 2 - full.cx) / full.fx
    lat = (top + (h - 1) / 2 - full.cy) / full.fy
    patch = Equirectangular.patch(100, h, w, lat=lat, lon=lon)
    for k in ("fx", "fy", "cx", "cy"):
        assert patch.params[k] == pytest.approx(crop.params[k], abs=1e-12)


def test_erp_longitude_wrap_around_patch_centre():
    # a patch straddling the +-180 deg seam: longitudes are unwrapped around its centre
    lon0 = math.radians(175.0)
    patch = Equirectangular.patch(360, 60, 120, lat=0.1, lon=lon0)
    lons = np.radians(np.linspace(160.0, 190.0, 61))
    lons = (lons + math.pi) % (2 * math.pi) - math.pi  # as a caller would hand them: in [-pi, pi)
    uv, ok = patch.project(ray_lonlat(lons, 0.1))
    assert ok.all()
    du = np.diff(uv[:, 0])
    np.testing.assert_allclose(du, du[0], atol=1e-9)  # continuous and uniform across the seam
    assert du[0] == pytest.approx(patch.fx * math.radians(0.5))
    rays, ok2 = patch.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, ray_lonlat(lons, 0.1), atol=1e-12)
    # the direction opposite the centre sits half a turn away, on either side
    uv, _ = patch.project(ray_lonlat(lon0 + math.pi + 1e-6, 0.0))
    assert abs(uv[0] - ((120 - 1) / 2 - patch.fx * math.pi)) < 1e-3


@settings(max_examples=40)
@given(lon=st.floats(-math.pi + 1e-9, math.pi - 1e-9), lat=st.floats(-1.5707, 1.5707),
       scale=st.floats(1e-3, 1e3))
def test_erp_roundtrip(lon, lat, scale):
    erp = Equirectangular.patch(512, 100, 300, lat=-0.3, lon=1.0)
    X = ray_lonlat(lon, lat)
    uv, ok = erp.project(X * scale)
    assert ok
    rays, ok2 = erp.unproject(uv)
    assert ok2
    assert np.abs(rays - X).max() < 1e-9
    uv2, _ = erp.project(rays)
    assert np.abs(uv2 - uv).max() < 1e-6


def test_erp_invalid():
    erp = Equirectangular.full(64)
    uv, ok = erp.project(np.array([[0.0, 0.0, 0.0], [np.inf, 0.0, 1.0]]))
    assert not ok.any() and (uv == -1).all()
    # latitude beyond the poles / longitude beyond the 2 pi window
    rays, ok = erp.unproject(np.array([[10.0, -5.0], [10.0, 70.0], [-30.0, 20.0], [160.0, 20.0]]))
    assert not ok.any() and (rays == 0).all()


# ------------------------------------------------------------------------ Pinhole
@requires_cv2
def test_pinhole_matches_cv2_project_points(rng):
    import cv2

    cam = Pinhole(width=640, height=480, fx=500.0, fy=510.0, cx=319.5, cy=239.5)
    X = rng.normal(size=(500, 3))
    X[:, 2] = np.abs(X[:, 2]) + 0.05
    uv, ok = cam.project(X)
    assert ok.all()
    ref, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, np.zeros(5))
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)
    rays, ok2 = cam.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, X / np.linalg.norm(X, axis=1, keepdims=True), atol=1e-12)
    # behind the camera: invalid, never mirrored
    uv, ok = cam.project(np.array([[0.1, 0.2, -1.0], [1.0, 0.0, 0.0]]))
    assert not ok.any() and (uv == -1).all()


@settings(max_examples=30)
@given(mx=st.floats(-50, 50), my=st.floats(-50, 50))
def test_pinhole_roundtrip(mx, my):
    cam = Pinhole(width=640, height=480, fx=500.0, fy=510.0, cx=319.5, cy=239.5)
    uv = np.array([cam.cx + cam.fx * mx, cam.cy + cam.fy * my])
    rays, ok = cam.unproject(uv)
    assert ok and rays[2] > 0 and abs(np.linalg.norm(rays) - 1) < 1e-12
    uv2, ok2 = cam.project(rays)
    assert ok2 and np.abs(uv2 - uv).max() < 1e-6


# ---------------------------------------------------------------- torch and grads
CAMS = {
    "kb_typical": kb("typical"),
    "kb_strong": kb("strong"),
    "kb_equidistant": kb("equidistant"),
    "erp_patch": Equirectangular.patch(512, 100, 300, lat=-0.3, lon=1.0),
    "pinhole": Pinhole(width=640, height=480, fx=500.0, fy=510.0, cx=319.5, cy=239.5),
}


def _sample(cam, rng, n):
    if isinstance(cam, KannalaBrandt):
        return random_rays(rng, n, 0.98 * min(cam.theta_max, math.pi))[0]
    if isinstance(cam, Pinhole):
        return random_rays(rng, n, math.radians(80))[0]
    return ray_lonlat(rng.uniform(-2.0, 2.0, n) + cam.center_lon, rng.uniform(-1.4, 1.4, n))


@requires_torch
@pytest.mark.parametrize("name", sorted(CAMS))
def test_numpy_torch_agree(name, rng, device):
    import torch

    cam = CAMS[name]
    X = _sample(cam, rng, 300)
    uv, ok = cam.project(X)
    uvt, okt = cam.project(torch.as_tensor(X, device=device))
    assert uvt.device.type == device
    np.testing.assert_array_equal(okt.cpu().numpy(), ok)
    np.testing.assert_allclose(uvt.cpu().numpy(), uv, atol=1e-12 * 1e3, rtol=1e-12)
    rays, okr = cam.unproject(uv)
    rt, okrt = cam.unproject(torch.as_tensor(uv, device=device))
    np.testing.assert_array_equal(okrt.cpu().numpy(), okr)
    np.testing.assert_allclose(rt.cpu().numpy(), rays, atol=1e-12)


@requires_torch
@pytest.mark.parametrize("name", sorted(CAMS))
def test_gradcheck(name, rng):
    cam = CAMS[name]
    X = _sample(cam, rng, 6) * 2.0
    conftest.assert_gradcheck(cam, X)


@requires_torch
def test_kb_gradient_finite_on_axis():
    import torch

    cam = kb("typical")
    X = torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64, requires_grad=True)
    uv, ok = cam.project(X)
    uv.sum().backward()
    assert bool(ok.all()) and torch.isfinite(X.grad).all()
    np.testing.assert_allclose(X.grad.numpy(), [[K4["fx"], K4["fy"], 0.0]], atol=1e-9)
    q = torch.tensor([[K4["cx"], K4["cy"]]], dtype=torch.float64, requires_grad=True)
    rays, _ = cam.unproject(q)
    (rays[..., 0] + 2.0 * rays[..., 1]).sum().backward()
    assert torch.isfinite(q.grad).all()
    # equals central differences: d(theta)/d(rho) = 1 / d'(0) = 1 at the axis
    np.testing.assert_allclose(q.grad.numpy(), [[1 / K4["fx"], 2 / K4["fy"]]], rtol=1e-9)


# ---------------------------------------------------------------------- parameters
def test_bad_parameters():
    with pytest.raises(ValueError, match="fx"):
        KannalaBrandt(width=W, height=H, fx=-1.0, fy=300.0, cx=0.0, cy=0.0)
    with pytest.raises(ValueError, match="k2"):
        KannalaBrandt(width=W, height=H, k2=float("inf"), **K4)
    with pytest.raises(TypeError, match="k5"):
        KannalaBrandt(width=W, height=H, k5=0.1, **K4)
    with pytest.raises(ValueError, match="height"):
        Equirectangular.full(0)
    with pytest.raises(ValueError, match="erp_height"):
        Equirectangular.patch(-3, 10, 10)
    with pytest.raises(ValueError, match="lat"):
        Equirectangular.patch(100, 10, 10, lat=2.0)
    with pytest.raises(ValueError, match="lon"):
        Equirectangular.patch(100, 10, 10, lon=float("nan"))
    with pytest.raises(ValueError, match="fy"):
        Pinhole(width=10, height=10, fx=1.0, fy=0.0, cx=0.0, cy=0.0)


def test_registry_names():
    assert camgeo.KannalaBrandt is KannalaBrandt
    assert camgeo.Equirectangular is Equirectangular
    for cam in CAMS.values():
        assert camgeo.camera_from_dict(cam.to_dict()) == cam
