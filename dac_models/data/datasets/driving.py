"""DDAD and LYFT in the layout DAC's preparation scripts write (outdoor training data).

Both hold perspective RGB images, sparse lidar depth projected into each image
as a 16-bit PNG of **z-buffer** depth (0 = no return), and a JSON file mapping
each RGB path (relative to the root, as in the split files) to its 3x3
intrinsic matrix ``K``.  DAC converts the z-depth to range with the pinhole
rays; :meth:`Sample.to_range` does the same exactly.

DDAD (``splits/ddad/get_ddad.py``; 1936x1216, ring cameras 01/05/06/09)::

    <scene>/rgb/CAMERA_XX/<timestamp>.png
    <scene>/depth/CAMERA_XX/<timestamp>.png      uint16, metres * 256
    ddad_intrinsics.json                         {"<scene>/rgb/CAMERA_XX/<t>.png": K}

LYFT (``splits/lyft/generate_json_{train,val}.py``; 1224x1024 and others)::

    rgb/rgb_<n>_<l>.png          rgb_val/rgb_<n>_<l>.png        (training / validation part)
    depth/depth_<n>_<l>.png      depth_val/depth_<n>_<l>.png    uint16, metres * 200
    lyft_intrinsics.json                         {"lyft_data/rgb_val/rgb_<n>_<l>.png": K}

The DAC repository ships the intrinsics JSON (and the split files) in its own
``splits/ddad/`` and ``splits/lyft/`` folders, not in the dataset: the JSON is looked up
at the root, at ``<root>/splits/<name>/``, and at ``splits/<name>/`` beside the root's
parent folders (``depth_any_camera/datasets/ddad`` finds ``depth_any_camera/splits/ddad``);
``intrinsics=`` names it directly.  A view whose RGB or depth file is missing is skipped and
counted in one warning (``strict=True`` raises instead).

Depth files may also be ``.npy`` / ``.npz`` in metres (same name, other
extension).  DAC's cap is 200 m for both.  Camera orientation is unknown
(identity, ``meta["gravity_known"] = False``; DAC treats these cameras as level).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Dict, List, Mapping, Optional, Tuple

import numpy as np

import camgeo

from ..io import DatasetFormatError, DatasetNotFoundError, read_depth_array, read_json, read_rgb, require_dir
from ..sample import Sample
from .base import (
    DatasetAdapter,
    drop_missing,
    existing_depth_file,
    find_side_file,
    read_split_file,
    register_dataset,
)

__all__ = ["IntrinsicsJsonDataset", "DDADDataset", "LyftDataset", "camera_from_K"]


def camera_from_K(K: Any, width: int, height: int, where: str = "K") -> camgeo.Pinhole:
    """Pinhole camera from a 3x3 intrinsic matrix (OpenCV pixel-centre convention assumed).

    Args:
        K: ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (skew must be 0).
        width: image width in pixels.
        height: image height in pixels.
        where: name used in error messages.
    """
    try:
        M = np.asarray(K, dtype=np.float64)
    except (TypeError, ValueError):
        raise DatasetFormatError(f"{where}: intrinsics must be a 3x3 number matrix, got {K!r}") from None
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise DatasetFormatError(f"{where}: intrinsics must be a finite 3x3 matrix, got shape {M.shape}")
    if abs(M[0, 1]) > 1e-9 or abs(M[1, 0]) > 1e-9 or np.abs(M[2] - [0, 0, 1]).max() > 1e-9:
        raise DatasetFormatError(f"{where}: intrinsics must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {M.tolist()}")
    if M[0, 0] <= 0 or M[1, 1] <= 0:
        raise DatasetFormatError(f"{where}: focal lengths must be > 0, got fx={M[0, 0]}, fy={M[1, 1]}")
    return camgeo.Pinhole(width=width, height=height, fx=M[0, 0], fy=M[1, 1], cx=M[0, 2], cy=M[1, 2])


def _lookup(intr: Mapping[str, Any], rel: Path) -> Optional[Any]:
    key = rel.as_posix()
    if key in intr:
        return intr[key]
    # keys may carry a prefix (LYFT: "lyft_data/rgb/...") or the root may be one level up
    hits = [k for k in intr if k.endswith("/" + key) or key.endswith("/" + k)]
    if len(hits) == 1:
        return intr[hits[0]]
    return None


class IntrinsicsJsonDataset(DatasetAdapter):
    """Perspective RGB + 16-bit z-depth PNG + an intrinsics JSON keyed by RGB path.

    Args:
        root: dataset root.
        split: optional split file (``rgb_path depth_path`` per line, relative to ``root``);
            default: discover files with the class's layout.
        intrinsics: the intrinsics JSON; default: the class's file name looked up as the
            module notes say.
        depth_scale: PNG units per metre (DDAD 256, LYFT 200).
        depth_cap: depth cap (DAC: 200 m).
        strict: raise when a view has a missing file (default: skip it; a warning counts them).
    """

    name: ClassVar[str] = ""
    depth_cap: ClassVar[float] = 200.0
    default_scale: ClassVar[float] = 256.0
    intrinsics_name: ClassVar[str] = ""
    rgb_globs: ClassVar[Tuple[str, ...]] = ()

    def __init__(
        self,
        root: Any,
        split: Optional[Any] = None,
        intrinsics: Optional[Any] = None,
        depth_scale: Optional[float] = None,
        depth_cap: Optional[float] = None,
        strict: bool = False,
    ) -> None:
        self.root = require_dir(root, f"{type(self).__name__} root")
        self.depth_scale = float(depth_scale) if depth_scale is not None else float(self.default_scale)
        if not self.depth_scale > 0:
            raise ValueError(f"depth_scale must be > 0, got {depth_scale}")
        self.cap = float(depth_cap) if depth_cap is not None else float(self.depth_cap)
        ipath = find_side_file(self.intrinsics_name, [self.root], self.name, intrinsics,
                               f"{type(self).__name__} intrinsics JSON")
        data = read_json(ipath, f"{type(self).__name__} intrinsics JSON")
        if not isinstance(data, dict):
            raise DatasetFormatError(f"intrinsics JSON {str(ipath)!r} must map RGB paths to 3x3 matrices")
        self.intrinsics_path = ipath
        self.intrinsics: Dict[str, Any] = data
        records: List[Tuple[Path, Path]] = []
        if split is not None:
            for parts in read_split_file(Path(split), self.root):
                records.append((Path(parts[0]), Path(parts[1])))
        else:
            for pattern in self.rgb_globs:
                for p in sorted(self.root.glob(pattern)):
                    rel = p.relative_to(self.root)
                    records.append((rel, self.depth_for(rel)))
        records = drop_missing(type(self).__name__, records, self._missing, strict)
        if not records:
            raise DatasetNotFoundError(
                f"{type(self).__name__}: no views found under {str(self.root)!r} (expected "
                f"{' or '.join(repr(g) for g in self.rgb_globs)})"
            )
        self.records = records

    def _missing(self, record: Tuple[Path, Path]) -> Optional[str]:
        rgb, dep = self.root / record[0], self.root / record[1]
        if not rgb.is_file():
            return str(rgb)
        return None if existing_depth_file(dep) is not None else str(dep)

    def depth_for(self, rel_rgb: Path) -> Path:
        """Relative depth path of a relative RGB path (layout hook)."""
        raise NotImplementedError

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one view: RGB, z-depth (raw / scale, 0 invalid), pinhole camera from the JSON."""
        rel_rgb, rel_depth = record
        rgb_path = self.root / rel_rgb
        depth_path = existing_depth_file(self.root / rel_depth) or self.root / rel_depth
        image = read_rgb(rgb_path)
        h, w = image.shape[:2]
        depth = read_depth_array(depth_path, scale=self.depth_scale)
        if depth.shape != (h, w):
            raise DatasetFormatError(f"depth {str(depth_path)!r} is {depth.shape}, image {str(rgb_path)!r} is {(h, w)}")
        valid = np.isfinite(depth) & (depth > 0)
        depth = np.where(valid, depth, np.float32(0)).astype(np.float32)
        K = _lookup(self.intrinsics, rel_rgb)
        if K is None:
            raise DatasetFormatError(
                f"intrinsics JSON {str(self.intrinsics_path)!r} has no entry for {rel_rgb.as_posix()!r}"
            )
        camera = camera_from_K(K, w, h, where=f"{self.intrinsics_path}[{rel_rgb.as_posix()!r}]")
        return self.make_sample(image, depth, "z", valid, camera,
                                meta={"image_path": str(rgb_path), "depth_path": str(depth_path), "gravity_known": False})


