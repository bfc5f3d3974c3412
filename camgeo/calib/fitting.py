"""Convert a camera to another model by least squares.

:func:`fit` samples pixels of the source camera's image on a regular grid, keeps
those whose ray is valid (and within ``max_angle`` of the optical axis), and
adjusts the parameters of the target model so that projecting those rays
reproduces the pixels (``scipy.optimize.least_squares``).  The target keeps the
source's image size, so the result is a drop-in replacement for the source;
``rms_px`` / ``max_px`` say how good a replacement it is.

For ``model="pinhole"`` with ``fov_deg`` the result is instead the undistortion
target: an ideal pinhole looking along the source's axis whose focal length is
the source's resolution at the image centre and whose image size covers the
requested field of view.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from ..cameras import CameraModel, model_class

__all__ = ["fit", "fit_points", "FitResult", "FitWarning", "centre_resolution"]


class FitWarning(UserWarning):
    """A fit that did not converge, or that ended far from an exact answer it could have reached
    (``FitResult.converged`` is then ``False``)."""


class FitResult(NamedTuple):
    """Result of :func:`fit`.

    Attributes:
        camera: the fitted camera.
        rms_px: root-mean-square pixel distance between the source pixels and the
            fitted camera's projections of their rays (over the fit samples).
        max_px: the largest such distance.
        n_samples: number of sampled pixels used.
        max_angle: largest incidence angle (radians) among the samples.
        converged: ``True`` when the solver met its convergence tolerance (and, for a fit of a
            camera to its own model, reached the exact answer); ``False`` comes with a
            :class:`FitWarning` that says why.
    """

    camera: CameraModel
    rms_px: float
    max_px: float
    n_samples: int
    max_angle: float
    converged: bool = True


def _result(camera: CameraModel, err: np.ndarray, max_angle: float, converged: bool = True) -> FitResult:
    """The :class:`FitResult` of ``camera`` from its per-sample pixel errors ``err`` (``inf``: not projected)."""
    return FitResult(camera, float(np.sqrt(np.mean(err ** 2))), float(err.max()), int(len(err)), max_angle,
                     converged)


# Parameters left at their defaults unless ``free=`` names them (ill-conditioned
# for a fit to a smooth lens).
_FIXED_BY_DEFAULT = {
    "opencv": ("k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y"),
}
# Residual evaluations per free parameter (plus one) allowed to the final refinement.
_REFINE_EVALS = 400
# A fit of a camera to its own model that ends above this rms (pixels) missed the exact answer.
_EXACT_RMS_PX = 1e-3
# Models that cannot represent rays at or beyond 90 degrees.
_PERSPECTIVE = ("pinhole", "opencv", "division")


def centre_resolution(camera: CameraModel) -> Tuple[float, float]:
    """Pixels per radian at the principal point, horizontally and vertically.

    Measured by unprojecting the principal point and its neighbours one pixel
    right and down; for any model this is the focal length of the pinhole that
    matches the camera at its centre.
    """
    d = 0.01
    c = np.array([[camera.cx, camera.cy], [camera.cx + d, camera.cy], [camera.cx, camera.cy + d]])
    rays, ok = camera.unproject(c)
    if not bool(np.all(ok)):
        raise ValueError(f"the principal point of {camera!r} is not a valid pixel")

    def angle(a: np.ndarray, b: np.ndarray) -> float:
        return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b))

    ax = angle(rays[0], rays[1]) / d
    ay = angle(rays[0], rays[2]) / d
    return 1.0 / ax, 1.0 / ay


def _starts(model: str, src: CameraModel) -> list:
    """Starting points for the least squares: the target matched to the source's
    centre resolution, several shape parameters for models with two basins."""
    f0x, f0y = centre_resolution(src)
    base: Dict[str, float] = {"fx": f0x, "fy": f0y, "cx": src.cx, "cy": src.cy}

    def scaled(k: float, **shape: float) -> Dict[str, float]:
        return {**base, "fx": f0x * k, "fy": f0y * k, **shape}

    if model == "mei":  # magnification at the centre: (1 + xi)
        return [scaled(1 + xi, xi=xi) for xi in (1.0, 0.5, 2.0)]
    if model == "double_sphere":  # magnification (1 + xi)
        return [scaled(1 + xi, xi=xi, alpha=a) for xi, a in ((0.0, 0.5), (0.5, 0.6), (1.0, 0.6), (-0.2, 0.55))]
    if model == "unified":
        return [scaled(1.0, alpha=a) for a in (0.5, 0.7)]
    if model == "extended_unified":
        return [scaled(1.0, alpha=a, beta=1.0) for a in (0.5, 0.7)]
    if model == "field_of_view":
        return [scaled(w / (2 * math.tan(w / 2)), w=w) for w in (1.0, 2.0)]
    return [base]


def _samples(src: CameraModel, samples: int, max_angle: Optional[float]) -> Tuple[np.ndarray, np.ndarray, float]:
    w, h = src.width, src.height
    n = int(samples)
    if n < 4:
        raise ValueError(f"samples must be >= 4, got {samples}")
    nu = max(4, int(round(n * w / max(w, h))))
    nv = max(4, int(round(n * h / max(w, h))))
    uu, vv = np.meshgrid(np.linspace(0.0, w - 1.0, nu), np.linspace(0.0, h - 1.0, nv))
    uv = np.stack([uu.ravel(), vv.ravel()], axis=-1)
    rays, ok = src.unproject(uv)
    theta = np.arccos(np.clip(rays[:, 2], -1.0, 1.0))
    if max_angle is not None:
        ok &= theta <= max_angle
    if int(ok.sum()) < 8:
        raise ValueError(f"only {int(ok.sum())} valid sample pixels in {src!r} (max_angle={max_angle}); "
                         "increase samples or max_angle")
    return uv[ok], rays[ok], float(theta[ok].max())


def _run_scipy(cls: Any, width: int, height: int, names: Sequence[str], x0: Dict[str, float],
               rays: np.ndarray, uv: np.ndarray, nfev: int, tol: float) -> Tuple[Dict[str, float], float, bool]:
    """``scipy.optimize.least_squares`` (trust region, ``x_scale="jac"``) from ``x0``."""
    from scipy.optimize import least_squares

    fixed = {k: v for k, v in x0.items() if k not in names}
    residual = _residual_fn(cls, width, height, names, fixed, rays, uv)
    start = np.array([x0[n] for n in names], dtype=np.float64)
    sol = least_squares(residual, start, method="trf", x_scale="jac", xtol=tol, ftol=tol, gtol=tol, max_nfev=nfev)
    return {**fixed, **dict(zip(names, (float(v) for v in sol.x)))}, float(sol.cost), bool(sol.status > 0)


def _penalty(width: int, height: int) -> float:
    """Residual (pixels) of a point the trial camera cannot project, or of every point when the
    trial parameters are outside the model's domain."""
    return 10.0 * max(width, height)


