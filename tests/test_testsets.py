"""DAC test-set adapters, each on a tiny fixture written in its published layout."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import camgeo
from dac_models.data import DatasetNotFoundError, create_dataset, list_datasets
from dac_models.data.datasets.base import MissingFilesWarning
from dac_models.data.io import write_png16, write_rgb
from dac_models.data.testsets import (
    KITTI360_CAMERAS,
    KITTI_INTRINSICS,
    NYU_INTRINSICS,
    TEST_SETS,
    GibsonV2Dataset,
    KITTI360Dataset,
    KITTIDataset,
    Matterport3DDataset,
    NYUv2Dataset,
    ScanNetPPDataset,
    crop_mask,
    read_exr,
    write_exr,
)


def _rgb(h, w, seed=0):
    return np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)


# ---------------------------------------------------------------------- EXR
@pytest.mark.parametrize("compression", ["none", "zips", "zip"])
def test_exr_round_trip(tmp_path, compression):
    a = np.random.default_rng(1).uniform(0, 50, (37, 21)).astype(np.float32)
    a[0, 0] = np.inf
    a[3] = 7.25  # compressible rows
    write_exr(tmp_path / "d.exr", a, compression=compression)
    np.testing.assert_array_equal(read_exr(tmp_path / "d.exr"), a)


def test_exr_rle_runs_from_the_spec():
    """OpenEXR RLE: a count byte c >= 0 repeats the next byte c + 1 times, c < 0 copies -c bytes."""
    from dac_models.data.exr import _exr_rle_decode

    p = Path("x.exr")
    assert _exr_rle_decode(bytes([2, 0x41]), p) == b"AAA"
    assert _exr_rle_decode(bytes([0, 0x42]), p) == b"B"
    assert _exr_rle_decode(bytes([127, 7]), p) == bytes([7]) * 128  # the longest run
    assert _exr_rle_decode(bytes([0xFD, 1, 2, 3, 1, 9]), p) == bytes([1, 2, 3, 9, 9])  # -3: 3 literals
    with pytest.raises(Exception, match="truncated"):
        _exr_rle_decode(bytes([5]), p)


def test_exr_rle_file_with_long_runs(tmp_path):
    """An RLE file full of runs (constant rows, plateaus): every run length must decode exactly."""
    OpenEXR = pytest.importorskip("OpenEXR")
    h, w = 23, 301
    a = np.zeros((h, w), np.float32)
    a[1] = 3.5  # one long run per byte plane
    a[2, :150] = 1.0
    a[2, 150:] = 2.0
    a[3] = np.repeat(np.arange(w // 7 + 1, dtype=np.float32), 7)[:w]  # short plateaus
    a[4:] = np.random.default_rng(3).uniform(0, 9, (h - 4, w)).astype(np.float32)
    a[5, 10:200] = 4.0  # a run inside noise
    OpenEXR.File({"compression": OpenEXR.RLE_COMPRESSION, "type": OpenEXR.scanlineimage}, {"Z": a}).write(
        str(tmp_path / "rle.exr"))
    np.testing.assert_array_equal(read_exr(tmp_path / "rle.exr"), a)


def test_exr_against_openexr(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    a = np.random.default_rng(2).uniform(0, 9, (19, 33)).astype(np.float32)
    a[2, 5] = np.inf
    for name, comp in [("none", OpenEXR.NO_COMPRESSION), ("rle", OpenEXR.RLE_COMPRESSION),
                       ("zips", OpenEXR.ZIPS_COMPRESSION), ("zip", OpenEXR.ZIP_COMPRESSION)]:
        OpenEXR.File({"compression": comp, "type": OpenEXR.scanlineimage}, {"Z": a}).write(str(tmp_path / f"{name}.exr"))
        np.testing.assert_array_equal(read_exr(tmp_path / f"{name}.exr"), a)
    half = a.astype(np.float16)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, {"Y": half}).write(str(tmp_path / "h.exr"))
    np.testing.assert_array_equal(read_exr(tmp_path / "h.exr"), half.astype(np.float32))
    write_exr(tmp_path / "ours.exr", a)  # and the official reader reads ours
    np.testing.assert_array_equal(OpenEXR.File(str(tmp_path / "ours.exr")).channels()["Y"].pixels, a)


def test_exr_errors(tmp_path):
    (tmp_path / "bad.exr").write_bytes(b"not an exr file")
    with pytest.raises(ValueError, match="magic"):
        read_exr(tmp_path / "bad.exr")
    write_exr(tmp_path / "d.exr", np.ones((2, 2), np.float32))
    with pytest.raises(ValueError, match="no channel 'R'"):
        read_exr(tmp_path / "d.exr", channel="R")
    with pytest.raises(DatasetNotFoundError):
        read_exr(tmp_path / "missing.exr")


def test_registry_has_every_test_set():
    names = list_datasets()
    for n in TEST_SETS:
        assert n in names


# ------------------------------------------------------------------ Pano3D
def _write_pano3d(root: Path, scenes=("sceneA", "sceneB"), h=8):
    depths = {}
    for k, sc in enumerate(scenes):
        for n in range(2):
            write_rgb(root / sc / f"{n}_spherical_1_emission_center_0.png", _rgb(h, 2 * h, k * 10 + n))
            d = np.random.default_rng(k * 10 + n).uniform(0.5, 90.0, (h, 2 * h)).astype(np.float32)
            d[0, :3] = np.inf  # Pano3D marks missing depth as inf
            write_exr(root / sc / f"{n}_spherical_1_depth_center_0.exr", d)
            depths[(sc, n)] = d
    return depths


@pytest.mark.parametrize("cls,name", [(Matterport3DDataset, "matterport3d"), (GibsonV2Dataset, "gv2")])
def test_pano3d_layout(tmp_path, cls, name):
    depths = _write_pano3d(tmp_path)
    ds = create_dataset(name, tmp_path)
    assert isinstance(ds, cls) and len(ds) == 4
    s = ds[0]
    assert s.dataset == name and s.depth_cap == 80.0 and s.depth_kind == "range"
    assert s.camera.model == "equirectangular" and s.camera.size == (16, 8)
    assert s.camera.params["fx"] == pytest.approx(8 / math.pi)
    d = depths[("sceneA", 0)]
    assert not s.valid[0, :3].any() and s.valid[1:].all()
    np.testing.assert_array_equal(s.depth[s.valid], d[np.isfinite(d)])
    assert s.mask().sum() == (np.isfinite(d) & (d > 0.01) & (d < 80)).sum()


def test_pano3d_split_file_in_dac_format(tmp_path):
    _write_pano3d(tmp_path)
    split = tmp_path / "m3d_test.txt"
    split.write_text(
        "sceneB/1_spherical_1_emission_center_0.png sceneB/1_spherical_1_depth_center_0.exr 162.97\n"
        "sceneA/0_spherical_1_emission_center_0.png None 162.97\n", encoding="utf-8")
    ds = Matterport3DDataset(tmp_path, split=split)
    assert len(ds) == 1
    assert ds[0].meta["image_path"].endswith("sceneB/1_spherical_1_emission_center_0.png")


def test_pano3d_missing_root_and_bad_shape(tmp_path):
    with pytest.raises(DatasetNotFoundError, match="root"):
        Matterport3DDataset(tmp_path / "nope")
    write_rgb(tmp_path / "s" / "0_spherical_1_emission_center_0.png", _rgb(8, 8))
    write_exr(tmp_path / "s" / "0_spherical_1_depth_center_0.exr", np.ones((8, 8), np.float32))
    with pytest.raises(ValueError, match="2:1"):
        Matterport3DDataset(tmp_path)[0]


# -------------------------------------------------------------- ScanNet++
def _write_scannetpp(root: Path, w=48, h=32, pitch_deg=20.0):
    dslr = root / "data" / "1f7cbbdde1" / "dslr"
    cam = {"camera_model": "OPENCV_FISHEYE", "fl_x": 20.0, "fl_y": 20.5, "cx": 24.0, "cy": 16.0,
           "k1": -0.03, "k2": -0.005, "k3": -0.002, "k4": 0.0001, "w": w, "h": h}
    p = math.radians(pitch_deg)
    # OpenGL camera-to-world, world z up: a level camera looking along +y, pitched up by p
    fwd = np.array([0.0, math.cos(p), math.sin(p)])
    up = np.array([0.0, -math.sin(p), math.cos(p)])
    right = np.cross(fwd, up)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, up, -fwd, [1.0, 2.0, 1.5]
    frames = [{"file_path": "DSC00001.JPG", "transform_matrix": T.tolist()}]
    test_frames = [{"file_path": "DSC00002.JPG", "transform_matrix": np.eye(4).tolist()}]
    (dslr / "nerfstudio").mkdir(parents=True)
    (dslr / "nerfstudio" / "transforms.json").write_text(
        json.dumps({**cam, "frames": frames, "test_frames": test_frames}), encoding="utf-8")
    z = np.random.default_rng(0).integers(300, 5000, (h, w)).astype(np.uint16)  # millimetres
    z[0, 0] = 0
    for name in ("DSC00001", "DSC00002"):
        write_rgb(dslr / "resized_images" / f"{name}.JPG", _rgb(h, w))
        write_png16(dslr / "render_depth" / f"{name}.png", z)
    return z, T


def test_scannetpp_layout(tmp_path):
    z_mm, T = _write_scannetpp(tmp_path)
    ds = create_dataset("scannetpp", tmp_path)
    assert isinstance(ds, ScanNetPPDataset) and len(ds) == 2
    s = ds[0]
    assert s.depth_kind == "z" and s.depth_cap == 40.0 and s.camera.model == "kannala_brandt"
    # nerfstudio pixel centres are COLMAP-style: camgeo cx = 24 - 0.5
    assert s.camera.params["cx"] == pytest.approx(23.5) and s.camera.params["k4"] == pytest.approx(1e-4)
    assert not s.valid[0, 0]
    np.testing.assert_allclose(s.depth[s.valid], z_mm[z_mm > 0] / 1000.0, rtol=1e-6)
    # gravity from the pose: pitch 20 deg up, DAC's own formula asin(-T[2, 2]) agrees
    assert s.meta["gravity_known"]
    assert s.pitch == pytest.approx(math.radians(20.0), abs=1e-9)
    assert s.pitch == pytest.approx(math.asin(-T[2, 2]), abs=1e-9)
    assert s.roll == pytest.approx(0.0, abs=1e-9)
    # z-buffer -> range: each range point projects back to its pixel with the stored z
    r = s.to_range()
    v, u = np.nonzero(r.valid)
    rays, ok = r.camera.unproject(np.stack([u, v], -1).astype(np.float64))
    pts = rays * r.depth[v, u][:, None]
    np.testing.assert_allclose(pts[:, 2], s.depth[v, u], rtol=1e-5)
    uv, ok2 = r.camera.project(pts)
    np.testing.assert_allclose(uv, np.stack([u, v], -1), atol=1e-6)
    assert ds[1].pitch == pytest.approx(math.radians(-90.0), abs=1e-9)  # identity GL pose looks down (-z)


def test_scannetpp_camera_size_mismatch(tmp_path):
    _write_scannetpp(tmp_path)
    write_rgb(tmp_path / "data/1f7cbbdde1/dslr/resized_images/DSC00001.JPG", _rgb(16, 24))
    with pytest.raises(ValueError, match="48x32"):
        ScanNetPPDataset(tmp_path)[0]


# -------------------------------------------------------------- KITTI-360
def _write_kitti360(root: Path, h, w):
    for cam in ("image_02", "image_03"):
        write_rgb(root / "data_2d_raw_subset/2013_05_28_drive_0000_sync" / cam / "data_rgb/0000000010.png", _rgb(h, w))
        d = np.zeros((h, w), np.uint16)
        d[h // 2, w // 4 : w // 2] = 256 * 12 + 128  # 12.5 m lidar returns
        write_png16(root / "proj_depth/2013_05_28_drive_0000_sync" / cam / "0000000010.png", d)
    # a frame without lidar is skipped
    write_rgb(root / "data_2d_raw_subset/2013_05_28_drive_0000_sync/image_02/data_rgb/0000000020.png", _rgb(h, w))


def test_kitti360_layout_builtin_mei(tmp_path):
    _write_kitti360(tmp_path, 1400, 1400)
    with pytest.warns(MissingFilesWarning, match=r"1 of 3 views.*0000000020"):  # the frame without lidar
        ds = create_dataset("kitti360", tmp_path)
    assert isinstance(ds, KITTI360Dataset) and len(ds) == 2
    s02, s03 = ds[0], ds[1]
    assert s02.camera.model == "mei" and s02.depth_kind == "range" and s02.depth_cap == 80.0
    for s, name in ((s02, "image_02"), (s03, "image_03")):
        assert s.meta["camera_name"] == name
        for k, v in KITTI360_CAMERAS[name].items():
            assert s.camera.params[k] == pytest.approx(v)
    assert s02.valid.sum() == 350
    np.testing.assert_allclose(s02.depth[s02.valid], 12.5)


def test_kitti360_split_and_camera_override(tmp_path):
    _write_kitti360(tmp_path, 24, 24)
    split = tmp_path / "kitti360_val_fisheye.txt"
    split.write_text("data_2d_raw_subset/2013_05_28_drive_0000_sync/image_03/data_rgb/0000000010.png "
                     "proj_depth/2013_05_28_drive_0000_sync/image_03/0000000010.png 1485.4389\n", encoding="utf-8")
    cam = camgeo.Mei(width=24, height=24, fx=10, fy=10, cx=11.5, cy=11.5, xi=1.2)
    ds = KITTI360Dataset(tmp_path, split=split, cameras={"image_03": cam}, depth_kind="z")
    assert len(ds) == 1 and ds[0].camera == cam and ds[0].depth_kind == "z"


# -------------------------------------------------------------------- NYU
def test_nyu_layout_and_eigen_crop(tmp_path):
    z = np.full((480, 640), 2500, np.uint16)
    z[:10] = 0
    write_rgb(tmp_path / "bathroom/rgb_00045.jpg", _rgb(480, 640))
    write_png16(tmp_path / "bathroom/sync_depth_00045.png", z)
    ds = create_dataset("nyu", tmp_path)
    assert isinstance(ds, NYUv2Dataset) and len(ds) == 1
    s = ds[0]
    assert s.depth_kind == "z" and s.depth_cap == 10.0
    assert (s.camera.params["fx"], s.camera.params["fy"], s.camera.params["cx"], s.camera.params["cy"]) == \
        pytest.approx(NYU_INTRINSICS)
    np.testing.assert_allclose(s.depth[s.valid], 2.5)
    em = s.meta["eval_mask"]
    assert em.shape == (480, 640) and em.sum() == (471 - 45) * (601 - 41)
    assert em[45, 41] and em[470, 600] and not em[44, 41] and not em[45, 601]
    # range = z * |(u - cx, v - cy, fx)| / fx for a pinhole (DAC's conversion, exact here)
    r = s.to_range()
    fx, fy, cx, cy = NYU_INTRINSICS
    u, v = 300, 200
    expect = 2.5 * math.sqrt(((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2 + 1)
    assert r.depth[v, u] == pytest.approx(expect, rel=1e-6)
    assert "eval_mask" not in NYUv2Dataset(tmp_path, crop=None)[0].meta
    for bad in (0, -1000.0, float("nan"), float("inf")):  # a scale that would turn every depth into 0 / inf / nan
        with pytest.raises(ValueError, match="depth_scale must be finite and > 0"):
            NYUv2Dataset(tmp_path, depth_scale=bad)
    with pytest.raises(ValueError, match="crop must be 'eigen' or None, got 'garg'"):
        NYUv2Dataset(tmp_path, crop="garg")


# ------------------------------------------------------------------ KITTI
def _write_kitti(root: Path, h=60, w=200):
    frames = [("2011_09_26", "2011_09_26_drive_0002_sync", "image_02"),
              ("2011_09_28", "2011_09_28_drive_0001_sync", "image_03")]
    for date, drive, cam in frames:
        write_rgb(root / date / drive / cam / "data/0000000069.png", _rgb(h, w))
        d = np.zeros((h, w), np.uint16)
        d[h // 2 :, :: 7] = 256 * 20  # 20 m, sparse lidar rows
        write_png16(root / drive / "proj_depth/groundtruth" / cam / "0000000069.png", d)
    # frame without annotated depth: skipped
    write_rgb(root / "2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000070.png", _rgb(h, w))
    (root / "2011_09_28" / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\n"
        "P_rect_02: 7.0e+02 0.0e+00 1.0e+02 4.5e+01 0.0e+00 7.1e+02 3.0e+01 -3.4e-01 0.0e+00 0.0e+00 1.0e+00 4.9e-03\n"
        "P_rect_03: 6.9e+02 0.0e+00 9.9e+01 -3.3e+02 0.0e+00 6.8e+02 2.9e+01 2.3e+00 0.0e+00 0.0e+00 1.0e+00 3.5e-03\n",
        encoding="utf-8")


def test_kitti_layout_intrinsics_and_crop(tmp_path):
    _write_kitti(tmp_path)
    with pytest.warns(MissingFilesWarning, match=r"1 of 3 views.*groundtruth/image_02/0000000070"):
        ds = create_dataset("kitti", tmp_path)
    assert isinstance(ds, KITTIDataset) and len(ds) == 2
    a, b = ds[0], ds[1]
    assert a.depth_kind == "z" and a.depth_cap == 80.0
    fx, fy, cx, cy = KITTI_INTRINSICS["2011_09_26"]  # no calib file: built-in table
    assert (a.camera.params["fx"], a.camera.params["cx"], a.camera.params["cy"]) == pytest.approx((fx, cx, cy))
    # 2011_09_28 has calib_cam_to_cam.txt: image_03 uses P_rect_03
    assert (b.camera.params["fx"], b.camera.params["fy"], b.camera.params["cx"], b.camera.params["cy"]) == \
        pytest.approx((690.0, 680.0, 99.0, 29.0))
    np.testing.assert_allclose(a.depth[a.valid], 20.0)
    em = a.meta["eval_mask"]
    rows = np.flatnonzero(em.any(1))
    cols = np.flatnonzero(em.any(0))
    assert (rows[0], rows[-1] + 1) == (int(0.40810811 * 60), int(0.99189189 * 60))
    assert (cols[0], cols[-1] + 1) == (int(0.03594771 * 200), int(0.96405229 * 200))
    with pytest.warns(MissingFilesWarning):
        eig = KITTIDataset(tmp_path, crop="eigen")[0].meta["eval_mask"]
        assert np.flatnonzero(eig.any(1))[0] == int(0.3324324 * 60)
        assert "eval_mask" not in KITTIDataset(tmp_path, crop=None)[0].meta


def test_crop_mask_validation():
    assert crop_mask(10, 10, None) is None
    with pytest.raises(ValueError, match="640x480"):
        crop_mask(10, 10, "eigen_nyu")
    with pytest.raises(ValueError, match="crop"):
        crop_mask(10, 10, "kb")
    with pytest.raises(ValueError, match="crop"):
        KITTIDataset.__init__(object.__new__(KITTIDataset), ".", crop="kb")


def test_depth_npy_sibling_is_accepted(tmp_path):
    write_rgb(tmp_path / "bathroom/rgb_00001.jpg", _rgb(480, 640))
    np.save(tmp_path / "bathroom/sync_depth_00001.npy", np.full((480, 640), 3.0, np.float32))
    s = NYUv2Dataset(tmp_path)[0]
    np.testing.assert_allclose(s.depth, 3.0)


# ------------------------------------------------------------ missing files
def _one_view_each(root: Path, name: str):
    """A view of ``name`` in its layout, its split line, and a split line whose depth file is absent."""
    if name in ("matterport3d", "gv2"):
        _write_pano3d(root, scenes=("s",))
        good = "s/0_spherical_1_emission_center_0.png s/0_spherical_1_depth_center_0.exr"
        bad = "s/1_spherical_1_emission_center_0.png s/7_spherical_1_depth_center_0.exr"
    elif name == "scannetpp":
        _write_scannetpp(root)
        d = "data/1f7cbbdde1/dslr"
        good = f"{d}/resized_images/DSC00001.JPG {d}/render_depth/DSC00001.png"
        bad = f"{d}/resized_images/DSC00002.JPG {d}/render_depth/DSC00009.png"
    elif name == "kitti360":
        _write_kitti360(root, 24, 24)
        good = ("data_2d_raw_subset/2013_05_28_drive_0000_sync/image_02/data_rgb/0000000010.png "
                "proj_depth/2013_05_28_drive_0000_sync/image_02/0000000010.png")
        bad = good.replace("0000000010", "0000000020")
    elif name == "nyu":
        write_rgb(root / "bathroom/rgb_00045.jpg", _rgb(480, 640))
        write_png16(root / "bathroom/sync_depth_00045.png", np.full((480, 640), 2500, np.uint16))
        good = "bathroom/rgb_00045.jpg bathroom/sync_depth_00045.png 518.8579"
        bad = "bathroom/rgb_00046.jpg bathroom/sync_depth_00046.png 518.8579"
    else:
        _write_kitti(root)
        good = ("2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png "
                "2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_02/0000000069.png 721.5377")
        bad = good.replace("0000000069", "0000000070")
    return good, bad


@pytest.mark.parametrize("name", TEST_SETS)
def test_missing_files_are_skipped_counted_or_strict(tmp_path, name):
    good, bad = _one_view_each(tmp_path, name)
    split = tmp_path / "split.txt"
    split.write_text(f"{bad}\n{good}\n{bad}\n", encoding="utf-8")
    with pytest.warns(MissingFilesWarning, match=r"2 of 3 views have missing files .*and 1 more"):
        ds = create_dataset(name, tmp_path, split=split)
    assert len(ds) == 1
    assert ds[0].meta["depth_path"].endswith(good.split()[1])
    with pytest.raises(DatasetNotFoundError, match=r"2 of 3 views.*strict=True"):
        create_dataset(name, tmp_path, split=split, strict=True)
    split.write_text(f"{bad}\n", encoding="utf-8")
    with pytest.warns(MissingFilesWarning), pytest.raises(DatasetNotFoundError, match="no views"):
        create_dataset(name, tmp_path, split=split)
