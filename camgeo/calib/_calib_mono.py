"""One camera from board views: the start, the conversion to the requested model, the joint refinement
and the rejection of outliers (the stages behind :func:`camgeo.calibrate`).

1. Start: an equidistant camera (principal point at the image centre, focal by
   :func:`._calib_init.focal_search`) or the caller's ``init``; board poses from the bearings.
2. Start refinement: joint LM on a Kannala-Brandt camera, first focal lengths and principal point,
   then with k1..k4 (skipped when ``init`` is given: the init's own model is refined instead).
3. Conversion: :func:`camgeo.fit` of the requested model to the start camera over the cone of
   incidence angles the corners cover (parameters held by ``fix`` keep their values).
4. Joint robust LM over the requested model's free parameters and every pose, then outlier rounds:
   corners beyond ``outlier_sigma`` robust standard deviations and views whose RMS lies that far
   beyond the views' median (MAD spread) are dropped and the solve repeated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..cameras import CameraModel, model_class
from ._calib_init import Pose, focal_search, poses_from_camera
from ._calib_solver import Cam, Loss, Obs, Problem, SolveInfo, State, make_state, solve
from .errors import EstimationError

View = Tuple[np.ndarray, np.ndarray]

#: Parameters a board calibration holds at their init value (0) unless ``free=`` names them: OpenCV's
#: rational k4..k6, thin prism s1..s4 and Scheimpflug tilt (cv2.calibrateCamera's default flags).
FIXED_BY_DEFAULT: Dict[str, Tuple[str, ...]] = {
    "opencv": ("k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y"),
}
#: Models that cannot represent rays at 90 degrees or more.
PERSPECTIVE = ("pinhole", "opencv", "division")
#: Fewest corners a view must keep to count (a pose has 6 unknowns).
MIN_CORNERS = 6
#: The conversion to the requested model fits at most this many corners, this many iterations per start.
NCONV, CONV_IT = 400, 40


@dataclass
class MonoFit:
    """What the mono pipeline hands to :class:`camgeo.calib.calibrate.CalibrationResult`."""

    camera: CameraModel
    problem: Problem
    state: State
    info: SolveInfo
    loss: Loss
    frames: List[int]  # input index of each frame
    dropped: Dict[int, str] = field(default_factory=dict)  # input index -> reason
    start_model: str = "kannala_brandt"


def free_names(cls: Any, fix: Sequence[str], free: Sequence[str]) -> List[str]:
    """The parameters to optimise: all but :data:`FIXED_BY_DEFAULT` (unless in ``free``) and ``fix``."""
    for what, names in (("fix", fix), ("free", free)):
        bad = [n for n in names if n not in cls.param_names]
        if bad:
            raise ValueError(f"{what} names unknown parameter(s) {bad} of {cls.model!r}; its parameters are "
                             f"{list(cls.param_names)}")
    both = sorted(set(fix) & set(free))
    if both:
        raise ValueError(f"parameter(s) {both} are named by both fix and free")
    held = set(fix) | (set(FIXED_BY_DEFAULT.get(cls.model, ())) - set(free))
    return [n for n in cls.param_names if n not in held]


def _loss(kind: str, scale: float) -> Loss:
    return Loss(kind, float(scale))


def _problem(cls: Any, size: Tuple[int, int], params: Dict[str, float], free: List[str],
             views: Sequence[View], method: str) -> Problem:
    obj = np.concatenate([v[0] for v in views])
    uv = np.concatenate([v[1] for v in views])
    frame = np.concatenate([np.full(len(v[0]), k) for k, v in enumerate(views)])
    ob = Obs(obj, uv, frame, np.ones(len(obj), dtype=bool))
    return Problem([Cam(cls, size, dict(params), list(free))], [ob], len(views), method=method)


def _run(pb: Problem, state: State, loss: Loss, max_iterations: int) -> Tuple[State, SolveInfo]:
    state, info = solve(pb, state, loss, max_iterations)
    pb.cams[0].params = dict(state.params[0])
    return state, info


def _adaptive(pb: Problem, state: State, kind: str, floor: float) -> Loss:
    """A loss whose scale follows the current residuals (for the start stages, far from the minimum)."""
    from ._calib_solver import evaluate

    ev = evaluate(pb, state, jacobian=False)
    e = np.linalg.norm(ev.r[ev.valid], axis=-1) if ev is not None and ev.valid.any() else np.array([floor])
    return Loss("huber" if kind == "none" else kind, max(floor, 3.0 * float(np.median(e))))


def _usable(views: Sequence[View], poses: Sequence[Optional[Pose]], keep: List[int],
            dropped: Dict[int, str]) -> Tuple[List[View], List[Pose], List[int]]:
    vs, ps, ks = [], [], []
    for v, p, k in zip(views, poses, keep):
        if p is None:
            dropped[k] = "board pose undetermined (corners collinear or not unprojectable)"
        else:
            vs.append(v)
            ps.append(p)
            ks.append(k)
    return vs, ps, ks


def _start(views: Sequence[View], size: Tuple[int, int], init: Optional[CameraModel], kind: str, scale: float,
           method: str, max_iterations: int, keep: List[int], dropped: Dict[int, str]
           ) -> Tuple[CameraModel, List[View], List[Pose], List[int]]:
    """The refined start camera and the views with a pose (their poses and input indices)."""
    if init is not None:
        cls, params = type(init), dict(init.params)
        poses = poses_from_camera(init, views)
        stages = [free_names(cls, (), ())]
    else:
        cls = model_class("kannala_brandt")
        c = ((size[0] - 1) / 2.0, (size[1] - 1) / 2.0)
        f = focal_search(views, c)
        params = {"fx": f, "fy": f, "cx": c[0], "cy": c[1], "k1": 0.0, "k2": 0.0, "k3": 0.0, "k4": 0.0}
        poses = poses_from_camera(cls(width=size[0], height=size[1], **params), views)
        stages = [["fx", "fy", "cx", "cy"], list(cls.param_names)]
    vs, ps, ks = _usable(views, poses, keep, dropped)
    if not vs:
        raise EstimationError("no view gives a board pose: the corners of every view are collinear or the start "
                              "camera cannot unproject them")
    state = make_state([params], ps)
    for names in stages:
        pb = _problem(cls, size, state.params[0], names, vs, method)
        state, _ = _run(pb, state, _adaptive(pb, state, kind, scale), max_iterations)
    return cls(width=size[0], height=size[1], **state.params[0]), vs, [(R, t) for R, t in zip(state.R, state.t)], ks


def _max_incidence(camera: CameraModel, views: Sequence[View]) -> float:
    rays, ok = camera.unproject(np.concatenate([v[1] for v in views]))
    z = np.clip(np.asarray(rays)[np.asarray(ok), 2], -1.0, 1.0)
    return float(np.arccos(z).max()) if len(z) else 0.0


def _convert(start: CameraModel, cls: Any, free: List[str], held: Dict[str, float], views: Sequence[View],
             method: str) -> Dict[str, float]:
    """Parameters of ``cls`` reproducing ``start`` on the corners' rays (up to 400 of them): a short
    LM from each of :func:`camgeo.fit`'s starts for the model, the best kept (a start that cannot
    project every ray counts each lost one as a 100 px error)."""
    from .fitting import _starts

    uv = np.concatenate([v[1] for v in views])
    rays, ok = start.unproject(uv)
    rays, uv = np.asarray(rays)[np.asarray(ok)], uv[np.asarray(ok)]
    z = np.clip(rays[:, 2], -1.0, 1.0)
    tmax = float(np.arccos(z).max()) if len(z) else 0.0
    if cls.model in PERSPECTIVE and tmax >= math.radians(85.0):
        raise EstimationError(
            f"model {cls.model!r} cannot represent rays at 90 degrees or more off-axis, and the corners reach "
            f"{math.degrees(tmax):.0f} degrees: choose a fisheye model (kannala_brandt, double_sphere, ...)")
    sel = np.linspace(0, len(uv) - 1, min(len(uv), NCONV)).astype(int)
    names = [n for n in cls.param_names if n in free or n not in held]
    best, best_cost = None, math.inf
    for s in _starts(cls.model, start):
        x0 = {n: float(cls.defaults.get(n, 0.0)) for n in cls.param_names}
        x0.update({k: float(v) for k, v in s.items() if k in cls.param_names})
        x0.update(held)
        ob = Obs(rays[sel], uv[sel], np.zeros(len(sel), dtype=int), np.ones(len(sel), dtype=bool))
        pb = Problem([Cam(cls, start.size, x0, names)], [ob], 1, method=method, poses_fixed=True)
        try:
            st, info = solve(pb, make_state([x0], [(np.eye(3), np.zeros(3))]), Loss("none"), CONV_IT)
        except ValueError:
            continue
        cost = info.cost + 0.5 * 100.0 ** 2 * int(np.sum(~ob.active))
        if cost < best_cost:
            best, best_cost = st.params[0], cost
    if best is None:
        raise EstimationError(f"no start of model {cls.model!r} can project the corners' rays")
    return best


def held_values(cls: Any, free: List[str], init: Optional[CameraModel]) -> Dict[str, float]:
    """Values of the held parameters known before the fit: the init's (same model) or the model's defaults."""
    out: Dict[str, float] = {}
    for n in cls.param_names:
        if n in free:
            continue
        if init is not None and type(init) is cls:
            out[n] = float(init.params[n])
        elif n in cls.defaults:
            out[n] = float(cls.defaults[n])
    return out


def _subset(pb: Problem, state: State, frames: List[int]) -> Tuple[Problem, State]:
    """The problem and state restricted to the frames ``frames`` (renumbered in that order)."""
    ob = pb.obs[0]
    new_index = {f: i for i, f in enumerate(frames)}
    sel = np.isin(ob.frame, frames)
    frame = np.array([new_index[int(f)] for f in ob.frame[sel]], dtype=int)
    nob = Obs(ob.obj[sel], ob.uv[sel], frame, ob.active[sel].copy())
    npb = Problem(pb.cams, [nob], len(frames), method=pb.method)
    return npb, State(state.params, state.ext, state.R[frames], state.t[frames])


def _outlier_round(pb: Problem, state: State, k: float, inputs: List[int],
                   dropped: Dict[int, str]) -> Tuple[Problem, State, List[int], bool]:
    """Drop corners beyond ``k`` robust sigmas and views far beyond the views' median RMS."""
    from ._calib_solver import evaluate

    ob = pb.obs[0]
    ev = evaluate(pb, state, jacobian=False)
    assert ev is not None
    e = np.linalg.norm(ev.r, axis=-1)
    act = ob.active & ev.valid
    sigma = 1.4826 * float(np.median(np.abs(ev.r[act]))) if act.any() else 0.0
    out = act & (e > max(k * sigma, 0.05))
    ob.active &= ~out
    rms = np.array([math.sqrt(float(np.mean(e[(ob.frame == f) & ob.active] ** 2)))
                    if np.any((ob.frame == f) & ob.active) else math.inf for f in range(pb.n_frames)])
    counts = np.array([int(np.sum((ob.frame == f) & ob.active)) for f in range(pb.n_frames)])
    med = float(np.median(rms[np.isfinite(rms)])) if np.isfinite(rms).any() else 0.0
    mad = float(np.median(np.abs(rms[np.isfinite(rms)] - med))) if np.isfinite(rms).any() else 0.0
    keep = []
    lost = np.array([int(np.sum((ob.frame == f) & out)) for f in range(pb.n_frames)])
    total = np.array([int(np.sum(ob.frame == f)) for f in range(pb.n_frames)])
    for f in range(pb.n_frames):
        if lost[f] > total[f] // 2:
            dropped[inputs[f]] = (f"outlier view: {lost[f]} of its {total[f]} corners beyond {k:g} robust sigmas "
                                  f"({max(k * sigma, 0.05):.3g} px)")
        elif counts[f] < MIN_CORNERS:
            dropped[inputs[f]] = f"{counts[f]} corners left after outlier rejection (< {MIN_CORNERS})"
        elif pb.n_frames >= 4 and rms[f] > med + k * 1.4826 * mad and rms[f] > 2.0 * med + 0.05:
            dropped[inputs[f]] = f"outlier view: rms {rms[f]:.3g} px against the views' median {med:.3g} px"
        else:
            keep.append(f)
    if not keep:
        raise EstimationError("every view was rejected as an outlier: the corners do not fit one camera")
    changed = bool(out.any()) or len(keep) < pb.n_frames
    if len(keep) < pb.n_frames:
        pb, state = _subset(pb, state, keep)
    return pb, state, [inputs[f] for f in keep], changed


