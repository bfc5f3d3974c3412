"""ONNX export: the fixed-camera graph against DepthAnyCamera.predict, its metadata, the runtime without
torch, bad input, the size refusal, and every registered backbone / head through the exporter.

The reference is the predictor with ``sampler="torch"`` and ``precision="fp32"``: the graph holds that
path's grids (the CPU default, ``sampler="cv2"``, quantises bilinear weights to 1/32 px; the benchmark
measures the graph against it too).  Parity targets (issue 26): median relative range difference
<= 1e-3, 99th percentile <= 1e-2, valid masks equal on >= 99.9 % of pixels; measured ~1e-7 / ~5e-7 / 100 %.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
import dac_models.export.onnx_export as onnx_export  # noqa: E402
from dac_models.config import DACConfig  # noqa: E402
from dac_models.export import OnnxPredictor, read_metadata  # noqa: E402
from dac_models.infer import DepthAnyCamera  # noqa: E402
from dac_models.registry import get_registry  # noqa: E402
from dac_models.weights.checkpoint import save_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = Path(camgeo.__file__).resolve().parent / "examples"
PINHOLE = camgeo.Pinhole(width=64, height=48, fx=40, fy=40, cx=31.5, cy=23.5)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _image(hw=(48, 64), seed=0):
    """A smooth image with texture (uint8 RGB): what the networks see is not constant."""
    h, w = hw
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    rng = np.random.default_rng(seed)
    base = np.stack([x / w, y / h, 0.5 + 0.5 * np.sin(x / 3.0) * np.cos(y / 4.0)], axis=-1)
    return np.clip((base * 0.8 + 0.2 * rng.random((h, w, 3))) * 255, 0, 255).astype(np.uint8)


def _parity(onnx_pred, ref):
    v = ref.valid
    rel = np.abs(onnx_pred.range[v] - ref.range[v]) / ref.range[v]
    return float(np.median(rel)), float(np.percentile(rel, 99)), float((onnx_pred.valid == v).mean())


def _assert_parity(onnx_pred, ref):
    med, p99, eq = _parity(onnx_pred, ref)
    assert ref.valid.any()
    assert med <= 1e-3 and p99 <= 1e-2 and eq >= 0.999, (med, p99, eq)
    assert np.all(onnx_pred.range[~onnx_pred.valid] == 0)
    np.testing.assert_array_equal(onnx_pred.z_valid, ref.z_valid)
    np.testing.assert_allclose(onnx_pred.z, ref.z, rtol=1e-2, atol=1e-5)


@pytest.fixture(scope="module")
def default_dac():
    return DepthAnyCamera("default", device="cpu", precision="fp32", sampler="torch")


@pytest.fixture(scope="module")
def default_onnx(default_dac, tmp_path_factory):
    return dac_models.export_onnx(default_dac, PINHOLE, tmp_path_factory.mktemp("onnx") / "pinhole.onnx")


def test_default_model_parity_and_metadata(default_dac, default_onnx):
    img = _image()
    _assert_parity(OnnxPredictor(default_onnx).predict(img), default_dac.predict(img, PINHOLE))
    meta = read_metadata(default_onnx)
    plan = default_dac.plan(PINHOLE)
    assert meta["kind"] == "fixed_camera"
    assert camgeo.camera_from_dict(meta["camera"]) == PINHOLE
    assert meta["patch"] == plan.patch.to_dict()
    assert meta["resolution"]["scale"] == pytest.approx(plan.scale)
    assert meta["resolution"]["patch_hw"] == [plan.patch.height, plan.patch.width]
    assert meta["version"] == dac_models.__version__
    weights = default_dac.load_info.weights
    assert meta["weights"]["sha256"] == hashlib.sha256(Path(weights).read_bytes()).hexdigest()
    assert meta["weights"]["hashed"] == "file"
    assert meta["normalisation"]["mean"] == pytest.approx(list(default_dac.config.image_mean))
    assert set(meta["outputs"]) == {"range", "z", "valid", "z_valid", "erp_range", "erp_support"}
    assert meta["config"] == default_dac.config.to_dict() and meta["min_patch"] == default_dac.min_patch


def test_runs_without_torch_in_a_fresh_process(default_dac, default_onnx, tmp_path):
    img = _image(seed=3)
    np.save(tmp_path / "img.npy", img)
    script = textwrap.dedent(f"""
        import sys
        sys.modules["torch"] = None  # any import of torch fails
        import numpy as np
        from dac_models.export.runtime import OnnxPredictor
        pred = OnnxPredictor({str(default_onnx)!r}).predict(np.load({str(tmp_path / "img.npy")!r}))
        np.savez({str(tmp_path / "out.npz")!r}, range=pred.range, valid=pred.valid)
        try:
            import torch  # noqa: F401
        except ImportError:
            print("no torch")
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "no torch"
    out = np.load(tmp_path / "out.npz")
    ref = default_dac.predict(img, PINHOLE)
    _, _, eq = _parity(type("P", (), {"range": out["range"], "valid": out["valid"]}), ref)
    assert eq >= 0.999
    v = ref.valid
    assert np.median(np.abs(out["range"][v] - ref.range[v]) / ref.range[v]) <= 1e-3


