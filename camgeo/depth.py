"""Depth conventions and conversions for any camera (NumPy and Torch).

Two kinds of depth exist and arrays always say which they hold:

* ``range``: Euclidean distance from the camera centre along the pixel's ray
  (the DAC convention; what the network predicts).
* ``z``: the z-buffer, the coordinate along the optical axis.

With the unit ray ``r`` of a pixel, ``point = range * r`` and ``z = range * r_z``.
The conversions use the camera's exact ``unproject``, so they hold for every
model (fisheye rays beyond 90 degrees, ERP pixels behind the camera): ``z`` is
undefined where ``r_z <= 0`` and such pixels come back invalid.  No lookup
tables are involved.

Scaling rules (all "label" rules, i.e. what depth a network should see):

* :func:`canonical_focal_depth` -- Metric3D canonical camera: an image treated
  as if taken with focal ``f_cano`` instead of ``f`` carries depth
  ``Z * f_cano / f``.
* :func:`resize_depth_scale` -- an image resized by ``ratio`` while the model
  keeps assuming the original angular resolution carries depth ``Z / ratio``.
* :func:`erp_virtual_focal` -- the pinhole focal that DAC assigns to an ERP of
  height ``H``: ``1 / tan(pi / H)``.
"""

from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from ._cache import LRUCache
from .backend import is_torch, real_scalar
from .cameras.base import CameraModel

__all__ = [
    "z_to_range",
    "range_to_z",
    "points_from_depth",
    "canonical_focal_depth",
    "resize_depth_scale",
    "erp_virtual_focal",
]


def _check_camera(cam: Any, name: str = "camera") -> CameraModel:
    """``cam`` if it is one camera; functions that take a single camera (depth-map conversions,
    ``Warper``, patch choice) refuse a batched one with a pointer to ``cam[i]``."""
    if not isinstance(cam, CameraModel):
        raise TypeError(f"{name} must be a camgeo camera model, got {type(cam).__name__}")
    if cam.batch_shape:
        raise ValueError(f"{name} is a batch of {cam.batch_shape[0]} {type(cam).__name__} cameras (batch shape "
                         f"{cam.batch_shape}); this function takes one camera: pass {name}[i] for each image "
                         "(batches work with project / unproject, warp, warp_depth, sampling_map and the "
                         "ERP conversions)")
    return cam


def _check_depth(depth: Any, cam: CameraModel, name: str = "depth") -> Any:
    if is_torch(depth):
        if not depth.is_floating_point():
            raise TypeError(f"{name} must be a floating point tensor, got dtype {depth.dtype}")
    elif isinstance(depth, np.ndarray):
        if depth.dtype.type not in (np.float16, np.float32, np.float64):
            raise TypeError(f"{name} must be a float array, got dtype {depth.dtype}")
    else:
        raise TypeError(f"{name} must be a NumPy array or a Torch tensor, got {type(depth).__name__}")
    if depth.ndim < 2 or tuple(depth.shape[-2:]) != (cam.height, cam.width):
        raise ValueError(
            f"{name} must have shape (..., {cam.height}, {cam.width}) to match the camera "
            f"({cam.width}x{cam.height}), got {tuple(depth.shape)}"
        )
    return depth


#: read-only rays of the last few cameras (per dtype)
_RAYS = LRUCache(8)


def _rays_np(cam: CameraModel, dtype: str) -> Tuple[np.ndarray, np.ndarray]:
    def build() -> Tuple[np.ndarray, np.ndarray]:
        rays, valid = cam.rays(np.zeros((), dtype=dtype))
        rays.setflags(write=False)
        valid.setflags(write=False)
        return rays, valid

    return _RAYS.get((cam, dtype), build)


def _rays(cam: CameraModel, like: Any) -> Tuple[Any, Any]:
    if is_torch(like):
        return cam.rays(like)
    dt = np.dtype(np.float64) if like.dtype == np.float16 else like.dtype
    return _rays_np(cam, dt.str)


def _ok(depth: Any) -> Any:
    if is_torch(depth):
        import torch

        return torch.isfinite(depth) & (depth > 0)
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth > 0)


def _where(valid: Any, x: Any) -> Any:
    if is_torch(x):
        import torch

        return torch.where(valid, x, torch.zeros_like(x))
    return np.where(valid, x, np.zeros((), dtype=x.dtype))


def z_to_range(depth: Any, camera: CameraModel) -> Tuple[Any, Any]:
    """Convert z-buffer depth to range (distance along the ray): ``range = z / r_z``.

    Args:
        depth: ``(..., H, W)`` z-buffer of ``camera`` (NumPy or Torch float).
        camera: the camera of ``depth``.

    Returns:
        ``(range, valid)``; ``valid`` is False where the input is not finite or
        ``<= 0``, the pixel's ray is invalid, or ``r_z <= 0`` (z undefined).
        Invalid entries are 0.

    Example:
        >>> import numpy as np, camgeo
        >>> cam = camgeo.Pinhole(width=3, height=1, fx=1, fy=1, cx=1, cy=0)
        >>> r, ok = z_to_range(np.ones((1, 3)), cam)
        >>> np.round(r, 6).tolist()
        [[1.414214, 1.0, 1.414214]]
    """
    _check_camera(camera)
    depth = _check_depth(depth, camera)
    rays, rv = _rays(camera, depth)
    rz = rays[..., 2]
    valid = rv & (rz > 0) & _ok(depth)
    safe = _where(valid, rz) + (~valid)
    return _where(valid, depth / safe), valid


