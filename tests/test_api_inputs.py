"""Bad arguments to the public API are clear errors naming the argument (issue 15: API)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from camgeo.backend import real_scalar
from camgeo.erp import depth_to_erp, erp_depth_to_image, erp_to_image, image_to_erp, patch_for_camera

CAM = camgeo.Pinhole(width=32, height=24, fx=30.0, fy=30.0, cx=15.5, cy=11.5)
PATCH = patch_for_camera(CAM, erp_height=64)


@pytest.mark.parametrize("bad", [True, 1, 0.5, "mask", object()])
def test_image_to_erp_mask_must_be_an_array(bad: object) -> None:
    img = np.zeros((24, 32, 3), np.uint8)
    with pytest.raises(TypeError, match="mask"):
        image_to_erp(img, CAM, PATCH, mask=bad)
    with pytest.raises(TypeError, match="mask"):
        depth_to_erp(np.ones((24, 32)), CAM, PATCH, kind="z", mask=bad)
    erp = np.zeros((PATCH.height, PATCH.width, 3), np.uint8)
    with pytest.raises(TypeError, match="mask"):
        erp_to_image(erp, PATCH, CAM, mask=bad)
    with pytest.raises(TypeError, match="mask"):
        erp_depth_to_image(np.ones((PATCH.height, PATCH.width)), PATCH, CAM, mask=bad)


def test_mask_dtype_and_shape_checked() -> None:
    img = np.zeros((24, 32), np.float32)
    with pytest.raises(TypeError, match="mask must hold booleans"):
        image_to_erp(img, CAM, PATCH, mask=np.ones((24, 32)))
    with pytest.raises(ValueError, match=r"mask must have shape \(24, 32\)"):
        image_to_erp(img, CAM, PATCH, mask=np.ones((32, 24), bool))
    with pytest.raises(ValueError, match="src_mask"):
        camgeo.warp(img, CAM, CAM, src_mask=np.ones((3, 3), bool))
    # bool, 0/1 integers and nested lists are masks
    full, ok_full = image_to_erp(img + 1, CAM, PATCH)
    for m in (np.ones((24, 32), bool), np.ones((24, 32), np.uint8), np.ones((24, 32), bool).tolist()):
        out, ok = image_to_erp(img + 1, CAM, PATCH, mask=m)
        np.testing.assert_array_equal(ok, ok_full)
    half = np.ones((24, 32), bool)
    half[:, :16] = False
    _, ok_half = image_to_erp(img + 1, CAM, PATCH, mask=half)
    assert ok_half.sum() < ok_full.sum() and not (ok_half & ~ok_full).any()


@pytest.mark.parametrize("bad, exc", [("0.1", TypeError), (b"1", TypeError), (True, TypeError), (None, TypeError),
                                      ([0.1], TypeError), (np.array([0.1, 0.2]), ValueError),
                                      (float("nan"), ValueError), (math.inf, ValueError)])
def test_real_scalar_refuses_non_numbers(bad: object, exc: type) -> None:
    with pytest.raises(exc, match="pitch"):
        real_scalar(bad, "pitch")


def test_real_scalar_accepts_numbers() -> None:
    from fractions import Fraction

    for v in (1, 0.25, np.float32(0.25), np.int64(3), np.array(0.5), np.array([0.5]), Fraction(1, 4)):
        assert real_scalar(v, "x") == float(np.asarray(v, dtype=float).reshape(()))
    torch = pytest.importorskip("torch")
    assert real_scalar(torch.tensor([0.5]), "x") == 0.5
    with pytest.raises(ValueError, match="x must be a single number"):
        real_scalar(torch.tensor([0.5, 1.0]), "x")


def test_erp_angles_refuse_strings() -> None:
    with pytest.raises(TypeError, match="pitch"):
        patch_for_camera(CAM, erp_height=64, pitch="0.1")
    with pytest.raises(TypeError, match="pitch"):
        image_to_erp(np.zeros((24, 32), np.float32), CAM, PATCH, pitch="0.1")


def test_predict_refuses_a_string_pitch() -> None:
    pytest.importorskip("torch")
    from dac_models import create_model
    from dac_models.infer import DepthAnyCamera

    dac = DepthAnyCamera(create_model("dac_tiny"), device="cpu")
    img = np.zeros((24, 32, 3), np.uint8)
    for kw in ({"pitch": "0.1"}, {"roll": "0"}, {"pitch": np.array([0.1, 0.2])}):
        (name,) = kw
        with pytest.raises((TypeError, ValueError), match=name):
            dac.predict(img, CAM, **kw)


# ------------------------------------------------- non-finite images (issue 28, item 4)
FISH = camgeo.KannalaBrandt(width=96, height=72, fx=40.0, fy=40.0, cx=47.5, cy=35.5, k1=0.02, k2=-0.003)
FISH_PATCH = patch_for_camera(FISH, erp_height=96, pitch=0.1)


def _holes(channels: int, dtype: type = np.float32) -> tuple[np.ndarray, np.ndarray]:
    """A smooth image and a copy with NaN / inf pixels (a block in one channel, single pixels in others)."""
    yy, xx = np.mgrid[0:72, 0:96]
    clean = np.stack([np.sin(xx / 9.0 + c) + yy / 72.0 for c in range(channels)], axis=-1).astype(dtype)
    holed = clean.copy()
    holed[30:36, 40:47, 0] = np.nan
    holed[10, 12, channels - 1] = np.inf
    holed[60, 80, channels // 2] = -np.inf
    return clean, holed


def _check_holes(out: np.ndarray, ok: np.ndarray, out_c: np.ndarray, ok_c: np.ndarray, src_uv: np.ndarray,
                 holes: np.ndarray, border: float) -> None:
    """NaN only removes the output pixels it reaches: valid ones are finite and equal the clean image's,
    invalid ones hold ``border``, and every removed pixel samples within 1.5 px of a hole."""
    assert not (ok & ~ok_c).any()
    assert np.isfinite(out[ok]).all()
    np.testing.assert_array_equal(out[ok], out_c[ok])
    np.testing.assert_array_equal(out[~ok], border)
    removed = ok_c & ~ok
    assert removed.sum() > 0
    hy, hx = np.nonzero(holes)
    d = np.hypot(src_uv[removed][:, None, 0] - hx[None], src_uv[removed][:, None, 1] - hy[None]).min(axis=1)
    assert d.max() <= 1.5, d.max()


@pytest.mark.parametrize("interpolation", ["bilinear", "nearest"])
@pytest.mark.parametrize("channels", [1, 3, 5])
@pytest.mark.parametrize("path", ["cv2", "numpy", "float64", "warper"])
def test_nan_pixels_are_holes_in_image_to_erp(path: str, channels: int, interpolation: str) -> None:
    """``image_to_erp`` / ``warp`` of an image with NaN / inf pixels: the patch pixels they reach are invalid
    (``border``), the others are exactly the clean image's -- on every NumPy sampler."""
    clean, holed = _holes(channels, np.float64 if path == "float64" else np.float32)
    if channels == 1:
        clean, holed = clean[..., 0], holed[..., 0]
    R = camgeo.rotation_from_pitch_roll(0.1, 0.0)
    src_uv, _ = camgeo.sampling_map(FISH, FISH_PATCH, R=R)
    holes = ~np.isfinite(holed if holed.ndim == 2 else holed).reshape(72, 96, -1).all(axis=-1)
    if path == "warper":
        w = camgeo.Warper(FISH, FISH_PATCH, R=R, interpolation=interpolation, border=-7.0)
        (out, ok), (out_c, ok_c) = w(holed), w(clean)
        assert ok is not w.valid and w.valid.sum() == ok_c.sum()  # the Warper's own mask is not touched
    else:
        kw = dict(interpolation=interpolation, border=-7.0)
        if path == "numpy":
            out, ok = camgeo.warp(holed, FISH, FISH_PATCH, R=R, use_cv2=False, **kw)
            out_c, ok_c = camgeo.warp(clean, FISH, FISH_PATCH, R=R, use_cv2=False, **kw)
        else:
            out, ok = image_to_erp(holed, FISH, FISH_PATCH, 0.1, **kw)
            out_c, ok_c = image_to_erp(clean, FISH, FISH_PATCH, 0.1, **kw)
    _check_holes(out, ok, out_c, ok_c, src_uv, holes, -7.0)


