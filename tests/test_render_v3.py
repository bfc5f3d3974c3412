"""World version 3 and the texture-period multiplier (issue 29), and world version 2 unchanged.

* ``texture_scale=1`` renders exactly what the renderer rendered before the option existed, and
  the views of world version 2 (the default: test sets, demo scenes, view caches and the
  default-model test read it) match views stored before version 3 was written
  (``tests/golden/render_world2_views.npz``, rendered at commit a945783);
* ``texture_scale=2`` doubles the period of a texture (stripe edges on a wall counted) and
  leaves depth, validity and surface ids alone;
* version 3 draws ceilings of 2.3-3.5 m, texture periods of 2 cm - 2 m, camera heights in
  0.3-2.0 m with most at person and robot height, and every view sees floor or ceiling;
* the street world: sky pixels are exactly the invalid ones; cars and curbs have real sizes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import camgeo
from dac_models.data.render import (
    PATTERNS,
    STRIPES,
    Material,
    Pose,
    Scene,
    draw_camera_height,
    render,
    render_view,
    sample_indoor_scene_v3,
    sample_street_scene,
)
from dac_models.data.render.cache import build_cache, open_cache, view_camera, view_seed

GOLDEN = Path(__file__).parent / "golden" / "render_world2_views.npz"
PIN = camgeo.Pinhole(width=64, height=48, fx=40, fy=40, cx=31.5, cy=23.5)


def _golden_views():
    """The world-version-2 views pinned in the golden file (name -> RenderResult)."""
    erp = camgeo.Equirectangular.full(24)
    kb = camgeo.KannalaBrandt(width=41, height=41, fx=11.7, fy=11.7, cx=20, cy=20, k1=0.02)
    views = {f"indoor_pin_{s}": render_view(PIN, s) for s in (0, 1, 2)}
    views["indoor_kb_0"] = render_view(kb, 0)
    views["indoor_erp_1"] = render_view(erp, 1)
    views["outdoor_pin_0"] = render_view(PIN, 0, kind="outdoor")
    views["bricks_pin_3"] = render_view(PIN, 3, textures=["bricks"])
    return views


def test_world2_views_are_those_rendered_before_version3():
    ref = np.load(GOLDEN)
    for name, v in _golden_views().items():
        # float32 ray casting may differ in the last bit between BLAS builds: a ray grazing an edge may
        # then hit the neighbouring surface, so a few pixels (< 0.5 %) may differ; a changed world
        # changes nearly all of them
        same = v.surface_id == ref[f"{name}/surface_id"]
        assert same.mean() > 0.995, name
        assert (v.valid == ref[f"{name}/valid"]).mean() > 0.995, name
        np.testing.assert_allclose(v.depth[same], ref[f"{name}/depth"][same], rtol=1e-5, atol=1e-6, err_msg=name)
        diff = np.abs(v.image.astype(int) - ref[f"{name}/image"].astype(int))[same]
        assert diff.max() <= 1 and (diff > 0).mean() < 0.005, name


@pytest.mark.parametrize("kw", [{}, {"kind": "outdoor"}, {"world_version": 3}, {"kind": "outdoor", "world_version": 3}],
                         ids=["v2", "v2-outdoor", "v3", "v3-street"])
def test_texture_scale_one_is_the_plain_render(kw):
    a, b = render_view(PIN, 5, **kw), render_view(PIN, 5, texture_scale=1.0, **kw)
    for x in ("image", "depth", "valid", "surface_id"):
        np.testing.assert_array_equal(getattr(a, x), getattr(b, x))
    c = render_view(PIN, 5, texture_scale=0.5, **kw)
    np.testing.assert_array_equal(a.depth, c.depth)
    np.testing.assert_array_equal(a.surface_id, c.surface_id)
    assert not np.array_equal(a.image, c.image)


def _stripe_wall(period: float) -> Scene:
    wall = Material((0.1, 0.1, 0.1), (0.9, 0.9, 0.9), STRIPES, period, axis=0)  # stripes across x
    mats = [Material((0.5, 0.5, 0.5))] * 4 + [wall, wall]
    return Scene(kind="indoor", room=(np.array([-4.0, -3.0, -4.0]), np.array([4.0, 0.0, 2.0])), materials=mats,
                 light=np.array([0.0, -2.9, 0.0]), ambient=1.0)


def _edges(image: np.ndarray) -> int:
    row = image[image.shape[0] // 2, :, 0].astype(int)
    return int(np.count_nonzero(np.abs(np.diff(row)) > 100))


def test_texture_scale_two_doubles_the_period():
    cam = camgeo.Pinhole(width=400, height=40, fx=150, fy=150, cx=199.5, cy=19.5)  # sees 5.3 m of wall at 2 m
    pose = Pose.from_angles([0.0, -1.5, 0.0])
    scene = _stripe_wall(0.1)
    base = render(scene, cam, pose)
    twice = render(scene, cam, pose, texture_scale=2.0)
    half = render(scene, cam, pose, texture_scale=0.5)
    n1, n2, nh = _edges(base.image), _edges(twice.image), _edges(half.image)
    assert 45 <= n1 <= 56  # 5.3 m of 0.1 m stripes: about 53 edges
    assert abs(n1 / n2 - 2) < 0.15 and abs(nh / n1 - 2) < 0.15, (nh, n1, n2)
    # the same as a scene whose material has the doubled period
    np.testing.assert_array_equal(twice.image, render(_stripe_wall(0.2), cam, pose).image)
    np.testing.assert_array_equal(twice.depth, base.depth)
    with pytest.raises(ValueError, match="texture_scale"):
        render(scene, cam, pose, texture_scale=0.0)
    with pytest.raises(ValueError, match="world_version"):
        render_view(PIN, 1, world_version=1)


def test_world3_rooms_textures_and_camera_heights():
    heights, periods, patterns = [], [], set()
    for seed in range(10):
        scene = sample_indoor_scene_v3(seed)
        lo, hi = scene.room
        assert 2.3 <= hi[1] - lo[1] <= 3.5
        assert np.all((hi - lo)[[0, 2]] >= 3.0) and np.all((hi - lo)[[0, 2]] <= 9.0)
        for m in scene.materials:
            patterns.add(m.pattern)
            if m.pattern != PATTERNS["plain"] and m.scale < 5:  # windows keep their own 0.5-2 m waves
                periods.append(m.scale)
    assert 0.02 <= min(periods) and max(periods) <= 2.0
    assert min(periods) < 0.06 and max(periods) > 0.7  # spread over the whole range, not a family's
    assert len(patterns & {PATTERNS[f] for f in ("noise", "dots", "grid", "marble", "parquet")}) >= 3
    g = np.random.default_rng(0)
    heights = np.array([draw_camera_height(g) for _ in range(4000)])
    assert heights.min() >= 0.3 and heights.max() <= 2.0
    person, robot = np.mean((heights > 1.3) & (heights < 1.8)), np.mean((heights >= 0.3) & (heights < 0.7))
    assert person > 0.4 and robot > 0.25 and person + robot > 0.75
    street = np.array([draw_camera_height(g, "outdoor") for _ in range(2000)])
    assert street.min() >= 0.3 and street.max() <= 2.0 and np.mean(abs(street - 1.65) < 0.2) > 0.4


def test_world3_views_see_floor_or_ceiling_at_realistic_heights():
    cam = camgeo.Pinhole(width=32, height=24, fx=16, fy=16, cx=15.5, cy=11.5)  # 74 deg vertical FoV
    for seed in range(12):
        v = render_view(cam, seed, world_version=3)
        height = -v.sample.meta["t_world_from_cam"][1]
        assert 0.3 <= height <= 2.0
        assert np.isin(v.surface_id, (2, 3)).any(), seed  # room surfaces 2 and 3: ceiling and floor
        assert v.sample.meta["world_version"] == 3


def test_street_sky_is_invalid_and_objects_have_real_sizes():
    erp = camgeo.Equirectangular.full(32)
    v = render_view(erp, 4, kind="outdoor", world_version=3)
    scene = sample_street_scene(np.random.default_rng(np.random.SeedSequence([4, 0xDAC])))
    sky = scene.n_surfaces - 1
    assert np.array_equal(~v.valid, v.surface_id == sky)  # every ERP pixel has a ray
    assert 0.1 < np.mean(~v.valid) < 0.6  # the upper hemisphere is partly sky, partly buildings
    assert np.all(np.isfinite(v.depth[v.valid])) and np.all(v.depth[~v.valid] > 990)  # the 1 km dome
    assert v.sample.depth_cap == 80.0  # the KITTI cap: the road to the horizon is not scored
    curb = 2 * scene.box_half[0, 1]
    assert 0.12 <= curb <= 0.18 and scene.box_half[0, 2] > 100  # sidewalks run along the street
    cars = (scene.box_half[:, 2] * 2 > 4.0) & (scene.box_half[:, 2] * 2 < 5.0) & (scene.box_half[:, 0] * 2 < 2.0)
    assert cars.sum() >= 2
    height = -(v.sample.meta["t_world_from_cam"][1])
    assert 0.3 <= height <= 2.0 + curb


def test_view_cache_records_the_world_version(tmp_path):
    root = tmp_path / "w3"
    build_cache(root, 2, size=(12, 16), vfov_deg=(50, 80), seed=3, progress=False, world_version=3,
                textures=["noise", "grid"])
    arrs = open_cache(root)
    assert arrs["meta"]["world_version"] == 3
    v = render_view(view_camera(3, 1, (12, 16), (50, 80)), view_seed(3, 1), max_pitch=math.radians(30),
                    max_roll=math.radians(10), world_version=3, textures=["noise", "grid"])
    np.testing.assert_array_equal(arrs["image"][1], v.image)
    with pytest.raises(ValueError, match="another recipe"):
        build_cache(root, 2, size=(12, 16), vfov_deg=(50, 80), seed=3, progress=False, textures=["noise", "grid"])
    with pytest.raises(ValueError, match="world_version"):
        build_cache(tmp_path / "w1", 2, size=(12, 16), progress=False, world_version=1)


if __name__ == "__main__":  # regenerate the golden file (only from a commit whose world 2 is the reference)
    arrays = {}
    for name, view in _golden_views().items():
        for key in ("image", "depth", "valid", "surface_id"):
            arrays[f"{name}/{key}"] = getattr(view, key)
    np.savez_compressed(GOLDEN, **arrays)
    print(GOLDEN, GOLDEN.stat().st_size)


def test_wall_furniture_wider_than_the_wall_goes_elsewhere():
    """Scene seed 712888808 (view 2450 of the experiment cache's recipe) draws a world-3 item against a wall
    shorter than the item: it used to stop the cache build with numpy's "high - low < 0"; now the item tries
    another wall and the scene renders (world 2's scenes draw exactly as before: the check fires only where
    the draw would have failed, and the golden test above pins them)."""
    scene = sample_indoor_scene_v3(np.random.default_rng(712888808),
                                   textures=["plain", "checker", "stripes", "waves", "tiles", "planks", "noise", "grid"],
                                   furniture=["table", "chair", "shelf", "bed", "cabinet", "stairs", "wardrobe", "desk",
                                              "counter"])
    assert isinstance(scene, Scene)
    cam = view_camera(31, 2450, (96, 128), (45.0, 90.0))
    view = render_view(cam, view_seed(31, 2450), world_version=3,
                       textures=["plain", "checker", "stripes", "waves", "tiles", "planks", "noise", "grid"],
                       furniture=["table", "chair", "shelf", "bed", "cabinet", "stairs", "wardrobe", "desk", "counter"])
    assert view.valid.mean() > 0.5 and np.isfinite(view.depth[view.valid]).all()
