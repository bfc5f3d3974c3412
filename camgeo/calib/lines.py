"""Edges of an image linked into chains, lifted to the unit sphere, and cut into great circles.

A straight 3-D line seen by a central camera of **any** model is a great circle on the sphere of
rays: the rays to its points span the plane through the camera centre and the line, so they satisfy
``n . r = 0`` for that plane's unit normal ``n``.  This module takes an image to such circles:

1. :func:`edge_chains` -- Canny edges (OpenCV) with subpixel positions along the gradient, linked into
   ordered chains, cut where they turn sharply in the image, short chains dropped.  A chain is a
   ``(N, 2)`` float64 array of ``(u, v)`` pixel positions in camgeo's convention (the centre of the
   top-left pixel is ``(0, 0)``; ``u`` right, ``v`` down), consecutive points about one pixel apart.
2. :func:`lift_chains` -- every chain point unprojected with the camera's exact inverse; invalid
   points cut the chain.  A :class:`LiftedChain` keeps the pixels next to their unit rays, so a
   caller can re-unproject the same pixels through another camera (plumb-line self-calibration).
3. :func:`split_great_circles` / :func:`fit_great_circle` / :func:`fit_lines` -- a chain cut into
   pieces that each lie on one great circle (a spherical Douglas-Peucker split at the point farthest
   from the circle through the piece's ends), each piece fitted by least squares.

Angles are in radians; a circle's residual is the RMS of ``n . r`` over its rays, i.e. the RMS sine
of the rays' angular distance from the circle (radians, for small values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from .._extras import install_hint

__all__ = [
    "LiftedChain",
    "GreatCircle",
    "edge_chains",
    "lift_chains",
    "fit_great_circle",
    "split_great_circles",
    "fit_lines",
    "grey_image",
    "chains_of_grey",
]


@dataclass(frozen=True)
class LiftedChain:
    """One edge chain on the sphere.

    Attributes:
        pixels: ``(N, 2)`` float64 ``(u, v)`` pixel positions (camgeo pixel convention), in chain order.
        rays: ``(N, 3)`` float64 unit rays, ``rays[i]`` the camera's unprojection of ``pixels[i]``.
        chain: index of the input chain (of :func:`edge_chains`' list) these points came from.
    """

    pixels: np.ndarray
    rays: np.ndarray
    chain: int


@dataclass(frozen=True)
class GreatCircle:
    """A piece of a chain that lies on one great circle: the image of a straight 3-D line.

    Attributes:
        normal: ``(3,)`` unit normal ``n`` of the circle's plane, camera frame; ``n . r = 0`` on the
            circle.  Oriented so that the rays run counter-clockwise about ``n`` (``n`` is along
            ``rays[0] x rays[-1]``).
        residual: RMS of ``n . r`` over the piece's rays (about the RMS angular distance, radians).
        span: angle between the piece's end rays, radians (its arc length on the sphere).
        pixels: ``(N, 2)`` float64 pixel positions of the piece.
        rays: ``(N, 3)`` float64 unit rays of the piece.
        chain: index of the :func:`edge_chains` chain the piece came from.
        pixel_angle: the angle one pixel spans along the piece (its arc over its pixel length), radians.
    """

    normal: np.ndarray
    residual: float
    span: float
    pixels: np.ndarray
    rays: np.ndarray
    chain: int
    pixel_angle: float = 0.0


# ------------------------------------------------------------------ image and edges
def _cv2() -> Any:
    """OpenCV, imported on first use (camgeo imports with NumPy alone)."""
    try:
        import cv2
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"edge detection needs OpenCV: {install_hint('cv2')}", name="cv2") from exc
    return cv2


def grey_image(image: Any, name: str = "image") -> Tuple[np.ndarray, np.ndarray]:
    """``image`` as float64 grey levels on a 0..255 scale and its finite-pixel mask.

    Args:
        image: ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or ``(H, W, 4)`` array (HWC), integer or float.
            8-bit values are used as they are; other integer types are scaled to 0..255 by their
            range; float images are scaled by their finite range when it exceeds 0..255 or by 255
            when it lies within 0..1.  NaN / inf pixels are marked invalid.
        name: the argument's name in error messages.

    Returns:
        ``(grey (H, W) float64, finite (H, W) bool)``; invalid pixels of ``grey`` hold 0.

    Raises:
        TypeError: not a numeric array.  ValueError: a shape other than those above.
    """
    a = np.asarray(image)
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise TypeError(f"{name} must be a numeric image array, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[2] in (1, 3, 4):
        a = a[..., :3].astype(np.float64)
        a = a[..., 0] if a.shape[2] == 1 else a @ np.array([0.299, 0.587, 0.114])
    elif a.ndim == 2:
        a = a.astype(np.float64)
    else:
        raise ValueError(f"{name} must have shape (H, W) or (H, W, C) with C in 1, 3, 4, got {a.shape}")
    dtype = np.asarray(image).dtype
    finite = np.isfinite(a)
    if np.issubdtype(dtype, np.integer) and dtype != np.uint8:
        info = np.iinfo(dtype)
        a = (a - info.min) * (255.0 / (info.max - info.min))
    elif np.issubdtype(dtype, np.floating) and finite.any():
        lo, hi = float(a[finite].min()), float(a[finite].max())
        if lo >= 0.0 and hi <= 1.0:
            a = a * 255.0
        elif lo < 0.0 or hi > 255.0:
            a = (a - lo) * (255.0 / max(hi - lo, 1e-300))
    return np.where(finite, a, 0.0), finite


def _contour_runs(edges: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Ordered edge pixels: ``(points (M, 2) int, run id (M,))``, every edge pixel once, runs 8-connected."""
    cv2 = _cv2()
    contours, _ = cv2.findContours(edges, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.int64)
    cid = np.repeat(np.arange(len(contours)), [len(c) for c in contours])
    lin = pts[:, 1] * edges.shape[1] + pts[:, 0]
    _, first = np.unique(lin, return_index=True)
    keep = np.zeros(len(pts), bool)
    keep[first] = True
    pts, cid = pts[keep], cid[keep]
    step = np.abs(np.diff(pts, axis=0)).max(axis=1) if len(pts) > 1 else np.zeros(0, np.int64)
    new_run = np.concatenate([[True], (step > 1) | (np.diff(cid) != 0)])
    return pts, np.cumsum(new_run) - 1


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of a 2-D array at ``(x, y)`` (column, row; pixel centres at integers), the
    positions clamped to the array (a position on the last row or column gives that row or column)."""
    H, W = img.shape
    x = np.clip(x, 0.0, W - 1.0)
    y = np.clip(y, 0.0, H - 1.0)
    x0 = np.minimum(x.astype(np.intp), W - 2)  # (x >= 0: truncation is the floor)
    y0 = np.minimum(y.astype(np.intp), H - 2)
    fx, fy = x - x0, y - y0
    flat = img.ravel()
    i = y0 * W + x0
    g00, g01 = np.take(flat, i), np.take(flat, i + 1)
    g10, g11 = np.take(flat, i + W), np.take(flat, i + W + 1)
    top = g00 + fx * (g01 - g00)
    bot = g10 + fx * (g11 - g10)
    return np.asarray(top + fy * (bot - top))


def _subpixel(pts: np.ndarray, gx: np.ndarray, gy: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Move each edge pixel along its gradient to the peak of the gradient magnitude (parabola fit)."""
    x, y = pts[:, 0].astype(np.float64), pts[:, 1].astype(np.float64)
    g = np.stack([gx[pts[:, 1], pts[:, 0]], gy[pts[:, 1], pts[:, 0]]], axis=1)
    g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
    m0 = mag[pts[:, 1], pts[:, 0]]
    mm = _bilinear(mag, x - g[:, 0], y - g[:, 1])
    mp = _bilinear(mag, x + g[:, 0], y + g[:, 1])
    den = mm - 2 * m0 + mp
    off = np.where(den < -1e-9, 0.5 * (mm - mp) / np.where(den < -1e-9, den, -1.0), 0.0)
    off = np.clip(off, -0.5, 0.5)
    return np.stack([x + off * g[:, 0], y + off * g[:, 1]], axis=1)


def _turn_cuts(p: np.ndarray, run: np.ndarray, k: int, max_turn: float) -> Tuple[np.ndarray, np.ndarray]:
    """Where pieces start and which points stay: chains are cut at sharp turns (the angle between the
    directions over ``k`` points before and after a point exceeds ``max_turn``), and the points of the
    bend itself (turning by more than half of it) are dropped."""
    n = len(p)
    start = np.concatenate([[True], run[1:] != run[:-1]])
    if n <= 2 * k:
        return start, np.ones(n, bool)
    i = np.arange(k, n - k)
    same = (run[i - k] == run[i]) & (run[i + k] == run[i])
    d1, d2 = p[i] - p[i - k], p[i + k] - p[i]
    ang = np.abs(np.arctan2(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0], np.sum(d1 * d2, axis=1)))
    turn = np.zeros(n)
    turn[i] = np.where(same, ang, 0.0)
    left = np.concatenate([[0.0], turn[:-1]])
    right = np.concatenate([turn[1:], [0.0]])
    peak = (turn > max_turn) & (turn >= left) & (turn > right)  # cut at the sharpest point of each bend
    keep = turn <= max_turn / 2
    return np.asarray(start | peak), np.asarray(keep)