@pytest.mark.parametrize("interpolation", ["bilinear", "nearest"])
def test_nan_pixels_are_holes_for_tensors_and_batches(interpolation: str) -> None:
    torch = pytest.importorskip("torch")
    clean, holed = _holes(3)
    R = camgeo.rotation_from_pitch_roll(0.1, 0.0)
    src_uv, _ = camgeo.sampling_map(FISH, FISH_PATCH, R=R)
    holes = ~np.isfinite(holed).all(axis=-1)
    t, tc = (torch.from_numpy(a).permute(2, 0, 1) for a in (holed, clean))
    for x, xc in ((t, tc), (torch.stack([tc, t]), torch.stack([tc, tc]))):  # CHW; NCHW with one shared valid
        out, ok = image_to_erp(x, FISH, FISH_PATCH, 0.1, interpolation=interpolation, border=2.5)
        out_c, ok_c = image_to_erp(xc, FISH, FISH_PATCH, 0.1, interpolation=interpolation, border=2.5)
        for o, oc in zip(out.reshape(-1, *out.shape[-3:]), out_c.reshape(-1, *out.shape[-3:])):
            _check_holes(o.permute(1, 2, 0).numpy(), ok.numpy(), oc.permute(1, 2, 0).numpy(), ok_c.numpy(), src_uv,
                         holes, 2.5)
    # a batch of cameras: each element loses only its own holes
    out, ok = image_to_erp(torch.stack([t, tc]), [FISH, FISH], [FISH_PATCH, FISH_PATCH], np.array([0.1, 0.1]),
                           interpolation=interpolation)
    ref, ok_ref = image_to_erp(tc, FISH, FISH_PATCH, 0.1, interpolation=interpolation)
    assert torch.equal(ok[1], ok_ref) and (ok[0] & ~ok_ref).sum() == 0 and ok[0].sum() < ok_ref.sum()
    assert torch.isfinite(out.permute(0, 2, 3, 1)[ok]).all()
    # numpy batch
    out, ok = camgeo.warp(np.stack([holed, clean]), [FISH, FISH], [FISH_PATCH, FISH_PATCH], R=np.stack([R, R]),
                          interpolation=interpolation)
    assert np.isfinite(out[ok]).all() and ok[0].sum() < ok[1].sum()


