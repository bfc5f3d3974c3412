"""The samplers behind ``camgeo.warping``: NumPy images through ``cv2.remap``
(when OpenCV is importable) or an exact NumPy implementation, Torch tensors
through ``grid_sample``; and the checks of the images they take.

Every sampler takes remap-ready coordinates (``camgeo._warpmap._sampling_uv``):
valid entries clamped to the outer pixel centres, invalid ones at ``_FAR``.
"""

from __future__ import annotations

from typing import Any, Optional, Tuple

import numpy as np

from ..backend import is_torch
from ..cameras.base import CameraModel
from ._warpmap import _FAR

_NP_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)

_cv2: Any
try:  # OpenCV is optional
    import cv2 as _cv2
except ImportError:  # pragma: no cover - exercised through the use_cv2 switch
    _cv2 = None


# ------------------------------------------------------------ image checks
def _check_numpy_image(image: np.ndarray, src: CameraModel) -> None:
    if image.ndim not in (2, 3):
        raise ValueError(f"image must be HW or HWC, got shape {image.shape}")
    if image.shape[:2] != (src.height, src.width):
        raise ValueError(
            f"image has size {image.shape[1]}x{image.shape[0]} (WxH) but src camera is "
            f"{src.width}x{src.height}"
        )
    if image.dtype.type not in _NP_DTYPES:
        raise TypeError(
            f"image dtype must be one of uint8, uint16, int16, float32, float64, got {image.dtype}"
        )


def _check_torch_image(image: Any, src: CameraModel) -> None:
    if image.ndim not in (3, 4):
        raise ValueError(f"image tensor must be CHW or NCHW, got shape {tuple(image.shape)}")
    if tuple(image.shape[-2:]) != (src.height, src.width):
        raise ValueError(
            f"image has size {image.shape[-1]}x{image.shape[-2]} (WxH) but src camera is "
            f"{src.width}x{src.height}"
        )


def _border_array(border: Any, channels: Optional[int], dtype: Any) -> Any:
    b = np.asarray(border, dtype=np.float64)
    if b.ndim > 1 or (b.ndim == 1 and channels is not None and b.size not in (1, channels)):
        raise ValueError(f"border must be a scalar or one value per channel, got {border!r}")
    return b


# ---------------------------------------------------------------- samplers
def _remap_numpy(image: np.ndarray, u: np.ndarray, v: np.ndarray, interpolation: str,
                 border: Any, use_cv2: bool) -> np.ndarray:
    """Sample ``image`` at (u, v) (already clamped / sent far away)."""
    if use_cv2 and _cv2 is not None:
        flag = _cv2.INTER_LINEAR if interpolation == "bilinear" else _cv2.INTER_NEAREST
        return _cv2_remap(image, u, v, flag, border)
    return _remap_pure(image, u, v, interpolation, border)


def _cv2_border_value(border: Any, channels: int) -> Tuple[float, ...]:
    b = np.broadcast_to(np.asarray(border, dtype=np.float64).ravel(), (max(channels, 1),))
    vals = [float(x) for x in b[:4]]
    return tuple(vals + [0.0] * (4 - len(vals)))


def _cv2_remap(image: np.ndarray, map1: Any, map2: Any, flag: int, border: Any) -> np.ndarray:
    img = np.ascontiguousarray(image)
    channels = 1 if img.ndim == 2 else img.shape[2]
    if channels <= 4:
        out = _cv2.remap(img, map1, map2, flag, borderMode=_cv2.BORDER_CONSTANT,
                         borderValue=_cv2_border_value(border, channels))
        if img.ndim == 3 and out.ndim == 2:
            out = out[..., None]
        return out
    b = np.broadcast_to(np.asarray(border, dtype=np.float64).ravel(), (channels,))
    parts = []
    for c0 in range(0, channels, 4):
        sub = np.ascontiguousarray(img[..., c0:c0 + 4])
        o = _cv2.remap(sub, map1, map2, flag, borderMode=_cv2.BORDER_CONSTANT,
                       borderValue=_cv2_border_value(b[c0:c0 + 4], sub.shape[2]))
        parts.append(o if o.ndim == 3 else o[..., None])
    return np.concatenate(parts, axis=-1)


def _round_cast(x: np.ndarray, dtype: Any) -> np.ndarray:
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return np.clip(np.rint(x), info.min, info.max).astype(dtype)
    return x.astype(dtype, copy=False)


