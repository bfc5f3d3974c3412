"""The indoor world (realistic sizes, named families that can be held out) and the view cache."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from dac_models.data.datasets.synthetic import SyntheticCacheDataset, SyntheticDataset
from dac_models.data.render import (
    BRICKS,
    FURNITURE_FAMILIES,
    PATTERNS,
    TEXTURE_FAMILIES,
    render_view,
    sample_indoor_scene,
    sample_pose,
)
from dac_models.data.render.cache import build_cache, open_cache, view_camera, view_seed


def test_rooms_have_realistic_metric_sizes_and_camera_heights():
    for seed in range(12):
        scene = sample_indoor_scene(seed)
        lo, hi = scene.room
        assert 2.4 <= hi[1] - lo[1] <= 3.2  # ceiling height
        assert np.all((hi - lo)[[0, 2]] >= 3.0) and np.all((hi - lo)[[0, 2]] <= 8.0)
        # every box stands inside the room (L-shape blocks and partitions overlap the walls by 5 cm)
        top = scene.box_centres[:, 1] - scene.box_half[:, 1]
        bottom = scene.box_centres[:, 1] + scene.box_half[:, 1]
        assert np.all(bottom <= 0.05 + 1e-9) and np.all(top >= lo[1] - 0.07)
        g = np.random.default_rng(seed)
        for _ in range(5):
            pose = sample_pose(scene, g)
            height = -pose.t_world_from_cam[1]
            assert 0.3 <= height <= 1.8
            assert scene.signed_distance(pose.t_world_from_cam) >= 0.25


def test_tables_stand_at_table_height():
    tops = []
    for seed in range(6):
        scene = sample_indoor_scene(seed, furniture=["table"], n_items=(3, 3))
        # table tops: 3-5 cm boards at least 0.6 m across (window sills are 0.14 m deep)
        h = scene.box_half
        top = (h[:, 1] < 0.026) & (np.minimum(h[:, 0], h[:, 2]) > 0.29)
        tops += list(-(scene.box_centres[top, 1] - h[top, 1]))
    assert len(tops) >= 6, "tables were not placed"
    assert all(0.72 - 1e-9 <= t <= 0.78 + 1e-9 for t in tops)


def test_texture_families_can_be_held_out_and_isolated():
    train = [f for f in TEXTURE_FAMILIES if f != "bricks"]
    for seed in range(10):
        s = sample_indoor_scene(seed, textures=train)
        assert all(m.pattern != BRICKS for m in s.materials)
        only = sample_indoor_scene(seed, textures=["bricks"])
        assert all(m.pattern == BRICKS for m in only.materials)
    # world version 2 keeps its seven families; PATTERNS has those of version 3 as well
    assert set(TEXTURE_FAMILIES) < set(PATTERNS) and len(TEXTURE_FAMILIES) == 7


def test_furniture_families_change_the_scene_and_bad_names_are_refused():
    a = sample_indoor_scene(3, furniture=["sofa"])
    b = sample_indoor_scene(3, furniture=["shelf"])
    assert not np.array_equal(a.box_half, b.box_half)
    assert "sofa" in FURNITURE_FAMILIES
    with pytest.raises(ValueError, match="furniture families"):
        sample_indoor_scene(3, furniture=["piano"])
    with pytest.raises(ValueError, match="texture families"):
        sample_indoor_scene(3, textures=[])


def test_world_options_reach_the_dataset_and_render_view():
    cam = camgeo.Pinhole(width=32, height=24, fx=20, fy=20, cx=15.5, cy=11.5)
    ds = SyntheticDataset([cam], length=2, seed=5, textures=["bricks"], furniture=["sofa"])
    v = render_view(cam, int(np.random.SeedSequence([5, 1]).generate_state(1)[0]), max_pitch=math.radians(30),
                    max_roll=math.radians(10), textures=["bricks"], furniture=["sofa"])
    np.testing.assert_array_equal(ds[1].image, v.image)
    with pytest.raises(ValueError, match="indoor"):
        SyntheticDataset([cam], length=2, kind="outdoor", textures=["bricks"])


def test_view_cache_is_the_rendered_views_and_guards_its_recipe(tmp_path):
    root = tmp_path / "c"
    build_cache(root, 5, size=(24, 32), vfov_deg=(50, 90), seed=7, progress=False, furniture=["table", "chair"])
    ds = SyntheticCacheDataset(str(root))
    assert len(ds) == 5
    for i in (0, 4):
        cam = view_camera(7, i, (24, 32), (50, 90))
        v = render_view(cam, view_seed(7, i), max_pitch=math.radians(30), max_roll=math.radians(10),
                        furniture=["table", "chair"])
        s = ds[i]
        np.testing.assert_array_equal(s.image, v.image)
        np.testing.assert_array_equal(s.depth, v.depth)  # exact range, float32
        np.testing.assert_array_equal(s.R_gravity_from_cam, v.sample.R_gravity_from_cam)
        assert s.camera.fx == cam.fx and s.depth_kind == "range"
    assert ds.scene_seeds().tolist() == [view_seed(7, i) for i in range(5)]
    with pytest.raises(ValueError, match="another recipe"):
        build_cache(root, 5, size=(24, 32), vfov_deg=(50, 90), seed=8, progress=False)
    done = np.load(root / "done.npy", mmap_mode="r+")
    done[3] = False
    done.flush()
    del done
    assert len(SyntheticCacheDataset(str(root), length=3)) == 3
    with pytest.raises(ValueError, match="length=3"):
        open_cache(root)
    with pytest.raises(FileNotFoundError, match="meta.json"):
        SyntheticCacheDataset(str(tmp_path / "nothing"))


@pytest.mark.parametrize("vfov", [(60.0,), (40.0, 60.0, 80.0), (0.0, 90.0), (60.0, 180.0)])
def test_view_cache_refuses_a_bad_fov_range(tmp_path, vfov):
    # (60,) used to draw FoVs in uniform(60, 1) degrees: numpy's default high, not what was asked
    with pytest.raises(ValueError, match="vfov_deg"):
        build_cache(tmp_path / "c", 2, size=(24, 32), vfov_deg=vfov, progress=False)
    assert not (tmp_path / "c").exists()
