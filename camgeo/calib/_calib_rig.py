"""Several cameras that see one board at the same times: the stages behind :func:`camgeo.calibrate_rig`.

1. Each camera alone (:func:`._calib_mono.calibrate_views`): intrinsics, outliers, and the board pose
   ``T_cam_board`` of every time it saw the board.
2. Extrinsics ``T_cam_ref`` (``ref`` = the first camera): for each pair of cameras with common times,
   the chordal mean of ``T_b_board T_board_a`` over those times (rotations averaged and projected back
   onto SO(3), translations by their median), chained outwards from the reference over the pairs that
   share the most times.
3. One board pose ``T_ref_board`` per time (from the first camera that saw it) and a joint robust
   Levenberg-Marquardt over every camera's intrinsics, the extrinsics and the per-time poses, the
   poses eliminated per time (Schur complement), then a round of corner outlier rejection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ._calib_init import Pose, nearest_rotation
from ._calib_mono import MonoFit, calibrate_views
from ._calib_solver import Cam, Loss, Obs, Problem, SolveInfo, State, evaluate, make_state, solve
from .errors import EstimationError


@dataclass
class RigFit:
    """What the rig pipeline hands to :class:`camgeo.calib.calibrate.RigCalibrationResult`."""

    problem: Problem
    state: State
    info: SolveInfo
    loss: Loss
    times: List[int]  # time index of each frame
    mono: List[MonoFit]


def _as_T(pose: Pose) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = pose
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _board_poses(fit: MonoFit, times: List[int]) -> Dict[int, np.ndarray]:
    """Time -> ``T_cam_board`` of one camera's calibration (``times``: the time of each of its views)."""
    return {times[k]: _as_T((fit.state.R[f], fit.state.t[f])) for f, k in enumerate(fit.frames)}


def _pair(a: Dict[int, np.ndarray], b: Dict[int, np.ndarray]) -> Optional[np.ndarray]:
    """``T_b_a`` from the times both saw the board, or ``None`` when there is none."""
    common = sorted(set(a) & set(b))
    if not common:
        return None
    Ts = [b[k] @ _inv(a[k]) for k in common]
    T = np.eye(4)
    T[:3, :3] = nearest_rotation(np.sum([t[:3, :3] for t in Ts], axis=0))
    T[:3, 3] = np.median(np.stack([t[:3, 3] for t in Ts]), axis=0)
    return T


def extrinsics(poses: List[Dict[int, np.ndarray]], names: Sequence[str]) -> List[np.ndarray]:
    """``T_cam_ref`` of every camera, chained from the reference over the pairs sharing most times."""
    n = len(poses)
    out: List[Optional[np.ndarray]] = [np.eye(4)] + [None] * (n - 1)
    shared = {(i, j): len(set(poses[i]) & set(poses[j])) for i in range(n) for j in range(n) if i != j}
    while any(T is None for T in out):
        links = [(shared[(i, j)], i, j) for i in range(n) for j in range(n)
                 if i != j and out[i] is not None and out[j] is None and shared[(i, j)] > 0]
        if not links:
            lost = [names[j] for j in range(n) if out[j] is None]
            raise EstimationError(f"camera(s) {lost} never saw the board at the same time as {names[0]!r} or a "
                                  "camera linked to it: the extrinsics are unobservable")
        _, i, j = max(links)
        T_ji = _pair(poses[i], poses[j])
        assert T_ji is not None and out[i] is not None
        out[j] = T_ji @ out[i]
    return [T for T in out if T is not None]


def _frames(poses: List[Dict[int, np.ndarray]], ext: List[np.ndarray]) -> Tuple[List[int], List[Pose]]:
    """Times seen by some camera and ``T_ref_board`` there (from the first camera that saw it)."""
    times = sorted(set().union(*[set(p) for p in poses]))
    out: List[Pose] = []
    for k in times:
        c = next(i for i, p in enumerate(poses) if k in p)
        T = _inv(ext[c]) @ poses[c][k]
        out.append((T[:3, :3].copy(), T[:3, 3].copy()))
    return times, out


def _observations(fits: List[MonoFit], view_times: List[List[int]], times: List[int]) -> List[Obs]:
    """Per camera its corners (those its own calibration kept) with the frame index of their time."""
    index = {k: f for f, k in enumerate(times)}
    out = []
    for fit, vt in zip(fits, view_times):
        ob = fit.problem.obs[0]
        objs, uvs, frames, active = [], [], [], []
        for f, k in enumerate(fit.frames):  # k: index into this camera's views
            sel = ob.frame == f
            objs.append(ob.obj[sel])
            uvs.append(ob.uv[sel])
            frames.append(np.full(int(sel.sum()), index[vt[k]]))
            active.append(ob.active[sel])
        out.append(Obs(np.concatenate(objs), np.concatenate(uvs), np.concatenate(frames), np.concatenate(active)))
    return out


