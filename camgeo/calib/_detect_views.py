"""Board detection through rectified perspective views (``Board.detect(image, camera=...)``).

A board far off-axis in a fisheye photo is bent and squeezed beyond what OpenCV's detectors accept.
Given a nominal camera of the photo (a guess is enough: the mapping below is exact for whatever camera
is given), the photo is also resampled (``camgeo.warp``) into pinhole views of 90 degrees pointing along
the optical axis and along rings around it; the board is detected in each view, and every corner is
mapped back exactly: view pixel -> unit ray (``Pinhole.unproject``) -> camera frame (``R^T``) -> photo
pixel (``camera.project``).  Corners seen in several views are taken from the view that sees them
closest to its centre (the least stretched); the caller refines them in the photo itself.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, List, Tuple

import numpy as np

from ._detect import detect_raw

if TYPE_CHECKING:
    from ..cameras.base import CameraModel
    from .board import Board

__all__ = ["view_rotations", "detect_with_views"]

#: Horizontal and vertical field of view of each rectified view, degrees.
VIEW_FOV_DEG = 90.0
#: The rings of views: (angle of their axes from the optical axis, number of views), used when the
#: camera sees beyond ``angle - 20`` degrees.
RINGS = ((50.0, 6), (85.0, 8))


def _check_camera(camera: Any, size: Tuple[int, int]) -> CameraModel:
    from ..cameras.base import CameraModel

    if not isinstance(camera, CameraModel) or camera.batch_shape:
        raise TypeError(f"camera must be one camgeo camera (the photo's nominal camera), got {type(camera).__name__}")
    if camera.size != size:
        raise ValueError(f"camera is {camera.size[0]}x{camera.size[1]} but the image is {size[0]}x{size[1]}; "
                         f"pass the camera of this photo (camera.scaled() for a resized image)")
    return camera


def _look_at(theta: float, phi: float) -> np.ndarray:
    """``R_view_from_cam`` of a view whose axis points ``theta`` from +z towards azimuth ``phi``."""
    d = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    if theta < 1e-9:
        return np.eye(3)
    axis = np.array([-math.sin(phi), math.cos(phi), 0.0])  # rotates +z onto d
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    R_cam_from_view = np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * (K @ K)
    assert np.allclose(R_cam_from_view[:, 2], d)
    return R_cam_from_view.T  # type: ignore[no-any-return]


def view_rotations(camera: CameraModel) -> List[np.ndarray]:
    """``R_view_from_cam`` of the views worth searching: the optical axis, and each ring of :data:`RINGS`
    whose axes lie within 20 degrees of the camera's widest valid angle."""
    reach = math.degrees(camera.fov().max_angle)
    out = [np.eye(3)]
    for angle, count in RINGS:
        if reach > angle - 20.0:
            out += [_look_at(math.radians(angle), 2 * math.pi * (k + 0.5 * (angle > 60)) / count)
                    for k in range(count)]
    return out


def _view_camera(camera: CameraModel, R_view_from_cam: np.ndarray) -> Any:
    """A square pinhole view of :data:`VIEW_FOV_DEG` whose centre resolution (pixels per radian) matches
    the photo's near the view's axis, in its more compressed direction (radial, for a fisheye: a finer
    view only blurs, and large blurred tags are found less often)."""
    from ..cameras.pinhole import Pinhole

    axis = R_view_from_cam[2]
    side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(axis, side)
    eps = 1e-3
    uv, ok = camera.project(np.stack([axis, axis + eps * side, axis + eps * up]))
    res = min(float(np.linalg.norm(uv[1] - uv[0])), float(np.linalg.norm(uv[2] - uv[0]))) / eps if ok.all() else 0.0
    res = res if math.isfinite(res) and res > 0 else 0.5 * max(camera.size)
    f = min(max(res, 32.0), float(max(camera.size)))
    n = int(round(2.0 * f * math.tan(math.radians(VIEW_FOV_DEG) / 2.0)))
    return Pinhole(n, n, fx=f, fy=f, cx=(n - 1) / 2.0, cy=(n - 1) / 2.0)


def _in_view(board: Board, gray: np.ndarray, camera: CameraModel, R: np.ndarray) -> Tuple[np.ndarray, np.ndarray,
                                                                                         np.ndarray]:
    """``(ids, photo pixels, weight)`` of the corners found in one view; the weight is the cosine of the
    corner's angle from the view's axis."""
    from ..warping.core import warp

    view = _view_camera(camera, R)
    img, valid = warp(gray, camera, view, R=R)
    ids, uv = detect_raw(board, np.ascontiguousarray(img), thorough=False)
    if len(ids) == 0:
        return ids, uv, np.zeros(0)
    iu = np.clip(np.round(uv).astype(int), 0, view.width - 1)
    inside = valid[iu[:, 1], iu[:, 0]]  # corners found where the photo had no pixels are not trusted
    rays, ok = view.unproject(uv)
    back, ok2 = camera.project(rays @ R)  # R^T ray: view frame -> camera frame
    keep = inside & ok & ok2 & camera.contains(back)
    if board.kind == "chessboard" and not keep.all():
        return ids[:0], uv[:0], np.zeros(0)
    return ids[keep], back[keep], rays[keep, 2]


def detect_with_views(board: Board, gray: np.ndarray, camera: Any) -> Tuple[np.ndarray, np.ndarray]:
    """The board's corners in the photo ``gray`` from the photo itself and its rectified views (raw, to be
    refined in the photo)."""
    camera = _check_camera(camera, (gray.shape[1], gray.shape[0]))
    ids0, uv0 = detect_raw(board, gray)
    rays0, _ = camera.unproject(uv0)
    found = [(ids0, uv0, rays0[:, 2])]  # the photo itself: a view along the optical axis
    if board.kind == "chessboard" and len(ids0):
        return ids0, uv0
    for R in view_rotations(camera):
        if board.kind != "chessboard" or not len(ids0):
            found.append(_in_view(board, gray, camera, R))
        if board.kind == "chessboard" and len(found[-1][0]):
            return found[-1][0], found[-1][1]
    ids = np.concatenate([f[0] for f in found])
    uv = np.concatenate([f[1] for f in found])
    weight = np.concatenate([f[2] for f in found])
    if len(ids) == 0:
        return ids, uv
    order = np.lexsort((-weight, ids))  # per id, the best-weighted candidate first
    ids, uv = ids[order], uv[order]
    first = np.r_[True, ids[1:] != ids[:-1]]
    return ids[first], uv[first]
