"""Mei, UCM, EUCM and Double Sphere against OpenCV omnidir, pycolmap EUCM, the papers'
closed forms, the equivalences between the models and round trips over the valid domain."""

from __future__ import annotations

import functools
import math

import conftest
import numpy as np
import pytest
from conftest import assert_pixel_round_trip, requires_cv2, requires_pycolmap, requires_torch
from hypothesis import given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.cameras.unified import DoubleSphere, ExtendedUnified, Mei, UnifiedCamera

W, H = 1000, 800
K4 = dict(fx=300.0, fy=310.0, cx=499.5, cy=401.25)

MEI_RADTAN_A = dict(xi=0.9, k1=-0.1, k2=0.02, p1=1e-3, p2=-1e-3)  # the research-note case
MEI_RADTAN_B = dict(xi=1.6, k1=-0.2, k2=0.05, p1=2e-3, p2=1e-3)  # > 180 degree FoV

CAMERAS = {
    "mei_plain_0.5": Mei(width=W, height=H, xi=0.5, **K4),
    "mei_plain_1.7": Mei(width=W, height=H, xi=1.7, **K4),
    "mei_radtan_a": Mei(width=W, height=H, **MEI_RADTAN_A, **K4),
    "mei_radtan_b": Mei(width=W, height=H, **MEI_RADTAN_B, **K4),
    "mei_pinhole_radtan": Mei(width=W, height=H, xi=0.0, k1=-0.05, k2=0.01, p1=1e-3, p2=5e-4, **K4),
    "ucm_0.3": UnifiedCamera(width=W, height=H, alpha=0.3, **K4),
    "ucm_0.65": UnifiedCamera(width=W, height=H, alpha=0.65, **K4),
    "ucm_1": UnifiedCamera(width=W, height=H, alpha=1.0, **K4),
    "eucm_0.4": ExtendedUnified(width=W, height=H, alpha=0.4, beta=0.7, **K4),
    "eucm_0.62": ExtendedUnified(width=W, height=H, alpha=0.62, beta=1.1, **K4),
    "ds_basalt": DoubleSphere(width=W, height=H, xi=-0.075, alpha=0.744, **K4),
    "ds_neg_low": DoubleSphere(width=W, height=H, xi=-0.4, alpha=0.2, **K4),
    "ds_pos": DoubleSphere(width=W, height=H, xi=0.6, alpha=0.58, **K4),
    "ds_one": DoubleSphere(width=W, height=H, xi=1.0, alpha=0.3, **K4),
}


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def ray_at(theta, phi):
    theta, phi = np.broadcast_arrays(np.asarray(theta, dtype=np.float64), np.asarray(phi, dtype=np.float64))
    return np.stack(
        [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1
    )


def boundary_angle(cam) -> float:
    """Largest incidence angle of Omega, from the model definitions (not from the code)."""
    p = cam.params
    if isinstance(cam, Mei):
        xi = p["xi"]
        w = xi if xi <= 1 else 1 / xi
        return math.acos(-w)
    if isinstance(cam, (UnifiedCamera, ExtendedUnified)):
        a = p["alpha"]
        w = a / (1 - a) if a <= 0.5 else (1 - a) / a
        if isinstance(cam, UnifiedCamera):
            return math.acos(-w)
        b = p["beta"]
        # z = -w rho with rho = sqrt(b sin^2 + cos^2): cos = -w sqrt(b) sin / sqrt(1 - w^2)
        return math.pi / 2 + math.atan(w * math.sqrt(b) / math.sqrt(1 - w * w)) if w < 1 else math.pi
    return _ds_boundary_angle(p["xi"], p["alpha"])


@functools.cache
def _ds_boundary_angle(xi: float, a: float) -> float:
    # Double Sphere: brute-force the sign change of the UCM condition on the shifted sphere
    w1 = a / (1 - a) if a <= 0.5 else (1 - a) / a
    c = np.linspace(-1, 1, 2_000_001)
    ok = (xi + c) > -w1 * np.sqrt(np.maximum(1 + 2 * xi * c + xi * xi, 0))
    return math.acos(c[np.argmax(ok)])


def sample_rays(rng, cam, n, frac_max=0.999):
    tmax = boundary_angle(cam)
    theta = tmax * rng.uniform(0, frac_max, n) ** 0.5
    return ray_at(theta, rng.uniform(-math.pi, math.pi, n))


# ------------------------------------------------------------------ OpenCV omnidir
def _cv_project(cam, X):
    import cv2

    p = cam.params
    D = np.array([p["k1"], p["k2"], p["p1"], p["p2"]], dtype=np.float64)
    pts = np.ascontiguousarray(X.reshape(-1, 1, 3), dtype=np.float64)
    uv, _ = cv2.omnidir.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, float(p["xi"]), D)
    return uv.reshape(-1, 2)


