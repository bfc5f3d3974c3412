"""Deployment: ONNX graphs of the fixed-camera predictor and of the bare network, and their runtime.

``import dac_models.export`` is cheap: torch and onnx are imported by :func:`export_onnx`, and
:class:`OnnxPredictor` needs only onnxruntime and NumPy (:class:`OpenVinoPredictor`: openvino and NumPy);
:class:`GraphRuntime` is what ``DepthAnyCamera(runtime="onnx")`` runs its graphs with.
"""

from __future__ import annotations

from camgeo._lookup import exports_by_module, lazy_exports

_LAZY = exports_by_module({
    "onnx_export": ("export_onnx", "estimate_constant_bytes"),
    "runtime": ("OnnxPredictor", "OnnxPrediction", "OpenVinoPredictor", "read_metadata"),
    "graph_runtime": ("GraphRuntime",),
})

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
