"""The predictor: :class:`DepthAnyCamera` and what it returns, :class:`DepthPrediction`."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import warnings
from typing import TYPE_CHECKING, Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..weights.checkpoint import PathLike
from .gravity import GravityInfo, is_auto, resolve_gravity
from .images import CameraLike, as_camera, image_array
from .plan import InferencePlan, PlanCache, forward_ratio, mask_digest, resolve_sampler

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["DepthAnyCamera", "DepthPrediction", "RUNTIMES"]

_PRECISIONS = ("auto", "fp32", "bf16", "fp16")
#: where the network runs: PyTorch, or the exported fixed-camera graph (:mod:`dac_models.export`)
RUNTIMES = ("torch", "onnx", "openvino")
_RESAMPLE = ("bilinear", "nearest")  # back-mapping modes (InferencePlan.to_image)


def _torch() -> Any:
    import torch

    return torch


@dataclasses.dataclass
class DepthPrediction:
    """Metric depth of one image, in the input image and in the ERP patch.

    Image-space arrays are NumPy float32 of the input size ``(H, W)``; invalid pixels hold 0.

    Attributes:
        range: ``(H, W)`` metric range (Euclidean distance along each pixel's ray), metres.
        z: ``(H, W)`` z-depth ``range * ray_z`` (0 where ``z_valid`` is False).
        valid: ``(H, W)`` bool: the pixel has a valid ray, lies inside the input ``mask`` (if
            any) and maps onto the predicted part of the patch.
        z_valid: ``valid & (ray_z > 0)`` (z is undefined for rays at or beyond 90 degrees).
        rays: ``(H, W, 3)`` unit rays of the camera (camera frame, zeros where invalid).
        erp_range: ``(h, w)`` metric range in the patch (the scaled network output on
            ``erp_support``, 0 elsewhere).
        erp_valid: ``(h, w)`` bool: patch pixels that show image content.
        erp_support: ``(h, w)`` bool: ``erp_valid`` grown by one pixel -- the part of
            ``erp_range`` that is mapped back (so border pixels of the image keep a value).
        patch: the patch camera of ``erp_range`` (gravity-aligned:
            ``R_erp_from_cam = R_x(pitch) @ R_z(roll)``).
        camera: the input camera.
        pitch: camera pitch used (radians).
        roll: camera roll used (radians).
        scale_factor: ``forward ERP height / canonical ERP height`` applied to the raw output.
        canonical_hw: size of the covering patch at the canonical ERP height.
        resample: ``"bilinear"`` or ``"nearest"``: the back-mapping mode
            (:func:`camgeo.erp_depth_to_image` with ``mode="valid_bilinear"`` / ``"nearest"``).
        frame: the :class:`~dac_models.infer.video.Frame` (index, name, RGB image) this
            prediction was made from, for :meth:`DepthAnyCamera.predict_video`; else ``None``.
        gravity: where :attr:`pitch` and :attr:`roll` came from
            (:class:`~dac_models.infer.gravity.GravityInfo`: given, estimated with ``"auto"``,
            smoothed over a sequence, or level after a failed estimate).
        temporal: in a sequence predicted with ``temporal=True``, the frame's
            :class:`~dac_models.infer.temporal.ScaleInfo` (the factor ``range``, ``z`` and
            ``erp_range`` were multiplied by, and how it was found); else ``None``.

    ``rays`` is the plan's cached array, shared by every prediction of that camera (read-only).
    :attr:`points` is computed on first access (most video uses never need it).
    """

    range: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    z_valid: np.ndarray
    rays: np.ndarray
    erp_range: np.ndarray
    erp_valid: np.ndarray
    erp_support: np.ndarray
    patch: Any
    camera: CameraModel
    pitch: float
    roll: float
    scale_factor: float
    canonical_hw: Tuple[int, int]
    resample: str = "bilinear"
    frame: Any = None
    gravity: Optional[GravityInfo] = None
    temporal: Any = None

    @functools.cached_property
    def points(self) -> np.ndarray:
        """``(H, W, 3)`` float32 3-D points ``rays * range`` in the camera frame (0 where invalid)."""
        return np.where(self.valid[..., None], self.rays * self.range[..., None], np.float32(0)).astype(np.float32)

    @property
    def depth(self) -> np.ndarray:
        """Alias of :attr:`range` (DAC's depth is range)."""
        return self.range

    @property
    def R_erp_from_cam(self) -> np.ndarray:
        """``R_x(pitch) @ R_z(roll)``: camera frame -> patch (gravity) frame."""
        import camgeo

        return np.asarray(camgeo.rotation_from_pitch_roll(self.pitch, self.roll))


def default_precision(device: Any) -> str:
    """What ``precision="auto"`` picks: ``"bf16"`` on a CPU with native bfloat16 (AVX512-BF16 / AMX), else ``"fp32"``.

    bf16 autocast on such CPUs runs the released ResNet-101 model about 1.5x faster with a depth
    difference far below the model's error (``docs/benchmarks.md``); without native support it is
    emulated and slower, and GPUs keep fp32 (pass ``precision="bf16"`` to choose it there).
    """
    torch = _torch()
    if torch.device(device).type != "cpu":
        return "fp32"
    try:
        native = bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # pragma: no cover - builds without oneDNN
        native = False
    return "bf16" if native else "fp32"


def _finite_angle(x: Any, name: str) -> float:
    from camgeo.backend import real_scalar

    v = real_scalar(x, name, "a number (radians)")
    if abs(v) > math.pi / 2 + 1e-12:
        raise ValueError(f"{name} must lie in [-pi/2, pi/2] radians, got {v!r} (degrees? use math.radians)")
    return v


def _level_view(pitch: float, roll: float) -> Any:
    """The :class:`camgeo.ErpView` of checked angles, kept for the next frames of the same pose (a video
    or a fixed camera builds it once, not per call).  Keyed with the angles' signs: ``-0.0`` and ``0.0``
    give rotations that differ in the sign of a zero, which can move a pixel across the ERP seam."""
    return _view_of(pitch, roll, math.copysign(1.0, pitch), math.copysign(1.0, roll))


@functools.lru_cache(maxsize=256)
def _view_of(pitch: float, roll: float, _pitch_sign: float, _roll_sign: float) -> Any:
    from camgeo.warping.view import ErpView

    return ErpView.from_angles(pitch=pitch, roll=roll)


def _paths(graphs: Any) -> List[Any]:
    """``graphs=``: ``None``, one path or a list of paths."""
    if graphs is None:
        return []
    return [graphs] if isinstance(graphs, (str, os.PathLike)) else list(graphs)


def _per_item(value: Any, n: int, name: str) -> List[Any]:
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ValueError(f"{name} has {len(value)} entries but there are {n} images")
        return list(value)
    return [value] * n


class DepthAnyCamera:
    """Zero-shot metric depth for any ``camgeo`` camera with a DAC model.

    Args:
        model_or_checkpoint: a model (``nn.Module`` with a :class:`~dac_models.DACConfig` as
            ``.config``, e.g. ``create_model("dac_tiny")``), or anything :func:`dac_models.load`
            takes: ``"default"`` (the shipped model), a released name (``"dac_resnet101.indoor"``,
            downloaded on first use), a checkpoint directory or file, an official ``.pt``.
        config: the :class:`~dac_models.DACConfig` of a model that has none.
        device: Torch device (default: CUDA when available, else CPU).
        precision: ``"auto"`` (default: :func:`default_precision` -- bf16 on CPUs with native
            bfloat16, else fp32), ``"fp32"``, ``"bf16"`` or ``"fp16"`` (autocast around the network
            only; the geometry is always float32).
        resolution: test-resolution rule, see :func:`forward_ratio`.
        resample: back-mapping of the ERP prediction: ``"bilinear"`` (valid-only bilinear) or
            ``"nearest"``.
        min_patch: smallest allowed side of the forward patch (default: the backbone's
            coarsest stride, 32 for most); a narrower FoV raises ``ValueError``.
        ema: load the EMA weights of a training checkpoint.
        plan_cache_size: how many :class:`InferencePlan` objects (one per camera, pitch, roll and
            mask) are kept, least recently used first out (default 4; 0 rebuilds every call).  A
            plan holds about 60 bytes per image pixel (120 MB for a 2 MP camera).
        sampler: ``"auto"`` (``cv2.remap`` on the CPU, ``grid_sample`` on a GPU), ``"cv2"`` or
            ``"torch"`` (``grid_sample`` with exact bilinear weights, also on the CPU).
        runtime: ``"torch"`` (default), ``"onnx"`` (onnxruntime) or ``"openvino"``: run the exported
            fixed-camera graph (:func:`dac_models.export_onnx`) instead of PyTorch -- one graph per
            camera, view (pitch, roll), mask and resolution, exported on first use (seconds) and
            kept (:class:`~dac_models.export.graph_runtime.GraphRuntime`); same :meth:`predict`
            and :class:`DepthPrediction`.  The graph runs on the CPU in fp32 (``"openvino"`` also
            ``precision="bf16"``) with ``sampler="torch"``; uint16 / float images are rounded to
            8 bits; ``pitch="auto"`` / ``roll="auto"`` are refused (a new view per image would be
            a new export per image).  ``model_or_checkpoint`` may then be a prebuilt ``.onnx`` file
            (no weights: only its camera and view are served).
        graphs: prebuilt fixed-camera ``.onnx`` files (a path or a list) served for their own
            camera, view and mask before any export (``runtime`` other than ``"torch"``).
        graph_dir: where exported graphs are written and found again (default: a temporary
            folder removed with the predictor; a fixed folder makes a second process skip the export).
        threads: intra-op threads of the onnxruntime / OpenVINO sessions (default: the runtime's choice).

    The model's call contract: ``model(image (B,3,h,w), lonlat (B,2,h,w), mask=(B,1,h,w))``
    returning ``{"depth": (B,1,h,w)}`` or a tensor (range at canonical scale).

    Example:
        >>> import camgeo, numpy as np, dac_models
        >>> from dac_models.infer import DepthAnyCamera
        >>> net = dac_models.create_model("dac_tiny")          # untrained, for illustration
        >>> dac = DepthAnyCamera(net, device="cpu")
        >>> cam = camgeo.Pinhole(width=64, height=48, fx=50, fy=50, cx=31.5, cy=23.5)
        >>> pred = dac.predict(np.zeros((48, 64, 3), np.uint8), cam)
        >>> pred.range.shape, pred.points.shape, pred.patch.model
        ((48, 64), (48, 64, 3), 'equirectangular')
    """

    def __init__(
        self,
        model_or_checkpoint: Any = "default",
        *,
        config: Any = None,
        device: Any = None,
        precision: str = "auto",
        resolution: Any = "train",
        resample: str = "bilinear",
        min_patch: Optional[int] = None,
        ema: bool = False,
        plan_cache_size: int = 4,
        sampler: str = "auto",
        runtime: str = "torch",
        graphs: Any = None,
        graph_dir: Any = None,
        threads: Optional[int] = None,
    ) -> None:
        torch = _torch()
        from ..config import DACConfig

        if runtime not in RUNTIMES:
            raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")
        self.runtime = runtime
        graph_meta = None
        if runtime != "torch" or graphs is not None or str(model_or_checkpoint).endswith(".onnx"):
            from ..export.graph_runtime import check_runtime_args

            graph_meta = check_runtime_args(runtime, model_or_checkpoint, graphs, device, sampler)
        if device is None:
            device = "cuda" if torch.cuda.is_available() and runtime == "torch" else "cpu"
        self.device = torch.device(device)
        if graph_meta is not None:  # a prebuilt graph and no weights
            model, self.source = None, os.fspath(model_or_checkpoint)
            config = DACConfig.from_dict(graph_meta["config"])
            resolution, resample, min_patch = (graph_meta["resolution"]["rule"], graph_meta["resample"],
                                               int(graph_meta["min_patch"]))
        else:
            model, self.source = self._load(model_or_checkpoint, ema)
        #: what was loaded (files, hub revision, checksums): a :class:`dac_models.weights.loading.LoadInfo` or ``None``
        self.load_info = getattr(model, "load_info", None)
        cfg = config if config is not None else getattr(model, "config", None)
        if not isinstance(cfg, DACConfig):
            raise TypeError("the model has no DACConfig: pass config=DACConfig(...) (erp_height, patch_size, "
                            "image_mean/std are needed for inference)")
        if precision not in _PRECISIONS:
            raise ValueError(f"precision must be one of {_PRECISIONS}, got {precision!r}")
        if resample not in _RESAMPLE:
            raise ValueError(f"resample must be 'bilinear' or 'nearest', got {resample!r}")
        forward_ratio((1, 1), (1, 1), resolution)  # validate the rule early
        self.config = cfg
        self.model: Any = None if model is None else model.to(self.device).eval()
        if precision == "auto":
            precision = default_precision(self.device) if runtime == "torch" else "fp32"
        self.precision = precision
        self.sampler = resolve_sampler("torch" if runtime != "torch" else sampler, self.device)
        self.resolution = resolution
        self.resample = resample
        if min_patch is None:
            info = getattr(model, "feature_info", None)
            strides = getattr(info, "strides", None)
            min_patch = int(max(strides)) if strides else 8
        self.min_patch = int(min_patch)
        self.name = getattr(cfg, "name", "dac")
        self.plans = PlanCache(plan_cache_size)
        self._norm_np = (np.asarray(cfg.image_mean, np.float32).reshape(3, 1, 1),
                         np.asarray(cfg.image_std, np.float32).reshape(3, 1, 1))
        self._norm = tuple(torch.from_numpy(a[None]).to(self.device) for a in self._norm_np)
        #: the exported graphs of a non-torch runtime (:class:`~dac_models.export.graph_runtime.GraphRuntime`), else None
        self.graphs: Any = None
        if runtime != "torch":
            from ..export.graph_runtime import GraphRuntime

            own = [] if graph_meta is None else [model_or_checkpoint]
            self.graphs = GraphRuntime.for_predictor(self, own + _paths(graphs), graph_dir=graph_dir,
                                                     cache_size=plan_cache_size, threads=threads,
                                                     weights=graph_meta is None)

    def _load(self, source: Any, ema: bool) -> Tuple[Any, str]:
        """``(model, source name)`` of ``model_or_checkpoint``."""
        torch = _torch()
        if isinstance(source, torch.nn.Module):
            return source, f"<{type(source).__name__}>"
        if isinstance(source, (str, os.PathLike)):
            from ..weights.loading import load

            return load(os.fspath(source), ema=ema, device=self.device), os.fspath(source)
        raise TypeError("model_or_checkpoint must be an nn.Module, a checkpoint path, a released name or "
                        f"'default', got {type(source).__name__}")

    @classmethod
    def default(cls, **kwargs: Any) -> DepthAnyCamera:
        """The shipped default model (``dac_models/weights/dac_r18_synthetic.safetensors``).

        Raises:
            DefaultWeightsMissingError: the weights have not been produced yet; the message
                gives the training command.
        """
        return cls("default", **kwargs)

    @classmethod
    def outdoor(cls, **kwargs: Any) -> DepthAnyCamera:
        """The shipped outdoor model (``dac_models/weights/dac_outdoor_synthetic.safetensors``: street
        scenes, range up to 80 m; the same as ``DepthAnyCamera("outdoor")``)."""
        return cls("outdoor", **kwargs)

    @classmethod
    def from_checkpoint(cls, path: PathLike, **kwargs: Any) -> DepthAnyCamera:
        """A predictor for a checkpoint (see :func:`dac_models.load`)."""
        return cls(os.fspath(path), **kwargs)

    # -------------------------------------------------------------- planning
    def plan(self, camera: CameraLike, pitch: float = 0.0, roll: float = 0.0, mask: Any = None, *,
             view: Optional[Any] = None) -> InferencePlan:
        """The :class:`InferencePlan` of ``camera`` (patch, resolution, metric factor and every map), cached.

        Plans are kept in :attr:`plans` (a :class:`PlanCache` of ``plan_cache_size`` entries),
        keyed by camera, view (pitch, roll), the mask's content, device, sampler, resampling, test
        resolution and smallest patch side: every input of a plan that a call or an attribute of the
        predictor can change.
        ``view`` (a :class:`camgeo.ErpView` without augmentation) may replace ``pitch`` / ``roll``.

        Raises:
            ValueError: the camera has no valid pixel, its FoV is too narrow for the model, or
                the mask does not have the camera's size.
        """
        return self._plan(as_camera(camera), self._view(pitch, roll, view), mask)

    def _view(self, pitch: Any, roll: Any, view: Optional[Any] = None) -> Any:
        """The camera's :class:`camgeo.ErpView`: checked once per call (one number each, in [-pi/2, pi/2])."""
        from camgeo.warping.view import ErpView

        if view is not None:
            view = ErpView.of(view, pitch=pitch, roll=roll)
            if view.batch_shape or not view.is_identity_augmentation or view.rotation_2d or view.yaw:
                raise ValueError("view must be one camera's pitch and roll (no batch, yaw or tangent-plane "
                                 "augmentation: the predictor chooses the patch and its scale)")
            return view
        return _level_view(_finite_angle(pitch, "pitch"), _finite_angle(roll, "roll"))

    def _plan(self, camera: CameraModel, view: Any, mask: Any) -> InferencePlan:
        """:meth:`plan` of a camera and a view already checked (the mask is checked by the plan)."""
        m = self._mask(mask)
        key = (camera, view, mask_digest(m), str(self.device), self.sampler, self.resample, self.resolution,
               self.min_patch)
        return self.plans.get(key, lambda: InferencePlan.create(
            camera, erp_height=int(self.config.erp_height), patch_size=self.config.patch_size,
            resolution=self.resolution, view=view, min_patch=self.min_patch, mask=m,
            device=self.device, sampler=self.sampler, resample=self.resample))

    # ------------------------------------------------------------ prediction
    def predict(
        self,
        image: Any,
        camera: Any,
        pitch: Any = 0.0,
        roll: Any = 0.0,
        mask: Any = None,
    ) -> Any:
        """Predict metric depth for one image (or a list of images).

        Args:
            image: ``(H, W, 3)`` uint8 / uint16 / float-in-[0, 1] NumPy RGB, a ``(3, H, W)``
                Torch tensor, an image file path, or a list of those (then a list comes back).
            camera: the image's ``camgeo`` camera (or a camera dict / file), or one per image.
            pitch: upward camera pitch in radians (gravity-aligned patch), or one per image;
                ``"auto"``: estimated from the image's straight lines (:func:`camgeo.estimate_gravity`;
                an image without usable lines warns and is taken as level, see
                :mod:`dac_models.infer.gravity`).
            roll: camera roll in radians, ``"auto"``, or one per image.
            mask: optional boolean ``(H, W)`` mask of usable pixels (e.g. a fisheye's image
                circle or the ego vehicle removed), or one per image.

        Returns:
            :class:`DepthPrediction` (a list for list input).
        """
        if isinstance(image, (list, tuple)):
            return self.predict_batch(image, camera, pitch=pitch, roll=roll, masks=mask)
        return self.predict_batch([image], [camera], pitch=[pitch], roll=[roll], masks=[mask])[0]

    __call__ = predict

    def predict_batch(
        self,
        images: Sequence[Any],
        cameras: Any,
        pitch: Any = 0.0,
        roll: Any = 0.0,
        masks: Any = None,
        batch_size: int = 8,
    ) -> List[DepthPrediction]:
        """Predict a list of images; items with equal patch sizes share network batches.

        Args:
            images: list of images (see :meth:`predict`).
            cameras: one camera for all, or one per image.
            pitch: radians or ``"auto"``, one value or one per image.
            roll: radians or ``"auto"``, one value or one per image.
            masks: ``None``, one mask, or one per image.
            batch_size: most images per network call.

        Returns:
            One :class:`DepthPrediction` per image, in order (:attr:`DepthPrediction.gravity` says
            where its angles came from).
        """
        n = len(images)
        if n == 0:
            return []
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size <= 0:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        cams = [as_camera(c, f" {i}") for i, c in enumerate(_per_item(cameras, n, "cameras"))]
        pitches = _per_item(pitch, n, "pitch")
        rolls = _per_item(roll, n, "roll")
        mlist = masks if isinstance(masks, (list, tuple)) else [masks] * n
        if len(mlist) != n:
            raise ValueError(f"masks has {len(mlist)} entries but there are {n} images")
        self._check_fixed_view(pitches, rolls)
        if any(map(is_auto, pitches)) or any(map(is_auto, rolls)):  # the images are read once, here
            images = [image_array(im, c, f"item {i}" if n > 1 else "") for i, (im, c) in enumerate(zip(images, cams))]
            infos = [resolve_gravity(im, c, p, r, mask=m, where=f" of item {i}" if n > 1 else "")
                     for i, (im, c, p, r, m) in enumerate(zip(images, cams, pitches, rolls, mlist))]
        else:
            infos = [GravityInfo(p, r) for p, r in zip(pitches, rolls)]
        plans = [self._plan(c, self._view(g.pitch, g.roll), m) for c, g, m in zip(cams, infos, mlist)]
        preds = self.predict_planned(images, cams, plans, batch_size=batch_size)
        for pred, g in zip(preds, infos):
            pred.gravity = dataclasses.replace(g, pitch=pred.pitch, roll=pred.roll)
        return preds

    def predict_planned(self, images: Sequence[Any], cameras: Sequence[Any], plans: Sequence[InferencePlan],
                        names: Optional[Sequence[str]] = None, batch_size: int = 8) -> List[DepthPrediction]:
        """Predict images whose plans are already known (what :meth:`predict_video` calls per chunk).

        Args:
            images: list of images (see :meth:`predict`).
            cameras: one camgeo camera per image.
            plans: one :class:`InferencePlan` per image (from :meth:`plan`).
            names: how errors name each image (default ``"item i"`` for several images).
            batch_size: most images per network call.
        """
        n = len(images)
        if names is None:
            names = [f"item {i}" if n > 1 else "" for i in range(n)]
        if self.graphs is not None:  # one fixed-camera graph per plan, batch 1
            return [self._from_graph(self.graphs.run(pl, img, self, nm), pl) for img, pl, nm in zip(images, plans, names)]
        erps = [self._network_input(pl, img, c, nm) for img, c, pl, nm in zip(images, cameras, plans, names)]
        groups: Dict[Tuple[int, int], List[int]] = {}
        for i, pl in enumerate(plans):
            groups.setdefault((pl.patch.height, pl.patch.width), []).append(i)
        raw: List[Any] = [None] * n
        for idx in groups.values():
            for s in range(0, len(idx), batch_size):
                chunk = idx[s:s + batch_size]
                out = self._forward([erps[i] for i in chunk], [plans[i] for i in chunk])
                for j, i in enumerate(chunk):
                    raw[i] = out[j]
        return [self._finish(raw[i], plans[i]) for i in range(n)]

    def predict_video(self, source: Any, camera: CameraLike, pitch: Any = 0.0, roll: Any = 0.0, mask: Any = None,
                      **kwargs: Any) -> Iterator[DepthPrediction]:
        """Predict every frame of a video, a folder, a glob or an iterable of images, one camera.

        The plan is built once and reused; see :func:`dac_models.infer.video.predict_video` for
        the sources and the keyword arguments (``batch_size``, ``shard``, ``progress``, ...).

        Yields:
            :class:`DepthPrediction` per frame, in order, with :attr:`DepthPrediction.frame` set.
        """
        from .video import predict_video

        self._check_fixed_view([pitch], [roll])
        return predict_video(self, source, camera, pitch=pitch, roll=roll, mask=mask, **kwargs)

    def _check_fixed_view(self, pitches: Sequence[Any], rolls: Sequence[Any]) -> None:
        """A graph runtime serves given views only: ``"auto"`` (a new view per image) is refused."""
        if self.runtime != "torch" and (any(map(is_auto, pitches)) or any(map(is_auto, rolls))):
            raise ValueError(f"runtime {self.runtime!r} cannot take pitch / roll 'auto': each estimated view is its "
                             "own graph (an export of seconds per image); estimate the angles once "
                             "(dac_models.infer.gravity.resolve_gravity or camgeo.estimate_gravity) and pass them, "
                             "or use runtime='torch'")

    def _mask(self, m: Any) -> Optional[np.ndarray]:
        """A mask as a NumPy bool array (its shape is checked once, by :meth:`InferencePlan.create`)."""
        if m is None:
            return None
        torch = _torch()
        a = m.detach().cpu().numpy() if isinstance(m, torch.Tensor) else np.asarray(m)
        return a.astype(bool)

    def _network_input(self, plan: InferencePlan, image: Any, camera: CameraModel, name: str) -> Any:
        """The normalised, masked ``(3, h, w)`` patch (NumPy for a cv2 plan, a device tensor otherwise)."""
        x = plan.warp_image(image_array(image, camera, name))
        if isinstance(x, np.ndarray):
            mean, std = self._norm_np
            return ((x - mean) / std) * plan.erp_masks(x)[0]
        mean, std = self._norm
        return ((x - mean[0]) / std[0]) * plan.erp_masks(x)[0]

    def _forward(self, erps: List[Any], plans: List[InferencePlan]) -> Any:
        torch = _torch()

        def batch(items: List[Any]) -> Any:
            ts = [torch.from_numpy(a) if isinstance(a, np.ndarray) else a for a in items]
            return (ts[0][None] if len(ts) == 1 else torch.stack(ts)).to(self.device)

        x = batch(erps).float()
        m = batch([p.erp_valid_t for p in plans])[:, None]
        lonlat = batch([p.lonlat for p in plans])
        dtype = {"bf16": torch.bfloat16, "fp16": torch.float16}.get(self.precision)
        with torch.no_grad():
            if dtype is not None:
                with torch.autocast(device_type=self.device.type, dtype=dtype):
                    out = self.model(x, lonlat, mask=m)
            else:
                out = self.model(x, lonlat, mask=m)
        depth = out["depth"] if isinstance(out, Mapping) else out
        if not isinstance(depth, torch.Tensor):
            raise TypeError(f"the model returned {type(depth).__name__}; expected a tensor or a dict with 'depth'")
        depth = depth.float()
        if depth.ndim == 4 and depth.shape[1] == 1:
            depth = depth[:, 0]
        b, _, h, w = x.shape
        if tuple(depth.shape) != (b, h, w):
            raise ValueError(f"the model returned depth of shape {tuple(depth.shape)} for input {(b, 3, h, w)}; "
                             f"expected {(b, 1, h, w)}")
        return depth

    def _from_graph(self, out: Any, plan: InferencePlan) -> DepthPrediction:
        """The :class:`DepthPrediction` of a graph's outputs (image- and patch-side) and the plan it holds."""
        return DepthPrediction(
            range=out.range, z=out.z, valid=out.valid, z_valid=out.z_valid, rays=plan.rays, erp_range=out.erp_range,
            erp_valid=plan.erp_valid.copy(), erp_support=out.erp_support, patch=plan.patch, camera=plan.camera,
            pitch=plan.pitch, roll=plan.roll, scale_factor=plan.scale, canonical_hw=plan.canonical_hw,
            resample=plan.resample)

    def _finish(self, depth: Any, plan: InferencePlan) -> DepthPrediction:
        from camgeo.backend import namespace, to_numpy

        d = depth.detach().cpu().numpy() if plan.sampler == "cv2" else depth
        xp = namespace(d)
        valid, support = plan.erp_masks(d)
        ok = xp.isfinite(d) & (d > 0)
        bad = int(xp.sum(valid & ~ok))
        if bad:
            warnings.warn(f"the model predicted {bad} non-finite or non-positive depths inside the image; "
                          "those pixels are reported invalid", RuntimeWarning, stacklevel=3)
        if bool(xp.any(support & ~ok)):
            support = support & ok
        erp = xp.where(support, d * plan.scale, xp.zeros_like(d))
        rng, v = plan.to_image(erp, support)
        erp_np = to_numpy(erp)
        return DepthPrediction(
            range=rng, z=rng * plan.z_factor, valid=v, z_valid=v & plan.z_valid, rays=plan.rays,
            erp_range=erp_np.astype(np.float32, copy=False),
            erp_valid=plan.erp_valid.copy(),
            erp_support=np.array(to_numpy(support), dtype=bool),
            patch=plan.patch, camera=plan.camera, pitch=plan.pitch, roll=plan.roll, scale_factor=plan.scale,
            canonical_hw=plan.canonical_hw, resample=self.resample,
        )

    def __repr__(self) -> str:
        rt = "" if self.runtime == "torch" else f", runtime={self.runtime!r}"
        return (f"DepthAnyCamera({self.name!r}, source={self.source!r}, device={str(self.device)!r}{rt}, "
                f"precision={self.precision!r}, erp_height={self.config.erp_height}, "
                f"patch_size={self.config.patch_size})")