def _cv_undistort(cam, uv):
    import cv2

    p = cam.params
    D = np.array([p["k1"], p["k2"], p["p1"], p["p2"]], dtype=np.float64)
    src = np.ascontiguousarray(uv.reshape(-1, 1, 2), dtype=np.float64)
    out = cv2.omnidir.undistortPoints(src, cam.K, D, np.array([p["xi"]], dtype=np.float64), np.eye(3))
    return out.reshape(-1, 2)


@requires_cv2
@pytest.mark.parametrize(
    "name", ["mei_plain_0.5", "mei_plain_1.7", "mei_radtan_a", "mei_radtan_b", "mei_pinhole_radtan"]
)
def test_mei_matches_cv2_omnidir_project(name, rng):
    cam = CAMERAS[name]
    # OpenCV has no validity test, but on Omega its formula is ours: compare there,
    # including rays past 90 and (xi > 1) past the 180 degree field of view.
    X = sample_rays(rng, cam, 4000, frac_max=0.98) * rng.uniform(0.2, 5.0, (4000, 1))
    uv, ok = cam.project(X)
    assert ok.all()
    ref = _cv_project(cam, X)
    np.testing.assert_allclose(uv, ref, rtol=1e-11, atol=1e-8)
    if cam.xi > 0:
        assert np.degrees(np.arccos(unit(X)[:, 2])).max() > 100


@requires_cv2
@pytest.mark.parametrize("name", ["mei_plain_0.5", "mei_plain_1.7", "mei_radtan_a", "mei_radtan_b"])
def test_mei_matches_cv2_omnidir_undistort(name, rng):
    cam = CAMERAS[name]
    # cv2.omnidir.undistortPoints returns x/z (meaningless at and past 90 deg) after 20
    # fixed-point iterations (inaccurate far out): compare only on rays below 80 deg.
    theta = np.radians(80.0) * np.sqrt(rng.uniform(0, 1, 2000))
    X = ray_at(theta, rng.uniform(-math.pi, math.pi, 2000))
    uv, ok = cam.project(X)
    assert ok.all()
    rays, ok2 = cam.unproject(uv)
    assert ok2.all()
    ref = _cv_undistort(cam, uv)
    np.testing.assert_allclose(rays[:, :2] / rays[:, 2:], ref, atol=1e-10)
    np.testing.assert_allclose(rays, X, atol=1e-12)


def test_mei_without_distortion_closed_form():
    xi = 1.3
    cam = Mei(width=W, height=H, xi=xi, **K4)
    for theta in np.radians([0.0, 30.0, 89.0, 91.0, 120.0, 135.0]):
        X = ray_at(theta, 0.4)
        uv, ok = cam.project(X * 3.0)
        assert ok
        # stereographic-like formula of the Mei model: r = sin t / (cos t + xi)
        r = math.sin(theta) / (math.cos(theta) + xi)
        assert uv[0] == pytest.approx(K4["fx"] * r * math.cos(0.4) + K4["cx"], abs=1e-9)
        assert uv[1] == pytest.approx(K4["fy"] * r * math.sin(0.4) + K4["cy"], abs=1e-9)
    # past the tangent point zs = -1/xi the projection is not injective: invalid
    bad = ray_at(math.acos(-1 / xi) + 1e-6, 0.4)
    uv, ok = cam.project(bad)
    assert not ok and uv.tolist() == [-1.0, -1.0]
    # a pixel beyond the image of the tangent circle (r^2 > 1/(xi^2-1)) has no ray
    rho = 1.0 / math.sqrt(xi * xi - 1.0)
    rays, ok = cam.unproject(np.array([K4["cx"] + 1.001 * rho * K4["fx"], K4["cy"]]))
    assert not ok and rays.tolist() == [0.0, 0.0, 0.0]


