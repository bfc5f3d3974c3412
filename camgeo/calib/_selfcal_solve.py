"""The least-squares problem of plumb-line self-calibration (:func:`camgeo.self_calibrate`).

Unknowns: the camera's free parameters (``fy`` tied to ``fx`` for square pixels) and, for every image
with a Manhattan frame, its rotation ``V`` (columns: the three orthogonal line directions, camera
frame).  Residuals, in pixels (approximately):

* **plumb**: for every point of every line piece, ``s * (n . r)`` -- ``r`` the point's unit ray
  through the current camera, ``n`` the normal of the piece's least-squares great circle (eliminated
  in closed form: the smallest eigenvector of the piece's ray scatter, so the problem is a variable
  projection), ``s`` the point's pixels per radian;
* **Manhattan**: for every piece assigned to an axis ``k`` of its image's frame,
  ``c * (n . V e_k)`` -- the sine of the angle by which the piece's plane misses the axis, weighted by
  ``c = sqrt(N) * mean s`` (as if each of the piece's ``N`` points carried it).

Levenberg-Marquardt with Huber weights (iteratively reweighted), forward-difference Jacobian columns
for the camera parameters and analytic ones for the rotations (left increments ``V <- exp([w]) V``).
The rays of a trial camera come from Newton steps through its *projection*, started at the current
rays (:class:`Linearisation`): the exact inverse is used once per solve, so no inverse (for
Kannala-Brandt a table) is built for every trial camera.  NumPy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..cameras.base import CameraModel
from ._manhattan import rotation_exp

#: residual (pixels) given to a point whose ray is invalid under a trial camera
_INVALID_PX = 20.0


@dataclass
class Problem:
    """The data of one solve: line pieces, their weights, frames and axis assignments."""

    pixels: np.ndarray  # (M, 2) every piece's pixels, piece after piece
    starts: np.ndarray  # (J,) first index of each piece in ``pixels``
    scale: np.ndarray  # (M,) pixels per radian at each point (held during a solve)
    image: np.ndarray  # (J,) image index of each piece
    axis: np.ndarray  # (J,) Manhattan axis 0..2 of each piece, -1 for none
    frames: List[Optional[np.ndarray]]  # per image: (3, 3) rotation or None
    huber_px: float = 1.0
    counts: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.counts = np.diff(np.r_[self.starts, len(self.pixels)])


@dataclass(frozen=True)
class Parametrisation:
    """Camera parameters <-> the solver's vector ``x``."""

    template: CameraModel
    names: Tuple[str, ...]  # free parameters (never fy when tied)
    tie_fy: bool
    ratio: float = 1.0  # fy / fx when tied

    def vector(self, cam: CameraModel) -> np.ndarray:
        return np.array([float(cam.params[k]) for k in self.names])

    def camera(self, x: np.ndarray) -> CameraModel:
        p: Dict[str, Any] = dict(self.template.params)
        p.update({k: float(v) for k, v in zip(self.names, x)})
        if self.tie_fy:
            p["fy"] = p["fx"] * self.ratio
        return type(self.template)(width=self.template.width, height=self.template.height, **p)

    def steps(self, x: np.ndarray) -> np.ndarray:
        """Forward-difference steps: relative for focal lengths and the principal point, else absolute."""
        big = np.array([k in ("fx", "fy", "cx", "cy") for k in self.names])
        return np.where(big, 1e-5 * np.maximum(np.abs(x), 1.0), 1e-5)


def normals(rays: np.ndarray, prob: Problem) -> np.ndarray:
    """``(J, 3)`` unit normals of the pieces' least-squares great circles (invalid rays are zero),
    oriented along the cross product of each piece's end rays (continuous in the camera)."""
    outer = (rays[:, :, None] * rays[:, None, :]).reshape(-1, 9)
    scatter = np.add.reduceat(outer, prob.starts, axis=0).reshape(-1, 3, 3)
    _, vecs = np.linalg.eigh(scatter)
    n = vecs[:, :, 0]
    ends = np.cross(rays[prob.starts], rays[prob.starts + prob.counts - 1])
    return np.where((np.sum(n * ends, axis=1) < 0)[:, None], -n, n)


