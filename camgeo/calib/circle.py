"""The image circle of a circular fisheye: centre and radius from the dark border around it.

A circular (or cropped-circle) fisheye records its scene inside a disc; outside it the sensor is dark.
:func:`detect_image_circle` finds that disc from one image:

1. **Levels.**  The image is turned to grey (mean over channels; NaN counts as dark).  The dark level
   and its noise come from the darkest pixels along the frame, where the border shows even when the
   circle is clipped (median and MAD of the ring pixels within 10 % of the intensity range above the
   ring's 1st percentile); the threshold between "dark border" and "scene" is the dark level plus
   ``max(6 sigma, 10 % of the range up to the image's 99.5th percentile)`` -- relative to the image's
   own statistics, so exposure, bit depth and sensor noise do not matter.
2. **Boundary points along rays.**  Rays are cast from a point inside the disc (first the centroid
   of the scene pixels, then -- unless it lies within a pixel of it -- the fitted centre) and
   sampled every half pixel (bilinear).  Walking in
   from the frame, each dark-to-scene transition backed by a solid run of scene samples is a
   candidate (the three outermost per ray); its sub-pixel position is where the profile crosses
   halfway between the dark level and the local scene level just inside.  A ray whose end at the
   frame is already scene sees no border there: the circle is clipped by the frame on that ray.
3. **Robust fit.**  RANSAC over 3-point circles (support counted in rays, so several candidates of
   one ray count once) rejects text overlays in the border, dark objects inside and vignetting
   artefacts; then an algebraic fit of the inliers and a geometric Gauss-Newton refinement with
   Huber weights.
4. **Checks.**  The result must be supported on enough of the circle's visible arc, and the image
   outside it must be dark (at most 10 % scene pixels: overlays are allowed, a photo is not).
   Otherwise :class:`camgeo.EstimationError` says what was missing.

Pixels follow camgeo's convention (``docs/conventions.md``): the centre of the top-left pixel is
``(0, 0)``.  NumPy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Optional, Tuple

import numpy as np

from ._robust import huber_weights
from .errors import EstimationError
from .lines import _bilinear

if TYPE_CHECKING:
    from ..cameras.base import CameraModel

__all__ = ["ImageCircle", "detect_image_circle"]

_STEP = 0.5  # ray sampling step, pixels
_RUN = 4  # scene samples (2 px) that must follow a transition inward
_CANDIDATES = 3  # outermost transitions kept per ray
_MAX_OUTSIDE_SCENE = 0.10  # largest fraction of scene pixels allowed outside the circle
_MIN_CONFIDENCE = 0.5  # smallest supported fraction of the visible arc
_MIN_SPAN = math.radians(60.0)  # smallest angle spanned by the supported rays (the largest gap excluded)
_MIN_RAYS = 16  # fewest supported rays


@dataclass(frozen=True)
class ImageCircle:
    """The disc a circular fisheye's scene occupies in its image.

    Attributes:
        centre: ``(cx, cy)`` in pixels, camgeo's convention (top-left pixel centre at ``(0, 0)``).
        radius: radius in pixels.
        confidence: fraction in ``[0, 1]`` of the circle's visible arc (the part inside the frame)
            on which a border point agrees with the fit (within 0.5 % of the radius, 1 to 3 px).
        rms: root mean square distance (pixels) of the inlier border points to the circle.
        n_points: number of inlier border points.
        image_size: ``(width, height)`` of the image it was found in.
        clipped: True when part of the circle lies outside the frame (a "full-frame" or cropped-circle
            fisheye); centre and radius then rest on the visible arc alone.
    """

    centre: Tuple[float, float]
    radius: float
    confidence: float
    rms: float
    n_points: int
    image_size: Tuple[int, int]
    clipped: bool

    def mask(self, shape: Optional[Tuple[int, ...]] = None, margin: float = 0.0) -> np.ndarray:
        """Boolean ``(H, W)`` mask of the pixel centres inside the circle shrunk by ``margin`` pixels.

        Args:
            shape: ``(H, W)`` or an image shape ``(H, W, C)``; default: the image it was found in.
            margin: pixels taken off the radius (negative grows it).
        """
        if shape is None:
            h, w = self.image_size[1], self.image_size[0]
        else:
            if len(shape) < 2:
                raise ValueError(f"shape must be (H, W) or (H, W, C), got {shape!r}")
            h, w = int(shape[0]), int(shape[1])
        r = max(self.radius - float(margin), 0.0)
        return _disc(h, w, self.centre, r)

    def camera(self, fov_deg: float = 180.0, model: str = "kannala_brandt") -> CameraModel:
        """A starting camera from the circle and a nominal field of view (degrees, full angle).

        The circle's radius is taken to be the image of the incidence ``fov_deg / 2``.  For
        ``"kannala_brandt"`` this is the equidistant lens ``f = radius / (fov / 2)`` (radians),
        ``k1..k4 = 0``, principal point at the centre.  Any other model is fitted to that
        equidistant lens up to ``fov / 2`` (:func:`camgeo.fit` with the principal point held at the
        centre and no tangential terms; needs SciPy).  The image size is the one the circle was
        found in.
        """
        fov = float(fov_deg)
        if not (math.isfinite(fov) and 0.0 < fov <= 360.0):
            raise ValueError(f"fov_deg must be in (0, 360] degrees, got {fov_deg!r}")
        from ..cameras.kannala_brandt import KannalaBrandt

        f = self.radius / math.radians(0.5 * fov)
        w, h = self.image_size
        kb = KannalaBrandt(width=w, height=h, fx=f, fy=f, cx=self.centre[0], cy=self.centre[1])
        if model == "kannala_brandt":
            return kb
        from ..cameras.base import model_class
        from .fitting import fit

        free = [n for n in model_class(model).param_names if n not in ("cx", "cy", "p1", "p2")]
        fixed = {"cx": self.centre[0], "cy": self.centre[1]}
        return fit(kb, model, max_angle=math.radians(0.5 * fov), samples=32, free=free, fixed=fixed).camera


def detect_image_circle(
    image: Any, *, threshold: Optional[float] = None, n_rays: int = 720, seed: int = 0
) -> ImageCircle:
    """Centre and radius of a circular fisheye's image from the dark border around it.

    See the module docstring for the method.  Works on circles wholly inside the frame and on
    circles clipped by it, as long as enough of the border is visible (support on 16 rays or more,
    spanning 60 degrees or more of directions from the centre).

    Args:
        image: ``(H, W)`` or ``(H, W, C)`` array (any integer or float dtype; NaN counts as dark).
        threshold: intensity (in the image's units) separating the dark border from the scene;
            default: from the image's statistics.
        n_rays: rays cast from the centre (at least 64).
        seed: seed of the RANSAC sampling (the result is deterministic for a seed).

    Returns:
        :class:`ImageCircle`.

    Raises:
        camgeo.EstimationError: the image has no dark border around a disc (no dark pixels, a dark
            region that is not bounded by a circle, or too little of the circle visible).
        TypeError, ValueError: ``image`` is not an image array, or a parameter is out of range.

    Example:
        >>> import numpy as np, camgeo
        >>> v, u = np.mgrid[0:240, 0:320]
        >>> img = (((u - 160.0) ** 2 + (v - 118.0) ** 2) < 100.0 ** 2) * 200.0
        >>> c = camgeo.detect_image_circle(img)
        >>> [round(x) for x in c.centre], round(c.radius)
        ([160, 118], 100)
    """
    gray = _gray(image)
    if isinstance(n_rays, bool) or not isinstance(n_rays, (int, np.integer)) or n_rays < 64:
        raise ValueError(f"n_rays must be an integer >= 64, got {n_rays!r}")
    dark, thr = _levels(gray, threshold)
    fg = gray > thr
    if fg.mean() < 0.05:
        raise EstimationError(f"image holds almost no scene above the dark level (threshold {thr:.4g}): "
                              "no image circle to find")
    rng = np.random.default_rng(seed)
    v, u = np.nonzero(fg)
    origin = np.array([u.mean(), v.mean()])
    circle: Optional[np.ndarray] = None
    for _ in range(2):
        if circle is not None:
            if math.hypot(circle[0] - origin[0], circle[1] - origin[1]) < 1.0:
                break  # the rays came from the centre already (a second pass moved it by ~0.02 px)
            origin = _inner_origin(circle, gray.shape, origin)
        pts, ray_ids = _border_points(gray, origin, int(n_rays), dark, thr)
        circle = _robust_circle(pts, ray_ids, rng, origin, gray.shape, int(n_rays))
        if circle is None:
            break
    if circle is None:
        raise EstimationError("no circular dark border found: the image has no border of dark pixels "
                              "around its scene along enough rays (not a circular fisheye image?)")
    return _checked(circle, pts, ray_ids, gray, fg, thr, origin, int(n_rays))


def _gray(image: Any) -> np.ndarray:
    """The image as float64 ``(H, W)`` grey levels (channel mean), NaN and inf replaced by the minimum."""
    if hasattr(image, "detach") and hasattr(image, "cpu"):
        raise TypeError("image must be a NumPy array (H, W) or (H, W, C); convert a tensor with .cpu().numpy()")
    a = np.asarray(image)
    if a.dtype == bool:
        a = a.astype(np.float64)
    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise TypeError(f"image must be a numeric array, got dtype {a.dtype}")
    if a.ndim == 3:
        a = a.astype(np.float64).mean(axis=2)
    elif a.ndim != 2:
        raise ValueError(f"image must have shape (H, W) or (H, W, C), got {a.shape}")
    if min(a.shape) < 16:
        raise ValueError(f"image is too small to hold an image circle: {a.shape[1]}x{a.shape[0]} pixels")
    g = a.astype(np.float64)
    bad = ~np.isfinite(g)
    if bad.all():
        raise EstimationError("image has no finite pixels: no image circle to find")
    if bad.any():
        g = g.copy()
        g[bad] = g[~bad].min()
    return g


def _frame_ring(gray: np.ndarray, width: int = 3) -> np.ndarray:
    """The pixels within ``width`` of the frame (where a fisheye's dark border shows)."""
    return np.concatenate([gray[:width].ravel(), gray[-width:].ravel(),
                           gray[width:-width, :width].ravel(), gray[width:-width, -width:].ravel()])


def _levels(gray: np.ndarray, threshold: Optional[float]) -> Tuple[float, float]:
    """``(dark level, threshold)`` of the image (see the module docstring).

    The dark level and its noise come from the frame's ring of pixels, where the border of a
    circular fisheye lies even when the circle is clipped (then only near the corners).
    """
    hi = float(np.percentile(gray, 99.5))
    ring = _frame_ring(gray)
    lo = float(np.percentile(ring, 1.0))
    if not hi > lo:
        raise EstimationError("image has (almost) constant intensity: no dark border around a scene")
    cand = ring[ring <= lo + 0.1 * (hi - lo)]
    dark = float(np.median(cand))
    sigma = 1.4826 * float(np.median(np.abs(cand - dark)))
    if threshold is not None:
        t = float(threshold)
        if not math.isfinite(t):
            raise ValueError(f"threshold must be a finite intensity, got {threshold!r}")
        if not dark < t < hi:
            raise EstimationError(f"threshold {t:g} does not separate a dark border (level {dark:.4g}) "
                                  f"from the scene (99.5th percentile {hi:.4g})")
    else:
        t = dark + max(6.0 * sigma, 0.1 * (hi - dark))
    if float(np.mean(ring <= t)) < 0.01:
        raise EstimationError(f"no dark border: the pixels along the frame are brighter than the dark level "
                              f"(threshold {t:.4g}) almost everywhere; a circular fisheye image is dark there")
    return dark, t


def _ray_lengths(origin: np.ndarray, d: np.ndarray, shape: Tuple[int, ...]) -> np.ndarray:
    """Distance from ``origin`` along each unit direction ``d`` to the frame of pixel centres."""
    h, w = shape[:2]
    with np.errstate(divide="ignore", invalid="ignore"):
        tu = np.where(d[:, 0] > 0, (w - 1 - origin[0]) / d[:, 0], np.where(d[:, 0] < 0, -origin[0] / d[:, 0], np.inf))
        tv = np.where(d[:, 1] > 0, (h - 1 - origin[1]) / d[:, 1], np.where(d[:, 1] < 0, -origin[1] / d[:, 1], np.inf))
    return np.maximum(np.minimum(tu, tv), 0.0)


def _border_points(gray: np.ndarray, origin: np.ndarray, n_rays: int, dark: float,
                   thr: float) -> Tuple[np.ndarray, np.ndarray]:
    """Sub-pixel dark-to-scene transitions along rays from ``origin``: ``(points (M, 2), ray ids (M,))``."""
    phi = np.arange(n_rays) * (2.0 * math.pi / n_rays)
    d = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    length = _ray_lengths(origin, d, gray.shape)
    n_s = int(np.ceil(length.max() / _STEP)) + 1
    s = np.arange(n_s) * _STEP
    inside = s[None, :] <= length[:, None] + 1e-9
    vals = _bilinear(gray, origin[0] + d[:, :1] * s, origin[1] + d[:, 1:] * s)
    vals = np.where(inside, vals, dark)
    last = np.maximum(np.floor(length / _STEP + 1e-9).astype(np.intp), 0)
    fg = (vals > thr) & inside
    solid = fg.copy()
    for k in range(1, _RUN):
        solid[:, k:] &= fg[:, :-k]
    solid[:, : _RUN - 1] = False
    trans = solid[:, :-1] & ~fg[:, 1:]
    trans &= np.arange(n_s - 1)[None, :] < last[:, None]  # the dark side lies inside the frame
    trans &= ~fg[np.arange(n_rays), last][:, None]  # a ray that ends in scene at the frame sees no border
    ri, si = np.nonzero(trans)
    keep = _outermost(ri, si, _CANDIDATES)
    ri, si = ri[keep], si[keep]
    pos = _subpixel(vals, ri, si, dark, n_s)
    pts = origin[None, :] + d[ri] * (pos * _STEP)[:, None]
    return pts, ri


def _outermost(ri: np.ndarray, si: np.ndarray, k: int) -> np.ndarray:
    """Mask of the ``k`` largest ``si`` per ray ``ri`` (``np.nonzero`` order: sorted by ray, then index)."""
    if ri.size == 0:
        return np.zeros(0, dtype=bool)
    new_ray = np.r_[True, ri[1:] != ri[:-1]]
    group = np.cumsum(new_ray) - 1
    ends = np.r_[np.nonzero(new_ray)[0][1:], ri.size] - 1
    return (ends[group] - np.arange(ri.size)) < k


def _subpixel(vals: np.ndarray, ri: np.ndarray, si: np.ndarray, dark: float, n_s: int) -> np.ndarray:
    """Position (in samples) where each profile crosses halfway between ``dark`` and the scene inside."""
    lo = np.clip(si[:, None] + np.arange(-12, -3)[None, :], 0, n_s - 1)
    bright = np.median(vals[ri[:, None], lo], axis=1)
    level = 0.5 * (bright + dark)
    win = np.clip(si[:, None] + np.arange(-4, 6)[None, :], 0, n_s - 1)
    prof = vals[ri[:, None], win]
    above = prof >= level[:, None]
    cross = above[:, :-1] & ~above[:, 1:]
    # the outermost crossing in the window; fall back to the coarse transition
    idx = np.where(cross.any(axis=1), cross.shape[1] - 1 - np.argmax(cross[:, ::-1], axis=1), 4)
    rows = np.arange(ri.size)
    a, b = prof[rows, idx], prof[rows, idx + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(a > b, (a - level) / (a - b), 0.5)
    return win[rows, idx] + np.clip(frac, 0.0, 1.0)


def _disc(h: int, w: int, centre: Tuple[float, float], r: float) -> np.ndarray:
    """``(h, w)`` bool: the pixel centres within ``r`` of ``centre``."""
    du2 = (np.arange(w, dtype=np.float64) - centre[0]) ** 2
    dv2 = (np.arange(h, dtype=np.float64) - centre[1]) ** 2
    return np.asarray(dv2[:, None] + du2[None, :] <= r * r)


def _circles3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``(K, 3)`` circles ``(cx, cy, r)`` through point triples ``(K, 2)`` each; NaN rows where collinear."""
    (x1, y1), (x2, y2), (x3, y3) = a.T, b.T, c.T
    det = 2.0 * (x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2))
    ok = np.abs(det) >= 1e-9
    det = np.where(ok, det, 1.0)
    s1, s2, s3 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2, x3 * x3 + y3 * y3
    cx = (s1 * (y2 - y3) + s2 * (y3 - y1) + s3 * (y1 - y2)) / det
    cy = (s1 * (x3 - x2) + s2 * (x1 - x3) + s3 * (x2 - x1)) / det
    out = np.stack([cx, cy, np.hypot(x1 - cx, y1 - cy)], axis=-1)
    return np.where(ok[:, None], out, np.nan)


def _tolerance(r: Any) -> np.ndarray:
    """Inlier distance (pixels) from a circle of radius ``r`` (a number or an array): 0.5 % of it, within
    [1, 3] px."""
    return np.asarray(np.clip(0.005 * np.asarray(r, dtype=np.float64), 1.0, 3.0))


def _visible_rays(circle: Any, origin: np.ndarray, shape: Tuple[int, ...], n_rays: int) -> np.ndarray:
    """Which rays from ``origin`` (inside the circle) meet the circle inside the frame (1 px margin):
    ``(n_rays,)`` bool for one circle ``(cx, cy, r)``, ``(K, n_rays)`` for ``(K, 3)`` circles."""
    h, w = shape[:2]
    c = np.asarray(circle, dtype=np.float64)
    phi = np.arange(n_rays) * (2.0 * math.pi / n_rays)
    d = np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    oc = origin - c[..., :2]  # (..., 2)
    b = oc @ d.T  # (..., n_rays)
    q = np.einsum("...i,...i->...", oc, oc) - c[..., 2] ** 2
    t = -b + np.sqrt(np.maximum(b * b - q[..., None], 0.0))
    hu, hv = origin[0] + d[:, 0] * t, origin[1] + d[:, 1] * t
    return np.asarray((hu >= 1.0) & (hu <= w - 2.0) & (hv >= 1.0) & (hv <= h - 2.0))


def _robust_circle(pts: np.ndarray, ray_ids: np.ndarray, rng: np.random.Generator, origin: np.ndarray,
                   shape: Tuple[int, ...], n_rays: int, iterations: int = 400) -> Optional[np.ndarray]:
    """RANSAC then algebraic and geometric refinement: ``(cx, cy, r)``.

    A hypothesis scores ``n * n / n_visible``: ``n`` distinct rays agree with it, out of the
    ``n_visible`` rays on which its circle lies in the frame -- so a circle mostly outside the
    frame is not outvoted by an arc of scene edges that covers a small part of a larger circle.
    """
    if len(pts) < 8:
        return None
    max_r = 2.0 * math.hypot(shape[0], shape[1])  # a larger circle leaves no border in the frame
    idx = rng.integers(0, len(pts), size=(iterations, 3))
    idx = idx[(idx[:, 0] != idx[:, 1]) & (idx[:, 0] != idx[:, 2]) & (idx[:, 1] != idx[:, 2])]
    c = _circles3(pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]])
    with np.errstate(invalid="ignore"):
        ok = (c[:, 2] > 4.0) & (c[:, 2] < max_r) & (np.hypot(origin[0] - c[:, 0], origin[1] - c[:, 1]) < c[:, 2])
    c = c[ok]
    if len(c) == 0:
        return None
    res = np.abs(np.hypot(pts[None, :, 0] - c[:, :1], pts[None, :, 1] - c[:, 1:2]) - c[:, 2:])  # (K, M)
    order = np.argsort(ray_ids, kind="stable")
    first = np.flatnonzero(np.r_[True, np.diff(ray_ids[order]) != 0])
    hit = np.logical_or.reduceat((res < _tolerance(c[:, 2])[:, None])[:, order], first, axis=1)
    n = hit.sum(axis=1)  # distinct rays that agree with each hypothesis
    score = n * n / np.maximum(_visible_rays(c, origin, shape, n_rays).sum(axis=1), np.maximum(n, 1))
    k = int(np.argmax(score))
    if score[k] < 8:
        return None
    circle = c[k]
    for _ in range(3):
        res = np.abs(np.hypot(pts[:, 0] - circle[0], pts[:, 1] - circle[1]) - circle[2])
        inl = res < _tolerance(circle[2])
        if inl.sum() < 8:
            return None
        circle = _refine(pts[inl], _algebraic(pts[inl]))
    return circle


def _algebraic(p: np.ndarray) -> np.ndarray:
    """Least-squares circle ``x^2 + y^2 + D x + E y + F = 0`` (Kasa), on centred coordinates."""
    m = p.mean(axis=0)
    q = p - m
    a = np.c_[q, np.ones(len(q))]
    b = -(q ** 2).sum(axis=1)
    (dd, ee, ff), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = -0.5 * dd, -0.5 * ee
    return np.array([cx + m[0], cy + m[1], math.sqrt(max(cx * cx + cy * cy - ff, 0.0))])


def _refine(p: np.ndarray, c: np.ndarray, iterations: int = 10) -> np.ndarray:
    """Geometric circle fit: Gauss-Newton on ``|p - centre| - r`` with Huber weights (0.5 px)."""
    c = c.copy()
    for _ in range(iterations):
        dx, dy = p[:, 0] - c[0], p[:, 1] - c[1]
        dist = np.maximum(np.hypot(dx, dy), 1e-12)
        res = dist - c[2]
        w = huber_weights(res, 0.5)
        jac = np.stack([-dx / dist, -dy / dist, -np.ones_like(dist)], axis=-1)
        sw = np.sqrt(w)[:, None]
        step, *_ = np.linalg.lstsq(jac * sw, -res * sw[:, 0], rcond=None)
        c += step
        if np.abs(step).max() < 1e-6:
            break
    return c


def _inner_origin(circle: np.ndarray, shape: Tuple[int, ...], prev: np.ndarray) -> np.ndarray:
    """The fitted centre, pulled into the frame and inside the circle; ``prev`` when that fails."""
    h, w = shape[:2]
    o = np.array([min(max(circle[0], 0.0), w - 1.0), min(max(circle[1], 0.0), h - 1.0)])
    if math.hypot(o[0] - circle[0], o[1] - circle[1]) < 0.9 * circle[2]:
        return o
    return prev


def _angular_span(phi: np.ndarray) -> float:
    """The angle covered by directions ``phi`` (radians): a full turn less their largest circular gap."""
    if phi.size < 2:
        return 0.0
    a = np.sort(np.mod(phi, 2.0 * math.pi))
    gaps = np.diff(np.r_[a, a[0] + 2.0 * math.pi])
    return float(2.0 * math.pi - gaps.max())


def _checked(circle: np.ndarray, pts: np.ndarray, ray_ids: np.ndarray, gray: np.ndarray, fg: np.ndarray,
             thr: float, origin: np.ndarray, n_rays: int) -> ImageCircle:
    """The :class:`ImageCircle` of a fit, after the checks of support and of a dark outside."""
    cx, cy, r = (float(x) for x in circle)
    h, w = gray.shape
    phi = np.arange(n_rays) * (2.0 * math.pi / n_rays)
    visible = _visible_rays(circle, origin, gray.shape, n_rays)
    res = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r
    inl = np.abs(res) < _tolerance(r)
    supported = np.zeros(n_rays, dtype=bool)
    supported[ray_ids[inl]] = True
    n_vis = int(visible.sum())
    good = supported & visible
    conf = float(good.sum() / max(n_vis, 1))
    span = _angular_span(phi[good])
    if good.sum() < _MIN_RAYS or span < _MIN_SPAN or conf < _MIN_CONFIDENCE:
        raise EstimationError(
            f"no circular dark border found: the best circle (centre ({cx:.1f}, {cy:.1f}), radius {r:.1f} px) "
            f"is supported on {int(good.sum())} of {n_rays} rays spanning {math.degrees(span):.0f} degrees, "
            f"{100 * conf:.0f} % of its visible part (needs {_MIN_RAYS} rays, a span of "
            f"{math.degrees(_MIN_SPAN):.0f} degrees and {100 * _MIN_CONFIDENCE:.0f} %)")
    outside = ~_disc(h, w, (cx, cy), r + 2.0)
    frac = float(fg[outside].mean()) if outside.any() else 1.0
    if frac > _MAX_OUTSIDE_SCENE:
        raise EstimationError(
            f"no dark border around the image circle: {100 * frac:.0f} % of the pixels outside the best "
            f"circle (radius {r:.1f} px) are brighter than the dark level (threshold {thr:.4g}); "
            "a circular fisheye image is dark there")
    clipped = bool(cx - r < -0.5 or cy - r < -0.5 or cx + r > w - 0.5 or cy + r > h - 0.5)
    rms = float(np.sqrt(np.mean(res[inl] ** 2)))
    return ImageCircle((cx, cy), r, conf, rms, int(inl.sum()), (w, h), clipped)