def test_mei_fov_beyond_180():
    cam = CAMERAS["mei_radtan_b"]  # xi = 1.6: Omega reaches acos(-1/1.6) = 128.7 deg
    X = ray_at(np.radians(125.0), np.linspace(-3, 3, 7))
    uv, ok = cam.project(X)
    assert ok.all()
    rays, ok2 = cam.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, X, atol=1e-10)
    _, ok = cam.project(ray_at(np.radians(130.0), 0.3))
    assert not ok


def test_mei_radial_fold_is_invalid():
    # k1 < 0, k2 = 0: r (1 + k1 r^2) stops increasing at r^2 = -1/(3 k1)
    k1 = -0.2
    cam = Mei(width=W, height=H, xi=0.8, k1=k1, **K4)
    rmax = math.sqrt(-1 / (3 * k1))
    assert cam.r_max == pytest.approx(rmax, rel=1e-12)
    # undistorted radius r = sin t / (cos t + xi): pick angles just inside / outside r_max
    t_in = _angle_for_radius(0.99 * rmax, 0.8)
    t_out = _angle_for_radius(1.01 * rmax, 0.8)
    _, ok_in = cam.project(ray_at(t_in, 0.2))
    _, ok_out = cam.project(ray_at(t_out, 0.2))
    assert ok_in and not ok_out
    # pixels beyond the largest distorted radius have no preimage on the branch
    rho_max = rmax * (1 + k1 * rmax * rmax)
    rays, ok = cam.unproject(np.array([K4["cx"] + 1.01 * rho_max * K4["fx"], K4["cy"]]))
    assert not ok and rays.tolist() == [0.0, 0.0, 0.0]


def _angle_for_radius(r, xi):
    lo, hi = 0.0, math.acos(-min(xi, 1 / xi)) - 1e-12
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.sin(mid) / (math.cos(mid) + xi) < r:
            lo = mid
        else:
            hi = mid
    return lo


# --------------------------------------------------------------------- pycolmap EUCM
@requires_pycolmap
@pytest.mark.parametrize("alpha,beta", [(0.62, 1.1), (0.4, 0.7), (0.9, 2.0), (0.0, 1.0)])
def test_eucm_matches_pycolmap(alpha, beta, rng):
    import pycolmap

    cam = ExtendedUnified(width=W, height=H, alpha=alpha, beta=beta, **K4)
    pc = pycolmap.Camera(
        model="EUCM", width=W, height=H,
        params=[K4["fx"], K4["fy"], K4["cx"] + 0.5, K4["cy"] + 0.5, alpha, beta],
    )
    # COLMAP rejects rays >= 90 deg by default (cheirality): compare below.
    theta = np.radians(89.0) * np.sqrt(rng.uniform(0, 1, 3000))
    X = ray_at(theta, rng.uniform(-math.pi, math.pi, 3000)) * rng.uniform(0.5, 4, (3000, 1))
    conftest.assert_matches_pycolmap(cam, pc, X, tol=1e-9, ray_tol=1e-12)
    if boundary_angle(cam) > math.radians(101):
        # past 90 deg COLMAP answers NaN; ours is valid and round-trips
        X = ray_at(math.radians(100.0), 0.5)
        assert np.isnan(pc.img_from_cam(X[None])).all()
        uv, ok = cam.project(X)
        rays, ok2 = cam.unproject(uv)
        assert ok and ok2
        np.testing.assert_allclose(rays, X, atol=1e-12)


