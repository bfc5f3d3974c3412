"""The camera of a photo from its EXIF tags: a pinhole from the focal length, and the orientation.

Phones and most digital cameras record the lens's focal length in every JPEG (and HEIF, TIFF,
some PNG and WebP) they write.  That is not a calibration -- no distortion, principal point at
the centre, square pixels -- but for a rectilinear phone or DSLR lens it is a good pinhole, and
it is what single-image depth models fall back to when a user has nothing else.

Which tag gives the focal length in pixels, in order of trust:

1. ``FocalLengthIn35mmFilm``: the 35 mm-equivalent focal length, defined by the ratio of the
   diagonals, so ``f_px = f35 * hypot(w, h) / hypot(36, 24)`` for any resize of the photo;
2. ``FocalLength`` (mm) with ``FocalPlaneXResolution`` / ``FocalPlaneResolutionUnit`` (sensor
   pixels per inch, cm or mm), scaled by the photo's width over ``PixelXDimension`` when the
   photo was resized after it was taken.

``FocalLength`` alone does not give pixels (the sensor's size is unknown): such a photo has no
EXIF camera (:func:`read_exif` still reports it, :meth:`PhotoExif.camera` says what is missing).

``Orientation`` says how a viewer turns the stored pixels upright (a phone held in portrait
stores a landscape image with orientation 6).  :func:`upright` applies it to an array;
:meth:`PhotoExif.camera` describes the upright image by default (``upright=False``: the stored
pixels, as a calibration from those pixels would).

Reading needs Pillow (imported on first use); ``import camgeo`` still needs NumPy only.  HEIF photos
(``.heic``, iPhones' default) are read too when pillow-heif is installed (the ``heif`` extra); they
carry their rotation in the HEIF container, which the decoder applies, so their EXIF orientation is 1.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Dict, Optional, Tuple, Union

import numpy as np

from ..cameras.pinhole import Pinhole
from ._limits import CameraFileError

__all__ = ["PhotoExif", "read_exif", "camera_from_exif", "upright", "read_heif", "register_heif", "ORIENTATIONS",
           "HEIF_SUFFIXES"]

#: EXIF orientation -> how the stored image is turned upright (Pillow's ``ImageOps.exif_transpose``).
ORIENTATIONS: Dict[int, str] = {
    1: "as stored", 2: "mirrored left-right", 3: "rotated 180 degrees", 4: "mirrored top-bottom",
    5: "transposed (mirrored about the main diagonal)", 6: "rotated 90 degrees clockwise",
    7: "transversed (mirrored about the anti-diagonal)", 8: "rotated 90 degrees counter-clockwise",
}

_DIAGONAL_35MM = math.hypot(36.0, 24.0)  # mm: the 35 mm film frame's diagonal
_MM_PER_UNIT = {2: 25.4, 3: 10.0, 4: 1.0, 5: 1e-3}  # FocalPlaneResolutionUnit: inch, cm, mm, micrometre
_EXIF_IFD = 0x8769
_TAGS = {"orientation": 0x0112, "make": 0x010F, "model": 0x0110, "focal_mm": 0x920A, "focal_35mm": 0xA405,
         "plane_x": 0xA20E, "plane_unit": 0xA210, "pixel_x": 0xA002}


@dataclasses.dataclass(frozen=True)
class PhotoExif:
    """What a photo's EXIF says about its camera.

    Attributes:
        path: the file.
        width, height: the stored pixel size (before the orientation is applied).
        orientation: the EXIF orientation, 1-8 (1 when the tag is absent or invalid).
        focal_35mm: ``FocalLengthIn35mmFilm`` in mm, or ``None``.
        focal_mm: ``FocalLength`` in mm, or ``None``.
        focal_plane_px_per_mm: sensor pixels per mm from ``FocalPlaneXResolution`` and its unit, or ``None``.
        exif_width: ``PixelXDimension`` (the width the focal-plane resolution refers to), or ``None``.
        make, model: the camera's maker and model ("" when absent).
    """

    path: str
    width: int
    height: int
    orientation: int = 1
    focal_35mm: Optional[float] = None
    focal_mm: Optional[float] = None
    focal_plane_px_per_mm: Optional[float] = None
    exif_width: Optional[int] = None
    make: str = ""
    model: str = ""

    @property
    def swaps_sides(self) -> bool:
        """Whether the upright image is the stored one turned by 90 degrees (orientations 5-8)."""
        return self.orientation in (5, 6, 7, 8)

    def upright_size(self) -> Tuple[int, int]:
        """``(width, height)`` of the upright image."""
        return (self.height, self.width) if self.swaps_sides else (self.width, self.height)

    def focal_px(self) -> Tuple[float, str]:
        """``(focal length in pixels of the stored image, which tag gave it)``.

        Raises:
            CameraFileError: no tag gives it (the message says which tags were looked for and found).
        """
        w, h = self.width, self.height
        if self.focal_35mm is not None:
            return self.focal_35mm * math.hypot(w, h) / _DIAGONAL_35MM, f"35 mm equivalent {self.focal_35mm:g} mm"
        if self.focal_mm is not None and self.focal_plane_px_per_mm is not None:
            f = self.focal_mm * self.focal_plane_px_per_mm
            if self.exif_width:
                f *= w / self.exif_width  # resized after it was taken
            return f, f"focal length {self.focal_mm:g} mm at {self.focal_plane_px_per_mm:g} sensor px/mm"
        found = f" (it has FocalLength {self.focal_mm:g} mm but not the sensor's size)" if self.focal_mm else ""
        raise CameraFileError(self.path, "its EXIF has no focal length in pixels: neither FocalLengthIn35mmFilm "
                              f"nor FocalLength with FocalPlaneXResolution{found}")

    def camera(self, upright: bool = True) -> Pinhole:
        """The pinhole of the photo: EXIF focal length, square pixels, principal point at the centre.

        Args:
            upright: describe the upright image (the orientation applied, as :func:`upright` returns
                it); ``False``: the stored pixels.
        """
        f, _ = self.focal_px()
        w, h = self.upright_size() if upright else (self.width, self.height)
        return Pinhole(width=w, height=h, fx=f, fy=f, cx=(w - 1) / 2.0, cy=(h - 1) / 2.0)

    def describe(self, upright: bool = True) -> str:
        """One line: where the focal length came from, the pinhole's focal length and fields of view."""
        f, source = self.focal_px()
        w, h = self.upright_size() if upright else (self.width, self.height)
        fov = [math.degrees(2 * math.atan(s / 2 / f)) for s in (w, h)]
        turned = f", {ORIENTATIONS[self.orientation]} to upright" if upright and self.orientation != 1 else ""
        return f"pinhole from EXIF ({source}): f = {f:.1f} px, {fov[0]:.1f} x {fov[1]:.1f} deg{turned}"


