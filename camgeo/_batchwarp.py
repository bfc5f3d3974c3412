"""Warps of a batch: ``B`` images of ``B`` cameras resampled in one sampling call.

``camgeo.warp`` / ``warp_depth`` / ``sampling_map`` come here when a camera is a
batch -- a camera with array or tensor parameters of batch shape ``(B,)``, or a
list of ``B`` cameras of any models and sizes -- or when ``R`` holds ``B``
rotations ``(B, 3, 3)``.  A scalar camera is shared by every batch element.

The map is built batch-wise: the destination cameras unproject one pixel grid
(``(B, h, w, 3)`` rays), the rotations turn them, and each group of source
cameras of one model and size projects its rays in one call (a list is grouped
by model and size and each group stacked with :func:`camgeo.stack`).  The
source images go into one ``(B, C, H_max, W_max)`` tensor (smaller ones padded
with zeros that are never sampled: coordinates are clamped to each image's own
edge), so Torch images are resampled by one ``grid_sample`` call; NumPy images
are remapped element by element from the batched map.  With tensor parameters
the map is differentiable (``project`` directly, ``unproject`` through the
implicit-function step), so gradients reach intrinsics and distortion through
the warped image.
"""

from __future__ import annotations

from typing import Any, List, Optional, Tuple

import numpy as np

from ._remap import _NP_DTYPES, _border_array, _cv2, _grid_sample, _remap_numpy, _remap_pure
from ._warpmap import _FAR, _check_interp
from .backend import is_torch, namespace
from .cameras._batched import stack
from .cameras.base import INVALID_PIXEL, CameraModel

__all__ = ["CameraBatch", "is_batched", "batch_size"]


def _has_tensor_params(cam: Any) -> bool:
    return isinstance(cam, CameraModel) and cam._batch is not None


def is_batched(*cameras: Any, R: Any = None) -> bool:
    """Whether a call is a batch call: a list of cameras, a camera with array / tensor
    parameters, or ``R`` of shape ``(B, 3, 3)``."""
    if R is not None and len(getattr(R, "shape", np.shape(R))) == 3:
        return True
    return any(isinstance(c, (list, tuple)) or _has_tensor_params(c) for c in cameras)


class CameraBatch:
    """``B`` cameras (or one shared camera) as groups of stacked cameras of one model and size.

    Attributes:
        n: the batch size, ``None`` for one camera shared by the batch.
        groups: ``(indices or None, camera)``; ``None`` indices: the camera covers the whole
            batch in order (or is shared).
        widths, heights: ``(n,)`` int arrays of the image sizes (``n = 1`` when shared).
    """

    def __init__(self, cams: Any, name: str) -> None:
        self.name = name
        if isinstance(cams, CameraModel):
            shape = cams.batch_shape
            if len(shape) > 1:
                raise ValueError(f"{name} has batch shape {shape}; image-level functions take a batch of shape (B,) "
                                 "(index or reshape the parameters)")
            self.n: Optional[int] = shape[0] if shape else None
            self.groups: List[Tuple[Optional[np.ndarray], CameraModel]] = [(None, cams)]
            self._list: Optional[List[CameraModel]] = None
            k = self.n or 1
            self.widths = np.full(k, cams.width)
            self.heights = np.full(k, cams.height)
            return
        if not isinstance(cams, (list, tuple)):
            raise TypeError(f"{name} must be a camgeo camera model or a list of them, got {type(cams).__name__}")
        if not cams:
            raise ValueError(f"{name} is an empty list of cameras")
        by_key: dict = {}
        for i, c in enumerate(cams):
            if not isinstance(c, CameraModel):
                raise TypeError(f"{name}[{i}] must be a camgeo camera model, got {type(c).__name__}")
            if c.batch_shape:
                raise ValueError(f"{name}[{i}] is itself a batch of shape {c.batch_shape}; a list holds one camera "
                                 "per image")
            by_key.setdefault((type(c), c.width, c.height), []).append(i)
        self.n = len(cams)
        self._list = list(cams)
        self.groups = []
        for idx in by_key.values():
            members = [cams[i] for i in idx]
            self.groups.append((np.asarray(idx), stack(members)))
        if len(self.groups) == 1:
            self.groups = [(None, self.groups[0][1])]
        self.widths = np.array([c.width for c in cams])
        self.heights = np.array([c.height for c in cams])

    @property
    def shared(self) -> bool:
        return self.n is None

    @property
    def uniform_size(self) -> bool:
        return bool((self.widths == self.widths[0]).all() and (self.heights == self.heights[0]).all())

    @property
    def max_size(self) -> Tuple[int, int]:
        """``(H_max, W_max)``."""
        return int(self.heights.max()), int(self.widths.max())

    def element(self, i: int) -> CameraModel:
        """The ``i``-th camera as a float camera (parameters detached)."""
        if self._list is not None:
            cam = self._list[i]
        else:
            cam = self.groups[0][1]
            if self.n is not None:
                cam = cam[i]
        return cam._batch.elements[0] if cam._batch is not None else cam

    def size_of(self, i: int) -> Tuple[int, int]:
        """``(H, W)`` of element ``i``."""
        j = 0 if self.shared else i
        return int(self.heights[j]), int(self.widths[j])


