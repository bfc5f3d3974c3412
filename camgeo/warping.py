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
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np

from ._fastmap import erp_source_map
from .backend import is_torch, namespace
from .cameras.base import INVALID_PIXEL, CameraModel
from .depth import _check_camera, _check_depth

__all__ = ["warp", "warp_depth", "Warper", "sampling_map"]

_INTERP = ("bilinear", "nearest")
_NP_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)
# invalid map entries are sent this far outside the source image, so that a
# constant-border remap writes the border value there without an extra pass
_FAR = -16.0

_cv2: Any
try:  # OpenCV is optional
    import cv2 as _cv2
except ImportError:  # pragma: no cover - exercised through the use_cv2 switch
    _cv2 = None


# ---------------------------------------------------------------- validation
def _check_interp(interpolation: str, name: str = "interpolation") -> str:
    if interpolation not in _INTERP:
        raise ValueError(f"{name} must be one of {_INTERP}, got {interpolation!r}")
    return interpolation


def _check_rotation(R: Any, like: Any) -> Any:
    """R as a (3, 3) array in the framework / dtype / device of ``like`` (or None)."""
    if R is None:
        return None
    if is_torch(R):
        if tuple(R.shape) != (3, 3):
            raise ValueError(f"R must have shape (3, 3), got {tuple(R.shape)}")
        if not R.is_floating_point():
            raise TypeError(f"R must be a floating point matrix, got dtype {R.dtype}")
        if is_torch(like):
            return R.to(dtype=like.dtype, device=like.device)
        return R.detach().cpu().numpy().astype(like.dtype)
    M = np.asarray(R)
    if M.shape != (3, 3):
        raise ValueError(f"R must have shape (3, 3), got {M.shape}")
    if not np.issubdtype(M.dtype, np.floating) and not np.issubdtype(M.dtype, np.integer):
        raise TypeError(f"R must be a real matrix, got dtype {M.dtype}")
    M = M.astype(np.float64)
    if not np.all(np.isfinite(M)):
        raise ValueError("R must be finite")
    if np.abs(M @ M.T - np.eye(3)).max() > 1e-5:
        raise ValueError("R must be a rotation matrix (orthonormal)")
    if is_torch(like):
        import torch

        return torch.as_tensor(M, dtype=like.dtype, device=like.device)
    return M.astype(like.dtype)


# ------------------------------------------------------------------- the map
def _compute_map(src: CameraModel, dst: CameraModel, R: Any, like: Any) -> Tuple[Any, Any, Any]:
    """The sampling map through the models' normalised-plane hooks.

    Equivalent to ``dst.unproject`` -> rotate -> ``src.project`` -> ``src.contains``
    (``_compute_map_reference``), for every model, without the per-call input
    validation of the public methods: the destination grid is finite by
    construction and the normalised coordinates are built separably, so the
    cost is the two models' own math.
    """
    if not is_torch(like) and like.dtype == np.float32:
        # an ERP patch from a camera image (image_to_erp): fused float32 kernels
        fast = erp_source_map(src, dst, _check_rotation(R, np.zeros((), np.float64)))
        if fast is not None:
            return fast
    xp = namespace(like)
    pd, ps = dst._params, src._params
    h, w = dst.height, dst.width
    if is_torch(like):
        import torch

        u = torch.arange(w, dtype=like.dtype, device=like.device)
        v = torch.arange(h, dtype=like.dtype, device=like.device)
        mx = ((u - pd["cx"]) / pd["fx"])[None, :].expand(h, w)
        my = ((v - pd["cy"]) / pd["fy"])[:, None].expand(h, w)
    else:
        dt = like.dtype
        mx = np.broadcast_to(((np.arange(w, dtype=dt) - dt.type(pd["cx"])) / dt.type(pd["fx"]))[None, :], (h, w))
        my = np.broadcast_to(((np.arange(h, dtype=dt) - dt.type(pd["cy"])) / dt.type(pd["fy"]))[:, None], (h, w))
    rays, ok_dst = dst._unproject_normalized(xp, mx, my)
    Rm = _check_rotation(R, like)
    if Rm is not None:
        rays = rays @ Rm  # row vectors: (R^T r)^T = r^T R
    mxs, mys, ok_src = src._project_normalized(xp, rays)
    us = mxs * ps["fx"] + ps["cx"]
    vs = mys * ps["fy"] + ps["cy"]
    valid = (
        ok_dst & ok_src
        & (us >= -0.5) & (us <= src.width - 0.5)
        & (vs >= -0.5) & (vs <= src.height - 0.5)
    )  # comparisons with NaN are False: non-finite results come out invalid
    return us, vs, valid


def _compute_map_reference(src: CameraModel, dst: CameraModel, R: Any, like: Any) -> Tuple[Any, Any]:
    """The same map through the public ``unproject`` / ``project`` / ``contains`` (tests)."""
    grid = dst.pixel_grid(like)
    rays, ok_dst = dst.unproject(grid)
    Rm = _check_rotation(R, grid)
    if Rm is not None:
        rays = rays @ Rm
    uv, ok_src = src.project(rays)
    valid = ok_dst & ok_src & src.contains(uv)
    return uv, valid


