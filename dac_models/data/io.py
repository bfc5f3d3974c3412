"""Small, strict file readers and writers shared by the dataset adapters.

Every failure names the file: a missing file raises :class:`DatasetNotFoundError`
(a ``FileNotFoundError`` that is also a ``ValueError``), an unreadable or
malformed one raises :class:`DatasetFormatError` (a ``ValueError``).
OpenCV is imported lazily, only when an image is read or written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np

from camgeo.io.exif import HEIF_SUFFIXES

__all__ = [
    "DatasetNotFoundError",
    "DatasetFormatError",
    "require_dir",
    "require_file",
    "read_json",
    "write_json",
    "read_rgb",
    "write_rgb",
    "read_png16",
    "write_png16",
    "read_mask_png",
    "read_depth_array",
]

PathLike = Union[str, "os.PathLike[str]"]


class DatasetNotFoundError(FileNotFoundError, ValueError):
    """A dataset root or one of its files does not exist."""


class DatasetFormatError(ValueError):
    """A dataset file exists but cannot be read or has the wrong content."""


def require_dir(path: PathLike, what: str = "dataset root") -> Path:
    """``Path(path)`` if it is a directory, else :class:`DatasetNotFoundError` naming it."""
    p = Path(path)
    if not p.is_dir():
        raise DatasetNotFoundError(f"{what} {str(p)!r} does not exist or is not a directory")
    return p


def require_file(path: PathLike, what: str = "file") -> Path:
    """``Path(path)`` if it is a file, else :class:`DatasetNotFoundError` naming it."""
    p = Path(path)
    if not p.is_file():
        raise DatasetNotFoundError(f"{what} {str(p)!r} does not exist")
    return p


def read_json(path: PathLike, what: str = "JSON file") -> Any:
    """Parse a JSON file; errors name the file."""
    p = require_file(path, what)
    try:
        with open(p, encoding="utf-8") as f:
            return json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DatasetFormatError(f"{what} {str(p)!r} is not valid JSON: {exc}") from exc


def write_json(path: PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON, creating parent folders."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=2)


def _cv2() -> Any:
    import cv2

    return cv2


def _imread(path: PathLike, what: str) -> np.ndarray:
    p = require_file(path, what)
    cv2 = _cv2()
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None and p.suffix.lower() in HEIF_SUFFIXES:
        from camgeo.io import CameraFileError
        from camgeo.io.exif import read_heif

        try:
            return np.ascontiguousarray(read_heif(p)[..., ::-1])  # BGR, as OpenCV returns
        except CameraFileError:
            pass  # reported below, as any unreadable image
    if img is None:
        raise DatasetFormatError(f"{what} {str(p)!r} is not a readable image")
    return img


def read_rgb(path: PathLike) -> np.ndarray:
    """An 8-bit colour image as ``(H, W, 3)`` uint8 RGB (alpha dropped, grey expanded)."""
    img = _imread(path, "image")
    if img.dtype != np.uint8:
        raise DatasetFormatError(f"image {str(path)!r} must be 8-bit, got {img.dtype}")
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    elif img.shape[2] == 4:
        img = img[..., :3]
    elif img.shape[2] != 3:
        raise DatasetFormatError(f"image {str(path)!r} has {img.shape[2]} channels, expected 3")
    return np.ascontiguousarray(img[..., ::-1])


def write_rgb(path: PathLike, image: np.ndarray) -> None:
    """Write ``(H, W, 3)`` uint8 RGB as PNG/JPEG (by extension), creating folders."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not _cv2().imwrite(str(p), np.ascontiguousarray(img[..., ::-1])):
        raise DatasetFormatError(f"could not write image {str(p)!r}")


def read_png16(path: PathLike, what: str = "depth PNG") -> np.ndarray:
    """A single-channel 16-bit PNG as ``(H, W)`` uint16 (8-bit files are widened)."""
    img = _imread(path, what)
    if img.ndim == 3:
        raise DatasetFormatError(f"{what} {str(path)!r} must be single-channel, got shape {img.shape}")
    if img.dtype == np.uint8:
        return img.astype(np.uint16)
    if img.dtype != np.uint16:
        raise DatasetFormatError(f"{what} {str(path)!r} must be 16-bit, got {img.dtype}")
    return img


def write_png16(path: PathLike, values: np.ndarray) -> None:
    """Write ``(H, W)`` uint16 values as a 16-bit PNG, creating folders."""
    v = np.asarray(values)
    if v.dtype != np.uint16 or v.ndim != 2:
        raise ValueError(f"values must be (H, W) uint16, got {v.shape} {v.dtype}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    if not _cv2().imwrite(str(p), v):
        raise DatasetFormatError(f"could not write PNG {str(p)!r}")


def read_mask_png(path: PathLike) -> np.ndarray:
    """An 8-bit mask PNG as bool (non-zero is True)."""
    img = _imread(path, "mask PNG")
    if img.ndim == 3:
        img = img[..., 0]
    return img > 0


def read_depth_array(path: PathLike, scale: Optional[float] = None, key: str = "depth") -> np.ndarray:
    """Depth from ``.npy`` / ``.npz`` (metres, float) or a 16-bit ``.png`` divided by ``scale``.

    Args:
        path: the file.
        scale: PNG units per metre (required for PNG, ignored otherwise).
        key: array name inside an ``.npz`` (its only array is used when absent).

    Returns:
        ``(H, W)`` float32 depth; PNG zeros stay 0.
    """
    p = require_file(path, "depth file")
    suffix = p.suffix.lower()
    if suffix == ".png":
        if scale is None or not scale > 0:
            raise ValueError(f"reading depth PNG {str(p)!r} needs a positive depth scale, got {scale}")
        return (read_png16(p).astype(np.float32) / np.float32(scale)).astype(np.float32)
    try:
        if suffix == ".npy":
            arr = np.load(p, allow_pickle=False)
        elif suffix == ".npz":
            with np.load(p, allow_pickle=False) as z:
                names = list(z.keys())
                if key in names:
                    arr = z[key]
                elif len(names) == 1:
                    arr = z[names[0]]
                else:
                    raise DatasetFormatError(f"depth file {str(p)!r} has arrays {names} but no {key!r}")
        else:
            raise DatasetFormatError(f"depth file {str(p)!r}: unsupported extension {suffix!r} (.png/.npy/.npz)")
    except (OSError, ValueError) as exc:
        if isinstance(exc, DatasetFormatError):
            raise
        raise DatasetFormatError(f"depth file {str(p)!r} cannot be read: {exc}") from exc
    arr = np.squeeze(np.asarray(arr))
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.number):
        raise DatasetFormatError(f"depth file {str(p)!r} must hold an (H, W) number array, got {arr.shape} {arr.dtype}")
    return arr.astype(np.float32)
