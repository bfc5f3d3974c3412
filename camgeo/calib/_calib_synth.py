"""Synthetic board views and the dense-ray error: what the calibration tests and benchmark measure with.

:func:`synthetic_views` projects a planar board's corners with a true camera at random poses (no
image is rendered): board centres at incidence angles spread up to ``max_angle`` off the optical
axis, tilted up to ``tilt`` towards or away from the camera, corners kept where the true camera sees
them inside its image.  :func:`dense_error` is the RMS pixel distance between a true camera's
pixels and an estimate's projections of their rays, over a grid of the true image limited to the
cone of incidence angles the views covered (beyond it nothing was measured).
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Tuple

import numpy as np

from ..cameras import CameraModel
from ._calib_init import so3_exp

View = Tuple[np.ndarray, np.ndarray]


def grid_points(cols: int, rows: int, square: float) -> np.ndarray:
    """``(rows * cols, 3)`` corners of a grid in the board plane ``z = 0`` (row-major, metres)."""
    x, y = np.meshgrid(np.arange(cols) * square, np.arange(rows) * square)
    return np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]


def _direction(alpha: float, azimuth: float) -> np.ndarray:
    return np.array([math.sin(alpha) * math.cos(azimuth), math.sin(alpha) * math.sin(azimuth), math.cos(alpha)])


def _pose(rng: np.random.Generator, board: np.ndarray, alpha: float, distance: float,
          tilt: float) -> Tuple[np.ndarray, np.ndarray]:
    """A board -> camera pose with the board centre at incidence ``alpha``, facing the camera (its +z
    away from it) tilted by 0.4 to 1 times ``tilt`` about a random axis in its plane, rolled at random."""
    d = _direction(alpha, rng.uniform(-math.pi, math.pi))
    # a rotation taking +z to d, then a tilt about a random axis in the board plane, then a roll
    axis = np.cross([0.0, 0.0, 1.0], d)
    s = float(np.linalg.norm(axis))
    R_align = so3_exp(axis / s * math.atan2(s, d[2])) if s > 1e-12 else np.eye(3)
    phi = rng.uniform(0, 2 * math.pi)
    R_tilt = so3_exp(rng.uniform(0.4, 1.0) * tilt * np.array([math.cos(phi), math.sin(phi), 0.0]))
    R_roll = so3_exp(np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)]))
    R = R_align @ R_tilt @ R_roll
    centre = board.mean(axis=0)
    t = distance * d - R @ centre
    return R, t


def synthetic_views(camera: CameraModel, board: np.ndarray, n_views: int, *, max_angle: float,
                    tilt: float = math.radians(60), noise: float = 0.0, min_fraction: float = 0.7,
                    rng: Optional[np.random.Generator] = None, span: float = math.radians(40),
                    ) -> Tuple[List[View], List[Tuple[np.ndarray, np.ndarray]]]:
    """``(views, poses)``: ``n_views`` views ``(object points, pixels)`` of ``board`` by ``camera``, each
    keeping at least ``min_fraction`` of the corners (inside the image and valid), pixels with Gaussian
    noise of ``noise`` px per axis; ``span``: the angle the board's diagonal subtends at the camera.
    The first view is nearly fronto-parallel on the axis; the others spread over ``[0, max_angle]``."""
    rng = np.random.default_rng(0) if rng is None else rng
    diag = float(np.linalg.norm(board.max(axis=0) - board.min(axis=0)))
    distance = 0.5 * diag / math.tan(0.5 * span)
    views: List[View] = []
    poses: List[Tuple[np.ndarray, np.ndarray]] = []
    tries = 0
    while len(views) < n_views:
        tries += 1
        if tries > 200 * n_views:
            raise ValueError(f"could not place {n_views} boards in view of {camera!r} up to "
                             f"{math.degrees(max_angle):.0f} degrees")
        k = len(views)
        alpha = 0.0 if k == 0 else max_angle * math.sqrt(rng.uniform(0.02, 1.0))
        R, t = _pose(rng, board, alpha, distance * rng.uniform(0.8, 1.3), tilt if k else 0.3 * tilt)
        p = board @ R.T + t
        uv, ok = camera.project(p)
        uv = np.asarray(uv) + rng.normal(0.0, noise, size=(len(p), 2)) if noise > 0 else np.asarray(uv)
        ok = np.asarray(ok) & np.asarray(camera.contains(uv, margin=1.0))
        if ok.mean() < min_fraction:
            continue
        views.append((board[ok].copy(), uv[ok].copy()))
        poses.append((R, t))
    return views, poses


def max_incidence(views: List[View], poses: List[Tuple[np.ndarray, np.ndarray]]) -> float:
    """The largest incidence angle (radians) of the corners of posed views."""
    out = 0.0
    for (obj, _), (R, t) in zip(views, poses):
        p = obj @ R.T + t
        out = max(out, float(np.arccos(np.clip(p[:, 2] / np.linalg.norm(p, axis=1), -1, 1)).max()))
    return out


def _dense_samples(true: CameraModel, max_angle: float, samples: int) -> Tuple[np.ndarray, np.ndarray]:
    w, h = true.size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, samples), np.linspace(0, h - 1, max(2, samples * h // w)))
    uv = np.c_[uu.ravel(), vv.ravel()]
    rays, ok = true.unproject(uv)
    ok = np.asarray(ok) & (np.arccos(np.clip(np.asarray(rays)[:, 2], -1, 1)) <= max_angle)
    return uv[ok], np.asarray(rays)[ok]


def _best_rotation(estimate: CameraModel, rays: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The rotation ``R`` minimising the pixel error of ``estimate.project(R ray)`` (Gauss-Newton)."""
    R = np.eye(3)
    for _ in range(8):
        base, ok = estimate.project(rays @ R.T)
        if not bool(np.all(ok)):
            break
        J = np.zeros((len(rays), 2, 3))
        for a in range(3):
            w = np.zeros(3)
            w[a] = 1e-6
            J[:, :, a] = (np.asarray(estimate.project(rays @ (so3_exp(w) @ R).T)[0]) - base) / 1e-6
        step = np.linalg.lstsq(J.reshape(-1, 3), -(np.asarray(base) - uv).reshape(-1), rcond=None)[0]
        R = so3_exp(step) @ R
        if float(np.linalg.norm(step)) < 1e-12:
            break
    return R