def test_bad_runtime_input_is_named(default_onnx):
    dac = OnnxPredictor(default_onnx)
    with pytest.raises(TypeError, match="dtype must be uint8.*float32"):
        dac.predict(_image().astype(np.float32) / 255)
    with pytest.raises(ValueError, match=r"shape \(48, 63, 3\).*\(48, 64, 3\)"):
        dac.predict(_image((48, 63)))
    with pytest.raises(ValueError, match="shape"):
        dac.predict(_image()[..., :2])
    with pytest.raises(TypeError, match="NumPy"):
        dac.predict(_image().tolist())
    with pytest.raises(FileNotFoundError, match="path"):
        OnnxPredictor(default_onnx.parent / "missing.onnx")


def test_huge_camera_refused_before_any_plan(monkeypatch, tmp_path):
    def boom(*a, **k):
        raise AssertionError("a predictor / plan was built")

    monkeypatch.setattr(onnx_export, "_predictor", boom)
    cam = camgeo.Pinhole(width=16000, height=12000, fx=8000, fy=8000, cx=7999.5, cy=5999.5)
    with pytest.raises(ValueError, match=r"16000x12000.*GiB.*2.00 GiB") as err:
        dac_models.export_onnx("default", cam, tmp_path / "x.onnx")
    assert "sampling=" not in str(err.value)  # the default is already the smaller graph
    with pytest.raises(ValueError, match=r"16000x12000.*sampling='grid_sample' \(17 instead of 41"):
        dac_models.export_onnx("default", cam, tmp_path / "x.onnx", sampling="gather")
    assert not (tmp_path / "x.onnx").exists()


def test_maps_plus_weights_limit_and_bad_arguments(tmp_path):
    torch.manual_seed(0)
    net = dac_models.create_model("dac_tiny").eval()
    weights = sum(p.numel() * p.element_size() for p in net.state_dict().values())
    with pytest.raises(ValueError, match="sampling maps and the weights"):
        dac_models.export_onnx(net, PINHOLE, tmp_path / "x.onnx", max_bytes=weights)
    with pytest.raises(ValueError, match="opset 15: sampling='grid_sample' needs opset >= 16.*'gather'"):
        dac_models.export_onnx(net, PINHOLE, tmp_path / "x.onnx", opset=15)
    with pytest.raises(ValueError, match="opset must be an integer >= 11"):
        dac_models.export_onnx(net, PINHOLE, tmp_path / "x.onnx", opset=10, sampling="gather")
    with pytest.raises(ValueError, match="exporter"):
        dac_models.export_onnx(net, PINHOLE, tmp_path / "x.onnx", exporter="tf")
    with pytest.raises(ValueError, match="sampling"):
        dac_models.export_onnx(net, PINHOLE, tmp_path / "x.onnx", sampling="bicubic")
    assert not (tmp_path / "x.onnx").exists()


def test_bilinear_taps_are_grid_sample():
    """The precomputed taps give grid_sample's values (zeros padding, align_corners=False): inside, across
    the border half-pixel, far outside (the plans' invalid entries) and exactly on the last pixel."""
    from dac_models.export.graph import _sample_taps, bilinear_taps

    g = torch.Generator().manual_seed(0)
    for H, W, h, w in ((7, 9, 5, 6), (40, 61, 33, 21)):
        x = torch.rand((1, 3, H, W), generator=g)
        grid = torch.rand((1, h, w, 2), generator=g) * 2.4 - 1.2
        grid[0, 0, 0] = torch.tensor([1e6, -1e6])
        grid[0, 1, 1] = torch.tensor([1 - 1 / W, 1 - 1 / H])  # the centre of the last pixel
        grid[0, 2, 2] = torch.tensor([-1 - 0.5 / W, 0.0])      # a quarter pixel outside the left edge
        ref = torch.nn.functional.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        index, weight = bilinear_taps(grid, (H, W))
        assert index.dtype == torch.int32 and index.shape == (4 * h * w,) and weight.shape == (4, h * w)
        assert int(index.min()) >= 0 and int(index.max()) < H * W
        out = _sample_taps(x, index.long(), weight, (h, w))
        torch.testing.assert_close(out, ref, rtol=0, atol=2e-6)
        assert float(out[0, :, 0, 0].abs().max()) == 0.0
        torch.testing.assert_close(out[0, :, 1, 1], x[0, :, -1, -1], rtol=0, atol=1e-6)