# ---------------------------------------------------------------------- equivalences
@pytest.mark.parametrize("alpha", [0.0, 0.25, 0.5, 0.6, 0.85, 1.0])
def test_ucm_is_eucm_with_beta_one_and_ds_with_xi_zero(alpha, rng):
    ucm = UnifiedCamera(width=W, height=H, alpha=alpha, **K4)
    eucm = ExtendedUnified(width=W, height=H, alpha=alpha, beta=1.0, **K4)
    ds = DoubleSphere(width=W, height=H, xi=0.0, alpha=alpha, **K4)
    X = unit(rng.normal(size=(3000, 3)))
    uv, ok = ucm.project(X)
    for other in (eucm, ds):
        uv2, ok2 = other.project(X)
        np.testing.assert_array_equal(ok, ok2)
        np.testing.assert_allclose(uv2[ok], uv[ok], rtol=1e-12, atol=1e-9)
    pix = np.stack([rng.uniform(-3000, 4000, 3000), rng.uniform(-3000, 4000, 3000)], -1)
    r, okr = ucm.unproject(pix)
    for other in (eucm, ds):
        r2, okr2 = other.unproject(pix)
        np.testing.assert_array_equal(okr, okr2)
        np.testing.assert_allclose(r2, r, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.2, 0.5, 0.6, 0.9])
def test_ucm_equals_mei_closed_form(alpha, rng):
    # x / (alpha d + (1 - alpha) z) = (1/(1-alpha)) x / (z + xi d) with xi = alpha / (1 - alpha)
    ucm = UnifiedCamera(width=W, height=H, alpha=alpha, **K4)
    s = 1.0 / (1.0 - alpha)
    mei = Mei(
        width=W, height=H, fx=K4["fx"] * s, fy=K4["fy"] * s, cx=K4["cx"], cy=K4["cy"],
        xi=alpha / (1.0 - alpha),
    )
    X = unit(rng.normal(size=(3000, 3)))
    uv, ok = ucm.project(X)
    uv2, ok2 = mei.project(X)
    # both domains are z > -w d with the same w; compare away from its boundary
    margin = X[:, 2] + ucm._w * 1.0
    sel = np.abs(margin) > 1e-9
    np.testing.assert_array_equal(ok[sel], ok2[sel])
    np.testing.assert_allclose(uv2[ok & ok2], uv[ok & ok2], rtol=1e-11, atol=1e-8)
    pix = np.stack([rng.uniform(-2000, 3000, 3000), rng.uniform(-2000, 3000, 3000)], -1)
    r, okr = ucm.unproject(pix)
    r2, okr2 = mei.unproject(pix)
    np.testing.assert_array_equal(okr, okr2)
    np.testing.assert_allclose(r2, r, atol=1e-12)


# ------------------------------------------------------------- Double Sphere paper
def _ds_paper_project(p, X):
    fx, fy, cx, cy, xi, a = (p[k] for k in ("fx", "fy", "cx", "cy", "xi", "alpha"))
    out = []
    for x, y, z in X:
        d1 = math.sqrt(x * x + y * y + z * z)
        d2 = math.sqrt(x * x + y * y + (xi * d1 + z) ** 2)
        den = a * d2 + (1 - a) * (xi * d1 + z)
        out.append((fx * x / den + cx, fy * y / den + cy))
    return np.array(out)


def _ds_paper_unproject(p, uv):
    fx, fy, cx, cy, xi, a = (p[k] for k in ("fx", "fy", "cx", "cy", "xi", "alpha"))
    out = []
    for u, v in uv:
        mx, my = (u - cx) / fx, (v - cy) / fy
        r2 = mx * mx + my * my
        mz = (1 - a * a * r2) / (a * math.sqrt(1 - (2 * a - 1) * r2) + 1 - a)
        k = (mz * xi + math.sqrt(mz * mz + (1 - xi * xi) * r2)) / (mz * mz + r2)
        out.append((k * mx, k * my, k * mz - xi))
    return np.array(out)