def batch_size(**named: Optional[int]) -> Optional[int]:
    """The common batch size of the named parts (``None`` entries are shared); a mismatch is an
    error naming every part."""
    sizes = {k: v for k, v in named.items() if v is not None}
    if len(set(sizes.values())) > 1:
        said = ", ".join(f"{k}: {v}" for k, v in sizes.items())
        raise ValueError(f"batch sizes differ ({said})")
    return next(iter(sizes.values()), None)


def rotation_batch_size(R: Any) -> Optional[int]:
    if R is None:
        return None
    shape = tuple(getattr(R, "shape", np.shape(R)))
    return int(shape[0]) if len(shape) == 3 else None


def _check_rotations(R: Any, like: Any, n: Optional[int]) -> Any:
    """``R`` (``(3, 3)`` or ``(B, 3, 3)``) in the framework, dtype and device of ``like``."""
    if R is None:
        return None
    shape = tuple(getattr(R, "shape", np.shape(R)))
    if shape[-2:] != (3, 3) or len(shape) not in (2, 3):
        raise ValueError(f"R must have shape (3, 3) or (B, 3, 3), got {shape}")
    if is_torch(R):
        if not R.is_floating_point():
            raise TypeError(f"R must be a floating point tensor, got dtype {R.dtype}")
        if is_torch(like):
            return R.to(dtype=like.dtype, device=like.device)
        R = R.detach().cpu().numpy()
    M = np.asarray(R)
    if not (np.issubdtype(M.dtype, np.floating) or np.issubdtype(M.dtype, np.integer)):
        raise TypeError(f"R must be a real matrix, got dtype {M.dtype}")
    M = M.astype(np.float64)
    if not np.all(np.isfinite(M)):
        raise ValueError("R must be finite")
    err = np.abs(M @ np.swapaxes(M, -1, -2) - np.eye(3)).reshape(-1, 9).max(axis=1)
    if err.max() > 1e-5:
        where = f" (batch index {int(err.argmax())})" if M.ndim == 3 else ""
        raise ValueError(f"R must be a rotation matrix (orthonormal){where}")
    if is_torch(like):
        import torch

        return torch.as_tensor(M, dtype=like.dtype, device=like.device)
    return M.astype(like.dtype)


def _gather(parts: List[Tuple[Optional[np.ndarray], Any]], xp: Any) -> Any:
    """Per-group results ``(indices, (n_g, ...))`` in batch order."""
    if len(parts) == 1 and parts[0][0] is None:
        return parts[0][1]
    order = np.concatenate([idx for idx, _ in parts])
    inv = np.argsort(order)
    out = xp.concat([p for _, p in parts], axis=0)
    if is_torch(out):
        import torch

        return out[torch.as_tensor(inv, device=out.device)]
    return out[inv]