#: Suffixes of HEIF photos (iPhones' default): read through Pillow with pillow-heif (the ``heif`` extra).
HEIF_SUFFIXES = (".heic", ".heif", ".hif")


def _pillow() -> Any:
    try:
        from PIL import Image
    except ModuleNotFoundError as exc:
        from .._extras import install_hint

        raise ModuleNotFoundError(f"reading EXIF needs Pillow: {install_hint('PIL')}", name="PIL") from exc
    register_heif()
    return Image


def register_heif() -> bool:
    """Let Pillow open HEIF photos when pillow-heif is installed (once); returns whether it can."""
    global _HEIF
    if _HEIF is None:
        try:
            import pillow_heif
        except ModuleNotFoundError:
            _HEIF = False
        else:
            pillow_heif.register_heif_opener()
            _HEIF = True
    return _HEIF


_HEIF: Optional[bool] = None


def read_heif(path: Union[str, os.PathLike[str]]) -> np.ndarray:
    """A HEIF photo as ``(H, W, 3)`` uint8 RGB, as displayed (HEIF's own rotation and mirror applied by libheif;
    its EXIF orientation is ignored, as the HEIF standard says).

    Raises:
        ModuleNotFoundError: pillow-heif is not installed (the message names the extra).
        CameraFileError: not a readable HEIF file.
    """
    Image = _pillow()
    if not register_heif():
        from .._extras import install_hint

        raise ModuleNotFoundError(f"reading {Path(path).name} (HEIF) needs pillow-heif: {install_hint('pillow_heif')}",
                                  name="pillow_heif")
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except Exception as exc:  # noqa: BLE001 - Pillow / libheif raise many types for a bad file
        raise CameraFileError(path, f"not a readable HEIF image ({type(exc).__name__}: {exc})") from None


