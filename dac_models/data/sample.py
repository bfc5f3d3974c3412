"""The one record every dataset adapter and the synthetic renderer produce.

A :class:`Sample` is one RGB-D view with everything DAC needs to move it into the
canonical ERP space: the image, metric depth (saying whether it is ``range`` --
Euclidean distance along the ray, the DAC convention -- or ``z`` -- z-buffer),
a validity mask, the camera (any ``camgeo`` model), the camera orientation
relative to gravity, the dataset name and its depth cap.

Orientation convention (DESIGN.md): ``R_gravity_from_cam`` maps camera-frame
vectors (OpenCV: x right, y down, z forward) into a gravity-aligned frame whose
+y axis points **down** (along gravity).  Its yaw about that axis is arbitrary,
so any world frame with y down will do.  Writing it as

    R_gravity_from_cam = R_y(yaw) @ R_x(pitch) @ R_z(roll)

``R_x(pitch) @ R_z(roll)`` is exactly ``camgeo.rotation_from_pitch_roll`` -- the
``R_erp_from_cam`` of a camera pitched up by ``pitch`` and rolled by ``roll``.
:attr:`Sample.pitch` and :attr:`Sample.roll` remove the yaw first, so they are
the same whatever yaw the source data happened to have.  The two conversions
(:func:`rotation_from_yaw_pitch_roll`, :func:`yaw_pitch_roll_from_rotation`) live in
:mod:`camgeo.rotation` and are re-exported here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from camgeo.cameras.base import CameraModel
from camgeo.rotation import check_rotation as _check_rotation
from camgeo.rotation import rotation_from_yaw_pitch_roll, yaw_pitch_roll_from_rotation

__all__ = [
    "Sample",
    "DEPTH_KINDS",
    "rotation_from_yaw_pitch_roll",
    "yaw_pitch_roll_from_rotation",
]

#: Accepted values of :attr:`Sample.depth_kind`.
DEPTH_KINDS = ("range", "z")


def _check_plane(name: str, a: Any, dtype: Any, what: str, shape: Tuple[int, int]) -> None:
    """``Sample.<name>`` is a NumPy array of ``dtype`` and the image's ``(H, W)``."""
    if not isinstance(a, np.ndarray):
        raise TypeError(f"Sample.{name} must be a NumPy array, got {type(a).__name__}")
    if a.dtype != dtype:
        raise TypeError(f"Sample.{name} must be {what}, got dtype {a.dtype}")
    if a.shape != shape:
        raise ValueError(f"Sample.{name} must have shape {shape} like the image, got {a.shape}")