@dataclass(frozen=True)
class Linearisation:
    """The rays of the line points through one camera, with the inverse of the projection's 2x2
    Jacobian in a tangent basis ``(t1, t2)`` at each ray; Newton steps from them give the rays of a
    nearby camera through its projection alone."""

    rays: np.ndarray
    ok: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    jinv: np.ndarray  # (M, 2, 2)
    det: np.ndarray  # (M,) |det| of the projection's Jacobian: pixels^2 per steradian

    @staticmethod
    def of(cam: CameraModel, pixels: np.ndarray) -> Linearisation:
        """From the camera's exact inverse."""
        rays, ok = cam.unproject(pixels)
        return Linearisation.at(cam, np.asarray(rays, dtype=np.float64), np.asarray(ok, dtype=bool))

    @staticmethod
    def at(cam: CameraModel, rays: np.ndarray, ok: np.ndarray, eps: float = 1e-6) -> Linearisation:
        """At given rays of ``cam`` (projections only)."""
        ok = ok & np.all(np.isfinite(rays), axis=1)
        rays = np.where(ok[:, None], rays, np.array([0.0, 0.0, 1.0]))
        helper = np.where(np.abs(rays[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
        t1 = np.cross(rays, helper)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = np.cross(rays, t1)
        u0, _ = cam.project(rays)
        u1, _ = cam.project(rays + eps * t1)
        u2, _ = cam.project(rays + eps * t2)
        jac = np.stack([(np.asarray(u1) - u0) / eps, (np.asarray(u2) - u0) / eps], axis=-1)  # (M, 2, 2)
        det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
        ok = ok & (np.abs(det) > 1e-12)
        safe = np.where(ok, det, 1.0)
        jinv = np.stack([np.stack([jac[:, 1, 1], -jac[:, 0, 1]], -1),
                         np.stack([-jac[:, 1, 0], jac[:, 0, 0]], -1)], axis=1) / safe[:, None, None]
        return Linearisation(rays, ok, t1, t2, jinv, np.abs(det))

    def rays_of(self, cam: CameraModel, pixels: np.ndarray, steps: int = 1,
                tol_px: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray]:
        """Rays of ``pixels`` through ``cam`` (near the linearised camera) by ``steps`` chord-Newton steps
        (the Jacobian held); with ``tol_px``, rays whose projection misses its pixel by more are invalid.
        Invalid rays are zero."""
        r, good = self.rays, self.ok.copy()
        for _ in range(steps):
            uv, ok = cam.project(r)
            ab = np.einsum("mij,mj->mi", self.jinv, pixels - np.asarray(uv))
            r = r + ab[:, :1] * self.t1 + ab[:, 1:] * self.t2
            norm = np.linalg.norm(r, axis=1, keepdims=True)
            good &= np.asarray(ok, dtype=bool) & np.isfinite(norm[:, 0]) & (norm[:, 0] > 0.5)
            r = np.where(good[:, None], r / np.where(good[:, None], norm, 1.0), self.rays)
        if tol_px is not None:
            uv, ok = cam.project(r)
            good &= np.asarray(ok, dtype=bool) & (np.linalg.norm(pixels - np.asarray(uv), axis=1) < tol_px)
        return np.where(good[:, None], r, 0.0), good

    def pixel_scale(self) -> np.ndarray:
        """Pixels per radian at each ray (the square root of the projection's area scale)."""
        s = np.sqrt(self.det)
        fallback = float(np.median(s[self.ok])) if self.ok.any() else 1.0
        return np.where(self.ok, s, fallback)


def residuals(cam: CameraModel, prob: Problem, frames: Sequence[Optional[np.ndarray]], near: Linearisation,
              steps: int = 1, tol_px: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(residuals, normals, rays, ok)``: plumb residuals (M,) then Manhattan residuals (one per piece, 0
    if none); the rays by Newton steps through ``cam`` from ``near`` (:meth:`Linearisation.rays_of`)."""
    rays, ok = near.rays_of(cam, prob.pixels, steps, tol_px)
    n = normals(rays, prob)
    seg = np.repeat(np.arange(len(prob.starts)), prob.counts)
    plumb = np.where(ok, np.sum(rays * n[seg], axis=1) * prob.scale, _INVALID_PX)
    return np.concatenate([plumb, _manhattan(n, prob, frames)]), n, rays, ok


def _weights_manhattan(prob: Problem) -> np.ndarray:
    mean_scale = np.add.reduceat(prob.scale, prob.starts) / prob.counts
    return np.asarray(np.sqrt(prob.counts) * mean_scale)


def _axes(prob: Problem, frames: Sequence[Optional[np.ndarray]]) -> Tuple[np.ndarray, np.ndarray]:
    """``(used (J,) bool, direction (J, 3))`` of each piece's Manhattan axis."""
    used = prob.axis >= 0
    d = np.zeros((len(prob.axis), 3))
    for j in np.flatnonzero(used):
        frame = frames[int(prob.image[j])]
        if frame is None:
            used[j] = False
        else:
            d[j] = frame[:, int(prob.axis[j])]
    return used, d


def _manhattan(n: np.ndarray, prob: Problem, frames: Sequence[Optional[np.ndarray]]) -> np.ndarray:
    used, d = _axes(prob, frames)
    return np.where(used, _weights_manhattan(prob) * np.sum(n * d, axis=1), 0.0)


def _huber(e: np.ndarray, delta: float) -> Tuple[float, np.ndarray]:
    """Huber cost and IRLS weights of residuals ``e``."""
    a = np.abs(e)
    cost = np.where(a <= delta, 0.5 * e * e, delta * (a - 0.5 * delta))
    return float(cost.sum()), np.minimum(1.0, delta / np.maximum(a, 1e-300))


def _jacobian(par: Parametrisation, x: np.ndarray, n0: np.ndarray, prob: Problem,
              frames: Sequence[Optional[np.ndarray]], frame_ids: Sequence[int], near: Linearisation) -> np.ndarray:
    """Forward differences over the camera parameters (rays by one Newton step from ``near``, the current
    rays; the base point goes through the same step), analytic columns for the rotations."""
    cols = []
    base = residuals(par.camera(x), prob, frames, near)[0]
    for k, h in enumerate(par.steps(x)):
        xk = x.copy()
        xk[k] += h
        try:
            ek = residuals(par.camera(xk), prob, frames, near)[0]
        except ValueError:  # at the edge of a parameter's range: step the other way
            xk[k] -= 2 * h
            ek = residuals(par.camera(xk), prob, frames, near)[0]
            h = -h
        cols.append((ek - base) / h)
    m = len(prob.pixels)
    used, d = _axes(prob, frames)
    c = _weights_manhattan(prob)
    for i in frame_ids:  # d(n . exp([w]) v) / dw = v x n
        g = np.zeros((len(base), 3))
        sel = used & (prob.image == i)
        g[m + np.flatnonzero(sel)] = c[sel, None] * np.cross(d[sel], n0[sel])
        cols.append(g)
    return np.column_stack(cols) if cols else np.zeros((len(base), 0))


def _apply(par: Parametrisation, x: np.ndarray, frames: List[Optional[np.ndarray]], frame_ids: Sequence[int],
           delta: np.ndarray) -> Tuple[np.ndarray, List[Optional[np.ndarray]]]:
    nx = len(par.names)
    new_frames = list(frames)
    for q, i in enumerate(frame_ids):
        f = frames[i]
        assert f is not None
        new_frames[i] = rotation_exp(delta[nx + 3 * q: nx + 3 * q + 3]) @ f
    return x + delta[:nx], new_frames


@dataclass
class SolveResult:
    camera: CameraModel
    frames: List[Optional[np.ndarray]]
    residuals: np.ndarray
    normals: np.ndarray
    converged: bool
    iterations: int


def _moved_px(a: CameraModel, b: CameraModel, rays: np.ndarray) -> float:
    """Largest pixel distance between the projections of ``rays`` through two cameras."""
    ua, oka = a.project(rays)
    ub, okb = b.project(rays)
    ok = np.asarray(oka) & np.asarray(okb)
    return float(np.max(np.linalg.norm(np.asarray(ua)[ok] - np.asarray(ub)[ok], axis=1), initial=0.0))


def solve(par: Parametrisation, start: CameraModel, prob: Problem, max_iterations: int = 30,
          ftol: float = 1e-6, xtol_px: float = 0.01,
          callback: Optional[Callable[[int, float], None]] = None) -> SolveResult:
    """Levenberg-Marquardt with Huber IRLS over the free camera parameters and the frames' rotations.

    Stops when an iteration lowers the cost by less than ``ftol`` (relative) or moves the image of the
    lines' rays by less than ``xtol_px`` pixels (the distortion terms of rich models trade off along
    valleys in which the mapping no longer changes), or when no damping finds a lower cost.
    """
    x = par.vector(start)
    frames = [None if f is None else np.array(f, dtype=np.float64) for f in prob.frames]
    frame_ids = [i for i, f in enumerate(frames) if f is not None and np.any((prob.image == i) & (prob.axis >= 0))]
    cam = par.camera(x)
    near = Linearisation.of(cam, prob.pixels)
    probe = near.rays[near.ok][:: max(1, len(prob.pixels) // 400)]
    e, n, _, _ = residuals(cam, prob, frames, near, steps=0)
    cost, w = _huber(e, prob.huber_px)
    lam, converged, it = 1e-4, False, 0
    for it in range(1, max_iterations + 1):
        J = _jacobian(par, x, n, prob, frames, frame_ids, near)
        A = J.T @ (J * w[:, None])
        g = J.T @ (w * e)
        D = np.diag(np.maximum(np.diag(A), 1e-12))
        improved, rel = False, 1.0
        for _ in range(10):
            try:
                delta = -np.linalg.solve(A + lam * D, g)
                x_new, f_new = _apply(par, x, frames, frame_ids, delta)
                cam_new = par.camera(x_new)
                e_new, n_new, rays, ok = residuals(cam_new, prob, f_new, near, steps=4, tol_px=1e-3)
            except (np.linalg.LinAlgError, ValueError):  # singular, or a parameter left its range
                lam *= 10.0
                continue
            cost_new, w_new = _huber(e_new, prob.huber_px)
            if cost_new < cost:
                improved = True
                rel = 0.0 if _moved_px(cam, cam_new, probe) < xtol_px else (cost - cost_new) / max(cost, 1e-300)
                x, frames, cam, e, n, cost, w = x_new, f_new, cam_new, e_new, n_new, cost_new, w_new
                near = Linearisation.at(cam, rays, ok)
                lam = max(lam / 10.0, 1e-15)
                break
            lam *= 10.0
        if callback is not None:
            callback(it, cost)
        if not improved or rel < ftol:
            converged = True
            break
    return SolveResult(cam, frames, e, n, converged, it)
