"""Cached geometry of the warps between a camera image and another camera (an ERP patch).

Everything a conversion needs that depends only on the two cameras and the
rotation -- not on the pixels -- is computed once by :class:`WarpMaps` and
reused for every frame: the forward sampling map (camera image -> target,
e.g. DAC's image -> ERP patch), the backward map (target -> camera image, the
back-projection of a prediction), their valid masks, the camera's unit rays and
the range -> z factors.  Build one per (camera, target, R) -- for DAC per
(camera, pitch, roll, patch) -- and keep it, e.g. in the bounded
``camgeo._cache.LRUCache`` keyed by :meth:`WarpMaps.key` (cameras are immutable
and hashable); Torch grids are cached inside it per (device, dtype).

Each array is built on first use, so a plan that never maps depth back does
not pay for the backward map.  Results equal the one-shot functions:
``forward(image)`` is :func:`camgeo.warp` with the same arguments and
``depth_to_camera(range)`` is :func:`camgeo.warp_depth` from the target back
to the camera (``kind="range"``); both are tested.

Example:
    >>> import numpy as np, camgeo
    >>> from camgeo.maps import WarpMaps
    >>> cam = camgeo.KannalaBrandt(width=64, height=48, fx=30, fy=30, cx=31.5, cy=23.5, k1=0.01)
    >>> patch = camgeo.patch_for_camera(cam, erp_height=60, pitch=0.1)
    >>> maps = WarpMaps(cam, patch, R=camgeo.rotation_from_pitch_roll(0.1, 0.0))
    >>> erp, ok = maps.forward(np.zeros((48, 64, 3), np.uint8))
    >>> rng, ok_img = maps.depth_to_camera(np.ones(patch.size[::-1], np.float32))
    >>> erp.shape[:2] == ok.shape == (patch.height, patch.width), rng.shape
    (True, (48, 64))
"""

from __future__ import annotations

from typing import Any, Dict, Hashable, Optional, Sequence, Tuple, Union

import numpy as np

from ..backend import is_torch
from ..cameras.base import CameraModel
from ..depth import _check_camera
from .core import Warper, _check_rotation, _compute_map, _sample_depth, _usable_range, _zero_invalid

__all__ = ["WarpMaps"]


