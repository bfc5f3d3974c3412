"""camgeo.erp: DAC's image <-> ERP conversion as warps, against the paper's equations."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from camgeo import (
    TangentAugmentation,
    depth_to_erp,
    erp_depth_to_image,
    erp_to_image,
    fov_alignment_scale,
    image_to_erp,
    patch_for_camera,
)

D = math.radians

# ---------------------------------------------------------------- cameras
NYU = camgeo.Pinhole(width=640, height=480, fx=518.8579, fy=519.4696, cx=325.5824, cy=253.7362)
# ScanNet++ DSLR-like KB fisheye (1752 x 1168)
SCANNETPP = camgeo.KannalaBrandt(width=1752, height=1168, fx=789.0, fy=789.9, cx=875.4, cy=583.1,
                                 k1=-0.0293, k2=-0.0062, k3=0.0011, k4=-0.0002)
# a 200 degree equidistant-like KB fisheye
KB200 = camgeo.KannalaBrandt(width=120, height=120, fx=34.0, fy=34.0, cx=59.5, cy=59.5, k1=0.01)


def kitti360_mei(scale: float = 1.0):
    # KITTI-360 fisheye image_02 calibration (1400 x 1400, ~180 degrees)
    cam = camgeo.Mei(width=1400, height=1400, fx=1336.3, fy=1335.8, cx=716.9, cy=705.8, xi=2.2134,
                     k1=0.01680, k2=1.6549, p1=4.2e-4, p2=4.2e-4)
    return cam if scale == 1.0 else cam.scaled(scale)


def coords(cam):
    return cam.pixel_grid()


def torch_coords(cam):
    torch = pytest.importorskip("torch")
    return torch.as_tensor(cam.pixel_grid()).permute(2, 0, 1).contiguous()


# ---------------------------------------------- the paper's equations, written out
def gnomonic_forward(lon, lat, lon0, lat0):
    """DAC eq. 1-3 (MathWorld gnomonic, latitude positive down): ERP (lon, lat) ->
    camera-frame (X, Y, Z) and tangent-plane (x, y) = (X/Z, Y/Z)."""
    cos_c = math.sin(lat0) * np.sin(lat) + math.cos(lat0) * np.cos(lat) * np.cos(lon - lon0)
    X = np.cos(lat) * np.sin(lon - lon0)
    Y = math.cos(lat0) * np.sin(lat) - math.sin(lat0) * np.cos(lat) * np.cos(lon - lon0)
    return X, Y, cos_c


def gnomonic_inverse(x, y, lon0, lat0):
    """Supplement's inverse gnomonic with atan2 (the official code's atan is wrong past 90 deg)."""
    rho = np.hypot(x, y)
    c = np.arctan(rho)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(rho > 0, y * np.sin(c) * math.cos(lat0) / np.where(rho > 0, rho, 1), 0.0)
    lat = np.arcsin(np.cos(c) * math.sin(lat0) + t)
    lon = lon0 + np.arctan2(x * np.sin(c), rho * math.cos(lat0) * np.cos(c) - y * math.sin(lat0) * np.sin(c))
    return lon, lat


@pytest.mark.parametrize("pitch,roll,scale,t", [
    (0.0, 0.0, 1.0, (0.0, 0.0)),
    (D(35), 0.0, 1.0, (0.0, 0.0)),
    (D(-20), D(12), 1.3, (0.05, -0.03)),
])
def test_pinhole_to_erp_equals_gnomonic_equations(pitch, roll, scale, t, torch_mod):
    cam = camgeo.Pinhole(width=64, height=48, fx=40.0, fy=41.0, cx=31.0, cy=24.5)
    patch = camgeo.Equirectangular.patch(300, 70, 90, lat=-pitch)
    # DAC's roll rotates the tangent coordinates: our rotation_2d (same sign)
    out, ok = image_to_erp(torch_coords(cam), cam, patch, pitch=pitch, scale=scale, rotation_2d=roll,
                           translation=t)
    lon, lat = patch.lonlat_grid()
    X, Y, cos_c = gnomonic_forward(lon, lat, 0.0, -pitch)
    x, y = X / cos_c, Y / cos_c
    xr = x * math.cos(roll) - y * math.sin(roll)
    yr = x * math.sin(roll) + y * math.cos(roll)
    xs, ys = scale * xr + t[0], scale * yr + t[1]
    u = cam.fx * xs + cam.cx
    v = cam.fy * ys + cam.cy
    expect = (cos_c > 0) & (u >= -0.5) & (u <= 63.5) & (v >= -0.5) & (v <= 47.5)
    np.testing.assert_array_equal(ok.numpy(), expect)
    inner = expect & (u > 0) & (u < 63) & (v > 0) & (v < 47)
    got = out.permute(1, 2, 0).numpy()
    np.testing.assert_allclose(got[..., 0][inner], u[inner], atol=1e-9)
    np.testing.assert_allclose(got[..., 1][inner], v[inner], atol=1e-9)


def test_kb_to_erp_equals_dac_fisheye_equations_with_roll_and_scale(torch_mod):
    # DAC's KB "option 2": theta = arccos(cos c), d(theta), direction (X, Y)/|(X, Y)|.
    # The official code ignores roll and scale here (bug); we apply them as for a pinhole.
    cam = KB200
    pitch, roll, scale = D(60), D(15), 1.2
    patch = patch_for_camera(cam, 200, pitch=pitch)
    out, ok = image_to_erp(torch_coords(cam), cam, patch, pitch=pitch, rotation_2d=roll, scale=scale)
    lon, lat = patch.lonlat_grid()
    X, Y, cos_c = gnomonic_forward(lon, lat, 0.0, -pitch)
    Xr = X * math.cos(roll) - Y * math.sin(roll)
    Yr = X * math.sin(roll) + Y * math.cos(roll)
    theta = np.arccos(np.clip(cos_c, -1, 1))
    d = theta * (1 + cam.k1 * theta**2)
    r = np.hypot(Xr, Yr)
    u = scale * cam.fx * d * Xr / r + cam.cx
    v = scale * cam.fy * d * Yr / r + cam.cy
    inner = ok.numpy() & (u > 0) & (u < 119) & (v > 0) & (v < 119)
    assert inner.sum() > 1000
    assert (theta[ok.numpy()] > D(90)).any()  # rays beyond 90 degrees are converted
    got = out.permute(1, 2, 0).numpy()
    np.testing.assert_allclose(got[..., 0][inner], u[inner], atol=1e-7)
    np.testing.assert_allclose(got[..., 1][inner], v[inner], atol=1e-7)


@pytest.mark.parametrize("pitch", [0.0, D(46), D(57)])
def test_erp_to_pinhole_equals_inverse_gnomonic_with_atan2(pitch, torch_mod):
    torch = torch_mod
    # a 159 degree pinhole at 57 degrees pitch: DAC's atan sent 42 % of pixels 180 deg off
    cam = camgeo.Pinhole(width=80, height=60, fx=7.5, fy=7.5, cx=39.5, cy=29.5)
    patch = camgeo.Equirectangular.patch(100, 100, 200, lat=-pitch)  # the whole sphere
    lon, lat = patch.lonlat_grid()
    erp = torch.as_tensor(np.stack([lon, lat]))
    out, ok = erp_to_image(erp, patch, cam, pitch=pitch)
    uv = cam.pixel_grid()
    x, y = (uv[..., 0] - cam.cx) / cam.fx, (uv[..., 1] - cam.cy) / cam.fy
    lon_e, lat_e = gnomonic_inverse(x, y, 0.0, -pitch)
    got = out.numpy()
    # away from the seam and the poles, where bilinear on (lon, lat) is exact
    inner = ok.numpy() & (np.abs(lon_e) < math.pi - 0.1) & (np.abs(lat_e) < math.pi / 2 - 0.1)
    assert inner.mean() > 0.8
    np.testing.assert_allclose(got[0][inner], lon_e[inner], atol=1e-9)
    np.testing.assert_allclose(got[1][inner], lat_e[inner], atol=1e-9)


# ------------------------------------------------------------ round trips
def _round_trip_error(cam, pitch, erp_height, roll=0.0):
    patch = patch_for_camera(cam, erp_height, pitch=pitch, roll=roll)
    img = coords(cam).astype(np.float32)
    erp, ok = image_to_erp(img, cam, patch, pitch=pitch, roll=roll)
    back, okb = erp_to_image(erp, patch, cam, pitch=pitch, roll=roll, mask=ok)
    err = np.linalg.norm(back - img, axis=-1)
    return err, okb, patch, ok


@pytest.mark.parametrize("name,cam,pitch,erp_h", [
    ("kb200_pitch60", KB200, D(60), 200),
    ("nyu", NYU.scaled(0.25), D(10), 400),
    ("scannetpp", SCANNETPP.scaled(0.125), D(-15), 250),
    ("kitti360_mei", None, D(5), 200),
])
def test_round_trip_image_erp_image(name, cam, pitch, erp_h):
    cam = kitti360_mei(0.1) if cam is None else cam
    err, ok, patch, okp = _round_trip_error(cam, pitch, erp_h)
    # the patch covers the camera: (almost) every valid camera pixel comes back
    rays, rv = cam.rays()
    inside = rv.copy()
    inside[[0, -1], :] = False
    inside[:, [0, -1]] = False
    assert ok[inside].mean() > 0.995, name
    # Two bilinear resamplings of the pixel-coordinate field.  The first pass is
    # exact (the field is linear in the camera image) up to OpenCV's 1/32 px
    # position quantisation; the second interpolates the field's curvature in the
    # ERP (largest next to the pole and the patch border).  Measured on these
    # cases: median 0.008-0.016 px, 99th percentile 0.034-0.124 px, max 0.24-0.33 px.
    p50, p99, pmax = np.percentile(err[ok], [50, 99, 100])
    assert p50 < 0.02 and p99 < 0.15 and pmax < 0.4, (name, p50, p99, pmax)


def test_full_erp_source_and_nearest_exact_pixel_aligned(rng):
    full = camgeo.Equirectangular.full(64)
    img = rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)
    # a patch whose pixel grid is a window of the full ERP: nearest is exact
    patch = camgeo.Equirectangular.patch(64, 20, 30, lat=-0.5 * math.pi / 64 * 2 * 5, lon=0.0)
    out, ok = image_to_erp(img, full, patch, interpolation="nearest")
    assert ok.all()
    r0 = int(round(full.cy - patch.cy))
    c0 = int(round(full.cx - patch.cx))
    np.testing.assert_array_equal(out, img[r0:r0 + 20, c0:c0 + 30])
    back, okb = erp_to_image(out, patch, full, interpolation="nearest")
    np.testing.assert_array_equal(back[okb], img[okb])
    assert okb.sum() == 600


def test_kitti360_mei_full_size_covers_180_degrees():
    cam = kitti360_mei()
    assert cam.fov().horizontal > D(175)
    patch = patch_for_camera(cam, 1400)
    assert patch.width >= 1360 and patch.height >= 1360


def test_wide_patch_has_no_mirrored_content():
    patch = camgeo.Equirectangular.patch(100, 100, 200, lat=-D(50))
    img = np.full((480, 640), 9.0, np.float32)
    out, ok = image_to_erp(img, NYU, patch, pitch=D(50))
    rays, _ = patch.rays()
    cam_rays = rays @ camgeo.rotation_from_pitch_roll(D(50), 0.0)  # R^T ray
    assert ok.any()
    assert np.all(cam_rays[ok][:, 2] > 0)
    assert np.all(out[cam_rays[..., 2] <= 0] == 0)


def test_patch_for_camera_geometry():
    p = patch_for_camera(NYU, 1400, pitch=D(20))
    assert p.center_lat == pytest.approx(-D(20), abs=1e-3)
    # every ray of the camera lands inside the patch, and the patch is tight
    rays, _ = NYU.rays()
    uv, okp = p.project(rays @ camgeo.rotation_from_pitch_roll(D(20), 0.0).T)
    assert okp.all() and p.contains(uv).all()
    assert uv[..., 0].min() < 2 or uv[..., 0].max() > p.width - 3
    assert uv[..., 1].min() < 2 or uv[..., 1].max() > p.height - 3
    # level camera: width ~ horizontal FoV at 1400 / pi px per radian (cx is off-centre)
    p0 = patch_for_camera(NYU, 1400)
    # the pinhole's horizontal FoV in closed form (not NYU.fov(), the library's own estimate)
    hfov = math.atan((NYU.cx + 0.5) / NYU.fx) + math.atan((NYU.width - 0.5 - NYU.cx) / NYU.fx)
    assert NYU.fov().horizontal == pytest.approx(hfov, abs=1e-3)
    lo = hfov * 1400 / math.pi
    assert lo <= p0.width <= lo + 2 * 6.1 / 518.9 * 1400 / math.pi + 2
    # a camera seeing the zenith gets all longitudes and the pole row
    p2 = patch_for_camera(KB200, 200, pitch=D(60))
    assert p2.width == 400
    lon, lat = p2.lonlat_grid()
    assert lat.min() < -math.pi / 2 + 2 * math.pi / 200
    sized = patch_for_camera(NYU, 1000, pitch=D(10), size=(50, 70))
    assert sized.size == (70, 50) and sized.center_lat == pytest.approx(-D(10))
    with pytest.raises(ValueError, match="erp_height"):
        patch_for_camera(NYU, 0)


def test_pitch_sign_camera_pitched_up_sees_sky_in_upper_patch():
    # the optical axis of a camera pitched up by p is at latitude -p (above the horizon)
    cam = NYU.scaled(0.1)
    patch = camgeo.Equirectangular.full(90)
    img = np.ones((cam.height, cam.width), np.float32)
    _, ok = image_to_erp(img, cam, patch, pitch=D(30))
    rows = np.nonzero(ok.any(axis=1))[0]
    centre_lat = (0.5 * (rows.min() + rows.max()) - patch.cy) / patch.fy
    assert centre_lat == pytest.approx(-D(30), abs=D(3))


# ------------------------------------------------------------------ depth
def test_depth_to_erp_scale_rule_and_inverse():
    cam = KB200
    pitch, s = D(30), 1.25
    patch = patch_for_camera(cam, 200, pitch=pitch)
    rays, rv = cam.rays()
    rng_d = np.where(rv, 4.0, 0.0)  # a sphere of radius 4 around the camera
    z = np.where(rv & (rays[..., 2] > 0), 4.0 * rays[..., 2], 0.0)
    before = z.copy()
    er, ok = depth_to_erp(z, cam, patch, pitch=pitch, scale=s, kind="z")
    np.testing.assert_allclose(er[ok], 4.0 * s)  # shrunk content reads s times farther
    np.testing.assert_array_equal(z, before)
    er2, ok2 = depth_to_erp(rng_d, cam, patch, pitch=pitch, scale=s, kind="range")
    assert ok2.sum() > ok.sum()  # range also covers rays beyond 90 degrees
    back, okb = erp_depth_to_image(er2, patch, cam, pitch=pitch, scale=s, mask=ok2)
    np.testing.assert_allclose(back[okb], 4.0)
    backz, okz = erp_depth_to_image(er2, patch, cam, pitch=pitch, scale=s, out_kind="z", mask=ok2)
    np.testing.assert_allclose(backz[okz], 4.0 * rays[okz][:, 2])
    with pytest.raises(TypeError):
        depth_to_erp(z, cam, patch)  # kind is required


def test_scale_is_a_focal_change():
    # scale s samples the image with fx, fy multiplied by s (resized by 1/s about c)
    cam = NYU.scaled(0.2)
    patch = patch_for_camera(cam, 500)
    img = coords(cam).astype(np.float32)
    a, oka = image_to_erp(img, cam, patch, scale=1.5)
    b, okb = image_to_erp(img, cam.replace(fx=cam.fx * 1.5, fy=cam.fy * 1.5), patch)
    np.testing.assert_array_equal(oka, okb)
    np.testing.assert_array_equal(a, b)


def test_fov_alignment_scale_matches_dac_formula():
    patch = camgeo.Equirectangular.patch(1400, 500, 700)
    s = fov_alignment_scale(NYU, patch, margin=1.2)
    hfov = math.atan((NYU.cy + 0.5) / NYU.fy) + math.atan((480 - 0.5 - NYU.cy) / NYU.fy)
    assert s == pytest.approx(hfov / (500 / 1400 * math.pi) * 1.2, rel=1e-3)
    # With margin 1 the image roughly fills the patch height.  DAC compares angles
    # but scales tangent coordinates, so the aligned extent is
    # atan(tan(top) / s) + atan(tan(bottom) / s), not FoV / s (479 rows, not 500).
    s1 = fov_alignment_scale(NYU, patch)
    _, ok = image_to_erp(np.ones((480, 640), np.float32), NYU, patch, scale=s1)
    rows = np.nonzero(ok.any(axis=1))[0]
    top = math.atan((NYU.cy + 0.5) / NYU.fy / s1)
    bottom = math.atan((480 - 0.5 - NYU.cy) / NYU.fy / s1)
    assert rows.max() - rows.min() + 1 == pytest.approx((top + bottom) * 1400 / math.pi, abs=2)
    assert 0.9 * 500 < rows.max() - rows.min() + 1 <= 500
    with pytest.raises(ValueError, match="axis"):
        fov_alignment_scale(NYU, patch, axis="diagonal")


def test_tangent_augmentation():
    rng = np.random.default_rng(0)
    a = TangentAugmentation.sample(rng, {"scale": (0.8, 1.2), "rotation": (-0.1, 0.1), "translation": (-0.05, 0.05)})
    assert 0.8 <= a.scale <= 1.2 and -0.1 <= a.rotation <= 0.1
    assert all(-0.05 <= t <= 0.05 for t in a.translation)
    kw = a.as_kwargs()
    assert set(kw) == {"scale", "rotation_2d", "translation"}
    assert TangentAugmentation.sample(rng, {}) == TangentAugmentation()
    with pytest.raises(ValueError, match="scale"):
        TangentAugmentation(scale=-1)
    with pytest.raises(ValueError, match="unknown"):
        TangentAugmentation.sample(rng, {"zoom": (1, 2)})


def test_torch_and_numpy_conversions_agree(torch_mod):
    torch = torch_mod
    cam = SCANNETPP.scaled(0.05)
    patch = patch_for_camera(cam, 100, pitch=D(20))
    img = np.random.default_rng(2).random((cam.height, cam.width, 3))
    a, oka = image_to_erp(img, cam, patch, pitch=D(20), roll=D(5))
    b, okb = image_to_erp(torch.as_tensor(img).permute(2, 0, 1), cam, patch, pitch=D(20), roll=D(5))
    np.testing.assert_array_equal(oka, okb.numpy())
    np.testing.assert_allclose(b.permute(1, 2, 0).numpy(), a, atol=0.02)  # cv2 1/32 px quantisation
