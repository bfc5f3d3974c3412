"""Warps of a batch: ``B`` images of ``B`` cameras resampled from one batched map.

``camgeo.warp`` / ``warp_depth`` / ``sampling_map`` (and so the ERP conversions) come here
when a camera is a batch -- a camera with array or tensor parameters of batch shape
``(B,)``, or a list of ``B`` cameras of any models and sizes -- or when ``R`` holds ``B``
rotations ``(B, 3, 3)``.  A scalar camera is shared by every batch element.

The map comes from ``camgeo._batchmap``.  Torch images: a ``(B, C, H, W)`` tensor (cameras of
one size) is resampled by one ``grid_sample`` call; a list of ``(C, H_i, W_i)`` tensors by one
call per image (a padded ``(B, C, H_max, W_max)`` copy would cost more than the sampling).
NumPy images are remapped element by element.  Depth is read only at the sampled pixels of
each element's own map (no copy and no pass over whole source images).  With tensor
parameters the map is differentiable (``project`` directly, ``unproject`` through the
implicit-function step), so gradients reach intrinsics and distortion through the warped image.
"""

from __future__ import annotations

from typing import Any, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from ..backend import is_torch, namespace
from ..cameras.base import Cameras
from ._batchmap import (
    CameraBatch,
    _per_element,
    _sampling_uv_b,
    batch_map,
    batch_size,
    is_batched,
    rotation_batch_size,
)
from ._remap import _NP_DTYPES, _border_array, _cv2, _grid_sample, _remap_numpy, _remap_pure, finite_samples
from ._warpmap import _check_interp, _invalid_marked, check_mask, fold_mask

__all__ = ["is_batched", "warp_batch", "warp_depth_batch", "batch_sampling_map", "BatchWarper"]


# ------------------------------------------------------------ the inputs
def _element_shape_error(name: str, i: Optional[int], got: Tuple[int, ...], hw: Tuple[int, int]) -> ValueError:
    where = name if i is None else f"{name}[{i}]"
    return ValueError(f"{where} has size {got[1]}x{got[0]} (WxH) but its camera is {hw[1]}x{hw[0]}")


def torch_items(images: Any, src: CameraBatch, n: Optional[int], name: str, lead: int) -> Any:
    """Torch images checked against their cameras: a ``(n, *C, H, W)`` tensor (uniform sizes; a
    single image is shared by the batch) or a list of ``n`` tensors ``(*C, H_i, W_i)``
    (``lead`` = number of channel dimensions: 1 for images, 0 for depth)."""
    if isinstance(images, (list, tuple)):
        if n is not None and len(images) != n:
            raise ValueError(f"{name} is a list of {len(images)} but the batch has {n} elements")
        for i, im in enumerate(images):
            if not is_torch(im):
                raise TypeError(f"{name}[{i}] must be a Torch tensor like the others, got {type(im).__name__}")
            if im.ndim != lead + 2:
                raise ValueError(f"{name}[{i}] must have {lead + 2} dimensions, got shape {tuple(im.shape)}")
            if tuple(im.shape[-2:]) != src.size_of(i):
                raise _element_shape_error(name, i, tuple(im.shape[-2:]), src.size_of(i))
            if tuple(im.shape[:-2]) != tuple(images[0].shape[:-2]):
                raise ValueError(f"{name}[{i}] has shape {tuple(im.shape)}, {name}[0] {tuple(images[0].shape)}: "
                                 "the leading (channel) dimensions must agree")
        return list(images)
    if not is_torch(images):
        raise TypeError(f"{name} must be a Torch tensor or a list of them, got {type(images).__name__}")
    if not src.uniform_size:
        raise ValueError(f"the source cameras have different image sizes: pass {name} as a list of tensors")
    if images.ndim not in (lead + 2, lead + 3):
        raise ValueError(f"{name} must have {lead + 2} or {lead + 3} dimensions, got shape {tuple(images.shape)}")
    if tuple(images.shape[-2:]) != src.size_of(0):
        raise _element_shape_error(name, None, tuple(images.shape[-2:]), src.size_of(0))
    if images.ndim == lead + 2:
        images = images[None]
    if n is not None and images.shape[0] not in (1, n):
        raise ValueError(f"{name} holds {images.shape[0]} images but the batch has {n} elements")
    return images if n is None or images.shape[0] == n else images.expand(n, *images.shape[1:])