@dataclasses.dataclass(frozen=True, eq=False)
class Sample:
    """One RGB-D view in any camera.

    Attributes:
        image: ``(H, W, 3)`` RGB, ``uint8`` (0..255) or ``float32`` (0..1).
        depth: ``(H, W)`` ``float32`` metres; meaningful only where ``valid``.
        depth_kind: ``"range"`` (distance along the ray) or ``"z"`` (z-buffer).
        valid: ``(H, W)`` bool, where ``depth`` holds a measurement.
        camera: a ``camgeo`` camera whose ``(width, height)`` is ``(W, H)``.
        R_gravity_from_cam: 3x3 rotation into a gravity-aligned frame (y down,
            yaw arbitrary); identity when unknown (``meta["gravity_known"]`` is
            False then).
        dataset: dataset name (``"hm3d"``, ``"synthetic-indoor"``, ...).
        depth_cap: largest depth (metres) used for training / evaluation masks.
        meta: free-form extras (file paths, position, seed, ...).

    Arrays are stored as given (no copy) and flagged read-only views are not
    enforced; transforms must build new arrays rather than write into these.
    """

    image: np.ndarray
    depth: np.ndarray
    depth_kind: str
    valid: np.ndarray
    camera: CameraModel
    R_gravity_from_cam: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    dataset: str = "unknown"
    depth_cap: float = 80.0
    meta: Dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    # --------------------------------------------------------------- checks
    def validate(self) -> None:
        """Check shapes, dtypes and consistency; raise ``TypeError`` / ``ValueError`` naming the field."""
        img = self.image
        if not isinstance(img, np.ndarray):
            raise TypeError(f"Sample.image must be a NumPy array, got {type(img).__name__}")
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"Sample.image must have shape (H, W, 3), got {img.shape}")
        if img.dtype not in (np.uint8, np.float32):
            raise TypeError(f"Sample.image must be uint8 or float32, got dtype {img.dtype}")
        h, w = img.shape[:2]
        d, v = self.depth, self.valid
        _check_plane("depth", d, np.float32, "float32 metres", (h, w))
        _check_plane("valid", v, np.bool_, "a bool array", (h, w))
        if self.depth_kind not in DEPTH_KINDS:
            raise ValueError(f"Sample.depth_kind must be one of {DEPTH_KINDS}, got {self.depth_kind!r}")
        if not isinstance(self.camera, CameraModel):
            raise TypeError(f"Sample.camera must be a camgeo camera, got {type(self.camera).__name__}")
        if self.camera.size != (w, h):
            raise ValueError(
                f"Sample.camera is {self.camera.width}x{self.camera.height} but the image is {w}x{h}"
            )
        object.__setattr__(
            self, "R_gravity_from_cam", _check_rotation(self.R_gravity_from_cam, "Sample.R_gravity_from_cam")
        )
        cap = self.depth_cap
        if isinstance(cap, bool) or not isinstance(cap, (int, float, np.integer, np.floating)):
            raise TypeError(f"Sample.depth_cap must be a number of metres, got {cap!r}")
        if not (math.isfinite(float(cap)) and cap > 0):
            raise ValueError(f"Sample.depth_cap must be finite and > 0, got {cap}")
        object.__setattr__(self, "depth_cap", float(cap))
        if not isinstance(self.dataset, str) or not self.dataset:
            raise TypeError(f"Sample.dataset must be a non-empty string, got {self.dataset!r}")
        if not isinstance(self.meta, dict):
            raise TypeError(f"Sample.meta must be a dict, got {type(self.meta).__name__}")
        if v.any():
            dv = d[v]
            if not np.all(np.isfinite(dv)):
                raise ValueError("Sample.depth has non-finite values where valid is True")
            if np.any(dv < 0):
                raise ValueError("Sample.depth has negative values where valid is True")

    # ----------------------------------------------------------- properties
    @property
    def height(self) -> int:
        """Image height in pixels."""
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        """Image width in pixels."""
        return int(self.image.shape[1])

    @property
    def yaw(self) -> float:
        """Heading about gravity (radians); only meaningful relative to the data's world frame."""
        return yaw_pitch_roll_from_rotation(self.R_gravity_from_cam)[0]

    @property
    def pitch(self) -> float:
        """Upward pitch of the optical axis (radians); the ERP patch centre sits at latitude ``-pitch``."""
        return yaw_pitch_roll_from_rotation(self.R_gravity_from_cam)[1]

    @property
    def roll(self) -> float:
        """Roll about the optical axis (radians, ``camgeo.rotation_from_pitch_roll`` convention)."""
        return yaw_pitch_roll_from_rotation(self.R_gravity_from_cam)[2]

    @property
    def R_erp_from_cam(self) -> np.ndarray:
        """``R_x(pitch) @ R_z(roll)``: the gravity rotation without its yaw (what the ERP warp wants)."""
        from camgeo.rotation import rotation_from_pitch_roll

        _, p, r = yaw_pitch_roll_from_rotation(self.R_gravity_from_cam)
        return np.asarray(rotation_from_pitch_roll(p, r))

    # --------------------------------------------------------------- helpers
    def replace(self, **changes: Any) -> Sample:
        """A new, re-validated sample with some fields changed."""
        return dataclasses.replace(self, **changes)

    def mask(self, min_depth: float = 0.01, max_depth: Optional[float] = None) -> np.ndarray:
        """The DAC training / evaluation mask: ``valid & (depth > min_depth) & (depth < cap)``.

        Args:
            min_depth: smallest depth kept (metres), DAC uses 0.01.
            max_depth: largest depth kept; defaults to :attr:`depth_cap`.

        Returns:
            ``(H, W)`` bool array (new).
        """
        cap = self.depth_cap if max_depth is None else float(max_depth)
        with np.errstate(invalid="ignore"):
            return self.valid & (self.depth > min_depth) & (self.depth < cap)

    def to_range(self) -> Sample:
        """The same sample with range depth (Euclidean distance along each pixel's ray).

        A z-buffer value ``z`` at a pixel whose unit ray is ``r`` becomes
        ``z / r_z`` (``camgeo.z_to_range``).  Pixels whose ray is invalid or does not point forward
        (``r_z <= 0``, possible beyond 90 degrees in a fisheye) have no z-depth and
        become invalid.  Returns ``self`` when the depth already is range.
        """
        if self.depth_kind == "range":
            return self
        from camgeo.depth import z_to_range

        # float64 so that rays near 90 degrees (tiny r_z) keep their precision
        depth_in = np.where(self.valid, self.depth.astype(np.float64), 0.0)
        rng, ok = z_to_range(depth_in, self.camera)
        ok = np.asarray(ok) & self.valid
        depth = np.where(ok, np.asarray(rng, dtype=np.float32), np.float32(0)).astype(np.float32)
        return dataclasses.replace(self, depth=depth, valid=ok, depth_kind="range")

    def points(self, world: bool = False) -> Tuple[np.ndarray, np.ndarray]:
        """3-D points of every pixel, ``(H, W, 3)`` float64, and their validity.

        Args:
            world: rotate into the gravity frame (``R_gravity_from_cam``) and add
                ``meta["t_world_from_cam"]`` when present.

        Returns:
            ``(points, valid)``; invalid points are zero.
        """
        s = self.to_range()
        rays, ray_ok = s.camera.rays()
        ok = s.valid & np.asarray(ray_ok)
        pts = np.where(ok[..., None], rays * s.depth[..., None].astype(np.float64), 0.0)
        if world:
            pts = pts @ self.R_gravity_from_cam.T
            t = self.meta.get("t_world_from_cam")
            if t is not None:
                pts = np.where(ok[..., None], pts + np.asarray(t, dtype=np.float64), 0.0)
        return pts, ok

    def __repr__(self) -> str:
        return (
            f"Sample(dataset={self.dataset!r}, {self.width}x{self.height}, image {self.image.dtype}, "
            f"depth_kind={self.depth_kind!r}, valid={int(self.valid.sum())}px, camera={self.camera!r}, "
            f"pitch={math.degrees(self.pitch):.2f}deg, roll={math.degrees(self.roll):.2f}deg, "
            f"depth_cap={self.depth_cap:g})"
        )