def _per_element(values: np.ndarray, like: Any, nd: int) -> Any:
    """``(n,)`` numbers as an array of shape ``(n, 1, ..., 1)`` (``nd`` ones) like ``like``."""
    v = values.reshape((-1,) + (1,) * nd)
    if is_torch(like):
        import torch

        return torch.as_tensor(v, dtype=like.dtype, device=like.device)
    return v.astype(like.dtype)


def batch_map(src: CameraBatch, dst: CameraBatch, R: Any, like: Any, n: Optional[int]) -> Tuple[Any, Any, Any]:
    """``(us, vs, valid)`` of shape ``(n, h, w)`` (``(h, w)`` when nothing is batched)."""
    if not dst.uniform_size:
        raise ValueError(f"the {dst.name} cameras must share one image size (the output is one array), got "
                         f"{sorted(set(zip(dst.widths.tolist(), dst.heights.tolist())))} (W, H)")
    h, w = dst.size_of(0)
    xp = namespace(like)
    if is_torch(like):
        import torch

        u = torch.arange(w, dtype=like.dtype, device=like.device)
        v = torch.arange(h, dtype=like.dtype, device=like.device)
        grid: Any = torch.stack(torch.meshgrid(u, v, indexing="xy"), dim=-1)
    else:
        uu, vv = np.meshgrid(np.arange(w, dtype=like.dtype), np.arange(h, dtype=like.dtype))
        grid = np.stack([uu, vv], axis=-1)
    parts = []
    for idx, cam in dst.groups:
        r, ok = cam.unproject(grid[None] if cam.batch_shape else grid)  # (h, w, 3) shared, or (n_g, h, w, 3)
        parts.append((idx, (r, ok)))
    rays = _gather([(i, p[0]) for i, p in parts], xp)
    ok_dst = _gather([(i, p[1]) for i, p in parts], xp)
    Rm = _check_rotations(R, like, n)
    if Rm is not None:
        if Rm.ndim == 3:
            rays = xp.matmul(rays if rays.ndim == 4 else rays[None], Rm[:, None])
        else:
            rays = rays @ Rm  # row vectors: (R^T r)^T = r^T R
    if n is not None and rays.ndim == 3:
        rays = xp.broadcast_to(rays[None], (n, *tuple(rays.shape)))
    uv_parts, ok_parts = [], []
    for idx, cam in src.groups:
        sel = rays if idx is None else rays[idx if not is_torch(rays) else _index(idx, rays)]
        uv, ok = cam.project(sel)
        uv_parts.append((idx, uv))
        ok_parts.append((idx, ok))
    uv = _gather(uv_parts, xp)
    ok_src = _gather(ok_parts, xp)
    us, vs = uv[..., 0], uv[..., 1]
    nd = 2 if us.ndim == 3 else 0
    W = _per_element(src.widths, us, nd) if nd else src.widths[0]
    H = _per_element(src.heights, us, nd) if nd else src.heights[0]
    valid = ok_dst & ok_src & (us >= -0.5) & (us <= W - 0.5) & (vs >= -0.5) & (vs <= H - 0.5)
    return us, vs, valid


def _index(idx: np.ndarray, like: Any) -> Any:
    import torch

    return torch.as_tensor(idx, device=like.device)


def _sampling_uv_b(us: Any, vs: Any, valid: Any, src: CameraBatch) -> Tuple[Any, Any]:
    """Remap-ready coordinates: clamped to each element's outer pixel centres, invalid at ``_FAR``."""
    nd = 2 if us.ndim == 3 else 0
    Wm = _per_element(src.widths - 1, us, nd) if nd else float(src.widths[0] - 1)
    Hm = _per_element(src.heights - 1, us, nd) if nd else float(src.heights[0] - 1)
    if is_torch(us):
        import torch

        zero = torch.zeros((), dtype=us.dtype, device=us.device)
        top_u = torch.as_tensor(Wm, dtype=us.dtype, device=us.device)
        top_v = torch.as_tensor(Hm, dtype=vs.dtype, device=vs.device)
        return (torch.where(valid, torch.minimum(torch.maximum(us, zero), top_u), _FAR),
                torch.where(valid, torch.minimum(torch.maximum(vs, zero), top_v), _FAR))
    u = np.where(valid, np.clip(us, 0, Wm), _FAR).astype(us.dtype, copy=False)
    v = np.where(valid, np.clip(vs, 0, Hm), _FAR).astype(vs.dtype, copy=False)
    return u, v