def sample_images(x: Any, u: Any, v: Any, valid: Any, src: CameraBatch, n: int, interpolation: str,
                  border: Any) -> Any:
    """Resample a batch: one ``grid_sample`` call for a ``(n, C, H, W)`` tensor; one per image for a
    list (stacking images of other sizes into one padded tensor copies more memory than the
    sampling reads)."""
    import torch

    if is_torch(x):
        h, w = src.size_of(0)
        grid = torch.stack([(2.0 * u + 1.0) / w - 1.0, (2.0 * v + 1.0) / h - 1.0], dim=-1)
        return _grid_sample(x, grid, valid, interpolation, border)
    outs = []
    for i in range(n):
        h, w = src.size_of(i)
        grid = torch.stack([(2.0 * u[i] + 1.0) / w - 1.0, (2.0 * v[i] + 1.0) / h - 1.0], dim=-1)
        outs.append(_grid_sample(x[i], grid, valid[i], interpolation, border))
    return torch.stack(outs)


class Pixels(NamedTuple):
    """``n`` maps of their own sizes (views of the caller's arrays, no copy); :meth:`at` reads
    element ``b``'s pixels ``(yi[b], xi[b])`` for every ``b`` (one 1-D gather per element)."""

    items: Sequence[Any]
    widths: Sequence[int]

    def at(self, yi: Any, xi: Any) -> Any:
        lin = yi * _per_element(np.asarray(self.widths), yi, 2) + xi
        if is_torch(lin):
            import torch

            return torch.stack([torch.take(it, lin[b]) for b, it in enumerate(self.items)])
        return np.stack([np.take(it, lin[b]) for b, it in enumerate(self.items)])


class _DepthPixels(NamedTuple):
    """Source depth of a batch, checked only where it is read: a pixel is usable when finite,
    ``> 0`` and inside the mask (no pass over the whole source images)."""

    depth: Pixels
    mask: Optional[Pixels]
    last: List[Any]  # the last read, kept: the sampler reads values and validity at the same pixels

    def read(self, yi: Any, xi: Any) -> Tuple[Any, Any]:
        if self.last and self.last[0] is yi and self.last[1] is xi:
            return self.last[2]
        v = self.depth.at(yi, xi)
        if is_torch(v):
            import torch

            ok = torch.isfinite(v) & (v > 0)
            v = torch.where(ok, v, torch.zeros((), dtype=v.dtype, device=v.device))
        else:
            with np.errstate(invalid="ignore"):
                ok = np.isfinite(v) & (v > 0)
            v = np.where(ok, v, 0).astype(v.dtype, copy=False)
        if self.mask is not None:
            ok = ok & self.mask.at(yi, xi)
        self.last[:] = [yi, xi, (v, ok)]
        return v, ok


class _Values(NamedTuple):
    pixels: _DepthPixels


class _Ok(NamedTuple):
    pixels: _DepthPixels


def _read(a: Any, yi: Any, xi: Any) -> Any:
    v, ok = a.pixels.read(yi, xi)
    return v if isinstance(a, _Values) else ok


def pixels(items: Sequence[Any], src: CameraBatch) -> Pixels:
    """Per-element ``(H_i, W_i)`` maps as :class:`Pixels` (checked sizes: ``src``)."""
    return Pixels(list(items), [src.size_of(i)[1] for i in range(len(items))])


