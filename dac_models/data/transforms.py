"""DAC training transforms: any :class:`~dac_models.data.Sample` -> network-ready tensors.

Two pipelines, each step switchable for ablations:

* :class:`DACTransform` -- the Depth Any Camera pipeline.  One exact warp
  (``camgeo.image_to_erp`` / ``camgeo.depth_to_erp``) puts the image into a fixed-size
  ERP patch of the canonical full ERP (paper: height 1400, patch 500x700):

  1. **pitch-aware conversion**: ``R_erp_from_cam = R_x(pitch) R_z(roll)`` from the
     sample's gravity rotation, the patch centred at latitude ``-pitch``;
  2. **pitch / roll (/ yaw) augmentation**: uniform offsets added to those angles
     (paper: pitch +-10 deg, roll +-10 deg indoor; +-15 / +-5 outdoor);
  3. **FoV alignment**: tangent-plane scale ``s_fov = FoV_v(camera) / FoV_v(patch) * 1.2``
     (``camgeo.fov_alignment_scale``) so every camera fills about 1/1.2 of the patch
     height;
  4. **random scale** ``z`` (content magnified ``z`` times, paper: ``z ~ U(0.8, 1.2)``),
     realised exactly as the tangent-plane scale ``s = s_fov / z`` (the official code
     zooms the ERP image afterwards, an approximation off the patch centre);
  5. depth follows the image: the label is ``s * range`` (``camgeo.depth_to_erp``);
  6. **horizontal flip** of the patch (exact: the patch is symmetric about its
     centre longitude, so it is the view of the mirrored scene);
  7. **colour jitter** (brightness, contrast, saturation, gamma, hue; official
     factors ``10 ** U(-a, a)``) on the patch, invalid pixels kept black.

  Steps 4 and 7 follow the official op selection (``transform_train``): 1-4 ops
  (probabilities 0.3/0.4/0.2/0.1) drawn without replacement from ``identity``,
  the colour ops and ``scale`` by their weights; the flip is separate (p = 0.5).

* :class:`PerspectiveTransform` -- the Metric3D-style baseline of the paper
  (``train_persp.py``): the image is resized to fit the network input (letterboxed
  with zero padding) and its depth label becomes the canonical-camera depth
  ``d * f_cano / f'`` (``f'`` the focal after resizing and zooming; f_cano 519 indoor,
  720 outdoor as in the official outdoor configs, 721 in the KITTI calibration).

Both emit a dict of tensors that ``torch.utils.data.default_collate`` batches:
``image`` (3, h, w) float32 RGB in [0, 1] (not normalised: the trainer applies the
model's mean/std), ``depth`` (1, h, w) float32 label, ``mask`` (1, h, w) bool
(supervised pixels), ``valid`` (1, h, w) bool (pixels with image content, the
model's attention mask), ``scale`` (float32 scalar, ``label = scale * metric depth``
so ``metric = prediction / scale``) and, for DAC, ``lonlat`` (2, h, w) float32
(longitude, latitude of every pixel) plus the angles used.

:func:`resize_batch` is the multi-resolution step of the official training loop
(``scripts/train_dac.py``): the batch is resized by ``ratio`` (image bilinear with
``align_corners=True``, depth and masks nearest) and the **depth is divided by the
ratio** (a model with a fixed angular resolution sees the coarser patch as a patch of
nearer content); lat/lon keep their first/last values (the official ``lat_range`` /
``long_range`` are not changed).  The official loop averages the losses of the
resolutions (``loss / len(multi_reso_ratios)``).

Randomness comes only from the ``rng`` argument (a ``numpy.random.Generator``), so a
sample's augmentation is a pure function of the seed the trainer derives from
``(seed, sample counter)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np

from camgeo.cameras.base import CameraModel
from camgeo.cameras.equirectangular import Equirectangular
from camgeo.warping.view import ErpView

from .._typed import from_mapping, positive_int_pair
from .augment import _FORCEABLE, ColorJitterConfig, Draw, _nonneg
from .color import color_jitter

__all__ = [
    "Draw",
    "DACTransform",
    "DACTransformConfig",
    "PerspectiveTransform",
    "PerspectiveTransformConfig",
    "ColorJitterConfig",
    "resize_batch",
    "build_transform",
    "color_jitter",
]

_pair_int = positive_int_pair


def _image01(sample: Any) -> np.ndarray:
    img = sample.image
    return img.astype(np.float32) / 255.0 if img.dtype == np.uint8 else img.astype(np.float32)


def _to_tensors(out: Dict[str, Any]) -> Dict[str, Any]:
    import torch

    res: Dict[str, Any] = {}
    for k, v in out.items():
        if isinstance(v, np.ndarray):
            if v.ndim == 3 and k in ("image", "lonlat"):  # HWC -> CHW
                v = np.ascontiguousarray(v.transpose(2, 0, 1))
            elif v.ndim == 2:
                v = v[None]
            res[k] = torch.from_numpy(np.ascontiguousarray(v))
        elif isinstance(v, (bool, np.bool_)):
            res[k] = torch.tensor(bool(v))
        else:
            res[k] = torch.tensor(float(v), dtype=torch.float32)
    return res


# ===================================================================== DAC
@dataclass(frozen=True)
class DACTransformConfig:
    """Settings of :class:`DACTransform` (official names in brackets).

    Attributes:
        erp_height: height of the canonical full ERP (``erp_height``, paper 1400).
        patch_size: ``(h, w)`` of the ERP patch (``crop_size``, paper 500x700 indoor,
            450x600 outdoor).
        pitch_aware: use the sample's gravity pitch / roll (False: treat every camera
            as level, the ablation "w/o pitch-aware").
        pitch_aug_deg: pitch augmentation amplitude (``phi_aug_deg``).
        roll_aug_deg: roll augmentation amplitude (``roll_aug_deg``).
        yaw_aug_deg: longitude augmentation amplitude (``theta_aug_deg``, 0 in DAC).
        fov_align: FoV alignment (``fov_align``).
        fov_margin: margin of the alignment (1.2 in the official loaders).
        fov_axis: ``"vertical"`` (official), ``"horizontal"`` or ``"max"``.
        hflip: horizontal flip probability (0.5).
        color: colour jitter and random scale (:class:`ColorJitterConfig`);
            ``None`` disables both.
        min_depth: smallest supervised metric depth (0.01 m).
        max_depth: largest supervised metric depth (default: the sample's cap).
        depth_mode: ``"nearest"`` (official) or ``"valid_bilinear"``.
        augment: False turns every random step off (validation / test).
    """

    erp_height: int = 1400
    patch_size: Tuple[int, int] = (500, 700)
    pitch_aware: bool = True
    pitch_aug_deg: float = 10.0
    roll_aug_deg: float = 10.0
    yaw_aug_deg: float = 0.0
    fov_align: bool = True
    fov_margin: float = 1.2
    fov_axis: str = "vertical"
    hflip: float = 0.5
    color: Optional[ColorJitterConfig] = field(default_factory=ColorJitterConfig)
    min_depth: float = 0.01
    max_depth: Optional[float] = None
    depth_mode: str = "nearest"
    augment: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.erp_height, bool) or int(self.erp_height) != self.erp_height or self.erp_height <= 0:
            raise ValueError(f"erp_height must be a positive int, got {self.erp_height!r}")
        object.__setattr__(self, "erp_height", int(self.erp_height))
        object.__setattr__(self, "patch_size", _pair_int(self.patch_size, "patch_size"))
        for k in ("pitch_aug_deg", "roll_aug_deg", "yaw_aug_deg"):
            object.__setattr__(self, k, _nonneg(getattr(self, k), k))
        if not (math.isfinite(float(self.fov_margin)) and self.fov_margin > 0):
            raise ValueError(f"fov_margin must be > 0, got {self.fov_margin!r}")
        if self.fov_axis not in ("vertical", "horizontal", "max"):
            raise ValueError(f"fov_axis must be 'vertical', 'horizontal' or 'max', got {self.fov_axis!r}")
        if not 0 <= float(self.hflip) <= 1:
            raise ValueError(f"hflip must be a probability, got {self.hflip!r}")
        if isinstance(self.color, Mapping):
            object.__setattr__(self, "color", from_mapping(ColorJitterConfig, self.color, "color"))
        elif self.color is not None and not isinstance(self.color, ColorJitterConfig):
            raise TypeError(f"color must be a mapping, ColorJitterConfig or None, got {type(self.color).__name__}")
        if self.depth_mode not in ("nearest", "valid_bilinear"):
            raise ValueError(f"depth_mode must be 'nearest' or 'valid_bilinear', got {self.depth_mode!r}")
        _nonneg(self.min_depth, "min_depth")
        if self.max_depth is not None and not float(self.max_depth) > self.min_depth:
            raise ValueError(f"max_depth must exceed min_depth, got {self.max_depth!r}")

    @classmethod
    def from_dict(cls, data: Optional[Mapping[str, Any]]) -> DACTransformConfig:
        """Build from a mapping; unknown keys raise ``ValueError``."""
        return from_mapping(cls, data, "transform")


class DACTransform:
    """The DAC training pipeline (see the module docstring).

    Call as ``transform(sample, rng)``; ``rng`` may be omitted when augmentation is off.
    Fixed values for any random draw can be forced with ``params`` (tests, ablations):
    ``pitch``, ``roll``, ``yaw`` (radians, the totals used), ``zoom``, ``flip``,
    ``color`` (an ops dict).

    Args:
        config: :class:`DACTransformConfig` or a mapping of its fields.
        as_tensors: return Torch tensors (default) or NumPy arrays (HWC / HW).
    """

    def __init__(self, config: Any = None, as_tensors: bool = True) -> None:
        self.config = DACTransformConfig.from_dict(config) if not isinstance(config, DACTransformConfig) else config
        self.as_tensors = bool(as_tensors)

    def patch(self, lat: float = 0.0, lon: float = 0.0) -> Equirectangular:
        """The ERP patch camera centred at ``(lon, lat)``."""
        h, w = self.config.patch_size
        return Equirectangular.patch(self.config.erp_height, h, w, lat=lat, lon=lon)

    def draw(self, sample: Any, rng: Optional[np.random.Generator]) -> Draw:
        """The geometric and photometric parameters for ``sample`` (no image work)."""
        c = self.config
        if not c.augment:
            return self.draw_fixed(sample)
        pitch, roll = _yaw_pitch_roll(sample)[1:] if c.pitch_aware else (0.0, 0.0)
        if rng is None:
            raise ValueError("rng (a numpy Generator) is required when augment=True")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        pitch = pitch + math.radians(rng.uniform(-c.pitch_aug_deg, c.pitch_aug_deg))
        roll = roll + math.radians(rng.uniform(-c.roll_aug_deg, c.roll_aug_deg))
        yaw = math.radians(rng.uniform(-c.yaw_aug_deg, c.yaw_aug_deg))
        pitch = float(np.clip(pitch, -math.pi / 2, math.pi / 2))
        flip = bool(rng.uniform() < c.hflip)
        zoom, color = 1.0, {}
        if c.color is not None:
            color = c.color.draw(rng)
            zoom = float(color.pop("scale", 1.0))
        return Draw(ErpView.from_angles(pitch=pitch, roll=roll, yaw=yaw), zoom, flip, color)

    def __call__(self, sample: Any, rng: Optional[np.random.Generator] = None, **params: Any) -> Dict[str, Any]:
        """Transform one sample.

        Args:
            sample: a :class:`~dac_models.data.Sample`.
            rng: NumPy ``Generator`` for the random draws.
            **params: forced values (see the class docstring).

        Returns:
            dict: ``image``, ``depth``, ``mask``, ``valid``, ``lonlat``, ``scale``,
            ``fov_scale``, ``zoom``, ``pitch``, ``roll``, ``yaw``, ``flip``.
        """
        from camgeo.erp import depth_to_erp, image_to_erp

        c = self.config
        d = self.draw(sample, rng) if c.augment and not set(_FORCEABLE) <= set(params) else self.draw_fixed(sample)
        d = d.forced(params) if params else d
        assert d.view is not None
        pitch, roll, yaw, zoom = d.view.pitch, d.view.roll, d.view.yaw, d.zoom
        patch, fov_scale, scale = self.plan(sample.camera, d)
        s = sample.to_range()
        depth_mask = s.mask(c.min_depth, c.max_depth)
        # the patch sits at longitude ``yaw``: the camera is turned by R_y(yaw) R_x(pitch) R_z(roll)
        view = d.view.replace(scale=scale)
        img, valid = image_to_erp(_image01(s), s.camera, patch, view=view)
        depth, dvalid = depth_to_erp(np.where(depth_mask, s.depth, 0).astype(np.float32), s.camera, patch,
                                     kind="range", mode=c.depth_mode, mask=depth_mask, view=view)
        depth, dvalid = np.asarray(depth, dtype=np.float32), np.asarray(dvalid)
        lon, lat = patch.lonlat_grid()
        lonlat = np.stack([lon, lat], axis=-1).astype(np.float32)
        out = _finish(img, valid, depth, dvalid, d)
        out.update({
            "lonlat": lonlat,
            "scale": scale,
            "fov_scale": fov_scale,
            "zoom": zoom,
            "pitch": pitch,
            "roll": roll,
            "yaw": yaw,
        })
        return _to_tensors(out) if self.as_tensors else out

    def plan(self, camera: CameraModel, draw: Draw) -> Tuple[Equirectangular, float, float]:
        """``(patch, fov_scale, scale)`` of a sample drawn as ``draw``: the patch at ``(-pitch, yaw)``,
        the FoV-alignment factor and the tangent-plane scale ``fov_scale / zoom``."""
        from camgeo.erp import fov_alignment_scale

        c = self.config
        if draw.view is None:
            raise ValueError("a DAC draw needs a view (the perspective baseline's draws have none)")
        zoom = draw.zoom
        patch = self.patch(lat=-draw.view.pitch, lon=draw.view.yaw)
        fov_scale = fov_alignment_scale(camera, patch, c.fov_axis, c.fov_margin) if c.fov_align else 1.0
        return patch, fov_scale, fov_scale / zoom

    def batch(self, samples: Any, rng: Any = None, device: Any = None) -> Dict[str, Any]:
        """Transform a batch of samples of any cameras in one warp (on ``device``, CPU or GPU).

        Equals collating ``[self(s, rng) for s in samples]`` (same draws from ``rng``, one
        generator used in order or one per sample) to float rounding; see
        :mod:`dac_models.batch_transform`.
        """
        from .batch_transform import transform_batch

        return transform_batch(self, samples, rng, device)

    def draw_fixed(self, sample: Any) -> Draw:
        """The non-random parameters (augmentation off)."""
        c = self.config
        pitch, roll = (_yaw_pitch_roll(sample)[1:] if c.pitch_aware else (0.0, 0.0))
        return Draw(ErpView.from_angles(pitch=pitch, roll=roll))


def _yaw_pitch_roll(sample: Any) -> Tuple[float, float, float]:
    from dac_models.data.sample import yaw_pitch_roll_from_rotation

    return yaw_pitch_roll_from_rotation(sample.R_gravity_from_cam)


# ============================================================= perspective
@dataclass(frozen=True)
class PerspectiveTransformConfig:
    """Settings of :class:`PerspectiveTransform` (the Metric3D-style baseline).

    Attributes:
        input_size: ``(h, w)`` network input (``fwd_sz``, 500x700 in the official configs).
        f_cano: canonical focal length in pixels (``tgt_f``: 519 indoor, 720/721 outdoor).
        hflip: horizontal flip probability.
        color: colour jitter and random scale (:class:`ColorJitterConfig`), ``None`` off.
        depth_kind: label kind, ``"range"`` (the official baseline trains on the
            Euclidean Omnidata depth) or ``"z"`` (Metric3D proper).
        min_depth: smallest supervised metric depth.
        max_depth: largest supervised metric depth (default: the sample's cap).
        augment: False turns every random step off.
    """

    input_size: Tuple[int, int] = (500, 700)
    f_cano: float = 519.0
    hflip: float = 0.5
    color: Optional[ColorJitterConfig] = field(default_factory=ColorJitterConfig)
    depth_kind: str = "range"
    min_depth: float = 0.01
    max_depth: Optional[float] = None
    augment: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "input_size", _pair_int(self.input_size, "input_size"))
        if not (math.isfinite(float(self.f_cano)) and self.f_cano > 0):
            raise ValueError(f"f_cano must be > 0, got {self.f_cano!r}")
        if not 0 <= float(self.hflip) <= 1:
            raise ValueError(f"hflip must be a probability, got {self.hflip!r}")
        if isinstance(self.color, Mapping):
            object.__setattr__(self, "color", from_mapping(ColorJitterConfig, self.color, "color"))
        if self.depth_kind not in ("range", "z"):
            raise ValueError(f"depth_kind must be 'range' or 'z', got {self.depth_kind!r}")

    @classmethod
    def from_dict(cls, data: Optional[Mapping[str, Any]]) -> PerspectiveTransformConfig:
        """Build from a mapping; unknown keys raise ``ValueError``."""
        return from_mapping(cls, data, "transform")


class PerspectiveTransform:
    """Metric3D-style canonical-camera pipeline (the paper's perspective baseline).

    The image is resized by ``r = min(h / H, w / W)`` and centred in the ``(h, w)``
    input with zero padding (``resize_for_input``), then zoomed by the random scale
    ``z`` about the input centre.  All of it is one change of the camera's intrinsics
    (``f' = f r z``), applied by one ``camgeo.warp`` (exact for every model).  The depth
    label is ``d * f_cano / f'_x`` (``scale = f_cano / f'_x``).

    Args:
        config: :class:`PerspectiveTransformConfig` or a mapping.
        as_tensors: return Torch tensors (default) or NumPy arrays.
    """

    def __init__(self, config: Any = None, as_tensors: bool = True) -> None:
        self.config = (PerspectiveTransformConfig.from_dict(config)
                       if not isinstance(config, PerspectiveTransformConfig) else config)
        self.as_tensors = bool(as_tensors)

    def input_camera(self, camera: CameraModel, zoom: float = 1.0) -> CameraModel:
        """The camera of the network input for ``camera`` and zoom ``zoom``."""
        h, w = self.config.input_size
        r = min(h / camera.height, w / camera.width)
        rh, rw = int(r * camera.height), int(r * camera.width)
        top, left = (h - rh) // 2, (w - rw) // 2
        p = camera.params
        fx, fy = p["fx"] * r, p["fy"] * r
        cx, cy = (p["cx"] + 0.5) * r - 0.5 + left, (p["cy"] + 0.5) * r - 0.5 + top
        ccx, ccy = (w - 1) / 2, (h - 1) / 2
        return camera.replace(width=w, height=h, fx=fx * zoom, fy=fy * zoom,
                              cx=ccx + (cx - ccx) * zoom, cy=ccy + (cy - ccy) * zoom)

    def __call__(self, sample: Any, rng: Optional[np.random.Generator] = None, **params: Any) -> Dict[str, Any]:
        """Transform one sample (forced values: ``zoom``, ``flip``, ``color``).

        Returns:
            dict: ``image``, ``depth``, ``mask``, ``valid``, ``scale``, ``zoom``, ``flip``.
        """
        from camgeo.warping import warp, warp_depth

        c = self.config
        unknown = set(params) - {"zoom", "flip", "color"}
        if unknown:
            raise ValueError(f"unknown forced parameter(s) {sorted(unknown)}")
        drawn = Draw()
        if c.augment and not {"zoom", "flip", "color"} <= set(params):
            if not isinstance(rng, np.random.Generator):
                raise ValueError("rng (a numpy Generator) is required when augment=True")
            flip = bool(rng.uniform() < c.hflip)
            zoom, color = 1.0, {}
            if c.color is not None:
                color = c.color.draw(rng)
                zoom = float(color.pop("scale", 1.0))
            drawn = Draw(zoom=zoom, flip=flip, color=color)
        drawn = drawn.forced(params) if params else drawn
        zoom = drawn.zoom
        s = sample if c.depth_kind == "z" and sample.depth_kind == "z" else sample.to_range()
        cam = self.input_camera(s.camera, zoom)
        mask = s.mask(c.min_depth, c.max_depth)
        img, valid = warp(_image01(s), s.camera, cam, interpolation="bilinear", border=0)
        d = np.where(mask, s.depth, 0).astype(np.float32)
        depth, dvalid = warp_depth(d, s.camera, cam, kind=s.depth_kind, out_kind=c.depth_kind, mode="nearest",
                                   src_mask=mask)
        scale = c.f_cano / cam.params["fx"]
        depth = np.asarray(depth, dtype=np.float32) * np.float32(scale)
        valid, dvalid = np.asarray(valid), np.asarray(dvalid)
        out = _finish(img, valid, depth, dvalid, drawn)
        out.update({"scale": scale, "zoom": zoom})
        return _to_tensors(out) if self.as_tensors else out


# ============================================================ utilities
def _finish(img: np.ndarray, valid: np.ndarray, depth: np.ndarray, dvalid: np.ndarray,
            draw: Draw) -> Dict[str, Any]:
    """Flip and colour-jitter a warped sample as drawn; the common output keys."""
    if draw.flip:
        img, valid, depth, dvalid = img[:, ::-1], valid[:, ::-1], depth[:, ::-1], dvalid[:, ::-1]
    if draw.color:
        img = color_jitter(img, draw.color, valid)
    mask = dvalid & valid
    return {
        "image": np.ascontiguousarray(img, dtype=np.float32),
        "depth": np.ascontiguousarray(np.where(mask, depth, 0), dtype=np.float32),
        "mask": np.ascontiguousarray(mask),
        "valid": np.ascontiguousarray(valid),
        "flip": draw.flip,
    }


def resize_batch(batch: Mapping[str, Any], ratio: float) -> Dict[str, Any]:
    """Multi-resolution copy of a batch (the official training loop's resize).

    ``h' = int(h * ratio)``, ``w' = int(w * ratio)``; ``image`` bilinear
    (``align_corners=True``), ``depth`` / ``mask`` / ``valid`` nearest, ``depth`` divided
    by ``ratio`` and ``scale`` too (so ``metric = prediction / scale`` still holds);
    ``lonlat`` bilinear with ``align_corners=True`` (first / last row and column kept,
    as the official ``lat_range``/``long_range``).  Other entries are passed through.

    Args:
        batch: dict of batched tensors (``(B, C, H, W)`` maps).
        ratio: resize factor in ``(0, 1]``.

    Returns:
        A new dict; ``ratio == 1`` returns a shallow copy.
    """
    import torch
    import torch.nn.functional as F

    r = float(ratio)
    if not (math.isfinite(r) and 0 < r <= 1):
        raise ValueError(f"ratio must lie in (0, 1], got {ratio!r}")
    out = dict(batch)
    if r == 1.0:
        return out
    h, w = batch["image"].shape[-2:]
    size = (int(h * r), int(w * r))
    if min(size) < 1:
        raise ValueError(f"ratio {ratio} leaves an empty image of {size}")
    for k, v in batch.items():
        if not isinstance(v, torch.Tensor) or v.ndim != 4:
            continue
        if k in ("image", "lonlat"):
            out[k] = F.interpolate(v.float(), size=size, mode="bilinear", align_corners=True)
        elif k in ("depth", "mask", "valid"):
            y = F.interpolate(v.float(), size=size, mode="nearest")
            if k == "depth":
                out[k] = y / r
            else:
                out[k] = y.to(v.dtype)
    if "scale" in batch and isinstance(batch["scale"], torch.Tensor):
        out["scale"] = batch["scale"] / r
    return out


def build_transform(kind: str, config: Optional[Mapping[str, Any]] = None, augment: Optional[bool] = None) -> Any:
    """Build a transform by kind: ``"dac"`` or ``"perspective"``.

    Args:
        kind: pipeline name.
        config: mapping of the pipeline's config fields.
        augment: override of the config's ``augment``.
    """
    cfg = dict(config or {})
    if augment is not None:
        cfg["augment"] = bool(augment)
    if kind == "dac":
        return DACTransform(DACTransformConfig.from_dict(cfg))
    if kind in ("perspective", "metric3d"):
        return PerspectiveTransform(PerspectiveTransformConfig.from_dict(cfg))
    raise ValueError(f"unknown transform kind {kind!r}; known: 'dac', 'perspective'")
