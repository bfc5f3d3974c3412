"""``DepthAnyCamera(runtime="onnx" / "openvino")``: the exported fixed-camera graph behind the predictor's own API.

Reference: the same network through ``runtime="torch"`` with ``sampler="torch"`` and fp32 (what the graph
holds).  One tiny network and one exported graph per (camera, view) are shared by the module: the
OpenVINO predictor reuses the onnxruntime predictor's ``graph_dir`` (no second export), prebuilt-file
tests read that folder.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

from test_export import _image  # noqa: E402  (the textured test image of the export tests)

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models.config import DACConfig  # noqa: E402
from dac_models.export import OpenVinoPredictor  # noqa: E402
from dac_models.infer import DepthAnyCamera  # noqa: E402

PINHOLE = camgeo.Pinhole(width=64, height=48, fx=40, fy=40, cx=31.5, cy=23.5)
WIDE = camgeo.KannalaBrandt(width=56, height=40, fx=18, fy=18, cx=27.5, cy=19.5, k1=0.02, k2=0.0, k3=0.0, k4=0.0)
PITCH = 0.2

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _assert_same_prediction(got, ref):
    """The runtime's DepthPrediction against the torch one: every field."""
    v = ref.valid
    assert v.mean() > 0.5
    rel = np.abs(got.range[v] - ref.range[v]) / ref.range[v]
    # the targets of issue 26; the tiny net's odd feature sizes give ~2e-4 (ONNX Resize vs torch), the
    # default model ~1e-7 (tests/test_export.py)
    assert np.median(rel) <= 1e-3 and np.percentile(rel, 99) <= 1e-2, (np.median(rel), np.percentile(rel, 99))
    assert (got.valid == v).mean() >= 0.999
    assert np.all(got.range[~got.valid] == 0)
    np.testing.assert_array_equal(got.z_valid, ref.z_valid)
    np.testing.assert_allclose(got.z, ref.z, rtol=1e-2, atol=1e-5)
    np.testing.assert_array_equal(got.erp_valid, ref.erp_valid)
    np.testing.assert_array_equal(got.erp_support, ref.erp_support)
    np.testing.assert_allclose(got.erp_range, ref.erp_range, rtol=2e-3, atol=1e-5)
    assert got.erp_range.dtype == np.float32 and got.range.dtype == np.float32 and got.valid.dtype == bool
    np.testing.assert_array_equal(got.rays, ref.rays)
    np.testing.assert_allclose(got.points, ref.points, rtol=1e-2, atol=1e-5)
    assert got.patch == ref.patch and got.camera == ref.camera and got.resample == ref.resample
    assert (got.pitch, got.roll, got.scale_factor, got.canonical_hw) == (ref.pitch, ref.roll, ref.scale_factor,
                                                                         ref.canonical_hw)


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return dac_models.create_model("dac_tiny").eval()


@pytest.fixture(scope="module")
def ref(net):
    return DepthAnyCamera(net, device="cpu", precision="fp32", sampler="torch")


@pytest.fixture(scope="module")
def graph_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("graphs")


@pytest.fixture(scope="module")
def onnx_dac(net, graph_dir):
    dac = DepthAnyCamera(net, runtime="onnx", graph_dir=graph_dir, threads=1)
    dac.predict(_image(), PINHOLE, pitch=PITCH)  # the one export of PINHOLE at PITCH
    return dac


def test_onnx_runtime_matches_torch_predict(onnx_dac, ref):
    for seed in (0, 1):
        img = _image(seed=seed)
        got = onnx_dac.predict(img, PINHOLE, pitch=PITCH)
        _assert_same_prediction(got, ref.predict(img, PINHOLE, pitch=PITCH))
        assert got.gravity.source == "given" and got.gravity.pitch == PITCH
    assert onnx_dac.graphs.exports == 1  # warm calls reuse the graph
    assert onnx_dac.runtime == "onnx" and onnx_dac.sampler == "torch" and onnx_dac.precision == "fp32"
    # a float image is the same 8-bit picture: rounded to uint8 for the graph, the same result
    img = _image(seed=2)
    a = onnx_dac.predict(img, PINHOLE, pitch=PITCH)
    b = onnx_dac.predict(img.astype(np.float32) / 255, PINHOLE, pitch=PITCH)
    np.testing.assert_array_equal(a.range, b.range)