def numpy_elements(images: Any, src: CameraBatch, n: int, name: str, depth: bool = False) -> List[np.ndarray]:
    """NumPy images (``(n, H, W[, C])`` array or a list) as a list of ``n`` arrays, each checked."""
    if isinstance(images, (list, tuple)):
        if len(images) != n:
            raise ValueError(f"{name} is a list of {len(images)} but the batch has {n} elements")
        items = list(images)
    elif isinstance(images, np.ndarray):
        if images.ndim not in (3, 4):
            raise ValueError(f"{name} must be a (B, H, W) or (B, H, W, C) array for a batch, got shape {images.shape}")
        if images.shape[0] != n:
            raise ValueError(f"{name} holds {images.shape[0]} images but the batch has {n} elements")
        items = list(images)
    else:
        raise TypeError(f"{name} must be a NumPy array, a Torch tensor or a list of them, got {type(images).__name__}")
    for i, im in enumerate(items):
        if not isinstance(im, np.ndarray):
            raise TypeError(f"{name}[{i}] must be a NumPy array like the others, got {type(im).__name__}")
        if im.ndim not in ((2,) if depth else (2, 3)):
            raise ValueError(f"{name}[{i}] must be {'HW' if depth else 'HW or HWC'}, got shape {im.shape}")
        if im.shape[:2] != src.size_of(i):
            raise _element_shape_error(name, i, im.shape[:2], src.size_of(i))
        allowed = (np.float16, np.float32, np.float64) if depth else _NP_DTYPES
        if im.dtype.type not in allowed:
            raise TypeError(f"{name}[{i}] has dtype {im.dtype}; allowed: {', '.join(np.dtype(t).name for t in allowed)}")
    return items


def masks_batch(mask: Any, src: CameraBatch, n: int, like: Any, name: str) -> Optional[Pixels]:
    """Source masks (one ``(H, W)`` shared, ``(B, H, W)`` or a list of ``(H_i, W_i)``) as a boolean
    :class:`Pixels` like ``like`` (or None); each is checked by :func:`camgeo._warpmap.check_mask`."""
    if mask is None:
        return None
    items = list(mask) if isinstance(mask, (list, tuple)) else None
    if items is None:
        m = mask.detach().cpu().numpy() if is_torch(mask) else np.asarray(mask)
        if m.ndim == 2:
            items = [m] * n
        elif m.ndim == 3 and m.shape[0] == n:
            items = list(m)
        else:
            raise ValueError(f"{name} must be (H, W), (B, H, W) or a list of (H_i, W_i) masks, got shape {m.shape}")
    if len(items) != n:
        raise ValueError(f"{name} is a list of {len(items)} but the batch has {n} elements")
    out = []
    for i, m in enumerate(items):
        m = check_mask(m, src.element(i), f"{name}[{i}]")
        out.append((m.detach().cpu().numpy() if is_torch(m) else np.asarray(m)).astype(bool, copy=False))
    if is_torch(like):
        import torch

        return pixels([torch.as_tensor(m, device=like.device) for m in out], src)
    return pixels(out, src)


def apply_mask_b(valid: Any, us: Any, vs: Any, m: Optional[Pixels], src: CameraBatch, interpolation: str) -> Any:
    """Fold the source masks into ``valid`` (:func:`camgeo._warpmap.fold_mask` with each element's
    own mask and image size)."""
    if m is None:
        return valid
    u, v = _sampling_uv_b(us, vs, valid, src)  # invalid entries are masked by ``valid`` anyway
    u, v = (u.clamp(min=0), v.clamp(min=0)) if is_torch(u) else (np.maximum(u, 0), np.maximum(v, 0))
    return fold_mask(valid, u, v, m.at, interpolation)


# ---------------------------------------------------------------- warps
def _is_torch_input(x: Any) -> bool:
    return is_torch(x) or (isinstance(x, (list, tuple)) and bool(x) and is_torch(x[0]))


