"""Omnidata-style HM3D, Taskonomy and Hypersim (DAC's indoor training data).

Published layout (``omnitools.download rgb depth_euclidean mask_valid point_info
--components <c>``), relative to the dataset root::

    rgb/<component>/<building>/point_<p>_view_<v>_domain_rgb.png             8-bit RGB
    depth_euclidean/<component>/<building>/point_<p>_view_<v>_domain_depth_euclidean.png
    mask_valid/<component>/<building>/point_<p>_view_<v>_domain_mask_valid.png   (optional)
    point_info/<component>/<building>/point_<p>_view_<v>_domain_point_info.json
        (HM3D names it ..._domain_fixatedpose.json; both are accepted)

* ``depth_euclidean``: 16-bit, units of 1/512 m (max 128 m): Euclidean **range**
  from the camera centre.  The saturated value 65535 and 0 are invalid, and so
  are pixels where ``mask_valid`` is 0.
* ``point_info`` JSON, HM3D / Taskonomy: ``resolution`` (square image side),
  ``field_of_view_rads``, ``camera_rotation_final`` (Blender XYZ Euler angles of a
  Blender camera, world z up), ``camera_location``.  Hypersim: ``width``,
  ``height``, ``fov_x``, ``fov_y``, ``rotation`` (same Euler convention).
  The camera is an ideal pinhole with a centred principal point; the focal
  length follows from the field of view and the *actual* image size.

DAC's loaders read the same files (``depth / 512``, pitch ``= -(ex - pi/2)`` as
the patch latitude).  Here the full rotation is converted: Blender camera axes
(x right, y up, z backward) -> OpenCV, Blender world (z up) -> our y-down
gravity frame, so ``Sample.pitch`` / ``Sample.roll`` come out exact.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

import camgeo
from camgeo.rotation import rotation_x, rotation_y, rotation_z

from ..io import (
    DatasetFormatError,
    DatasetNotFoundError,
    read_json,
    read_mask_png,
    read_png16,
    read_rgb,
    require_dir,
)
from ..sample import Sample
from .base import DatasetAdapter, drop_missing, read_split_file, register_dataset

__all__ = [
    "OmnidataDataset",
    "HM3DDataset",
    "TaskonomyDataset",
    "HypersimDataset",
    "omnidata_rotation",
    "omnidata_camera",
    "OMNIDATA_DEPTH_SCALE",
    "OMNIDATA_INVALID",
]

#: PNG units per metre of Omnidata depth (1/512 m increments).
OMNIDATA_DEPTH_SCALE = 512.0
#: Saturated 16-bit value: no geometry / beyond 128 m.
OMNIDATA_INVALID = 65535

# Blender camera (x right, y up, z back) -> OpenCV camera (x right, y down, z forward)
_BLENDER_FROM_CV = np.diag([1.0, -1.0, -1.0])
# Blender world (x, y north, z up) -> gravity frame (x, y down, z north)
_GRAVITY_FROM_BLENDER_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def omnidata_rotation(euler_xyz: Sequence[float]) -> np.ndarray:
    """``R_gravity_from_cam`` of an Omnidata view from its Blender XYZ Euler angles.

    Blender's XYZ mode (``transforms3d`` axes ``'sxyz'``) is
    ``R_world_from_blendercam = R_z(ez) @ R_y(ey) @ R_x(ex)`` in a z-up world.

    Args:
        euler_xyz: ``(ex, ey, ez)`` radians (``camera_rotation_final`` / ``rotation``).

    Returns:
        3x3 float64 rotation from the OpenCV camera frame to the y-down gravity frame.

    Example:
        >>> import numpy as np
        >>> from dac_models.data.sample import yaw_pitch_roll_from_rotation
        >>> R = omnidata_rotation([np.pi / 2 + 0.2, 0.0, 1.0])   # level + 0.2 rad up
        >>> round(yaw_pitch_roll_from_rotation(R)[1], 12)
        0.2
    """
    e = np.asarray(euler_xyz, dtype=np.float64).reshape(-1)
    if e.shape != (3,) or not np.all(np.isfinite(e)):
        raise ValueError(f"euler_xyz must be three finite angles, got {euler_xyz!r}")
    ex, ey, ez = (float(a) for a in e)
    R_world_from_bcam = rotation_z(ez) @ rotation_y(ey) @ rotation_x(ex)
    return _GRAVITY_FROM_BLENDER_WORLD @ R_world_from_bcam @ _BLENDER_FROM_CV


def _num(info: Mapping[str, Any], key: str, path: Path) -> float:
    try:
        v = float(info[key])
    except KeyError:
        raise DatasetFormatError(
            f"point_info {str(path)!r} has no key {key!r}; keys are {sorted(info)}"
        ) from None
    except (TypeError, ValueError):
        raise DatasetFormatError(f"point_info {str(path)!r}: {key!r} must be a number, got {info[key]!r}") from None
    if not math.isfinite(v):
        raise DatasetFormatError(f"point_info {str(path)!r}: {key!r} must be finite, got {v}")
    return v


def omnidata_camera(info: Mapping[str, Any], width: int, height: int, path: Path = Path("point_info")) -> camgeo.Pinhole:
    """Pinhole camera of an Omnidata view of ``width x height`` pixels from its point_info.

    Uses ``fov_x`` / ``fov_y`` when present (Hypersim), else the square
    ``field_of_view_rads`` (HM3D, Taskonomy).  ``f = size / 2 / tan(fov / 2)``; the
    principal point is the image centre, ``((W - 1) / 2, (H - 1) / 2)`` in OpenCV
    pixel-centre coordinates.
    """
    if "fov_x" in info or "fov_y" in info:
        fovx, fovy = _num(info, "fov_x", path), _num(info, "fov_y", path)
    elif "field_of_view_rads" in info:
        fovx = fovy = _num(info, "field_of_view_rads", path)
    else:
        raise DatasetFormatError(
            f"point_info {str(path)!r} has no field of view ('field_of_view_rads' or 'fov_x'/'fov_y'); "
            f"keys are {sorted(info)}"
        )
    for name, fov in (("fov_x", fovx), ("fov_y", fovy)):
        if not 0 < fov < math.pi:
            raise DatasetFormatError(f"point_info {str(path)!r}: {name} = {fov} rad is not in (0, pi)")
    fx = width / 2.0 / math.tan(fovx / 2.0)
    fy = height / 2.0 / math.tan(fovy / 2.0)
    return camgeo.Pinhole(width=width, height=height, fx=fx, fy=fy, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0)


def _sibling(rel: Path, modality: str, domain: str, ext: str) -> Path:
    """``rgb/<c>/<b>/point_0_view_0_domain_rgb.png`` -> ``<modality>/<c>/<b>/point_0_view_0_domain_<domain><ext>``."""
    parts = list(rel.parts)
    if not parts or parts[0] != "rgb":
        raise DatasetFormatError(f"Omnidata RGB path {str(rel)!r} must start with 'rgb/'")
    stem = rel.stem
    if stem.endswith("_domain_rgb"):
        stem = stem[: -len("rgb")] + domain
    else:
        stem = f"{stem}_domain_{domain}"
    return Path(modality, *parts[1:-1], stem + ext)


class OmnidataDataset(DatasetAdapter):
    """Omnidata component in its published layout (see the module docstring).

    Args:
        root: dataset root (holding ``rgb/``, ``depth_euclidean/``, ``point_info/``).
        split: optional DAC split file (``rgb_path depth_path [focal]`` per line,
            relative to ``root``); default: every RGB file found.
        component: Omnidata component folder (``hm3d``, ``taskonomy``, ``hypersim``);
            default: the class's.
        use_mask_valid: also drop pixels where ``mask_valid`` is 0 (when the file exists).
        depth_scale: PNG units per metre (512).
        depth_cap: depth cap of the samples (DAC: 80 m).
        strict: raise when a view's RGB, depth or point_info file is missing (default: skip
            the view; one warning counts them).
    """

    name: ClassVar[str] = "omnidata"
    component: ClassVar[str] = ""
    depth_cap: ClassVar[float] = 80.0

    def __init__(
        self,
        root: Any,
        split: Optional[Any] = None,
        component: Optional[str] = None,
        use_mask_valid: bool = True,
        depth_scale: float = OMNIDATA_DEPTH_SCALE,
        depth_cap: Optional[float] = None,
        strict: bool = False,
    ) -> None:
        self.root = require_dir(root, f"{type(self).__name__} root")
        self.component_name = component or self.component
        self.use_mask_valid = bool(use_mask_valid)
        if not depth_scale > 0:
            raise ValueError(f"depth_scale must be > 0, got {depth_scale}")
        self.depth_scale = float(depth_scale)
        self.cap = float(depth_cap) if depth_cap is not None else float(self.depth_cap)
        records: List[Tuple[Path, Path]] = []
        if split is not None:
            for parts in read_split_file(Path(split), self.root):
                records.append((Path(parts[0]), Path(parts[1])))
        else:
            base = self.root / "rgb"
            if self.component_name and (base / self.component_name).is_dir():
                base = base / self.component_name
            if not base.is_dir():
                raise DatasetNotFoundError(
                    f"{type(self).__name__}: no RGB folder {str(base)!r} (expected rgb/<component>/<building>/*.png)"
                )
            for p in sorted(base.rglob("*.png")):
                rel = p.relative_to(self.root)
                records.append((rel, _sibling(rel, "depth_euclidean", "depth_euclidean", ".png")))
        records = drop_missing(type(self).__name__, records, self._missing, strict)
        if not records:
            raise DatasetNotFoundError(f"{type(self).__name__}: no views found under {str(self.root)!r}")
        self.records = records

    def _point_info_candidates(self, rel: Path) -> List[Path]:
        return [self.root / _sibling(rel, "point_info", dom, ".json") for dom in ("point_info", "fixatedpose")]

    def _point_info_path(self, rel: Path) -> Path:
        cands = self._point_info_candidates(rel)
        for c in cands:
            if c.is_file():
                return c
        raise DatasetNotFoundError(f"point_info for {str(self.root / rel)!r} not found (tried {[str(c) for c in cands]})")

    def _missing(self, record: Tuple[Path, Path]) -> Optional[str]:
        for p in (self.root / record[0], self.root / record[1]):
            if not p.is_file():
                return str(p)
        cands = self._point_info_candidates(record[0])
        return None if any(c.is_file() for c in cands) else str(cands[0])

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one view: RGB, depth (range, /512, 65535 and mask_valid == 0 invalid), camera, rotation."""
        rel_rgb, rel_depth = record
        rgb_path = self.root / rel_rgb
        depth_path = self.root / rel_depth
        image = read_rgb(rgb_path)
        raw = read_png16(depth_path, "Omnidata depth PNG")
        h, w = image.shape[:2]
        if raw.shape != (h, w):
            raise DatasetFormatError(f"depth {str(depth_path)!r} is {raw.shape}, image {str(rgb_path)!r} is {(h, w)}")
        valid = (raw != OMNIDATA_INVALID) & (raw != 0)
        mask_path = self.root / _sibling(rel_rgb, "mask_valid", "mask_valid", ".png")
        if self.use_mask_valid and mask_path.is_file():
            m = read_mask_png(mask_path)
            if m.shape != (h, w):
                raise DatasetFormatError(f"mask {str(mask_path)!r} is {m.shape}, expected {(h, w)}")
            valid &= m
        depth = np.where(valid, raw.astype(np.float32) / np.float32(self.depth_scale), np.float32(0)).astype(np.float32)
        info_path = self._point_info_path(rel_rgb)
        info = read_json(info_path, "point_info")
        if not isinstance(info, dict):
            raise DatasetFormatError(f"point_info {str(info_path)!r} must hold a JSON object")
        camera = omnidata_camera(info, w, h, info_path)
        key = "camera_rotation_final" if "camera_rotation_final" in info else "rotation"
        if key not in info:
            raise DatasetFormatError(
                f"point_info {str(info_path)!r} has no camera rotation ('camera_rotation_final' or 'rotation'); "
                f"keys are {sorted(info)}"
            )
        try:
            R = omnidata_rotation(info[key])
        except (TypeError, ValueError) as exc:
            raise DatasetFormatError(f"point_info {str(info_path)!r}: bad {key!r}: {exc}") from None
        meta: Dict[str, Any] = {
            "image_path": str(rgb_path),
            "depth_path": str(depth_path),
            "point_info_path": str(info_path),
            "gravity_known": True,
        }
        if "camera_location" in info:
            meta["camera_location_blender"] = [float(x) for x in info["camera_location"]]
        return self.make_sample(image, depth, "range", valid, camera, R, meta)


@register_dataset("hm3d")
class HM3DDataset(OmnidataDataset):
    """Omnidata Habitat-Matterport 3D (``rgb/hm3d/...``; point_info files ``*_domain_fixatedpose.json``)."""

    name = "hm3d"
    component = "hm3d"


@register_dataset("taskonomy")
class TaskonomyDataset(OmnidataDataset):
    """Omnidata Taskonomy (``rgb/taskonomy/...``)."""

    name = "taskonomy"
    component = "taskonomy"


@register_dataset("hypersim")
class HypersimDataset(OmnidataDataset):
    """Omnidata Hypersim (``rgb/hypersim/<scene>-<cam>/...``; point_info with ``fov_x``/``fov_y``/``rotation``)."""

    name = "hypersim"
    component = "hypersim"
