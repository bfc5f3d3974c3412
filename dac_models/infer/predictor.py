"""The predictor: :class:`DepthAnyCamera` and what it returns, :class:`DepthPrediction`."""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections import OrderedDict
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..checkpoint import PathLike
from .images import as_camera, image_tensor
from .plan import InferencePlan, forward_ratio

__all__ = ["DepthAnyCamera", "DepthPrediction"]

_PRECISIONS = ("fp32", "bf16", "fp16")
_RESAMPLE = {"bilinear": "valid_bilinear", "nearest": "nearest"}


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
        points: ``(H, W, 3)`` 3-D points ``rays * range`` in the camera frame.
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
    """

    range: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    z_valid: np.ndarray
    rays: np.ndarray
    points: np.ndarray
    erp_range: np.ndarray
    erp_valid: np.ndarray
    erp_support: np.ndarray
    patch: Any
    camera: Any
    pitch: float
    roll: float
    scale_factor: float
    canonical_hw: Tuple[int, int]
    resample: str = "bilinear"

    @property
    def depth(self) -> np.ndarray:
        """Alias of :attr:`range` (DAC's depth is range)."""
        return self.range

    @property
    def R_erp_from_cam(self) -> np.ndarray:
        """``R_x(pitch) @ R_z(roll)``: camera frame -> patch (gravity) frame."""
        import camgeo

        return np.asarray(camgeo.rotation_from_pitch_roll(self.pitch, self.roll))


def _finite_angle(x: Any, name: str) -> float:
    from camgeo.backend import real_scalar

    v = real_scalar(x, name, "a number (radians)")
    if abs(v) > math.pi / 2 + 1e-12:
        raise ValueError(f"{name} must lie in [-pi/2, pi/2] radians, got {v!r} (degrees? use math.radians)")
    return v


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
        precision: ``"fp32"``, ``"bf16"`` or ``"fp16"`` (autocast around the network only).
        resolution: test-resolution rule, see :func:`forward_ratio`.
        resample: back-mapping of the ERP prediction: ``"bilinear"`` (valid-only bilinear) or
            ``"nearest"``.
        min_patch: smallest allowed side of the forward patch (default: the backbone's
            coarsest stride, 32 for most); a narrower FoV raises ``ValueError``.
        ema: load the EMA weights of a training checkpoint.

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
        precision: str = "fp32",
        resolution: Any = "train",
        resample: str = "bilinear",
        min_patch: Optional[int] = None,
        ema: bool = False,
    ) -> None:
        torch = _torch()
        from ..config import DACConfig

        if device is None:
            device = "cuda" if torch.cuda.is_available() else "cpu"
        self.device = torch.device(device)
        if isinstance(model_or_checkpoint, torch.nn.Module):
            model = model_or_checkpoint
            self.source = f"<{type(model).__name__}>"
        elif isinstance(model_or_checkpoint, (str, os.PathLike)):
            from ..loading import load

            self.source = os.fspath(model_or_checkpoint)
            model = load(self.source, ema=ema, device=self.device)
        else:
            raise TypeError("model_or_checkpoint must be an nn.Module, a checkpoint path, a released name or "
                            f"'default', got {type(model_or_checkpoint).__name__}")
        #: what was loaded (files, hub revision, checksums): a :class:`dac_models.loading.LoadInfo` or ``None``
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
        self.model = model.to(self.device).eval()
        self.precision = precision
        self.resolution = resolution
        self.resample = resample
        if min_patch is None:
            info = getattr(model, "feature_info", None)
            strides = getattr(info, "strides", None)
            min_patch = int(max(strides)) if strides else 8
        self.min_patch = int(min_patch)
        self.name = getattr(cfg, "name", "dac")
        self._plans: OrderedDict[Any, InferencePlan] = OrderedDict()
        self._rays: OrderedDict[Any, Tuple[np.ndarray, np.ndarray]] = OrderedDict()

    @classmethod
    def default(cls, **kwargs: Any) -> DepthAnyCamera:
        """The shipped default model (``dac_models/weights/dac_r18_synthetic.safetensors``).

        Raises:
            DefaultWeightsMissingError: the weights have not been produced yet; the message
                gives the training command.
        """
        return cls("default", **kwargs)

    @classmethod
    def from_checkpoint(cls, path: PathLike, **kwargs: Any) -> DepthAnyCamera:
        """A predictor for a checkpoint (see :func:`dac_models.load`)."""
        return cls(os.fspath(path), **kwargs)

    # -------------------------------------------------------------- planning
    def plan(self, camera: Any, pitch: float = 0.0, roll: float = 0.0) -> InferencePlan:
        """The forward patch, resolution and metric factor for ``camera`` (cached).

        Raises:
            ValueError: the camera has no valid pixel, or its FoV is too narrow for the model.
        """
        from camgeo.erp import patch_for_camera

        camera = as_camera(camera)
        pitch = _finite_angle(pitch, "pitch")
        roll = _finite_angle(roll, "roll")
        key = (camera, pitch, roll)
        hit = self._plans.get(key)
        if hit is not None:
            self._plans.move_to_end(key)
            return hit
        hc_erp = int(self.config.erp_height)
        try:
            canon = patch_for_camera(camera, erp_height=hc_erp, pitch=pitch, roll=roll)
        except ValueError as exc:
            raise ValueError(f"cannot build an ERP patch for {camera!r}: {exc}") from exc
        r = forward_ratio((canon.height, canon.width), self.config.patch_size, self.resolution,
                          image_hw=(camera.height, camera.width))
        hf_erp = max(1, int(round(r * hc_erp)))
        patch = patch_for_camera(camera, erp_height=hf_erp, pitch=pitch, roll=roll)
        if min(patch.height, patch.width) < self.min_patch:
            raise ValueError(
                f"the camera's field of view is too narrow for this model: it covers only {canon.height}x"
                f"{canon.width} px of the model's canonical ERP (height {hc_erp}, "
                f"{math.degrees(math.pi / hc_erp):.3g} deg/px), but the network needs at least "
                f"{self.min_patch} px per side; running it would need upsampling beyond the resolution it was "
                "trained for"
            )
        plan = InferencePlan(patch, (canon.height, canon.width), hc_erp, hf_erp, hf_erp / hc_erp, pitch, roll)
        self._plans[key] = plan
        if len(self._plans) > 64:
            self._plans.popitem(last=False)
        return plan

    def _camera_rays(self, camera: Any) -> Tuple[np.ndarray, np.ndarray]:
        hit = self._rays.get(camera)
        if hit is None:
            rays, ok = camera.rays()
            hit = (np.asarray(rays, dtype=np.float32), np.asarray(ok, dtype=bool))
            self._rays[camera] = hit
            if len(self._rays) > 16:
                self._rays.popitem(last=False)
        return hit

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
            pitch: upward camera pitch in radians (gravity-aligned patch), or one per image.
            roll: camera roll in radians, or one per image.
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
            pitch: radians, one value or one per image.
            roll: radians, one value or one per image.
            masks: ``None``, one mask, or one per image.
            batch_size: most images per network call.

        Returns:
            One :class:`DepthPrediction` per image, in order.
        """
        torch = _torch()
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
        plans = [self.plan(c, p, r) for c, p, r in zip(cams, pitches, rolls)]
        tensors = [image_tensor(img, c, str(i) if n > 1 else "") for i, (img, c) in enumerate(zip(images, cams))]
        mks = [self._mask(m, c, i) for i, (m, c) in enumerate(zip(mlist, cams))]
        # warp every image into its forward patch
        erps, valids = [], []
        from camgeo.erp import image_to_erp

        with torch.no_grad():
            for t, c, pl, m in zip(tensors, cams, plans, mks):
                erp, v = image_to_erp(t.to(self.device), c, pl.patch, pl.pitch, pl.roll, mask=m)
                erps.append(erp)
                valids.append(v.to(self.device))
        groups: Dict[Tuple[int, int], List[int]] = {}
        for i, pl in enumerate(plans):
            groups.setdefault((pl.patch.height, pl.patch.width), []).append(i)
        raw: List[Any] = [None] * n
        for idx in groups.values():
            for s in range(0, len(idx), batch_size):
                chunk = idx[s:s + batch_size]
                out = self._forward([erps[i] for i in chunk], [valids[i] for i in chunk],
                                    [plans[i].patch for i in chunk])
                for j, i in enumerate(chunk):
                    raw[i] = out[j]
        return [self._finish(raw[i], valids[i], plans[i], cams[i], mks[i]) for i in range(n)]

    def _mask(self, m: Any, camera: Any, i: int) -> Any:
        if m is None:
            return None
        torch = _torch()
        a = m.detach().cpu().numpy() if isinstance(m, torch.Tensor) else np.asarray(m)
        if a.shape != (camera.height, camera.width):
            raise ValueError(f"mask {i} has shape {a.shape} but the camera is {camera.height}x{camera.width} (HxW)")
        return torch.as_tensor(a.astype(bool), device=self.device)

    def _forward(self, erps: List[Any], valids: List[Any], patches: List[Any]) -> Any:
        torch = _torch()
        cfg = self.config
        x = torch.stack(erps).float()
        m = torch.stack(valids)[:, None]
        mean = torch.tensor(cfg.image_mean, dtype=torch.float32, device=self.device).view(1, 3, 1, 1)
        std = torch.tensor(cfg.image_std, dtype=torch.float32, device=self.device).view(1, 3, 1, 1)
        x = ((x - mean) / std) * m.float()
        like = torch.zeros((), dtype=torch.float32, device=self.device)
        lonlat = torch.stack([torch.stack(p.lonlat_grid(like)) for p in patches]).float()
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

    def _finish(self, depth: Any, valid: Any, plan: InferencePlan, camera: Any, mask: Any) -> DepthPrediction:
        torch = _torch()
        import torch.nn.functional as F

        from camgeo.erp import erp_depth_to_image

        ok = torch.isfinite(depth) & (depth > 0)
        bad = int((valid & ~ok).sum())
        if bad:
            warnings.warn(f"the model predicted {bad} non-finite or non-positive depths inside the image; "
                          "those pixels are reported invalid", RuntimeWarning, stacklevel=3)
        support = F.max_pool2d(valid[None, None].float(), 3, stride=1, padding=1)[0, 0] > 0
        support = support & ok
        erp = torch.where(support, depth * plan.scale, torch.zeros_like(depth))
        rng, v = erp_depth_to_image(erp, plan.patch, camera, plan.pitch, plan.roll,
                                    mode=_RESAMPLE[self.resample], mask=support)
        if mask is not None:
            v = v & mask
        rng = torch.where(v, rng, torch.zeros_like(rng))
        rng_np = rng.detach().cpu().numpy().astype(np.float32)
        v_np = v.detach().cpu().numpy().astype(bool)
        rays, ray_ok = self._camera_rays(camera)
        v_np &= ray_ok
        rng_np = np.where(v_np, rng_np, np.float32(0))
        z_valid = v_np & (rays[..., 2] > 0)
        z = np.where(z_valid, rng_np * rays[..., 2], np.float32(0)).astype(np.float32)
        points = np.where(v_np[..., None], rays * rng_np[..., None], np.float32(0)).astype(np.float32)
        return DepthPrediction(
            range=rng_np, z=z, valid=v_np, z_valid=z_valid, rays=rays, points=points,
            erp_range=erp.detach().cpu().numpy().astype(np.float32),
            erp_valid=valid.detach().cpu().numpy().astype(bool),
            erp_support=support.detach().cpu().numpy().astype(bool),
            patch=plan.patch, camera=camera, pitch=plan.pitch, roll=plan.roll, scale_factor=plan.scale,
            canonical_hw=plan.canonical_hw, resample=self.resample,
        )

    def __repr__(self) -> str:
        return (f"DepthAnyCamera({self.name!r}, source={self.source!r}, device={str(self.device)!r}, "
                f"precision={self.precision!r}, erp_height={self.config.erp_height}, "
                f"patch_size={self.config.patch_size})")