def _residual_fn(cls: Any, width: int, height: int, names: Sequence[str], fixed: Dict[str, float],
                 rays: np.ndarray, uv: np.ndarray) -> Any:
    """Pixel residuals (flat) of the free parameter vector; invalid projections and cameras get a penalty."""
    penalty = _penalty(width, height)

    def residual(x: np.ndarray) -> np.ndarray:
        try:
            cam = cls(width=width, height=height, **fixed, **dict(zip(names, (float(v) for v in x))))
        except (ValueError, TypeError):
            return np.full(2 * len(uv), penalty)
        pr, ok = cam.project(rays)
        r = pr - uv
        r[~ok] = penalty
        return r.ravel()

    return residual


def _torch_residuals(cls: Any, width: int, height: int, names: Sequence[str], fixed: Dict[str, float],
                     rays: np.ndarray, uv: np.ndarray) -> Any:
    """``residual(x, jacobian)``: the flat pixel residuals of the free parameters ``x`` (invalid
    projections get the penalty) and, on request, their ``(2N, P)`` Jacobian by autograd; ``None``
    when ``x`` is outside the model's domain."""
    import torch

    penalty = _penalty(width, height)
    r_t = torch.from_numpy(np.ascontiguousarray(rays, np.float64))[:, None, :]
    uv_t = torch.from_numpy(np.ascontiguousarray(uv, np.float64))
    n, m = len(names), len(uv)

    def residual(x: np.ndarray, jacobian: bool = False) -> Optional[Tuple[np.ndarray, Optional[np.ndarray]]]:
        """Flat residuals at ``x`` and, on request, their ``(2N, P)`` Jacobian; ``None`` outside the domain."""
        with torch.set_grad_enabled(jacobian):
            if jacobian:
                leaves = [torch.full((m,), float(v), dtype=torch.float64, requires_grad=True) for v in x]
                params: Dict[str, Any] = dict(zip(names, leaves))
            else:
                params = {k: float(v) for k, v in zip(names, x)}
            try:
                cam = cls(width=width, height=height, **fixed, **params)
            except (ValueError, TypeError):
                return None
            pr, ok = cam.project(r_t if jacobian else r_t[:, 0])
            if jacobian:
                pr, ok = pr[:, 0], ok[:, 0]
            res = torch.where(ok[:, None], pr - uv_t, torch.full_like(pr, penalty))
            flat = res.detach().reshape(-1).numpy()
            if not jacobian:
                return flat, None
            cols = []
            for c in range(2):
                g = torch.autograd.grad(res[:, c].sum(), leaves, retain_graph=c == 0, allow_unused=True)
                cols.append(np.stack([np.zeros(m) if gi is None else gi.numpy() for gi in g], axis=1))
            return flat, np.stack(cols, axis=1).reshape(2 * m, n)

    return residual