@register_dataset("ddad")
class DDADDataset(IntrinsicsJsonDataset):
    """DDAD as written by DAC's ``get_ddad.py`` (depth = metres * 256)."""

    name = "ddad"
    default_scale = 256.0
    intrinsics_name = "ddad_intrinsics.json"
    rgb_globs = ("*/rgb/*/*.png",)

    def depth_for(self, rel_rgb: Path) -> Path:
        parts = list(rel_rgb.parts)
        if len(parts) < 2 or parts[-3] != "rgb":
            raise DatasetFormatError(f"DDAD RGB path {str(rel_rgb)!r} is not <scene>/rgb/<camera>/<file>")
        parts[-3] = "depth"
        return Path(*parts)


@register_dataset("lyft")
class LyftDataset(IntrinsicsJsonDataset):
    """LYFT as written by DAC's ``generate_json_{train,val}.py`` (depth = metres * 200).

    Discovery reads both released parts, ``rgb/`` + ``depth/`` and ``rgb_val/`` + ``depth_val/``.
    """

    name = "lyft"
    default_scale = 200.0
    intrinsics_name = "lyft_intrinsics.json"
    rgb_globs = ("rgb/rgb_*.png", "rgb_val/rgb_*.png")

    def depth_for(self, rel_rgb: Path) -> Path:
        name = rel_rgb.name
        folder = rel_rgb.parent.name
        if not name.startswith("rgb_") or not folder.startswith("rgb"):
            raise DatasetFormatError(f"LYFT RGB file {str(rel_rgb)!r} is not rgb[_val]/rgb_<n>_<l>.png")
        return Path(*rel_rgb.parts[:-2], "depth" + folder[len("rgb"):], "depth_" + name[len("rgb_") :])