@pytest.mark.parametrize("name", ["ds_basalt", "ds_neg_low", "ds_pos", "ds_one"])
def test_double_sphere_paper_closed_forms(name, rng):
    cam = CAMERAS[name]
    X = sample_rays(rng, cam, 500, frac_max=0.99) * rng.uniform(0.5, 3, (500, 1))
    uv, ok = cam.project(X)
    assert ok.all()
    np.testing.assert_allclose(uv, _ds_paper_project(cam.params, X), rtol=1e-12, atol=1e-9)
    rays, ok2 = cam.unproject(uv)
    assert ok2.all()
    np.testing.assert_allclose(rays, _ds_paper_unproject(cam.params, uv), atol=1e-12)
    np.testing.assert_allclose(rays, unit(X), atol=1e-9)
    if boundary_angle(cam) > math.radians(95):
        assert np.degrees(np.arccos(unit(X)[:, 2])).max() > 90


def test_double_sphere_domain_boundary():
    # xi < 0, alpha = 0.1: the paper's w2 = (w1 + xi)/sqrt(2 w1 xi + xi^2 + 1) accepts
    # rays whose denominator alpha d2 + (1-alpha)(xi d1 + z) is negative (mirrored
    # pixels).  The exact boundary solves (xi + c) = -w1 sqrt(1 + 2 xi c + xi^2).
    xi, a = -0.4, 0.1
    cam = DoubleSphere(width=W, height=H, xi=xi, alpha=a, **K4)
    w1 = a / (1 - a)
    w2_paper = (w1 + xi) / math.sqrt(2 * w1 * xi + xi * xi + 1)
    c_exact = -xi * (1 - w1 * w1) - w1 * math.sqrt(1 - xi * xi * (1 - w1 * w1))
    assert -w2_paper < c_exact  # the paper's domain is larger here
    c = 0.5 * (-w2_paper + c_exact)  # inside the paper's Omega, outside the true one
    X = np.array([math.sqrt(1 - c * c), 0.0, c])
    den = a * math.sqrt(1 - c * c + (xi + c) ** 2) + (1 - a) * (xi + c)
    assert den < 0
    _, ok = cam.project(X)
    assert not ok
    for cc in (c_exact + 1e-7, c_exact + 1e-3):
        X = np.array([math.sqrt(1 - cc * cc), 0.0, cc])
        uv, ok = cam.project(X)
        assert ok
        rays, ok2 = cam.unproject(uv)
        assert ok2
        np.testing.assert_allclose(rays, X, atol=1e-9)
    # xi > 0: the true domain reaches past the paper's limit, and round-trips there
    cam = CAMERAS["ds_pos"]
    xi, a = 0.6, 0.58
    w1 = (1 - a) / a
    w2_paper = (w1 + xi) / math.sqrt(2 * w1 * xi + xi * xi + 1)
    X = ray_at(math.acos(-w2_paper) + np.radians(2.0), 0.7)
    uv, ok = cam.project(X)
    rays, ok2 = cam.unproject(uv)
    assert ok and ok2
    np.testing.assert_allclose(rays, X, atol=1e-10)


@pytest.mark.parametrize("name", ["ucm_0.65", "eucm_0.62", "ds_basalt", "ds_pos"])
def test_unprojection_domain_theta(name):
    cam = CAMERAS[name]
    p = cam.params
    a = p["alpha"]
    beta = p.get("beta", 1.0)
    rlim = math.sqrt(1.0 / (beta * (2 * a - 1)))  # r^2 <= 1/(beta (2 alpha - 1))
    phi = np.linspace(-3, 3, 9)
    inside = np.stack([K4["cx"] + 0.999 * rlim * np.cos(phi) * K4["fx"],
                       K4["cy"] + 0.999 * rlim * np.sin(phi) * K4["fy"]], -1)
    outside = np.stack([K4["cx"] + 1.001 * rlim * np.cos(phi) * K4["fx"],
                        K4["cy"] + 1.001 * rlim * np.sin(phi) * K4["fy"]], -1)
    rays, ok = cam.unproject(inside)
    assert ok.all()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    rays, ok = cam.unproject(outside)
    assert not ok.any() and (rays == 0).all()


@pytest.mark.parametrize("name", ["ucm_0.3", "eucm_0.4", "ds_neg_low", "mei_plain_0.5"])
def test_points_past_omega_invalid(name):
    cam = CAMERAS[name]
    t = boundary_angle(cam)
    _, ok = cam.project(ray_at(t - 1e-4, 0.3))
    uv, bad = cam.project(ray_at(np.array([t + 1e-4, min(t + 0.3, math.pi)]), 0.3))
    assert ok and not bad.any() and (uv == -1.0).all()
    uv, ok = cam.project(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 1.0]]))
    assert not ok.any() and (uv == -1.0).all()