def _remap_pure(image: np.ndarray, u: np.ndarray, v: np.ndarray, interpolation: str,
                border: Any) -> np.ndarray:
    h, w = image.shape[:2]
    inside = u > _FAR / 2
    img = image if image.ndim == 3 else image[..., None]
    u = np.clip(u.astype(np.float64), 0, w - 1)
    v = np.clip(v.astype(np.float64), 0, h - 1)
    if interpolation == "nearest":
        out = img[np.rint(v).astype(np.intp), np.rint(u).astype(np.intp)].astype(np.float64)
    else:
        x0 = np.floor(u).astype(np.intp)
        y0 = np.floor(v).astype(np.intp)
        x1 = np.minimum(x0 + 1, w - 1)
        y1 = np.minimum(y0 + 1, h - 1)
        ax = (u - x0)[..., None]
        ay = (v - y0)[..., None]
        f = img.astype(np.float64, copy=False)
        with np.errstate(invalid="ignore"):  # (an inf pixel at weight 0: NaN, invalid -- finite_samples)
            top = f[y0, x0] * (1 - ax) + f[y0, x1] * ax
            bot = f[y1, x0] * (1 - ax) + f[y1, x1] * ax
            out = top * (1 - ay) + bot * ay
    b = np.broadcast_to(np.asarray(border, dtype=np.float64).ravel(), (img.shape[2],))
    out = np.where(inside[..., None], out, b)
    out = _round_cast(out, image.dtype)
    return out if image.ndim == 3 else out[..., 0]


def finite_samples(out: Any, valid: Any, border: Any) -> Tuple[Any, Any]:
    """``(out, valid)`` with the valid output pixels whose value is not finite made invalid and set to
    ``border``: a NaN or inf source pixel that contributed to them (for bilinear sampling, a
    neighbour of weight 0 may count, as the sampler reads it), in any channel.

    ``out``: a sampler's result (NumPy ``(..., h, w[, C])``, Torch ``(..., C, h, w)``), ``valid`` its
    ``(..., h, w)`` mask; a mask shared by the ``N`` images of an ``(N, C, h, w)`` tensor loses a
    pixel that is not finite in any of them.  Integer images pass through untouched.
    """
    if is_torch(out):
        if not out.is_floating_point():
            return out, valid
        import torch

        if out.numel() and bool(torch.isfinite(out.sum())):  # no NaN / inf anywhere (a sum that overflows
            return out, valid  # only sends finite values down the exact path below): a few % of a warp
        finite = torch.isfinite(out).all(dim=-3)
        while finite.ndim > valid.ndim:  # (one map for every image of a batch)
            finite = finite.all(dim=0)
        new = valid & finite
        bt = torch.as_tensor(np.asarray(border, dtype=np.float64), dtype=out.dtype, device=out.device)
        bt = bt.reshape(-1, 1, 1) if bt.ndim == 1 else bt
        return torch.where(new.unsqueeze(-3), out, bt), new
    if not np.issubdtype(out.dtype, np.floating):
        return out, valid
    with np.errstate(invalid="ignore", over="ignore"):  # (inf - inf in the sum: the exact test below decides)
        total = out.sum(dtype=np.float64) if out.size else np.nan
    if np.isfinite(total):  # the fast test, as for Torch
        return out, valid
    ok = np.isfinite(out)
    if ok.all():
        return out, valid
    if out.ndim > valid.ndim:  # HWC: every channel
        ok = ok.all(axis=-1)
    b = np.asarray(border, dtype=np.float64).ravel()
    out[valid & ~ok] = b if (out.ndim > valid.ndim and b.size > 1) else b[0]  # (out: the sampler's own array)
    return out, valid & ok


def _grid_from_uv(u: Any, v: Any, src: CameraModel) -> Any:
    import torch

    gx = (2.0 * u + 1.0) / src.width - 1.0
    gy = (2.0 * v + 1.0) / src.height - 1.0
    return torch.stack([gx, gy], dim=-1)


def _grid_sample(image: Any, grid: Any, valid: Any, interpolation: str, border: Any) -> Any:
    import torch
    import torch.nn.functional as F

    squeeze = image.ndim == 3
    x = image[None] if squeeze else image
    work = x if x.is_floating_point() else x.to(grid.dtype)
    g = grid.to(dtype=work.dtype, device=work.device)
    if g.ndim == 3:  # one map for every image
        g = g[None].expand(work.shape[0], *g.shape)
        vm = valid.to(device=work.device)[None, None]
    else:  # one map per image (a batch warp); a single image is shared by the batch
        if work.shape[0] != g.shape[0]:
            work = work.expand(g.shape[0], *work.shape[1:])
        vm = valid.to(device=work.device)[:, None]
    out = F.grid_sample(work, g, mode=interpolation, padding_mode="zeros", align_corners=False)
    b = torch.as_tensor(np.asarray(border, dtype=np.float64), dtype=out.dtype, device=out.device)
    if b.ndim == 1:
        if b.numel() not in (1, out.shape[1]):
            raise ValueError(f"border must be a scalar or one value per channel, got {border!r}")
        b = b.reshape(1, -1, 1, 1)
    out = torch.where(vm, out, b.expand_as(out) if b.ndim else b)
    if not x.is_floating_point():
        if x.dtype == torch.bool:
            out = out > 0.5
        else:
            info = torch.iinfo(x.dtype)
            out = torch.round(out).clamp(info.min, info.max).to(x.dtype)
    return out[0] if squeeze else out