def edge_chains(image: Any, *, mask: Any = None, low: float = 20.0, high: float = 45.0, sigma: float = 1.0,
                min_length: int = 12, max_turn: float = math.radians(40.0), border: int = 3) -> List[np.ndarray]:
    """Edges of ``image`` linked into ordered chains of subpixel positions.

    Canny edges (L2 gradient, hysteresis thresholds ``low`` / ``high`` on a 0..255 grey scale after a
    Gaussian blur of ``sigma`` pixels) are traced into 8-connected chains (every edge pixel in one chain
    once; chains end at gaps and branch points), each point moved along its gradient to the subpixel peak
    of the gradient magnitude, and the chains cut where they turn by more than ``max_turn`` over about 8
    pixels (corners).  Chains shorter than ``min_length`` points are dropped.

    Args:
        image: ``(H, W)`` or ``(H, W, C)`` image (see :func:`grey_image`); NaN / inf pixels are invalid.
        mask: optional ``(H, W)`` bool array, ``True`` where the image holds the scene (e.g. inside a
            fisheye's image circle).  Edges within ``border`` pixels of an invalid (NaN or masked-out)
            pixel or of the image frame are dropped, so the border of the valid area is no edge.
        low: lower Canny hysteresis threshold (grey levels of a step, roughly).
        high: upper Canny threshold.
        sigma: Gaussian blur before the edge detector, pixels (0: none).
        min_length: fewest points a chain keeps.
        max_turn: turn (radians) over ~8 pixels at which a chain is cut.
        border: pixels dropped next to invalid pixels and the frame.

    Returns:
        A list of ``(N_i, 2)`` float64 arrays of ``(u, v)`` pixel positions (centre of the top-left pixel
        at ``(0, 0)``), each in chain order with neighbours about one pixel apart; longest first.

    Raises:
        TypeError / ValueError: an ``image`` or ``mask`` of the wrong type or shape, thresholds not
            ``0 <= low <= high``, a negative ``sigma``, ``min_length`` < 2.
    """
    grey, valid = grey_image(image)
    return chains_of_grey(grey, valid & _check_mask(mask, grey.shape), low=low, high=high, sigma=sigma,
                          min_length=min_length, max_turn=max_turn, border=border)


