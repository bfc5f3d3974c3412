"""The geometry of the calibration boards: corner positions, ids and the painted pattern.

Board frame (every kind): metres, ``x`` to the right and ``y`` down the printed sheet as seen from the
front, ``z = x cross y`` into the board (away from a camera that sees the front); the pattern lies
in ``z = 0``.  NumPy only, except the marker bits, which come from OpenCV's dictionaries.

* Chessboard (``cols x rows`` inner corners): corner ``r * cols + c`` at ``(c * sx, r * sy)``; the squares
  span ``[-sx, cols * sx] x [-sy, rows * sy]``; the outer square at corner 0 (top-left) is white.
* ChArUco (``cols x rows`` squares, OpenCV's ``CharucoBoard``): square ``(i, j)`` (row, column) spans
  ``[j s, (j+1) s] x [i s, (i+1) s]``; chessboard corner ``k = i * (cols - 1) + j`` at ``((j+1) s, (i+1) s)``;
  markers sit centred in the white squares, numbered row by row.  Square ``(0, 0)`` is black, except
  in OpenCV's legacy pattern (before 4.6) with an even number of rows, where it is white.
* AprilGrid (Kalibr's ``GridCalibrationTargetAprilgrid``; ``cols x rows`` tags of size ``T``, gaps of
  ``spacing * T``): Kalibr numbers tag ``ty * cols + tx`` from the bottom-left of the printed sheet and its
  corner ``r * 2 cols + c`` sits at Kalibr's ``((c // 2)(1 + spacing) T + (c % 2) T, (r // 2)(1 + spacing) T
  + (r % 2) T)`` with Kalibr's ``y`` up the sheet.  Here ``y`` points down, so the corner is at Kalibr's
  ``(x, -y)``: Kalibr's target frame turned 180 degrees about its ``x`` axis (same origin, same ids).
  Black squares of side ``spacing * T`` fill the crossings of the gaps (Kalibr's symmetric corners).
  A tag is the 36h11 AprilTag with a two-bit black border (Kalibr's ``borderBits = 2``).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Tuple

import numpy as np

from .._cache import LRUCache

__all__ = ["DICTIONARIES", "chessboard_points", "charuco_points", "charuco_marker_cells", "aprilgrid_points",
           "marker_bits", "paint_chessboard", "paint_charuco", "paint_aprilgrid"]

#: OpenCV's predefined ArUco dictionaries: name -> (bits per side, number of markers).
DICTIONARIES: Dict[str, Tuple[int, int]] = {
    **{f"DICT_{n}X{n}_{k}": (n, k) for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)},
    "DICT_ARUCO_ORIGINAL": (5, 1024),
    "DICT_APRILTAG_16h5": (4, 30),
    "DICT_APRILTAG_25h9": (5, 35),
    "DICT_APRILTAG_36h10": (6, 2320),
    "DICT_APRILTAG_36h11": (6, 587),
    "DICT_ARUCO_MIP_36h12": (6, 250),
}

_BITS = LRUCache(16)


def chessboard_points(cols: int, rows: int, sx: float, sy: float) -> np.ndarray:
    """Inner corners, row by row: ``(cols * rows, 3)``."""
    r, c = np.divmod(np.arange(cols * rows), cols)
    return np.stack([c * sx, r * sy, np.zeros(cols * rows)], axis=-1).astype(np.float64)


def charuco_points(cols: int, rows: int, square: float) -> np.ndarray:
    """OpenCV's ChArUco chessboard corners, row by row: ``((cols - 1) * (rows - 1), 3)``."""
    i, j = np.divmod(np.arange((cols - 1) * (rows - 1)), cols - 1)
    return np.stack([(j + 1) * square, (i + 1) * square, np.zeros(i.shape)], axis=-1).astype(np.float64)


def charuco_marker_cells(cols: int, rows: int, legacy: bool) -> np.ndarray:
    """``(n_markers, 2)`` (row, column) of the squares that hold markers; marker id = row index."""
    i, j = np.divmod(np.arange(cols * rows), cols)
    parity = 0 if (legacy and rows % 2 == 0) else 1
    keep = (i + j) % 2 == parity
    return np.stack([i[keep], j[keep]], axis=-1)


