"""The rig example of docs/io.md: the second camera of a stereo fisheye rig warped into
the first camera's ERP, checked against the scene rendered directly in that ERP."""

from __future__ import annotations

import numpy as np

import camgeo
from tests.test_io_formats import KALIBR_T265, T_CAM1_CAM0


def _sky(rays):
    """A smooth texture on the sphere at infinity, as a function of direction (cam0 frame)."""
    d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    return (0.5 + 0.4 * np.sin(3.0 * d[..., 0]) * np.cos(2.0 * d[..., 1]) + 0.1 * d[..., 2]).astype(np.float32)


def _render(cam, R_world_cam):
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    rays, ok = cam.unproject(np.stack([u, v], -1))
    img = _sky(rays @ R_world_cam.T)
    img[~ok] = 0
    return img


def test_second_fisheye_into_first_cameras_erp(tmp_path):
    path = tmp_path / "camchain-imucam.yaml"
    path.write_text(KALIBR_T265)
    # --- the example (docs/io.md, "Rigs") ---
    rig = camgeo.load_rig(path)
    patch = camgeo.patch_for_camera(rig["cam0"], erp_height=400)      # cam0's ERP, in cam0's frame
    R = rig.rotation("cam0", "cam1")                                  # R_cam0_cam1 (distant scene: no parallax)
    image1 = _render(rig["cam1"], R)                                  # what cam1 sees of the sky
    erp1, valid1 = camgeo.warp(image1, rig["cam1"], patch, R=R)
    # --- checks ---
    np.testing.assert_allclose(R, T_CAM1_CAM0[:3, :3].T, atol=1e-15)
    v, u = np.mgrid[0:patch.height, 0:patch.width].astype(np.float64)
    rays, ok = patch.unproject(np.stack([u, v], -1))
    truth = _sky(rays)
    assert valid1.mean() > 0.3  # a 163-degree fisheye fills a large part of the patch
    inside = valid1 & ok
    err = np.abs(erp1 - truth)[inside]
    assert err.max() < 2e-2 and err.mean() < 2e-3, (err.max(), err.mean())
    # the same ERP from cam0's own image agrees where both see the scene
    erp0, valid0 = camgeo.image_to_erp(_render(rig["cam0"], np.eye(3)), rig["cam0"], patch)
    both = valid0 & valid1
    assert both.mean() > 0.3
    assert np.abs(erp0 - erp1)[both].mean() < 3e-3
    # ignoring the rig's rotation would misplace the content measurably
    wrong, wv = camgeo.warp(image1, rig["cam1"], patch)
    assert np.abs(wrong - truth)[wv & ok].mean() > 5 * err.mean()
