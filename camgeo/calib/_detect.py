"""Board detection in one image with OpenCV (``Board.detect``): the image checks and the three detectors.

Every detector returns ``(ids, uv)``: int64 point ids and float64 pixels in camgeo's convention, which
is OpenCV's (centre of the top-left pixel at ``(0, 0)``): OpenCV's corner coordinates are used as they are.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Tuple

import numpy as np

from . import _board_layout as lay
from ._detect_refine import refine_corners, tag_edge_corners

if TYPE_CHECKING:
    from .board import Board

__all__ = ["as_gray", "detect_raw", "finish"]

Corners = Tuple[np.ndarray, np.ndarray]

#: Smallest image side accepted, pixels.
MIN_SIDE = 8


def _read(path: Path) -> np.ndarray:
    import cv2

    if not path.exists():
        raise FileNotFoundError(f"image {str(path)!r}: no such file")
    if path.is_dir():
        raise ValueError(f"image {str(path)!r} is a directory, not an image file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"image {str(path)!r}: not an image file OpenCV can read")
    return np.asarray(img)


def _to_uint8(img: np.ndarray, name: str) -> np.ndarray:
    if img.dtype == np.uint8:
        return img
    if img.dtype == np.uint16 or img.dtype.kind == "f":
        a = img.astype(np.float64)
        if not np.isfinite(a).all():
            raise ValueError(f"{name} has non-finite values")
        lo = min(float(a.min()), 0.0)
        top = float(np.percentile(a, 99.9))
        top = 1.0 if img.dtype.kind == "f" and 0.0 <= a.min() and a.max() <= 1.0 else top
        scale = 255.0 / (top - lo) if top > lo else 0.0
        return np.clip(np.round((a - lo) * scale), 0, 255).astype(np.uint8)
    raise TypeError(f"{name} must be uint8, uint16 or float, got dtype {img.dtype}")


def as_gray(image: Any, name: str = "image") -> np.ndarray:
    """``image`` (a path or an array, see ``Board.detect``) as a contiguous ``(H, W)`` uint8 grey image."""
    import cv2

    if isinstance(image, (str, os.PathLike)):
        path = Path(image)
        img = _read(path)
        name = f"image {str(path)!r}"
    elif isinstance(image, np.ndarray):
        img = image
    else:
        raise TypeError(f"{name} must be a path or a NumPy array (H, W[, C]), got {type(image).__name__}")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise ValueError(f"{name} must have shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {img.shape}")
    if min(img.shape[:2]) < MIN_SIDE:
        raise ValueError(f"{name} of {img.shape[1]}x{img.shape[0]} pixels is too small (at least {MIN_SIDE})")
    if img.dtype == np.bool_ or img.dtype.kind not in "uf":
        raise TypeError(f"{name} must be uint8, uint16 or float, got dtype {img.dtype}")
    img = _to_uint8(img, name)
    if img.ndim == 3:
        img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    return np.ascontiguousarray(img)


# ------------------------------------------------------------------ chessboard
def _square_mean(gray: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Mean grey of a small patch at the centre of the square with opposite corners ``a``, ``b``."""
    c = 0.5 * (a + b)
    r = max(1, int(0.15 * float(np.linalg.norm(b - a))))
    u, v = int(round(c[0])), int(round(c[1]))
    h, w = gray.shape
    patch = gray[max(v - r, 0):min(v + r + 1, h), max(u - r, 0):min(u + r + 1, w)]
    return float(patch.mean()) if patch.size else 0.0


