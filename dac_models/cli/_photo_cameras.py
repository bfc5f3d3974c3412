"""``dac predict --camera exif`` and ``--camera auto``: each photo's camera from the photo itself.

``exif``: the pinhole of its EXIF focal length (:func:`camgeo.camera_from_exif`). ``auto``: that pinhole
(or an image circle, or a 60 degree pinhole) refined by the photo's straight lines
(:func:`dac_models.infer.camera_from_photo`). Both read the photos upright (their EXIF orientation
applied) and are checked before any model loads; one note per distinct camera (``exif``) or per photo
(``auto``) says what was used.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

from ._common import AUTO_CAMERA, CLIError

__all__ = ["photo_cameras"]

_ADVICE = "give a camera file (camgeo calibrate makes one) or example:NAME"


def _exif_camera(path: Path) -> Tuple[Any, Any]:
    from camgeo.io import CameraFileError
    from camgeo.io.exif import read_exif

    try:
        exif = read_exif(path)
        return exif, exif.camera(upright=True)
    except CameraFileError as exc:
        raise CLIError(f"--camera exif: {exc}; {_ADVICE}") from None


def _auto_camera(path: Path) -> Tuple[Any, str]:
    import camgeo
    from camgeo.io import CameraFileError
    from camgeo.io.exif import read_exif, upright

    from ..infer import camera_from_photo, load_image

    image = load_image(path)
    try:
        exif = read_exif(path)
        image = np.ascontiguousarray(upright(image, exif.orientation))  # load_image(upright=True), one header read
    except CameraFileError:
        exif = None  # a format Pillow does not read: no EXIF, the lines alone
    try:
        found = camera_from_photo(image, exif)
    except camgeo.EstimationError as exc:
        raise CLIError(f"--camera auto: {path}: no camera: {exc}, and the photo has no EXIF focal length; "
                       f"{_ADVICE}") from None
    warned = "".join(f"; warning: {w}" for w in found.warnings)
    return found.camera, f"{path}: {found.note}{warned}"


def photo_cameras(images: Sequence[Path], spec: str, seqs: Sequence[Any], image_size: Any,
                  progress: bool) -> Tuple[List[Any], List[str]]:
    """``(cameras, notes)``: the camera of each photo for ``--camera exif`` / ``--camera auto`` (``spec``)."""
    if seqs:
        raise CLIError(f"--camera {spec} reads each photo; {seqs[0]} is a video or a --sequence, whose frames carry "
                       "no EXIF and share one camera: give --camera FILE")
    if image_size is not None:
        raise CLIError(f"--camera {spec} takes each photo's own size: drop --image-size")
    cameras: List[Any] = []
    if spec == AUTO_CAMERA:
        notes: List[str] = []
        it: Any = images
        if progress and len(images) > 1:
            from tqdm import tqdm

            it = tqdm(images, desc="cameras from the photos' lines", unit="img")
        for path in it:
            cam, note = _auto_camera(path)
            cameras.append(cam)
            notes.append(note)
        return cameras, notes
    seen: Dict[Any, List[Any]] = {}
    for path in images:
        exif, cam = _exif_camera(path)
        cameras.append(cam)
        seen.setdefault(cam, [path, 0, exif.describe()])[1] += 1
    return cameras, [f"{first}{f' (and {n - 1} more)' if n > 1 else ''}: {what}" for first, n, what in seen.values()]
