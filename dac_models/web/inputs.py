"""What the web demo reads: the photo and its camera (a camera file, a preset, or an estimate from the photo).

Every problem is a :class:`WebInputError` whose message is shown in the page as it is: it names the
upload by the name the user gave it (never a server path) and says what to do.  Nothing here imports
torch or gradio.

Camera files are read from a private copy in an empty folder, and files that name other files are
refused, so a camera file cannot make the server read a path of the client's choosing: a DAC sample
without an image size takes the photo's size (its ``image_filename`` is never opened), and VINS-Fusion
configs and COLMAP rig files (which point at other files) are refused with a hint to upload the
camera's own file.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["MAX_PIXELS", "WebInputError", "Photo", "read_photo", "CAMERA_FILE", "ESTIMATE", "EXIF", "PINHOLE",
           "camera_choices", "preset_camera", "exif_camera", "camera_from_file", "estimate_camera"]

#: The largest photo the demo takes (pixels): 50 MP.
MAX_PIXELS = 50_000_000

#: The camera choice that reads the uploaded camera file.
CAMERA_FILE = "camera file (upload it below)"
#: The camera choice that calibrates the camera from the photo's straight lines.
ESTIMATE = "estimate from the photo (straight lines)"
#: The camera choice (the default) that reads the photo's EXIF focal length, else takes the slider's field of view.
EXIF = "pinhole from the photo's EXIF focal length (else the slider's field of view)"
#: The pinhole preset whose field of view is the slider's.
PINHOLE = "pinhole, field of view from the slider"

#: Formats whose files name other files (refused: the server reads only what was uploaded).
_REFERENCING = {"vins-fusion": "a VINS-Fusion config names its cameras' files (cam0_calib): upload the camodocal "
                               "camera file it names (cam0.yaml) instead",
                "colmap-rigs": "a COLMAP rigs file names cameras.txt beside it: upload cameras.txt instead"}


class WebInputError(ValueError):
    """A problem with what the user gave: the message is shown in the page as it is."""


@dataclasses.dataclass(frozen=True)
class Photo:
    """A photo as the demo read it.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB, upright (the EXIF orientation applied, as the browser shows it).
        name: what the user called it (the upload's file name).
        exif: its EXIF camera tags (a :class:`camgeo.io.exif.PhotoExif`), or ``None`` when Pillow cannot read them.
    """

    image: np.ndarray
    name: str
    exif: Any = None

    @property
    def turned(self) -> Optional[str]:
        """How the stored pixels were turned upright (``None``: they were not)."""
        from camgeo.io.exif import ORIENTATIONS

        o = getattr(self.exif, "orientation", 1)
        return None if o == 1 else ORIENTATIONS[o]

    @property
    def size(self) -> Tuple[int, int]:
        """``(width, height)`` in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])


def _scrub(message: str, replace: Dict[str, str]) -> str:
    """``message`` with every server path in ``replace`` written as the user's name for it."""
    for path, name in sorted(replace.items(), key=lambda kv: -len(kv[0])):
        message = message.replace(f"'{path}'", repr(name)).replace(path, name)
    return message


def _header_size(path: Path) -> Optional[Tuple[int, int]]:
    """``(width, height)`` from the file's header (Pillow), ``None`` when Pillow cannot identify it."""
    from PIL import Image

    from camgeo.io.exif import register_heif

    register_heif()  # HEIF photos (pillow-heif installed) have a header Pillow reads
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's decompression-bomb warning: the size check is ours
            with Image.open(path) as im:
                return int(im.size[0]), int(im.size[1])
    except Image.DecompressionBombError as exc:
        sizes = [int(s) for s in re.findall(r"\d+", str(exc))[:1]]
        return (sizes[0], 1) if sizes else (MAX_PIXELS + 1, 1)
    except Exception:  # noqa: BLE001 - not Pillow's: OpenCV decides below
        return None


