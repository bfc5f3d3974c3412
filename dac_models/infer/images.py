"""Inputs of the predictor: image files and arrays -> a float ``(3, H, W)`` tensor, cameras from dicts or files.

Every check names the offending item: a missing file, a wrong dtype or channel count, a float
image outside ``[0, 1]``, an image whose size is not its camera's.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Tuple, Union

import numpy as np

__all__ = ["load_image", "image_size", "image_array", "image_tensor", "as_camera", "camera_for_size"]

PathLike = Union[str, "os.PathLike[str]"]

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

#: What the predictor accepts as a camera: a camgeo camera, a camera dict, or a camera file.
CameraLike = Union["CameraModel", Mapping[str, Any], str, "os.PathLike[str]"]


def _torch() -> Any:
    import torch

    return torch


def load_image(path: PathLike, upright: bool = False) -> np.ndarray:
    """Read an 8-bit image file as ``(H, W, 3)`` uint8 RGB; errors name the file.

    Args:
        path: the image file.
        upright: turn it as its EXIF orientation says (what photo viewers show; the camera must
            then describe the upright image, e.g. :func:`camgeo.camera_from_exif`).  Default: the
            stored pixels, which is what a calibration from this camera's images describes.
    """
    from ..data.io import read_rgb

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"image file {str(p)!r} does not exist")
    img = read_rgb(p)
    if upright:
        from camgeo.io import CameraFileError
        from camgeo.io.exif import read_exif
        from camgeo.io.exif import upright as turn

        try:
            orientation = read_exif(p).orientation
        except CameraFileError:  # a format OpenCV reads and Pillow does not: no EXIF to apply
            orientation = 1
        if orientation != 1:
            img = np.ascontiguousarray(turn(img, orientation))
    return img


def image_size(path: PathLike) -> Tuple[int, int]:
    """``(width, height)`` of an 8-bit image file, read from its header when Pillow knows the format.

    Files Pillow cannot identify are decoded (:func:`load_image`), so a file this accepts is one
    :func:`load_image` reads, up to a body damaged after the header; errors name the file.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"image file {str(p)!r} does not exist")
    try:
        from PIL import Image

        from camgeo.io.exif import register_heif

        register_heif()  # HEIF photos' headers too, when pillow-heif is installed
        with Image.open(p) as im:
            size, mode = (int(im.size[0]), int(im.size[1])), im.mode
            args = im.tile[0][3] if im.tile else ""
        raw = str(args if isinstance(args, str) else (args[0] if args else ""))  # the stored sample layout
    except Exception:  # noqa: BLE001 - not Pillow's: OpenCV decides (and names the file if it fails)
        a = load_image(p)
        return int(a.shape[1]), int(a.shape[0])
    if mode in ("I", "F") or mode.startswith("I;") or any(b in raw for b in (";16", ";32", "I;", "F;")):
        from ..data.io import DatasetFormatError

        raise DatasetFormatError(f"image {str(p)!r} must be 8-bit, got {raw or mode} samples")
    return size


def camera_for_size(camera: CameraModel, width: int, height: int,
                    tolerance: float = 1.0) -> Tuple[CameraModel, Optional[float]]:
    """The camera of a ``width x height`` image of ``camera``: ``(camera, None)`` or ``(scaled camera, scale)``.

    An image of another size than the calibration with the same aspect ratio is taken to be the
    calibrated image resized: the camera becomes ``camera.scaled(width / W, height / H)`` (whose
    size is exactly the image's).  "The same aspect ratio" means one scale factor explains both
    sides to within ``tolerance`` pixels (rounding or truncating resizers).

    Raises:
        ValueError: the aspect ratios differ (a cropped image, or another camera), naming both sizes.
    """
    W, H = int(camera.width), int(camera.height)
    w, h = int(width), int(height)
    if (w, h) == (W, H):
        return camera, None
    lo = max((w - tolerance) / W, (h - tolerance) / H)
    hi = min((w + tolerance) / W, (h + tolerance) / H)
    if lo > hi or min(w, h) <= 0:
        raise ValueError(
            f"the image is {w}x{h} (WxH) but the camera is {W}x{H}, and the aspect ratios differ "
            f"({w / max(h, 1):.4g} vs {W / H:.4g}), so it is not a resized image of that camera (a crop, or "
            "another camera's image): give the camera of this image")
    return camera.scaled(w / W, h / H), w / W


