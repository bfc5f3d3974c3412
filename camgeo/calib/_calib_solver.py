"""The calibration solver: robust Levenberg-Marquardt over intrinsics, extrinsics and board poses.

The unknowns split in two: *global* ones (the free intrinsics of every camera and, in a rig, the
pose ``T_cam_ref`` of every camera but the reference) and *local* ones (one board pose
``T_ref_board`` per frame -- per view in a mono calibration, per time in a rig).  A residual (the
pixel error of one corner seen by one camera) touches the globals of its camera and the pose of its
own frame only, so the normal equations are block-arrow shaped and the poses are eliminated frame
by frame (Schur complement): the system solved per step has the size of the globals, and the cost
of a step grows linearly with the number of frames.

Residuals are ``project(R_c (R_k X + t_k) + t_c) - uv`` (pixels), weighted by a robust loss of
their norm (Huber or Cauchy, iteratively reweighted); rotations are updated on the left,
``R <- exp(w) R``, translations additively.  The damping is Marquardt's (``mu`` times the running
maximum of the diagonal of ``J^T W J``, so fx in hundreds of pixels and k4 near 1e-4 are damped
alike), updated by Nielsen's rule; a step that leaves a model's domain or makes an observed corner
unprojectable is refused like one that raises the cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ._calib_init import Pose, skew, so3_exp
from ._calib_jac import project, project_jacobian
from ._robust import cauchy_cost, cauchy_weights, huber_cost, huber_weights

LOSSES = ("huber", "cauchy", "none")


@dataclass
class Loss:
    """A robust loss of the residual norm ``e`` (pixels) with scale ``delta``."""

    kind: str = "huber"
    delta: float = 1.0

    def cost(self, e: np.ndarray) -> np.ndarray:
        if self.kind == "huber":
            return huber_cost(e, self.delta)
        if self.kind == "cauchy":
            return cauchy_cost(e, self.delta)
        return 0.5 * e * e

    def weight(self, e: np.ndarray) -> np.ndarray:
        if self.kind == "huber":
            return huber_weights(e, self.delta)
        if self.kind == "cauchy":
            return cauchy_weights(e, self.delta)
        return np.ones_like(e)


@dataclass
class Cam:
    """One camera of the problem: model class, image size, current parameters, names to optimise."""

    cls: Any
    size: Tuple[int, int]
    params: Dict[str, float]
    free: List[str]


@dataclass
class Obs:
    """The corners one camera saw: object points, pixels, frame index and whether each is used."""

    obj: np.ndarray
    uv: np.ndarray
    frame: np.ndarray
    active: np.ndarray


@dataclass
class State:
    """Current values: parameters per camera, ``T_cam_ref`` per camera (the first is the identity and
    stays so), ``T_ref_board`` per frame."""

    params: List[Dict[str, float]]
    ext: List[Pose]
    R: np.ndarray
    t: np.ndarray

    def copy(self) -> State:
        return State([dict(p) for p in self.params], [(R.copy(), t.copy()) for R, t in self.ext],
                     self.R.copy(), self.t.copy())


@dataclass
class Problem:
    """Cameras, their observations and the frame count; ``rig``: optimise ``T_cam_ref`` of cameras >= 1."""

    cams: List[Cam]
    obs: List[Obs]
    n_frames: int
    rig: bool = False
    method: str = "autograd"
    poses_fixed: bool = False
    offsets: List[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.offsets, n = [], 0
        for c in self.cams:
            self.offsets.append(n)
            n += len(c.free)
        self.n_intr = n
        self.n_global = n + (6 * (len(self.cams) - 1) if self.rig else 0)

    def ext_offset(self, c: int) -> int:
        return self.n_intr + 6 * (c - 1)


@dataclass
class Eval:
    """Residuals ``(N, 2)`` of every observation (cameras concatenated), validity, frames and, with
    the Jacobian, ``d r / d globals`` ``(N, 2, G)`` and ``d r / d own frame pose`` ``(N, 2, 6)``."""

    r: np.ndarray
    valid: np.ndarray
    frame: np.ndarray
    Jg: Optional[np.ndarray] = None
    Jl: Optional[np.ndarray] = None


def _points(state: State, c: int, ob: Obs) -> Tuple[np.ndarray, np.ndarray]:
    """The board corners of ``ob`` in the reference frame and in camera ``c``'s frame."""
    Rk, tk = state.R[ob.frame], state.t[ob.frame]
    p_ref = np.einsum("nij,nj->ni", Rk, ob.obj) + tk
    Rc, tc = state.ext[c]
    return p_ref, p_ref @ Rc.T + tc


