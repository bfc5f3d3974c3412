"""The exported graphs behind ``DepthAnyCamera(runtime="onnx")`` / ``runtime="openvino"``: :class:`GraphRuntime`.

A fixed-camera graph (:func:`~dac_models.export.export_onnx`) holds one plan: one camera, one view
(pitch, roll), one mask, one test resolution and back-mapping.  The runtime keeps one graph per such
key -- the torch plans' key without device and sampler (a graph always holds the CPU ``grid_sample``
plan) -- exported on first use into :attr:`GraphRuntime.graph_dir` and opened once:

* a file already in ``graph_dir`` for the same weights (sha256), camera, view, mask, resolution,
  opset and versions is reused (a persistent ``graph_dir`` makes a second process skip the export);
* prebuilt graphs (:meth:`GraphRuntime.add_graph`) answer their own key, with or without weights.

Sessions are kept in a :class:`camgeo._cache.LRUCache` of ``cache_size`` entries (one per camera and
view); prebuilt graphs are never evicted.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import warnings
import weakref
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

from camgeo._cache import LRUCache

__all__ = ["GraphRuntime", "GRAPH_RUNTIMES", "check_runtime_args", "uint8_image"]

#: the runtimes a :class:`GraphRuntime` opens graphs with.
GRAPH_RUNTIMES = ("onnx", "openvino")


def _angle_key(x: float) -> str:
    return float(x).hex()  # exact, and -0.0 differs from 0.0 as the predictor's views do


class GraphRuntime:
    """Exported fixed-camera graphs keyed by plan, exported on first use, run with onnxruntime or OpenVINO.

    Args:
        runtime: ``"onnx"`` (onnxruntime, CPU) or ``"openvino"``.
        graph_dir: folder for the exported files (kept; a second run reuses them); ``None``: a
            temporary folder removed with this object.
        cache_size: open graphs kept (least recently used out; prebuilt graphs are not counted).
        threads: intra-op threads of each session (default: the runtime's choice).
        precision: ``"fp32"``, or ``"bf16"`` with ``runtime="openvino"`` (its inference-precision hint).
        opset: ONNX opset of the exports.
        exporter: :data:`~dac_models.export.onnx_export.EXPORTERS` entry used for the exports.

    Attributes:
        exports: graphs exported by this runtime (a file reused from ``graph_dir`` is not counted).
        sampling: the exports' ``sampling`` (:func:`~dac_models.export.onnx_export.export_onnx`):
            ``"gather"`` for onnxruntime, ``"grid_sample"`` for OpenVINO, each runtime's faster one
            (:meth:`sampling_for`: a camera too large for gather's taps gets ``"grid_sample"``).
        sessions: the :class:`~camgeo._cache.LRUCache` of open graphs.
    """

    def __init__(self, runtime: str, *, graph_dir: Any = None, cache_size: int = 4, threads: Optional[int] = None,
                 precision: str = "fp32", opset: int = 18, exporter: str = "auto") -> None:
        if runtime not in GRAPH_RUNTIMES:
            raise ValueError(f"runtime must be one of {GRAPH_RUNTIMES}, got {runtime!r}")
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads <= 0):
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        if precision != "fp32" and not (runtime == "openvino" and precision == "bf16"):
            raise ValueError(f"precision {precision!r} is not available with runtime {runtime!r}: the graph is "
                             "exported in fp32 (runtime='openvino' also takes 'bf16'; runtime='torch' takes "
                             "bf16 / fp16 autocast)")
        self.runtime, self.threads, self.precision = runtime, threads, precision
        self.opset, self.exporter = opset, exporter
        # the graph's sampling per runtime, the faster one of each (benchmarks/bench_export_speed.py, default model,
        # 2-core EPYC: onnxruntime gather 0.79 / 0.61 x PyTorch with 1 / 2 threads against grid_sample's 0.81 / 0.69;
        # OpenVINO grid_sample 0.69 / 0.52 against gather's 0.88 / 0.58); a camera whose taps would not fit in
        # one ONNX file falls back to grid_sample (:meth:`sampling_for`)
        self.sampling = "gather" if runtime == "onnx" else "grid_sample"
        self._open_session(None)  # the runtime's package is importable (a clear error now, not at predict)
        if graph_dir is None:
            self.graph_dir = Path(tempfile.mkdtemp(prefix="dac-graphs-"))
            self._cleanup = weakref.finalize(self, shutil.rmtree, str(self.graph_dir), True)
        else:
            self.graph_dir = Path(graph_dir)
            if self.graph_dir.exists() and not self.graph_dir.is_dir():
                raise NotADirectoryError(f"graph_dir: {self.graph_dir} is a file, not a folder")
            self.graph_dir.mkdir(parents=True, exist_ok=True)
        self.sessions = LRUCache(cache_size)
        self._prebuilt: Dict[Tuple[Any, ...], Any] = {}
        self._weights_sha: Optional[str] = None
        self.exports = 0

    @classmethod
    def for_predictor(cls, predictor: Any, graphs: Any, *, graph_dir: Any = None, cache_size: int = 4,
                      threads: Optional[int] = None, weights: bool = True) -> GraphRuntime:
        """The runtime of a :class:`~dac_models.infer.DepthAnyCamera` (its ``runtime`` and ``precision``)
        with ``graphs`` (a list of prebuilt files) registered; with ``weights``, each graph must come
        from the predictor's weights (sha256)."""
        from .onnx_export import weights_identity

        self = cls(predictor.runtime, graph_dir=graph_dir, cache_size=cache_size, threads=threads,
                   precision=predictor.precision)
        sha = weights_identity(predictor)["sha256"] if weights and graphs else None
        for p in graphs:
            self.add_graph(p, weights_sha256=sha)
        return self

    # ------------------------------------------------------------------ keys
    @staticmethod
    def key(plan: Any, resolution: Any, min_patch: int) -> Tuple[Any, ...]:
        """The graph key of a plan: camera, view, mask content, back-mapping, resolution rule, smallest patch."""
        from ..infer.plan import mask_digest

        return (plan.camera, plan.view, mask_digest(plan.mask), plan.resample, _rule(resolution), int(min_patch))

    @staticmethod
    def key_of_metadata(meta: Dict[str, Any]) -> Tuple[Any, ...]:
        """The graph key of a file's metadata (:func:`~dac_models.export.read_metadata`)."""
        import camgeo
        from camgeo.warping.view import ErpView

        view = meta["view"]
        angles = ErpView.from_angles(pitch=float(view["pitch"]), roll=float(view["roll"]))  # as the predictor's
        return (camgeo.camera_from_dict(meta["camera"]), angles,
                view.get("mask_digest"), meta["resample"], _rule(meta["resolution"]["rule"]), int(meta["min_patch"]))

    # --------------------------------------------------------------- graphs
    def add_graph(self, path: Any, weights_sha256: Optional[str] = None) -> Dict[str, Any]:
        """Register a prebuilt fixed-camera graph for its own key; returns its metadata.

        Args:
            path: an ``.onnx`` file from :func:`~dac_models.export.export_onnx` (``erp_outputs=True``).
            weights_sha256: the predictor's weights identity; a graph of other weights is refused.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a fixed-camera graph, exported without the ERP outputs or before the
                metadata the runtime needs, or from other weights.
        """
        from .runtime import read_metadata

        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"graphs: no such ONNX file: {p}")
        meta = read_metadata(p)
        where = f"graphs: {p}"
        if meta["kind"] != "fixed_camera":
            raise ValueError(f"{where} holds the network alone (kind {meta['kind']!r}); DepthAnyCamera runs "
                             "fixed-camera graphs (export without network_only)")
        missing = [k for k in ("config", "min_patch") if k not in meta]
        if missing or "erp_range" not in meta.get("outputs", {}):
            raise ValueError(f"{where} lacks {missing or ['the erp_range / erp_support outputs']}: re-export it with "
                             "this version (export_onnx(..., erp_outputs=True), the default) or run it with "
                             "OnnxPredictor")
        if weights_sha256 is not None and meta["weights"]["sha256"] != weights_sha256:
            raise ValueError(f"{where} was exported from other weights (sha256 {meta['weights']['sha256'][:12]}, "
                             f"the predictor's are {weights_sha256[:12]})")
        self._prebuilt[self.key_of_metadata(meta)] = self._open_session(p)
        return meta

    def session(self, plan: Any, predictor: Any) -> Any:
        """The open graph of ``plan`` (exported first when neither prebuilt nor in :attr:`graph_dir`).

        Raises:
            ValueError: no prebuilt graph has this key and the predictor has no weights to export one.
        """
        key = self.key(plan, predictor.resolution, predictor.min_patch)
        if key in self._prebuilt:
            return self._prebuilt[key]
        if predictor.model is None:
            cams = sorted({f"{k[0].model} {k[0].width}x{k[0].height} pitch {k[1].pitch:.4g} roll {k[1].roll:.4g}"
                           f"{' masked' if k[2] else ''}" for k in self._prebuilt})
            raise ValueError(f"no graph for the {plan.camera.model} {plan.camera.width}x{plan.camera.height} camera at "
                             f"pitch {plan.pitch:.4g}, roll {plan.roll:.4g}{' with this mask' if plan.mask is not None else ''}"
                             f": this predictor holds only prebuilt graphs ({'; '.join(cams)}) and no weights to export "
                             "another; pass the weights (DepthAnyCamera(weights, runtime=...)) or export one")
        return self.sessions.get(key, lambda: self._open_session(self._export(plan, predictor)))

    def sampling_for(self, plan: Any) -> str:
        """The exported graph's sampling for ``plan``: :attr:`sampling`, or ``"grid_sample"`` where the
        precomputed taps of ``"gather"`` (41 bytes per image pixel against 17) would pass half the ONNX limit."""
        from .onnx_export import MAX_GRAPH_BYTES, estimate_constant_bytes

        if self.sampling == "gather":
            hw = (plan.camera.height, plan.camera.width)
            if estimate_constant_bytes(hw, (plan.patch.height, plan.patch.width), "gather") > MAX_GRAPH_BYTES // 2:
                return "grid_sample"
        return self.sampling

    def _export(self, plan: Any, predictor: Any) -> Path:
        """The graph file of ``plan`` in :attr:`graph_dir`: reused when present, else exported (atomically)."""
        import torch

        import dac_models

        from ..infer.plan import mask_digest
        from .onnx_export import export_onnx, weights_identity

        sampling = self.sampling_for(plan)

        if self._weights_sha is None:
            self._weights_sha = weights_identity(predictor)["sha256"]
        ident = {"weights": self._weights_sha, "camera": plan.camera.to_dict(), "pitch": _angle_key(plan.pitch),
                 "roll": _angle_key(plan.roll), "mask": mask_digest(plan.mask), "resample": plan.resample,
                 "resolution": _rule(predictor.resolution), "min_patch": predictor.min_patch,
                 "config": predictor.config.to_dict(), "opset": self.opset, "exporter": self.exporter,
                 "sampling": sampling,
                 "dac_models": dac_models.__version__, "torch": torch.__version__}
        digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:24]
        path = self.graph_dir / f"{plan.camera.model}_{plan.camera.width}x{plan.camera.height}_{digest}.onnx"
        if path.is_file():
            return path
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.onnx")
        try:
            export_onnx(predictor, plan.camera, tmp, pitch=plan.pitch, roll=plan.roll, mask=plan.mask,
                        resample=plan.resample, resolution=predictor.resolution, opset=self.opset,
                        exporter=self.exporter, sampling=sampling)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        self.exports += 1
        return path

    def run(self, plan: Any, image: Any, predictor: Any, name: str = "") -> Any:
        """One image through its plan's graph: the graph's :class:`~dac_models.export.runtime.OnnxPrediction`
        (the predictor turns it into a :class:`~dac_models.infer.DepthPrediction`).

        Args:
            plan: the image's ``sampler="torch"`` CPU plan (what the graph was built from).
            image: anything :meth:`DepthAnyCamera.predict <dac_models.infer.DepthAnyCamera.predict>`
                takes; the graph takes 8-bit RGB, so uint16 / float images are rounded to 8 bits first.
            predictor: the :class:`~dac_models.infer.DepthAnyCamera` (weights to export with).
            name: how errors name the image.

        Warns:
            RuntimeWarning: the network predicted non-finite or non-positive depths inside the image
                (as the torch runtime warns; those pixels are invalid).
        """
        import numpy as np

        out = self.session(plan, predictor).predict(uint8_image(image, plan.camera, name))
        bad = int(np.sum(plan.erp_valid & ~out.erp_support))
        if bad:
            warnings.warn(f"the model predicted {bad} non-finite or non-positive depths inside the image; "
                          "those pixels are reported invalid", RuntimeWarning, stacklevel=4)
        return out

    def _open_session(self, path: Optional[Path]) -> Any:
        """An :class:`OnnxPredictor` / :class:`OpenVinoPredictor` of ``path`` (``None``: check the import only)."""
        from . import runtime as rt

        if path is None:
            (rt._onnxruntime if self.runtime == "onnx" else rt._openvino)()
            return None
        if self.runtime == "onnx":
            return rt.OnnxPredictor(path, threads=self.threads)
        return rt.OpenVinoPredictor(path, threads=self.threads, precision=self.precision)

    def __repr__(self) -> str:
        return (f"GraphRuntime({self.runtime!r}, graph_dir={str(self.graph_dir)!r}, open={len(self.sessions.keys())}, "
                f"prebuilt={len(self._prebuilt)}, exports={self.exports})")