def sampling_map(
    src: CameraModel, dst: CameraModel, R: Any = None, like: Any = None, dtype: Any = None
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
    """
    _check_camera(src, "src")
    _check_camera(dst, "dst")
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
    us, vs, valid = _compute_map(src, dst, R, like)
    uv = namespace(us).stack([us, vs], axis=-1)
    if is_torch(uv):
        import torch

        uv = torch.where(valid[..., None], uv, torch.full_like(uv, INVALID_PIXEL))
    else:
        uv = np.where(valid[..., None], uv, INVALID_PIXEL).astype(uv.dtype, copy=False)
    return uv, valid


def _sampling_uv(us: Any, vs: Any, valid: Any, src: CameraModel) -> Tuple[Any, Any]:
    """Map coordinates for remapping: valid ones clamped to the outer pixel centres
    (edge replication), invalid ones far outside (constant border)."""
    w, h = src.width, src.height
    if is_torch(us):
        import torch

        u = torch.where(valid, us.clamp(0, w - 1), torch.full_like(us, _FAR))
        v = torch.where(valid, vs.clamp(0, h - 1), torch.full_like(vs, _FAR))
        return u, v
    u = np.clip(us, 0, w - 1).astype(np.float32, copy=False)
    v = np.clip(vs, 0, h - 1).astype(np.float32, copy=False)
    inv = ~valid
    np.putmask(u, inv, _FAR)
    np.putmask(v, inv, _FAR)
    return u, v


def check_mask(mask: Any, src: CameraModel, name: str = "src_mask") -> Any:
    """``mask`` as a boolean-like ``(H, W)`` array or tensor of ``src``'s image, or None.

    NumPy arrays, Torch tensors and nested lists of bool or integer values are
    accepted; anything else is a ``TypeError`` and a wrong shape a ``ValueError``,
    both naming ``name``.
    """
    if mask is None:
        return None
    if not (is_torch(mask) or isinstance(mask, np.ndarray)):
        if not isinstance(mask, (list, tuple)):
            raise TypeError(f"{name} must be a boolean (H, W) array or tensor, got {type(mask).__name__}")
        mask = np.asarray(mask)
    kind = str(mask.dtype)
    if is_torch(mask):
        ok = not (mask.is_floating_point() or mask.is_complex())
    else:
        ok = mask.dtype == np.bool_ or np.issubdtype(mask.dtype, np.integer)
    if not ok:
        raise TypeError(f"{name} must hold booleans (or 0/1 integers), got dtype {kind}")
    h, w = src.height, src.width
    if tuple(mask.shape) != (h, w):
        raise ValueError(f"{name} must have shape {(h, w)} (the source image), got {tuple(mask.shape)}")
    return mask


def _apply_mask(valid: Any, us: Any, vs: Any, src_mask: Any, src: CameraModel,
                interpolation: str = "nearest") -> Any:
    """Fold ``src_mask`` into ``valid``: with nearest sampling the nearest source
    pixel must be in the mask, with bilinear sampling all four neighbours that
    contribute (so no masked-out pixel ever leaks into a valid output)."""
    src_mask = check_mask(src_mask, src)
    if src_mask is None:
        return valid
    h, w = src.height, src.width
    if is_torch(valid):
        import torch

        m = src_mask if is_torch(src_mask) else torch.as_tensor(np.asarray(src_mask))
        m = m.to(device=valid.device).bool()
        u = us.clamp(0, w - 1)
        v = vs.clamp(0, h - 1)
        if interpolation == "nearest":
            return valid & m[torch.round(v).long(), torch.round(u).long()]
        x0, y0 = torch.floor(u).long(), torch.floor(v).long()
        x1, y1 = torch.ceil(u).long(), torch.ceil(v).long()
        return valid & m[y0, x0] & m[y0, x1] & m[y1, x0] & m[y1, x1]
    m = src_mask.detach().cpu().numpy() if is_torch(src_mask) else np.asarray(src_mask)
    m = m.astype(bool, copy=False)
    u = np.clip(us, 0, w - 1)
    v = np.clip(vs, 0, h - 1)
    if interpolation == "nearest":
        return valid & m[np.rint(v).astype(np.intp), np.rint(u).astype(np.intp)]
    x0, y0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
    x1, y1 = np.ceil(u).astype(np.intp), np.ceil(v).astype(np.intp)
    return valid & m[y0, x0] & m[y0, x1] & m[y1, x0] & m[y1, x1]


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
        top = f[y0, x0] * (1 - ax) + f[y0, x1] * ax
        bot = f[y1, x0] * (1 - ax) + f[y1, x1] * ax
        out = top * (1 - ay) + bot * ay
    b = np.broadcast_to(np.asarray(border, dtype=np.float64).ravel(), (img.shape[2],))
    out = np.where(inside[..., None], out, b)
    out = _round_cast(out, image.dtype)
    return out if image.ndim == 3 else out[..., 0]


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
    g = g[None].expand(work.shape[0], *g.shape)
    out = F.grid_sample(work, g, mode=interpolation, padding_mode="zeros", align_corners=False)
    b = torch.as_tensor(np.asarray(border, dtype=np.float64), dtype=out.dtype, device=out.device)
    if b.ndim == 1:
        if b.numel() not in (1, out.shape[1]):
            raise ValueError(f"border must be a scalar or one value per channel, got {border!r}")
        b = b.reshape(1, -1, 1, 1)
    vm = valid.to(device=out.device)[None, None]
    out = torch.where(vm, out, b.expand_as(out) if b.ndim else b)
    if not x.is_floating_point():
        if x.dtype == torch.bool:
            out = out > 0.5
        else:
            info = torch.iinfo(x.dtype)
            out = torch.round(out).clamp(info.min, info.max).to(x.dtype)
    return out[0] if squeeze else out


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