def evaluate(pb: Problem, state: State, jacobian: bool) -> Optional[Eval]:
    """Residuals (and Jacobians) at ``state``; ``None`` when a camera's parameters leave its domain."""
    rs, oks, frames, Jgs, Jls = [], [], [], [], []
    for c, (cam, ob) in enumerate(zip(pb.cams, pb.obs)):
        p_ref, p_c = _points(state, c, ob)
        if not jacobian:
            got = project(cam.cls, cam.size, state.params[c], p_c)
            if got is None:
                return None
            rs.append(got[0] - ob.uv)
            oks.append(got[1])
            frames.append(ob.frame)
            continue
        jac = project_jacobian(cam.cls, cam.size, state.params[c], cam.free, p_c, pb.method)
        if jac is None:
            return None
        uv, ok, Jp, Jx = jac
        rs.append(uv - ob.uv)
        oks.append(ok)
        frames.append(ob.frame)
        Rc = state.ext[c][0]
        n = len(ob.obj)
        Jg = np.zeros((n, 2, pb.n_global))
        Jg[:, :, pb.offsets[c]:pb.offsets[c] + len(cam.free)] = Jp
        if pb.rig and c > 0:
            o = pb.ext_offset(c)
            Jg[:, :, o:o + 3] = -np.einsum("naj,njk->nak", Jx, skew(p_ref @ Rc.T))
            Jg[:, :, o + 3:o + 6] = Jx
        JxR = Jx @ Rc
        Rk_X = np.einsum("nij,nj->ni", state.R[ob.frame], ob.obj)
        Jls.append(np.concatenate([-np.einsum("naj,njk->nak", JxR, skew(Rk_X)), JxR], axis=2))
        Jgs.append(Jg)
    out = Eval(np.concatenate(rs), np.concatenate(oks), np.concatenate(frames))
    if jacobian:
        out.Jg, out.Jl = np.concatenate(Jgs), np.concatenate(Jls)
    return out


def active_mask(pb: Problem) -> np.ndarray:
    return np.concatenate([ob.active for ob in pb.obs])


def robust_cost(ev: Eval, active: np.ndarray, loss: Loss) -> float:
    e = np.linalg.norm(ev.r[active], axis=-1)
    return float(np.sum(loss.cost(e)))


@dataclass
class Normal:
    """The normal equations, poses not yet eliminated: ``U`` (G, G), ``V`` (K, 6, 6), ``W`` (K, G, 6),
    gradients ``gg`` (G,) and ``gl`` (K, 6)."""

    U: np.ndarray
    V: np.ndarray
    W: np.ndarray
    gg: np.ndarray
    gl: np.ndarray