class _SignedDepth(torch.nn.Module):
    """A stub network whose depth is negative left of the patch centre: the graph must drop those
    pixels exactly as the predictor does (support shrinks, back-mapping weights change)."""

    def __init__(self):
        super().__init__()
        self.config = DACConfig(backbone="tiny_cnn", head="idisc_erp", erp_height=140, patch_size=(50, 70))
        self.w = torch.nn.Parameter(torch.tensor(1.0))

    def forward(self, image, lonlat, mask=None):
        lon, lat = lonlat[:, :1], lonlat[:, 1:]
        return {"depth": self.w * (3.0 * lon + 0.5 + 0.1 * lat) + 0.01 * image.mean(1, keepdim=True)}


@pytest.mark.parametrize("resample, sampling", [("bilinear", "grid_sample"), ("nearest", "grid_sample"),
                                                ("bilinear", "gather")])
def test_non_positive_depths_and_resampling_match_the_predictor(resample, sampling, tmp_path):
    kb = camgeo.load_camera(EXAMPLES / "kb_fisheye_200.json")
    cam = kb.scaled(64 / kb.width)
    dac = DepthAnyCamera(_SignedDepth(), device="cpu", precision="fp32", sampler="torch", resample=resample)
    path = dac_models.export_onnx(dac, cam, tmp_path / "kb.onnx", pitch=0.3, roll=-0.1, sampling=sampling)
    assert read_metadata(path)["sampling"] == sampling
    img = _image((cam.height, cam.width))
    with pytest.warns(RuntimeWarning, match="non-positive"):
        ref = dac.predict(img, cam, pitch=0.3, roll=-0.1)
    assert 0.2 < ref.valid.mean() < 0.8
    _assert_parity(OnnxPredictor(path).predict(img), ref)
    assert read_metadata(path)["view"]["pitch"] == pytest.approx(0.3)


def test_gather_graph_has_no_grid_sample_and_exports_at_opset_11(tmp_path):
    """sampling='gather': the same predictor without the GridSample op (runtimes and compilers without it)."""
    import onnx

    torch.manual_seed(0)
    dac = DepthAnyCamera(dac_models.create_model("dac_tiny").eval(), device="cpu", precision="fp32", sampler="torch")
    path = dac_models.export_onnx(dac, PINHOLE, tmp_path / "g11.onnx", opset=11, sampling="gather")
    proto = onnx.load(str(path))
    assert max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")) == 11
    ops = {n.op_type for n in proto.graph.node}
    assert "GridSample" not in ops and "Gather" in ops
    meta = read_metadata(path)
    assert meta["sampling"] == "gather" and meta["opset"] == 11
    img = _image(seed=2)
    _assert_parity(OnnxPredictor(path).predict(img), dac.predict(img, PINHOLE))
    default = dac_models.export_onnx(dac, PINHOLE, tmp_path / "g.onnx")
    assert read_metadata(default)["sampling"] == "grid_sample"
    assert "GridSample" in {n.op_type for n in onnx.load(str(default)).graph.node}


def test_network_only_graph(tmp_path):
    torch.manual_seed(0)
    net = dac_models.create_model("dac_tiny").eval()
    dac = DepthAnyCamera(net, device="cpu", precision="fp32", sampler="torch")
    path = dac_models.export_onnx(dac, PINHOLE, tmp_path / "net.onnx", network_only=True)
    plan = dac.plan(PINHOLE)
    h, w = plan.patch.height, plan.patch.width
    meta = read_metadata(path)
    assert meta["kind"] == "network" and meta["inputs"]["image"][1] == [1, 3, h, w]
    x = torch.randn(1, 3, h, w)
    feeds = {"image": x.numpy(), "lonlat": plan.lonlat[None].numpy(), "mask": plan.erp_valid_t[None, None].numpy()}
    rt = OnnxPredictor(path)
    out = rt.run(feeds)["depth"]
    with torch.no_grad():
        ref = net(x, plan.lonlat[None], mask=plan.erp_valid_t[None, None])["depth"].numpy()
    np.testing.assert_allclose(out, ref, rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError, match="network alone"):
        rt.predict(_image())
    with pytest.raises(ValueError, match="lonlat"):
        rt.run({"image": feeds["image"]})


def _tiny_model(backbone, head, **head_extra):
    torch.manual_seed(0)
    reg = get_registry()
    bb = dac_models.create_backbone(backbone, **reg.get("backbone", backbone).tiny_kwargs)
    entry = reg.get("head", head)
    kw = {**entry.tiny_kwargs, **head_extra}
    cfg = DACConfig(backbone=backbone, head=head, head_kwargs=kw, erp_height=140)
    hd = entry.obj(list(bb.feature_info.channels), list(bb.feature_info.strides), **kw)
    return dac_models.DACModel(cfg, pixel_encoder=bb, head=hd).eval()