def aprilgrid_points(cols: int, rows: int, tag: float, spacing: float) -> np.ndarray:
    """Kalibr's AprilGrid corners (``4 * cols * rows``, 3) in this module's frame (Kalibr's ``y`` negated)."""
    gc = 2 * cols
    r, c = np.divmod(np.arange(4 * cols * rows), gc)
    pitch = (1.0 + spacing) * tag
    x = (c // 2) * pitch + (c % 2) * tag
    y = (r // 2) * pitch + (r % 2) * tag
    return np.stack([x, 0.0 - y, np.zeros(x.shape)], axis=-1).astype(np.float64)


def aprilgrid_tag_corner_ids(tag_ids: np.ndarray, cols: int) -> np.ndarray:
    """Point ids of each tag's corners as seen on the printed sheet: ``(n, 4)`` in the order
    top-left, top-right, bottom-right, bottom-left (Kalibr: ``base + 2 cols``, ``base + 2 cols + 1``,
    ``base + 1``, ``base`` with ``base = (id // cols) * 4 cols + (id % cols) * 2``)."""
    ty, tx = np.divmod(np.asarray(tag_ids, dtype=np.int64), cols)
    base = ty * 4 * cols + tx * 2
    return np.stack([base + 2 * cols, base + 2 * cols + 1, base + 1, base], axis=-1)


def marker_bits(dictionary: str, count: int, border_bits: int) -> np.ndarray:
    """``(count, k, k)`` booleans, True = white, of the first ``count`` markers of an OpenCV dictionary
    drawn upright with ``border_bits`` black border cells (``k = bits + 2 * border_bits``)."""

    def build() -> np.ndarray:
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
        k = d.markerSize + 2 * border_bits
        return np.stack([cv2.aruco.generateImageMarker(d, i, k, borderBits=border_bits) > 127
                         for i in range(count)]) if count else np.zeros((0, k, k), bool)

    return _BITS.get((dictionary, count, border_bits), build)


def _cells(u: np.ndarray, n: int) -> np.ndarray:
    """Cell index ``floor(u * n)`` of ``u in [0, 1)``, clipped to ``[0, n - 1]``."""
    return np.clip(np.floor(u * n).astype(np.int64), 0, n - 1)


def paint_chessboard(x: np.ndarray, y: np.ndarray, cols: int, rows: int, sx: float, sy: float) -> np.ndarray:
    """Reflectance (1 white, 0 black) at board points; white outside the squares."""
    a = np.floor(x / sx).astype(np.int64) + 1
    b = np.floor(y / sy).astype(np.int64) + 1
    inside = (a >= 0) & (a <= cols) & (b >= 0) & (b <= rows)
    return np.where(inside & ((a + b) % 2 == 1), 0.0, 1.0)


def paint_charuco(x: np.ndarray, y: np.ndarray, cols: int, rows: int, square: float, marker: float,
                  dictionary: str, legacy: bool) -> np.ndarray:
    """Reflectance of a ChArUco board (OpenCV's ``generateImage`` with ``borderBits = 1``)."""
    cells = charuco_marker_cells(cols, rows, legacy)
    bits = marker_bits(dictionary, len(cells), 1)
    j = np.floor(x / square).astype(np.int64)
    i = np.floor(y / square).astype(np.int64)
    inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
    index = np.full((rows, cols), -1, np.int64)
    index[cells[:, 0], cells[:, 1]] = np.arange(len(cells))
    mid = np.where(inside, index[np.clip(i, 0, rows - 1), np.clip(j, 0, cols - 1)], -1)
    out = np.where(inside & (mid < 0), 0.0, 1.0)
    off = 0.5 * (square - marker)
    lx = (x - j * square - off) / marker
    ly = (y - i * square - off) / marker
    on = (mid >= 0) & (lx >= 0) & (lx < 1) & (ly >= 0) & (ly < 1)
    k = bits.shape[1]
    value = bits[np.clip(mid, 0, None), _cells(ly, k), _cells(lx, k)]
    return np.where(on, value.astype(np.float64), out)


def paint_aprilgrid(x: np.ndarray, y: np.ndarray, cols: int, rows: int, tag: float, spacing: float) -> np.ndarray:
    """Reflectance of Kalibr's AprilGrid (tags 180 degrees from OpenCV's 36h11 images, see module doc)."""
    bits = marker_bits("DICT_APRILTAG_36h11", cols * rows, 2)
    pitch = (1.0 + spacing) * tag
    gap = spacing * tag
    yk = -y  # Kalibr's y (up the sheet)
    kx = np.floor((x + gap) / pitch).astype(np.int64)
    ky = np.floor((yk + gap) / pitch).astype(np.int64)
    rx = x + gap - kx * pitch  # in [0, pitch): the gap first, then the tag
    ry = yk + gap - ky * pitch
    in_x, in_y = (kx >= 0) & (kx <= cols), (ky >= 0) & (ky <= rows)
    gap_x, gap_y = rx < gap, ry < gap
    out = np.where(in_x & in_y & gap_x & gap_y, 0.0, 1.0)
    on = ~gap_x & ~gap_y & (kx < cols) & (ky < rows) & in_x & in_y
    tid = np.clip(ky, 0, rows - 1) * cols + np.clip(kx, 0, cols - 1)
    k = bits.shape[1]
    # a printed tag is OpenCV's image turned by 180 degrees: its top-left cell is the image's bottom-right
    u = (rx - gap) / tag  # 0 at the tag's left edge
    w = (ry - gap) / tag  # 0 at the tag's bottom edge (Kalibr's y up)
    value = bits[tid, _cells(w, k), k - 1 - _cells(u, k)]
    return np.where(on, value.astype(np.float64), out)


def extent(kind: str, p: Dict[str, Any]) -> Tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` of the printed pattern, metres."""
    if kind == "chessboard":
        return (-p["square"], -p["square_y"], p["cols"] * p["square"], p["rows"] * p["square_y"])
    if kind == "charuco":
        return (0.0, 0.0, p["cols"] * p["square"], p["rows"] * p["square"])
    pitch = (1.0 + p["tag_spacing"]) * p["tag_size"]
    gap = p["tag_spacing"] * p["tag_size"]
    return (-gap, -p["rows"] * pitch, p["cols"] * pitch, gap)


def paint(kind: str, p: Dict[str, Any], x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Reflectance (1 white, 0 black) of the board at board-frame points ``x``, ``y`` (metres)."""
    if kind == "chessboard":
        return paint_chessboard(x, y, p["cols"], p["rows"], p["square"], p["square_y"])
    if kind == "charuco":
        return paint_charuco(x, y, p["cols"], p["rows"], p["square"], p["marker"], p["dictionary"], p["legacy"])
    return paint_aprilgrid(x, y, p["cols"], p["rows"], p["tag_size"], p["tag_spacing"])


def supersampled(kind: str, p: Dict[str, Any], x0: float, y0: float, step: float, shape: Tuple[int, int],
                 samples: int) -> np.ndarray:
    """Mean reflectance over each pixel of a raster whose pixel ``(v, u)`` covers
    ``[x0 + u step, x0 + (u+1) step) x [y0 + v step, y0 + (v+1) step)``: one sample at each pixel centre,
    ``samples**2`` in the pixels whose centre differs from a neighbour's (the pixels an edge crosses)."""
    h, w = shape
    xs = x0 + (np.arange(w) + 0.5) * step
    ys = y0 + (np.arange(h) + 0.5) * step
    out = paint(kind, p, *np.broadcast_arrays(xs[None, :], ys[:, None])).astype(np.float64)
    if samples <= 1:
        return out
    pad = np.pad(out, 1, mode="edge")
    edge = np.zeros((h, w), bool)
    for dv in (-1, 0, 1):
        for du in (-1, 0, 1):
            edge |= pad[1 + dv:1 + dv + h, 1 + du:1 + du + w] != out
    v, u = np.nonzero(edge)
    offs = (np.arange(samples) + 0.5) / samples - 0.5
    ou, ov = (a.ravel() for a in np.meshgrid(offs, offs))
    sx = (xs[u][:, None] + ou[None] * step).ravel()
    sy = (ys[v][:, None] + ov[None] * step).ravel()
    out[v, u] = paint(kind, p, sx, sy).reshape(len(u), -1).mean(axis=1)
    return out


def clean_radius(kind: str, p: Dict[str, Any]) -> float:
    """How far (metres, along the board's axes) the X-junction around a corner stays free of other edges:
    half a square (chessboard), the white rim between a square's corner and its marker (ChArUco), the
    smaller of a tag's two-bit border and the gap (AprilGrid)."""
    if kind == "chessboard":
        return 0.5 * min(p["square"], p["square_y"])
    if kind == "charuco":
        return 0.5 * (p["square"] - p["marker"])
    return min(0.2 * p["tag_size"], p["tag_spacing"] * p["tag_size"])


def unit(kind: str, p: Dict[str, Any]) -> float:
    """The board's length unit for ``pixels_per_square`` and margins: the square (x) or the tag size."""
    return float(p["tag_size"] if kind == "aprilgrid" else p["square"])


def check_positive(name: str, value: Any) -> float:
    """A finite positive length (metres) or a ValueError / TypeError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a positive number (metres), got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite positive number (metres), got {value!r}")
    return v


def check_count(name: str, value: Any, least: int) -> int:
    """An integer of at least ``least`` or an error naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer, got {value!r}")
    if value < least or value > 10000:
        raise ValueError(f"{name} must be an integer in [{least}, 10000], got {value}")
    return int(value)