def calibrate_views(views: Sequence[View], size: Tuple[int, int], model: str, init: Optional[CameraModel],
                    fix: Sequence[str], free: Sequence[str], robust: str, robust_scale: float,
                    outlier_sigma: Optional[float], method: str, max_iterations: int,
                    keep: List[int], dropped: Dict[int, str]) -> MonoFit:
    """The stages of the module docstring on views already checked (``keep``: their input indices)."""
    cls = model_class(model)
    names = free_names(cls, fix, free)
    held = held_values(cls, names, init)
    if init is not None and type(init) is cls:
        start, vs, ks = init, list(views), list(keep)
        vs, ps, ks = _usable(vs, poses_from_camera(init, vs), ks, dropped)
        params = {**dict(init.params), **held}
    else:
        start, vs, ps, ks = _start(views, size, init, robust, robust_scale, method, max_iterations, keep, dropped)
        params = start.params if start.model == cls.model else _convert(start, cls, names, held, vs, method)
        params = {**params, **held}
    if not vs:
        raise EstimationError("no view gives a board pose (corners collinear, or not unprojectable by init)")
    loss = _loss(robust, robust_scale)
    pb = _problem(cls, size, params, names, vs, method)
    state = make_state([params], ps)
    state, info = _run(pb, state, loss, max_iterations)
    for _ in range(3 if outlier_sigma is not None else 0):
        pb, state, ks, changed = _outlier_round(pb, state, float(outlier_sigma or 0.0), ks, dropped)
        if not changed:
            break
        state, info = _run(pb, state, loss, max_iterations)
    camera = cls(width=size[0], height=size[1], **state.params[0])
    return MonoFit(camera, pb, state, info, loss, ks, dropped, start.model)


