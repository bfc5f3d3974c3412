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