def check_runtime_args(runtime: str, source: Any, graphs: Any, device: Any, sampler: str) -> Optional[Dict[str, Any]]:
    """What ``DepthAnyCamera(runtime=...)`` cannot do, refused; the metadata of a prebuilt ``.onnx`` given
    as ``model_or_checkpoint`` (``None`` for weights).

    Raises:
        ValueError: a graph with ``runtime="torch"``, a GPU device or the cv2 sampler with a graph
            runtime, or a graph file without the metadata the predictor needs.
        FileNotFoundError: the ``.onnx`` file does not exist.
    """
    is_graph = isinstance(source, (str, os.PathLike)) and os.fspath(source).endswith(".onnx")
    if runtime == "torch":
        if is_graph or graphs is not None:
            raise ValueError("an .onnx graph runs with runtime='onnx' or runtime='openvino', not 'torch'")
        return None
    if device is not None and str(device).split(":")[0] != "cpu":
        raise ValueError(f"runtime {runtime!r} runs the graph on the CPU; device must be 'cpu' (or None), "
                         f"got {device!r} (runtime='torch' uses the GPU)")
    if sampler not in ("auto", "torch"):
        raise ValueError(f"runtime {runtime!r} runs the graph's grid_sample maps: sampler must be 'auto' or "
                         f"'torch', got {sampler!r}")
    if not is_graph:
        return None
    from .runtime import read_metadata

    if not os.path.isfile(source):
        raise FileNotFoundError(f"model_or_checkpoint: no such ONNX file: {os.fspath(source)}")
    meta = read_metadata(source)
    if "config" not in meta or "min_patch" not in meta:
        raise ValueError(f"model_or_checkpoint: {os.fspath(source)} lacks the model config in its metadata; "
                         "re-export it with this version of dac_models.export_onnx")
    return meta


def uint8_image(image: Any, camera: Any, name: str = "") -> Any:
    """``image`` (anything the predictor takes) as the graph's C-contiguous uint8 ``(H, W, 3)`` RGB.

    A uint8 NumPy RGB(A) image of the camera's size passes as it is; anything else goes through
    :func:`~dac_models.infer.images.image_array` (its checks and messages) and is rounded to 8 bits.
    """
    import numpy as np

    from ..infer.images import image_array

    if (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] in (3, 4)
            and image.shape[:2] == (camera.height, camera.width)):
        return np.ascontiguousarray(image[..., :3])
    f = image_array(image, camera, name)
    return np.ascontiguousarray(np.clip(np.round(f * np.float32(255)), 0, 255).astype(np.uint8))


def _rule(resolution: Any) -> Any:
    """A resolution rule as a key: names as they are, numbers as floats (``1`` and ``1.0`` are one rule)."""
    return resolution if isinstance(resolution, str) else float(resolution)