def _orient_chessboard(gray: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The corner grid ``(rows, cols, 2)`` turned to the board's canonical order: the square between
    corners ``[0, 0]`` and ``[1, 1]`` white (the rule OpenCV's SB detector follows on a board of one even and
    one odd side) and, among what stays ambiguous, the first row running most nearly rightwards."""
    rows, cols = grid.shape[:2]
    turns = (0, 1, 2, 3) if rows == cols else (0, 2)
    cands = [np.rot90(grid, k, axes=(0, 1)) for k in turns]

    def white(g: np.ndarray) -> bool:
        first = _square_mean(gray, g[0, 0], g[1, 1])
        side = _square_mean(gray, g[0, 1], g[1, 2]) if g.shape[1] > 2 else _square_mean(gray, g[1, 0], g[2, 1])
        return first > side

    keep = [g for g in cands if white(g)] or cands
    return max(keep, key=lambda g: float((g[0, -1] - g[0, 0])[0] / (np.linalg.norm(g[0, -1] - g[0, 0]) + 1e-12)))


def _chessboard(board: Board, gray: np.ndarray, thorough: bool) -> Corners:
    import cv2

    cols, rows = board.cols, board.rows
    ok, corners = cv2.findChessboardCornersSB(gray, (cols, rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok and thorough:  # the exhaustive search costs 5-10 times more; the corners are refined anyway
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
        ok, corners = cv2.findChessboardCornersSB(gray, (cols, rows), flags=flags)
    if not ok or corners is None or len(corners) != cols * rows:
        return np.zeros(0, np.int64), np.zeros((0, 2))
    grid = _orient_chessboard(gray, np.asarray(corners, np.float64).reshape(rows, cols, 2))
    return np.arange(cols * rows, dtype=np.int64), grid.reshape(-1, 2)


# --------------------------------------------------------------------- ChArUco
def _cv_board(board: Board) -> Any:
    import cv2

    p = board.params
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, p["dictionary"]))
    b = cv2.aruco.CharucoBoard((p["cols"], p["rows"]), p["square"], p["marker"], d)
    b.setLegacyPattern(p["legacy"])
    return b


def _charuco(board: Board, gray: np.ndarray, thorough: bool) -> Corners:
    import cv2

    cp = cv2.aruco.CharucoParameters()
    cp.minMarkers = 1
    det = cv2.aruco.CharucoDetector(_cv_board(board), cp, _marker_params(1))
    corners, ids, _, _ = det.detectBoard(gray)
    if ids is None or corners is None or len(ids) == 0:
        return np.zeros(0, np.int64), np.zeros((0, 2))
    return np.asarray(ids, np.int64).reshape(-1), np.asarray(corners, np.float64).reshape(-1, 2)


def _marker_params(border_bits: int) -> Any:
    import cv2

    prm = cv2.aruco.DetectorParameters()
    prm.markerBorderBits = border_bits
    prm.minMarkerPerimeterRate = 0.015
    return prm


# -------------------------------------------------------------------- AprilGrid
#: OpenCV reports a marker's corners clockwise from the top-left of its image; Kalibr's printed tag is
#: that image turned by 180 degrees, so OpenCV's corners 0..3 are the printed tag's bottom-right,
#: bottom-left, top-left and top-right: columns 2, 3, 0, 1 of ``aprilgrid_tag_corner_ids``.
_APRIL_ORDER = (2, 3, 0, 1)


def _aprilgrid(board: Board, gray: np.ndarray, thorough: bool) -> Corners:
    import cv2

    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    prm = _marker_params(2)
    # 36h11 codes lie 11 bits apart: correcting up to OpenCV's 5 bits stays unambiguous, and finds a quarter
    # more tags in fisheye photos (measured: 216 -> 276 corners over 8 renders)
    prm.errorCorrectionRate = 1.0
    corners, ids, _ = cv2.aruco.ArucoDetector(d, prm).detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return np.zeros(0, np.int64), np.zeros((0, 2))
    tag = np.asarray(ids, np.int64).reshape(-1)
    quad = np.asarray(corners, np.float64).reshape(-1, 4, 2)
    uniq, count = np.unique(tag, return_counts=True)
    keep = (tag < board.cols * board.rows) & np.isin(tag, uniq[count == 1])  # foreign or duplicated tags out
    tag, quad = tag[keep], tag_edge_corners(gray, quad[keep])
    pid = lay.aprilgrid_tag_corner_ids(tag, board.cols)[:, _APRIL_ORDER]
    return pid.reshape(-1), quad.reshape(-1, 2)


def detect_raw(board: Board, gray: np.ndarray, thorough: bool = True) -> Corners:
    """The board's corners in one grey image, before the sub-pixel refinement of ``refine_corners``
    (``thorough``: also OpenCV's exhaustive chessboard search when the quick one fails)."""
    fn = {"chessboard": _chessboard, "charuco": _charuco, "aprilgrid": _aprilgrid}[board.kind]
    return fn(board, gray, thorough)  # type: ignore[operator]


def finish(board: Board, gray: np.ndarray, ids: np.ndarray, uv: np.ndarray, min_corners: int,
           refine: bool) -> Corners:
    """The refined corners (``refine``), or none when fewer than ``min_corners`` remain (a chessboard:
    fewer than all of them)."""
    if isinstance(min_corners, bool) or not isinstance(min_corners, (int, np.integer)) or min_corners < 1:
        raise ValueError(f"min_corners must be a positive integer, got {min_corners!r}")
    if refine:
        ids, uv = refine_corners(board, gray, ids, uv)
    need = len(board) if board.kind == "chessboard" else int(min_corners)
    if len(ids) < max(need, 1):
        return np.zeros(0, np.int64), np.zeros((0, 2))
    return ids, uv