def holdout_indices(holdout: Any, n: int) -> List[int]:
    """Positions (into the usable views) held back: a fraction, a count, or explicit positions."""
    if isinstance(holdout, bool) or holdout is None:
        raise TypeError(f"holdout must be a fraction, a count or view indices, got {holdout!r}")
    if isinstance(holdout, float):
        if not 0.0 <= holdout < 1.0:
            raise ValueError(f"holdout as a fraction must lie in [0, 1), got {holdout}")
        count = int(round(holdout * n))
    elif isinstance(holdout, int):
        count = holdout
    else:
        return sorted({int(i) for i in holdout})
    if not 0 <= count <= n - 3:
        raise ValueError(f"holdout={holdout!r} leaves fewer than 3 of the {n} views to calibrate on")
    return [int(i) for i in np.round(np.linspace(0, n - 1, count + 2)[1:-1])] if count else []


def holdout_rms(camera: CameraModel, views: Sequence[Tuple[np.ndarray, np.ndarray]], robust: str) -> float:
    """RMS (pixels) over held-back views of the corners after fitting each view's pose alone."""
    from ._calib_solver import evaluate

    poses = poses_from_camera(camera, views)
    got = [(views[k], p) for k, p in enumerate(poses) if p is not None]
    if not got:
        return math.nan
    pb = _problem(type(camera), camera.size, dict(camera.params), [], [v for v, _ in got], "numeric")
    state, _ = solve(pb, make_state([camera.params], [p for _, p in got]), Loss(robust), 50)
    ev = evaluate(pb, state, jacobian=False)
    if ev is None:
        return math.nan
    e = np.where(ev.valid, np.linalg.norm(ev.r, axis=1), 100.0)  # a corner it cannot project: 100 px
    return math.sqrt(float(np.mean(e * e)))