def _number(value: Any) -> Optional[float]:
    """A positive finite float from an EXIF value (rational, int, 1-tuple), else ``None``."""
    if isinstance(value, tuple):
        value = value[0] / value[1] if len(value) == 2 and value[1] else (value[0] if len(value) == 1 else None)
    try:
        x = float(value)
    except (TypeError, ValueError, ZeroDivisionError):
        return None
    return x if math.isfinite(x) and x > 0 else None


def _text(value: Any) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return str(value).strip("\x00 ").strip() if value is not None else ""


def read_exif(path: Union[str, os.PathLike[str]]) -> PhotoExif:
    """Read a photo's EXIF camera tags (header only: the image is not decoded).

    Raises:
        CameraFileError: the file does not exist or is not an image Pillow can open.
        ModuleNotFoundError: Pillow is not installed.
    """
    Image = _pillow()
    p = Path(path)
    if not p.is_file():
        raise CameraFileError(p, "no such image file")
    try:
        with Image.open(p) as im:
            size = im.size
            exif = im.getexif()
            tags: Dict[int, Any] = dict(exif)
            tags.update(exif.get_ifd(_EXIF_IFD))
    except Exception as exc:  # noqa: BLE001 - Pillow raises many types for a bad file
        raise CameraFileError(p, f"not an image whose EXIF can be read ({type(exc).__name__}: {exc})") from None
    orientation = tags.get(_TAGS["orientation"], 1)
    unit = _MM_PER_UNIT.get(int(tags.get(_TAGS["plane_unit"], 2) or 2))
    plane = _number(tags.get(_TAGS["plane_x"]))
    focal_35 = _number(tags.get(_TAGS["focal_35mm"]))
    pixel_x = _number(tags.get(_TAGS["pixel_x"]))
    return PhotoExif(
        path=str(p), width=int(size[0]), height=int(size[1]),
        orientation=orientation if isinstance(orientation, int) and orientation in ORIENTATIONS else 1,
        focal_35mm=focal_35 if focal_35 is not None and 1.0 <= focal_35 <= 10000.0 else None,
        focal_mm=_number(tags.get(_TAGS["focal_mm"])),
        focal_plane_px_per_mm=plane / unit if plane is not None and unit is not None else None,
        exif_width=int(pixel_x) if pixel_x is not None else None,
        make=_text(tags.get(_TAGS["make"])), model=_text(tags.get(_TAGS["model"])))


def camera_from_exif(path: Union[str, os.PathLike[str]], upright: bool = True) -> Pinhole:
    """The pinhole camera of a photo from its EXIF focal length (see :class:`PhotoExif`).

    Example::

        cam = camgeo.io.camera_from_exif("IMG_0001.jpg")       # the upright photo's camera

    Raises:
        CameraFileError: unreadable file, or no EXIF focal length in pixels (the message says what is missing).
    """
    return read_exif(path).camera(upright=upright)


def upright(image: Any, orientation: int) -> Any:
    """The stored ``(H, W, ...)`` array turned upright for an EXIF ``orientation`` (a view when possible)."""
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be an EXIF orientation 1-8, got {orientation!r}")
    a = np.asarray(image)
    if a.ndim < 2:
        raise ValueError(f"image must be at least 2-D (H, W, ...), got shape {a.shape}")
    if orientation in (5, 6, 7, 8):
        a = np.swapaxes(a, 0, 1)  # transpose; then the flips below finish each case
    flip_rows = orientation in (3, 4, 7, 8)
    flip_cols = orientation in (2, 3, 6, 7)
    return a[::-1 if flip_rows else 1, ::-1 if flip_cols else 1]