def image_array(image: Any, camera: CameraModel, name: str = "") -> np.ndarray:
    """Image (path, HW/HWC NumPy, CHW Torch) -> float32 ``(H, W, 3)`` NumPy array in [0, 1].

    uint8 and uint16 are divided by 255 / 65535; floats must lie in ``[0, 1]``; errors name the
    image as ``name`` (e.g. ``"item 3"``, ``"frame clip_000012"``).
    """
    torch = _torch()
    where = f" ({name})" if name else ""
    if isinstance(image, (str, os.PathLike)):
        image = load_image(image)
    if isinstance(image, torch.Tensor):
        t = image.detach()
        if t.ndim == 4 and t.shape[0] == 1:
            t = t[0]
        if t.ndim == 2:
            t = t[None]
        if t.ndim != 3 or t.shape[0] not in (1, 3, 4):
            raise ValueError(f"image tensor{where} must be CHW with 1, 3 or 4 channels, got {tuple(image.shape)}")
        if not (t.dtype == torch.uint8 or t.is_floating_point()):
            raise TypeError(f"image tensor{where} dtype must be uint8 or float in [0, 1], got {t.dtype}")
        a = t[:3].cpu().permute(1, 2, 0).numpy()
        if a.dtype not in (np.uint8, np.float32, np.float64, np.float16):
            a = a.astype(np.float32)  # bfloat16 and friends
    elif isinstance(image, np.ndarray):
        a = image
        if a.ndim == 2:
            a = a[..., None]
        if a.ndim != 3 or a.shape[2] not in (1, 3, 4):
            raise ValueError(f"image{where} must be HW or HWC with 1, 3 or 4 channels, got shape {image.shape}")
        a = a[..., :3]
    else:
        raise TypeError(f"image{where} must be a file path, a NumPy array or a Torch tensor, got {type(image).__name__}")
    h, w = a.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise ValueError(
            f"image{where} is {w}x{h} (WxH) but the camera is {camera.width}x{camera.height}; the camera must "
            "describe this image (for a resized image: dac_models.infer.camera_for_size(camera, w, h))"
        )
    if a.dtype == np.uint8:
        f = np.divide(a, np.float32(255.0), dtype=np.float32)
    elif a.dtype == np.uint16:
        f = np.divide(a, np.float32(65535.0), dtype=np.float32)
    elif a.dtype in (np.float32, np.float64, np.float16):
        f = a.astype(np.float32)
        _check_unit_range(f, where)
    else:
        raise TypeError(f"image{where} dtype must be uint8, uint16 or float in [0, 1], got {a.dtype}")
    if f.shape[2] == 1:
        f = np.repeat(f, 3, axis=2)
    return np.ascontiguousarray(f)


def image_tensor(image: Any, camera: CameraModel, name: str = "") -> Any:
    """Image (path, HW/HWC NumPy, CHW Torch) -> float32 ``(3, H, W)`` tensor in [0, 1] (CPU).

    The same values as :func:`image_array`, in CHW layout.
    """
    torch = _torch()
    return torch.from_numpy(image_array(image, camera, name).transpose(2, 0, 1).copy())


def _check_unit_range(a: np.ndarray, where: str) -> None:
    if not np.all(np.isfinite(a)):
        raise ValueError(f"image{where} has non-finite values")
    lo, hi = float(a.min(initial=0.0)), float(a.max(initial=0.0))
    if lo < -1e-3 or hi > 1.0 + 1e-3:
        raise ValueError(f"float image{where} must lie in [0, 1], got values in [{lo:g}, {hi:g}] "
                         "(pass uint8 for 0..255 images)")


def as_camera(camera: Any, where: str = "") -> CameraModel:
    from camgeo.cameras.base import CameraModel, camera_from_dict

    if isinstance(camera, CameraModel):
        return camera
    if isinstance(camera, Mapping):
        return camera_from_dict(camera)
    if isinstance(camera, (str, os.PathLike)):
        from camgeo.io import load_camera

        return load_camera(camera)
    raise TypeError(f"camera{where} must be a camgeo camera, a camera dict or a camera file, got {type(camera).__name__}")
