"""``camgeo-folder``: a plain folder format for RGB-D data from any camera.

Layout (``<id>`` is any file stem; one view per image)::

    dataset.json        {"format": "camgeo-folder", "version": 1,
                         "name": "my-data",             (dataset name of the samples)
                         "depth_kind": "range" | "z",
                         "depth_scale": 1000,           (PNG units per metre; PNG depth only)
                         "depth_cap": 80,               (metres)
                         "camera": {...}}               (optional: one camera for all views)
    images/<id>.png|.jpg                                8-bit RGB
    depth/<id>.npy|.npz|.png                            metres (npy/npz) or uint16 / depth_scale
    cameras/<id>.json                                   camgeo ``camera.to_dict()`` (when no shared camera)
    poses/<id>.json     (optional)  {"R_gravity_from_cam": 3x3}  or
                                     {"yaw_deg": .., "pitch_deg": .., "roll_deg": ..}
                                     plus optional "t_world_from_cam": [x, y, z]
    masks/<id>.png      (optional)  non-zero = valid

Pixels are valid where the depth is finite and > 0 (and the mask, if any, is
set).  A missing pose means the orientation is unknown (identity,
``meta["gravity_known"] = False``).  :func:`write_camgeo_folder` writes this
format from samples, so anything that yields :class:`Sample` objects (the
renderer, another adapter) can be exported.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Dict, Iterable, List, Optional

import numpy as np

import camgeo

from ..io import (
    DatasetFormatError,
    DatasetNotFoundError,
    read_depth_array,
    read_json,
    read_mask_png,
    read_rgb,
    require_dir,
    write_json,
    write_png16,
    write_rgb,
)
from ..sample import DEPTH_KINDS, Sample, rotation_from_yaw_pitch_roll
from .base import DatasetAdapter, drop_missing, register_dataset

__all__ = ["CamgeoFolderDataset", "write_camgeo_folder", "FORMAT_NAME"]

FORMAT_NAME = "camgeo-folder"
_IMAGE_EXT = (".png", ".jpg", ".jpeg")
_DEPTH_EXT = (".npy", ".npz", ".png")


def _find(folder: Path, stem: str, exts: Iterable[str]) -> Optional[Path]:
    for e in exts:
        p = folder / (stem + e)
        if p.is_file():
            return p
    return None


def _camera(d: Any, where: str) -> camgeo.CameraModel:
    try:
        return camgeo.camera_from_dict(d)
    except (TypeError, ValueError) as exc:
        raise DatasetFormatError(f"{where}: not a camgeo camera dict: {exc}") from None


def _pose(d: Any, where: str) -> tuple:
    if not isinstance(d, dict):
        raise DatasetFormatError(f"pose {where!r} must hold a JSON object")
    t = d.get("t_world_from_cam")
    if t is not None:
        t = np.asarray(t, dtype=np.float64)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise DatasetFormatError(f"pose {where!r}: t_world_from_cam must be 3 finite numbers")
        t = t.tolist()
    if "R_gravity_from_cam" in d:
        R = np.asarray(d["R_gravity_from_cam"], dtype=np.float64)
        if R.shape != (3, 3):
            raise DatasetFormatError(f"pose {where!r}: R_gravity_from_cam must be 3x3, got {R.shape}")
        return R, t
    if "pitch_deg" in d or "roll_deg" in d:
        try:
            ang = [math.radians(float(d.get(k, 0.0))) for k in ("yaw_deg", "pitch_deg", "roll_deg")]
        except (TypeError, ValueError):
            raise DatasetFormatError(f"pose {where!r}: yaw_deg / pitch_deg / roll_deg must be numbers") from None
        return rotation_from_yaw_pitch_roll(*ang), t
    raise DatasetFormatError(f"pose {where!r} needs 'R_gravity_from_cam' or 'pitch_deg'/'roll_deg'; keys {sorted(d)}")


@register_dataset(FORMAT_NAME)
class CamgeoFolderDataset(DatasetAdapter):
    """Reader of the ``camgeo-folder`` format (see the module docstring).

    Args:
        root: folder holding ``dataset.json``, ``images/``, ``depth/`` ...
        strict: raise when a view's depth (or, without a shared camera, camera) file is
            missing (default: skip the view; one warning counts them).
    """

    name: ClassVar[str] = FORMAT_NAME

    def __init__(self, root: Any, strict: bool = False) -> None:
        self.root = require_dir(root, "camgeo-folder root")
        meta_path = self.root / "dataset.json"
        meta = read_json(meta_path, "camgeo-folder dataset.json")
        if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
            raise DatasetFormatError(f"{str(meta_path)!r} must be a JSON object with \"format\": \"{FORMAT_NAME}\"")
        kind = meta.get("depth_kind", "range")
        if kind not in DEPTH_KINDS:
            raise DatasetFormatError(f"{str(meta_path)!r}: depth_kind must be one of {DEPTH_KINDS}, got {kind!r}")
        self.depth_kind = kind
        self.dataset_name = str(meta.get("name", FORMAT_NAME))
        self.depth_scale = meta.get("depth_scale")
        self.cap = float(meta.get("depth_cap", 80.0))
        self.shared_camera = _camera(meta["camera"], f"{meta_path} 'camera'") if "camera" in meta else None
        images = require_dir(self.root / "images", "camgeo-folder images folder")
        stems = sorted(p.stem for p in images.iterdir() if p.suffix.lower() in _IMAGE_EXT)
        if not stems:
            raise DatasetNotFoundError(f"camgeo-folder: no images in {str(images)!r}")
        self.records = drop_missing("camgeo-folder", stems, self._missing, strict)
        if not self.records:
            raise DatasetNotFoundError(f"camgeo-folder: no view of {str(self.root)!r} has all its files")

    def _missing(self, stem: str) -> Optional[str]:
        if _find(self.root / "depth", stem, _DEPTH_EXT) is None:
            return str(self.root / "depth" / (stem + _DEPTH_EXT[0]))
        if self.shared_camera is None and not (self.root / "cameras" / (stem + ".json")).is_file():
            return str(self.root / "cameras" / (stem + ".json"))
        return None

    def load(self, stem: str) -> Sample:
        """Read view ``stem``: image, depth, camera, optional pose and mask."""
        image_path = _find(self.root / "images", stem, _IMAGE_EXT)
        assert image_path is not None
        image = read_rgb(image_path)
        h, w = image.shape[:2]
        depth_path = _find(self.root / "depth", stem, _DEPTH_EXT)
        if depth_path is None:
            raise DatasetNotFoundError(
                f"camgeo-folder: no depth for {stem!r} in {str(self.root / 'depth')!r} (tried {_DEPTH_EXT})"
            )
        depth = read_depth_array(depth_path, scale=self.depth_scale)
        if depth.shape != (h, w):
            raise DatasetFormatError(f"depth {str(depth_path)!r} is {depth.shape}, image is {(h, w)}")
        valid = np.isfinite(depth) & (depth > 0)
        mask_path = self.root / "masks" / f"{stem}.png"
        if mask_path.is_file():
            m = read_mask_png(mask_path)
            if m.shape != (h, w):
                raise DatasetFormatError(f"mask {str(mask_path)!r} is {m.shape}, image is {(h, w)}")
            valid &= m
        depth = np.where(valid, depth, np.float32(0)).astype(np.float32)
        cam_path = self.root / "cameras" / f"{stem}.json"
        if cam_path.is_file():
            camera = _camera(read_json(cam_path, "camera JSON"), str(cam_path))
        elif self.shared_camera is not None:
            camera = self.shared_camera
        else:
            raise DatasetNotFoundError(f"camgeo-folder: no camera {str(cam_path)!r} and no shared camera in dataset.json")
        if camera.size != (w, h):
            raise DatasetFormatError(f"camera for {stem!r} is {camera.width}x{camera.height}, image is {w}x{h}")
        meta: Dict[str, Any] = {"image_path": str(image_path), "depth_path": str(depth_path), "id": stem}
        pose_path = self.root / "poses" / f"{stem}.json"
        R = np.eye(3)
        if pose_path.is_file():
            R, t = _pose(read_json(pose_path, "pose JSON"), str(pose_path))
            meta["gravity_known"] = True
            if t is not None:
                meta["t_world_from_cam"] = t
        else:
            meta["gravity_known"] = False
        try:
            return self.make_sample(image, depth, self.depth_kind, valid, camera, R, meta, dataset=self.dataset_name)
        except (TypeError, ValueError) as exc:
            raise DatasetFormatError(f"camgeo-folder view {stem!r} in {str(self.root)!r}: {exc}") from None


def write_camgeo_folder(
    root: Any,
    samples: Iterable[Sample],
    name: Optional[str] = None,
    depth_format: str = "npy",
    depth_scale: float = 1000.0,
) -> Path:
    """Write samples as a ``camgeo-folder`` dataset.

    All samples must share one ``depth_kind``.  Images are written as PNG, the
    validity mask to ``masks/`` (invalid depth is stored as 0), the orientation
    to ``poses/`` and each camera to ``cameras/``.

    Args:
        root: output folder (created).
        samples: the views.
        name: dataset name stored in ``dataset.json`` (default: the first sample's).
        depth_format: ``"npy"`` (float32 metres) or ``"png"`` (uint16, ``depth * depth_scale``).
        depth_scale: PNG units per metre for ``depth_format="png"``.

    Returns:
        The root path.
    """
    if depth_format not in ("npy", "png"):
        raise ValueError(f"depth_format must be 'npy' or 'png', got {depth_format!r}")
    out = Path(root)
    out.mkdir(parents=True, exist_ok=True)
    kind: Optional[str] = None
    cap = None
    first_name = None
    stems: List[str] = []
    for i, s in enumerate(samples):
        if not isinstance(s, Sample):
            raise TypeError(f"samples[{i}] must be a Sample, got {type(s).__name__}")
        if kind is None:
            kind, cap, first_name = s.depth_kind, s.depth_cap, s.dataset
        elif s.depth_kind != kind:
            raise ValueError(f"samples[{i}] has depth_kind {s.depth_kind!r}, earlier ones {kind!r}")
        stem = f"{i:06d}"
        stems.append(stem)
        img = s.image
        if img.dtype != np.uint8:
            img = np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8)
        write_rgb(out / "images" / f"{stem}.png", img)
        depth = np.where(s.valid, s.depth, np.float32(0)).astype(np.float32)
        if depth_format == "npy":
            (out / "depth").mkdir(exist_ok=True)
            np.save(out / "depth" / f"{stem}.npy", depth)
        else:
            raw = np.clip(np.round(depth.astype(np.float64) * depth_scale), 0, 65535).astype(np.uint16)
            write_png16(out / "depth" / f"{stem}.png", raw)
        write_png16(out / "masks" / f"{stem}.png", s.valid.astype(np.uint16) * 255)
        write_json(out / "cameras" / f"{stem}.json", s.camera.to_dict())
        if s.meta.get("gravity_known", True):
            pose: Dict[str, Any] = {"R_gravity_from_cam": np.asarray(s.R_gravity_from_cam).tolist()}
            if s.meta.get("t_world_from_cam") is not None:
                pose["t_world_from_cam"] = [float(x) for x in s.meta["t_world_from_cam"]]
            write_json(out / "poses" / f"{stem}.json", pose)
    if kind is None:
        raise ValueError("samples is empty")
    meta: Dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": 1,
        "name": name or first_name,
        "depth_kind": kind,
        "depth_cap": cap,
    }
    if depth_format == "png":
        meta["depth_scale"] = float(depth_scale)
    write_json(out / "dataset.json", meta)
    return out
