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
contributing neighbours for bilinear sampling).  Invalid pixels are set to ``border``.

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

from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np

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
)
from ._warpmap import (
    _FAR,
    _apply_mask,
    _check_interp,
    _check_rotation,
    _compute_map,
    _sampling_uv,
    check_mask,
    sampling_map,
)
from ._warpmap import _compute_map_reference as _compute_map_reference  # re-exported for tests and benchmarks
from .backend import is_torch
from .cameras.base import INVALID_PIXEL, CameraModel
from .depth import _check_camera, _check_depth

__all__ = ["warp", "warp_depth", "Warper", "sampling_map"]


# ------------------------------------------------------------------- public
def warp(
    image: Any,
    src: CameraModel,
    dst: CameraModel,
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
        Inputs are never modified.
    """
    _check_camera(src, "src")
    _check_camera(dst, "dst")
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
        u, v = _sampling_uv(us, vs, valid, src)
        grid = _grid_from_uv(u, v, src)
        return _grid_sample(image, grid, valid, interpolation, border), valid
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a NumPy array or a Torch tensor, got {type(image).__name__}")
    _check_numpy_image(image, src)
    _border_array(border, image.shape[2] if image.ndim == 3 else 1, image.dtype)
    dt = np.float64 if (image.dtype == np.float64 and not (use_cv2 and _cv2 is not None)) else np.float32
    if dt == np.float32 and src_mask is None:
        # camera image -> ERP patch: the fused kernels emit remap-ready maps directly
        fast = erp_source_map(src, dst, _check_rotation(R, np.zeros((), np.float64)), sampling=True, far=_FAR)
        if fast is not None:
            return _remap_numpy(image, fast[0], fast[1], interpolation, border, use_cv2), fast[2]
    us, vs, valid = _compute_map(src, dst, R, np.zeros((), dtype=dt))
    valid = _apply_mask(valid, us, vs, src_mask, src, interpolation)
    if dt == np.float64:
        u = np.where(valid, np.clip(us, 0, src.width - 1), _FAR)
        v = np.where(valid, np.clip(vs, 0, src.height - 1), _FAR)
    else:
        u, v = _sampling_uv(us, vs, valid, src)
    return _remap_numpy(image, u, v, interpolation, border, use_cv2), valid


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
        src: CameraModel,
        dst: CameraModel,
        R: Any = None,
        interpolation: str = "bilinear",
        src_mask: Any = None,
        border: Union[float, Sequence[float]] = 0,
        fixed_point: Optional[bool] = None,
    ) -> None:
        self.src = _check_camera(src, "src")
        self.dst = _check_camera(dst, "dst")
        self.interpolation = _check_interp(interpolation)
        self.border = border
        us, vs, valid = _compute_map(src, dst, R, np.zeros((), dtype=np.float32))
        valid = _apply_mask(valid, us, vs, src_mask, src, interpolation)
        uv = np.stack([us, vs], axis=-1)
        self.map_uv = np.where(valid[..., None], uv, np.float32(INVALID_PIXEL)).astype(np.float32)
        self.valid = valid
        self._u, self._v = _sampling_uv(us, vs, valid, src)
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
            self._grids[key] = (_grid_from_uv(u, v, self.src), valid)
        return self._grids[key]

    def __call__(self, image: Any) -> Tuple[Any, Any]:
        """Warp one image (NumPy HW/HWC or Torch CHW/NCHW); returns ``(out, valid)``."""
        if is_torch(image):
            _check_torch_image(image, self.src)
            grid, valid = self._grid(image)
            return _grid_sample(image, grid, valid, self.interpolation, self.border), valid
        if not isinstance(image, np.ndarray):
            raise TypeError(f"image must be a NumPy array or a Torch tensor, got {type(image).__name__}")
        _check_numpy_image(image, self.src)
        if _cv2 is not None:
            flag = _cv2.INTER_LINEAR if self.interpolation == "bilinear" else _cv2.INTER_NEAREST
            if self._fixed is not None:
                m1, m2 = self._fixed
                if flag == _cv2.INTER_NEAREST:
                    m2 = None
                return _cv2_remap(image, m1, m2, flag, self.border), self.valid
            return _cv2_remap(image, self._u, self._v, flag, self.border), self.valid
        return _remap_pure(image, self._u, self._v, self.interpolation, self.border), self.valid


# -------------------------------------------------------------------- depth
_KINDS = ("range", "z")
_DEPTH_MODES = ("nearest", "valid_bilinear")


def _check_kind(kind: Any, name: str) -> str:
    if kind not in _KINDS:
        raise ValueError(f"{name} must be 'range' or 'z', got {kind!r}")
    return kind


def warp_depth(
    depth: Any,
    src: CameraModel,
    dst: CameraModel,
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
    """
    from .depth import range_to_z, z_to_range

    _check_camera(src, "src")
    _check_camera(dst, "dst")
    _check_kind(kind, "kind")
    out_kind = kind if out_kind is None else _check_kind(out_kind, "out_kind")
    if mode not in _DEPTH_MODES:
        raise ValueError(f"mode must be one of {_DEPTH_MODES}, got {mode!r}")
    depth = _check_depth(depth, src)
    if kind == "z":
        rng, ok = z_to_range(depth, src)
    else:
        rng = depth
        ok = (depth > 0) & _isfinite(depth)
    src_mask = check_mask(src_mask, src)
    if src_mask is not None:
        m = src_mask
        if is_torch(depth) and not is_torch(m):
            import torch

            m = torch.as_tensor(np.asarray(m), device=depth.device)
        elif not is_torch(depth) and is_torch(m):
            m = m.detach().cpu().numpy()
        ok = ok & (m.bool() if is_torch(m) else np.asarray(m, dtype=bool))
    if is_torch(depth):
        import torch

        zero = torch.zeros((), dtype=depth.dtype, device=depth.device)
        rng = torch.where(ok, rng, zero)
        like: Any = torch.zeros((), dtype=depth.dtype, device=depth.device)
    else:
        rng = np.where(ok, rng, 0).astype(depth.dtype, copy=False)
        like = np.zeros((), dtype=np.float64)
    us, vs, vmap = _compute_map(src, dst, R, like)
    out: Any
    out, valid = _sample_depth(rng, ok, us, vs, vmap, src, mode)
    if out_kind == "z":
        out, valid2 = range_to_z(out, dst)
        valid = valid & valid2
    if is_torch(out):
        out = out * valid.to(out.dtype)
    else:
        out = np.where(valid, out, 0).astype(depth.dtype, copy=False)
    return out, valid


def _isfinite(x: Any) -> Any:
    if is_torch(x):
        import torch

        return torch.isfinite(x)
    return np.isfinite(x)


def _sample_depth(rng: Any, ok: Any, u: Any, v: Any, vmap: Any, src: CameraModel, mode: str) -> Tuple[Any, Any]:
    out: Any
    wgt: Any
    xc: Any
    yc: Any
    w, h = src.width, src.height
    torch_mode = is_torch(rng)
    if torch_mode:
        import torch

        iu = torch.round(u).long().clamp(0, w - 1)
        iv = torch.round(v).long().clamp(0, h - 1)
    else:
        iu = np.clip(np.rint(u), 0, w - 1).astype(np.intp)
        iv = np.clip(np.rint(v), 0, h - 1).astype(np.intp)
    valid = vmap & ok[..., iv, iu]
    if mode == "nearest":
        out = rng[..., iv, iu]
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
            if torch_mode:
                xc, yc = xi.clamp(0, w - 1), yi.clamp(0, h - 1)
            else:
                xc, yc = np.clip(xi, 0, w - 1), np.clip(yi, 0, h - 1)
            good = inside & ok[..., yc, xc]
            wgt = wx * wy
            wgt = wgt * good.to(wgt.dtype) if torch_mode else np.where(good, wgt, 0.0)
            num = num + wgt * rng[..., yc, xc]
            den = den + wgt
    if torch_mode:
        safe = torch.where(den > 0, den, torch.ones_like(den))
        out = torch.where(valid & (den > 0), num / safe, torch.zeros_like(num))
    else:
        out = np.where(valid & (den > 0), num / np.where(den > 0, den, 1.0), 0.0)
    return out, valid & (den > 0)