def chains_of_grey(grey: np.ndarray, valid: np.ndarray, *, low: float = 20.0, high: float = 45.0,
                   sigma: float = 1.0, min_length: int = 12, max_turn: float = math.radians(40.0),
                   border: int = 3) -> List[np.ndarray]:
    """:func:`edge_chains` of a float grey image on a 0..255 scale (``grey_image``'s output) and its
    bool ``valid`` mask, both ``(H, W)``; the arguments are those of :func:`edge_chains`."""
    points, starts = _chains_flat(grey, valid, low=low, high=high, sigma=sigma, min_length=min_length,
                                  max_turn=max_turn, border=border)
    return np.split(points, starts[1:]) if len(starts) else []


def _gather(starts: np.ndarray, lengths: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``(indices, new starts)``: the rows of the segments ``[starts, starts + lengths)``, one after another."""
    lengths = np.asarray(lengths, dtype=np.int64)
    new = np.cumsum(lengths) - lengths
    idx = np.arange(int(lengths.sum()), dtype=np.int64) + np.repeat(starts - new, lengths)
    return idx, new


def _chains_flat(grey: np.ndarray, valid: np.ndarray, *, low: float = 20.0, high: float = 45.0,
                 sigma: float = 1.0, min_length: int = 12, max_turn: float = math.radians(40.0),
                 border: int = 3) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`chains_of_grey` as one array: ``(points (N, 2), start of each chain (C,))``, longest first."""
    cv2 = _cv2()
    if not (0 <= low <= high) or not math.isfinite(high):
        raise ValueError(f"low and high must satisfy 0 <= low <= high, got low={low!r}, high={high!r}")
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a finite number >= 0, got {sigma!r}")
    if min_length < 2:
        raise ValueError(f"min_length must be >= 2, got {min_length!r}")
    none = (np.zeros((0, 2)), np.zeros(0, np.int64))
    if grey.shape[0] < 8 or grey.shape[1] < 8 or not valid.any():
        return none
    fill = float(np.median(grey[valid][:: max(1, int(valid.sum()) // 65536)]))  # (of at most ~2^17 pixels)
    g = np.where(valid, grey, fill).astype(np.float32)
    if sigma > 0:
        g = cv2.GaussianBlur(g, (0, 0), sigma)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    edges = cv2.Canny(np.clip(np.rint(g), 0, 255).astype(np.uint8), low, high, L2gradient=True)
    inner = cv2.erode(valid.astype(np.uint8), np.ones((2 * border + 1,) * 2, np.uint8), borderValue=0)
    edges[inner == 0] = 0
    pts, run = _contour_runs(edges)
    if len(pts) == 0:
        return none
    mag = np.hypot(gx, gy).astype(np.float64)
    p = _subpixel(pts, gx, gy, mag)
    cuts, keep = _turn_cuts(p, run, 4, max_turn)
    piece = np.cumsum(cuts | ~keep) - 1  # a dropped point also starts a new piece after it
    p, piece = p[keep], piece[keep]
    starts = np.flatnonzero(np.r_[True, np.diff(piece) != 0])
    lengths = np.diff(np.r_[starts, len(p)])
    long = np.flatnonzero(lengths >= min_length)
    order = long[np.argsort(-lengths[long], kind="stable")]  # longest first, ties in chain order
    idx, new = _gather(starts[order], lengths[order])
    return p[idx], new


def _check_mask(mask: Any, shape: Tuple[int, ...]) -> np.ndarray:
    if mask is None:
        return np.ones(shape, bool)
    m = np.asarray(mask)
    if m.shape != shape:
        raise ValueError(f"mask must have the image's shape {shape}, got {m.shape}")
    if m.dtype != bool:
        raise TypeError(f"mask must be a bool array, got dtype {m.dtype}")
    return m


# ------------------------------------------------------------------ the sphere
def lift_chains(chains: Sequence[Any], camera: Any, *, min_points: int = 8) -> List[LiftedChain]:
    """Unproject every chain point with ``camera`` (its exact inverse) to unit rays.

    Points whose ray is invalid for the model, or that lie outside the image rectangle, cut the chain
    there; pieces shorter than ``min_points`` are dropped.

    Args:
        chains: ``(N_i, 2)`` pixel arrays, e.g. from :func:`edge_chains`.
        camera: any unbatched camgeo camera (the chains' pixels are in its image).
        min_points: fewest points a lifted piece keeps.

    Returns:
        A list of :class:`LiftedChain` (``pixels (M, 2)``, ``rays (M, 3)`` unit float64, ``chain`` index).
    """
    if getattr(camera, "batch_shape", None) != ():
        raise TypeError("camera must be a single (unbatched) camgeo camera")
    arrays = [np.asarray(c, dtype=np.float64) for c in chains]
    for i, c in enumerate(arrays):
        if c.ndim != 2 or c.shape[1] != 2:
            raise ValueError(f"chains[{i}] must have shape (N, 2), got {c.shape}")
    if not arrays:
        return []
    starts = np.cumsum([0] + [len(c) for c in arrays[:-1]]).astype(np.int64)
    pix, rays, new, chain = _lift_flat(np.concatenate(arrays), starts, camera, min_points)
    bounds = np.r_[new, len(pix)]
    return [LiftedChain(pix[a:b], rays[a:b], int(i)) for a, b, i in zip(bounds[:-1], bounds[1:], chain)]


def _lift_flat(points: np.ndarray, starts: np.ndarray, camera: Any,
               min_points: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`lift_chains` of chains as one array (``points (N, 2)``, ``starts (C,)``): ``(pixels (M, 2),
    rays (M, 3), start of each piece (P,), its chain (P,))``."""
    if len(points) == 0:
        return np.zeros((0, 2)), np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64)
    rays, valid = camera.unproject(points)
    rays, valid = np.asarray(rays, dtype=np.float64), np.asarray(valid, dtype=bool)
    valid &= np.asarray(camera.contains(points), dtype=bool)
    chain = _segments(starts, len(points))
    runs = np.flatnonzero(np.r_[True, (chain[1:] != chain[:-1]) | (valid[1:] != valid[:-1])])
    lengths = np.diff(np.r_[runs, len(points)])
    good = valid[runs] & (lengths >= min_points)
    idx, new = _gather(runs[good], lengths[good])
    return points[idx], rays[idx], new, chain[runs[good]]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vectors along the last axis (``np.cross`` costs far more on small arrays)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _fit(r: np.ndarray, w: Optional[np.ndarray] = None) -> Tuple[np.ndarray, float]:
    M = (r.T @ r) if w is None else (r * w[:, None]).T @ r
    _, vecs = np.linalg.eigh(M)
    n = vecs[:, 0]
    if np.dot(n, _cross(r[0], r[-1])) < 0:
        n = -n
    d2 = (r @ n) ** 2
    res = float(np.sqrt(d2.mean() if w is None else np.sum(w * d2) / w.sum()))
    return n, res


def fit_great_circle(rays: Any, weights: Any = None) -> Tuple[np.ndarray, float]:
    """Least-squares great circle through unit rays: the normal minimising ``sum w (n . r)^2``.

    Args:
        rays: ``(N, 3)`` unit rays, ``N >= 2``.
        weights: optional ``(N,)`` non-negative weights.

    Returns:
        ``(normal (3,), residual)``: the unit normal (the eigenvector of the smallest eigenvalue of
        ``sum w r r^T``, oriented along ``rays[0] x rays[-1]``) and the weighted RMS of ``n . r``.
    """
    r = np.asarray(rays, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != 3 or len(r) < 2:
        raise ValueError(f"rays must have shape (N, 3) with N >= 2, got {r.shape}")
    if weights is None:
        return _fit(r)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (len(r),) or np.any(~np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be N finite non-negative numbers, not all zero")
    return _fit(r, w)


def _chord_normal(r: np.ndarray) -> np.ndarray:
    c = _cross(r[0], r[-1])
    s = float(np.sqrt(c @ c))
    if s > 1e-9 and float(r[0] @ r[-1]) > -0.5:  # ends less than 120 degrees apart: the circle through them
        return np.asarray(c / s)
    return _fit(r)[0]


def split_great_circles(rays: Any, tol: float, *, min_points: int = 8) -> List[Tuple[int, int]]:
    """Cut an ordered chain of unit rays into pieces that each lie on one great circle.

    A spherical Douglas-Peucker split: a piece whose farthest ray lies more than ``tol`` from the great
    circle through the piece's end rays is cut at that ray, recursively.  Pieces with fewer than
    ``min_points`` rays are dropped.

    Args:
        rays: ``(N, 3)`` unit rays in chain order.
        tol: largest distance from the circle, as ``|n . r|`` (radians for small values).
        min_points: fewest rays a piece keeps.

    Returns:
        ``(start, stop)`` index pairs (``rays[start:stop]``), in chain order.
    """
    r = np.asarray(rays, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != 3:
        raise ValueError(f"rays must have shape (N, 3), got {r.shape}")
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a finite number > 0, got {tol!r}")
    out: List[Tuple[int, int]] = []
    stack = [(0, len(r))]
    while stack:
        a, b = stack.pop()
        if b - a < max(min_points, 2):
            continue
        n = _chord_normal(r[a:b])
        dev = np.abs(r[a:b] @ n)
        k = int(np.argmax(dev))
        if dev[k] <= tol:
            out.append((a, b))
        else:
            k = min(max(k, 1), b - a - 2)
            stack += [(a + k, b), (a, a + k + 1)]
    return sorted(out)


def _segments(starts: np.ndarray, total: int) -> np.ndarray:
    """Segment id of every row of a concatenation whose segments start at ``starts``."""
    seg = np.zeros(total, np.int64)
    seg[starts[1:]] = 1
    return np.cumsum(seg)


def _batched_fit(r: np.ndarray, starts: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares circles of the segments of ``r`` starting at ``starts``: normals ``(S, 3)`` (oriented
    along first x last ray), RMS and largest ``|n . r|``."""
    stops = np.append(starts[1:], len(r))
    M = np.add.reduceat((r[:, :, None] * r[:, None, :]).reshape(-1, 9), starts, axis=0).reshape(-1, 3, 3)
    _, vecs = np.linalg.eigh(M)
    n = vecs[:, :, 0]
    flip = np.einsum("sc,sc->s", n, _cross(r[starts], r[stops - 1])) < 0
    n = np.where(flip[:, None], -n, n)
    d = np.abs(np.einsum("nc,nc->n", r, n[_segments(starts, len(r))]))
    counts = stops - starts
    rms = np.sqrt(np.add.reduceat(d * d, starts) / counts)
    return n, rms, np.maximum.reduceat(d, starts)


def _pixel_angles(r: np.ndarray, p: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per segment: the arc length of its rays over the length of its pixel path (radians per pixel)."""
    dr = np.linalg.norm(np.diff(r, axis=0), axis=1)
    dp = np.linalg.norm(np.diff(p, axis=0), axis=1)
    inside = np.ones(len(r) - 1, bool)
    inside[starts[1:] - 1] = False  # steps across a segment boundary
    seg = _segments(starts, len(r))[:-1]
    n_seg = len(starts)
    arc = np.bincount(seg, weights=np.where(inside, dr, 0.0), minlength=n_seg)
    pix = np.bincount(seg, weights=np.where(inside, dp, 0.0), minlength=n_seg)
    return np.asarray(arc / np.maximum(pix, 1e-12))


def _pieces(r: np.ndarray, p: np.ndarray, starts: np.ndarray, chain: np.ndarray, tol_px: float, min_span: float,
            max_res: float) -> Tuple[List[GreatCircle], np.ndarray]:
    """Batched fit of whole pieces (rays ``r``, pixels ``p``, piece ``starts``): the circles that pass, and
    the pieces that need a split."""
    if len(starts) == 0:
        return [], np.zeros(0, np.int64)
    n, rms, worst = _batched_fit(r, starts)
    scale = _pixel_angles(r, p, starts)
    stops = np.append(starts[1:], len(r))
    span = np.arccos(np.clip(np.einsum("sc,sc->s", r[starts], r[stops - 1]), -1.0, 1.0))
    usable = scale > 0
    split = usable & (worst > tol_px * scale)
    keep = np.flatnonzero(usable & ~split & (span >= min_span) & (rms <= max_res * scale))
    good = [GreatCircle(n[i], float(rms[i]), float(span[i]), p[starts[i]:stops[i]], r[starts[i]:stops[i]],
                        int(chain[i]), float(scale[i])) for i in keep]
    return good, np.flatnonzero(split)


def fit_lines(lifted: Sequence[LiftedChain], *, tol_px: float = 1.0, min_points: int = 12,
              min_span: float = math.radians(2.0), max_residual_px: Optional[float] = None) -> List[GreatCircle]:
    """The straight-line pieces of lifted chains, each with its least-squares great circle.

    A chain whose least-squares circle holds all its rays within ``tol_px`` pixels is one line; any other
    is cut by :func:`split_great_circles` with that tolerance, converted to an angle by the chain's own
    pixel scale (its arc length on the sphere over its length in pixels), so the same setting works at a
    fisheye's centre and at its rim.

    Args:
        lifted: :class:`LiftedChain` list from :func:`lift_chains`.
        tol_px: split tolerance, pixels.
        min_points: fewest rays a piece keeps.
        min_span: shortest arc (radians) a piece keeps.
        max_residual_px: pieces whose RMS residual exceeds this (pixels) are dropped; default
            ``tol_px / 2``.

    Returns:
        A list of :class:`GreatCircle`, longest arc first.
    """
    if not (math.isfinite(tol_px) and tol_px > 0):
        raise ValueError(f"tol_px must be a finite number > 0, got {tol_px!r}")
    max_res = tol_px / 2 if max_residual_px is None else max_residual_px
    if not lifted:
        return []
    starts = np.cumsum([0] + [len(c.rays) for c in lifted[:-1]]).astype(np.int64)
    return _fit_flat(np.concatenate([c.pixels for c in lifted]), np.concatenate([c.rays for c in lifted]), starts,
                     np.array([c.chain for c in lifted]), tol_px, min_points, min_span, max_res)


def _fit_flat(pix: np.ndarray, rays: np.ndarray, starts: np.ndarray, chain: np.ndarray, tol_px: float,
              min_points: int, min_span: float, max_res: float) -> List[GreatCircle]:
    """:func:`fit_lines` of lifted pieces as one array (:func:`_lift_flat`'s output)."""
    lengths = np.diff(np.r_[starts, len(pix)])
    long = np.flatnonzero(lengths >= min_points)
    idx, starts = _gather(starts[long], lengths[long])
    pix, rays, chain = pix[idx], rays[idx], chain[long]
    out, split = _pieces(rays, pix, starts, chain, tol_px, min_span, max_res)
    stops = np.r_[starts[1:], len(pix)]
    sub_starts: List[int] = []
    sub_lengths: List[int] = []
    sub_chain: List[int] = []
    for i in split:
        a0, b0 = int(starts[i]), int(stops[i])
        scale = float(_pixel_angles(rays[a0:b0], pix[a0:b0], np.zeros(1, np.int64))[0])
        for a, b in split_great_circles(rays[a0:b0], tol_px * scale, min_points=min_points):
            sub_starts.append(a0 + a)
            sub_lengths.append(b - a)
            sub_chain.append(int(chain[i]))
    if sub_starts:
        idx, new = _gather(np.array(sub_starts, np.int64), np.array(sub_lengths, np.int64))
        more, _ = _pieces(rays[idx], pix[idx], new, np.array(sub_chain), math.inf, min_span, max_res)
        out += more
    out.sort(key=lambda c: c.span, reverse=True)
    return out
