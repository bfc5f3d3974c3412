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
rays (:class:`Linearisation`): the exact inverse is used at most once per solve (not at all when the
caller has the rays of the start camera), so no inverse (for Kannala-Brandt a table) is built for every
trial camera; a trial's Newton steps stop once every ray reprojects onto its pixel.  NumPy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..cameras.base import CameraModel
from ..rotation import rotation_from_rotvec
from ._robust import huber
from .lines import _cross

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
    start: Optional[Linearisation] = None  # at the rays of ``pixels`` through the start camera, when known
    counts: np.ndarray = field(init=False)
    segment: np.ndarray = field(init=False)  # (M,) piece of each point
    weight: np.ndarray = field(init=False)  # (J,) weight of each piece's Manhattan residual

    def __post_init__(self) -> None:
        self.counts = np.diff(np.r_[self.starts, len(self.pixels)])
        self.segment = np.repeat(np.arange(len(self.starts)), self.counts)
        mean_scale = np.add.reduceat(self.scale, self.starts) / self.counts
        self.weight = np.sqrt(self.counts) * mean_scale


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
    ends = _cross(rays[prob.starts], rays[prob.starts + prob.counts - 1])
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
    def at(cam: CameraModel, rays: np.ndarray, ok: np.ndarray, eps: float = 1e-6,
           uv: Optional[np.ndarray] = None) -> Linearisation:
        """At given rays of ``cam`` (projections only; ``uv``: their projections, when known)."""
        ok = ok & np.all(np.isfinite(rays), axis=1)
        rays = np.where(ok[:, None], rays, np.array([0.0, 0.0, 1.0]))
        helper = np.where(np.abs(rays[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
        t1 = _cross(rays, helper)
        t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
        t2 = _cross(rays, t1)
        if uv is None:
            u0 = np.asarray(cam.project(rays)[0])
        else:
            u0 = np.array(uv, dtype=np.float64)
            if not ok.all():  # the stand-in rays of invalid points
                u0[~ok] = np.asarray(cam.project(rays[~ok])[0])
        u1, _ = cam.project(rays + eps * t1)
        u2, _ = cam.project(rays + eps * t2)
        jac = np.stack([(np.asarray(u1) - u0) / eps, (np.asarray(u2) - u0) / eps], axis=-1)  # (M, 2, 2)
        det = jac[:, 0, 0] * jac[:, 1, 1] - jac[:, 0, 1] * jac[:, 1, 0]
        ok = ok & (np.abs(det) > 1e-12)
        safe = np.where(ok, det, 1.0)
        jinv = np.stack([np.stack([jac[:, 1, 1], -jac[:, 0, 1]], -1),
                         np.stack([-jac[:, 1, 0], jac[:, 0, 0]], -1)], axis=1) / safe[:, None, None]
        return Linearisation(rays, ok, t1, t2, jinv, np.abs(det))

    def rays_of(self, cam: CameraModel, pixels: np.ndarray, steps: int = 1, tol_px: Optional[float] = None,
                converged_px: float = 1e-8) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray], bool]:
        """``(rays, ok, projections, converged)`` of ``pixels`` through ``cam`` (near the linearised camera)
        by up to ``steps`` chord-Newton steps (the Jacobian held).  With ``tol_px`` the steps stop once every
        ray reprojects within ``converged_px`` of its pixel (``converged``), rays whose projection misses its
        pixel by more than ``tol_px`` are invalid, and the rays' projections come back too (else ``None``).
        Invalid rays are zero."""
        r, good = self.rays, self.ok.copy()
        uv, converged = None, False
        for s in range(steps + 1):
            if s == steps and tol_px is None:
                break
            uv_s, ok = cam.project(r)
            uv, ok = np.asarray(uv_s), np.asarray(ok, dtype=bool)
            err = pixels - uv
            if tol_px is not None:
                miss = np.sqrt(np.einsum("mi,mi->m", err, err))
                converged = float(np.max(miss[good & ok], initial=0.0)) < converged_px
                if converged or s == steps:
                    good &= ok & (miss < tol_px)
                    break
            ab = np.einsum("mij,mj->mi", self.jinv, err)
            r = r + ab[:, :1] * self.t1 + ab[:, 1:] * self.t2
            norm = np.sqrt(np.einsum("mc,mc->m", r, r))[:, None]
            good &= ok & np.isfinite(norm[:, 0]) & (norm[:, 0] > 0.5)
            r = np.where(good[:, None], r / np.where(good[:, None], norm, 1.0), self.rays)
        return np.where(good[:, None], r, 0.0), good, (uv if tol_px is not None else None), converged

    def pixel_scale(self) -> np.ndarray:
        """Pixels per radian at each ray (the square root of the projection's area scale)."""
        s = np.sqrt(self.det)
        fallback = float(np.median(s[self.ok])) if self.ok.any() else 1.0
        return np.where(self.ok, s, fallback)


@dataclass(frozen=True)
class Evaluation:
    """The residuals of one camera and frames: plumb residuals (M,) then Manhattan residuals (one per
    piece, 0 if none), the pieces' normals, the rays (zero where invalid), their validity, when checked
    their projections, and whether the rays reproject onto their pixels (:meth:`Linearisation.rays_of`)."""

    residuals: np.ndarray
    normals: np.ndarray
    rays: np.ndarray
    ok: np.ndarray
    uv: Optional[np.ndarray]
    converged: bool


def residuals(cam: CameraModel, prob: Problem, frames: Sequence[Optional[np.ndarray]], near: Linearisation,
              steps: int = 1, tol_px: Optional[float] = None) -> Evaluation:
    """The :class:`Evaluation` of ``cam``: rays by Newton steps through ``cam`` from ``near``
    (:meth:`Linearisation.rays_of`)."""
    rays, ok, uv, converged = near.rays_of(cam, prob.pixels, steps, tol_px)
    n = normals(rays, prob)
    plumb = np.where(ok, np.einsum("mc,mc->m", rays, n[prob.segment]) * prob.scale, _INVALID_PX)
    return Evaluation(np.concatenate([plumb, _manhattan(n, prob, frames)]), n, rays, ok, uv, converged)


def _axes(prob: Problem, frames: Sequence[Optional[np.ndarray]]) -> Tuple[np.ndarray, np.ndarray]:
    """``(used (J,) bool, direction (J, 3))`` of each piece's Manhattan axis."""
    stack = np.zeros((len(frames), 3, 3))
    has = np.zeros(len(frames), bool)
    for i, f in enumerate(frames):
        if f is not None:
            stack[i], has[i] = f, True
    used = (prob.axis >= 0) & has[prob.image]
    d = stack[prob.image, :, np.maximum(prob.axis, 0)]  # (J, 3): column axis of the piece's frame
    return used, np.where(used[:, None], d, 0.0)


def _manhattan(n: np.ndarray, prob: Problem, frames: Sequence[Optional[np.ndarray]]) -> np.ndarray:
    used, d = _axes(prob, frames)
    return np.where(used, prob.weight * np.einsum("jc,jc->j", n, d), 0.0)


def _jacobian(par: Parametrisation, x: np.ndarray, now: Evaluation, prob: Problem,
              frames: Sequence[Optional[np.ndarray]], frame_ids: Sequence[int], near: Linearisation) -> np.ndarray:
    """Forward differences over the camera parameters (the rays of a stepped camera by one Newton step
    from ``near``, the linearisation at the current rays) from the current residuals ``now`` where its rays
    have converged, else from the same one step of the current camera; analytic columns for the rotations."""
    cols = []
    base = now.residuals if now.converged else residuals(par.camera(x), prob, frames, near).residuals
    for k, h in enumerate(par.steps(x)):
        xk = x.copy()
        xk[k] += h
        try:
            ek = residuals(par.camera(xk), prob, frames, near).residuals
        except ValueError:  # at the edge of a parameter's range: step the other way
            xk[k] -= 2 * h
            ek = residuals(par.camera(xk), prob, frames, near).residuals
            h = -h
        cols.append((ek - base) / h)
    m = len(prob.pixels)
    used, d = _axes(prob, frames)
    for i in frame_ids:  # d(n . exp([w]) v) / dw = v x n
        g = np.zeros((len(base), 3))
        sel = used & (prob.image == i)
        g[m + np.flatnonzero(sel)] = prob.weight[sel, None] * _cross(d[sel], now.normals[sel])
        cols.append(g)
    return np.column_stack(cols) if cols else np.zeros((len(base), 0))


def _apply(par: Parametrisation, x: np.ndarray, frames: List[Optional[np.ndarray]], frame_ids: Sequence[int],
           delta: np.ndarray) -> Tuple[np.ndarray, List[Optional[np.ndarray]]]:
    nx = len(par.names)
    new_frames = list(frames)
    for q, i in enumerate(frame_ids):
        f = frames[i]
        assert f is not None
        new_frames[i] = rotation_from_rotvec(delta[nx + 3 * q: nx + 3 * q + 3]) @ f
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
    near = prob.start if prob.start is not None else Linearisation.of(cam, prob.pixels)
    probe = near.rays[near.ok][:: max(1, len(prob.pixels) // 400)]
    now = replace(residuals(cam, prob, frames, near, steps=0), converged=True)  # the exact inverse's rays
    cost, w = huber(now.residuals, prob.huber_px)
    lam, converged, it = 1e-4, False, 0
    for it in range(1, max_iterations + 1):
        J = _jacobian(par, x, now, prob, frames, frame_ids, near)
        A = J.T @ (J * w[:, None])
        g = J.T @ (w * now.residuals)
        D = np.diag(np.maximum(np.diag(A), 1e-12))
        improved, rel = False, 1.0
        for _ in range(10):
            try:
                delta = -np.linalg.solve(A + lam * D, g)
                x_new, f_new = _apply(par, x, frames, frame_ids, delta)
                cam_new = par.camera(x_new)
                trial = residuals(cam_new, prob, f_new, near, steps=4, tol_px=1e-3)
            except (np.linalg.LinAlgError, ValueError):  # singular, or a parameter left its range
                lam *= 10.0
                continue
            cost_new, w_new = huber(trial.residuals, prob.huber_px)
            if cost_new < cost:
                improved = True
                rel = 0.0 if _moved_px(cam, cam_new, probe) < xtol_px else (cost - cost_new) / max(cost, 1e-300)
                x, frames, cam, now, cost, w = x_new, f_new, cam_new, trial, cost_new, w_new
                near = Linearisation.at(cam, trial.rays, trial.ok, uv=trial.uv)
                lam = max(lam / 10.0, 1e-15)
                break
            lam *= 10.0
        if callback is not None:
            callback(it, cost)
        if not improved or rel < ftol:
            converged = True
            break
    return SolveResult(cam, frames, now.residuals, now.normals, converged, it)