# ------------------------------------------------------------ the inputs
def _element_shape_error(name: str, i: Optional[int], got: Tuple[int, ...], hw: Tuple[int, int]) -> ValueError:
    where = name if i is None else f"{name}[{i}]"
    return ValueError(f"{where} has size {got[1]}x{got[0]} (WxH) but its camera is {hw[1]}x{hw[0]}")


def stack_torch(images: Any, src: CameraBatch, n: Optional[int], name: str, lead: int) -> Any:
    """Torch images as one ``(n, *C, H_max, W_max)`` tensor (``lead`` = number of channel dims:
    1 for images, 0 for depth / masks); a list is padded with zeros."""
    import torch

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
        Hm, Wm = src.max_size
        first = images[0]
        out = torch.zeros((len(images), *first.shape[:-2], Hm, Wm), dtype=first.dtype, device=first.device)
        for i, im in enumerate(images):
            if tuple(im.shape[:-2]) != tuple(first.shape[:-2]):
                raise ValueError(f"{name}[{i}] has shape {tuple(im.shape)}, {name}[0] {tuple(first.shape)}: "
                                 "the leading (channel) dimensions must agree")
            out[i, ..., : im.shape[-2], : im.shape[-1]] = im
        return out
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


def masks_batch(mask: Any, src: CameraBatch, n: int, like: Any, name: str) -> Any:
    """A source mask as a boolean ``(n, H_max, W_max)`` array / tensor like ``like`` (or None)."""
    if mask is None:
        return None
    Hm, Wm = src.max_size
    out = np.zeros((n, Hm, Wm), dtype=bool)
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
    for i, m in enumerate(items):
        m = m.detach().cpu().numpy() if is_torch(m) else np.asarray(m)
        if m.dtype != np.bool_ and not np.issubdtype(m.dtype, np.integer):
            raise TypeError(f"{name}[{i}] must hold booleans (or 0/1 integers), got dtype {m.dtype}")
        if m.shape != src.size_of(i):
            raise ValueError(f"{name}[{i}] must have shape {src.size_of(i)} (its source image), got {m.shape}")
        out[i, : m.shape[0], : m.shape[1]] = m.astype(bool)
    if is_torch(like):
        import torch

        return torch.as_tensor(out, device=like.device)
    return out


def apply_mask_b(valid: Any, us: Any, vs: Any, m: Any, src: CameraBatch, interpolation: str) -> Any:
    """Fold a ``(n, H_max, W_max)`` source mask into ``valid`` (nearest: the nearest pixel; bilinear:
    all four neighbours)."""
    if m is None:
        return valid
    u, v = _sampling_uv_b(us, vs, valid, src)  # invalid entries are masked by ``valid`` anyway
    n = valid.shape[0]
    if is_torch(valid):
        import torch

        u, v = u.clamp(min=0), v.clamp(min=0)
        b: Any = torch.arange(n, device=valid.device).reshape(n, 1, 1)
        if interpolation == "nearest":
            return valid & m[b, torch.round(v).long(), torch.round(u).long()]
        x0, y0, x1, y1 = torch.floor(u).long(), torch.floor(v).long(), torch.ceil(u).long(), torch.ceil(v).long()
    else:
        u, v = np.maximum(u, 0), np.maximum(v, 0)
        b = np.arange(n).reshape(n, 1, 1)
        if interpolation == "nearest":
            return valid & m[b, np.rint(v).astype(np.intp), np.rint(u).astype(np.intp)]
        x0, y0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
        x1, y1 = np.ceil(u).astype(np.intp), np.ceil(v).astype(np.intp)
    return valid & m[b, y0, x0] & m[b, y0, x1] & m[b, y1, x0] & m[b, y1, x1]


