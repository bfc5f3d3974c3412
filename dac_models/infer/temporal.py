"""Temporal consistency of metric scale along a sequence, and the flicker measures that check it.

A single-image metric-depth network estimates each frame's scale on its own, so depth along a
video "breathes": measured on the shipped model and the renderer's rooms (``benchmarks/bench_flicker.py``)
the log scale error ``log(median predicted / true)`` has a standard deviation of 2-16 % over a
sequence, but only 1-2 % from one frame to the next: it wanders *slowly*, following what the camera sees.  A filter of any per-frame statistic (the median
log depth, a quantile band) cannot remove that part: a moving camera changes the true median depth
just as slowly, and no statistic of one frame tells the two apart.

:class:`ScaleStabilizer` therefore measures scale *geometrically*.  Corners of the previous frame
are tracked into this one (Shi-Tomasi corners, pyramidal Lucas-Kanade flow, forward-backward error
below one pixel).  The camera motion comes from PnP (RANSAC, then refined) on the previous *output*'s
3-D points (``ray * range``) and the rays they are seen along now: only the previous depth enters,
so the motion is in the previous output's units and the new frame's scale error cannot leak into
it.  Every previous pixel is moved with that motion and projected into this camera (the nearest
surface kept), and the median of ``log(new range / moved range)`` over the tens of thousands of
pixels seen in both is the **step** ``g``: the scale of the new raw prediction relative to the
previous output, whatever the camera did (translation, rotation, walking towards a wall).  Where
PnP fails, the step is the median over point pairs of ``log(|P_i - P_j| / |Q_i - Q_j|)`` (a rigid
motion keeps the distance between two scene points; short pairs are left out).  On exact depth
the step is within 0.002 of the truth (renderer sequences); on the network's depth its error is
0.006-0.02 per frame, because the network's error is not one factor per frame: the same surface is
predicted a little differently as it crosses the image, and these differences add up along a chain.

The running estimate is a recursive mean of the raw scale, expressed in the previous output's
frame: with ``x`` the log scale error of the output and ``a`` that of the raw frame,
``g = a - x_prev`` and ``x = x_prev + beta * g``, so the frame is multiplied by
``exp(-(1 - beta) * g)``.  ``beta = max(1 / n, adapt)`` (``n`` frames since the last reset): the first
frames average the model's own scale (no bias is added: the output's scale is the mean of the
network's), later frames follow a real, slow change of the model's scale with a time constant of
``1 / adapt`` frames, so the stabiliser never freezes.  Outliers are rejected: a step larger than
``max_step`` (log units) is not taken (the last correction is held), two in a row are a cut.  A cut
-- most tracks lost although the previous frame had texture, or the repeated jump -- resets the
state (the new shot starts from its own scale).  A frame without enough texture to track holds the
last correction, which decays towards the raw scale at the rate ``adapt``.  Without images (arrays
only) the step is the median log ratio of the depths at the same pixels: right for a static camera
and a fair guess for slow motion.

Per frame, the factor applied and how it was found are a :class:`ScaleInfo` (``DepthPrediction.temporal``
and ``meta.json``'s ``"temporal"`` in :func:`~dac_models.infer.video.write_sequence`).

Measures (:func:`log_scale_ratios`, :func:`flicker`; without ground truth, for a static camera:
:func:`static_log_medians`, :func:`static_flicker`) are plain functions over stacks of depth maps.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, Iterable, Optional, Tuple

import numpy as np

__all__ = ["ScaleInfo", "ScaleStabilizer", "apply_scale", "log_scale_ratios", "flicker", "static_log_medians", "static_flicker"]

#: How a frame's scale was found (``ScaleInfo.source``).
SOURCES = ("first", "tracked", "pixels", "held", "outlier", "cut")


@dataclasses.dataclass(frozen=True)
class ScaleInfo:
    """The scale the stabiliser applied to one frame.

    Attributes:
        scale: the factor the frame's depth (range, z, ERP range) was multiplied by.
        source: ``"first"`` (the first frame after a reset: factor 1), ``"tracked"`` (from tracked
            3-D points), ``"pixels"`` (no image: depths at the same pixels), ``"held"`` (too little
            texture to track: the last correction, decaying), ``"outlier"`` (the step was
            implausibly large and not taken), ``"cut"`` (a shot change: the state was reset, factor 1).
        step: the measured log scale of the raw frame relative to the previous output (``None``
            when nothing was measured).
        points: tracked points (or pixels) the step was measured on.
    """

    scale: float
    source: str
    step: Optional[float] = None
    points: int = 0

    def to_dict(self) -> Dict[str, Any]:
        """The JSON form (``meta.json``)."""
        out: Dict[str, Any] = {"scale": float(self.scale), "source": self.source, "points": int(self.points)}
        if self.step is not None:
            out["step"] = float(self.step)
        return out


def _gray(image: Any) -> np.ndarray:
    """``(H, W)`` uint8 gray of an HWC / HW image (uint8, or float in [0, 1])."""
    a = np.asarray(image)
    if a.ndim == 3:
        a = a[..., :3].mean(axis=-1)
    if a.dtype != np.uint8:
        a = np.clip(np.asarray(a, np.float64) * (255.0 if a.max(initial=0) <= 1.0 else 1.0), 0, 255)
    return np.ascontiguousarray(a.astype(np.uint8))


def _check_number(value: Any, name: str, lo: float, hi: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
    return v


class ScaleStabilizer:
    """Keeps the metric scale of a sequence's depth maps stable (see the module notes).

    Args:
        adapt: the smallest weight of a new frame's own scale (``0 < adapt <= 1``); the output
            follows a lasting change of the network's scale within about ``1 / adapt`` frames.
        max_points: corners tracked per frame.
        min_points: fewer usable tracks than this -> the frame holds the last correction.
        max_step: largest plausible scale step between frames (log units; 0.3 is a factor 1.35).
        cut_fraction: a frame with texture whose tracks survive below this fraction is a cut.

    Call :meth:`update` once per frame, in order; :meth:`reset` starts a new shot.
    """

    def __init__(self, *, adapt: float = 0.2, max_points: int = 200, min_points: int = 12,
                 max_step: float = 0.3, cut_fraction: float = 0.2) -> None:
        self.adapt = _check_number(adapt, "adapt", 1e-6, 1.0)
        if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 4:
            raise ValueError(f"max_points must be an integer >= 4, got {max_points!r}")
        if isinstance(min_points, bool) or not isinstance(min_points, int) or not 3 <= min_points <= max_points:
            raise ValueError(f"min_points must be an integer in [3, max_points], got {min_points!r}")
        self.max_points, self.min_points = max_points, min_points
        self.max_step = _check_number(max_step, "max_step", 1e-3, 10.0)
        self.cut_fraction = _check_number(cut_fraction, "cut_fraction", 0.0, 1.0)
        self.reset()

    def reset(self) -> None:
        """Forget the sequence: the next frame keeps its own scale and starts a new running estimate."""
        self.frames = 0  # frames since the last reset
        self.correction = 0.0  # log factor applied to the last frame
        self.outliers = 0  # consecutive rejected steps
        self.camera: Any = None
        self._prev: Optional[Tuple[np.ndarray, np.ndarray, Any, Optional[np.ndarray]]] = None

    # ------------------------------------------------------------------ the step
    def _step_pixels(self, rng: np.ndarray, valid: np.ndarray) -> Tuple[Optional[float], int]:
        assert self._prev is not None
        prng, pvalid = self._prev[0], self._prev[1]
        both = valid & pvalid & (rng > 0) & (prng > 0)
        n = int(both.sum())
        if n < self.min_points:
            return None, n
        return float(np.median(np.log(rng[both]) - np.log(prng[both]))), n

    def _step_tracked(self, rng: np.ndarray, valid: np.ndarray, gray: np.ndarray,
                      rays: np.ndarray) -> Tuple[Optional[float], int, bool]:
        """``(step, points, cut)``: the scale of this raw frame relative to the previous output."""
        assert self._prev is not None
        prng, pvalid, prays, pgray = self._prev
        assert pgray is not None
        tracks = _track(pgray, gray, pvalid & (prng > 0), valid & (rng > 0), self.max_points)
        if tracks is None:
            return None, 0, False
        ia, ib, found = tracks
        n = len(ia)
        if n < max(self.min_points, self.cut_fraction * found):
            return None, n, n < self.cut_fraction * found
        q = np.asarray(prays[ia[:, 1], ia[:, 0]] * prng[ia[:, 1], ia[:, 0], None], np.float64)
        p = np.asarray(rays[ib[:, 1], ib[:, 0]] * rng[ib[:, 1], ib[:, 0], None], np.float64)
        step = _pair_log_ratio(p, q)
        if step is None or self.camera is None:
            return step, n, False
        dense = _dense_step(self.camera, prays, prng, pvalid, rng, valid, q,
                            np.asarray(rays[ib[:, 1], ib[:, 0]], np.float64))
        return (step if dense is None else dense), n, False

    # ------------------------------------------------------------------ update
    def update(self, rng: Any, valid: Any, image: Any = None, rays: Any = None, camera: Any = None) -> ScaleInfo:
        """The scale for the next frame; the caller multiplies the frame's depth by ``info.scale``.

        Args:
            rng: ``(H, W)`` range of the raw prediction (metres; the network's own scale).
            valid: ``(H, W)`` bool, the pixels with a depth.
            image: the frame (``(H, W, 3)`` or ``(H, W)``, uint8 or float in [0, 1]) for tracking;
                ``None``: the step comes from the depths at the same pixels (static camera).
            rays: ``(H, W, 3)`` unit rays of the camera (needed with ``image``).
            camera: the camgeo camera of the frame: with it, the tracked motion moves the previous
                output's every pixel into this view for a dense comparison (without: the pairs' median).

        Returns:
            :class:`ScaleInfo`.

        Raises:
            ValueError: shapes that do not match, or ``image`` without ``rays``.
        """
        r = np.asarray(rng, dtype=np.float32)
        v = np.asarray(valid, dtype=bool) & np.isfinite(r)
        if r.ndim != 2 or v.shape != r.shape:
            raise ValueError(f"range must be (H, W) with valid of the same shape, got {r.shape} and {v.shape}")
        gray = None if image is None else _gray(image)
        if gray is not None:
            if gray.shape != r.shape:
                raise ValueError(f"image must be {r.shape[::-1]} (W, H) like the range, got {gray.shape[::-1]}")
            if rays is None or np.shape(rays) != r.shape + (3,):
                raise ValueError(f"rays must be (H, W, 3) = {r.shape + (3,)} with an image, got "
                                 f"{None if rays is None else np.shape(rays)}")
        if not v.any():  # nothing to measure or to track from later: keep the state as it is
            return ScaleInfo(math.exp(self.correction), "held", None, 0)
        self.camera = camera
        info = self._decide(r, v, gray, rays)
        if info.source != "outlier":  # the next frame is measured against the last accepted one
            self._prev = (r * np.float32(info.scale), v, None if rays is None else np.asarray(rays), gray)
        return info

    def _decide(self, r: np.ndarray, v: np.ndarray, gray: Optional[np.ndarray], rays: Any) -> ScaleInfo:
        if self._prev is None or (gray is None) != (self._prev[3] is None):  # first, or the input kind changed
            return self._start("first")
        if gray is not None:
            step, n, cut = self._step_tracked(r, v, gray, rays)
        else:
            (step, n), cut = self._step_pixels(r, v), False
        if cut:
            return self._start("cut", n)
        if step is None:
            return self._hold("held", None, n)
        if abs(step) > self.max_step:
            self.outliers += 1
            if self.outliers >= 2:
                return self._start("cut", n, step)
            return self._hold("outlier", step, n)
        self.outliers = 0
        self.frames += 1
        beta = max(1.0 / self.frames, self.adapt)
        self.correction = -(1.0 - beta) * step
        return ScaleInfo(math.exp(self.correction), "tracked" if gray is not None else "pixels", step, n)

    def _start(self, source: str, n: int = 0, step: Optional[float] = None) -> ScaleInfo:
        self.reset()
        self.frames = 1
        return ScaleInfo(1.0, source, step, n)

    def _hold(self, source: str, step: Optional[float], n: int) -> ScaleInfo:
        """Keep the last correction (relative to the previous output: the raw scale is assumed
        unchanged), decaying towards the raw scale."""
        self.correction *= 1.0 - self.adapt
        self.frames += 1
        return ScaleInfo(math.exp(self.correction), source, step, n)


def _track(pgray: np.ndarray, gray: np.ndarray, pok: np.ndarray, ok: np.ndarray,
           max_points: int) -> Optional[Tuple[np.ndarray, np.ndarray, int]]:
    """Corners of the previous frame tracked into this one: ``(prev px, this px, corners found)``, both
    integer ``(N, 2)`` (u, v) on pixels with depth, forward-backward error below one pixel."""
    import cv2

    corners = cv2.goodFeaturesToTrack(pgray, max_points, 0.01, 5, mask=pok.astype(np.uint8), blockSize=5)
    if corners is None:
        return None
    p0 = corners.reshape(-1, 1, 2).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    p1, st1, _ = cv2.calcOpticalFlowPyrLK(pgray, gray, p0, None, winSize=(21, 21), maxLevel=3, criteria=crit)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(gray, pgray, p1, None, winSize=(21, 21), maxLevel=3, criteria=crit)
    h, w = gray.shape
    a, b = p0.reshape(-1, 2), p1.reshape(-1, 2)
    good = (st1.ravel() == 1) & (st2.ravel() == 1) & (np.linalg.norm(back.reshape(-1, 2) - a, axis=1) < 1.0)
    ia, ib = np.rint(a).astype(int), np.rint(b).astype(int)
    good &= (ib[:, 0] >= 0) & (ib[:, 0] < w) & (ib[:, 1] >= 0) & (ib[:, 1] < h)
    ib = np.clip(ib, 0, [w - 1, h - 1])
    good &= ok[ib[:, 1], ib[:, 0]]
    return ia[good], ib[good], len(a)


def _motion(q: np.ndarray, rays: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """``(R, t)`` of the camera's motion, ``x_this = R x_prev + t``, from the previous output's 3-D
    points ``q`` and the unit rays ``rays`` they are seen along now (PnP with RANSAC on the rays in
    front of the camera, refined on the inliers).  Only the previous frame's depth enters, so the
    motion is in the previous output's units and the new frame's scale error cannot leak into it."""
    import cv2

    front = rays[:, 2] > 0.2
    if front.sum() < 6:
        return None
    obj = np.ascontiguousarray(q[front], np.float64)
    img = np.ascontiguousarray(rays[front, :2] / rays[front, 2:3], np.float64)
    ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, np.eye(3), None, reprojectionError=0.01,
                                             iterationsCount=100, flags=cv2.SOLVEPNP_EPNP)
    if not ok or inl is None or len(inl) < 6:
        return None
    idx = np.asarray(inl, np.intp).ravel()
    ok, rvec, tvec = cv2.solvePnP(obj[idx], img[idx], np.eye(3), None, rvec, tvec, True, cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return None
    return cv2.Rodrigues(rvec)[0], np.asarray(tvec, np.float64).ravel()


def _dense_step(camera: Any, prays: np.ndarray, prng: np.ndarray, pvalid: np.ndarray, rng: np.ndarray,
                valid: np.ndarray, q: np.ndarray, rays: np.ndarray) -> Optional[float]:
    """The median log ratio of this frame's range to the previous output moved by the tracked motion.

    The motion comes from the previous output's tracked 3-D points ``q`` and the rays ``rays`` they
    are seen along now (:func:`_motion`); every previous pixel is moved with it, projected into this
    camera (nearest surface kept) and compared with the range there: tens of thousands of pixels
    instead of a few hundred points.
    """
    fit = _motion(q, rays)
    if fit is None:
        return None
    R, t = fit
    stride = 2
    sel = pvalid[::stride, ::stride] & (prng[::stride, ::stride] > 0)
    x = (prays[::stride, ::stride][sel] * prng[::stride, ::stride][sel, None]).astype(np.float64) @ R.T + t
    uv, ok = camera.project(x)
    h, w = rng.shape
    iu, iv = np.rint(uv[:, 0]), np.rint(uv[:, 1])
    ok = np.asarray(ok) & (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    if ok.sum() < 100:
        return None
    flat = (iv[ok] * w + iu[ok]).astype(np.int64)
    zbuf = np.full(h * w, np.inf)
    np.minimum.at(zbuf, flat, np.linalg.norm(x[ok], axis=1))
    both = np.isfinite(zbuf) & valid.ravel() & (rng.ravel() > 0)
    if both.sum() < 100:
        return None
    return float(np.median(np.log(rng.ravel()[both]) - np.log(zbuf[both])))


def _pair_log_ratio(p: np.ndarray, q: np.ndarray) -> Optional[float]:
    """Median of ``log(|p_i - p_j| / |q_i - q_j|)`` over point pairs, long pairs only."""
    i, j = np.triu_indices(len(p), k=1)
    dq = np.linalg.norm(q[i] - q[j], axis=1)
    dp = np.linalg.norm(p[i] - p[j], axis=1)
    keep = (dq > 0.5 * np.median(dq)) & (dp > 0)
    if keep.sum() < 3:
        return None
    return float(np.median(np.log(dp[keep] / dq[keep])))


def apply_scale(pred: Any, scale: float) -> Any:
    """Replace a :class:`~dac_models.infer.DepthPrediction`'s metric depths (``range``, ``z``,
    ``erp_range``) by copies multiplied by ``scale`` (a factor of exactly 1 leaves them untouched); returns ``pred``."""
    if scale != 1.0:
        f = np.float32(scale)
        for name in ("range", "z", "erp_range"):
            a = getattr(pred, name)
            setattr(pred, name, a * f)
        pred.__dict__.pop("points", None)  # a cached point cloud would hold the old scale
    return pred


# ---------------------------------------------------------------------- measures
def _stack(frames: Iterable[Any], name: str, dtype: Any) -> np.ndarray:
    a = np.asarray([np.asarray(f) for f in frames], dtype=dtype)
    if a.ndim != 3 or a.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty sequence of (H, W) maps, got shape {a.shape}")
    return a


def log_scale_ratios(pred: Iterable[Any], gt: Iterable[Any], valid: Optional[Iterable[Any]] = None, *,
                     min_depth: float = 0.01, max_depth: float = math.inf) -> np.ndarray:
    """Per frame, ``log(median(pred / gt))`` over the pixels valid in both (NaN for a frame with none).

    Args:
        pred: ``(T, H, W)`` predicted depths (0 / non-finite: no prediction).
        gt: ``(T, H, W)`` true depths of the same kind (range with range).
        valid: optional ``(T, H, W)`` bool mask ANDed with ``pred > 0`` and
            ``min_depth < gt < max_depth`` (metres).
    """
    p, g = _stack(pred, "pred", np.float64), _stack(gt, "gt", np.float64)
    if p.shape != g.shape:
        raise ValueError(f"pred and gt must have the same shape, got {p.shape} and {g.shape}")
    m = np.isfinite(p) & (p > 0) & np.isfinite(g) & (g > min_depth) & (g < max_depth)
    if valid is not None:
        vv = _stack(valid, "valid", bool)
        if vv.shape != p.shape:
            raise ValueError(f"valid must have the shape of pred {p.shape}, got {vv.shape}")
        m &= vv
    out = np.full(len(p), np.nan)
    for t in range(len(p)):
        if m[t].any():
            out[t] = math.log(float(np.median(p[t][m[t]] / g[t][m[t]])))
    return out


def flicker(pred: Iterable[Any], gt: Iterable[Any], valid: Optional[Iterable[Any]] = None, **kw: Any) -> float:
    """Standard deviation over frames of ``log(median predicted / true depth)`` (:func:`log_scale_ratios`;
    frames without a valid pixel are skipped).  0 for a sequence whose scale error never changes."""
    r = log_scale_ratios(pred, gt, valid, **kw)
    r = r[np.isfinite(r)]
    if r.size == 0:
        raise ValueError("no frame has a pixel valid in both pred and gt")
    return float(np.std(r))


def static_log_medians(pred: Iterable[Any], valid: Optional[Iterable[Any]] = None) -> np.ndarray:
    """Per frame, the log of the median predicted depth over one fixed pixel set: the pixels valid
    (and > 0) in *every* frame.  For a static camera looking at a static scene every change is flicker.

    Raises:
        ValueError: no pixel is valid in every frame.
    """
    p = _stack(pred, "pred", np.float64)
    m = np.isfinite(p) & (p > 0)
    if valid is not None:
        vv = _stack(valid, "valid", bool)
        if vv.shape != p.shape:
            raise ValueError(f"valid must have the shape of pred {p.shape}, got {vv.shape}")
        m &= vv
    fixed = m.all(axis=0)
    if not fixed.any():
        raise ValueError("no pixel is valid in every frame")
    return np.log(np.median(p[:, fixed], axis=1))


def static_flicker(pred: Iterable[Any], valid: Optional[Iterable[Any]] = None) -> float:
    """Flicker without ground truth, for a static camera: the standard deviation over frames of
    :func:`static_log_medians`."""
    return float(np.std(static_log_medians(pred, valid)))
