"""ROS ``sensor_msgs/CameraInfo`` YAML (``camera_calibration``'s ``ost.yaml``, the files
``camera_info_manager`` loads).

Keys (``camera_calibration_parsers``): ``image_width``, ``image_height``,
``camera_name``, ``camera_matrix``, ``distortion_model``,
``distortion_coefficients``, ``rectification_matrix``, ``projection_matrix``;
matrices are ``{rows, cols, data}`` with ``data`` row-major.  ``distortion_model``
(``sensor_msgs/distortion_models.h``): ``plumb_bob`` (``k1, k2, p1, p2, k3``),
``rational_polynomial`` (``k1, k2, p1, p2, k3, k4, k5, k6``), ``equidistant``
(``cv2.fisheye`` ``k1..k4``); a file without the key is ``plumb_bob``, as the
parser treats old files.  ROS uses OpenCV's pixel convention (no shift).  The
camera read is the raw (distorted) one, ``camera_matrix`` + ``distortion``;
``rectification_matrix`` / ``projection_matrix`` describe the rectified image and
are not read (the writer emits identity and ``P = [K | 0]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Tuple

from . import _base as base

_OPENCV = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y")
_MODELS = {"plumb_bob": (0, 4, 5), "rational_polynomial": (5, 8, 12, 14), "equidistant": (4,)}


def read(path: Path, options: Dict[str, Any]) -> base.Cameras:
    from ._opencv import camera_matrix

    doc = base.load_yaml(path)
    if not isinstance(doc, dict):
        raise base.CameraFileError(path, f"expected a mapping at the top level, got {type(doc).__name__}")
    K = base.matrix(path, base.get(path, doc, "camera_matrix", "<top level>", "{rows: 3, cols: 3, data}"), "camera_matrix",
                    [(3, 3)])
    p: Dict[str, float] = camera_matrix(path, K, "camera_matrix")
    dm = doc.get("distortion_model", "plumb_bob")
    if not isinstance(dm, str) or dm not in _MODELS:
        raise base.CameraFileError(path, f"unknown distortion_model {dm!r:.40}; ROS defines {', '.join(_MODELS)}",
                                   "distortion_model")
    d = base.vector(path, doc.get("distortion_coefficients"), "distortion_coefficients", _MODELS[dm])
    w = base.image_side(path, base.get(path, doc, "image_width", "<top level>", "integer"), "image_width")
    h = base.image_side(path, base.get(path, doc, "image_height", "<top level>", "integer"), "image_height")
    model, dist = ros_model(dm, d)
    p.update(dist)
    return {"camera": base.build(path, model, w, h, p, "camera_matrix")}


#: the ROS distortion models and how many coefficients each may have (``sensor_msgs/distortion_models.h``)
ROS_MODELS = _MODELS


def ros_model(distortion_model: str, coefficients: Any) -> Tuple[str, Dict[str, float]]:
    """camgeo's model and distortion parameters for a ROS ``distortion_model`` and its ``D``:
    ``equidistant`` -> ``kannala_brandt`` (k1..k4); ``plumb_bob`` / ``rational_polynomial`` ->
    ``opencv``, or ``pinhole`` when every coefficient is 0.  The one mapping behind the camera_info
    file reader and the recordings' CameraInfo messages (:func:`ros_distortion` is its inverse)."""
    d = [float(v) for v in coefficients]
    if distortion_model == "equidistant":
        return "kannala_brandt", dict(zip(("k1", "k2", "k3", "k4"), d))
    if any(d):
        return "opencv", dict(zip(_OPENCV, d))
    return "pinhole", {}


def _mat(name: str, rows: int, cols: int, data: List[float]) -> List[str]:
    return [f"{name}:", f"  rows: {rows}", f"  cols: {cols}", "  data: [" + ", ".join(repr(float(v)) for v in data) + "]"]


def ros_distortion(cam: Any) -> Tuple[str, List[float]]:
    """``(distortion_model, D)`` of ``cam`` as ROS stores it (files and ``sensor_msgs/CameraInfo`` alike):
    ``kannala_brandt`` -> ``equidistant``; ``pinhole`` / ``opencv`` -> ``plumb_bob`` (5 terms), or
    ``rational_polynomial`` (8) when k4..k6 are used.

    Raises:
        ValueError: a model ROS cannot express, or OpenCV thin-prism / tilt terms.
    """
    p = cam.params
    if cam.model == "kannala_brandt":
        return "equidistant", [float(p[k]) for k in ("k1", "k2", "k3", "k4")]
    if cam.model not in ("pinhole", "opencv"):
        raise ValueError(f"ROS camera_info stores pinhole, opencv and kannala_brandt (equidistant) cameras, not "
                         f"{cam.model!r}; fit one first (camgeo.fit(camera, 'kannala_brandt'))")
    vals = [float(p.get(k, 0.0)) for k in _OPENCV]
    if any(vals[8:]):
        raise ValueError("ROS distortion models have no thin-prism or tilt terms (s1..s4, tau_x, tau_y); got "
                         f"{dict(zip(_OPENCV[8:], vals[8:]))}")
    return ("rational_polynomial", vals[:8]) if any(vals[5:8]) else ("plumb_bob", vals[:5])


def write(cameras: base.Cameras, path: Path, options: Dict[str, Any]) -> None:
    if len(cameras) != 1:
        raise base.CameraFileError(path, f"a ROS camera_info file holds one camera, got {len(cameras)}")
    cam = next(iter(cameras.values()))
    p = cam.params
    try:
        dm, d = ros_distortion(cam)
    except ValueError as exc:
        raise base.CameraFileError(path, str(exc)) from None
    fx, fy, cx, cy = p["fx"], p["fy"], p["cx"], p["cy"]
    name = str(options.get("camera_name", "camera"))
    lines = [f"image_width: {int(cam.width)}", f"image_height: {int(cam.height)}", f"camera_name: {name}"]
    lines += _mat("camera_matrix", 3, 3, [fx, 0, cx, 0, fy, cy, 0, 0, 1])
    lines.append(f"distortion_model: {dm}")
    lines += _mat("distortion_coefficients", 1, len(d), d)
    lines += _mat("rectification_matrix", 3, 3, [1, 0, 0, 0, 1, 0, 0, 0, 1])
    lines += _mat("projection_matrix", 3, 4, [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0])
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _sniff(path: Path, head: bytes) -> bool:
    if base.has_header(head):
        return False
    doc = base.sniff_yaml(head)
    if not isinstance(doc, dict):
        return False
    K = doc.get("camera_matrix")
    return isinstance(K, dict) and "data" in K and "rows" in K and "dt" not in K and "image_width" in doc


base.register_format(
    base.FileFormat("ros", "ROS camera_info YAML (camera_calibration ost.yaml)", (), read, write, _sniff,
                    models=("pinhole", "opencv", "kannala_brandt"))
)