def test_mixed_cameras_and_views_export_one_graph_each(onnx_dac, ref):
    imgs = [_image(seed=3), _image((40, 56), seed=4), _image(seed=5)]
    cams = [PINHOLE, WIDE, PINHOLE]
    before = onnx_dac.graphs.exports
    got = onnx_dac.predict(imgs, cams, pitch=[PITCH, 0.0, PITCH], roll=[0.0, -0.1, 0.0])
    want = ref.predict(imgs, cams, pitch=[PITCH, 0.0, PITCH], roll=[0.0, -0.1, 0.0])
    for g, w in zip(got, want):
        _assert_same_prediction(g, w)
    assert onnx_dac.graphs.exports == before + 1  # WIDE at roll -0.1; PINHOLE's graph is reused
    assert len(list(onnx_dac.graphs.graph_dir.glob("*.onnx"))) == 2


def test_openvino_runtime_reuses_the_exported_file(net, ref, graph_dir, onnx_dac):
    pytest.importorskip("openvino", reason="runtime='openvino' needs openvino (pip install 'camgeo-dac[openvino]')")
    ov = DepthAnyCamera(net, runtime="openvino", graph_dir=graph_dir, threads=1)
    img = _image(seed=6)
    _assert_same_prediction(ov.predict(img, PINHOLE, pitch=PITCH), ref.predict(img, PINHOLE, pitch=PITCH))
    # its own file: OpenVINO's graphs sample with GridSample, onnxruntime's with precomputed taps
    assert ov.graphs.exports == 1 and ov.graphs.sampling == "grid_sample"
    again = DepthAnyCamera(net, runtime="openvino", graph_dir=graph_dir, threads=1)
    again.predict(img, PINHOLE, pitch=PITCH)
    assert again.graphs.exports == 0  # found in graph_dir: same weights, camera, view, resolution, sampling
    ort_pred = onnx_dac.predict(img, PINHOLE, pitch=PITCH)
    np.testing.assert_allclose(ov.predict(img, PINHOLE, pitch=PITCH).range, ort_pred.range, rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError, match="precision 'fp16' is not available with runtime 'openvino'"):
        DepthAnyCamera(net, runtime="openvino", precision="fp16")
    path = next(graph_dir.glob("pinhole_*.onnx"))
    with pytest.raises(TypeError, match="dtype must be uint8"):
        OpenVinoPredictor(path).predict(img.astype(np.int16))


def test_prebuilt_graph_without_weights(onnx_dac, ref, graph_dir, net):
    path = next(graph_dir.glob("pinhole_*.onnx"))
    dac = DepthAnyCamera(path, runtime="onnx")
    assert dac.model is None and dac.config == net.config and dac.min_patch == ref.min_patch
    img = _image(seed=7)
    _assert_same_prediction(dac.predict(img, PINHOLE, pitch=PITCH), ref.predict(img, PINHOLE, pitch=PITCH))
    with pytest.raises(ValueError, match=r"no graph for the pinhole 64x48 camera at pitch 0, .*prebuilt graphs "
                                         r"\(pinhole 64x48 pitch 0.2 roll 0\).*no weights"):
        dac.predict(img, PINHOLE)  # another view
    # prebuilt graphs next to weights: served without export, and only for the weights they came from
    with_weights = DepthAnyCamera(net, runtime="onnx", graphs=[path])
    _assert_same_prediction(with_weights.predict(img, PINHOLE, pitch=PITCH), ref.predict(img, PINHOLE, pitch=PITCH))
    assert with_weights.graphs.exports == 0
    torch.manual_seed(1)
    other = dac_models.create_model("dac_tiny").eval()
    with pytest.raises(ValueError, match="exported from other weights"):
        DepthAnyCamera(other, runtime="onnx", graphs=path)
    with pytest.raises(FileNotFoundError, match="no such ONNX file"):
        DepthAnyCamera(graph_dir / "missing.onnx", runtime="onnx")


def test_bad_images_are_named(onnx_dac):
    with pytest.raises(ValueError, match=r"image is 63x48 \(WxH\) but the camera is 64x48"):
        onnx_dac.predict(_image((48, 63)), PINHOLE, pitch=PITCH)
    with pytest.raises(TypeError, match="dtype must be uint8, uint16 or float"):
        onnx_dac.predict(_image().astype(np.int32), PINHOLE, pitch=PITCH)
    with pytest.raises(ValueError, match=r"must lie in \[0, 1\]"):
        onnx_dac.predict(_image().astype(np.float32), PINHOLE, pitch=PITCH)
    with pytest.raises(ValueError, match="item 1"):
        onnx_dac.predict([_image(), _image((40, 56))], PINHOLE, pitch=PITCH)