def dense_error(true: CameraModel, estimate: CameraModel, max_angle: float, samples: int = 60,
                align: bool = False) -> float:
    """RMS pixel distance between the true camera's grid pixels and the estimate's projections of their
    rays, over the pixels whose ray lies within ``max_angle`` of the axis (``inf`` if the estimate cannot
    project one of them).  ``align``: after turning the estimate's camera frame by the rotation that fits
    best -- the error of the lens model itself, without the small rotation of the camera frame (principal
    point against board poses) that boards leave nearly unobservable."""
    uv, rays = _dense_samples(true, max_angle, samples)
    R = _best_rotation(estimate, rays, uv) if align else np.eye(3)
    pr, ok2 = estimate.project(rays @ R.T)
    if not bool(np.all(ok2)):
        return math.inf
    return float(np.sqrt(np.mean(np.sum((np.asarray(pr) - uv) ** 2, axis=1))))


def expected_dense(true: CameraModel, res: Any, cone: float, samples: int = 60) -> float:
    """The dense-ray error the result's own covariance predicts: sqrt(mean over the grid of
    trace(J Sigma J^T)), J the pixels' derivatives by the estimated parameters (rays held)."""
    from ._calib_jac import project_jacobian

    _, rays = _dense_samples(true, cone, samples)
    cam = res.camera
    got = project_jacobian(type(cam), cam.size, dict(cam.params), list(res.free), rays, "numeric")
    if got is None:
        raise ValueError(f"{cam.model}: no parameter Jacobian for these rays")
    J = got[2]
    return float(np.sqrt(np.mean(np.einsum("nai,ij,naj->n", J, res.covariance, J))))
