"""The camgeo command line, driven as a user would: ``python -m camgeo ...`` in a
subprocess, on camera files and images the tests write."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
from float32_bounds import U32

import camgeo
from camgeo.cli import load_example

cv2 = pytest.importorskip("cv2")


def run(*args, cwd=None):
    p = subprocess.run([sys.executable, "-m", "camgeo", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                       timeout=120)
    return p.returncode, p.stdout, p.stderr


def test_help_for_every_command_has_an_example():
    rc, out, _ = run("--help")
    assert rc == 0 and "examples:" in out and "camgeo info --example kb_fisheye_200" in out
    for cmd in ("info", "convert", "warp", "rays", "examples"):
        rc, out, _ = run(cmd, "--help")
        assert rc == 0 and "example:" in out and f"camgeo {cmd}" in out, cmd


def test_examples_are_listed_and_loadable():
    rc, out, _ = run("examples")
    assert rc == 0
    for name in ("kb_fisheye_200", "kitti360_mei", "scannetpp_kb", "nyu_pinhole", "erp_full"):
        assert name in out


def test_info_example_text_and_json(tmp_path):
    rc, out, _ = run("info", "--example", "kb_fisheye_200")
    assert rc == 0
    assert "kannala_brandt camera, 1024 x 1024 px" in out
    assert "200.0 deg horizontal" in out and "valid region" in out and "legend" in out
    rc, out, _ = run("info", "--example", "kb_fisheye_200", "--json")
    s = json.loads(out)
    assert s["model"] == "kannala_brandt" and s["width"] == 1024
    assert s["fov_deg"]["horizontal"] == pytest.approx(200.0, abs=0.2)
    assert s["valid_fraction"] == 1.0 and 0.2 < s["beyond_90deg_fraction"] < 0.6
    # a pinhole never sees beyond 90 degrees; its FoV is the closed form 2 atan(W / 2f)
    rc, out, _ = run("info", "--example", "nyu_pinhole", "--json")
    s = json.loads(out)
    cam = load_example("nyu_pinhole")
    expect = math.degrees(math.atan((cam.cx + 0.5) / cam.fx) + math.atan((cam.width - 0.5 - cam.cx) / cam.fx))
    assert s["beyond_90deg_fraction"] == 0.0 and s["fov_deg"]["horizontal"] == pytest.approx(expect, abs=0.05)


def test_info_file_and_plot(tmp_path):
    cam = camgeo.Mei(width=300, height=200, fx=300, fy=300, cx=149.5, cy=99.5, xi=1.5)
    camgeo.save_camera(cam, tmp_path / "cam.yaml", format="kalibr")
    rc, out, err = run("info", tmp_path / "cam.yaml", "--plot", tmp_path / "valid.png")
    assert rc == 0, err
    assert "mei camera, 300 x 200 px" in out
    img = cv2.imread(str(tmp_path / "valid.png"))
    assert img is not None and img.shape[0] > 50


def test_usage_errors_exit_2_and_runtime_errors_exit_1(tmp_path):
    rc, _, err = run("info")
    assert rc == 2 and "CAMERA" in err
    rc, _, err = run("info", "x.json", "--example", "nyu_pinhole")
    assert rc == 2 and "not both" in err
    rc, _, err = run("info", "--no-such-flag")
    assert rc == 2
    rc, _, err = run("info", tmp_path / "missing.json")
    assert rc == 1 and "missing.json" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "camgeo-camera/1",\n"model": }')
    rc, _, err = run("info", bad, "--format", "camgeo-json")
    assert rc == 1 and "bad.json" in err and "line 2" in err
    rc, _, err = run("info", "--example", "nope")
    assert rc == 1 and "kb_fisheye_200" in err
    rc, _, err = run("convert", "--example", "nyu_pinhole", "--to", "bogus", "-o", tmp_path / "o.json")
    assert rc == 2 and "neither a format" in err


def test_convert_formats_and_models(tmp_path):
    kb = load_example("scannetpp_kb")
    rc, out, err = run("convert", "--example", "scannetpp_kb", "-o", tmp_path / "cameras.txt")
    assert rc == 0, err
    back = camgeo.load_camera(tmp_path / "cameras.txt")
    for k, v in kb.params.items():
        assert back.params[k] == pytest.approx(v, rel=1e-12), k
    rc, out, err = run("convert", tmp_path / "cameras.txt", "--to", "kalibr", "-o", tmp_path / "camchain.yaml")
    assert rc == 0, err
    assert "camera_model: pinhole" in (tmp_path / "camchain.yaml").read_text()
    rc, out, err = run("convert", "--example", "kb_fisheye_200", "--to", "double_sphere", "--max-angle-deg", "100",
                       "--samples", "24", "-o", tmp_path / "ds.json")
    assert rc == 0, err
    assert "fitted double_sphere" in out and "rms" in out and "max" in out
    ds = camgeo.load_camera(tmp_path / "ds.json")
    assert ds.model == "double_sphere" and ds.size == (1024, 1024)
    rc, out, err = run("convert", "--example", "scannetpp_kb", "--to", "pinhole", "--fov-deg", "90", "60",
                       "--samples", "16", "-o", tmp_path / "pin.json")
    assert rc == 0, err
    pin = camgeo.load_camera(tmp_path / "pin.json")
    assert pin.model == "pinhole" and math.degrees(pin.fov().horizontal) == pytest.approx(90, abs=0.2)
    # a short model name (the registry's aliases) is the model it stands for; an unknown one lists them
    rc, out, err = run("convert", "--example", "kb_fisheye_200", "--to", "ds", "--max-angle-deg", "100",
                       "--samples", "24", "-o", tmp_path / "ds_short.json")
    assert rc == 0, err
    assert camgeo.load_camera(tmp_path / "ds_short.json") == ds
    rc, _, err = run("convert", "--example", "kb_fisheye_200", "--to", "dsx", "-o", tmp_path / "x.json")
    assert rc == 2 and "'dsx'" in err and "short names" in err and not (tmp_path / "x.json").exists()
    # a model the target format cannot hold: runtime error naming the output
    rc, _, err = run("convert", tmp_path / "ds.json", "--to", "colmap-text", "-o", tmp_path / "ds.txt")
    assert rc == 1 and "ds.txt" in err


def test_rays_npz_and_npy(tmp_path):
    cam = camgeo.KannalaBrandt(width=40, height=30, fx=10, fy=10, cx=19.5, cy=14.5, k1=0.01)
    camgeo.save_camera(cam, tmp_path / "cam.json")
    rc, out, err = run("rays", tmp_path / "cam.json", "-o", tmp_path / "rays.npz")
    assert rc == 0, err
    data = np.load(tmp_path / "rays.npz")
    rays, valid = data["rays"], data["valid"]
    assert rays.shape == (30, 40, 3) and rays.dtype == np.float32 and valid.dtype == bool
    ref, ref_ok = cam.rays()
    np.testing.assert_array_equal(valid, ref_ok)
    # the float64 rays rounded to float32: one rounding each, so the norm is within U32 of 1
    np.testing.assert_allclose(rays, ref, rtol=U32, atol=0)
    np.testing.assert_allclose(np.linalg.norm(rays[valid].astype(np.float64), axis=-1), 1.0, atol=2 * U32)
    rc, _, err = run("rays", tmp_path / "cam.json", "-o", tmp_path / "r.npy")
    assert rc == 0, err
    assert np.load(tmp_path / "r.npy").shape == (30, 40, 3) and np.load(tmp_path / "r_valid.npy").shape == (30, 40)
    rc, _, err = run("rays", tmp_path / "cam.json", "-o", tmp_path / "r.txt")
    assert rc == 2 and ".npz" in err


def test_warp_identity_folder_and_erp(tmp_path):
    cam = camgeo.Pinhole(width=64, height=48, fx=50, fy=50, cx=31.5, cy=23.5)
    camgeo.save_camera(cam, tmp_path / "cam.json")
    rng = np.random.default_rng(0)
    (tmp_path / "in").mkdir()
    imgs = [(rng.random((48, 64, 3)) * 255).astype(np.uint8) for _ in range(2)]
    for i, im in enumerate(imgs):
        cv2.imwrite(str(tmp_path / "in" / f"f{i}.png"), im)
    # same camera in and out: every output pixel samples its own centre -> the input back
    rc, out, err = run("warp", tmp_path / "in" / "f0.png", "--from", tmp_path / "cam.json", "--to",
                       tmp_path / "cam.json", "-o", tmp_path / "same.png")
    assert rc == 0, err
    np.testing.assert_array_equal(cv2.imread(str(tmp_path / "same.png")), imgs[0])
    # a folder, into DAC ERP patches
    rc, out, err = run("warp", tmp_path / "in", "--from", tmp_path / "cam.json", "--to", "erp", "--erp-height",
                       "200", "--pitch-deg", "10", "--mask", "-o", tmp_path / "out")
    assert rc == 0, err
    patch = camgeo.patch_for_camera(cam, erp_height=200, pitch=math.radians(10))
    for i in range(2):
        o = cv2.imread(str(tmp_path / "out" / f"f{i}.png"))
        assert o.shape[:2] == (patch.height, patch.width)
        m = cv2.imread(str(tmp_path / "out" / f"f{i}_valid.png"), cv2.IMREAD_GRAYSCALE)
        assert 0 < (m > 0).mean() < 1  # a 65 degree camera fills part of its bounding ERP window
    # explicit patch size
    rc, out, err = run("warp", tmp_path / "in" / "f1.png", "--from", tmp_path / "cam.json", "--to", "erp",
                       "--size", "30x40", "-o", tmp_path / "p.png")
    assert rc == 0, err
    assert cv2.imread(str(tmp_path / "p.png")).shape[:2] == (30, 40)
    # wrong image size for the camera: runtime error naming the image
    cv2.imwrite(str(tmp_path / "small.png"), imgs[0][:10])
    rc, _, err = run("warp", tmp_path / "small.png", "--from", tmp_path / "cam.json", "--to", "erp",
                     "-o", tmp_path / "x.png")
    assert rc == 1 and "small.png" in err


@pytest.mark.skipif(shutil.which("camgeo") is None, reason="console script not installed")
def test_console_script():
    p = subprocess.run(["camgeo", "--version"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.startswith("camgeo ")


def test_info_multi_camera_file_and_image_size_option(tmp_path):
    from camgeo.io import save_cameras

    save_cameras({1: load_example("nyu_pinhole"), 2: load_example("scannetpp_kb")}, tmp_path / "cameras.txt")
    rc, out, err = run("info", tmp_path / "cameras.txt", "--json")
    assert rc == 0, err
    docs = json.loads(out)
    assert [d["model"] for d in docs] == ["pinhole", "kannala_brandt"]
    rc, out, err = run("info", tmp_path / "cameras.txt", "--camera", "2", "--json")
    assert rc == 0 and json.loads(out)["width"] == 1752
    # a DAC sample has no size: a runtime error that says how to give it, then --image-size
    sample = tmp_path / "sample.json"
    sample.write_text(json.dumps({"image_filename": "nowhere.jpg", "cam_params": {
        "dataset": "nyu", "fx": 518.9, "fy": 519.5, "cx": 325.6, "cy": 253.7, "camera_model": "PINHOLE"}}))
    rc, _, err = run("info", sample)
    assert rc == 1 and "sample.json" in err and "--image-size" in err
    rc, out, err = run("info", sample, "--image-size", "640x480", "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert (s["width"], s["height"]) == (640, 480) and s["params"]["cx"] == pytest.approx(325.1)
    rc, _, err = run("info", sample, "--image-size", "640by480")
    assert rc == 2 and "WxH" in err