def normal_equations(ev: Eval, w: np.ndarray, n_frames: int) -> Normal:
    """``J^T W J`` and ``J^T W r`` in blocks; ``w`` (N,) weights (0 for unused corners).

    One small dense product per frame (its corners' ``[J_globals | J_pose]``): no large temporaries,
    and matrices too small for a threaded BLAS to contend for the cores."""
    assert ev.Jg is not None and ev.Jl is not None
    G = ev.Jg.shape[2]
    J = np.concatenate([ev.Jg, ev.Jl], axis=2)
    order = np.argsort(ev.frame, kind="stable")
    f = ev.frame[order]
    bounds = np.flatnonzero(np.r_[True, f[1:] != f[:-1], True])
    U = np.zeros((G, G))
    gg = np.zeros(G)
    V = np.zeros((n_frames, 6, 6))
    W = np.zeros((n_frames, G, 6))
    gl = np.zeros((n_frames, 6))
    for a, b in zip(bounds[:-1], bounds[1:]):
        idx = order[a:b]
        A = J[idx].reshape(-1, G + 6)
        wA = A * np.repeat(w[idx], 2)[:, None]
        H = wA.T @ A
        g = wA.T @ ev.r[idx].reshape(-1)
        k = int(f[a])
        U += H[:G, :G]
        W[k] = H[:G, G:]
        V[k] = H[G:, G:]
        gg += g[:G]
        gl[k] = g[G:]
    return Normal(U, V, W, gg, gl)


