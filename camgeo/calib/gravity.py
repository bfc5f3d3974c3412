"""Gravity from the straight lines of one image, for every camera model: :func:`estimate_gravity`.

A straight 3-D line is a great circle on the sphere of rays whatever the lens, and parallel 3-D lines meet
at a vanishing direction ``v`` (``n . v = 0`` for each of their circles' normals ``n``).  The method:

1. edges linked into chains (:func:`camgeo.calib.lines.edge_chains`), lifted to unit rays with the
   camera's exact inverse, cut into great-circle pieces (:func:`~camgeo.calib.lines.fit_lines`);
2. vanishing directions by robust voting on the sphere: RANSAC over Manhattan frames built from line
   triples (two circles give a direction, a third the perpendicular one), scored by MSAC over every line;
3. the best frame refined by weighted, robust Gauss-Newton over rotations, with each line's expected
   error of ``n . v`` (from its pixel noise and arc length) as its weight; without a frame (fewer than two
   well-supported directions) the best single direction near the prior is refined by least squares;
4. the vertical chosen among the frame's six signed axes as the one nearest ``prior_up`` (default
   ``(0, -1, 0)``: cameras are seldom upside down and mostly level).

Conventions: the camera frame is x right, y down, z forward; ``up`` is the unit vector opposite to
gravity in that frame (a level camera has ``up = (0, -1, 0)``).  ``pitch`` / ``roll`` (radians) are those
of :func:`camgeo.rotation_from_pitch_roll` and ``DepthAnyCamera.predict``:
``R_erp_from_cam = R_x(pitch) @ R_z(roll)``, a camera pitched **up** by ``p`` has its optical axis at
latitude ``-p``; then ``up = R_erp_from_cam.T @ (0, -1, 0) = (-sin r cos p, -cos r cos p, sin p)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Optional, Tuple

import numpy as np

from ..rotation import rotation_from_pitch_roll
from ._manhattan import LineSet, best_direction, line_set, manhattan_frame, refine_direction, rival_ratio
from .errors import EstimationError
from .lines import GreatCircle, _chains_flat, _fit_flat, _lift_flat, grey_image

__all__ = ["GravityEstimate", "estimate_gravity", "pitch_roll_from_up", "up_from_pitch_roll"]

#: the accuracy that :attr:`GravityEstimate.confidence` is the estimated probability of (radians)
CONFIDENCE_ANGLE = math.radians(2.0)
#: calibration of the predicted error (docs/geometry/gravity.md, benchmarks/bench_gravity.py)
_SIGMA_SCALE = 1.0
_SIGMA_FLOOR = math.radians(0.2)
#: a hypothesis whose vertical lies this far from the answer is a rival (an ambiguous image)
_RIVAL_ANGLE = math.radians(5.0)


@dataclass(frozen=True)
class GravityEstimate:
    """Gravity of one image.

    Attributes:
        up: ``(3,)`` unit up vector (opposite to gravity) in the camera frame (x right, y down, z forward).
        pitch: upward pitch, radians (``R_erp_from_cam = R_x(pitch) @ R_z(roll)``).
        roll: roll about the optical axis, radians.
        confidence: in ``[0, 1]``: the estimated probability that ``up`` lies within 2 degrees of the truth
            (the predicted error, calibrated on synthetic rooms, times the odds that the right axis was
            taken as vertical and the support of the lines).
        sigma: predicted RMS angular error of ``up`` from the line fit, radians (before calibration).
        method: ``"manhattan"`` (a frame of three orthogonal directions) or ``"vertical"`` (one direction).
        vanishing_directions: ``(K, 3)`` unit rows in the camera frame; row 0 is ``up``, rows 1 and 2 the
            horizontal directions of the Manhattan frame (``K = 1`` for ``"vertical"``).
        manhattan_frame: ``(3, 3)`` rotation ``R_cam_from_manhattan`` (columns: x, y = down = ``-up``, z;
            ``z`` the horizontal direction nearer the optical axis), or ``None``.
        lines: the supporting great circles (inliers of some vanishing direction).
        labels: ``(len(lines),)`` int, the row of ``vanishing_directions`` each line passes through.
        inliers: number of supporting lines, ``len(lines)``.
        vertical_inliers: number of lines through the vertical direction.
        candidates: number of great circles found in the image (before voting).
    """

    up: np.ndarray
    pitch: float
    roll: float
    confidence: float
    sigma: float
    method: str
    vanishing_directions: np.ndarray
    manhattan_frame: Optional[np.ndarray]
    lines: Tuple[GreatCircle, ...]
    labels: np.ndarray
    inliers: int
    vertical_inliers: int
    candidates: int

    @property
    def R_erp_from_cam(self) -> np.ndarray:
        """``R_x(pitch) @ R_z(roll)``: camera frame -> gravity-aligned ERP frame."""
        return np.asarray(rotation_from_pitch_roll(self.pitch, self.roll))

    @property
    def pitch_deg(self) -> float:
        """:attr:`pitch` in degrees."""
        return math.degrees(self.pitch)

    @property
    def roll_deg(self) -> float:
        """:attr:`roll` in degrees."""
        return math.degrees(self.roll)


def pitch_roll_from_up(up: Any) -> Tuple[float, float]:
    """``(pitch, roll)`` in radians of the camera whose up vector (camera frame) is ``up``.

    The inverse of :func:`up_from_pitch_roll`: ``pitch = asin(up_z)``, ``roll = atan2(-up_x, -up_y)``
    (``pitch`` in ``[-pi/2, pi/2]``, ``roll`` in ``(-pi, pi]``; yaw is not observable from gravity).

    Args:
        up: ``(3,)`` non-zero vector (normalised here).
    """
    u = _unit(up, "up")
    return math.asin(max(-1.0, min(1.0, float(u[2])))), math.atan2(-float(u[0]), -float(u[1]))


def up_from_pitch_roll(pitch: float, roll: float = 0.0) -> np.ndarray:
    """The up vector in the camera frame: ``R_erp_from_cam.T @ (0, -1, 0)`` with
    ``R_erp_from_cam = R_x(pitch) @ R_z(roll)`` (:func:`camgeo.rotation_from_pitch_roll`)."""
    return np.asarray(rotation_from_pitch_roll(pitch, roll)).T @ np.array([0.0, -1.0, 0.0])


def _unit(v: Any, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or float(np.linalg.norm(a)) < 1e-12:
        raise ValueError(f"{name} must be a finite non-zero 3-vector (camera frame), got {v!r}")
    return np.asarray(a / np.linalg.norm(a))


# ------------------------------------------------------------------ the image and its lines
def _dark_border(grey: np.ndarray, finite: np.ndarray, level: float) -> np.ndarray:
    """Dark regions touching the frame (a fisheye's black surround): True where excluded."""
    import cv2

    dark = (grey <= level) | ~finite
    if not (dark[0].any() or dark[-1].any() or dark[:, 0].any() or dark[:, -1].any()):
        return np.zeros(grey.shape, bool)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(dark.astype(np.uint8), connectivity=4)
    if n <= 1:
        return np.zeros(grey.shape, bool)
    edge = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    big = stats[:, cv2.CC_STAT_AREA] >= 0.005 * grey.size
    keep = np.zeros(n, bool)
    keep[edge] = True
    keep &= big
    keep[0] = False
    return np.asarray(keep[lab])


def _working_image(grey: np.ndarray, valid: np.ndarray, camera: Any, max_side: int) -> Tuple[np.ndarray,
                                                                                               np.ndarray, Any]:
    H, W = grey.shape
    s = max_side / max(W, H)
    if s >= 1.0:
        return grey, valid, camera
    import cv2

    w2, h2 = max(1, int(round(W * s))), max(1, int(round(H * s)))
    g = cv2.resize(grey.astype(np.float32), (w2, h2), interpolation=cv2.INTER_AREA).astype(np.float64)
    v = cv2.resize(valid.astype(np.float32), (w2, h2), interpolation=cv2.INTER_AREA) > 0.999
    return g, v, camera.scaled(w2 / W, h2 / H)


def _check_inputs(image: Any, camera: Any, mask: Any) -> Tuple[np.ndarray, np.ndarray]:
    from ..cameras.base import CameraModel

    if not isinstance(camera, CameraModel):
        raise TypeError(f"camera must be a camgeo camera, got {type(camera).__name__}")
    if camera.batch_shape != ():
        raise ValueError("camera must be a single (unbatched) camera")
    grey, finite = grey_image(image)
    if grey.shape != (camera.height, camera.width):
        raise ValueError(f"image has size {grey.shape[1]}x{grey.shape[0]} (WxH) but camera is "
                         f"{camera.width}x{camera.height}")
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != grey.shape or m.dtype != bool:
            raise ValueError(f"mask must be a bool array of the image's shape {grey.shape}")
        finite = finite & m
    return grey, finite


# ------------------------------------------------------------------ choosing the vertical
def _choose_axis(R: np.ndarray, prior: np.ndarray) -> Tuple[int, float, float]:
    """The frame axis nearest ``prior`` (either sign): ``(axis, sign, margin)``, margin the angle (radians)
    by which the next axis is farther from the prior."""
    c = R.T @ prior  # cosines of the three axes with the prior
    order = np.argsort(-np.abs(c))
    a = int(order[0])
    ang = np.arccos(np.clip(np.abs(c[order]), 0.0, 1.0))
    return a, (1.0 if c[a] >= 0 else -1.0), float(ang[1] - ang[0])


def _manhattan(lines: LineSet, rng: np.random.Generator, prior: np.ndarray,
               min_axis_lines: int) -> Optional[Tuple[np.ndarray, float, np.ndarray, np.ndarray, float, float]]:
    """``(up, variance, labels (vertical = 0), frame R_cam_from_manhattan, margin, rival ratio)`` or ``None``."""
    found = manhattan_frame(lines, rng, min_per_axis=min_axis_lines)
    if found is None:
        return None
    fit, hyp, scores = found
    a, sign, margin = _choose_axis(fit.R, prior)
    up = sign * fit.R[:, a]
    b, c = [k for k in range(3) if k != a]
    var = float(fit.cov[b, b] + fit.cov[c, c])
    down = -up
    horiz = [fit.R[:, b], fit.R[:, c]]
    z = max(horiz, key=lambda h: abs(h[2]))  # the horizontal axis nearer the optical axis, pointing forward
    z = z if z[2] >= 0 else -z
    frame = np.stack([np.cross(down, z), down, z], axis=1)
    relabel = {a: 0, b: 1, c: 2, -1: -1}
    labels = np.array([relabel[int(k)] for k in fit.labels])
    return up, var, labels, frame, margin, rival_ratio(hyp, scores, up, _RIVAL_ANGLE)


def _vertical(lines: LineSet, rng: np.random.Generator, prior: np.ndarray,
              max_angle: float) -> Optional[Tuple[np.ndarray, float, np.ndarray]]:
    """The best-supported single direction within ``max_angle`` of the prior: ``(up, variance, inliers)``."""
    dirs = best_direction(lines, rng)
    if dirs is None:
        return None
    near = np.abs(dirs @ prior) >= math.cos(max_angle)
    if not near.any():
        return None
    v = dirs[int(np.argmax(near))]
    v = v if v @ prior >= 0 else -v
    v, m, var = refine_direction(lines, v)
    if m.sum() < 3 or abs(float(v @ prior)) < math.cos(max_angle):
        return None
    return (v if v @ prior >= 0 else -v), var, m


def _confidence(var: float, margin: float, support: float, inliers: int, rival: float, single: bool) -> float:
    """P(error < 2 deg): a Rayleigh-distributed error of the calibrated RMS, times the odds that the right
    axis is vertical (``margin`` to the next axis), that no rival frame explains the lines about as well
    (``rival`` score ratio), and factors for few inliers, a small share of lines explained, and a single
    direction without a Manhattan frame."""
    rms = _SIGMA_SCALE * math.sqrt(max(var, 0.0)) + _SIGMA_FLOOR
    p = 1.0 - math.exp(-(CONFIDENCE_ANGLE / rms) ** 2)
    axis = min(1.0, max(0.0, margin / math.radians(20.0)))
    unique = min(1.0, max(0.0, (1.0 - rival) / 0.3))
    share = min(1.0, support / 0.4)
    count = 1.0 - math.exp(-max(inliers - 3, 0) / 10.0)
    return float(min(1.0, max(0.0, p * axis * unique * share * count * (0.7 if single else 1.0))))


def _lines_of(grey: np.ndarray, valid: np.ndarray, camera: Any, max_side: int, low: float,
              high: float) -> Tuple[GreatCircle, ...]:
    """The great circles of the image, found on the working (downscaled) image; their ``pixels`` are
    those of the input image, their ``pixel_angle`` that of a working pixel (the noise scale)."""
    g, v, cam = _working_image(grey, valid, camera, max_side)
    points, starts = _chains_flat(g, v, low=low, high=high)
    lines = _fit_flat(*_lift_flat(points, starts, cam, 8), tol_px=1.0, min_points=12, min_span=math.radians(2.0),
                      max_res=0.5)  # fit_lines(lift_chains(chains_of_grey(...))) without per-chain arrays
    if cam is camera:
        return tuple(lines)
    s = np.array([camera.width / cam.width, camera.height / cam.height])
    return tuple(replace(ln, pixels=(ln.pixels + 0.5) * s - 0.5) for ln in lines)


def estimate_gravity(image: Any, camera: Any, prior_up: Any = None, *, mask: Any = None, max_side: int = 1024,
                     min_lines: int = 8, max_prior_angle: float = math.radians(50.0), low: float = 20.0,
                     high: float = 45.0, dark_level: float = 10.0, seed: int = 0) -> GravityEstimate:
    """Gravity (the up vector, pitch and roll) of one image from its straight lines, for any camera model.

    Args:
        image: ``(H, W)`` or ``(H, W, C)`` image (HWC, integer or float) of size ``camera.size``; NaN / inf
            pixels are ignored.  Dark regions touching the frame (a fisheye's black surround, at most
            ``dark_level`` on a 0..255 scale and covering over 0.5 % of the image) are ignored too.
        camera: any unbatched camgeo camera, including :class:`camgeo.Equirectangular` (ERP panoramas).
        prior_up: optional ``(3,)`` up direction in the camera frame (an IMU, the previous frame) that picks
            which vanishing direction is vertical and its sign; default ``(0, -1, 0)`` (a level camera:
            cameras are seldom upside down).  It only chooses; the result comes from the lines.
        mask: optional ``(H, W)`` bool array, ``True`` where the image may be used.
        max_side: images whose longer side exceeds this are downscaled first (speed; the camera is scaled
            with them, so the result is that of the full image).
        min_lines: fewest great circles the estimate needs.
        max_prior_angle: without a Manhattan frame, the single vertical direction must lie within this
            angle (radians) of the prior.
        low: lower Canny threshold (grey levels).
        high: upper Canny threshold.
        dark_level: grey level up to which a region touching the frame counts as a black surround.
        seed: seed of the random sampling (the result is deterministic for a seed).

    Returns:
        A :class:`GravityEstimate`.

    Raises:
        EstimationError: the image holds no usable structure: too small, no finite pixels, too few
            straight lines, no consistent vertical vanishing direction.
        TypeError / ValueError: ``camera`` not a camgeo camera, an ``image`` or ``mask`` whose size is not
            the camera's, a ``prior_up`` that is not a finite non-zero 3-vector.
    """
    grey, valid = _check_inputs(image, camera, mask)
    prior = np.array([0.0, -1.0, 0.0]) if prior_up is None else _unit(prior_up, "prior_up")
    if min(grey.shape) < 16:
        raise EstimationError(f"image is too small for gravity from lines: {grey.shape[1]}x{grey.shape[0]} "
                              f"pixels (at least 16 on each side)")
    if not valid.any():
        raise EstimationError("image has no finite (usable) pixels")
    valid = valid & ~_dark_border(grey, valid, dark_level)
    lines = _lines_of(grey, valid, camera, max_side, low, high)
    if len(lines) < min_lines:
        raise EstimationError(f"too few straight lines for gravity: {len(lines)} great circles found, "
                              f"{min_lines} needed (a featureless or blurred image, or no straight edges)")
    ls = line_set(lines)
    rng = np.random.default_rng(seed)
    found = _manhattan(ls, rng, prior, 3)
    if found is not None:
        up, var, labels, frame, margin, rival = found
        dirs = np.stack([up, frame[:, 0], frame[:, 2]])
        method: str = "manhattan"
    else:
        single = _vertical(ls, rng, prior, max_prior_angle)
        if single is None:
            raise EstimationError(f"no consistent vertical vanishing direction among {len(lines)} great circles "
                                  f"(no Manhattan frame and no line bundle within "
                                  f"{math.degrees(max_prior_angle):.0f} deg of the prior up)")
        up, var, m = single
        labels = np.where(m, 0, -1)
        dirs, frame, margin, method, rival = up[None], None, math.pi / 2, "vertical", 0.0
    keep = labels >= 0
    support = float(ls.votes[keep].sum() / ls.votes.sum())
    n_vert = int(np.sum(labels == 0))
    pitch, roll = pitch_roll_from_up(up)
    conf = _confidence(var, margin, support, int(keep.sum()), rival, method == "vertical")
    return GravityEstimate(up=up, pitch=pitch, roll=roll, confidence=conf, sigma=math.sqrt(max(var, 0.0)),
                           method=method, vanishing_directions=dirs, manhattan_frame=frame,
                           lines=tuple(ln for ln, k in zip(lines, keep) if k), labels=labels[keep],
                           inliers=int(keep.sum()), vertical_inliers=n_vert, candidates=len(lines))