def warp_batch(image: Any, src: Cameras, dst: Cameras, R: Any, interpolation: str, src_mask: Any, border: Any,
               use_cv2: bool) -> Tuple[Any, Any]:
    """``camgeo.warp`` for batches (see the module docstring)."""
    _check_interp(interpolation)
    sb, db = CameraBatch(src, "src"), CameraBatch(dst, "dst")
    img_n = len(image) if isinstance(image, (list, tuple)) else None
    n = batch_size(src=sb.n, dst=db.n, R=rotation_batch_size(R), image=img_n)
    if _is_torch_input(image):
        import torch

        x = torch_items(image, sb, n, "image", lead=1)
        first = x if is_torch(x) else x[0]
        dtype = first.dtype if first.is_floating_point() else torch.float32
        like: Any = torch.zeros((), dtype=dtype, device=first.device)
        us, vs, valid = batch_map(sb, db, R, like, n)
        if n is None:  # nothing batched (tensor-parameter cameras only): the image keeps its layout
            from ._warpmap import _apply_mask

            cam = sb.groups[0][1]
            valid = _apply_mask(valid, us, vs, src_mask, cam, interpolation)
            u, v = _sampling_uv_b(us, vs, valid, sb)
            grid = torch.stack([(2.0 * u + 1.0) / cam.width - 1.0, (2.0 * v + 1.0) / cam.height - 1.0], dim=-1)
            return finite_samples(_grid_sample(image, grid, valid, interpolation, border), valid, border)
        valid = apply_mask_b(valid, us, vs, masks_batch(src_mask, sb, n, like, "src_mask"), sb, interpolation)
        u, v = _sampling_uv_b(us, vs, valid, sb)
        return finite_samples(sample_images(x, u, v, valid, sb, n, interpolation, border), valid, border)
    if n is None:  # one image of tensor-parameter cameras: a batch of one
        if not isinstance(image, np.ndarray):
            raise TypeError(f"image must be a NumPy array or a Torch tensor, got {type(image).__name__}")
        out, valid = warp_batch([image], src, dst, R, interpolation,
                                None if src_mask is None else [src_mask], border, use_cv2)
        return out[0], valid[0]
    items = numpy_elements(image, sb, n, "image")
    dt = np.float64 if (items[0].dtype == np.float64 and not (use_cv2 and _cv2 is not None)) else np.float32
    like = np.zeros((), dtype=dt)
    us, vs, valid = batch_map(sb, db, R, like, n)
    valid = apply_mask_b(valid, us, vs, masks_batch(src_mask, sb, n, like, "src_mask"), sb, interpolation)
    u, v = _sampling_uv_b(us, vs, valid, sb, dtype=dt)
    return finite_samples(_remap_items(items, u, v, interpolation, border, use_cv2), valid, border)


def _remap_items(items: List[np.ndarray], u: np.ndarray, v: np.ndarray, interpolation: str, border: Any,
                 use_cv2: bool) -> np.ndarray:
    """Remap NumPy image ``i`` with map ``(u[i], v[i])``: float64 maps with the exact sampler, float32
    ones with ``cv2.remap`` (when allowed and installed)."""
    outs = []
    for i, im in enumerate(items):
        _border_array(border, im.shape[2] if im.ndim == 3 else 1, im.dtype)
        if u.dtype == np.float64:
            outs.append(_remap_pure(im, u[i], v[i], interpolation, border))
        else:
            outs.append(_remap_numpy(im, u[i], v[i], interpolation, border, use_cv2))
    return np.stack(outs)


class BatchWarper:
    """The precomputed map of a batch (``camgeo.Warper`` of a camera batch or list): each call
    resamples ``B`` images, one ``grid_sample`` for a ``(B, C, H, W)`` tensor."""

    def __init__(self, src: Cameras, dst: Cameras, R: Any, interpolation: str, src_mask: Any, border: Any) -> None:
        self.interpolation = _check_interp(interpolation)
        self.src, self.dst = CameraBatch(src, "src"), CameraBatch(dst, "dst")
        n = batch_size(src=self.src.n, dst=self.dst.n, R=rotation_batch_size(R))
        if n is None:
            raise ValueError("a Warper of tensor-parameter cameras needs a batch (a camera batch, a list or "
                             "R (B, 3, 3)); for one differentiable warp call camgeo.warp")
        self.n, self.border = n, border
        like = np.zeros((), np.float32)
        us, vs, valid = batch_map(self.src, self.dst, R, like, n)
        self.valid = apply_mask_b(valid, us, vs, masks_batch(src_mask, self.src, n, like, "src_mask"), self.src,
                                  interpolation)
        self.map_uv = _invalid_marked(us, vs, self.valid).astype(np.float32, copy=False)
        self._u, self._v = _sampling_uv_b(us, vs, self.valid, self.src, dtype=np.float32)
        self._grids: dict = {}

    def __call__(self, image: Any) -> Tuple[Any, Any]:
        if _is_torch_input(image):
            import torch

            x = torch_items(image, self.src, self.n, "image", lead=1)
            first = x if is_torch(x) else x[0]
            dtype = first.dtype if first.is_floating_point() else torch.float32
            key = str(first.device)  # (the float32 maps on the device; each call casts them to its dtype)
            if key not in self._grids:
                self._grids[key] = tuple(torch.as_tensor(a, device=first.device) for a in (self._u, self._v,
                                                                                            self.valid))
            u, v, valid = self._grids[key]
            out = sample_images(x, u.to(dtype), v.to(dtype), valid, self.src, self.n, self.interpolation, self.border)
            return finite_samples(out, valid, self.border)
        items = numpy_elements(image, self.src, self.n, "image")
        return finite_samples(_remap_items(items, self._u, self._v, self.interpolation, self.border, True), self.valid,
                              self.border)


