"""camgeo.erp as the one image <-> ERP path: yaw and a whole R_erp_from_cam, the rotation helpers,
the memoised camera FoV and the one camera-keyed cache."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from camgeo._cache import LRUCache
from camgeo.erp import depth_to_erp, erp_depth_to_image, erp_to_image, image_to_erp
from camgeo.rotation import (
    check_rotation,
    rotation_from_pitch_roll,
    rotation_from_yaw_pitch_roll,
    rotation_x,
    rotation_y,
    rotation_z,
    yaw_pitch_roll_from_rotation,
)

CAM = camgeo.Pinhole(width=48, height=36, fx=40.0, fy=41.0, cx=23.5, cy=17.5)


def _image(rng):
    return rng.random((CAM.height, CAM.width, 3)).astype(np.float32)


def test_yaw_pitch_roll_round_trip_and_composition():
    for yaw, pitch, roll in [(0.3, 0.35, -0.1), (-2.5, -0.7, 1.2), (0.0, 0.0, 0.0), (3.0, 1.2, -3.0)]:
        R = rotation_from_yaw_pitch_roll(yaw, pitch, roll)
        np.testing.assert_allclose(R, rotation_y(yaw) @ rotation_x(pitch) @ rotation_z(roll), atol=1e-15)
        np.testing.assert_allclose(yaw_pitch_roll_from_rotation(R), (yaw, pitch, roll), atol=1e-9)
    np.testing.assert_array_equal(rotation_from_yaw_pitch_roll(0.0, 0.4, 0.2), rotation_from_pitch_roll(0.4, 0.2))
    # the optical axis of a yawed camera lands at longitude yaw
    axis = rotation_from_yaw_pitch_roll(0.7, 0.0) @ np.array([0.0, 0.0, 1.0])
    assert math.isclose(math.atan2(axis[0], axis[2]), 0.7)
    with pytest.raises(ValueError, match="R_x.*proper rotation"):
        check_rotation(np.diag([1.0, 1.0, -1.0]), "R_x")
    with pytest.raises(ValueError, match="yaw"):
        rotation_from_yaw_pitch_roll(float("nan"), 0.0)


def test_sample_module_reexports_the_camgeo_helpers():
    from dac_models.data import sample

    assert sample.rotation_from_yaw_pitch_roll is rotation_from_yaw_pitch_roll
    assert sample.yaw_pitch_roll_from_rotation is yaw_pitch_roll_from_rotation


def test_yaw_equals_the_same_rotation_given_whole_and_a_rotated_patch():
    rng = np.random.default_rng(0)
    img = _image(rng)
    yaw, pitch, roll = 0.4, 0.2, -0.1
    patch = camgeo.Equirectangular.patch(112, 40, 56, lat=-pitch, lon=yaw)
    a, va = image_to_erp(img, CAM, patch, pitch, roll, 1.2, yaw=yaw)
    R = rotation_from_yaw_pitch_roll(yaw, pitch, roll)
    b, vb = image_to_erp(img, CAM, patch, scale=1.2, R_erp_from_cam=R)
    np.testing.assert_array_equal(va, vb)
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert va.mean() > 0.3  # the camera really lands in the yawed patch
    # the same conversion without yaw into the patch at longitude 0 gives the same pixels
    patch0 = camgeo.Equirectangular.patch(112, 40, 56, lat=-pitch, lon=0.0)
    c, vc = image_to_erp(img, CAM, patch0, pitch, roll, 1.2)
    np.testing.assert_array_equal(va, vc)
    np.testing.assert_allclose(a, c, atol=1e-5)
    with pytest.raises(ValueError, match="not both"):
        image_to_erp(img, CAM, patch, pitch, R_erp_from_cam=R)


def test_depth_with_yaw_round_trips():
    rng = np.random.default_rng(1)
    depth = (1.0 + rng.random((CAM.height, CAM.width))).astype(np.float64)
    patch = camgeo.Equirectangular.patch(224, 80, 112, lat=-0.1, lon=-0.5)
    kw = dict(yaw=-0.5)
    d, v = depth_to_erp(depth, CAM, patch, 0.1, 0.05, 1.5, kind="range", **kw)
    assert v.any()
    back, bv = erp_depth_to_image(d, patch, CAM, 0.1, 0.05, 1.5, mask=v, **kw)
    inner = bv.copy()
    inner[:3], inner[-3:], inner[:, :3], inner[:, -3:] = False, False, False, False
    assert inner.mean() > 0.5
    np.testing.assert_allclose(back[inner], depth[inner], rtol=0.3)  # nearest sampling, twice
    img, _ = erp_to_image(np.ones(patch.height * patch.width * 3).reshape(patch.height, patch.width, 3),
                          patch, CAM, 0.1, 0.05, 1.5, **kw)
    assert img.shape == (CAM.height, CAM.width, 3)


def test_fov_is_memoised_on_the_camera():
    cam = CAM.replace(fx=30.0)
    f = cam.fov()
    assert cam.fov() is f and cam.fov(101) is not f
    assert cam.replace(fx=31.0).fov() != f  # a new camera computes its own


def test_lru_cache_is_keyed_by_camera_value():
    c = LRUCache(2)
    a = c.get((CAM, "f4"), lambda: 1)
    b = c.get((CAM.replace(fx=40.0), "f4"), lambda: 2)  # an equal camera: the same key
    assert (a, b) == (1, 1) and c.stats() == {"size": 1, "maxsize": 2, "hits": 1, "builds": 1}
    assert LRUCache(0).get("k", lambda: 3) == 3 and len(LRUCache(0)) == 0
    with pytest.raises(ValueError, match="maxsize"):
        LRUCache(-1)