class WarpMaps:
    """The reusable maps between ``camera`` (the image) and ``target`` (e.g. an ERP patch).

    Args:
        camera: camera of the input images.
        target: camera of the converted images (an :class:`~camgeo.Equirectangular`
            patch for DAC).
        R: ``R_target_from_camera`` (3x3), ``None`` for the identity; for DAC
            :func:`camgeo.erp.erp_from_camera_rotation` of (pitch, roll).
        interpolation: ``"bilinear"`` or ``"nearest"`` for images.
        border: value of invalid output pixels of images.

    Attributes:
        forward: :class:`~camgeo.Warper` camera -> target (float32 remap-ready
            maps, OpenCV fixed-point maps, Torch grids per device).
        backward: :class:`~camgeo.Warper` target -> camera.
        rays: ``(H, W, 3)`` float32 unit rays of the camera's pixels (zeros where invalid).
        ray_valid: ``(H, W)`` bool.
        range_to_z: ``(H, W)`` float32 ``z / range`` of each camera pixel (its ray's
            z component; 0 where invalid): ``z = range * range_to_z``.
    """

    def __init__(
        self,
        camera: CameraModel,
        target: CameraModel,
        R: Any = None,
        interpolation: str = "bilinear",
        border: Union[float, Sequence[float]] = 0,
    ) -> None:
        self.camera = _check_camera(camera, "camera")
        self.target = _check_camera(target, "target")
        self.R = None if R is None else _check_rotation(R, np.zeros((), np.float64))
        self.interpolation = interpolation
        self.border = border
        self._forward: Optional[Warper] = None
        self._backward: Optional[Warper] = None
        self._rays: Optional[Tuple[np.ndarray, np.ndarray]] = None
        self._depth_map: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None
        self._torch: Dict[Any, Any] = {}

    @staticmethod
    def key(camera: CameraModel, target: CameraModel, R: Any = None, interpolation: str = "bilinear",
            border: Union[float, Sequence[float]] = 0) -> Hashable:
        """A hashable cache key of every constructor argument: equal keys give identical maps and outputs
        (the ``border`` of invalid image pixels included)."""
        rot = None if R is None else tuple(np.asarray(R, dtype=np.float64).round(15).ravel().tolist())
        return (camera, target, rot, interpolation, tuple(np.asarray(border, dtype=np.float64).ravel().tolist()))

    # ----------------------------------------------------------- the maps
    @property
    def forward(self) -> Warper:
        if self._forward is None:
            self._forward = Warper(self.camera, self.target, R=self.R, interpolation=self.interpolation,
                                   border=self.border)
        return self._forward

    @property
    def backward(self) -> Warper:
        if self._backward is None:
            self._backward = Warper(self.target, self.camera, R=None if self.R is None else self.R.T,
                                    interpolation=self.interpolation, border=self.border)
        return self._backward

    def _camera_rays(self) -> Tuple[np.ndarray, np.ndarray]:
        if self._rays is None:
            rays, ok = self.camera.rays()
            self._rays = (np.asarray(rays, dtype=np.float32), np.asarray(ok, dtype=bool))
        return self._rays

    @property
    def rays(self) -> np.ndarray:
        return self._camera_rays()[0]

    @property
    def ray_valid(self) -> np.ndarray:
        return self._camera_rays()[1]

    @property
    def range_to_z(self) -> np.ndarray:
        rays, ok = self._camera_rays()
        return np.where(ok, rays[..., 2], np.float32(0)).astype(np.float32)

    def _back_coords(self, like: Any) -> Tuple[Any, Any, Any]:
        """Target-image coordinates of every camera pixel (float64, as warp_depth uses)."""
        if self._depth_map is None:
            R = None if self.R is None else self.R.T
            self._depth_map = _compute_map(self.target, self.camera, R, np.zeros((), np.float64))
        if not is_torch(like):
            return self._depth_map
        key = (str(like.device), like.dtype)
        if key not in self._torch:
            import torch

            us, vs, ok = self._depth_map
            self._torch[key] = (torch.as_tensor(us, device=like.device, dtype=like.dtype),
                                torch.as_tensor(vs, device=like.device, dtype=like.dtype),
                                torch.as_tensor(ok, device=like.device))
        return self._torch[key]

    # ------------------------------------------------------------- use them
    def to_target(self, image: Any) -> Tuple[Any, Any]:
        """Warp a camera image (NumPy HW/HWC or Torch CHW/NCHW) into the target; ``(out, valid)``."""
        return self.forward(image)

    def to_camera(self, image: Any) -> Tuple[Any, Any]:
        """Warp a target image back into the camera; ``(out, valid)``."""
        return self.backward(image)

    def depth_to_camera(self, range_target: Any, mode: str = "nearest", mask: Any = None) -> Tuple[Any, Any]:
        """Range in the target (e.g. a prediction on the patch) -> range in the camera image.

        The same as :func:`camgeo.warp_depth` ``(range_target, target, camera, R^T,
        kind="range", mode=mode, src_mask=mask)`` with the map reused.  Returns
        ``(range, valid)`` (0 where invalid).
        """
        if mode not in ("nearest", "valid_bilinear"):
            raise ValueError(f"mode must be 'nearest' or 'valid_bilinear', got {mode!r}")
        tgt = self.target
        if tuple(range_target.shape[-2:]) != (tgt.height, tgt.width):
            raise ValueError(f"range_target must have the target's size {(tgt.height, tgt.width)}, "
                             f"got {tuple(range_target.shape)}")
        rng, ok = _usable_range(range_target, tgt, "range", mask, "mask")
        us, vs, vmap = self._back_coords(range_target if is_torch(range_target) else None)
        out, valid = _sample_depth(rng, ok, us, vs, vmap, tgt.width, tgt.height, mode)
        return _zero_invalid(out, valid, range_target.dtype), valid

    @property
    def nbytes(self) -> int:
        """Bytes held by the maps built so far (NumPy arrays; Torch copies not counted)."""
        n = 0
        for w in (self._forward, self._backward):
            if w is not None:
                n += w._u.nbytes + w._v.nbytes + w.valid.nbytes + w.map_uv.nbytes
                if w._fixed is not None:
                    n += sum(m.nbytes for m in w._fixed)
        if self._rays is not None:
            n += self._rays[0].nbytes + self._rays[1].nbytes
        if self._depth_map is not None:
            n += sum(a.nbytes for a in self._depth_map)
        return n