def test_huge_finite_pixels_are_not_holes() -> None:
    """The samplers' no-hole test sums the output first; finite values whose sum overflows (float32 near its
    maximum, NumPy and Torch) still keep every valid pixel, +inf and -inf together are still holes."""
    torch = pytest.importorskip("torch")
    clean = np.full((FISH.height, FISH.width, 3), 3e38, np.float32)
    _, ok_ref = image_to_erp(np.zeros_like(clean), FISH, FISH_PATCH, 0.1)
    for x in (clean, torch.from_numpy(clean).permute(2, 0, 1)):
        out, ok = image_to_erp(x, FISH, FISH_PATCH, 0.1)
        assert np.array_equal(np.asarray(ok), ok_ref)
    both = clean.copy()
    both[: FISH.height // 2] = np.inf
    both[FISH.height // 2:] = -np.inf
    for x in (both, torch.from_numpy(both).permute(2, 0, 1)):
        out, ok = image_to_erp(x, FISH, FISH_PATCH, 0.1)
        assert not np.asarray(ok).any()


def test_nan_pixels_back_from_the_patch() -> None:
    """``erp_to_image`` (the way back) treats NaN patch pixels -- a network's holes -- the same way."""
    erp, ok = image_to_erp(_holes(3)[0], FISH, FISH_PATCH, 0.1)
    erp[ok.nonzero()[0][::7], ok.nonzero()[1][::7]] = np.nan
    back, ok_back = erp_to_image(erp, FISH_PATCH, FISH, 0.1)
    _, ok_clean = erp_to_image(np.nan_to_num(erp), FISH_PATCH, FISH, 0.1)
    assert np.isfinite(back[ok_back]).all() and 0 < ok_back.sum() < ok_clean.sum()


@pytest.mark.parametrize("model", camgeo.list_camera_models())
def test_erp_conversions_of_non_finite_images_over_the_registry(model: str) -> None:
    """Every model's camera (the battery's, at 1/8 size), NaN / inf sprinkled over a float image: image_to_erp
    and its way back never give a non-finite value at a valid pixel, and only lose pixels the clean image has."""
    from hypothesis import given, settings
    from hypothesis import strategies as st
    from test_camera_battery import CASES

    cam = CASES[model].make()
    cam = cam.scaled(96 / cam.width)
    patch = patch_for_camera(cam, erp_height=96)
    clean = np.random.default_rng(5).random((cam.height, cam.width, 2)).astype(np.float32)
    ref, ok_ref = image_to_erp(clean, cam, patch)
    back_ref, ok_back_ref = erp_to_image(ref, patch, cam)

    @given(st.lists(st.tuples(st.integers(0, cam.height - 1), st.integers(0, cam.width - 1), st.integers(0, 1),
                              st.sampled_from([np.nan, np.inf, -np.inf])), min_size=1, max_size=40),
           st.sampled_from(["bilinear", "nearest"]))
    @settings(max_examples=6, deadline=None)
    def run(holes: list, interpolation: str) -> None:
        img = clean.copy()
        for y, x, c, bad in holes:
            img[y, x, c] = bad
        erp, ok = image_to_erp(img, cam, patch, interpolation=interpolation)
        assert np.isfinite(erp[ok]).all() and not (ok & ~image_to_erp(clean, cam, patch, interpolation=interpolation)[1]).any()
        back, ok_back = erp_to_image(np.where(ok[..., None], erp, np.nan).astype(np.float32), patch, cam)
        assert np.isfinite(back[ok_back]).all() and not (ok_back & ~ok_back_ref).any()

    run()
    assert ok_ref.any() and ok_back_ref.any()