def schur(ne: Normal, dg: np.ndarray, dl: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(S, b, Vinv)``: the reduced system ``S hg = b`` of the globals, damped by ``dg`` / ``dl``
    (added to the diagonals), and the inverse damped pose blocks."""
    Vd = ne.V + dl[:, :, None] * np.eye(6)
    Vinv = np.linalg.inv(Vd)
    WVi = np.einsum("kgi,kij->kgj", ne.W, Vinv)
    S = ne.U + np.diag(dg) - np.einsum("kgi,khi->gh", WVi, ne.W)
    b = -ne.gg + np.einsum("kgi,ki->g", WVi, ne.gl)
    return S, b, Vinv


def _solve_scaled(S: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``S^-1 b`` with Jacobi scaling (the globals span many orders of magnitude)."""
    if len(b) == 0:
        return b
    d = np.sqrt(np.maximum(np.diag(S), 1e-300))
    x = np.linalg.lstsq(S / d[:, None] / d[None, :], b / d, rcond=1e-14)[0]
    return x / d


def apply_step(pb: Problem, state: State, hg: np.ndarray, hl: np.ndarray) -> State:
    """``state`` moved by the global step ``hg`` and the pose steps ``hl`` (K, 6)."""
    new = state.copy()
    for c, cam in enumerate(pb.cams):
        o = pb.offsets[c]
        for j, name in enumerate(cam.free):
            new.params[c][name] = float(state.params[c][name] + hg[o + j])
        if pb.rig and c > 0:
            e = pb.ext_offset(c)
            R, t = state.ext[c]
            new.ext[c] = (so3_exp(hg[e:e + 3]) @ R, t + hg[e + 3:e + 6])
    new.R = so3_exp(hl[:, :3]) @ state.R
    new.t = state.t + hl[:, 3:]
    return new


def _step(pb: Problem, ne: Normal, dg: np.ndarray, dl: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The damped Gauss-Newton step ``(global, per-frame pose)``."""
    if pb.poses_fixed:
        return _solve_scaled(ne.U + np.diag(dg), -ne.gg), np.zeros_like(ne.gl)
    S, b, Vinv = schur(ne, dg, dl)
    hg = _solve_scaled(S, b)
    return hg, np.einsum("kij,kj->ki", Vinv, -ne.gl - np.einsum("kgi,g->ki", ne.W, hg))


@dataclass
class SolveInfo:
    """How a solve ended: iterations (Jacobians computed), whether it met its tolerance, final robust cost."""

    iterations: int
    converged: bool
    cost: float


def _trial_cost(pb: Problem, trial: State, active: np.ndarray, loss: Loss) -> float:
    ev = evaluate(pb, trial, jacobian=False)
    if ev is None or not bool(np.all(ev.valid[active])):
        return math.inf
    return robust_cost(ev, active, loss)


def solve(pb: Problem, state: State, loss: Loss, max_iterations: int = 100,
          tol: float = 1e-10) -> Tuple[State, SolveInfo]:
    """Robust LM from ``state``; corners unprojectable at the start are deactivated first."""
    ev = evaluate(pb, state, jacobian=True)
    if ev is None:
        raise ValueError("the start of the solve is outside the model's domain")
    _deactivate(pb, ev.valid)
    active = active_mask(pb)
    cost = robust_cost(ev, active, loss)
    mu, nu, it, converged = 1e-4, 2.0, 1, False
    dmax_g = np.zeros(pb.n_global)
    dmax_l = np.zeros((pb.n_frames, 6))
    while it < max_iterations and not converged:
        w = loss.weight(np.linalg.norm(ev.r, axis=-1)) * active
        ne = normal_equations(ev, w, pb.n_frames)
        dmax_g = np.maximum(dmax_g, np.maximum(np.diag(ne.U), 1e-12))
        dmax_l = np.maximum(dmax_l, np.maximum(np.einsum("kii->ki", ne.V), 1e-12))
        gscale = np.r_[np.abs(ne.gg) / np.sqrt(dmax_g), (np.abs(ne.gl) / np.sqrt(dmax_l)).ravel()]
        if cost <= 1e-24 * max(1, int(active.sum())) or float(gscale.max(initial=0.0)) <= tol * math.sqrt(2 * cost):
            converged = True
            break
        while True:
            hg, hl = _step(pb, ne, mu * dmax_g, mu * dmax_l)
            pred = 0.5 * (float(hg @ (mu * dmax_g * hg - ne.gg)) + float(np.sum(hl * (mu * dmax_l * hl - ne.gl))))
            trial = apply_step(pb, state, hg, hl)
            new_cost = _trial_cost(pb, trial, active, loss)
            rho = (cost - new_cost) / pred if pred > 0 and math.isfinite(new_cost) else -1.0
            if rho > 0:
                nev = evaluate(pb, trial, jacobian=True)
                assert nev is not None
                drop, cost, state, ev = cost - new_cost, new_cost, trial, nev
                it += 1
                mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                converged = drop <= tol * cost
                break
            mu *= nu
            nu *= 2.0
            if mu > 1e16:
                converged = True  # no step lowers the cost: a minimum to the residuals' precision
                break
    return state, SolveInfo(it, converged, cost)


def _deactivate(pb: Problem, valid: np.ndarray) -> None:
    """Mark corners the current cameras cannot project as unused."""
    i = 0
    for ob in pb.obs:
        n = len(ob.obj)
        ob.active &= valid[i:i + n]
        i += n


def covariance_unscaled(pb: Problem, state: State, loss: Loss) -> Tuple[np.ndarray, Eval]:
    """``(S0, eval)``: the undamped reduced normal matrix of the globals at ``state`` (its inverse is
    the globals' covariance at unit pixel noise) and the residuals there."""
    ev = evaluate(pb, state, jacobian=True)
    if ev is None:
        raise ValueError("the solution is outside the model's domain")
    active = active_mask(pb)
    w = loss.weight(np.linalg.norm(ev.r, axis=-1)) * active
    ne = normal_equations(ev, w, pb.n_frames)
    S, _, _ = schur(ne, np.zeros(pb.n_global), np.full((pb.n_frames, 6), 1e-300))
    return 0.5 * (S + S.T), ev


def split_residuals(pb: Problem, r: np.ndarray) -> List[np.ndarray]:
    """The concatenated residuals ``(N, 2)`` cut back into one array per camera."""
    out, i = [], 0
    for ob in pb.obs:
        out.append(r[i:i + len(ob.obj)])
        i += len(ob.obj)
    return out


def make_state(params: Sequence[Dict[str, float]], poses: Sequence[Pose],
               ext: Optional[Sequence[Pose]] = None) -> State:
    """A state from per-camera parameters, per-frame poses ``T_ref_board`` and ``T_cam_ref`` per camera."""
    R = np.stack([np.asarray(p[0], dtype=np.float64) for p in poses])
    t = np.stack([np.asarray(p[1], dtype=np.float64) for p in poses])
    if ext is None:
        ext = [(np.eye(3), np.zeros(3)) for _ in params]
    return State([dict(p) for p in params], [(np.array(a, float), np.array(b, float)) for a, b in ext], R, t)
