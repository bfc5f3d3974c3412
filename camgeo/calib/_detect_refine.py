"""Sub-pixel corners: the tag corners of an AprilGrid from its tags' edges, and the refinement of every
board's corners in the photo (``Board.detect``).

Measured on renders (``docs/geometry/boards.md``): OpenCV's ``cornerSubPix`` on a sharp, box-filtered
X-junction locks to the pixel grid by up to 0.1 px (its gradients alias); a slight blur of the image it
works in (``SIGMA_PER_HALF`` times the window half-width) removes most of it.  Its window must stay
inside the clean X-junction around the corner (a marker or the next junction inside it pulls the corner
away), so it is sized from the board's ``clean_radius`` in pixels, measured from the neighbouring corners.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Tuple

import numpy as np

from . import _board_layout as lay

if TYPE_CHECKING:
    from .board import Board

__all__ = ["SIGMA_PER_HALF", "tag_edge_corners", "refine_corners", "pixels_per_metre"]

Corners = Tuple[np.ndarray, np.ndarray]

#: Gaussian blur (pixels) of the image ``cornerSubPix`` refines in, per pixel of window half-width.
SIGMA_PER_HALF = 0.25


def _edge_points(img: np.ndarray, a: np.ndarray, b: np.ndarray, k: int = 9) -> Tuple[np.ndarray, np.ndarray]:
    """Sub-pixel edge points along the segments ``a -> b`` (``(S, 2)`` each): ``k`` profiles across each
    segment between 15 and 85 % of its length, the strongest gradient of each (parabola peak).  Returns
    ``(points (S, k, 2), valid (S, k))``."""
    import cv2

    d = b - a
    length = np.linalg.norm(d, axis=1, keepdims=True)
    e = d / np.maximum(length, 1e-9)
    n = np.stack([-e[:, 1], e[:, 0]], axis=-1)
    reach = np.clip(0.12 * length[:, 0], 1.5, 6.0)
    steps = np.linspace(-1.0, 1.0, 33)  # in units of reach
    f = np.linspace(0.15, 0.85, k)
    base = a[:, None, :] + f[None, :, None] * d[:, None, :]  # (S, k, 2)
    off = reach[:, None, None] * steps[None, None, :]  # (S, 1, 33)
    pos = base[:, :, None, :] + off[..., None] * n[:, None, None, :]  # (S, k, 33, 2)
    flat = pos.reshape(-1, 33, 2).astype(np.float32)
    prof = cv2.remap(img, flat[..., 0], flat[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = prof.reshape(pos.shape[:3]).astype(np.float64)
    g = np.abs(np.diff(prof, axis=-1))  # (S, k, 32), between samples
    peak = np.argmax(g, axis=-1)
    j = np.clip(peak, 1, g.shape[-1] - 2)
    gm, g0, gp = (np.take_along_axis(g, (j + o)[..., None], -1)[..., 0] for o in (-1, 0, 1))
    den = gm - 2 * g0 + gp
    frac = np.where(den < 0, 0.5 * (gm - gp) / np.where(den < 0, den, -1.0), 0.0)
    s = (j + 0.5 + np.clip(frac, -0.5, 0.5)) * (steps[1] - steps[0]) + steps[0]  # in units of reach
    pts = base + (s * reach[:, None])[..., None] * n[:, None, :]
    contrast = prof.max(axis=-1) - prof.min(axis=-1)
    valid = (peak == j) & (contrast > 8.0)
    return pts, valid


def _fit_lines(pts: np.ndarray, valid: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total-least-squares lines ``(centroid (S, 2), direction (S, 2), ok (S,))`` through valid points."""
    w = valid.astype(np.float64)[..., None]
    cnt = w.sum(axis=1)
    c = (pts * w).sum(axis=1) / np.maximum(cnt, 1.0)
    q = (pts - c[:, None]) * w
    cov = np.einsum("ski,skj->sij", q, q)
    _, vec = np.linalg.eigh(cov)
    return c, vec[..., :, 1], cnt[:, 0] >= 4