class _Stub(torch.nn.Module):
    """A network of no weight to speak of: cheap exports for the refusals below."""

    def __init__(self):
        super().__init__()
        self.config = DACConfig(backbone="tiny_cnn", head="idisc_erp", erp_height=140, patch_size=(50, 70))
        self.w = torch.nn.Parameter(torch.tensor(1.0))

    def forward(self, image, lonlat, mask=None):
        return {"depth": self.w * (2.0 + lonlat[:, :1]) + 0.01 * image.mean(1, keepdim=True)}


def test_unsupported_combinations_are_refused(net, tmp_path):
    with pytest.raises(ValueError, match="runtime must be one of"):
        DepthAnyCamera(net, runtime="tensorrt")
    with pytest.raises(ValueError, match="device must be 'cpu'"):
        DepthAnyCamera(net, runtime="onnx", device="cuda")
    with pytest.raises(ValueError, match="sampler must be 'auto' or 'torch', got 'cv2'"):
        DepthAnyCamera(net, runtime="onnx", sampler="cv2")
    with pytest.raises(ValueError, match="precision 'bf16' is not available with runtime 'onnx'"):
        DepthAnyCamera(net, runtime="onnx", precision="bf16")
    with pytest.raises(ValueError, match="threads must be a positive integer"):
        DepthAnyCamera(net, runtime="onnx", threads=0)
    stub = DepthAnyCamera(_Stub(), device="cpu", sampler="torch", precision="fp32")
    graph = dac_models.export_onnx(stub, PINHOLE, tmp_path / "g.onnx")
    with pytest.raises(ValueError, match="runtime='onnx' or runtime='openvino', not 'torch'"):
        DepthAnyCamera(graph)
    with pytest.raises(ValueError, match="runtime='onnx' or runtime='openvino', not 'torch'"):
        DepthAnyCamera(_Stub(), graphs=[graph])
    dac = DepthAnyCamera(_Stub(), runtime="onnx", graph_dir=tmp_path / "g")
    with pytest.raises(ValueError, match="pitch / roll 'auto'.*estimate the angles once"):
        dac.predict(_image(), PINHOLE, pitch="auto")
    with pytest.raises(ValueError, match="pitch / roll 'auto'"):
        dac.predict([_image(), _image()], PINHOLE, roll=[0.0, "auto"])
    assert dac.graphs.exports == 0  # refused before any export
    net_only = dac_models.export_onnx(stub, PINHOLE, tmp_path / "net.onnx", network_only=True)
    with pytest.raises(ValueError, match="network alone"):
        DepthAnyCamera(_Stub(), runtime="onnx", graphs=net_only)
    bare = dac_models.export_onnx(stub, PINHOLE, tmp_path / "bare.onnx", erp_outputs=False)
    with pytest.raises(ValueError, match="erp_range / erp_support outputs.*erp_outputs=True"):
        DepthAnyCamera(bare, runtime="onnx")
    with pytest.raises(NotADirectoryError, match="graph_dir"):
        DepthAnyCamera(_Stub(), runtime="onnx", graph_dir=graph)


def test_video_and_non_positive_depths_through_the_graph(tmp_path):
    """predict_video goes through predict_planned: the graph runs there too; the predictor's warning
    about non-positive depths and its support rule hold in the graph's outputs."""

    class Signed(_Stub):
        def forward(self, image, lonlat, mask=None):
            return {"depth": self.w * (3.0 * lonlat[:, :1] + 0.3) + 0.01 * image.mean(1, keepdim=True)}

    model = Signed()
    ref = DepthAnyCamera(model, device="cpu", sampler="torch", precision="fp32")
    dac = DepthAnyCamera(model, runtime="onnx", graph_dir=tmp_path)
    frames = [_image(seed=s) for s in (8, 9)]
    with pytest.warns(RuntimeWarning, match="non-positive"):
        got = list(dac.predict_video(frames, PINHOLE, roll=0.05))
    with pytest.warns(RuntimeWarning, match="non-positive"):
        want = list(ref.predict_video(frames, PINHOLE, roll=0.05))  # the same temporal scale stabiliser
    assert [p.frame.index for p in got] == [0, 1] and dac.graphs.exports == 1
    with pytest.raises(ValueError, match="pitch / roll 'auto'"):
        dac.predict_video(frames, PINHOLE, pitch="auto")
    for g, w in zip(got, want):
        assert 0.2 < w.valid.mean() < 0.9
        np.testing.assert_array_equal(g.valid, w.valid)
        np.testing.assert_array_equal(g.erp_support, w.erp_support)
        np.testing.assert_allclose(g.range, w.range, rtol=1e-5, atol=1e-6)