# ---------------------------------------------------------------- warps
def warp_batch(image: Any, src: Any, dst: Any, R: Any, interpolation: str, src_mask: Any, border: Any,
               use_cv2: bool) -> Tuple[Any, Any]:
    """``camgeo.warp`` for batches (see the module docstring)."""
    _check_interp(interpolation)
    sb, db = CameraBatch(src, "src"), CameraBatch(dst, "dst")
    torch_in = is_torch(image) or (isinstance(image, (list, tuple)) and bool(image) and is_torch(image[0]))
    img_n = len(image) if isinstance(image, (list, tuple)) else None
    n = batch_size(src=sb.n, dst=db.n, R=rotation_batch_size(R), image=img_n)
    if torch_in:
        import torch

        if n is None and isinstance(image, (list, tuple)):
            n = len(image)
        x = stack_torch(image, sb, n, "image", lead=1)
        dtype = x.dtype if x.is_floating_point() else torch.float32
        like: Any = torch.zeros((), dtype=dtype, device=x.device)
        us, vs, valid = batch_map(sb, db, R, like, n)
        if n is not None:
            valid = apply_mask_b(valid, us, vs, masks_batch(src_mask, sb, n, like, "src_mask"), sb, interpolation)
        elif src_mask is not None:
            from ._warpmap import _apply_mask

            valid = _apply_mask(valid, us, vs, src_mask, sb.groups[0][1], interpolation)
        u, v = _sampling_uv_b(us, vs, valid, sb)
        Hm, Wm = sb.max_size
        grid = torch.stack([(2.0 * u + 1.0) / Wm - 1.0, (2.0 * v + 1.0) / Hm - 1.0], dim=-1)
        # nothing batched (tensor-parameter cameras only): the image keeps its CHW / NCHW layout
        return _grid_sample(x if n is not None else image, grid, valid, interpolation, border), valid
    if n is None:
        raise ValueError("a NumPy batch warp needs the batch size from a camera batch, a list or R (B, 3, 3)")
    items = numpy_elements(image, sb, n, "image")
    dt = np.float64 if (items[0].dtype == np.float64 and not (use_cv2 and _cv2 is not None)) else np.float32
    like = np.zeros((), dtype=dt)
    us, vs, valid = batch_map(sb, db, R, like, n)
    valid = apply_mask_b(valid, us, vs, masks_batch(src_mask, sb, n, like, "src_mask"), sb, interpolation)
    u, v = _sampling_uv_b(us, vs, valid, sb)
    outs = []
    for i, im in enumerate(items):
        _border_array(border, im.shape[2] if im.ndim == 3 else 1, im.dtype)
        if dt == np.float64:
            outs.append(_remap_pure(im, u[i], v[i], interpolation, border))
        else:
            outs.append(_remap_numpy(im, u[i], v[i], interpolation, border, use_cv2))
    return np.stack(outs), valid


def sampling_map_batch(src: Any, dst: Any, R: Any, like: Any, dtype: Any) -> Tuple[Any, Any]:
    """``camgeo.sampling_map`` for batches: ``(B, h, w, 2)`` coordinates and ``(B, h, w)`` validity."""
    sb, db = CameraBatch(src, "src"), CameraBatch(dst, "dst")
    n = batch_size(src=sb.n, dst=db.n, R=rotation_batch_size(R))
    if like is None:
        dt = np.dtype(np.float64 if dtype is None else dtype)
        if dt.type not in (np.float32, np.float64):
            raise TypeError(f"dtype must be float32 or float64, got {dt}")
        like = np.zeros((), dtype=dt)
    elif is_torch(like):
        if not like.is_floating_point():
            import torch

            like = torch.zeros((), dtype=torch.float32, device=like.device)
    else:
        like = np.zeros((), dtype=np.asarray(like).dtype)
    us, vs, valid = batch_map(sb, db, R, like, n)
    xp = namespace(us)
    uv = xp.stack([us, vs], axis=-1)
    if is_torch(uv):
        import torch

        return torch.where(valid[..., None], uv, torch.full_like(uv, INVALID_PIXEL)), valid
    return np.where(valid[..., None], uv, INVALID_PIXEL).astype(uv.dtype, copy=False), valid


