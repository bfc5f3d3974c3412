"""``dac demo --image IMG --camera CAM [--depth GT]``: the demo on the user's own image and camera file."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("cv2")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models import cli, infer  # noqa: E402
from dac_models.data.io import write_png16, write_rgb  # noqa: E402
from dac_models.data.render import render_view  # noqa: E402
from dac_models.metrics import compute_metrics  # noqa: E402

CAM = camgeo.KannalaBrandt(width=64, height=64, fx=20, fy=20, cx=31.5, cy=31.5, k1=0.0, k2=0.0, k3=0.0, k4=0.0)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A rendered fisheye view standing in for the user's photo, its camera file and its depth in three encodings."""
    root = tmp_path_factory.mktemp("demo_image")
    torch.manual_seed(0)
    weights = infer.save_model(dac_models.create_model("dac_tiny"), root / "tiny.safetensors")
    view = render_view(CAM, seed=3, max_pitch=0.0, max_roll=0.0)
    write_rgb(root / "photo.png", view.image)
    camgeo.save_camera(CAM, root / "cam.json")
    rng = np.where(view.valid, view.depth, 0).astype(np.float32)
    z, zv = camgeo.range_to_z(rng, CAM)
    np.save(root / "range.npy", rng)
    np.save(root / "z.npy", np.where(zv, z, 0).astype(np.float32))
    write_png16(root / "range_mm.png", np.clip(np.rint(rng * 1000), 0, 65535).astype(np.uint16))
    return root, weights, view


def _demo(root, weights, out, *extra):
    return cli.main(["demo", "--weights", str(weights), "--image", str(root / "photo.png"), "--camera",
                     str(root / "cam.json"), "-o", str(out), "--device", "cpu", *map(str, extra)])


def test_own_image_without_and_with_ground_truth(scene, tmp_path, capsys):
    root, weights, view = scene
    assert _demo(root, weights, tmp_path / "a") == 0
    doc = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert doc["metrics"] is None and doc["camera"]["model"] == "kannala_brandt" and (tmp_path / "a" / "demo.png").is_file()
    pred_range = np.load(tmp_path / "a" / "photo_range.npy")
    # the demo's prediction is the predictor's, and its metrics are compute_metrics of it on the masked ground truth
    dac = dac_models.DepthAnyCamera(str(weights), device="cpu")
    pred = dac.predict(view.image, CAM)
    np.testing.assert_allclose(np.nan_to_num(pred_range), np.where(pred.valid, pred.range, 0), rtol=1e-6, atol=1e-6)
    assert _demo(root, weights, tmp_path / "b", "--depth", root / "range.npy", "--depth-kind", "range") == 0
    got = json.loads((tmp_path / "b" / "metrics.json").read_text())
    cap = dac.config.depth_range[1]
    mask = view.valid & pred.valid & (view.depth > 0.01) & (view.depth < cap)
    want = compute_metrics(pred.range, view.depth, mask, max_depth=cap)
    assert got["evaluated_pixels"] == int(mask.sum()) > 100
    for k in ("d1", "abs_rel", "rmse", "silog"):
        assert got["metrics"][k] == pytest.approx(want[k], rel=1e-5, abs=1e-7), k
    assert "abs_rel" in capsys.readouterr().out
    # z-depth ground truth is converted with the camera's rays (this fisheye sees past 90 degrees: those pixels
    # have no z and drop out); a millimetre PNG of range gives the same numbers to its quantisation
    assert _demo(root, weights, tmp_path / "c", "--depth", root / "z.npy", "--depth-kind", "z") == 0
    zdoc = json.loads((tmp_path / "c" / "metrics.json").read_text())
    zmask = mask & (camgeo.range_to_z(view.depth, CAM)[1])
    assert zdoc["evaluated_pixels"] == int(zmask.sum()) < got["evaluated_pixels"]
    assert zdoc["metrics"]["abs_rel"] == pytest.approx(compute_metrics(pred.range, view.depth, zmask,
                                                                        max_depth=cap)["abs_rel"], rel=1e-4)
    assert _demo(root, weights, tmp_path / "d", "--depth", root / "range_mm.png", "--depth-kind", "range",
                 "--depth-scale", 1000) == 0
    png = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert png["metrics"]["abs_rel"] == pytest.approx(want["abs_rel"], abs=2e-3)
    assert png["ground_truth"] == {"file": str(root / "range_mm.png"), "kind": "range", "scale": 1000.0}


def test_own_image_errors_are_one_line(scene, tmp_path, capsys):
    root, weights, _ = scene
    assert cli.main(["demo", "--weights", str(weights), "--image", str(root / "photo.png")]) == 1
    assert "--image and --camera go together" in capsys.readouterr().err
    assert cli.main(["demo", "--weights", str(weights), "--depth", str(root / "z.npy")]) == 1
    assert "--depth needs --image" in capsys.readouterr().err
    np.save(tmp_path / "small.npy", np.ones((4, 4), np.float32))
    assert _demo(root, weights, tmp_path / "e", "--depth", tmp_path / "small.npy") == 1
    err = capsys.readouterr().err
    assert "is 4x4 but the camera is 64x64" in err and "\n" not in err.strip()
    assert _demo(root, weights, tmp_path / "f", "--depth", root / "range_mm.png", "--depth-scale", 1e7,
                 "--depth-kind", "range") == 1  # all below 1 cm
    assert "wrong --depth-scale" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:  # a usage error, its limit said in degrees (issue 28)
        _demo(root, weights, tmp_path / "g", "--pitch-deg", 95)
    assert info.value.code == 2 and "--pitch-deg must lie in [-90, 90] degrees, got 95" in capsys.readouterr().err
