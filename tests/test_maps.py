"""camgeo.maps.WarpMaps: cached maps give what the one-shot functions give."""

from __future__ import annotations

import numpy as np
import pytest

import camgeo
from camgeo.erp import erp_from_camera_rotation
from camgeo.maps import WarpMaps

KB = camgeo.KannalaBrandt(width=96, height=64, fx=40.0, fy=40.5, cx=47.2, cy=31.9, k1=0.02, k2=-0.004)


def setup(pitch: float = 0.2, roll: float = -0.1):
    patch = camgeo.patch_for_camera(KB, erp_height=90, pitch=pitch, roll=roll)
    R = erp_from_camera_rotation(pitch, roll)
    return patch, R, WarpMaps(KB, patch, R=R)


def test_forward_equals_image_to_erp() -> None:
    patch, R, maps = setup()
    yy, xx = np.mgrid[: KB.height, : KB.width]
    img = np.stack([2 * xx, 3 * yy, xx + yy], -1).astype(np.uint8)  # smooth: 1/32 px rounding moves it <= 1
    out, ok = maps.to_target(img)
    ref, ok_ref = camgeo.image_to_erp(img, KB, patch, pitch=0.2, roll=-0.1)
    assert np.array_equal(ok, ok_ref)
    # fixed-point (cached) vs float map (one-shot) remap: OpenCV's 1/32 px weights either way
    assert np.abs(out.astype(int) - ref.astype(int)).max() <= 1
    torch = pytest.importorskip("torch")
    out_t, ok_t = maps.to_target(torch.as_tensor(img).permute(2, 0, 1).float())
    assert np.array_equal(ok_t.numpy(), ok)
    assert np.abs(out_t.permute(1, 2, 0).numpy() - ref).max() <= 1.0


@pytest.mark.parametrize("mode", ["nearest", "valid_bilinear"])
def test_depth_back_projection_equals_warp_depth(mode: str, rng: np.random.Generator) -> None:
    patch, R, maps = setup()
    d = rng.uniform(0.5, 5.0, (patch.height, patch.width)).astype(np.float32)
    d[::7, ::5] = 0.0  # holes
    mask = rng.uniform(size=d.shape) > 0.1
    rng_img, ok = maps.depth_to_camera(d, mode=mode, mask=mask)
    ref, ok_ref = camgeo.warp_depth(d, patch, KB, R=R.T, kind="range", mode=mode, src_mask=mask)
    assert np.array_equal(ok, ok_ref) and ok.mean() > 0.5
    assert np.array_equal(rng_img, ref)
    # and erp_depth_to_image is that warp
    ref2, ok2 = camgeo.erp_depth_to_image(d, patch, KB, pitch=0.2, roll=-0.1, mode=mode, mask=mask)
    assert np.array_equal(ok, ok2) and np.array_equal(rng_img, ref2)


def test_torch_depth_back_projection_matches_numpy(rng: np.random.Generator) -> None:
    torch = pytest.importorskip("torch")
    patch, R, maps = setup()
    d = rng.uniform(0.5, 5.0, (patch.height, patch.width))
    out_np, ok_np = maps.depth_to_camera(d, mode="valid_bilinear")
    out_t, ok_t = maps.depth_to_camera(torch.as_tensor(d), mode="valid_bilinear")
    assert np.array_equal(ok_t.numpy(), ok_np)
    assert np.allclose(out_t.numpy(), out_np, atol=1e-12)


def test_rays_and_range_to_z() -> None:
    _, _, maps = setup()
    rays, ok = KB.rays()
    assert np.allclose(maps.rays, rays, atol=1e-7) and np.array_equal(maps.ray_valid, ok)
    rng = np.full((KB.height, KB.width), 2.0)
    z, zok = camgeo.range_to_z(rng, KB)
    assert np.allclose((rng * maps.range_to_z)[zok], z[zok], atol=1e-6)


def test_key_and_lazy_building() -> None:
    patch, R, maps = setup()
    assert maps.nbytes == 0  # nothing built yet
    assert WarpMaps.key(KB, patch, R) == WarpMaps.key(KB.scaled(1.0), patch, R.copy())
    assert WarpMaps.key(KB, patch, R) != WarpMaps.key(KB, patch, erp_from_camera_rotation(0.3, -0.1))
    assert maps.forward.valid.any()
    assert maps.nbytes > 0 and maps._backward is None


def test_bad_depth_size() -> None:
    _, _, maps = setup()
    with pytest.raises(ValueError, match="range_target"):
        maps.depth_to_camera(np.ones((3, 4)))
    with pytest.raises(ValueError, match="mode"):
        maps.depth_to_camera(np.ones((3, 4)), mode="cubic")


def test_depth_to_camera_checks_its_mask_like_warp_depth() -> None:
    patch, _, maps = setup()
    d = np.ones((patch.height, patch.width), np.float32)
    with pytest.raises(ValueError, match=r"^mask must have shape"):
        maps.depth_to_camera(d, mask=np.ones((3, 4), bool))
    with pytest.raises(TypeError, match=r"^mask must hold booleans"):
        maps.depth_to_camera(d, mask=np.ones(d.shape, np.float32))