def test_onnxruntime_graphs_use_taps_unless_the_camera_is_too_large(onnx_dac):
    from types import SimpleNamespace

    from dac_models.export.runtime import read_metadata

    by_sampling = {read_metadata(f)["sampling"] for f in onnx_dac.graphs.graph_dir.glob("*.onnx")}
    assert "gather" in by_sampling  # what onnxruntime exported (OpenVINO's test may have added grid_sample)
    assert onnx_dac.graphs.sampling == "gather"

    def plan(h: int, w: int) -> SimpleNamespace:
        return SimpleNamespace(camera=SimpleNamespace(height=h, width=w), patch=SimpleNamespace(height=160, width=224))

    assert onnx_dac.graphs.sampling_for(plan(512, 512)) == "gather"
    # 30 MP: its taps (41 bytes a pixel) pass half of ONNX's 2 GiB, GridSample's maps (17) do not
    assert onnx_dac.graphs.sampling_for(plan(5000, 6000)) == "grid_sample"


_FREE_THEN_SIGNAL = """
import gc, os, signal, sys
from dac_models.export import OpenVinoPredictor
predictors = [OpenVinoPredictor(sys.argv[1], threads=1) for _ in range(3)]
for i in range(3):  # first in, first out: the order garbage collection is free to choose
    predictors[i] = None
    gc.collect()
got = []
signal.signal(signal.SIGUSR2, lambda signum, frame: got.append(signum))
os.kill(os.getpid(), signal.SIGUSR2)
print("handled", len(got))
"""


@pytest.mark.skipif(not hasattr(signal, "SIGUSR2"), reason="needs POSIX signals")
def test_freed_openvino_predictors_leave_signal_handling_working(onnx_dac, graph_dir):
    """Three OpenVINO predictors freed first-in first-out, then a signal handled on the main thread: with
    one ``openvino.Core`` each, the CPU plugin left that thread's alternate signal stack pointing at unmapped
    memory and the handler's delivery was a SIGSEGV (an xdist worker died this way in CI).  In a subprocess,
    so a crash is a failure here and not a lost worker."""
    pytest.importorskip("openvino")
    path = next(graph_dir.glob("pinhole_*.onnx"))
    run = subprocess.run([sys.executable, "-c", _FREE_THEN_SIGNAL, str(path)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0 and "handled 1" in run.stdout, (run.returncode, run.stderr[-3000:])


_OPENVINO_THREADS = """
import os, threading
from dac_models.export import runtime
runtime._openvino()
print(os.environ.get("OPENVINO_TELEMETRY_OPTOUT"), sorted(t.name for t in threading.enumerate()))
"""


def test_openvino_runtime_sends_no_usage_event(tmp_path, monkeypatch):
    """``import openvino`` starts OpenVINO's telemetry (a usage event to Intel, consent assumed) unless
    ``OPENVINO_TELEMETRY_OPTOUT=1``: the runtime sets it before the import unless the user chose already."""
    pytest.importorskip("openvino")
    env = {k: v for k, v in os.environ.items() if k != "OPENVINO_TELEMETRY_OPTOUT"}  # not the tests' own opt-out
    env["HOME"] = str(tmp_path)
    run = subprocess.run([sys.executable, "-c", _OPENVINO_THREADS], env=env, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.startswith("1 ") and "telemetry" not in run.stdout, run.stdout
    # a user's own setting is kept (checked without importing openvino: "0" would let it send)
    from dac_models.export import runtime

    monkeypatch.setenv("OPENVINO_TELEMETRY_OPTOUT", "0")
    monkeypatch.setattr(runtime, "_runtime_module", lambda *a: None)
    runtime._openvino()
    assert os.environ["OPENVINO_TELEMETRY_OPTOUT"] == "0"