def tag_edge_corners(gray: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Tag corners ``(n, 4, 2)`` re-measured as the intersections of lines fitted to the tags' outer edges.

    OpenCV's marker corners on an AprilGrid sit a pixel or two inside the tags (the corner squares touch
    the tags' corners and cut them off the thresholded contours); the tag's sides are clean edges, so
    their lines meet at the true corner (up to lens curvature over one tag, removed by the refinement).
    A corner whose lines cannot be fitted, or that lands more than a quarter of the tag away, is kept."""
    import cv2

    if len(quads) == 0:
        return quads
    img = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), sigmaX=0.8, sigmaY=0.8, borderType=cv2.BORDER_REPLICATE)
    a = quads.reshape(-1, 2)
    b = np.roll(quads, -1, axis=1).reshape(-1, 2)  # side k runs from corner k to corner k + 1
    c, d, ok = _fit_lines(*_edge_points(img, a, b))
    c, d, ok = c.reshape(-1, 4, 2), d.reshape(-1, 4, 2), ok.reshape(-1, 4)
    # corner k is where side k - 1 meets side k: c1 + s d1 = c2 + u d2
    c1, d1, ok1 = np.roll(c, 1, axis=1), np.roll(d, 1, axis=1), np.roll(ok, 1, axis=1)
    den = d1[..., 0] * d[..., 1] - d1[..., 1] * d[..., 0]
    rhs = c - c1
    s = (rhs[..., 0] * d[..., 1] - rhs[..., 1] * d[..., 0]) / np.where(np.abs(den) > 1e-6, den, 1.0)
    new = c1 + s[..., None] * d1
    side = np.linalg.norm(quads - np.roll(quads, -1, axis=1), axis=-1).mean(axis=1, keepdims=True)
    good = ok & ok1 & (np.abs(den) > 0.2) & (np.linalg.norm(new - quads, axis=-1) < 0.25 * side)
    return np.where(good[..., None], new, quads)


def _saddle_seeds(gray: np.ndarray, uv: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Each corner moved to the most saddle-like pixel (most negative Hessian determinant of the image
    blurred by one pixel) within ``reach`` pixels: the X-junction itself."""
    import cv2

    g = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), sigmaX=1.0, sigmaY=1.0, borderType=cv2.BORDER_REPLICATE)
    det = (cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3) * cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3)
           - cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3) ** 2)
    h, w = gray.shape
    out = uv.copy()
    for r in np.unique(reach):
        sel = np.flatnonzero(reach == r)
        u0 = np.round(uv[sel, 0]).astype(int)
        v0 = np.round(uv[sel, 1]).astype(int)
        ok = (u0 - r >= 0) & (v0 - r >= 0) & (u0 + r < w) & (v0 + r < h)
        sel, u0, v0 = sel[ok], u0[ok], v0[ok]
        du, dv = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
        vals = det[v0[:, None] + dv.ravel()[None], u0[:, None] + du.ravel()[None]]
        best = np.argmin(vals, axis=1)
        out[sel, 0] = u0 + du.ravel()[best]
        out[sel, 1] = v0 + dv.ravel()[best]
    return out