def range_to_z(depth: Any, camera: CameraModel) -> Tuple[Any, Any]:
    """Convert range (distance along the ray) to z-buffer depth: ``z = range * r_z``.

    Args:
        depth: ``(..., H, W)`` range of ``camera`` (NumPy or Torch float).
        camera: the camera of ``depth``.

    Returns:
        ``(z, valid)``; invalid where the input is not finite or ``<= 0``, the
        ray is invalid, or ``r_z <= 0`` (behind the image plane).  Invalid
        entries are 0.
    """
    _check_camera(camera)
    depth = _check_depth(depth, camera)
    rays, rv = _rays(camera, depth)
    rz = rays[..., 2]
    valid = rv & (rz > 0) & _ok(depth)
    return _where(valid, depth * rz), valid


def points_from_depth(
    depth: Any, camera: CameraModel, kind: str = "range", R: Any = None
) -> Tuple[Any, Any]:
    """Back-project a depth map to 3-D points, for any camera (ERP included).

    Args:
        depth: ``(..., H, W)`` depth of ``camera`` (NumPy or Torch float).
        camera: the camera of ``depth``.
        kind: ``"range"`` (distance along the ray) or ``"z"`` (z-buffer).
        R: optional 3x3 rotation applied to the points (e.g. ``R_erp_from_cam``
            to express them in the gravity-aligned frame).

    Returns:
        ``(points, valid)``: ``points`` ``(..., H, W, 3)`` in the camera frame
        (rotated by ``R``), zero where ``valid`` is False.
    """
    _check_camera(camera)
    depth = _check_depth(depth, camera)
    if kind not in ("range", "z"):
        raise ValueError(f"kind must be 'range' or 'z', got {kind!r}")
    rng: Any
    valid: Any
    rng, valid = z_to_range(depth, camera) if kind == "z" else (None, None)
    rays, rv = _rays(camera, depth)
    if kind == "range":
        valid = rv & _ok(depth)
        rng = _where(valid, depth)
    pts = rng[..., None] * rays
    if R is not None:
        if is_torch(pts):
            import torch

            Rm = R if is_torch(R) else torch.as_tensor(np.asarray(R, dtype=np.float64))
            Rm = Rm.to(dtype=pts.dtype, device=pts.device)
        else:
            Rm = np.asarray(R, dtype=np.float64)
            if is_torch(R):
                Rm = R.detach().cpu().numpy()
        if tuple(Rm.shape) != (3, 3):
            raise ValueError(f"R must have shape (3, 3), got {tuple(Rm.shape)}")
        pts = pts @ Rm.T
        if not is_torch(pts):
            pts = pts.astype(depth.dtype if depth.dtype != np.float16 else np.float64, copy=False)
    pts = _where(valid[..., None], pts)
    return pts, valid


def _positive(value: Any, name: str) -> float:
    v = real_scalar(value, name, "a positive number")
    if not v > 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _check_array(depth: Any, name: str = "depth") -> Any:
    if is_torch(depth):
        if not depth.is_floating_point():
            raise TypeError(f"{name} must be a floating point tensor, got dtype {depth.dtype}")
        return depth
    if isinstance(depth, np.ndarray):
        if depth.dtype.type not in (np.float16, np.float32, np.float64):
            raise TypeError(f"{name} must be a float array, got dtype {depth.dtype}")
        return depth
    if isinstance(depth, (int, float)) and not isinstance(depth, bool):
        return float(depth)
    raise TypeError(f"{name} must be a NumPy array, a Torch tensor or a number, got {type(depth).__name__}")


def canonical_focal_depth(depth: Any, f: float, f_cano: float) -> Any:
    """Metric3D canonical-camera depth label: ``Z' = Z * f_cano / f``.

    An image taken with focal length ``f`` but presented to a model that
    assumes ``f_cano`` shows every object at the size it would have at depth
    ``Z * f_cano / f`` under ``f_cano``.  Invert with the arguments swapped.

    Args:
        depth: depth array / tensor / number (never modified).
        f: the image's real focal length (pixels).
        f_cano: the canonical focal length the model assumes (pixels).

    Returns:
        The rescaled depth (new array).
    """
    depth = _check_array(depth)
    return depth * (_positive(f_cano, "f_cano") / _positive(f, "f"))


def resize_depth_scale(depth: Any, ratio: float) -> Any:
    """Depth label of an image resized by ``ratio`` for a fixed-resolution model.

    Resizing by ``ratio`` multiplies the focal length (or an ERP's pixels per
    radian) by ``ratio``; a model that keeps assuming the original resolution
    must see depth ``Z / ratio`` (DAC's multi-resolution training divides the
    ground truth by ``ratio``; at test time ``metric = prediction * ratio``,
    i.e. ``resize_depth_scale(pred, 1 / ratio)``).  Equal to
    ``canonical_focal_depth(depth, f * ratio, f)``.

    Args:
        depth: depth array / tensor / number (never modified).
        ratio: the resize factor (new size / old size).

    Returns:
        ``depth / ratio``.
    """
    depth = _check_array(depth)
    return depth / _positive(ratio, "ratio")


def erp_virtual_focal(erp_height: int) -> float:
    """The pinhole focal DAC assigns to a full ERP of height ``erp_height``.

    ``1 / f = tan(pi / H)`` in units where the image has ``H`` rows (DAC's
    perspective baselines treat an ERP as a pinhole of this focal length; it is
    ``445.6`` px for ``H = 1400``).  It agrees with the ERP's own
    ``fx = H / pi`` to a relative ``(pi / H)^2 / 3``.

    Args:
        erp_height: height of the full ERP in pixels.

    Returns:
        The virtual focal length in pixels.

    Example:
        >>> round(erp_virtual_focal(1400), 1)
        445.6
    """
    if isinstance(erp_height, bool) or not isinstance(erp_height, (int, np.integer)) or erp_height < 3:
        raise ValueError(f"erp_height must be an integer >= 3, got {erp_height!r}")
    return 1.0 / math.tan(math.pi / int(erp_height))
