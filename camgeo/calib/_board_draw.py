"""Printable images of the boards (``Board.draw``)."""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from . import _board_layout as lay

__all__ = ["draw", "raster_geometry"]

#: Largest side of a drawn board, pixels.
MAX_SIDE = 1 << 15


def _pixels_per_square(kind: str, p: Dict[str, Any], pps: Optional[float], dpi: Optional[float]) -> float:
    if pps is not None and dpi is not None:
        raise ValueError("give pixels_per_square or dpi, not both")
    if dpi is not None:
        v = lay.check_positive("dpi", dpi)
        return v * lay.unit(kind, p) / 0.0254
    return lay.check_positive("pixels_per_square", 100.0 if pps is None else pps)


def raster_geometry(kind: str, p: Dict[str, Any], pps: float, margin: float) -> Tuple[float, float, float, int, int, int]:
    """``(x0, y0, step, m, width, height)``: pixel ``(v, u)`` of the drawing covers
    ``[x0 + u step, x0 + (u + 1) step) x [y0 + v step, ...)`` metres; ``m`` the margin in pixels."""
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not math.isfinite(margin) or margin < 0:
        raise ValueError(f"margin must be a non-negative number of squares, got {margin!r}")
    step = lay.unit(kind, p) / pps
    m = int(round(margin * pps))
    xmin, ymin, xmax, ymax = lay.extent(kind, p)
    w = int(round((xmax - xmin) / step)) + 2 * m
    h = int(round((ymax - ymin) / step)) + 2 * m
    if max(w, h) > MAX_SIDE or min(w, h) < 1:
        raise ValueError(f"a drawing of {w}x{h} pixels is outside [1, {MAX_SIDE}]; choose another "
                         f"pixels_per_square (got {pps:g})")
    return xmin - m * step, ymin - m * step, step, m, w, h


def _charuco_image(p: Dict[str, Any], pps: float, margin: float) -> np.ndarray:
    import cv2

    _, _, _, m, w, h = raster_geometry("charuco", p, pps, margin)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, p["dictionary"]))
    board = cv2.aruco.CharucoBoard((p["cols"], p["rows"]), p["square"], p["marker"], d)
    board.setLegacyPattern(p["legacy"])
    return np.asarray(board.generateImage((w, h), marginSize=m, borderBits=1), dtype=np.uint8)


def draw(kind: str, p: Dict[str, Any], pps: Optional[float], dpi: Optional[float], margin: float) -> np.ndarray:
    """The board image, ``(H, W)`` uint8 (see ``Board.draw``)."""
    ppsf = _pixels_per_square(kind, p, pps, dpi)
    if kind == "charuco":
        return _charuco_image(p, ppsf, margin)
    x0, y0, step, _, w, h = raster_geometry(kind, p, ppsf, margin)
    value = lay.supersampled(kind, p, x0, y0, step, (h, w), 4)
    return np.clip(np.round(value * 255.0), 0, 255).astype(np.uint8)
