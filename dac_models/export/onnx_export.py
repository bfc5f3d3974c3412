"""ONNX export of the fixed-camera predictor (:func:`export_onnx`) and of the bare network.

One graph for one camera (pose and mask): the plan's sampling grids and masks are constants, so the
file needs no camgeo and no torch at run time (:class:`~dac_models.export.runtime.OnnxPredictor`
runs it with onnxruntime and NumPy).  What the graph computes is :mod:`dac_models.export.graph`.

Metadata (``metadata_props``, JSON values; :func:`~dac_models.export.runtime.read_metadata`):
``dac.kind`` (``"fixed_camera"`` or ``"network"``), ``dac.camera`` (the camera dict), ``dac.patch``
(the forward ERP patch dict), ``dac.view`` (pitch, roll in radians), ``dac.resolution`` (rule,
forward / canonical ERP height, metric ``scale``, patch sizes), ``dac.normalisation`` (mean, std),
``dac.weights`` (name, source, sha256 and what was hashed), ``dac.resample``, ``dac.inputs`` /
``dac.outputs`` (names, shapes, dtypes), ``dac.version``, ``dac.torch``, ``dac.opset``, ``dac.exporter``,
``dac.sampling`` (how the graph samples: ``"grid_sample"`` or ``"gather"``).
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any, Dict, Optional

from ..weights.checkpoint import sha256_file

__all__ = ["export_onnx", "EXPORTERS", "MAX_GRAPH_BYTES", "MIN_OPSET", "estimate_constant_bytes", "weights_identity"]

#: the exporters :func:`export_onnx` can use: ``"torchscript"`` (``torch.onnx.export(dynamo=False)``,
#: tracing: 3x faster to export than dynamo here, exact), ``"dynamo"`` (``torch.export``; it also
#: converts the DINOv2 ViTs' antialiased bicubic position-embedding resize, which TorchScript cannot)
#: and ``"auto"`` (TorchScript, then dynamo for an operator TorchScript does not support).
EXPORTERS = ("auto", "torchscript", "dynamo")

#: a single ONNX protobuf file holds at most 2 GiB.
MAX_GRAPH_BYTES = 2**31
#: the lowest ONNX opset exported (``sampling="gather"`` / ``network_only``; ``"grid_sample"`` needs 16)
MIN_OPSET = 11

# bytes per image pixel / per patch pixel of the graph's constants (graph.plan_constants), besides the
# sampling maps: base_valid, nearest (i32), z_factor / erp_valid, erp_support, lonlat (2 x f32)
_IMAGE_BYTES_PER_PX = 1 + 4 + 4
_PATCH_BYTES_PER_PX = 1 + 1 + 8
# bytes per sampled pixel of a sampling map: a grid (2 x f32) or four taps (int32 index + f32 weight)
_MAP_BYTES_PER_PX = {"grid_sample": 8, "gather": 4 * (4 + 4)}


def estimate_constant_bytes(image_hw: Any, patch_hw: Any = (0, 0), sampling: str = "grid_sample") -> int:
    """Bytes of the sampling maps and masks a fixed-camera graph holds for these sizes (weights excluded).

    Args:
        image_hw: ``(H, W)`` of the camera.
        patch_hw: ``(h, w)`` of the forward ERP patch (``(0, 0)``: the image side alone, known
            before any plan is built).
        sampling: how the graph samples (:data:`~dac_models.export.graph.SAMPLINGS`).
    """
    H, W = (int(v) for v in image_hw)
    h, w = (int(v) for v in patch_hw)
    per_map = _MAP_BYTES_PER_PX[sampling]
    return H * W * (_IMAGE_BYTES_PER_PX + per_map) + h * w * (_PATCH_BYTES_PER_PX + per_map)


def _gib(n: int) -> str:
    return f"{n / 2**30:.2f} GiB"


def _check_size(what: str, n: int, limit: int, camera: Any, sampling: str) -> None:
    if n > limit:
        smaller = (", sampling='grid_sample' (17 instead of 41 bytes per image pixel)"
                   if sampling == "gather" else "")
        raise ValueError(
            f"camera {camera.width}x{camera.height}: {what} would take {_gib(n)}, more than the {_gib(limit)} one "
            "ONNX file can hold; export a smaller camera (dac_models.infer.camera_for_size(camera, w, h) for the "
            f"image resized){smaller} or the network alone (network_only=True)")


def _predictor(source: Any, resolution: Any, resample: Optional[str]) -> Any:
    """A CPU fp32 ``sampler="torch"`` :class:`~dac_models.infer.DepthAnyCamera` for ``source``."""
    from ..infer import DepthAnyCamera

    kw: Dict[str, Any] = {"device": "cpu", "precision": "fp32", "sampler": "torch"}
    if isinstance(source, DepthAnyCamera):
        if source.model is None:
            raise ValueError(f"the predictor runs prebuilt graphs only ({source.source}): it has no weights to "
                             "export another graph from")
        model = source.model if source.device.type == "cpu" else copy.deepcopy(source.model).cpu()
        pred = DepthAnyCamera(model, config=source.config, resolution=source.resolution if resolution is None
                              else resolution, resample=resample or source.resample, min_patch=source.min_patch, **kw)
        pred.source, pred.load_info = source.source, source.load_info
        return pred
    return DepthAnyCamera(source, resolution="train" if resolution is None else resolution,
                          resample=resample or "bilinear", **kw)


def weights_identity(predictor: Any) -> Dict[str, Any]:
    """``{"name", "source", "sha256", "hashed"}`` of a predictor's weights: the weights file's
    sha256 when one was loaded (``hashed="file"``), else of the state dict's names and bytes
    (``hashed="state_dict"``)."""
    import torch

    info = predictor.load_info
    name = (info.pretrained or info.name) if info is not None else predictor.name
    weights = getattr(info, "weights", None)
    if weights and os.path.isfile(weights):
        return {"name": name, "source": predictor.source, "sha256": sha256_file(Path(weights)), "hashed": "file"}
    h = hashlib.sha256()
    for key, t in sorted(predictor.model.state_dict().items()):
        h.update(key.encode())
        h.update(t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return {"name": name, "source": predictor.source, "sha256": h.hexdigest(), "hashed": "state_dict"}


def _io_doc(network_only: bool, image_hw: Any, patch_hw: Any, erp_outputs: bool = False) -> Dict[str, Any]:
    H, W = image_hw
    h, w = patch_hw
    if network_only:
        return {"inputs": {"image": ["float32", [1, 3, h, w], "(rgb/255 - mean)/std, 0 outside mask"],
                           "lonlat": ["float32", [1, 2, h, w], "longitude, latitude (radians)"],
                           "mask": ["bool", [1, 1, h, w], "patch pixels that show image content"]},
                "outputs": {"depth": ["float32", [1, 1, h, w], "range at the canonical scale; metres = depth*scale"]}}
    outputs = {"range": ["float32", [H, W], "metres, 0 where invalid"],
               "z": ["float32", [H, W], "z-depth, metres, 0 where not z_valid"],
               "valid": ["bool", [H, W], "pixel received a depth"],
               "z_valid": ["bool", [H, W], "valid and the ray points forward (z > 0)"]}
    if erp_outputs:
        outputs["erp_range"] = ["float32", [h, w], "metric range in the ERP patch, 0 off erp_support"]
        outputs["erp_support"] = ["bool", [h, w], "patch pixels mapped back (valid grown by one, finite, > 0)"]
    return {"inputs": {"image": ["uint8", [H, W, 3], "RGB"]}, "outputs": outputs}


def _metadata(pred: Any, plan: Any, network_only: bool, opset: int, exporter: str,
              erp_outputs: bool = False, sampling: str = "grid_sample") -> Dict[str, str]:
    import torch

    import dac_models

    from ..infer.plan import mask_digest

    io = _io_doc(network_only, (plan.camera.height, plan.camera.width), (plan.patch.height, plan.patch.width),
                 erp_outputs)
    cfg = pred.config
    meta: Dict[str, Any] = {
        "kind": "network" if network_only else "fixed_camera",
        "camera": plan.camera.to_dict(),
        "patch": plan.patch.to_dict(),
        "view": {"pitch": plan.pitch, "roll": plan.roll, "mask": plan.mask is not None,
                 "mask_digest": mask_digest(plan.mask)},
        "resolution": {"rule": pred.resolution if isinstance(pred.resolution, str) else float(pred.resolution),
                       "forward_height": plan.forward_height, "canonical_height": plan.canonical_height,
                       "scale": plan.scale, "patch_hw": [plan.patch.height, plan.patch.width],
                       "canonical_hw": list(plan.canonical_hw)},
        "normalisation": {"mean": [float(v) for v in cfg.image_mean], "std": [float(v) for v in cfg.image_std],
                          "input_range": "rgb / 255"},
        "weights": weights_identity(pred),
        "model": getattr(cfg, "name", "dac"),
        "config": cfg.to_dict(),
        "min_patch": pred.min_patch,
        "resample": plan.resample,
        "sampling": None if network_only else sampling,
        "inputs": io["inputs"], "outputs": io["outputs"],
        "version": dac_models.__version__, "torch": torch.__version__, "opset": opset, "exporter": exporter,
    }
    return {f"dac.{k}": json.dumps(v) for k, v in meta.items()}


def _write_metadata(path: Path, meta: Dict[str, str], doc: str) -> None:
    import onnx

    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for k, v in meta.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    proto.doc_string = doc
    proto.producer_name = "dac_models"
    onnx.save(proto, str(path))


def _run_exporter(module: Any, args: Any, path: Path, names: Any, opset: int, exporter: str) -> str:
    """Export with ``exporter``; returns the exporter used (``"auto"`` resolved)."""
    import torch

    if exporter == "auto":
        from torch.onnx.errors import UnsupportedOperatorError

        try:
            return _run_exporter(module, args, path, names, opset, "torchscript")
        except UnsupportedOperatorError:
            return _run_exporter(module, args, path, names, opset, "dynamo")

    inputs, outputs = names
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # tracer / deprecation chatter; the result is checked by the tests
        kw: Dict[str, Any] = {"verbose": False} if exporter == "dynamo" else {}
        torch.onnx.export(module, args, str(path), input_names=inputs, output_names=outputs, opset_version=opset,
                          dynamo=exporter == "dynamo", **kw)
    return exporter


def _check_args(opset: Any, exporter: Any, max_bytes: Any, sampling: Any, network_only: bool) -> None:
    from .graph import SAMPLINGS

    if sampling not in SAMPLINGS:
        raise ValueError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
    if isinstance(opset, bool) or not isinstance(opset, int) or opset < MIN_OPSET:
        raise ValueError(f"opset must be an integer >= {MIN_OPSET}, got {opset!r}")
    if opset < 16 and sampling == "grid_sample" and not network_only:
        raise ValueError(f"opset {opset}: sampling='grid_sample' needs opset >= 16 (ONNX GridSample); "
                         "sampling='gather' exports the same graph without GridSample from opset 11")
    if exporter not in EXPORTERS:
        raise ValueError(f"exporter must be one of {EXPORTERS}, got {exporter!r}")
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes <= 0:
        raise ValueError(f"max_bytes must be a positive integer, got {max_bytes!r}")


def export_onnx(
    predictor_or_weights: Any,
    camera: Any,
    path: Any,
    *,
    resolution: Any = None,
    opset: int = 18,
    pitch: float = 0.0,
    roll: float = 0.0,
    mask: Any = None,
    resample: Optional[str] = None,
    network_only: bool = False,
    exporter: str = "auto",
    max_bytes: int = MAX_GRAPH_BYTES,
    erp_outputs: bool = True,
    sampling: str = "grid_sample",
) -> Path:
    """Export the predictor for one camera as one ONNX graph (or, ``network_only``, the bare network).

    The graph does what :meth:`DepthAnyCamera.predict <dac_models.infer.DepthAnyCamera.predict>`
    does at the same resolution with ``sampler="torch"`` and ``precision="fp32"`` (see
    :mod:`dac_models.export.graph`): input ``image`` uint8 ``(H, W, 3)`` RGB of the camera's size;
    outputs ``range`` float32 ``(H, W)`` metres (0 where invalid), ``z`` float32, ``valid`` bool,
    ``z_valid`` bool and (``erp_outputs``) the patch's ``erp_range`` float32 ``(h, w)`` and
    ``erp_support`` bool ``(h, w)``.  ``network_only``: inputs ``image`` ``(1, 3, h, w)`` float32 normalised,
    ``lonlat`` ``(1, 2, h, w)``, ``mask`` ``(1, 1, h, w)`` bool; output ``depth`` ``(1, 1, h, w)`` at
    the canonical scale (the patch is the camera's, so the shapes are fixed).

    Args:
        predictor_or_weights: a :class:`~dac_models.infer.DepthAnyCamera`, a model, or anything it
            takes (``"default"``, a released name, a checkpoint path).
        camera: the camgeo camera (or camera dict / file) of every image the graph will see.
        path: the ``.onnx`` file to write.
        resolution: test-resolution rule (:func:`~dac_models.infer.forward_ratio`); default the
            predictor's (``"train"`` for weights).
        opset: ONNX opset: >= 16 (``GridSample``) with ``sampling="grid_sample"``; >= 11 with
            ``"gather"`` or ``network_only`` (a network with deformable attention needs 16 anyway).
        pitch: camera pitch up, radians.
        roll: camera roll, radians.
        mask: optional boolean ``(H, W)`` mask of usable pixels (baked in).
        resample: ``"bilinear"`` or ``"nearest"`` back-mapping (default the predictor's).
        network_only: export the network on its ERP input instead.
        exporter: ``"auto"``, ``"torchscript"`` or ``"dynamo"`` (:data:`EXPORTERS`).
        max_bytes: the most bytes of constants (maps plus weights) allowed (default 2 GiB, one
            protobuf file).
        erp_outputs: also output the patch-side ``erp_range`` and ``erp_support`` (default; what
            ``DepthAnyCamera(runtime="onnx")`` needs for a full
            :class:`~dac_models.infer.DepthPrediction`); ``False``: the four image-side outputs only.
        sampling: ``"grid_sample"`` (default: ONNX ``GridSample`` through the fixed grids) or
            ``"gather"`` (the grids as precomputed bilinear taps: no ``GridSample`` op, for runtimes
            without it; 41 instead of 17 bytes per image pixel); see :mod:`dac_models.export.graph`.

    Returns:
        The path written, with the metadata described in the module notes.

    Raises:
        ValueError: bad arguments, or the camera's maps (checked from its size before any plan is
            built) or maps plus weights would exceed ``max_bytes``.
    """
    import torch

    from ..infer.images import as_camera
    from .graph import FixedCameraGraph, NetworkGraph

    _check_args(opset, exporter, max_bytes, sampling, network_only)
    cam = as_camera(camera)
    if not network_only:
        _check_size("the image-side sampling maps", estimate_constant_bytes((cam.height, cam.width), sampling=sampling),
                    max_bytes, cam, sampling)
    pred = _predictor(predictor_or_weights, resolution, resample)
    plan = pred.plan(cam, pitch=pitch, roll=roll, mask=mask)
    patch_hw = (plan.patch.height, plan.patch.width)
    weights = sum(int(p.numel() * p.element_size()) for p in pred.model.state_dict().values())
    maps = 0 if network_only else estimate_constant_bytes((cam.height, cam.width), patch_hw, sampling)
    _check_size("the sampling maps and the weights", maps + weights, max_bytes, cam, sampling)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if network_only:
        module: Any = NetworkGraph(pred.model).eval()
        x = torch.zeros((1, 3) + patch_hw, dtype=torch.float32)
        args: Any = (x, plan.lonlat.cpu()[None].contiguous(), plan.erp_valid_t.cpu()[None, None])
        names: Any = (["image", "lonlat", "mask"], ["depth"])
    else:
        module = FixedCameraGraph(pred.model, plan, pred.config.image_mean, pred.config.image_std,
                                  erp_outputs=erp_outputs, sampling=sampling).eval()
        args = (torch.zeros((cam.height, cam.width, 3), dtype=torch.uint8),)
        names = (["image"], ["range", "z", "valid", "z_valid"] + (["erp_range", "erp_support"] if erp_outputs else []))
    try:
        used = _run_exporter(module, args, out, names, opset, exporter)
    except Exception as exc:
        if opset >= 16:
            raise
        raise ValueError(f"opset {opset}: the network could not be exported below opset 16 ({type(exc).__name__}: "
                         f"{str(exc)[:200]}); networks with deformable attention (grid_sample inside) need "
                         "opset >= 16") from exc
    erp_outputs = bool(erp_outputs) and not network_only
    doc = json.dumps(_io_doc(network_only, (cam.height, cam.width), patch_hw, erp_outputs))
    _write_metadata(out, _metadata(pred, plan, network_only, opset, used, erp_outputs, sampling), doc)
    return out