def depth_elements_to_range(depth: Any, cams: CameraBatch, n: int, kind: str) -> Any:
    """Per-element ``z -> range`` (and validity) of a stacked ``(n, H_max, W_max)`` depth."""
    from .depth import z_to_range

    if kind == "range":
        return depth
    parts = []
    for i in range(n):
        h, w = cams.size_of(i)
        r, _ = z_to_range(depth[i, :h, :w], cams.element(i))
        full = depth[i] * 0
        full[:h, :w] = r
        parts.append(full)
    return namespace(depth).stack(parts, axis=0)


def warp_depth_batch(depth: Any, src: Any, dst: Any, R: Any, kind: str, out_kind: str, mode: str,
                     src_mask: Any, sample: Any) -> Tuple[Any, Any]:
    """``camgeo.warp_depth`` for batches; ``sample`` is the depth sampler of ``camgeo.warping``."""
    from .depth import range_to_z

    sb, db = CameraBatch(src, "src"), CameraBatch(dst, "dst")
    torch_in = is_torch(depth) or (isinstance(depth, (list, tuple)) and bool(depth) and is_torch(depth[0]))
    n = batch_size(src=sb.n, dst=db.n, R=rotation_batch_size(R),
                   depth=len(depth) if isinstance(depth, (list, tuple)) else None)
    if torch_in:
        import torch

        if n is None:
            raise ValueError("a batch depth warp of one shared camera needs R (B, 3, 3) or a list of depth maps")
        d = stack_torch(depth, sb, n, "depth", lead=0)
        if not d.is_floating_point():
            raise TypeError(f"depth must be a floating point tensor, got dtype {d.dtype}")
        like: Any = torch.zeros((), dtype=d.dtype, device=d.device)
    else:
        if n is None:
            raise ValueError("a NumPy batch depth warp needs the batch size from a camera batch, a list or R (B, 3, 3)")
        items = numpy_elements(depth, sb, n, "depth", depth=True)
        Hm, Wm = sb.max_size
        d = np.zeros((n, Hm, Wm), dtype=np.result_type(*[i.dtype for i in items]))
        for i, it in enumerate(items):
            d[i, : it.shape[0], : it.shape[1]] = it
        like = np.zeros((), dtype=np.float64)
    if d.ndim != 3 or d.shape[0] != n:
        raise ValueError(f"depth must be (B, H, W) for a batch of {n}, got shape {tuple(d.shape)}")
    rng = depth_elements_to_range(d, sb, n, kind)
    m = masks_batch(src_mask, sb, n, d, "src_mask")
    if is_torch(d):
        ok = torch.isfinite(rng) & (rng > 0)
        if m is not None:
            ok = ok & m
        rng = torch.where(ok, rng, torch.zeros((), dtype=rng.dtype, device=rng.device))
    else:
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(rng) & (rng > 0)
        if m is not None:
            ok &= m
        rng = np.where(ok, rng, 0).astype(d.dtype, copy=False)
    us, vs, vmap = batch_map(sb, db, R, like, n)
    W = _per_element(sb.widths, us, 2)
    H = _per_element(sb.heights, us, 2)
    bidx: Any = np.arange(n).reshape(n, 1, 1)
    if is_torch(us):
        bidx = torch.as_tensor(bidx, device=us.device)
        W, H = W.long(), H.long()
    else:
        W, H = W.astype(np.intp), H.astype(np.intp)
    out, valid = sample(rng, ok, us, vs, vmap, W, H, mode, bidx)
    if out_kind == "z":
        zs, oks = [], []
        for i in range(n):
            z, zok = range_to_z(out[i], db.element(0 if db.shared else i))
            zs.append(z)
            oks.append(zok)
        out, valid = namespace(out).stack(zs, axis=0), valid & namespace(valid).stack(oks, axis=0)
    if is_torch(out):
        out = out * valid.to(out.dtype)
    else:
        out = np.where(valid, out, 0).astype(d.dtype, copy=False)
    return out, valid

