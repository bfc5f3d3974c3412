"""Vanishing directions on the sphere: robust voting (RANSAC) over great-circle normals, a Manhattan frame
refined by weighted Gauss-Newton over rotations, and a single direction refined by least squares.

Every line is a great circle with unit normal ``n_i``; a vanishing direction ``v`` lies on it when
``n_i . v = 0``.  Each line carries ``sigma_i``, the standard deviation of ``n_i . v`` expected from its
pixel noise and its arc length (short arcs tilt more), and its inlier threshold is a multiple of it.
Private to :mod:`camgeo.calib.gravity`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .lines import _cross

#: inlier threshold in standard deviations of ``n . v``
INLIER_SIGMAS = 3.0


@dataclass(frozen=True)
class LineSet:
    """The lines as arrays: normals ``(L, 3)``, ``sigma`` ``(L,)`` (std of ``n . v``), vote weight ``(L,)``."""

    normals: np.ndarray
    sigma: np.ndarray
    votes: np.ndarray

    @property
    def threshold(self) -> np.ndarray:
        return np.asarray(INLIER_SIGMAS * self.sigma)


@dataclass(frozen=True)
class FrameFit:
    """A refined frame: ``R`` (columns = the three directions, camera frame), the axis of each line
    (``-1``: outlier), per-axis inlier counts, the 3x3 covariance of the rotation error (radians^2,
    in the frame's own axes) and the robust score of the frame."""

    R: np.ndarray
    labels: np.ndarray
    counts: np.ndarray
    cov: np.ndarray
    score: float


def _normalise(v: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    s = np.linalg.norm(v, axis=-1)
    return v / np.maximum(s, 1e-300)[..., None], s


def _scores(lines: LineSet, dirs: np.ndarray) -> np.ndarray:
    """MSAC score of direction sets ``dirs`` (H, K, 3): ``sum_i votes_i max_k (1 - (d_ik / t_i)^2)_+``."""
    H, K, _ = dirs.shape
    d = np.abs(dirs.reshape(H * K, 3) @ lines.normals.T).reshape(H, K, -1) / lines.threshold
    gain = np.clip(1.0 - d * d, 0.0, None).max(axis=1)
    return np.asarray(gain @ lines.votes)


def manhattan_hypotheses(lines: LineSet, rng: np.random.Generator, count: int) -> np.ndarray:
    """Frames ``(H, 3, 3)`` (rows: the three directions) from random line triples: ``v1`` through lines
    ``i, j``, ``v2`` perpendicular to ``v1`` on line ``k``, ``v3 = v1 x v2``."""
    L = len(lines.normals)
    p = lines.votes / lines.votes.sum()
    i, j, k = (rng.choice(L, size=count, p=p) for _ in range(3))
    n = lines.normals
    v1, s1 = _normalise(_cross(n[i], n[j]))
    v2, s2 = _normalise(_cross(v1, n[k]))
    ok = (s1 > 0.05) & (s2 > 0.05)
    v1, v2 = v1[ok], v2[ok]
    return np.stack([v1, v2, _cross(v1, v2)], axis=1)


def _strongest(lines: LineSet, limit: int) -> LineSet:
    """The ``limit`` lines with the most votes (hypotheses are scored on them)."""
    if len(lines.votes) <= limit:
        return lines
    top = np.argsort(-lines.votes)[:limit]
    return LineSet(lines.normals[top], lines.sigma[top], lines.votes[top])


def best_frame(lines: LineSet, rng: np.random.Generator, count: int = 800, limit: int = 300,
               chunk: int = 200) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Random Manhattan frames scored on the ``limit`` lines with the most votes: ``(best (3, 3) rows =
    directions, every hypothesis (H, 3, 3), their scores (H,))``, or ``None`` without hypotheses."""
    strong = _strongest(lines, limit)
    hyp = manhattan_hypotheses(strong, rng, count)
    if len(hyp) == 0:
        return None
    scores = np.concatenate([_scores(strong, hyp[a:a + chunk]) for a in range(0, len(hyp), chunk)])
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


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def _expm(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = _skew(w)
    if th < 1e-12:
        return np.asarray(np.eye(3) + K)
    return np.asarray(np.eye(3) + math.sin(th) / th * K + (1 - math.cos(th)) / th ** 2 * K @ K)


def _assign(lines: LineSet, R: np.ndarray, scale: float) -> Tuple[np.ndarray, np.ndarray]:
    d = np.abs(lines.normals @ R)  # (L, 3): |n . v_k|, R's columns are the directions
    k = np.argmin(d, axis=1)
    dk = d[np.arange(len(d)), k]
    return np.where(dk < scale * lines.threshold, k, -1), dk


def refine_frame(lines: LineSet, rows: np.ndarray, iterations: int = 8) -> FrameFit:
    """Refine a frame (rows: directions) over its inlier lines: weighted, Cauchy-robust Gauss-Newton on
    the rotation ``R`` (columns: directions) minimising ``sum_i w_i (n_i . R e_k(i))^2``."""
    U, _, Vt = np.linalg.svd(rows.T)
    R = U @ Vt  # the nearest rotation to the hypothesis
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    eye = np.eye(3)
    H = np.eye(3) * 1e-9
    for it in range(iterations):
        labels, _ = _assign(lines, R, 2.0 if it < iterations // 2 else 1.0)
        m = labels >= 0
        if m.sum() < 3:
            break
        n, k = lines.normals[m], labels[m]
        r = np.einsum("lc,cl->l", n, R[:, k])
        e_k = eye[k]
        J = -np.einsum("lc,cd,lde->le", n, R, _skew(e_k))  # d r / d w for R <- R expm(w)
        sig = lines.sigma[m]
        w = 1.0 / (sig ** 2 * (1.0 + (r / (2.0 * sig)) ** 2))  # Cauchy weights
        H = (J * w[:, None]).T @ J + np.eye(3) * 1e-9
        step = -np.linalg.solve(H, (J * w[:, None]).T @ r)
        R = R @ _expm(step)
        if float(np.linalg.norm(step)) < 1e-10:
            break
    labels, d = _assign(lines, R, 1.0)
    m = labels >= 0
    dof = max(int(m.sum()) - 3, 1)
    chi2 = float(np.sum((d[m] / lines.sigma[m]) ** 2)) / dof if m.any() else 1.0
    cov = np.linalg.pinv(H) * max(chi2, 1e-3)
    counts = np.bincount(labels[m], minlength=3)
    score = float(_scores(lines, R.T[None])[0])
    return FrameFit(R, labels, counts, cov, score)


def best_direction(lines: LineSet, rng: np.random.Generator, count: int = 600,
                   limit: int = 300) -> Optional[np.ndarray]:
    """Random directions through line pairs, scored alone: ``(H, 3)`` sorted best first, or ``None``."""
    lines = _strongest(lines, limit)
    L = len(lines.normals)
    p = lines.votes / lines.votes.sum()
    i, j = rng.choice(L, size=count, p=p), rng.choice(L, size=count, p=p)
    v, s = _normalise(_cross(lines.normals[i], lines.normals[j]))
    v = v[s > 0.05]
    if len(v) == 0:
        return None
    scores = np.concatenate([_scores(lines, v[a:a + 250, None]) for a in range(0, len(v), 250)])
    return np.asarray(v[np.argsort(-scores)])


def refine_direction(lines: LineSet, v: np.ndarray, iterations: int = 4) -> Tuple[np.ndarray, np.ndarray, float]:
    """Least-squares direction over its inlier circles (smallest eigenvector of ``sum w n n^T``), repeated
    with the inliers of the new direction: ``(v, inlier mask, variance of the direction's angle)``."""
    m = np.abs(lines.normals @ v) < 2.0 * lines.threshold
    var = math.inf
    for it in range(iterations):
        if m.sum() < 2:
            break
        n = lines.normals[m]
        w = 1.0 / lines.sigma[m] ** 2
        M = (n * w[:, None]).T @ n
        vals, vecs = np.linalg.eigh(M)
        v = vecs[:, 0] if vecs[:, 0] @ v >= 0 else -vecs[:, 0]
        dof = max(int(m.sum()) - 2, 1)
        chi2 = float(vals[0]) / dof
        var = (1.0 / max(vals[1], 1e-300) + 1.0 / max(vals[2], 1e-300)) * max(chi2, 1e-3)
        m = np.abs(lines.normals @ v) < (2.0 if it < iterations // 2 else 1.0) * lines.threshold
    return v, m, var
