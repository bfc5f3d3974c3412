"""The geometry of a batch of ERP conversions (``camgeo.erp`` with ``B`` cameras or poses).

``image_to_erp`` and its siblings take, per batch element, a camera (a camera of
batch shape ``(B,)`` or a list of ``B`` cameras), a patch (likewise, or one shared)
and pose values: ``pitch``, ``roll``, ``yaw``, ``scale``, ``rotation_2d`` as numbers
or ``(B,)`` arrays / tensors, ``translation`` as a pair or ``(B, 2)``,
``R_erp_from_cam`` as ``(3, 3)`` or ``(B, 3, 3)``.  This module turns them into what
the batch warp takes: the augmented source cameras and ``B`` rotations.  The pose
values are read as float64 numbers (they are not differentiable; camera parameters
given as tensors are, through the augmented cameras).
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ._batchwarp import CameraBatch, batch_size
from .backend import is_torch, namespace, to_numpy
from .cameras.base import CameraModel
from .rotation import check_rotation, rotation_from_yaw_pitch_roll, rotation_z

_ANGLES = ("pitch", "roll", "scale", "rotation_2d", "yaw")


def _values(v: Any, name: str, ndim_batch: int) -> np.ndarray:
    try:
        a = np.asarray(to_numpy(v) if is_torch(v) else v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a number or an array of numbers, got {type(v).__name__}") from exc
    if a.ndim > ndim_batch:
        raise ValueError(f"{name} must be a number or hold one value per batch element, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def _size(cams: Any) -> Optional[int]:
    if isinstance(cams, (list, tuple)):
        return len(cams)
    if isinstance(cams, CameraModel) and cams.batch_shape:
        return cams.batch_shape[0]
    return None


def _plain(camera: Any, patch: Any, pose: Dict[str, Any]) -> bool:
    """One conversion at a glance (float cameras, numbers, a pair): the common case skips the checks."""
    if not (isinstance(camera, CameraModel) and camera._batch is None
            and isinstance(patch, CameraModel) and patch._batch is None):
        return False
    t, R = pose["translation"], pose["R_erp_from_cam"]
    return (all(isinstance(pose[k], (int, float)) for k in _ANGLES) and isinstance(t, (tuple, list))
            and len(t) == 2 and all(isinstance(x, (int, float)) for x in t) and (R is None or np.ndim(R) == 2))


def pose_batch_size(camera: Any, patch: Any, pose: Dict[str, Any]) -> Optional[int]:
    """The batch size of an ERP conversion, ``None`` when nothing in it is a batch."""
    if _plain(camera, patch, pose):
        return None
    sizes: Dict[str, Optional[int]] = {"camera": _size(camera), "patch": _size(patch)}
    for k in _ANGLES:
        a = _values(pose[k], k, 1)
        sizes[k] = a.size if a.ndim == 1 else None
    t = _values(pose["translation"], "translation", 2)
    if t.shape[-1:] != (2,):
        raise ValueError(f"translation must be (tx, ty) or (B, 2), got shape {t.shape}")
    sizes["translation"] = t.shape[0] if t.ndim == 2 else None
    R = pose["R_erp_from_cam"]
    shape = tuple(getattr(R, "shape", np.shape(R))) if R is not None else ()
    sizes["R_erp_from_cam"] = shape[0] if len(shape) == 3 else None
    return batch_size(**sizes)


def _scaled_like(s: np.ndarray, like: Any) -> Any:
    if is_torch(like):
        import torch

        return torch.as_tensor(s, dtype=like.dtype, device=like.device)
    return s


def batch_geometry(camera: Any, pose: Dict[str, Any], n: int) -> Tuple[Any, np.ndarray, np.ndarray]:
    """``(augmented cameras, R_erp_from_cam (n, 3, 3) with the tangent rotation, scale (n,))``."""
    vals = {k: np.broadcast_to(_values(pose[k], k, 1), (n,)) for k in _ANGLES}
    s = vals["scale"]
    if not (s > 0).all():
        raise ValueError(f"scale must be > 0, got {float(s[~(s > 0)][0])!r} (batch index {int(np.argmin(s > 0))})")
    t = np.broadcast_to(_values(pose["translation"], "translation", 2), (n, 2))
    rot2d = np.stack([rotation_z(-float(a)) for a in vals["rotation_2d"]])
    R = pose["R_erp_from_cam"]
    if R is None:
        Rs = np.stack([
            rotation_from_yaw_pitch_roll(float(y), float(p), float(r))
            for y, p, r in zip(vals["yaw"], vals["pitch"], vals["roll"])
        ])
    else:
        if any((vals[k] != 0).any() for k in ("pitch", "roll", "yaw")):
            raise ValueError("give either R_erp_from_cam or pitch / roll / yaw, not both")
        M = to_numpy(R) if is_torch(R) else np.asarray(R)
        M = np.broadcast_to(M, (n, 3, 3)) if M.ndim == 2 else M
        Rs = np.stack([check_rotation(M[i], f"R_erp_from_cam[{i}]") for i in range(n)])
    Rs = Rs @ rot2d
    identity = bool((s == 1).all() and (t == 0).all())
    if identity:
        return camera, Rs, np.array(s)
    if isinstance(camera, (list, tuple)):
        cams: List[CameraModel] = []
        for i, c in enumerate(camera):
            p = c.params
            cams.append(c.replace(fx=p["fx"] * float(s[i]), fy=p["fy"] * float(s[i]),
                                  cx=p["cx"] + p["fx"] * float(t[i, 0]), cy=p["cy"] + p["fy"] * float(t[i, 1])))
        return cams, Rs, np.array(s)
    p = camera.params
    sl, tx, ty = (_scaled_like(np.array(a, dtype=np.float64), p["fx"]) for a in (s, t[:, 0], t[:, 1]))
    cam = camera.replace(fx=p["fx"] * sl, fy=p["fy"] * sl, cx=p["cx"] + p["fx"] * tx, cy=p["cy"] + p["fy"] * ty)
    return cam, Rs, np.array(s)


def per_element_scale(x: Any, s: np.ndarray, divide: bool = False) -> Any:
    """``x (n, h, w)`` times (or divided by) the per-element scale."""
    if (s == 1).all():
        return x
    f = (1.0 / s if divide else s).reshape(-1, 1, 1)
    if is_torch(x):
        import torch

        return x * torch.as_tensor(f, dtype=x.dtype, device=x.device)
    return (x * f).astype(x.dtype, copy=False)


def z_to_range_items(depth: Any, camera: Any, n: int) -> List[Any]:
    """Per-element z-buffer -> range with each element's own (unaugmented) camera."""
    from .depth import z_to_range

    cams = CameraBatch(camera, "camera")
    items = list(depth) if isinstance(depth, (list, tuple)) or getattr(depth, "ndim", 0) == 3 else None
    if items is None or len(items) != n:
        raise ValueError(f"depth must be (B, H, W) or a list of B depth maps for a batch of {n}")
    return [z_to_range(d, cams.element(i))[0] for i, d in enumerate(items)]


def range_to_z_batch(out: Any, valid: Any, camera: Any, n: int) -> Tuple[Any, Any]:
    """Per-element range -> z-buffer of ``out (n, h, w)`` with each element's camera."""
    from .depth import range_to_z

    cams = CameraBatch(camera, "camera")
    zs, oks = zip(*(range_to_z(out[i], cams.element(0 if cams.shared else i)) for i in range(n)))
    xp = namespace(out)
    return xp.stack(list(zs), axis=0), valid & xp.stack(list(oks), axis=0)