def batch_sampling_map(src: Cameras, dst: Cameras, R: Any, like: Any) -> Tuple[Any, Any, Any]:
    """The ``(us, vs, valid)`` map of ``camgeo.sampling_map`` for a batch (``like`` already normalised)."""
    sb, db = CameraBatch(src, "src"), CameraBatch(dst, "dst")
    return batch_map(sb, db, R, like, batch_size(src=sb.n, dst=db.n, R=rotation_batch_size(R)))


def warp_depth_batch(depth: Any, src: Cameras, dst: Cameras, R: Any, kind: str, out_kind: str, mode: str,
                     src_mask: Any, sample: Any) -> Tuple[Any, Any]:
    """``camgeo.warp_depth`` for batches; ``sample`` is the depth sampler of ``camgeo.warping``."""
    from ..depth import _check_depth, range_to_z, z_to_range

    sb, db = CameraBatch(src, "src"), CameraBatch(dst, "dst")
    n = batch_size(src=sb.n, dst=db.n, R=rotation_batch_size(R),
                   depth=len(depth) if isinstance(depth, (list, tuple)) else None)
    if n is None:  # one depth map of tensor-parameter cameras: a batch of one
        out, valid = warp_depth_batch([depth], src, dst, R, kind, out_kind, mode,
                                      None if src_mask is None else [src_mask], sample)
        return out[0], valid[0]
    if _is_torch_input(depth):
        import torch

        x = torch_items(depth, sb, n, "depth", lead=0)
        items = list(x) if is_torch(x) else x
        like: Any = torch.zeros((), dtype=items[0].dtype, device=items[0].device)
    else:
        items = numpy_elements(depth, sb, n, "depth", depth=True)
        like = np.zeros((), dtype=np.float64)
    for i, d in enumerate(items):
        _check_depth(d, sb.element(i), f"depth[{i}]")
    dtype = items[0].dtype
    if kind == "z":
        items = [z_to_range(d, sb.element(i))[0] for i, d in enumerate(items)]
    depth_px = _DepthPixels(pixels(items, sb), masks_batch(src_mask, sb, n, like, "src_mask"), [])
    us, vs, vmap = batch_map(sb, db, R, like, n)
    W = _per_element(sb.widths, us, 2)
    H = _per_element(sb.heights, us, 2)
    W, H = (W.long(), H.long()) if is_torch(us) else (W.astype(np.intp), H.astype(np.intp))
    out, valid = sample(_Values(depth_px), _Ok(depth_px), us, vs, vmap, W, H, mode, _read)
    if out_kind == "z":
        zs, oks = zip(*(range_to_z(out[i], db.element(0 if db.shared else i)) for i in range(n)))
        xp = namespace(out)
        out, valid = xp.stack(list(zs), axis=0), valid & xp.stack(list(oks), axis=0)
    if is_torch(out):
        out = out * valid.to(out.dtype)
    else:
        out = np.where(valid, out, 0).astype(dtype, copy=False)
    return out, valid
