"""Resample an image taken by one camera into the image of another camera.

Both cameras share their centre; ``R = R_dst_from_src`` rotates source-frame
rays into the destination frame (``None`` is the identity).  For every
destination pixel centre the map is

    ray_dst = dst.unproject(uv_dst)          (unit ray)
    ray_src = R^T ray_dst
    uv_src  = src.project(ray_src)

and the output pixel is the source image sampled at ``uv_src``.  A destination
pixel is **valid** when its ray is valid for ``dst``, the ray projects validly
into ``src``, ``uv_src`` lies inside the source image rectangle
``[-0.5, W-0.5] x [-0.5, H-0.5]`` and (when given) the source pixels it samples
are inside ``src_mask`` (the nearest one for nearest sampling, all four
contributing neighbours for bilinear sampling) and the sampled value is finite (a NaN or inf
pixel of a float image is a hole, as in :func:`warp_depth`).  Invalid pixels are set to ``border``.

Sampling keeps the project-wide pixel convention (the centre of the top-left
pixel is ``(0, 0)``).  Between the outermost pixel centres and the image edge
the edge pixel is replicated.  NumPy images go through ``cv2.remap`` when
OpenCV is importable (its bilinear weights are quantised to 1/32 pixel) and
through an exact NumPy implementation otherwise; Torch tensors go through
``torch.nn.functional.grid_sample`` (``align_corners=False``), batched, on any
device and differentiable with respect to the image (and to ``R`` when it is a
tensor).

The sampling map and the argument checks that shape it live in
``camgeo._warpmap`` (``camgeo.maps`` caches the map), the samplers in
``camgeo._remap``; this module is the public warp API.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np

from ..backend import is_torch
from ..cameras.base import CameraModel, Cameras
from ..depth import _check_camera, _check_depth
from ._batchwarp import BatchWarper, batch_sampling_map, is_batched, warp_batch, warp_depth_batch
from ._fastmap import erp_source_map
from ._remap import (
    _border_array,
    _check_numpy_image,
    _check_torch_image,
    _cv2,
    _cv2_remap,
    _grid_from_uv,
    _grid_sample,
    _remap_numpy,
    _remap_pure,
    finite_samples,
)
from ._warpmap import (
    _FAR,
    _apply_mask,
    _check_interp,
    _check_rotation,
    _clip,
    _compute_map,
    _invalid_marked,
    _sampling_uv,
    check_mask,
)
from ._warpmap import _compute_map_reference as _compute_map_reference  # re-exported for tests and benchmarks

__all__ = ["warp", "warp_depth", "Warper", "sampling_map"]


# ------------------------------------------------------------------- public
def warp(
    image: Any,
    src: Cameras,
    dst: Cameras,
    R: Any = None,
    interpolation: str = "bilinear",
    src_mask: Any = None,
    border: Union[float, Sequence[float]] = 0,
    use_cv2: bool = True,
) -> Tuple[Any, Any]:
    """Resample ``image`` (taken by ``src``) into the image of ``dst``.

    Args:
        image: NumPy ``(H, W)`` / ``(H, W, C)`` array (uint8, uint16, int16,
            float32, float64) or Torch ``(C, H, W)`` / ``(N, C, H, W)`` tensor,
            of the size of ``src``.
        src: camera of ``image``.
        dst: camera of the output.
        R: ``R_dst_from_src`` (3x3 NumPy or Torch), ``None`` for the identity.
        interpolation: ``"bilinear"`` or ``"nearest"``.
        src_mask: optional boolean ``(H, W)`` mask of usable source pixels.
        border: value of invalid output pixels (scalar or one per channel).
        use_cv2: use ``cv2.remap`` for NumPy images when OpenCV is installed
            (``False`` forces the pure NumPy sampler).

    Returns:
        ``(out, valid)``: the warped image (``dst`` size, same framework, layout
        and dtype as ``image``) and the boolean ``valid`` ``(H_dst, W_dst)``.
        Inputs are never modified.  Output pixels whose sampled value is not finite
        (a NaN / inf source pixel contributed, in any channel; for an ``(N, C, H, W)``
        tensor, in any of its images) are invalid and hold ``border``: ``out[valid]``
        is finite.  Non-finite images are not refused (``docs/geometry/warp.md``).

    Batches: ``src`` / ``dst`` may be cameras of batch shape ``(B,)`` or lists of ``B`` cameras
    of any models and sizes, ``R`` ``(B, 3, 3)``; ``image`` is then a Torch ``(B, C, H, W)``
    tensor or a list of ``(C, H_i, W_i)`` tensors (NumPy: ``(B, H, W[, C])`` or a list) and
    ``src_mask`` one mask, ``(B, H, W)`` or a list; the result is ``(B, ...)`` with ``valid``
    ``(B, h, w)``, each element what the single call gives.  Tensor parameters make the warp
    differentiable with respect to them (``docs/geometry/batched.md``).
    """
    if is_batched(src, dst, R=R):
        return warp_batch(image, src, dst, R, interpolation, src_mask, border, use_cv2)
    src = _check_camera(src, "src")
    dst = _check_camera(dst, "dst")
    _check_interp(interpolation)
    if is_torch(image):
        _check_torch_image(image, src)
        import torch

        like_dtype = image.dtype if image.is_floating_point() else torch.float32
        like = torch.zeros((), dtype=like_dtype, device=image.device)
        fast = None
        if image.device.type == "cpu" and like_dtype == torch.float32 and not is_torch(R):
            # a CPU image into an ERP patch: the fused NumPy kernels build the map
            fast = erp_source_map(src, dst, _check_rotation(R, np.zeros((), np.float64)))
        if fast is not None:
            us, vs, valid = (torch.from_numpy(a) for a in fast)
        else:
            us, vs, valid = _compute_map(src, dst, R, like)
        valid = _apply_mask(valid, us, vs, src_mask, src, interpolation)
        u, v = _sampling_uv(us, vs, valid, src.width - 1, src.height - 1)
        grid = _grid_from_uv(u, v, src)
        return finite_samples(_grid_sample(image, grid, valid, interpolation, border), valid, border)
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a NumPy array or a Torch tensor, got {type(image).__name__}")
    _check_numpy_image(image, src)
    _border_array(border, image.shape[2] if image.ndim == 3 else 1, image.dtype)
    dt = np.float64 if (image.dtype == np.float64 and not (use_cv2 and _cv2 is not None)) else np.float32
    if dt == np.float32 and src_mask is None:
        # camera image -> ERP patch: the fused kernels emit remap-ready maps directly
        fast = erp_source_map(src, dst, _check_rotation(R, np.zeros((), np.float64)), sampling=True, far=_FAR)
        if fast is not None:
            return finite_samples(_remap_numpy(image, fast[0], fast[1], interpolation, border, use_cv2), fast[2],
                                  border)
    us, vs, valid = _compute_map(src, dst, R, np.zeros((), dtype=dt))
    valid = _apply_mask(valid, us, vs, src_mask, src, interpolation)
    u, v = _sampling_uv(us, vs, valid, src.width - 1, src.height - 1, dtype=dt)
    return finite_samples(_remap_numpy(image, u, v, interpolation, border, use_cv2), valid, border)


def sampling_map(
    src: Cameras, dst: Cameras, R: Any = None, like: Any = None, dtype: Any = None
) -> Tuple[Any, Any]:
    """Where every destination pixel samples the source image.

    Args:
        src: camera of the source image.
        dst: camera of the output image.
        R: ``R_dst_from_src`` (3x3), ``None`` for the identity.
        like: a Torch tensor to compute the map in Torch (its dtype and device);
            ``None`` computes in NumPy.
        dtype: NumPy float dtype of the computation when ``like`` is None
            (default float64).

    Returns:
        ``(map_uv, valid)``: ``map_uv`` ``(H_dst, W_dst, 2)`` source pixel
        coordinates (``-1`` where invalid) and the boolean ``valid`` ``(H_dst, W_dst)``
        (ray valid in both cameras and inside the source image rectangle).

    Example:
        >>> import camgeo
        >>> cam = camgeo.Pinhole(width=4, height=3, fx=2, fy=2, cx=1.5, cy=1)
        >>> uv, ok = sampling_map(cam, cam)
        >>> bool(ok.all()), uv[2, 3].tolist()
        (True, [3.0, 2.0])

    Batches as for :func:`warp`: ``(B, h, w, 2)`` and ``(B, h, w)``.
    """
    single = None if is_batched(src, dst, R=R) else (_check_camera(src, "src"), _check_camera(dst, "dst"))
    if like is not None and not is_torch(like):
        like = np.zeros((), dtype=np.asarray(like).dtype)
    if like is None:
        dt = np.dtype(np.float64 if dtype is None else dtype)
        if dt.type not in (np.float32, np.float64):
            raise TypeError(f"dtype must be float32 or float64, got {dt}")
        like = np.zeros((), dtype=dt)
    elif is_torch(like) and not like.is_floating_point():
        import torch

        like = torch.zeros((), dtype=torch.float32, device=like.device)
    us, vs, valid = batch_sampling_map(src, dst, R, like) if single is None else _compute_map(*single, R, like)
    return _invalid_marked(us, vs, valid), valid


class Warper:
    """A precomputed ``src -> dst`` warp: the map is built once, each call is one remap.

    Args:
        src: camera of the input images.
        dst: camera of the output images.
        R: ``R_dst_from_src`` (3x3), ``None`` for the identity.
        interpolation: ``"bilinear"`` or ``"nearest"``.
        src_mask: optional boolean ``(H, W)`` source mask (folded into ``valid``).
        border: value of invalid output pixels.
        fixed_point: convert the OpenCV map to fixed point (``cv2.convertMaps``,
            ``CV_16SC2``), which remaps faster; ``None`` chooses it for OpenCV.

    Attributes:
        valid: boolean ``(H_dst, W_dst)`` NumPy mask of valid output pixels.
        map_uv: float32 ``(H_dst, W_dst, 2)`` source coordinates (``-1`` invalid).

    Batches as for :func:`warp` (e.g. the cameras of a rig into their patches, once): ``valid``
    and ``map_uv`` get a leading ``B`` and each call takes ``B`` images (parameters are read as
    numbers: for gradients call :func:`warp`).

    Example:
        >>> import numpy as np, camgeo
        >>> cam = camgeo.Pinhole(width=8, height=6, fx=5, fy=5, cx=3.5, cy=2.5)
        >>> w = Warper(cam, cam, interpolation="nearest")
        >>> img = np.arange(48, dtype=np.uint8).reshape(6, 8)
        >>> out, ok = w(img)
        >>> bool((out == img).all() and ok.all())
        True
    """

    def __init__(
        self,
        src: Cameras,
        dst: Cameras,
        R: Any = None,
        interpolation: str = "bilinear",
        src_mask: Any = None,
        border: Union[float, Sequence[float]] = 0,
        fixed_point: Optional[bool] = None,
    ) -> None:
        self._batch: Optional[BatchWarper] = None
        if is_batched(src, dst, R=R):  # a camera batch or list: one map per element
            self._batch = BatchWarper(src, dst, R, interpolation, src_mask, border)
            self.src, self.dst, self.interpolation, self.border = src, dst, interpolation, border
            self.valid, self.map_uv = self._batch.valid, self._batch.map_uv
            return
        src = _check_camera(src, "src")
        dst = _check_camera(dst, "dst")
        self.src, self.dst = src, dst
        self._src = src  # typed as the one camera it is here (self.src may be a batch)
        self.interpolation = _check_interp(interpolation)
        self.border = border
        us, vs, valid = _compute_map(src, dst, R, np.zeros((), dtype=np.float32))
        valid = _apply_mask(valid, us, vs, src_mask, src, interpolation)
        self.map_uv = _invalid_marked(us, vs, valid).astype(np.float32, copy=False)
        self.valid = valid
        self._u, self._v = _sampling_uv(us, vs, valid, src.width - 1, src.height - 1, dtype=np.float32)
        self._fixed = None
        if fixed_point is None:
            fixed_point = _cv2 is not None
        if fixed_point and _cv2 is not None:
            self._fixed = _cv2.convertMaps(
                self._u, self._v, _cv2.CV_16SC2, nninterpolation=interpolation == "nearest"
            )
        self._grids: dict = {}

    def _grid(self, like: Any) -> Any:
        import torch

        dtype = like.dtype if like.is_floating_point() else torch.float32
        key = (str(like.device), dtype)
        if key not in self._grids:
            u = torch.as_tensor(self._u, device=like.device, dtype=dtype)
            v = torch.as_tensor(self._v, device=like.device, dtype=dtype)
            valid = torch.as_tensor(self.valid, device=like.device)
            self._grids[key] = (_grid_from_uv(u, v, self._src), valid)
        return self._grids[key]

    def __call__(self, image: Any) -> Tuple[Any, Any]:
        """Warp one image (NumPy HW/HWC or Torch CHW/NCHW; a batch as for :func:`warp`); returns
        ``(out, valid)``."""
        if self._batch is not None:
            return self._batch(image)
        if is_torch(image):
            _check_torch_image(image, self._src)
            grid, valid = self._grid(image)
            return finite_samples(_grid_sample(image, grid, valid, self.interpolation, self.border), valid, self.border)
        if not isinstance(image, np.ndarray):
            raise TypeError(f"image must be a NumPy array or a Torch tensor, got {type(image).__name__}")
        _check_numpy_image(image, self._src)
        if _cv2 is not None:
            flag = _cv2.INTER_LINEAR if self.interpolation == "bilinear" else _cv2.INTER_NEAREST
            if self._fixed is not None:
                m1, m2 = self._fixed
                if flag == _cv2.INTER_NEAREST:
                    m2 = None
                return finite_samples(_cv2_remap(image, m1, m2, flag, self.border), self.valid, self.border)
            return finite_samples(_cv2_remap(image, self._u, self._v, flag, self.border), self.valid, self.border)
        return finite_samples(_remap_pure(image, self._u, self._v, self.interpolation, self.border), self.valid,
                              self.border)


# -------------------------------------------------------------------- depth
_KINDS = ("range", "z")
_DEPTH_MODES = ("nearest", "valid_bilinear")


def _check_kind(kind: Any, name: str) -> str:
    if kind not in _KINDS:
        raise ValueError(f"{name} must be 'range' or 'z', got {kind!r}")
    return kind


def warp_depth(
    depth: Any,
    src: Cameras,
    dst: Cameras,
    R: Any = None,
    kind: str = "range",
    out_kind: Optional[str] = None,
    mode: str = "nearest",
    src_mask: Any = None,
) -> Tuple[Any, Any]:
    """Warp a depth map without ever mixing valid depth with invalid pixels.

    Depth is resampled as Euclidean **range** (a rotation about the common
    centre preserves range but not z), then converted to ``out_kind``.
    Source pixels count as valid when finite, ``> 0`` and inside ``src_mask``.

    Args:
        depth: ``(..., H, W)`` float NumPy array or Torch tensor (``src`` size).
        src: camera of ``depth``.
        dst: camera of the output.
        R: ``R_dst_from_src`` (3x3), ``None`` for the identity.
        kind: what ``depth`` holds, ``"range"`` or ``"z"``.
        out_kind: what the output holds (default: ``kind``).
        mode: ``"nearest"`` (take the nearest source pixel) or
            ``"valid_bilinear"`` (bilinear weights renormalised over the valid
            neighbours only).  In both modes an output pixel is valid exactly
            when its nearest source pixel is valid.
        src_mask: optional boolean ``(H, W)`` mask of usable source pixels.

    Returns:
        ``(depth_out, valid)`` with ``depth_out`` ``(..., H_dst, W_dst)`` (0 where
        invalid) and boolean ``valid`` ``(..., H_dst, W_dst)``.

    Batches as for :func:`warp`: ``depth`` ``(B, H, W)`` or a list of ``(H_i, W_i)`` maps.
    """
    from ..depth import range_to_z

    _check_kind(kind, "kind")
    out_kind = kind if out_kind is None else _check_kind(out_kind, "out_kind")
    if mode not in _DEPTH_MODES:
        raise ValueError(f"mode must be one of {_DEPTH_MODES}, got {mode!r}")
    if is_batched(src, dst, R=R):
        return warp_depth_batch(depth, src, dst, R, kind, out_kind, mode, src_mask, _sample_depth)
    src = _check_camera(src, "src")
    dst = _check_camera(dst, "dst")
    depth = _check_depth(depth, src)
    rng, ok = _usable_range(depth, src, kind, src_mask)
    like: Any = np.zeros((), dtype=np.float64)
    if is_torch(depth):
        import torch

        like = torch.zeros((), dtype=depth.dtype, device=depth.device)
    us, vs, vmap = _compute_map(src, dst, R, like)
    out: Any
    out, valid = _sample_depth(rng, ok, us, vs, vmap, src.width, src.height, mode)
    if out_kind == "z":
        out, valid2 = range_to_z(out, dst)
        valid = valid & valid2
    return _zero_invalid(out, valid, depth.dtype), valid


def _usable_range(depth: Any, src: CameraModel, kind: str, src_mask: Any,
                  mask_name: str = "src_mask") -> Tuple[Any, Any]:
    """``(range, ok)`` of a checked depth map of ``src``: usable where finite, ``> 0`` (and, for a
    z-buffer, on a ray with ``r_z > 0``) and inside ``src_mask``; 0 elsewhere."""
    from ..depth import z_to_range

    if kind == "z":
        rng, ok = z_to_range(depth, src)
    else:
        rng = depth
        ok = (depth > 0) & _isfinite(depth)
    src_mask = check_mask(src_mask, src, mask_name)
    if src_mask is not None:
        m = src_mask
        if is_torch(depth) and not is_torch(m):
            import torch

            m = torch.as_tensor(np.asarray(m), device=depth.device)
        elif not is_torch(depth) and is_torch(m):
            m = m.detach().cpu().numpy()
        ok = ok & (m.to(device=depth.device).bool() if is_torch(m) else np.asarray(m, dtype=bool))
    if is_torch(depth):
        import torch

        return torch.where(ok, rng, torch.zeros((), dtype=depth.dtype, device=depth.device)), ok
    return np.where(ok, rng, 0).astype(depth.dtype, copy=False), ok


def _zero_invalid(out: Any, valid: Any, dtype: Any) -> Any:
    """Sampled depth with 0 where not ``valid`` (NumPy results cast to ``dtype``)."""
    if is_torch(out):
        return out * valid.to(out.dtype)
    return np.where(valid, out, 0).astype(dtype, copy=False)


def _isfinite(x: Any) -> Any:
    if is_torch(x):
        import torch

        return torch.isfinite(x)
    return np.isfinite(x)


def _pixels(a: Any, yi: Any, xi: Any) -> Any:
    return a[..., yi, xi]


def _sample_depth(rng: Any, ok: Any, u: Any, v: Any, vmap: Any, w: Any, h: Any, mode: str,
                  at: Callable[[Any, Any, Any], Any] = _pixels) -> Tuple[Any, Any]:
    """Sample range ``rng`` (valid where ``ok``) at ``(u, v)``; ``w, h``: the source size (numbers,
    or ``(B, 1, 1)`` integer arrays of each element's size in a batch); ``at(a, yi, xi)`` reads
    pixels of ``rng`` / ``ok`` (a batch reads each element's own map, ``camgeo._batchwarp.Pixels``)."""
    out: Any
    wgt: Any
    xc: Any
    yc: Any

    torch_mode = is_torch(u)
    if torch_mode:
        import torch

        iu = _clip(torch.round(u).long(), w - 1)
        iv = _clip(torch.round(v).long(), h - 1)
    else:
        iu = _clip(np.rint(u), w - 1).astype(np.intp)
        iv = _clip(np.rint(v), h - 1).astype(np.intp)
    valid = vmap & at(ok, iv, iu)
    if mode == "nearest":
        out = at(rng, iv, iu)
        return out, valid
    # valid_bilinear: the four neighbours, weights over valid neighbours only
    if torch_mode:
        import torch

        x0f = torch.floor(u)
        y0f = torch.floor(v)
        ax, ay = u - x0f, v - y0f
        x0, y0 = x0f.long(), y0f.long()
    else:
        x0f, y0f = np.floor(u), np.floor(v)
        ax, ay = u - x0f, v - y0f
        x0, y0 = x0f.astype(np.intp), y0f.astype(np.intp)
    num: Any = 0.0
    den: Any = 0.0
    for dy, wy in ((0, 1 - ay), (1, ay)):
        for dx, wx in ((0, 1 - ax), (1, ax)):
            xi, yi = x0 + dx, y0 + dy
            inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
            xc, yc = _clip(xi, w - 1), _clip(yi, h - 1)
            good = inside & at(ok, yc, xc)
            wgt = wx * wy
            wgt = wgt * good.to(wgt.dtype) if torch_mode else np.where(good, wgt, 0.0)
            num = num + wgt * at(rng, yc, xc)
            den = den + wgt
    if torch_mode:
        safe = torch.where(den > 0, den, torch.ones_like(den))
        out = torch.where(valid & (den > 0), num / safe, torch.zeros_like(num))
    else:
        out = np.where(valid & (den > 0), num / np.where(den > 0, den, 1.0), 0.0)
    return out, valid & (den > 0)