def pixels_per_metre(board: Board, ids: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Per corner, the smallest ratio of image to board distance over its detected neighbours one square
    (tag) away, up to 1.5 squares: pixels per metre in the most compressed direction nearby (1000 px/m
    without such a neighbour).  Neighbours across an AprilGrid's gap are left out: too close for a
    reliable ratio."""
    if len(ids) < 2:
        return np.full(len(ids), 1000.0)
    pts = board.points[ids, :2]
    dm = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    least = 0.99 * lay.unit(board.kind, board.params) * (0.5 if board.kind == "chessboard" else 1.0)
    near = (dm >= least) & (dm <= 1.52 * least)
    pix = np.linalg.norm(uv[:, None] - uv[None], axis=-1)
    ratio = np.where(near, pix / np.where(near, dm, 1.0), np.inf).min(axis=1)
    return np.where(np.isfinite(ratio), ratio, 1000.0)  # type: ignore[no-any-return]


def refine_corners(board: Board, gray: np.ndarray, ids: np.ndarray, uv: np.ndarray) -> Corners:
    """Sub-pixel corners: a saddle-point seed near each corner, then ``cv2.cornerSubPix`` in the image
    blurred slightly, its window inside the clean X-junction (half-width 2 to 7 pixels).  Corners outside
    the image, that end more than half the clean radius (at least 1.5 px) from where they started, that
    two ids share, or where the image is not point-symmetric (:func:`symmetry`), are dropped."""
    import cv2

    h, w = gray.shape
    inside = (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    ids, uv = ids[inside], uv[inside]
    if len(ids) == 0:
        return ids, uv
    clean = pixels_per_metre(board, ids, uv) * lay.clean_radius(board.kind, board.params)
    seeds = _saddle_seeds(gray, uv, np.clip(np.floor(0.3 * clean), 1, 2).astype(int))
    half = np.clip(np.floor(0.9 * clean), 2, 7).astype(int)
    out = seeds.copy()
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.0005)
    f32 = gray.astype(np.float32)
    for hw in np.unique(half):
        sel = half == hw
        sigma = SIGMA_PER_HALF * float(hw)
        img = cv2.GaussianBlur(f32, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)
        pts = np.ascontiguousarray(seeds[sel], dtype=np.float32).reshape(-1, 1, 2)
        cv2.cornerSubPix(img, pts, (int(hw), int(hw)), (-1, -1), crit)
        out[sel] = pts.reshape(-1, 2)
    moved = np.linalg.norm(out - uv, axis=1)
    keep = (moved <= np.maximum(0.5 * clean, 1.5)) & np.isfinite(out).all(axis=1)
    keep &= (out[:, 0] >= 0) & (out[:, 0] <= w - 1) & (out[:, 1] >= 0) & (out[:, 1] <= h - 1)
    keep &= ~_collapsed(out, 0.3 * clean)
    keep[keep] &= symmetry(gray, out[keep], half[keep]) <= MAX_ASYMMETRY
    return ids[keep], out[keep]


#: Largest :func:`symmetry` score of a corner kept by the refinement.  Measured on renders through
#: pinhole and 190+ degree fisheye cameras (0-95 degrees off-axis, blur 0.5 px, noise 1): corners within
#: 0.3 px of the truth score at most 0.10 (median 0.02); corners off by 1-4 px score 0.24 to 0.76.
MAX_ASYMMETRY = 0.15


def symmetry(gray: np.ndarray, uv: np.ndarray, half: np.ndarray) -> np.ndarray:
    """How far the image around each corner is from point-symmetric (an X-junction is: ``I(c + d) = I(c - d)``):
    the mean of ``|I(c + d) - I(c - d)|`` over 8 directions at 0.5 and 0.9 window half-widths, over the
    contrast of those samples (image blurred by 0.7 px).  0 for an ideal junction, near 1 on an edge."""
    import cv2

    if len(uv) == 0:
        return np.zeros(0)
    g = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), sigmaX=0.7, sigmaY=0.7, borderType=cv2.BORDER_REPLICATE)
    ang = np.arange(8) * (np.pi / 8)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    r = np.array([0.5, 0.9])
    off = (half[:, None, None, None] * r[None, :, None, None] * d[None, None]).reshape(len(uv), -1, 2)
    pts = np.concatenate([uv[:, None] + off, uv[:, None] - off], axis=1).astype(np.float32)
    val = cv2.remap(g, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
    n = off.shape[1]
    contrast = val.max(axis=1) - val.min(axis=1)
    return np.abs(val[:, :n] - val[:, n:]).mean(axis=1) / np.maximum(contrast, 1.0)  # type: ignore[no-any-return]


def _collapsed(uv: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Corners closer than ``tol`` to another corner: two ids refined onto one junction."""
    if len(uv) < 2:
        return np.zeros(len(uv), bool)
    dist = np.linalg.norm(uv[:, None] - uv[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    return (dist < np.maximum(tol, 0.5)[:, None]).any(axis=1)  # type: ignore[no-any-return]
