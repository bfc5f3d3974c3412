"""Manhattan frames and vanishing directions on the sphere, for gravity and for self-calibration.

Every line is a great circle with unit normal ``n_i``; a vanishing direction ``v`` lies on it when
``n_i . v = 0``.  In a Manhattan scene (rooms, streets) most lines run along three orthogonal directions,
the columns of a rotation ``R``.  Each line carries ``sigma_i``, the standard deviation of ``n_i . v``
expected for it (from its pixel noise and arc length, :func:`line_set`, or one angular tolerance for all,
:meth:`LineSet.with_tolerance`), and its inlier threshold is ``INLIER_SIGMAS`` times it.

* :func:`manhattan_frame` -- RANSAC over frames built from line triples (two circles give a direction
  ``v1 = n_a x n_b``, a third, taken to run along a perpendicular direction, gives ``v2 = v1 x n_c``),
  scored by MSAC on the lines with the most votes, then :func:`refine_frame`: weighted, Cauchy-robust
  Gauss-Newton over the rotation.  Used by :func:`camgeo.estimate_gravity` (per-line noise) and
  :func:`camgeo.self_calibrate` (one tolerance per round, the axes then refined with the camera).
* :func:`assign` -- the axis each line runs along.
* :func:`best_direction` / :func:`refine_direction` -- a single direction (a vertical without a frame).

Rotations: :func:`camgeo.rotation.rotation_from_rotvec` (Rodrigues).  NumPy only; private to ``camgeo.calib``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple

import numpy as np

from ..rotation import cross_matrix, rotation_from_rotvec
from ._robust import cauchy_weights
from .lines import _cross

#: inlier threshold in standard deviations of ``n . v``
INLIER_SIGMAS = 3.0
#: fewest lines an axis must carry to count; a frame needs two such axes (one direction alone leaves the
#: frame free to turn about it)
MIN_PER_AXIS = 3


@dataclass(frozen=True)
class LineSet:
    """The lines as arrays: normals ``(L, 3)``, ``sigma`` ``(L,)`` (std of ``n . v``), vote weight ``(L,)``
    (sampling and scoring) and optionally the refinement's weights ``(L,)`` (default ``1 / sigma^2``)."""

    normals: np.ndarray
    sigma: np.ndarray
    votes: np.ndarray
    weights: Optional[np.ndarray] = None

    @staticmethod
    def with_tolerance(normals: np.ndarray, votes: np.ndarray, tol: float) -> LineSet:
        """Lines that all meet their direction within the angle ``tol`` (radians): the threshold
        ``sin(tol)`` for every line, the refinement weighted by the votes."""
        n = len(normals)
        sigma = np.full(n, math.sin(tol) / INLIER_SIGMAS)
        votes = np.asarray(votes, dtype=np.float64)
        return LineSet(np.asarray(normals, dtype=np.float64).reshape(n, 3), sigma, votes, votes)

    @property
    def threshold(self) -> np.ndarray:
        return np.asarray(INLIER_SIGMAS * self.sigma)

    @property
    def info(self) -> np.ndarray:
        """The refinement's weights: ``weights`` or ``1 / sigma^2``."""
        return np.asarray(1.0 / self.sigma ** 2 if self.weights is None else self.weights)

    def subset(self, idx: np.ndarray) -> LineSet:
        return LineSet(self.normals[idx], self.sigma[idx], self.votes[idx],
                       None if self.weights is None else self.weights[idx])


def line_set(lines: Sequence[Any]) -> LineSet:
    """The :class:`LineSet` of great circles (:class:`camgeo.calib.lines.GreatCircle`): each line's expected
    error of ``n . v`` is its point noise spread over its arc (a short arc tilts more), with a floor of a
    tenth of a pixel; votes are the number of points."""
    normals = np.array([ln.normal for ln in lines])
    n_pts = np.array([len(ln.rays) for ln in lines], dtype=np.float64)
    pix = np.array([ln.pixel_angle for ln in lines])
    span = np.maximum(np.array([ln.span for ln in lines]), 1e-6)
    noise = np.maximum(np.array([ln.residual for ln in lines]), 0.2 * pix)
    sig = np.sqrt(noise ** 2 * (1.0 + 12.0 / span ** 2) / n_pts + (0.1 * pix) ** 2)
    return LineSet(normals, sig, n_pts)


@dataclass(frozen=True)
class FrameFit:
    """A refined frame: ``R`` (columns = the three directions, camera frame), the axis of each line
    (``-1``: outlier), per-axis inlier counts, the 3x3 covariance of the rotation error (radians^2,
    in the frame's own axes; meaningful for the default weights ``1 / sigma^2``) and the robust score."""

    R: np.ndarray
    labels: np.ndarray
    counts: np.ndarray
    cov: np.ndarray
    score: float


