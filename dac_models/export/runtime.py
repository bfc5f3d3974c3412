"""Run an exported graph with onnxruntime and NumPy alone: :class:`OnnxPredictor`.

This module imports nothing but the standard library, NumPy and (when a predictor is built)
onnxruntime -- no torch, no camgeo -- so a deployment can ship this one file and the ``.onnx`` file.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any, Dict, Optional, Sequence

import numpy as np

__all__ = ["OnnxPredictor", "OnnxPrediction", "read_metadata"]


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


def _onnxruntime() -> Any:
    try:
        import onnxruntime
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError("running an exported graph needs onnxruntime: pip install onnxruntime "
                                  "(or pip install 'camgeo-dac[deploy]')", name="onnxruntime") from exc
    return onnxruntime


@dataclasses.dataclass
class OnnxPrediction:
    """What a fixed-camera graph returns for one image (the image-space arrays of a
    :class:`~dac_models.infer.DepthPrediction`).

    Attributes:
        range: ``(H, W)`` float32 metric range (distance along each pixel's ray), metres; 0 where invalid.
        z: ``(H, W)`` float32 z-depth, metres; 0 where ``z_valid`` is False.
        valid: ``(H, W)`` bool: the pixel received a depth.
        z_valid: ``valid`` and the pixel's ray points forward (``z > 0``).
    """

    range: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    z_valid: np.ndarray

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
        H, W = self.image_hw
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
        rng, z, valid, z_valid = self.session.run(["range", "z", "valid", "z_valid"], {"image": self._check_image(image)})
        return OnnxPrediction(range=rng, z=z, valid=valid.astype(bool, copy=False),
                              z_valid=z_valid.astype(bool, copy=False))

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