def read_photo(path: Any, name: Optional[str] = None, max_pixels: int = MAX_PIXELS) -> Photo:
    """Read an uploaded photo: 8-bit RGB, at most ``max_pixels``.

    Args:
        path: the uploaded file.
        name: the user's name of it (default: the file's name).
        max_pixels: the size limit (the header is read first, so a huge image is refused before it
            is decoded).

    Raises:
        WebInputError: not an image, not 8-bit, or larger than ``max_pixels`` (the message names
            the upload).
    """
    from ..infer.images import load_image

    p = Path(path)
    name = name or p.name
    size = _header_size(p)
    if size is not None and size[0] * size[1] > max_pixels:
        w, h = size
        what = f"{w}x{h} = {w * h / 1e6:.1f} MP" if h > 1 else f"{w / 1e6:.0f} MP"
        raise WebInputError(f"the image {name!r} is {what}; the demo takes photos of up to {max_pixels / 1e6:g} MP "
                            "(resize it -- the camera is scaled to a resized photo of the same aspect ratio)")
    try:
        image = load_image(p)
    except ValueError as exc:
        msg = _scrub(str(exc), {str(p): name})
        if "not a readable image" in msg:
            msg = (f"the image {name!r} cannot be read: it is not an image file the demo decodes "
                   "(PNG, JPEG, BMP, TIFF, WebP; HEIC when the server has pillow-heif)")
        raise WebInputError(msg) from None
    h, w = image.shape[:2]
    if w * h > max_pixels:  # a header Pillow could not read
        raise WebInputError(f"the image {name!r} is {w}x{h} = {w * h / 1e6:.1f} MP; the demo takes photos of up "
                            f"to {max_pixels / 1e6:g} MP")
    exif = _read_exif(p) if size is not None else None
    if exif is not None and exif.orientation != 1:
        from camgeo.io.exif import upright

        image = np.ascontiguousarray(upright(image, exif.orientation))
    return Photo(image, name, exif)


def _read_exif(path: Path) -> Any:
    from camgeo.io import CameraFileError
    from camgeo.io.exif import read_exif

    try:
        return read_exif(path)
    except CameraFileError:
        return None


# ------------------------------------------------------------------------------------------- presets
def _pinhole(w: int, h: int, fov_deg: float) -> CameraModel:
    from ..infer.photo_camera import pinhole_of_fov

    try:
        return pinhole_of_fov(w, h, fov_deg)
    except ValueError as exc:
        raise WebInputError(str(exc)) from None


def _panorama(w: int, h: int, fov_deg: float) -> CameraModel:
    import camgeo

    if w != 2 * h:
        raise WebInputError(f"a 360 degree panorama is twice as wide as high; the photo is {w}x{h}")
    return camgeo.Equirectangular.full(h)


def _example(name: str) -> Callable[[int, int, float], CameraModel]:
    def build(w: int, h: int, fov_deg: float) -> CameraModel:
        from camgeo.examples import load_example

        return load_example(name)

    return build


#: ``{label: (builder(width, height, fov_deg) -> camera, scaled to the photo)}``: the demo scenes' cameras and the
#: authors' sample cameras (``camgeo/examples``).
_PRESETS: Dict[str, Tuple[Callable[[int, int, float], CameraModel], bool]] = {
    PINHOLE: (_pinhole, False),
    "fisheye: Kannala-Brandt 200 deg (the dac demo scene's, square)": (_example("kb_fisheye_200"), True),
    "fisheye: Mei, KITTI-360 (the authors' sample, 1400x1400)": (_example("kitti360_mei"), True),
    "fisheye: Kannala-Brandt, ScanNet++ DSLR (the authors' sample, 1752x1168)": (_example("scannetpp_kb"), True),
    "pinhole: NYU Depth v2 Kinect (the authors' sample, 640x480)": (_example("nyu_pinhole"), True),
    "360 deg panorama: equirectangular (2:1, the dac demo scene's)": (_panorama, False),
}


def camera_choices() -> List[str]:
    """The camera choices of the page, in order: :data:`EXIF`, the presets, :data:`CAMERA_FILE`, :data:`ESTIMATE`."""
    return [EXIF, *_PRESETS, CAMERA_FILE, ESTIMATE]