def _run_torch(cls: Any, width: int, height: int, names: Sequence[str], x0: Dict[str, float],
               rays: np.ndarray, uv: np.ndarray, nfev: int, tol: float) -> Tuple[Dict[str, float], float, bool]:
    """Levenberg-Marquardt on the same residuals, with the Jacobian by autograd through ``project``.

    The Jacobian costs two backward passes whatever the number of parameters: the camera is built
    with ``(N,)`` copies of each parameter, one per point, so the gradient of the summed ``u`` (then
    ``v``) residuals with respect to copy ``i`` is row ``i`` of the Jacobian.  The damping is
    Marquardt's: ``(J^T J + mu D) h = -J^T r`` with ``D`` the running maximum of ``diag(J^T J)``,
    which makes the steps independent of the parameters' units (``fx`` in hundreds of pixels beside
    ``k4`` near 1e-5).  Each step is solved as the least-squares problem ``[J; sqrt(mu D)] h = [-r; 0]``
    (no squared condition number); a step that lowers the cost less than predicted, or leaves the
    model's domain, raises the damping and is retried.  Stops when the cost or the step is below
    ``tol`` (relative) or the gradient is orthogonal to the residual to ``tol``, as SciPy's
    ``least_squares`` does.
    """
    fixed = {k: v for k, v in x0.items() if k not in names}
    residual = _torch_residuals(cls, width, height, names, fixed, rays, uv)
    n = len(names)
    x = np.array([x0[k] for k in names], dtype=np.float64)
    got = residual(x, True)
    if got is None:  # a start outside the model's domain: never the best of several
        return dict(x0), math.inf, False
    r, J = got
    assert J is not None
    cost = 0.5 * float(r @ r)
    diag = np.maximum(np.einsum("ij,ij->j", J, J), 1e-300)
    mu = 1e-3  # dimensionless: the damping is mu * diag(J^T J)
    nu = 2.0
    converged = cost == 0.0
    evals = 1
    while not converged and evals < nfev:
        g = J.T @ r
        if not np.any(g):
            break  # a plateau (every point unprojectable, or a start with no pull): not a minimum
        if float(np.max(np.abs(g) / np.sqrt(diag))) <= tol * max(math.sqrt(2 * cost), 1e-300):
            converged = True  # scaled gradient: the residual is orthogonal to every parameter's column
            break
        A = np.concatenate([J, np.diag(np.sqrt(mu * diag))])
        h = np.linalg.lstsq(A, np.concatenate([-r, np.zeros(n)]), rcond=None)[0]
        tiny = float(np.linalg.norm(h * np.sqrt(diag))) <= tol * (float(np.linalg.norm(x * np.sqrt(diag))) + tol)
        trial = residual(x + h, False)
        evals += 1
        predicted = 0.5 * float(h @ (mu * diag * h - g))
        rho = -1.0
        if trial is not None:
            new_cost = 0.5 * float(trial[0] @ trial[0])
            rho = (cost - new_cost) / predicted if predicted > 0 else -1.0
        if rho > 0:
            x = x + h
            got = residual(x, True)
            assert got is not None
            r, J = got
            assert J is not None
            evals += 1
            drop, cost = cost - new_cost, new_cost
            diag = np.maximum(diag, np.einsum("ij,ij->j", J, J))
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            converged = cost == 0.0 or drop <= tol * cost or tiny  # the cost or the step no longer moves
        elif tiny:
            converged = True  # even the smallest step finds nothing lower: a minimum to the residuals' precision
        else:
            mu *= nu
            nu *= 2.0
            if not math.isfinite(mu) or mu > 1e300:
                break  # no step lowers the cost: a minimum to the precision of the residuals
    return {**fixed, **dict(zip(names, (float(v) for v in x)))}, cost, converged