def _reject(pb: Problem, state: State, k: float) -> bool:
    """One round of corner outlier rejection over every camera; whether anything was dropped."""
    ev = evaluate(pb, state, jacobian=False)
    assert ev is not None
    e = np.linalg.norm(ev.r, axis=-1)
    i, changed = 0, False
    for ob in pb.obs:
        n = len(ob.obj)
        r, ei, act = ev.r[i:i + n], e[i:i + n], ob.active & ev.valid[i:i + n]
        sigma = 1.4826 * float(np.median(np.abs(r[act]))) if act.any() else 0.0
        out = act & (ei > max(k * sigma, 0.05))
        ob.active &= ~out
        changed |= bool(out.any())
        i += n
    return changed


def calibrate_rig_views(views: List[List[Tuple[np.ndarray, np.ndarray]]], view_times: List[List[int]],
                        sizes: List[Tuple[int, int]], models: List[str], inits: List[Any], fix: Sequence[str],
                        free: Sequence[str], robust: str, robust_scale: float, outlier_sigma: Optional[float],
                        method: str, max_iterations: int, names: Sequence[str],
                        dropped: List[Dict[int, str]]) -> RigFit:
    """The stages of the module docstring; ``view_times[c][i]``: the time of camera ``c``'s view ``i``."""
    fits = []
    for c in range(len(views)):
        local: Dict[int, str] = {}
        fit = calibrate_views(views[c], sizes[c], models[c], inits[c], fix, free, robust, robust_scale, outlier_sigma,
                              method, max_iterations, list(range(len(views[c]))), local)
        dropped[c].update({view_times[c][i]: why for i, why in local.items()})
        fits.append(fit)
    poses = [_board_poses(f, vt) for f, vt in zip(fits, view_times)]
    ext = extrinsics(poses, names)
    times, frame_poses = _frames(poses, ext)
    obs = _observations(fits, view_times, times)
    cams = [Cam(f.problem.cams[0].cls, sizes[c], dict(f.state.params[0]), list(f.problem.cams[0].free))
            for c, f in enumerate(fits)]
    pb = Problem(cams, obs, len(times), rig=True, method=method)
    state = make_state([c.params for c in cams], frame_poses, [(T[:3, :3], T[:3, 3]) for T in ext])
    loss = Loss(robust, robust_scale)
    state, info = solve(pb, state, loss, max_iterations)
    if outlier_sigma is not None and _reject(pb, state, float(outlier_sigma)):
        state, info = solve(pb, state, loss, max_iterations)
    for c, cam in enumerate(pb.cams):
        cam.params = dict(state.params[c])
    return RigFit(pb, state, info, loss, times, fits)


def transform(pose: Pose) -> np.ndarray:
    """The 4x4 matrix of a pose ``(R, t)``."""
    return _as_T(pose)


def rms(values: np.ndarray) -> float:
    return math.sqrt(float(np.mean(values * values))) if len(values) else math.nan


@dataclass
class RigNumbers:
    """The rig's cameras, ``T_cam_ref``, errors and per-time poses, ready for the result."""

    cameras: List[Any]
    T_cam_ref: List[np.ndarray]
    rms: float
    rms_per_camera: List[float]
    per_time_rms: List[np.ndarray]
    poses: List[Optional[Pose]]
    param_names: List[str]


def rig_numbers(fit: RigFit, names: Sequence[str], n_times: int) -> RigNumbers:
    """Errors per camera and per time, poses per time, and the qualified names of the global parameters
    (``cam0.fx`` ..., then ``cam1.rx, ry, rz, tx, ty, tz`` per non-reference camera)."""
    pb, st = fit.problem, fit.state
    ev = evaluate(pb, st, jacobian=False)
    assert ev is not None
    cams = [c.cls(width=c.size[0], height=c.size[1], **st.params[i]) for i, c in enumerate(pb.cams)]
    i, all_e, per_cam, per_time = 0, [], [], []
    for ob in pb.obs:
        n = len(ob.obj)
        e = np.linalg.norm(ev.r[i:i + n], axis=1)
        act = ob.active
        all_e.append(e[act])
        per_cam.append(rms(e[act]))
        row = np.full(n_times, math.nan)
        for f, k in enumerate(fit.times):
            sel = act & (ob.frame == f)
            if sel.any():
                row[k] = rms(e[sel])
        per_time.append(row)
        i += n
    poses: List[Optional[Pose]] = [None] * n_times
    for f, k in enumerate(fit.times):
        poses[k] = (st.R[f].copy(), st.t[f].copy())
    pnames = [f"{names[c]}.{p}" for c, cam in enumerate(pb.cams) for p in cam.free]
    pnames += [f"{names[c]}.{a}" for c in range(1, len(pb.cams)) for a in ("rx", "ry", "rz", "tx", "ty", "tz")]
    return RigNumbers(cams, [transform(e) for e in st.ext], rms(np.concatenate(all_e)), per_cam, per_time, poses,
                      pnames)