# --------------------------------------------------------------------- round trips
@pytest.mark.parametrize("name", sorted(CAMERAS))
@settings(max_examples=25)
@given(frac=st.floats(0.0, 0.999), phi=st.floats(-math.pi, math.pi), scale=st.floats(1e-3, 1e3))
def test_roundtrip_rays(name, frac, phi, scale):
    cam = CAMERAS[name]
    X = ray_at(boundary_angle(cam) * frac, phi)
    uv, ok = cam.project(X * scale)
    assert ok
    rays, ok2 = cam.unproject(uv)
    assert ok2
    assert np.abs(rays - X).max() < 1e-9  # chord length = angle to first order


def _theta_radius(cam):
    """Radius (normalised plane) of the unprojection domain Theta, inf for all of it."""
    p = cam.params
    a = p["alpha"]
    if a <= 0.5:
        return math.inf
    return math.sqrt(1.0 / (p.get("beta", 1.0) * (2 * a - 1)))


@pytest.mark.parametrize("name", sorted(n for n in CAMERAS if not n.startswith("mei_radtan")
                                        and n != "mei_pinhole_radtan" and n != "ds_one"))
@settings(max_examples=25)
@given(frac=st.floats(0.0, 0.999), phi=st.floats(-math.pi, math.pi))
def test_roundtrip_pixels(name, frac, phi):
    cam = CAMERAS[name]
    if isinstance(cam, Mei):
        xi = cam.xi
        rlim = 1 / math.sqrt(xi * xi - 1) if xi > 1 else math.inf
    else:
        rlim = _theta_radius(cam)
    # the whole of Theta, up to 20 focal lengths from the centre (far beyond any image)
    r = min(rlim, 20.0) * frac
    uv = np.array([K4["cx"] + K4["fx"] * r * math.cos(phi), K4["cy"] + K4["fy"] * r * math.sin(phi)])
    assert_pixel_round_trip(cam, uv)


@pytest.mark.parametrize("name", ["mei_radtan_a", "mei_radtan_b", "mei_pinhole_radtan", "ds_one"])
@settings(max_examples=25)
@given(frac=st.floats(0.0, 0.995), phi=st.floats(-math.pi, math.pi))
def test_roundtrip_pixels_image_of_omega(name, frac, phi):
    # Theta of a distorted Mei (and of xi = 1 Double Sphere) is the image of Omega:
    # reach its pixels through rays, then check project(unproject(uv)) == uv.
    cam = CAMERAS[name]
    uv, ok = cam.project(ray_at(boundary_angle(cam) * frac, phi))
    assert ok
    if np.abs(uv - [K4["cx"], K4["cy"]]).max() > 20 * K4["fx"]:
        return  # beyond 20 focal lengths: no image reaches there
    rays, ok = cam.unproject(uv)
    assert ok
    uv2, ok2 = cam.project(rays)
    assert ok2
    assert np.abs(uv2 - uv).max() < 1e-6


# ------------------------------------------------------------------- torch / grads
@requires_torch
@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_numpy_torch_agree(name, rng, device):
    import torch

    cam = CAMERAS[name]
    X = sample_rays(rng, cam, 300, frac_max=0.99)
    uv, ok = cam.project(X)
    uvt, okt = cam.project(torch.as_tensor(X, device=device))
    assert uvt.device.type == device and uvt.dtype == torch.float64
    np.testing.assert_array_equal(okt.cpu().numpy(), ok)
    np.testing.assert_allclose(uvt.cpu().numpy(), uv, rtol=1e-12, atol=1e-12 * 1e3)
    rays, okr = cam.unproject(uv)
    rt, okrt = cam.unproject(torch.as_tensor(uv, device=device))
    np.testing.assert_array_equal(okrt.cpu().numpy(), okr)
    np.testing.assert_allclose(rt.cpu().numpy(), rays, atol=1e-12)
    # float32 works and stays float32
    u32, _ = cam.project(torch.as_tensor(X[:5], dtype=torch.float32, device=device))
    assert u32.dtype == torch.float32