_RUNNERS = {"scipy": _run_scipy, "torch": _run_torch}


def _solve(cls: Any, width: int, height: int, starts: Sequence[Dict[str, float]], free: Sequence[str],
           uv: np.ndarray, rays: np.ndarray, backend: str = "scipy") -> Tuple[CameraModel, np.ndarray, bool]:
    """The best camera from ``starts`` (coarse tries on a subset when there are several), its per-sample
    pixel errors, and whether the final refinement met its tolerance (a :class:`FitWarning` if not)."""
    run = _RUNNERS[backend]
    names = list(free)
    if len(starts) > 1:  # pick the basin on a coarse subset, then refine on every sample
        step = max(1, len(uv) // 400)
        coarse = np.arange(0, len(uv), step)
        tries = [run(cls, width, height, names, x0, rays[coarse], uv[coarse], 30 * (len(names) + 1), 1e-8)
                 for x0 in starts]
        best = min(tries, key=lambda t: t[1])[0]
    else:
        best = starts[0]
    nfev = _REFINE_EVALS * (len(names) + 1)
    params, _, converged = run(cls, width, height, names, best, rays, uv, nfev, 1e-12)
    cam = cls(width=width, height=height, **params)
    pr, ok = cam.project(rays)
    err = np.where(ok, np.linalg.norm(pr - uv, axis=-1), np.inf)
    if not converged:
        warnings.warn(f"the {backend} fit of {cls.model!r} stopped after {nfev} evaluations without meeting its "
                      f"tolerance (rms {float(np.sqrt(np.mean(err ** 2))):.3g} px): check the result",
                      FitWarning, stacklevel=3)
    return cam, err, converged


def _free_names(cls: Any, free: Optional[Sequence[str]], fixed: Optional[Mapping[str, float]] = None) -> List[str]:
    """The parameters to optimise: ``free`` checked against the model, or by default every parameter
    except the rarely identifiable ones of :data:`_FIXED_BY_DEFAULT` and those in ``fixed``."""
    if free is None:
        return [n for n in cls.param_names if n not in _FIXED_BY_DEFAULT.get(cls.model, ()) and n not in (fixed or {})]
    bad = [n for n in free if n not in cls.param_names]
    if bad:
        raise ValueError(f"free names unknown parameter(s) {bad} of {cls.model!r}; its parameters are "
                         f"{list(cls.param_names)}")
    return list(free)


def _check_backend(backend: str) -> None:
    if backend not in _RUNNERS:
        raise ValueError(f"backend must be one of {sorted(_RUNNERS)}, got {backend!r}")


def fit(
    camera: CameraModel,
    model: str = "double_sphere",
    *,
    max_angle: Optional[float] = None,
    samples: int = 64,
    fov_deg: Union[None, float, Tuple[float, float]] = None,
    free: Optional[Sequence[str]] = None,
    fixed: Optional[Mapping[str, float]] = None,
    backend: str = "scipy",
) -> FitResult:
    """Fit a camera of another model to ``camera``.

    Args:
        camera: the source camera.
        model: target model name (``camgeo.list_camera_models()``), e.g.
            ``"double_sphere"``, ``"extended_unified"``, ``"unified"``, ``"mei"``,
            ``"kannala_brandt"``, ``"field_of_view"``, ``"opencv"``, ``"pinhole"``.
        max_angle: use only pixels whose ray is within this angle (radians) of the
            optical axis.  Required for perspective targets (pinhole, opencv,
            division) when the source sees 85 degrees or more off-axis.
        samples: grid samples along the longer image side (``samples**2`` pixels
            for a square image).
        fov_deg: only with ``model="pinhole"``: the field of view (degrees,
            horizontal or ``(horizontal, vertical)``; vertical defaults to the
            horizontal value, limited by the source's vertical FoV) of the
            undistorted pinhole to return; see the module docstring.
        free: parameter names to optimise (default: every parameter of the
            target except the rarely identifiable OpenCV k4..k6, s1..s4, tau).
        fixed: parameter values to hold (also sets starting values).
        backend: ``"scipy"`` (``least_squares``, trust region, finite-difference Jacobian) or
            ``"torch"`` (Levenberg-Marquardt with the Jacobian by forward-mode autograd through
            ``project``); the same cost and starts, and the same result to the tolerance.

    Returns:
        :class:`FitResult` ``(camera, rms_px, max_px, n_samples, max_angle, converged)``.

    Example:
        >>> import camgeo
        >>> kb = camgeo.KannalaBrandt(width=400, height=400, fx=120, fy=120, cx=199.5, cy=199.5, k1=0.02)
        >>> res = camgeo.fit(kb, "kannala_brandt", samples=16)
        >>> round(res.camera.k1, 6), res.rms_px < 1e-6
        (0.02, True)
    """
    if not isinstance(camera, CameraModel):
        raise TypeError(f"camera must be a camgeo camera, got {camera!r}")
    _check_backend(backend)
    cls = model_class(model)
    if fov_deg is not None and model != "pinhole":
        raise ValueError(f"fov_deg applies to model='pinhole' only, got model={model!r}")
    if max_angle is not None and not (0 < float(max_angle) <= math.pi):
        raise ValueError(f"max_angle must be in (0, pi] radians, got {max_angle}")
    if fov_deg is not None:
        return _fit_pinhole_fov(camera, fov_deg, samples)
    uv, rays, tmax = _samples(camera, samples, max_angle)
    if model in _PERSPECTIVE and tmax >= math.radians(85.0):
        raise ValueError(
            f"{model!r} cannot represent rays at 90 degrees or more, and the source's samples reach "
            f"{math.degrees(tmax):.1f} degrees; pass max_angle (radians), e.g. max_angle={math.radians(60):.4f}"
        )
    starts = []
    for s in _starts(model, camera):
        x0 = {n: 0.0 for n in cls.param_names}
        x0.update(cls.defaults)
        x0.update({k: v for k, v in s.items() if k in cls.param_names})
        x0.update(dict(fixed or {}))
        starts.append(x0)
    unknown = sorted(set(fixed or {}) - set(cls.param_names))
    if unknown:
        raise ValueError(f"fixed names unknown parameter(s) {unknown} of {model!r}; its parameters are "
                         f"{list(cls.param_names)}")
    names = _free_names(cls, free, fixed)
    cam, err, converged = _solve(cls, camera.width, camera.height, starts, names, uv, rays, backend)
    res = _result(cam, err, tmax, converged)
    # the source's own model, with every held parameter at the source's value, can reproduce it exactly
    exact = model == camera.model and camera.batch_shape == () and all(
        k in names or float(starts[0][k]) == float(v) for k, v in camera.params.items())
    if exact and converged and res.rms_px > _EXACT_RMS_PX:
        warnings.warn(f"fitting {camera.model!r} to a camera of the same model ended at rms {res.rms_px:.3g} px "
                      f"instead of 0 (a local minimum; backend={backend!r}): check the result", FitWarning,
                      stacklevel=2)
        res = res._replace(converged=False)
    return res


def _fit_pinhole_fov(camera: CameraModel, fov_deg: Any, samples: int) -> FitResult:
    from ..cameras.pinhole import Pinhole

    if isinstance(fov_deg, (tuple, list)):
        if len(fov_deg) != 2:
            raise ValueError(f"fov_deg must be a number or (horizontal, vertical), got {fov_deg!r}")
        hdeg, vdeg = float(fov_deg[0]), float(fov_deg[1])
    else:
        hdeg = float(fov_deg)
        vdeg = min(hdeg, math.degrees(camera.fov().vertical))
    for name, v in (("horizontal", hdeg), ("vertical", vdeg)):
        if not (0 < v < 180):
            raise ValueError(f"fov_deg {name} must be in (0, 180) degrees for a pinhole, got {v}")
    f0x, f0y = centre_resolution(camera)
    w = max(1, int(math.ceil(2 * f0x * math.tan(math.radians(hdeg) / 2))))
    h = max(1, int(math.ceil(2 * f0y * math.tan(math.radians(vdeg) / 2))))
    out = Pinhole(width=w, height=h, fx=f0x, fy=f0y, cx=(w - 1) / 2, cy=(h - 1) / 2)
    # how far the source is from any pinhole inside that cone: best pinhole at the source's size
    half_diag = math.atan(math.hypot(math.tan(math.radians(hdeg) / 2), math.tan(math.radians(vdeg) / 2)))
    uv, rays, tmax = _samples(camera, samples, half_diag)
    _, err, _ = _solve(Pinhole, camera.width, camera.height, _starts("pinhole", camera), list(Pinhole.param_names),
                    uv, rays)
    return _result(out, err, tmax)


def fit_points(
    points: Any,
    uv: Any,
    init: CameraModel,
    *,
    free: Optional[Sequence[str]] = None,
    backend: str = "scipy",
) -> FitResult:
    """Fit a camera's intrinsics and distortion to 2-D <-> 3-D correspondences.

    Args:
        points: ``(N, 3)`` points in the camera frame (e.g. checkerboard corners at known poses).
        uv: ``(N, 2)`` their observed pixels.
        init: a camera of the target model: its image size and starting parameters.
        free: parameters to optimise (default: all of the model's, except the rarely
            identifiable OpenCV k4..k6, s1..s4, tau).
        backend: ``"scipy"`` or ``"torch"`` (as in :func:`fit`).

    Returns:
        :class:`FitResult`; ``rms_px`` / ``max_px`` over the correspondences (a point that the
        fitted camera cannot project counts as ``inf`` in ``max_px``).
    """
    if not isinstance(init, CameraModel) or init.batch_shape != ():
        raise TypeError(f"init must be a scalar camgeo camera, got {init!r}")
    _check_backend(backend)
    pts = np.asarray(points, dtype=np.float64)
    pix = np.asarray(uv, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pix.shape != (len(pts), 2):
        raise ValueError(f"points must be (N, 3) and uv (N, 2), got {pts.shape} and {pix.shape}")
    if len(pts) < 8:
        raise ValueError(f"fit_points needs at least 8 correspondences, got {len(pts)}")
    cls = type(init)
    names = _free_names(cls, free)
    rays = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
    cam, err, converged = _solve(cls, init.width, init.height, [dict(init.params)], names, pix, rays, backend)
    theta = float(np.arccos(np.clip(rays[:, 2], -1.0, 1.0)).max())
    return _result(cam, err, theta, converged)
