"""Camera files: read and write cameras in camgeo's own JSON/YAML and the formats
of COLMAP, OpenCV (FileStorage, parsed without OpenCV), Kalibr / OpenVINS, ROS
camera_info, ORB-SLAM3, camodocal / VINS-Fusion, Basalt, nerfstudio and Depth Any
Camera; rig extrinsics through :func:`camgeo.load_rig` (``camgeo.rig``); a photo's pinhole from its
EXIF focal length through :func:`camera_from_exif` (``camgeo.io.exif``).

* :func:`load_camera` / :func:`load_cameras` -- the format comes from ``format=``
  or, when not given, from the file's content (only where that is unambiguous;
  an ambiguous or unknown file is an error that lists the formats).
* :func:`save_camera` / :func:`save_cameras` -- the format comes from ``format=``
  or the extension (``.json`` camgeo JSON, ``.yaml``/``.yml`` camgeo YAML,
  ``.txt`` COLMAP text, ``.bin`` COLMAP binary, ``.xml`` OpenCV).

Every pixel-convention shift a format needs is applied on the way in and out
(see ``docs/io.md``); cameras in memory always use camgeo's convention (centre of
the top-left pixel at (0, 0)).  Errors are :class:`CameraFileError`
(a ``ValueError``) naming the file, the line or key, and what was expected.
"""

from __future__ import annotations

from .._lookup import lazy_exports

_EXPORTS = {
    "CameraFileError": "_base",
    "FileFormat": "_base",
    "MAX_FILE_BYTES": "_base",
    "MAX_DEPTH": "_base",
    "MAX_IMAGE_SIDE": "_base",
    "formats": "_base",
    "PathLike": "api",
    "list_formats": "api",
    "detect_format": "api",
    "load_camera": "api",
    "load_cameras": "api",
    "save_camera": "api",
    "save_cameras": "api",
    "PhotoExif": "exif",
    "read_exif": "exif",
    "camera_from_exif": "exif",
}

__all__ = ["CameraFileError", "FileFormat", "MAX_FILE_BYTES", "MAX_DEPTH", "MAX_IMAGE_SIDE", "formats", "list_formats",
           "detect_format", "load_camera", "load_cameras", "save_camera", "save_cameras", "PhotoExif", "read_exif",
           "camera_from_exif"]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