@requires_torch
@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_gradcheck(name, rng):
    import torch

    cam = CAMERAS[name]
    X = sample_rays(rng, cam, 6, frac_max=0.9) * 2.0
    # rays off the axis, so the finite differences stay on the smooth part
    X[0] = [1e-2, -2e-2, 1.0]
    uvt = conftest.assert_gradcheck(cam, X)
    rays, _ = cam.unproject(uvt)
    rays.sum().backward()
    assert torch.isfinite(uvt.grad).all()


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize(
    "cls,kw,name",
    [
        (Mei, dict(xi=-0.1), "xi"),
        (UnifiedCamera, dict(alpha=1.2), "alpha"),
        (UnifiedCamera, dict(alpha=-0.01), "alpha"),
        (ExtendedUnified, dict(alpha=0.5, beta=0.0), "beta"),
        (ExtendedUnified, dict(alpha=1.5, beta=1.0), "alpha"),
        (DoubleSphere, dict(xi=1.5, alpha=0.5), "xi"),
        (DoubleSphere, dict(xi=-1.0, alpha=0.5), "xi"),
        (DoubleSphere, dict(xi=0.0, alpha=2.0), "alpha"),
        (Mei, dict(xi=0.5, k1=float("nan")), "k1"),
    ],
)
def test_bad_parameters(cls, kw, name):
    with pytest.raises(ValueError, match=name):
        cls(width=W, height=H, **K4, **kw)


def test_registry_and_dict_roundtrip():
    for cam, model in [
        (CAMERAS["mei_radtan_a"], "mei"),
        (CAMERAS["ucm_0.65"], "unified"),
        (CAMERAS["eucm_0.62"], "extended_unified"),
        (CAMERAS["ds_basalt"], "double_sphere"),
    ]:
        assert cam.model == model and model in camgeo.list_camera_models()
        assert camgeo.camera_from_dict(cam.to_dict()) == cam
    assert camgeo.Mei is Mei and camgeo.DoubleSphere is DoubleSphere
    assert Mei(width=10, height=10, fx=1, fy=1, cx=0, cy=0, xi=1.0).params["k1"] == 0.0


def test_inputs_not_mutated():
    cam = CAMERAS["mei_radtan_a"]
    X = np.array([[0.1, 0.2, 1.0], [1.0, 0.0, -0.3]])
    X0 = X.copy()
    uv, _ = cam.project(X)
    uv0 = uv.copy()
    cam.unproject(uv)
    np.testing.assert_array_equal(X, X0)
    np.testing.assert_array_equal(uv, uv0)


@requires_torch
@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_gradient_at_principal_point(name):
    import torch

    cam = CAMERAS[name]
    q = torch.tensor([[K4["cx"], K4["cy"]]], dtype=torch.float64, requires_grad=True)
    rays, ok = cam.unproject(q)
    assert bool(ok.all())
    (rays[..., 0] + 2.0 * rays[..., 1]).sum().backward()
    # d ray / d pixel at the centre: (1/fx, 2/fy) times d(ray_x)/d(mx) = 1/(slope of the model)
    assert torch.isfinite(q.grad).all()
    eps = 1e-4
    num = []
    for d in ([eps, 0.0], [0.0, eps]):
        rp, _ = cam.unproject(np.array([K4["cx"], K4["cy"]]) + d)
        rm, _ = cam.unproject(np.array([K4["cx"], K4["cy"]]) - d)
        num.append(((rp[0] + 2 * rp[1]) - (rm[0] + 2 * rm[1])) / (2 * eps))
    np.testing.assert_allclose(q.grad.numpy()[0], num, rtol=1e-6)
    X = torch.tensor([[0.0, 0.0, 2.0]], dtype=torch.float64, requires_grad=True)
    uv, ok = cam.project(X)
    uv.sum().backward()
    assert bool(ok.all()) and torch.isfinite(X.grad).all()