def exif_camera(photo: Photo, fov_deg: float = 60.0) -> Tuple[CameraModel, List[str]]:
    """The pinhole of the photo's EXIF focal length, else the ``fov_deg`` pinhole preset: ``(camera, notes)``."""
    from camgeo.io import CameraFileError

    if photo.exif is not None:
        try:
            return photo.exif.camera(upright=True), [photo.exif.describe(upright=True)]
        except CameraFileError as exc:
            why = exc.detail
    else:
        why = "its EXIF could not be read"
    cam, _ = preset_camera(PINHOLE, photo.size, fov_deg, photo.name)
    return cam, [f"the photo {photo.name!r} has no EXIF focal length ({why}): a pinhole of {fov_deg:g} deg across, "
                 "the slider's field of view, was used"]


def _fit(camera: CameraModel, size: Tuple[int, int], what: str, photo: str) -> Tuple[CameraModel, List[str]]:
    """``camera`` for the photo's size: as it is, or scaled for a resized photo (noted); else a size mismatch."""
    from ..infer.images import camera_for_size

    try:
        cam, scale = camera_for_size(camera, *size)
    except ValueError:
        w, h = size
        raise WebInputError(
            f"{what} describes {camera.width}x{camera.height} images but the photo {photo!r} is {w}x{h}, and "
            f"the aspect ratios differ ({camera.width / camera.height:.4g} vs {w / h:.4g}): it is not this camera's "
            "photo, or it was cropped -- give the camera of this photo") from None
    if scale is None:
        return cam, []
    return cam, [f"{what} describes {camera.width}x{camera.height} images; the photo is {size[0]}x{size[1]}: taken as "
                 f"resized, the camera scaled by {scale:.4g}"]


def preset_camera(label: str, size: Tuple[int, int], fov_deg: float = 60.0,
                  photo: str = "photo") -> Tuple[CameraModel, List[str]]:
    """The camera of a preset for a photo of ``size`` ``(width, height)``: ``(camera, notes)``.

    The pinhole preset has the horizontal field of view ``fov_deg`` (degrees) and its principal
    point at the centre; the 360 deg preset needs a 2:1 photo; the others are scaled to a photo of their
    aspect ratio (refused for another).
    """
    if label not in _PRESETS:
        raise WebInputError(f"unknown camera preset {label!r}; the presets: {', '.join(_PRESETS)}")
    build, scaled = _PRESETS[label]
    cam = build(size[0], size[1], float(fov_deg))
    if not scaled:
        return cam, []
    return _fit(cam, size, f"the preset {label!r}", photo)


# --------------------------------------------------------------------------------------- camera files
def _private_copy(path: Path, name: str, scratch: Optional[Path]) -> Path:
    """The upload copied into a fresh, empty folder under a neutral name (its extension kept)."""
    folder = Path(tempfile.mkdtemp(prefix="camera-", dir=scratch))
    suffix = Path(name).suffix.lower()
    safe = "camera" + (suffix if re.fullmatch(r"\.[a-z0-9]{1,8}", suffix) else "")
    if Path(name).name.lower() in ("cameras.txt", "cameras.bin"):
        safe = Path(name).name.lower()  # COLMAP's files are told by their name
    dst = folder / safe
    shutil.copyfile(path, dst)
    return dst


def _detect(copy: Path) -> str:
    from camgeo.io import CameraFileError, detect_format

    try:
        return detect_format(copy)
    except CameraFileError as exc:
        if "not a camera format camgeo reads" not in str(exc):
            raise
        from ..registry import autoload_enabled, get_registry

        if not autoload_enabled() or not get_registry().entries("camera_format"):  # plugins' formats, once asked
            raise
    return detect_format(copy)