# At their tiny test sizes resnet50 is resnet101's architecture, the timm Swins are one, and so are the two
# DINOv2 ViTs: one of each runs here (all of them with DAC_TEST_EXPORT_ALL=1; measured: all export).  The
# MSDeformAttn pixel decoder is one module under both iDisc heads: it runs under the DAC head (idisc_erp)
# here, the planar idisc head with its FPN decoder (11 s saved; both with DAC_TEST_EXPORT_ALL=1).
_ALL = os.environ.get("DAC_TEST_EXPORT_ALL") == "1"
_SAME_TINY = {"resnet50", "swin_base_patch4_window7_224", "swin_large_patch4_window7_224", "vit_base_patch14_dinov2"}
_BACKBONES = [b for b in dac_models.list_backbones() if b not in _SAME_TINY or _ALL]
_CASES = ([(b, "idisc_erp", {}) for b in _BACKBONES]
          + [("tiny_cnn", h, {}) for h in dac_models.list_heads() if h != "idisc_erp"]
          + [("tiny_cnn", h, {"pixel_decoder": "defattn"}) for h in (("idisc", "idisc_erp") if _ALL else ("idisc_erp",))])


@pytest.mark.slow
@pytest.mark.parametrize("backbone,head,extra", _CASES,
                         ids=[f"{b}-{h}{'-defattn' if x else ''}" for b, h, x in _CASES])
def test_every_registered_network_exports(backbone, head, extra, tmp_path):
    """Seeded tiny configurations of every backbone and head (MSDeformAttn included), the whole graph;
    the DINOv2 ViTs need the dynamo exporter (``auto`` falls back to it)."""
    model = _tiny_model(backbone, head, **extra)
    dac = DepthAnyCamera(model, device="cpu", precision="fp32", sampler="torch")
    path = dac_models.export_onnx(dac, PINHOLE, tmp_path / "m.onnx")
    img = _image(seed=1)
    _assert_parity(OnnxPredictor(path).predict(img), dac.predict(img, PINHOLE))
    used = read_metadata(path)["exporter"]
    assert used == ("dynamo" if "dinov2" in backbone else "torchscript")


def test_cli_export_onnx(tmp_path, capsys):
    from dac_models import cli

    cam = tmp_path / "cam.json"
    camgeo.save_camera(PINHOLE, cam)
    out = tmp_path / "g" / "cam.onnx"
    torch.manual_seed(0)  # a tiny checkpoint: the default model's export is test_default_model_parity_and_metadata's
    weights = save_model(dac_models.create_model("dac_tiny"), tmp_path / "tiny.safetensors")
    assert cli.main(["export", "--format", "onnx", "--weights", str(weights), "--camera", str(cam), "-o", str(out),
                     "--opset", "17", "--pitch-deg", "10"]) == 0
    assert "sampling grid_sample" in capsys.readouterr().out
    assert cli.main(["export", "--format", "onnx", "--weights", str(weights), "--camera", str(cam),
                     "-o", str(tmp_path / "g13.onnx"), "--opset", "13", "--sampling", "gather"]) == 0
    assert "opset 13, sampling gather" in capsys.readouterr().out
    assert read_metadata(tmp_path / "g13.onnx")["sampling"] == "gather"
    assert cli.main(["export", "--format", "onnx", "--weights", str(weights), "--camera", str(cam),
                     "-o", str(tmp_path / "g13.onnx"), "--opset", "13"]) == 2  # GridSample needs 16
    assert "--opset 13 needs --sampling gather" in capsys.readouterr().err
    meta = read_metadata(out)
    assert meta["weights"]["hashed"] == "file"
    assert meta["weights"]["sha256"] == hashlib.sha256(weights.read_bytes()).hexdigest()
    assert meta["opset"] == 17 and meta["view"]["pitch"] == pytest.approx(np.radians(10))
    assert camgeo.camera_from_dict(meta["camera"]) == PINHOLE
    assert OnnxPredictor(out).predict(_image()).range.shape == (48, 64)
    assert cli.main(["export", "--format", "onnx", "-o", str(out)]) == 2  # no --camera
    assert "--camera" in capsys.readouterr().err
    assert cli.main(["export", "--format", "onnx", "--camera", str(cam), "-o", str(tmp_path / "x.pt")]) == 2
    assert "OUT.onnx" in capsys.readouterr().err
    assert cli.main(["export", "--camera", str(cam), "-o", str(tmp_path / "w.safetensors")]) == 2  # no CHECKPOINT
    assert "CHECKPOINT" in capsys.readouterr().err
