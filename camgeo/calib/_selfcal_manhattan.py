"""Manhattan frames from great-circle normals, for plumb-line self-calibration.

In a Manhattan scene (rooms, streets) most straight lines run along three orthogonal directions
``v_1, v_2, v_3``; the great circle of a line along ``v_k`` contains ``v_k``, so its normal ``n``
satisfies ``n . v_k = 0``.  Plumb lines alone leave the focal length undetermined (an exact gauge,
see ``docs/geometry/self_calibration.md``); the orthogonality of the three directions fixes it.

:func:`manhattan_frame` finds the frame by RANSAC: two circles give a direction
(``v_1 = n_a x n_b``), a third circle, taken to run along a direction orthogonal to it, gives the
second (``v_2 = v_1 x n_c``); the frame with the largest weight of circles within ``tol`` of one of
its axes wins.  :func:`assign` gives each circle its axis.  NumPy only.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

#: fewest circles an axis must carry for a frame to count (two axes must)
MIN_PER_AXIS = 3


def assign(normals: np.ndarray, frame: np.ndarray, tol: float) -> np.ndarray:
    """Axis 0..2 of each circle (the one its plane passes closest to), -1 where none is within ``tol`` rad."""
    d = np.abs(normals @ frame)
    k = np.argmin(d, axis=1)
    return np.where(d[np.arange(len(k)), k] < math.sin(tol), k, -1)


def _unit(v: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(s, 1e-300), s[..., 0]


def _hypotheses(normals: np.ndarray, rng: np.random.Generator, p: np.ndarray, count: int) -> np.ndarray:
    """``(K, 3, 3)`` frames from random triples of circles (degenerate triples dropped)."""
    idx = np.stack([rng.choice(len(normals), 3, replace=False, p=p) for _ in range(count)])
    na, nb, nc = normals[idx[:, 0]], normals[idx[:, 1]], normals[idx[:, 2]]
    v1, s1 = _unit(np.cross(na, nb))
    v2, s2 = _unit(np.cross(v1, nc))
    keep = (s1 > math.sin(math.radians(5.0))) & (s2 > math.sin(math.radians(5.0)))
    return np.stack([v1, v2, np.cross(v1, v2)], axis=-1)[keep]


def manhattan_frame(normals: np.ndarray, weights: np.ndarray, rng: np.random.Generator, tol: float,
                    iterations: int = 600) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """The best-supported frame ``(V (3, 3) rotation, axis per circle)``, or None without one.

    A frame needs ``MIN_PER_AXIS`` circles on each of at least two axes (one direction alone leaves the
    frame free to turn about it).
    """
    if len(normals) < 2 * MIN_PER_AXIS:
        return None
    frames = _hypotheses(normals, rng, weights / weights.sum(), iterations)
    if len(frames) == 0:
        return None
    near = np.abs(np.einsum("nc,kca->kna", normals, frames)).min(axis=2) < math.sin(tol)  # (K, n)
    best = refine_frame(normals, weights, frames[int(np.argmax(near @ weights))], tol)
    k = assign(normals, best, tol)
    if np.sum(np.bincount(k[k >= 0], minlength=3) >= MIN_PER_AXIS) < 2:
        return None
    return best, k


def refine_frame(normals: np.ndarray, weights: np.ndarray, V: np.ndarray, tol: float,
                 iterations: int = 5) -> np.ndarray:
    """Gauss-Newton on ``sum w (n . V e_k)^2`` over the circles assigned to ``V``'s axes."""
    from ._selfcal_solve import rotation_exp

    for _ in range(iterations):
        k = assign(normals, V, tol)
        sel = k >= 0
        if sel.sum() < 3:
            break
        nn, vk, ww = normals[sel], V[:, k[sel]].T, weights[sel]
        r = np.sum(nn * vk, axis=1)
        J = np.cross(vk, nn)  # d(n . exp([w]) v) / dw
        A = J.T @ (J * ww[:, None]) + 1e-9 * np.eye(3)
        step = -np.linalg.solve(A, J.T @ (ww * r))
        V = rotation_exp(step) @ V
        if np.linalg.norm(step) < 1e-10:
            break
    return V