def unit(v: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``(v / |v|, |v|)`` along the last axis (zero vectors stay zero)."""
    s = np.sqrt(np.einsum("...c,...c->...", v, v))
    return v / np.maximum(s, 1e-300)[..., None], s


def _scores(lines: LineSet, dirs: np.ndarray, chunk: int = 200) -> np.ndarray:
    """MSAC score of direction sets ``dirs`` (H, K, 3): ``sum_i votes_i max_k (1 - (d_ik / t_i)^2)_+``.

    Element-wise products, no matrix product: a threaded BLAS spends far more time than it saves on these
    skinny products on a loaded machine (measured 30 ms against 6 ms for 800 frames and 300 lines)."""
    H, K, _ = dirs.shape
    q = lines.normals / lines.threshold[:, None]  # (n . v) / t_i by one product
    out = np.empty(H)
    for a in range(0, H, chunk):
        v = dirs[a:a + chunk].reshape(-1, 3)
        d = v[:, 0:1] * q[:, 0]
        d += v[:, 1:2] * q[:, 1]
        d += v[:, 2:3] * q[:, 2]
        d *= d
        m = d.reshape(-1, K, len(q)).min(axis=1)  # max_k (1 - d^2)_+ = (1 - min_k d^2)_+
        np.subtract(1.0, m, out=m)
        np.maximum(m, 0.0, out=m)
        out[a:a + chunk] = np.einsum("hl,l->h", m, lines.votes)
    return out


def _sample(lines: LineSet, rng: np.random.Generator, count: int, k: int) -> Tuple[np.ndarray, ...]:
    """``k`` index arrays of ``count`` lines drawn with probability proportional to their votes."""
    p = lines.votes / lines.votes.sum()
    return tuple(rng.choice(len(lines.normals), size=count, p=p) for _ in range(k))


def manhattan_hypotheses(lines: LineSet, rng: np.random.Generator, count: int) -> np.ndarray:
    """Frames ``(H, 3, 3)`` (rows: the three directions) from random line triples: ``v1`` through lines
    ``i, j``, ``v2`` perpendicular to ``v1`` on line ``k``, ``v3 = v1 x v2`` (degenerate triples dropped)."""
    i, j, k = _sample(lines, rng, count, 3)
    n = lines.normals
    v1, s1 = unit(_cross(n[i], n[j]))
    v2, s2 = unit(_cross(v1, n[k]))
    ok = (s1 > 0.05) & (s2 > 0.05)
    v1, v2 = v1[ok], v2[ok]
    return np.stack([v1, v2, _cross(v1, v2)], axis=1)


def _strongest(lines: LineSet, limit: int) -> LineSet:
    """The ``limit`` lines with the most votes (hypotheses are scored on them)."""
    if len(lines.votes) <= limit:
        return lines
    return lines.subset(np.argsort(-lines.votes)[:limit])


def best_frame(lines: LineSet, rng: np.random.Generator, count: int = 800,
               limit: int = 300) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Random Manhattan frames scored on the ``limit`` lines with the most votes: ``(best (3, 3) rows =
    directions, every hypothesis (H, 3, 3), their scores (H,))``, or ``None`` without hypotheses."""
    strong = _strongest(lines, limit)
    hyp = manhattan_hypotheses(strong, rng, count)
    if len(hyp) == 0:
        return None
    scores = _scores(strong, hyp)
    return np.asarray(hyp[int(np.argmax(scores))]), hyp, scores


def rival_ratio(hyp: np.ndarray, scores: np.ndarray, up: np.ndarray, angle: float) -> float:
    """The best score of the hypotheses whose axis nearest ``up`` lies more than ``angle`` from it, over
    the best score of all: near 1 when a different vertical explains the lines about as well."""
    near = np.abs(np.einsum("hkc,c->hk", hyp, up)).max(axis=1)
    rivals = near < math.cos(angle)
    best = float(scores.max())
    if not rivals.any() or best <= 0:
        return 0.0
    return float(scores[rivals].max()) / best


def assign(lines: LineSet, R: np.ndarray, scale: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """``(axis 0..2 of each line or -1, |n . v| to that axis)``: the column of ``R`` (a direction) each
    line's plane passes closest to, -1 where it misses by ``scale`` thresholds or more."""
    d = np.abs(lines.normals @ R)  # (L, 3): |n . v_k|, R's columns are the directions
    k = np.argmin(d, axis=1)
    dk = d[np.arange(len(d)), k]
    return np.where(dk < scale * lines.threshold, k, -1), dk


def _nearest_rotation(rows: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(rows.T)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    return np.asarray(R)


def refine_frame(lines: LineSet, rows: np.ndarray, iterations: int = 8) -> FrameFit:
    """Refine a frame (rows: directions) over its inlier lines: weighted (:attr:`LineSet.info`),
    Cauchy-robust Gauss-Newton on the rotation ``R`` (columns: directions) minimising
    ``sum_i w_i (n_i . R e_k(i))^2``; lines within two thresholds take part in the first half of the
    iterations, within one in the rest."""
    R = _nearest_rotation(rows)
    eye = np.eye(3)
    info = lines.info
    H = np.eye(3) * 1e-9
    for it in range(iterations):
        labels, _ = assign(lines, R, 2.0 if it < iterations // 2 else 1.0)
        m = labels >= 0
        if m.sum() < 3:
            break
        n, k = lines.normals[m], labels[m]
        r = np.einsum("lc,cl->l", n, R[:, k])
        J = -np.einsum("lc,cd,lde->le", n, R, cross_matrix(eye[k]))  # d r / d w for R <- R expm(w)
        sig = lines.sigma[m]
        w = info[m] * cauchy_weights(r, 2.0 * sig)
        H = (J * w[:, None]).T @ J + np.eye(3) * 1e-9
        step = -np.linalg.solve(H, (J * w[:, None]).T @ r)
        R = R @ rotation_from_rotvec(step)
        if float(np.linalg.norm(step)) < 1e-10:
            break
    labels, d = assign(lines, R, 1.0)
    m = labels >= 0
    dof = max(int(m.sum()) - 3, 1)
    chi2 = float(np.sum((d[m] / lines.sigma[m]) ** 2)) / dof if m.any() else 1.0
    cov = np.linalg.pinv(H) * max(chi2, 1e-3)
    counts = np.bincount(labels[m], minlength=3)
    score = float(_scores(lines, R.T[None])[0])
    return FrameFit(R, labels, counts, cov, score)


def manhattan_frame(lines: LineSet, rng: np.random.Generator, count: int = 800, limit: int = 300,
                    min_per_axis: int = MIN_PER_AXIS) -> Optional[Tuple[FrameFit, np.ndarray, np.ndarray]]:
    """The best-supported Manhattan frame: ``(refined frame, every hypothesis (H, 3, 3) rows = directions,
    their scores (H,))``, or ``None`` without a frame carrying ``min_per_axis`` lines on two axes.

    Args:
        lines: the great circles' normals, thresholds and votes.
        rng: the random generator of the sampling (deterministic for a seed).
        count: hypotheses drawn (line triples).
        limit: hypotheses are scored on the ``limit`` lines with the most votes.
        min_per_axis: fewest inliers an axis needs to count.
    """
    if len(lines.normals) < 2 * min_per_axis:
        return None
    found = best_frame(lines, rng, count, limit)
    if found is None:
        return None
    rows, hyp, scores = found
    fit = refine_frame(lines, rows)
    if int(np.sum(fit.counts >= min_per_axis)) < 2:
        return None
    return fit, hyp, scores


def best_direction(lines: LineSet, rng: np.random.Generator, count: int = 600,
                   limit: int = 300) -> Optional[np.ndarray]:
    """Random directions through line pairs, scored alone: ``(H, 3)`` sorted best first, or ``None``."""
    lines = _strongest(lines, limit)
    i, j = _sample(lines, rng, count, 2)
    v, s = unit(_cross(lines.normals[i], lines.normals[j]))
    v = v[s > 0.05]
    if len(v) == 0:
        return None
    scores = _scores(lines, v[:, None], chunk=250)
    return np.asarray(v[np.argsort(-scores)])


def refine_direction(lines: LineSet, v: np.ndarray, iterations: int = 4) -> Tuple[np.ndarray, np.ndarray, float]:
    """Least-squares direction over its inlier circles (smallest eigenvector of ``sum w n n^T``), repeated
    with the inliers of the new direction: ``(v, inlier mask, variance of the direction's angle)``."""
    m = np.abs(lines.normals @ v) < 2.0 * lines.threshold
    var = math.inf
    info = lines.info
    for it in range(iterations):
        if m.sum() < 2:
            break
        n = lines.normals[m]
        M = (n * info[m][:, None]).T @ n
        vals, vecs = np.linalg.eigh(M)
        v = vecs[:, 0] if vecs[:, 0] @ v >= 0 else -vecs[:, 0]
        dof = max(int(m.sum()) - 2, 1)
        chi2 = float(vals[0]) / dof
        var = (1.0 / max(vals[1], 1e-300) + 1.0 / max(vals[2], 1e-300)) * max(chi2, 1e-3)
        m = np.abs(lines.normals @ v) < (2.0 if it < iterations // 2 else 1.0) * lines.threshold
    return v, m, var