def _read_camera(copy: Path, size: Tuple[int, int], name: str) -> Tuple[CameraModel, Optional[str]]:
    """``(camera, note)``: the file's camera; a file without an image size takes the photo's (noted)."""
    import camgeo
    from camgeo.io import CameraFileError

    fmt = _detect(copy)
    if fmt in _REFERENCING:
        raise WebInputError(f"the camera file {name!r}: {_REFERENCING[fmt]}")
    sizeless = False
    if fmt == "dac":  # never follow its image_filename: the photo gives the size
        doc = json.loads(copy.read_text(encoding="utf-8"))
        sizeless = not (isinstance(doc, dict) and ("image_width" in doc or "image_height" in doc))
    if not sizeless:
        try:
            return camgeo.load_camera(copy, format=fmt), None
        except CameraFileError as exc:
            if "image_size" not in str(exc):
                raise
    cam = camgeo.load_camera(copy, format=fmt, image_size=size)
    w, h = size
    cx, cy = (float(cam.params.get(k, 0.0)) for k in ("cx", "cy"))
    if not (-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5):
        raise WebInputError(f"the camera file {name!r} stores no image size, and its principal point ({cx:.1f}, "
                            f"{cy:.1f}) lies outside the photo ({w}x{h}): it was calibrated at another size -- "
                            "upload the photo at its calibrated size")
    return cam, f"the camera file {name!r} stores no image size: the photo's size, {w}x{h}, is used"


def camera_from_file(path: Any, size: Tuple[int, int], name: Optional[str] = None, photo: str = "photo",
                     scratch: Optional[Path] = None) -> Tuple[CameraModel, List[str]]:
    """The camera of an uploaded camera file (any format camgeo reads) for a photo of ``size``: ``(camera, notes)``.

    Args:
        path: the uploaded file.
        size: the photo's ``(width, height)``.
        name: the user's name of the file (messages use it).
        photo: the photo's name (messages use it).
        scratch: where the private copy is made (default: the system's temporary folder); removed after.

    Raises:
        WebInputError: the file does not parse, names other files, or its size does not fit the photo.
    """
    from camgeo.io import CameraFileError

    p = Path(path)
    name = name or p.name
    copy = _private_copy(p, name, scratch)
    try:
        cam, note = _read_camera(copy, size, name)
    except CameraFileError as exc:
        raise WebInputError("the camera file " + _scrub(str(exc), {str(copy): repr(name), str(p): repr(name)})
                            .lstrip()) from None
    except (ValueError, TypeError, UnicodeDecodeError) as exc:
        if isinstance(exc, WebInputError):
            raise
        raise WebInputError(f"the camera file {name!r} cannot be read: "
                            f"{_scrub(str(exc), {str(copy): name, str(p): name})}") from None
    finally:
        shutil.rmtree(copy.parent, ignore_errors=True)
    cam, notes = _fit(cam, size, f"the camera file {name!r}", photo)
    return cam, ([note] if note else []) + notes


# ------------------------------------------------------------------------------------------ estimate
def estimate_camera(image: np.ndarray, fov_deg: float = 60.0, exif: Any = None) -> Tuple[CameraModel, List[str]]:
    """The camera of a photo from its straight lines (:func:`dac_models.infer.camera_from_photo`): ``(camera, notes)``.

    The start is the photo's EXIF pinhole (``exif``, a :class:`camgeo.io.exif.PhotoExif`) when it has a
    focal length, else a circular fisheye's image circle (equidistant lens, 190 deg), else the pinhole of
    horizontal field of view ``fov_deg``; the lines then refine its focal length and distortion.

    Raises:
        WebInputError: the photo holds too few straight lines and has no EXIF focal length (the
            estimator's reason, and what to do).
    """
    import camgeo

    from ..infer.photo_camera import camera_from_photo

    try:
        found = camera_from_photo(image, exif, fov_deg=fov_deg)
    except camgeo.EstimationError as exc:
        raise WebInputError(f"the camera could not be estimated from the photo: {exc}. Pick a preset (the pinhole "
                            "with its field of view) or upload a camera file") from None
    except ValueError as exc:  # the slider's field of view out of range
        raise WebInputError(str(exc)) from None
    return found.camera, [found.note] + [f"calibration warning: {w}" for w in found.warnings]
