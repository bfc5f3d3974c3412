"""The start of a calibration: board poses from bearing vectors and the focal length by a 1-D search.

Every estimate here works with unit bearing vectors, never ``x / z``, so boards seen 90 degrees
or more off the optical axis (fisheyes past 180 degrees) are handled like any other:

* :func:`pose_from_bearings` -- the board -> camera pose ``(R, t)`` whose points ``R X + t`` point
  along given rays: a plane homography ``b ~ H [X, Y, 1]`` solved linearly on the bearings (the
  cross product ``b x H x = 0``, valid on the whole sphere) for a planar target, a 3x4 DLT on the
  bearings for a non-planar one;
* :func:`focal_search` -- the focal length of an equidistant camera (``theta = rho / f`` about a
  given principal point) whose bearings the boards fit best: a log-spaced scan, then a golden-section
  refinement of the per-view pose-fit error in pixels.

Rotations are 3x3 matrices; :func:`so3_exp` maps a rotation vector (axis times angle, radians) to
one (the update ``R <- exp(w) R`` of the solver).
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..rotation import cross_matrix as skew
from ..rotation import rotation_from_rotvec as so3_exp

Pose = Tuple[np.ndarray, np.ndarray]


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation (det +1) nearest to ``M`` in the Frobenius norm."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt)) or 1.0)])
    return U @ D @ Vt


def plane_frame(obj: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """For coplanar points: ``(xy (N, 2), R, c)`` with ``obj = R [x, y, 0] + c``; ``None`` if not coplanar."""
    if np.all(obj[:, 2] == 0.0):
        return obj[:, :2], np.eye(3), np.zeros(3)
    c = obj.mean(axis=0)
    _, s, Vt = np.linalg.svd(obj - c, full_matrices=False)
    if s[2] > 1e-6 * s[0]:
        return None
    R = Vt.T.copy()
    if np.linalg.det(R) < 0:
        R[:, 2] *= -1.0
    return (obj - c) @ R[:, :2], R, c


def _normaliser(xy: np.ndarray) -> np.ndarray:
    """3x3 similarity taking ``xy`` to zero mean and unit RMS distance (Hartley's normalisation)."""
    c = xy.mean(axis=0)
    s = math.sqrt(2.0) / max(float(np.sqrt(np.mean(np.sum((xy - c) ** 2, axis=1)))), 1e-300)
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def _null_vector(A: np.ndarray) -> Tuple[np.ndarray, float]:
    """The unit vector minimising ``|A h|`` and the ratio of the two smallest singular values
    (near 1: no unique solution)."""
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    return Vt[-1], float(s[-1] / max(s[-2], 1e-300))


def _ray_normaliser(rays: np.ndarray) -> np.ndarray:
    """3x3 ``N = diag(s, s, 1) Q`` conditioning bearings for a DLT: ``Q`` turns their mean direction to
    +z, ``s`` scales the spread about it to unit RMS (a narrow cone is stretched, a fisheye's is not)."""
    m = rays.sum(axis=0)
    m = m / max(float(np.linalg.norm(m)), 1e-300)
    axis = np.cross(m, [0.0, 0.0, 1.0])
    s = float(np.linalg.norm(axis))
    Q = so3_exp(axis / s * math.atan2(s, m[2])) if s > 1e-12 else np.eye(3)
    q = rays @ Q.T
    spread = float(np.sqrt(np.mean(q[:, 0] ** 2 + q[:, 1] ** 2)))
    k = 1.0 / max(spread, 1e-12)
    return np.diag([k, k, 1.0]) @ Q


def _homography_pose(xy: np.ndarray, rays: np.ndarray) -> Optional[Pose]:
    """Pose of the plane ``z = 0`` (points ``xy``) from bearings: ``rays ~ [r1 r2 t] [x, y, 1]``."""
    T = _normaliser(xy)
    N = _ray_normaliser(rays)
    xh = np.c_[xy, np.ones(len(xy))] @ T.T
    A = (xh[:, None, :, None] * skew(rays @ N.T)[:, :, None, :]).reshape(3 * len(xy), 9)
    h, ratio = _null_vector(A)
    if ratio > 0.5:
        return None
    H = np.linalg.solve(N, h.reshape(3, 3).T @ T)  # columns: h1 h2 h3 (vec stacks columns)
    x1 = np.c_[xy, np.ones(len(xy))]
    sign = 1.0 if float(np.sum(np.einsum("ij,ij->i", rays, x1 @ H.T))) >= 0 else -1.0
    H = H * sign / (0.5 * (np.linalg.norm(H[:, 0]) + np.linalg.norm(H[:, 1])))
    R = nearest_rotation(np.c_[H[:, 0], H[:, 1], np.cross(H[:, 0], H[:, 1])])
    return R, H[:, 2].copy()


def _dlt_pose(obj: np.ndarray, rays: np.ndarray) -> Optional[Pose]:
    """Pose of a non-planar target from bearings: ``rays ~ [R | t] [X, 1]`` by a 3x4 DLT."""
    c = obj.mean(axis=0)
    s = math.sqrt(3.0) / max(float(np.sqrt(np.mean(np.sum((obj - c) ** 2, axis=1)))), 1e-300)
    Xh = np.c_[(obj - c) * s, np.ones(len(obj))]
    N = _ray_normaliser(rays)
    A = (Xh[:, None, :, None] * skew(rays @ N.T)[:, :, None, :]).reshape(3 * len(obj), 12)
    h, ratio = _null_vector(A)
    if ratio > 0.5:
        return None
    P = np.linalg.solve(N, h.reshape(4, 3).T)  # normalised object coordinates
    if float(np.sum(np.einsum("ij,ij->i", rays, Xh @ P.T))) < 0:
        P = -P
    U, sv, Vt = np.linalg.svd(P[:, :3])
    if np.linalg.det(U @ Vt) < 0:
        return None
    R = U @ Vt
    lam = float(sv.mean())
    # P Xh = lam (R s (X - c) + a'): the camera point R X + t has t = a / (lam s) - R c
    return R, P[:, 3] / (lam * s) - R @ c


def pose_from_bearings(obj: np.ndarray, rays: np.ndarray) -> Optional[Pose]:
    """The board -> camera pose ``(R, t)`` with ``R X + t`` along ``rays`` (unit, ``(N, 3)``), or ``None``
    when the points leave it undetermined (collinear, too few)."""
    plane = plane_frame(obj)
    if plane is None:
        return _dlt_pose(obj, rays) if len(obj) >= 6 else None
    xy, Rp, cp = plane
    if len(obj) < 4:
        return None
    got = _homography_pose(xy, rays)
    if got is None:
        return None
    R, t = got
    # obj = Rp [x, y, 0] + cp  ->  camera = R (Rp^T (obj - cp)) + t
    return R @ Rp.T, t - R @ Rp.T @ cp


def angular_errors(obj: np.ndarray, rays: np.ndarray, pose: Pose) -> np.ndarray:
    """Angles (radians) between ``rays`` and the directions of the posed points ``R X + t``."""
    R, t = pose
    p = obj @ R.T + t
    cross = np.linalg.norm(np.cross(p, rays), axis=-1)
    return np.arctan2(cross, np.einsum("ij,ij->i", p, rays))


def equidistant_rays(uv: np.ndarray, f: float, c: Sequence[float]) -> Optional[np.ndarray]:
    """Bearings of pixels under the equidistant model ``theta = rho / f`` about ``c``; ``None`` if a
    pixel lies at ``theta >= pi``."""
    m = (uv - np.asarray(c, dtype=np.float64)) / f
    th = np.linalg.norm(m, axis=-1)
    if float(th.max()) >= math.pi:
        return None
    k = np.where(th > 1e-12, np.sin(th) / np.maximum(th, 1e-300), 1.0)
    return np.c_[k[:, None] * m, np.cos(th)]


class PlanarViews:
    """Planar views prepared for many pose fits at once: each view's board points in its plane frame,
    normalised (Hartley), and the map back to the board's own coordinates."""

    def __init__(self, views: Sequence[Tuple[np.ndarray, np.ndarray]]) -> None:
        frames = [plane_frame(obj) for obj, _ in views]
        self.index = [k for k, f in enumerate(frames) if f is not None and len(views[k][0]) >= 4]
        sel = [views[k] for k in self.index]
        self.uv = np.concatenate([v[1] for v in sel]) if sel else np.zeros((0, 2))
        self.obj = np.concatenate([v[0] for v in sel]) if sel else np.zeros((0, 3))
        self.frame = np.concatenate([np.full(len(v[0]), i) for i, v in enumerate(sel)]) if sel else np.zeros(0, int)
        self.starts = np.flatnonzero(np.r_[True, self.frame[1:] != self.frame[:-1]]) if sel else np.zeros(0, int)
        planes = [f for f in (frames[k] for k in self.index) if f is not None]
        self.T = np.stack([_normaliser(p[0]) for p in planes]) if planes else np.zeros((0, 3, 3))
        self.Rp = np.stack([p[1] for p in planes]) if planes else np.zeros((0, 3, 3))
        self.cp = np.stack([p[2] for p in planes]) if planes else np.zeros((0, 3))
        xy = np.concatenate([p[0] for p in planes]) if planes else np.zeros((0, 2))
        self.x1 = np.c_[xy, np.ones(len(xy))]
        self.xh = np.einsum("nij,nj->ni", self.T[self.frame], self.x1)

    def poses(self, rays: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(R (K, 3, 3), t (K, 3), ok (K,))``: every view's homography pose from the bearings ``rays``
        of its points (concatenated in view order); ``ok`` False where the points leave it undetermined."""
        N = self._ray_normalisers(rays)
        b = np.einsum("nij,nj->ni", N[self.frame], rays)
        P = np.einsum("ni,ni->n", b, b)[:, None, None] * np.eye(3) - b[:, :, None] * b[:, None, :]  # [b]_x^T [b]_x
        M = np.einsum("nj,nl,nkm->njklm", self.xh, self.xh, P).reshape(len(rays), 9, 9)
        A = np.add.reduceat(M, self.starts, axis=0)
        ev, vec = np.linalg.eigh(A)
        ok = ev[:, 0] <= 0.25 * np.maximum(ev[:, 1], 1e-300)
        H = np.linalg.solve(N, np.transpose(vec[:, :, 0].reshape(-1, 3, 3), (0, 2, 1)) @ self.T)
        side = np.add.reduceat(np.einsum("ni,ni->n", rays, np.einsum("nij,nj->ni", H[self.frame], self.x1)),
                               self.starts)
        scale = 0.5 * (np.linalg.norm(H[:, :, 0], axis=1) + np.linalg.norm(H[:, :, 1], axis=1))
        H = H * (np.where(side >= 0, 1.0, -1.0) / np.maximum(scale, 1e-300))[:, None, None]
        M3 = np.concatenate([H[:, :, :2], np.cross(H[:, :, 0], H[:, :, 1])[:, :, None]], axis=2)
        U, _, Vt = np.linalg.svd(M3)
        d = np.sign(np.linalg.det(U @ Vt))
        U[:, :, 2] *= d[:, None]
        R = U @ Vt
        Rb = R @ np.transpose(self.Rp, (0, 2, 1))
        t = H[:, :, 2] - np.einsum("kij,kj->ki", Rb, self.cp)
        return Rb, t, ok

    def _ray_normalisers(self, rays: np.ndarray) -> np.ndarray:
        """:func:`_ray_normaliser` of every view at once ``(K, 3, 3)``."""
        m = np.add.reduceat(rays, self.starts, axis=0)
        m = m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
        axis = np.cross(m, [0.0, 0.0, 1.0])
        s = np.linalg.norm(axis, axis=1, keepdims=True)
        Q = so3_exp(axis / np.maximum(s, 1e-300) * np.arctan2(s, m[:, 2:3]))
        q = np.einsum("nij,nj->ni", Q[self.frame], rays)
        counts = np.diff(np.r_[self.starts, len(rays)])
        spread = np.sqrt(np.add.reduceat(q[:, 0] ** 2 + q[:, 1] ** 2, self.starts) / counts)
        k = 1.0 / np.maximum(spread, 1e-12)
        D = np.zeros((len(k), 3, 3))
        D[:, 0, 0], D[:, 1, 1], D[:, 2, 2] = k, k, 1.0
        return D @ Q

    def angular_errors(self, rays: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Per point the angle (radians) between its ray and its posed board point."""
        p = np.einsum("nij,nj->ni", R[self.frame], self.obj) + t[self.frame]
        cross = np.linalg.norm(np.cross(p, rays), axis=-1)
        return np.arctan2(cross, np.einsum("ij,ij->i", p, rays))


def _focal_score(pv: PlanarViews, f: float, c: Sequence[float], cap: float) -> float:
    """Sum over views of the mean squared pose-fit error (pixels: ``f`` times the angle, each point's
    capped at ``cap``) at focal ``f``; a view whose pose is undetermined counts ``cap**2``."""
    rays = equidistant_rays(pv.uv, f, c)
    if rays is None:
        return math.inf
    R, t, ok = pv.poses(rays)
    e = f * pv.angular_errors(rays, R, t)
    per = np.add.reduceat(np.minimum(e * e, cap * cap), pv.starts) / np.diff(np.r_[pv.starts, len(e)])
    return float(np.sum(np.where(ok, per, cap * cap)))


def focal_search(views: Sequence[Tuple[np.ndarray, np.ndarray]], c: Sequence[float],
                 samples: int = 32) -> float:
    """The focal length (pixels) of the equidistant camera about ``c`` whose bearings fit the views'
    boards best: a scan over fields of view from 3 to 176 degrees off-axis at the farthest corner,
    refined by golden-section search on ``log f`` (planar boards; a non-planar target gives the
    scan's middle)."""
    pv = PlanarViews(views)
    rho = max(float(np.linalg.norm(uv - np.asarray(c), axis=-1).max()) for _, uv in views)
    rho = max(rho, 1.0)
    fs = np.geomspace(rho / (0.98 * math.pi), rho / 0.05, samples)
    if not pv.index:
        return float(fs[samples // 2])
    cap = 0.05 * rho
    scores = [_focal_score(pv, float(f), c, cap) for f in fs]
    i = int(np.argmin(scores))
    lo, hi = math.log(fs[max(i - 1, 0)]), math.log(fs[min(i + 1, samples - 1)])
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = _focal_score(pv, math.exp(a), c, cap), _focal_score(pv, math.exp(b), c, cap)
    for _ in range(12):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = _focal_score(pv, math.exp(a), c, cap)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = _focal_score(pv, math.exp(b), c, cap)
    return math.exp(0.5 * (lo + hi))


def poses_from_camera(camera: object, views: Sequence[Tuple[np.ndarray, np.ndarray]]) -> List[Optional[Pose]]:
    """Per view the board pose from the bearings of its pixels under ``camera`` (``None`` where the
    camera cannot unproject enough of them or the points leave the pose undetermined)."""
    out: List[Optional[Pose]] = []
    for obj, uv in views:
        rays, ok = camera.unproject(uv)  # type: ignore[attr-defined]
        ok = np.asarray(ok)
        out.append(pose_from_bearings(obj[ok], np.asarray(rays)[ok]) if int(ok.sum()) >= 4 else None)
    return out
