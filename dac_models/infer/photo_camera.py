"""The camera of a photo that comes without a camera file: its EXIF focal length, refined by its straight lines.

``dac predict --camera auto`` and the web demo's "estimate from the photo" use :func:`camera_from_photo`:

1. the start: the pinhole of the photo's EXIF focal length (:func:`camgeo.camera_from_exif`) when it has
   one; else, for a circular fisheye (an image circle, :func:`camgeo.detect_image_circle`), its
   equidistant lens with a 190 degree field of view; else a pinhole of ``fov_deg`` across;
2. plumb-line self-calibration from the photo's straight lines (:func:`camgeo.self_calibrate`): focal
   length and distortion of the start's model, principal point held;
3. when the photo has too few lines for that, the EXIF pinhole is used as it is (said in the note);
   without EXIF either, :class:`camgeo.EstimationError` says why.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import TYPE_CHECKING, Any, List, Optional

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["PhotoCamera", "camera_from_photo", "pinhole_of_fov"]

#: the field of view of the image-circle start (a 190 degree fisheye is the common circular lens)
CIRCLE_FOV_DEG = 190.0


@dataclasses.dataclass(frozen=True)
class PhotoCamera:
    """A photo's camera found by :func:`camera_from_photo`.

    Attributes:
        camera: the camera (of the image as given: upright when the image was turned).
        source: ``"lines"`` (self-calibrated) or ``"exif"`` (the EXIF pinhole, the lines being too few).
        note: one line for the user: the start, the result, the lines used and their RMS.
        warnings: the calibration's warnings (e.g. straightness alone, which leaves the focal length weak).
    """

    camera: CameraModel
    source: str
    note: str
    warnings: List[str] = dataclasses.field(default_factory=list)


def _focal_text(cam: Any) -> str:
    fx = float(cam.params["fx"])
    if cam.model != "pinhole":
        return f"{cam.model}, fx {fx:.1f} px"
    return f"pinhole, f {fx:.1f} px ({math.degrees(2 * math.atan(cam.width / 2 / fx)):.1f} deg across)"


def pinhole_of_fov(width: int, height: int, fov_deg: float) -> CameraModel:
    """The pinhole of horizontal field of view ``fov_deg`` (degrees), square pixels, principal point at the centre.

    Raises:
        ValueError: ``fov_deg`` is not in [1, 179].
    """
    import camgeo

    if not (math.isfinite(fov_deg) and 1.0 <= fov_deg <= 179.0):
        raise ValueError(f"the pinhole field of view must lie in [1, 179] degrees, got {fov_deg:g}")
    f = (width / 2) / math.tan(math.radians(fov_deg) / 2)
    return camgeo.Pinhole(width=width, height=height, fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2)


def _start(image: Any, exif_camera: Optional[CameraModel], fov_deg: float) -> tuple:
    import camgeo

    h, w = image.shape[:2]
    if exif_camera is not None:
        return exif_camera, "the EXIF focal length"
    try:
        return camgeo.detect_image_circle(image).camera(fov_deg=CIRCLE_FOV_DEG), \
            f"its image circle (equidistant, {CIRCLE_FOV_DEG:g} deg)"
    except camgeo.EstimationError:
        return pinhole_of_fov(w, h, fov_deg), f"a {fov_deg:g} deg pinhole"


def camera_from_photo(image: Any, exif: Any = None, *, fov_deg: float = 60.0) -> PhotoCamera:
    """The camera of one photo from its EXIF and its straight lines (see the module notes).

    Args:
        image: ``(H, W)`` or ``(H, W, 3)`` image, as it will be predicted (upright when it was turned).
        exif: its :class:`camgeo.io.exif.PhotoExif` (:func:`camgeo.read_exif`), or ``None``.
        fov_deg: horizontal field of view of the pinhole start when there is neither EXIF nor an image circle.

    Raises:
        camgeo.EstimationError: too few straight lines and no EXIF focal length (the message says why).
        ValueError: ``exif`` describes another image size, or ``fov_deg`` is out of range.
    """
    import camgeo
    from camgeo.io import CameraFileError

    h, w = image.shape[:2]
    exif_cam = None
    if exif is not None:
        try:
            exif_cam = exif.camera(upright=True)
        except CameraFileError:
            exif_cam = None
        if exif_cam is not None and (exif_cam.width, exif_cam.height) != (w, h):
            raise ValueError(f"the EXIF describes a {exif_cam.width}x{exif_cam.height} upright photo, the image is "
                             f"{w}x{h}: give the image upright (dac_models.infer.load_image(path, upright=True))")
    init, start = _start(image, exif_cam, fov_deg)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", camgeo.CalibrationWarning)
        try:
            res = camgeo.self_calibrate(image, init=init)
        except camgeo.EstimationError as exc:
            if exif_cam is None:
                raise
            return PhotoCamera(exif_cam, "exif", f"the lines could not refine the camera ({exc}); used the "
                               f"{exif.describe(upright=True)}")
    notes = [str(c.message) for c in caught if issubclass(c.category, camgeo.CalibrationWarning)]
    note = (f"camera estimated from the photo's straight lines, starting from {start}: {_focal_text(res.camera)}, "
            f"{res.n_lines} lines, RMS {res.rms:.2f} px")
    return PhotoCamera(res.camera, "lines", note, notes)
