"""Run an exported graph with onnxruntime and NumPy alone (:class:`OnnxPredictor`), or with OpenVINO
(:class:`OpenVinoPredictor`).

This module imports nothing but the standard library, NumPy and (when a predictor is built)
onnxruntime or openvino -- no torch, no camgeo -- so a deployment can ship this one file and the
``.onnx`` file.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import threading
from typing import Any, Dict, Optional, Sequence

import numpy as np

__all__ = ["OnnxPredictor", "OnnxPrediction", "OpenVinoPredictor", "read_metadata"]


def read_metadata(path: Any) -> Dict[str, Any]:
    """The ``dac.*`` metadata of an exported file, JSON-decoded, without the ``dac.`` prefix.

    Args:
        path: an ``.onnx`` file written by :func:`dac_models.export_onnx`.

    Raises:
        ValueError: the file has no ``dac.kind`` entry (not written by ``export_onnx``).
    """
    ort = _onnxruntime()
    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    sess = ort.InferenceSession(os.fspath(path), opts, providers=["CPUExecutionProvider"])
    return _decode(sess.get_modelmeta().custom_metadata_map, path)


def _decode(props: Dict[str, str], path: Any) -> Dict[str, Any]:
    meta = {k[4:]: json.loads(v) for k, v in props.items() if k.startswith("dac.")}
    if "kind" not in meta:
        raise ValueError(f"{os.fspath(path)}: no dac.* metadata -- not a file written by dac_models.export_onnx")
    return meta


def _runtime_module(name: str, what: str, extra: str) -> Any:
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"{what} needs {name}: pip install {name} (or pip install 'camgeo-dac[{extra}]')",
                                  name=name) from exc


def _onnxruntime() -> Any:
    return _runtime_module("onnxruntime", "running an exported graph", "deploy")


@dataclasses.dataclass
class OnnxPrediction:
    """What a fixed-camera graph returns for one image (the image-space arrays of a
    :class:`~dac_models.infer.DepthPrediction`).

    Attributes:
        range: ``(H, W)`` float32 metric range (distance along each pixel's ray), metres; 0 where invalid.
        z: ``(H, W)`` float32 z-depth, metres; 0 where ``z_valid`` is False.
        valid: ``(H, W)`` bool: the pixel received a depth.
        z_valid: ``valid`` and the pixel's ray points forward (``z > 0``).
        erp_range: ``(h, w)`` float32 metric range in the ERP patch (0 off ``erp_support``), or
            ``None`` for a graph exported with ``erp_outputs=False``.
        erp_support: ``(h, w)`` bool: the patch pixels mapped back, or ``None`` (as ``erp_range``).
    """

    range: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    z_valid: np.ndarray
    erp_range: Optional[np.ndarray] = None
    erp_support: Optional[np.ndarray] = None

    @property
    def depth(self) -> np.ndarray:
        """Alias of :attr:`range` (DAC's depth is range)."""
        return self.range


class OnnxPredictor:
    """An exported graph (:func:`dac_models.export_onnx`) run with onnxruntime.

    Args:
        path: the ``.onnx`` file.
        providers: onnxruntime execution providers (default ``["CPUExecutionProvider"]``; e.g.
            ``["OpenVINOExecutionProvider"]`` with ``onnxruntime-openvino``).
        threads: intra-op threads (default: onnxruntime's choice, one per core).

    Attributes:
        metadata: the file's ``dac.*`` metadata (:func:`read_metadata`).
        kind: ``"fixed_camera"`` or ``"network"``.
        camera: the camera dict the graph was built for.
        image_hw: ``(H, W)`` of the images it takes (a fixed-camera graph).

    Example (a fixed-camera graph)::

        dac = OnnxPredictor("cam.onnx")
        pred = dac.predict(rgb_uint8)          # (H, W, 3) uint8 RGB of the camera's size
        pred.range, pred.valid
    """

    def __init__(self, path: Any, *, providers: Optional[Sequence[str]] = None, threads: Optional[int] = None) -> None:
        ort = _onnxruntime()
        self.path = os.fspath(path)
        if not os.path.isfile(self.path):
            raise FileNotFoundError(f"path: no such ONNX file: {self.path}")
        opts = ort.SessionOptions()
        if threads is not None:
            if isinstance(threads, bool) or not isinstance(threads, int) or threads <= 0:
                raise ValueError(f"threads must be a positive integer, got {threads!r}")
            opts.intra_op_num_threads = threads
        self.session = ort.InferenceSession(self.path, opts, providers=list(providers or ["CPUExecutionProvider"]))
        self.metadata = _decode(self.session.get_modelmeta().custom_metadata_map, self.path)
        self.kind = str(self.metadata["kind"])
        self.camera = self.metadata.get("camera")
        cam = self.camera or {}
        self.image_hw = (int(cam.get("height", 0)), int(cam.get("width", 0)))
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]

    def _check_image(self, image: Any) -> np.ndarray:
        return _check_image(image, self.image_hw)

    def predict(self, image: Any) -> OnnxPrediction:
        """Metric depth of one ``(H, W, 3)`` uint8 RGB image of the exported camera.

        Raises:
            TypeError: ``image`` is not a NumPy uint8 array.
            ValueError: ``image`` does not have the camera's ``(H, W, 3)`` shape, or this is a
                ``network`` graph (use :meth:`run`).
        """
        if self.kind != "fixed_camera":
            raise ValueError(f"{self.path} holds the network alone (kind {self.kind!r}): call run() with its "
                             f"inputs {self.input_names}")
        names = [n for n in _FIXED_OUTPUTS if n in self.output_names]
        outs = self.session.run(names, {"image": self._check_image(image)})
        return _prediction(dict(zip(names, outs)))

    __call__ = predict

    def run(self, feeds: Dict[str, Any]) -> Dict[str, np.ndarray]:
        """Run the graph on raw inputs (``{name: array}``; see ``metadata["inputs"]``); ``{output name: array}``."""
        missing = [n for n in self.input_names if n not in feeds]
        if missing:
            raise ValueError(f"feeds lacks the graph input(s) {missing} (it takes {self.input_names})")
        outs = self.session.run(self.output_names, {n: np.ascontiguousarray(feeds[n]) for n in self.input_names})
        return dict(zip(self.output_names, outs))

    def __repr__(self) -> str:
        H, W = self.image_hw
        return f"OnnxPredictor({self.path!r}, kind={self.kind!r}, camera {W}x{H})"


_FIXED_OUTPUTS = ("range", "z", "valid", "z_valid", "erp_range", "erp_support")


def _prediction(out: Dict[str, np.ndarray]) -> OnnxPrediction:
    def as_bool(a: Any) -> Any:
        return None if a is None else np.asarray(a).astype(bool, copy=False)

    return OnnxPrediction(range=out["range"], z=out["z"], valid=as_bool(out["valid"]),
                          z_valid=as_bool(out["z_valid"]), erp_range=out.get("erp_range"),
                          erp_support=as_bool(out.get("erp_support")))


def _check_image(image: Any, image_hw: Any) -> np.ndarray:
    """``image`` as a C-contiguous uint8 ``(H, W, 3)`` array, or a TypeError / ValueError naming what is wrong."""
    H, W = image_hw
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a NumPy (H, W, 3) uint8 RGB array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(f"image dtype must be uint8 (RGB 0..255) -- the graph was exported for uint8 input -- "
                        f"got {image.dtype}; convert float [0, 1] images with "
                        "np.round(image * 255).astype(np.uint8)")
    if image.shape != (H, W, 3):
        raise ValueError(f"image has shape {image.shape} but this graph takes (H, W, 3) = {(H, W, 3)} "
                         f"(the exported camera is {W}x{H} WxH; export another graph for another size)")
    return np.ascontiguousarray(image)


class OpenVinoPredictor:
    """An exported fixed-camera graph run with OpenVINO (``pip install openvino`` or ``camgeo-dac[openvino]``).

    The same inputs, checks and :class:`OnnxPrediction` as :class:`OnnxPredictor`; OpenVINO reads
    the ``.onnx`` file itself.

    Args:
        path: the ``.onnx`` file (a fixed-camera graph).
        device: OpenVINO device name (default ``"CPU"``).
        threads: inference threads (default: OpenVINO's choice).
        precision: ``"fp32"`` (default) or ``"bf16"`` (OpenVINO's ``INFERENCE_PRECISION_HINT``: only
            CPUs with native bfloat16 run it; others keep fp32 and :attr:`precision` says so).

    Attributes:
        metadata: the file's ``dac.*`` metadata; camera, image_hw, output_names as :class:`OnnxPredictor`.
        precision: the precision OpenVINO reports for the compiled model (``"f32"``, ``"bf16"``).
    """

    def __init__(self, path: Any, *, device: str = "CPU", threads: Optional[int] = None,
                 precision: str = "fp32") -> None:
        ov = _openvino()
        self.path = os.fspath(path)
        if not os.path.isfile(self.path):
            raise FileNotFoundError(f"path: no such ONNX file: {self.path}")
        if precision not in ("fp32", "bf16"):
            raise ValueError(f"precision must be 'fp32' or 'bf16' for OpenVINO, got {precision!r}")
        config: Dict[str, Any] = {"INFERENCE_PRECISION_HINT": "f32" if precision == "fp32" else "bf16"}
        if threads is not None:
            if isinstance(threads, bool) or not isinstance(threads, int) or threads <= 0:
                raise ValueError(f"threads must be a positive integer, got {threads!r}")
            config["INFERENCE_NUM_THREADS"] = threads
        core = _openvino_core(ov)
        model = core.read_model(self.path)
        self.metadata = _decode(_ov_metadata(self.path), self.path)
        if self.metadata["kind"] != "fixed_camera":
            raise ValueError(f"{self.path} holds the network alone (kind {self.metadata['kind']!r}); "
                             "OpenVinoPredictor runs fixed-camera graphs")
        self.compiled = core.compile_model(model, device, config)
        self.precision = str(self.compiled.get_property("INFERENCE_PRECISION_HINT"))
        self.camera = self.metadata.get("camera") or {}
        self.image_hw = (int(self.camera.get("height", 0)), int(self.camera.get("width", 0)))
        self.output_names = [o.get_any_name() for o in self.compiled.outputs]
        self._request = self.compiled.create_infer_request()

    def predict(self, image: Any) -> OnnxPrediction:
        """Metric depth of one ``(H, W, 3)`` uint8 RGB image of the exported camera (as :meth:`OnnxPredictor.predict`)."""
        res = self._request.infer({"image": _check_image(image, self.image_hw)})
        out = {o.get_any_name(): np.array(res[o]) for o in self.compiled.outputs}
        return _prediction(out)

    __call__ = predict

    def __repr__(self) -> str:
        H, W = self.image_hw
        return f"OpenVinoPredictor({self.path!r}, camera {W}x{H}, precision={self.precision!r})"


def _openvino() -> Any:
    # Importing openvino sends a usage event to Intel (its ovc package; consent is assumed unless opted out).
    # A predictor does not phone home on its own: opted out unless the variable is set already (=0 allows it).
    os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")
    return _runtime_module("openvino", "running a graph with OpenVINO", "openvino")


_OV_CORE: Any = None
_OV_CORE_LOCK = threading.Lock()


def _openvino_core(ov: Any) -> Any:
    """The process's one ``openvino.Core``, made on first use and kept for the process's life.

    One per predictor was a crash: each Core's CPU plugin gives the thread that compiles an alternate
    signal stack of its own and, when the Core is freed, puts back the one it found there -- already
    unmapped when an earlier Core was freed first. The next signal handled on that thread (Ctrl-C, a
    child's exit under PyTorch's DataLoader handler) then kills the process with SIGSEGV. Seen in
    OpenVINO 2026.5; ``tests/test_export_runtime.py`` frees three predictors first-in first-out and then
    handles a signal, in a subprocess.
    """
    global _OV_CORE
    with _OV_CORE_LOCK:
        if _OV_CORE is None:
            _OV_CORE = ov.Core()
        return _OV_CORE


def _ov_metadata(path: str) -> Dict[str, str]:
    """The file's ``metadata_props`` (read with onnx when installed, else with onnxruntime)."""
    try:
        import onnx
    except ModuleNotFoundError:
        ort = _onnxruntime()
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
        sess = ort.InferenceSession(path, opts, providers=["CPUExecutionProvider"])
        return dict(sess.get_modelmeta().custom_metadata_map)
    proto = onnx.load(path, load_external_data=False)
    return {p.key: p.value for p in proto.metadata_props}
