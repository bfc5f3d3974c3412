"""The ``dac`` command: predict, models, demo, export, pass-through subcommands and exit codes.

A few runs go through a real subprocess (``python -m dac_models.cli``, the same ``main`` as
the ``dac`` console script); the error paths call :func:`dac_models.cli.main` in-process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types

import numpy as np
import pytest

torch = pytest.importorskip("torch")
cv2 = pytest.importorskip("cv2")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models import cli, infer  # noqa: E402
from dac_models.data.io import write_rgb  # noqa: E402
from dac_models.data.render import render_view  # noqa: E402
from dac_models.infer.writers import PREVIEW_MIN_HEIGHT  # noqa: E402
from dac_models.weights import checkpoint  # noqa: E402

CAM = camgeo.Pinhole(width=64, height=48, fx=45, fy=45, cx=31.5, cy=23.5)


def _run(*args, cwd=None):
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "dac_models.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=120)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("dac_cli")
    torch.manual_seed(0)
    weights = infer.save_model(dac_models.create_model("dac_tiny"), root / "w" / "tiny.safetensors")
    camgeo.save_camera(CAM, root / "cam.json")
    imgs = root / "imgs"
    imgs.mkdir()
    for i in range(2):
        write_rgb(imgs / f"view{i}.png", render_view(CAM, seed=10 + i).image)
    return root, weights


def test_predict_writes_every_file(setup):
    root, weights = setup
    out = root / "out"
    r = _run("predict", root / "imgs", "--camera", root / "cam.json", "--weights", weights, "--pitch-deg", "5",
             "-o", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    rays, ok = CAM.rays()
    for stem in ("view0", "view1"):
        png = cv2.imread(str(out / f"{stem}_depth.png"), cv2.IMREAD_UNCHANGED)
        assert png.dtype == np.uint16 and png.shape == (48, 64)
        rng = np.load(out / f"{stem}_range.npy")
        z = np.load(out / f"{stem}_z.npy")
        meta = json.loads((out / f"{stem}_meta.json").read_text())
        assert meta["depth_png"]["units_per_metre"] == 1000.0 and meta["depth_png"]["kind"] == "range"
        assert meta["pitch_deg"] == pytest.approx(5.0)
        valid = np.isfinite(rng)
        assert np.array_equal(valid, png > 0) and valid.sum() == ok.sum()
        # 16-bit millimetres decode to the float range within half a quantisation step
        np.testing.assert_allclose(png[valid] / 1000.0, rng[valid], atol=0.5e-3 + 1e-7)
        np.testing.assert_allclose(z[valid], (rng * rays[..., 2])[valid], rtol=1e-5)
        pts, cols = camgeo.load_ply(out / f"{stem}.ply")
        assert pts.shape == (valid.sum(), 3) and cols is not None
        np.testing.assert_allclose(np.sort(np.linalg.norm(pts, axis=1)), np.sort(rng[valid]), rtol=1e-5)
        prev = cv2.imread(str(out / f"{stem}_preview.png"))
        # input | range | colour bar in metres, padded below to the bar's smallest height
        assert prev.shape[0] == max(48, PREVIEW_MIN_HEIGHT) and prev.shape[1] > 128 and prev.shape[2] == 3
        assert np.array_equal(prev[:48, :64], cv2.imread(str(root / "imgs" / f"{stem}.png")))


def test_predict_png_z_and_scale(setup, tmp_path):
    root, weights = setup
    rc = cli.main(["predict", str(root / "imgs" / "view0.png"), "--camera", str(root / "cam.json"), "--weights",
                   str(weights), "-o", str(tmp_path), "--png-kind", "z", "--png-scale", "5000", "--no-ply"])
    assert rc == 0
    png = cv2.imread(str(tmp_path / "view0_depth.png"), cv2.IMREAD_UNCHANGED)
    z = np.load(tmp_path / "view0_z.npy")
    v = np.isfinite(z)
    np.testing.assert_allclose(png[v] / 5000.0, z[v], atol=0.5 / 5000 + 1e-7)
    assert not (tmp_path / "view0.ply").exists()


def test_predict_runtime_onnx_matches_torch(setup, tmp_path):
    """``--runtime onnx``: the exported graph (kept in --graph-dir, reused by the next run) writes the same files
    as the torch runtime, within the issue's parity limits (median relative range difference <= 1e-3, 99th
    percentile <= 1e-2, equal masks); the runtime is recorded in meta.json."""
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    root, weights = setup
    img = root / "imgs" / "view0.png"
    common = [str(img), "--camera", str(root / "cam.json"), "--weights", str(weights), "--pitch-deg", "5", "--no-ply",
              "--no-preview", "--no-progress"]
    assert cli.main(["predict", *common, "-o", str(tmp_path / "torch")]) == 0
    graphs = tmp_path / "graphs"
    assert cli.main(["predict", *common, "--runtime", "onnx", "--graph-dir", str(graphs), "-o", str(tmp_path / "a")]) == 0
    files = sorted(graphs.glob("*.onnx"))
    assert len(files) == 1
    stamp = files[0].stat().st_mtime_ns
    assert cli.main(["predict", *common, "--runtime", "onnx", "--graph-dir", str(graphs), "-o", str(tmp_path / "b")]) == 0
    assert sorted(graphs.glob("*.onnx")) == files and files[0].stat().st_mtime_ns == stamp  # reused, not re-exported
    ref = np.load(tmp_path / "torch" / "view0_range.npy")
    for run in ("a", "b"):
        got = np.load(tmp_path / run / "view0_range.npy")
        assert np.array_equal(np.isfinite(got), np.isfinite(ref))
        ok = np.isfinite(ref)
        rel = np.abs(got[ok] - ref[ok]) / ref[ok]
        assert np.median(rel) <= 1e-3 and np.percentile(rel, 99) <= 1e-2, (np.median(rel), np.percentile(rel, 99))
        assert json.loads((tmp_path / run / "view0_meta.json").read_text())["runtime"] == "onnx"
    assert json.loads((tmp_path / "torch" / "view0_meta.json").read_text())["runtime"] == "torch"


def test_models_lists_the_registry():
    r = _run("models", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert {"tiny_cnn", "resnet101"} <= {b["name"] for b in doc["backbones"]}
    assert {"idisc", "idisc_erp"} <= {h["name"] for h in doc["heads"]}
    models = {m["name"]: m for m in doc["models"]}
    assert models["dac_tiny"]["erp_height"] == dac_models.get_model_config("dac_tiny").erp_height
    shipped = next(p for p in doc["pretrained"] if p["name"] == infer.DEFAULT_MODEL_NAME)
    assert shipped["available"] == (infer.default_weights_path().is_file() and infer.default_config_path().is_file())
    outdoor = next(p for p in doc["pretrained"] if p["name"] == "dac_outdoor_synthetic")
    assert outdoor["spec"] == "outdoor" and outdoor["available"] and outdoor["source"] == "shipped"
    text = _run("models")
    assert text.returncode == 0 and "dac_tiny" in text.stdout and "Pretrained" in text.stdout


def test_demo_random_init(tmp_path):
    r = _run("demo", "--random-init", "--size", "small", "-o", tmp_path / "demo", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    assert "UNTRAINED" in r.stdout and "UNTRAINED" in r.stderr
    assert (tmp_path / "demo" / "demo.png").stat().st_size > 10_000
    doc = json.loads((tmp_path / "demo" / "metrics.json").read_text())
    assert doc["untrained"] is True and len(doc["cameras"]) == 3
    models = {c["camera"]["model"] for c in doc["cameras"].values()}
    assert models == {"pinhole", "kannala_brandt", "equirectangular"}
    for c in doc["cameras"].values():
        assert np.isfinite(c["metrics"]["abs_rel"]) and 0 <= c["metrics"]["d1"] <= 1
        assert c["evaluated_pixels"] > 0
        assert c["metrics"]["abs_rel"] > 0  # an untrained model is not exact: the metric is measured


def test_demo_with_weights_in_process(setup, tmp_path, capsys):
    _, weights = setup
    assert cli.main(["demo", "--weights", str(weights), "--size", "small", "-o", str(tmp_path), "--device", "cpu"]) == 0
    out = capsys.readouterr().out
    assert "UNTRAINED" not in out and "fisheye KB 200 deg" in out
    assert json.loads((tmp_path / "metrics.json").read_text())["weights"] == str(weights)


def test_demo_outdoor_uses_the_outdoor_model_and_street_cameras(tmp_path, capsys):
    assert cli.main(["demo", "--outdoor", "--size", "small", "-o", str(tmp_path), "--device", "cpu"]) == 0
    out = capsys.readouterr().out
    assert "dac_outdoor_synthetic (shipped outdoor model)" in out and "fisheye Mei KITTI-360" in out
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["kind"] == "outdoor" and doc["weights"] == "outdoor" and doc["model"] == "dac_outdoor_synthetic"
    assert {c["camera"]["model"] for c in doc["cameras"].values()} == {"pinhole", "mei", "equirectangular"}
    for c in doc["cameras"].values():  # street poses: pitch within the outdoor range
        assert abs(c["pitch_deg"]) <= 10.0 and c["evaluated_pixels"] > 0


def test_demo_outdoor_keeps_weights_given(setup, tmp_path):
    _, weights = setup
    assert cli.main(["demo", "--outdoor", "--weights", str(weights), "--size", "small", "-o", str(tmp_path),
                     "--device", "cpu"]) == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["kind"] == "outdoor" and doc["weights"] == str(weights)


def test_demo_without_default_weights_says_how_to_train(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(checkpoint, "WEIGHTS_DIR", tmp_path / "no_weights")
    assert cli.main(["demo", "--size", "small", "-o", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "dac train --config" in err and f"{infer.DEFAULT_MODEL_NAME}.safetensors" in err
    assert not (tmp_path / "o" / "demo.png").exists()


def test_export_then_predict_with_default(setup, monkeypatch, tmp_path):
    root, weights = setup
    monkeypatch.setattr(checkpoint, "WEIGHTS_DIR", tmp_path / "weights")
    assert cli.main(["export", str(weights)]) == 0
    assert infer.default_weights_path().is_file() and infer.default_config_path().is_file()
    assert cli.main(["predict", str(root / "imgs" / "view1.png"), "--camera", str(root / "cam.json"),
                     "-o", str(tmp_path / "p")]) == 0
    assert (tmp_path / "p" / "view1_range.npy").is_file()


def test_error_exit_codes(setup, tmp_path, capsys):
    root, weights = setup
    base = ["--camera", str(root / "cam.json"), "--weights", str(weights), "-o", str(tmp_path / "e")]
    # image of another size than the camera
    write_rgb(tmp_path / "small.png", np.zeros((40, 50, 3), np.uint8))
    assert cli.main(["predict", str(tmp_path / "small.png"), *base]) == 1
    assert "50x40" in capsys.readouterr().err
    # unreadable image file
    (tmp_path / "junk.png").write_bytes(b"\x89PNG garbage")
    assert cli.main(["predict", str(tmp_path / "junk.png"), *base]) == 1
    assert "junk.png" in capsys.readouterr().err
    # missing image / camera / weights
    assert cli.main(["predict", str(tmp_path / "nope.png"), *base]) == 1
    assert "nope.png" in capsys.readouterr().err
    assert cli.main(["predict", str(tmp_path / "small.png"), "--camera", str(tmp_path / "cam.nope"),
                     "-o", str(tmp_path)]) == 1
    assert "cam.nope" in capsys.readouterr().err
    assert cli.main(["predict", str(root / "imgs"), "--camera", str(root / "cam.json"), "--weights",
                     str(tmp_path / "w.safetensors"), "-o", str(tmp_path)]) == 1
    assert "w.safetensors" in capsys.readouterr().err
    # impossible field of view
    camgeo.save_camera(camgeo.Pinhole(width=64, height=48, fx=1e5, fy=1e5, cx=31.5, cy=23.5), tmp_path / "tele.json")
    assert cli.main(["predict", str(root / "imgs"), "--camera", str(tmp_path / "tele.json"), "--weights",
                     str(weights), "-o", str(tmp_path)]) == 1
    assert "too narrow" in capsys.readouterr().err
    # usage errors exit with 2
    with pytest.raises(SystemExit) as e:
        cli.main(["predict", str(root / "imgs")])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        cli.main(["frobnicate"])
    assert e.value.code == 2


def test_subprocess_error_exit(setup, tmp_path):
    root, weights = setup
    r = _run("predict", tmp_path / "missing.png", "--camera", root / "cam.json", "--weights", weights, "-o", tmp_path)
    assert r.returncode == 1 and "missing.png" in r.stderr


def test_eval_and_train_dispatch(monkeypatch, capsys):
    seen = {}
    fake = types.ModuleType("fake_eval")
    fake.main = lambda argv: seen.setdefault("argv", argv) and 0
    monkeypatch.setitem(sys.modules, "fake_eval", fake)
    monkeypatch.setitem(cli._PASSTHROUGH, "eval", "fake_eval")
    assert cli.main(["eval", "--dataset", "nyu=/data", "--help-me"]) == 0
    assert seen["argv"] == ["--dataset", "nyu=/data", "--help-me"]
    monkeypatch.setitem(cli._PASSTHROUGH, "train", "dac_models.no_such_trainer_module")
    assert cli.main(["train", "--config", "x"]) == 1
    assert "not available" in capsys.readouterr().err


def test_train_passthrough_reaches_the_trainer(capsys):
    assert cli.main(["train", "--config", "tiny_cpu", "--print-config"]) == 0
    assert "tiny_cpu" in capsys.readouterr().out


def test_output_names_never_collide(tmp_path):
    """Two images of one stem and a third whose stem is the first's suffixed name: three distinct outputs
    (the CLI used to write 'a', 'a_1', 'a_1', so one prediction overwrote another)."""
    import cv2

    from dac_models.infer.writers import unique_names

    assert unique_names(["a", "a", "a_1"]) == ["a", "a_2", "a_1"]
    for sub, name in (("x", "a.png"), ("y", "a.png"), ("z", "a_1.png")):
        (tmp_path / sub).mkdir()
        cv2.imwrite(str(tmp_path / sub / name), np.full((24, 32, 3), 80, np.uint8))
    cam = tmp_path / "cam.json"
    camgeo.save_camera(camgeo.Pinhole(width=32, height=24, fx=30.0, fy=30.0, cx=15.5, cy=11.5), cam)
    out = tmp_path / "out"
    assert cli.main(["predict", str(tmp_path / "x" / "a.png"), str(tmp_path / "y" / "a.png"), str(tmp_path / "z" / "a_1.png"),
                     "--camera", str(cam), "--random-init", "-o", str(out), "--no-ply", "--no-progress",
                     "--device", "cpu"]) == 0
    metas = sorted(p.name for p in out.glob("*_meta.json"))
    assert metas == ["a_1_meta.json", "a_2_meta.json", "a_meta.json"]
    assert len({json.loads((out / m).read_text())["image"] for m in metas}) == 3
