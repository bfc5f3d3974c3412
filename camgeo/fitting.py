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
from typing import Any, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from .cameras import CameraModel, model_class

__all__ = ["fit", "fit_points", "FitResult", "centre_resolution"]


class FitResult(NamedTuple):
    """Result of :func:`fit`.

    Attributes:
        camera: the fitted camera.
        rms_px: root-mean-square pixel distance between the source pixels and the
            fitted camera's projections of their rays (over the fit samples).
        max_px: the largest such distance.
        n_samples: number of sampled pixels used.
        max_angle: largest incidence angle (radians) among the samples.
    """

    camera: CameraModel
    rms_px: float
    max_px: float
    n_samples: int
    max_angle: float


def _result(camera: CameraModel, err: np.ndarray, max_angle: float) -> FitResult:
    """The :class:`FitResult` of ``camera`` from its per-sample pixel errors ``err`` (``inf``: not projected)."""
    return FitResult(camera, float(np.sqrt(np.mean(err ** 2))), float(err.max()), int(len(err)), max_angle)


# Parameters left at their defaults unless ``free=`` names them (ill-conditioned
# for a fit to a smooth lens).
_FIXED_BY_DEFAULT = {
    "opencv": ("k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y"),
}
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

    def angle(a, b):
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


def _samples(src: CameraModel, samples: int, max_angle: Optional[float]):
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
               rays: np.ndarray, uv: np.ndarray, nfev: int, tol: float) -> Tuple[Dict[str, float], float]:
    """``scipy.optimize.least_squares`` (trust region, ``x_scale="jac"``) from ``x0``."""
    from scipy.optimize import least_squares

    fixed = {k: v for k, v in x0.items() if k not in names}
    residual = _residual_fn(cls, width, height, names, fixed, rays, uv)
    start = np.array([x0[n] for n in names], dtype=np.float64)
    sol = least_squares(residual, start, method="trf", x_scale="jac", xtol=tol, ftol=tol, gtol=tol, max_nfev=nfev)
    return {**fixed, **dict(zip(names, (float(v) for v in sol.x)))}, float(sol.cost)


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


def _run_torch(cls: Any, width: int, height: int, names: Sequence[str], x0: Dict[str, float],
               rays: np.ndarray, uv: np.ndarray, nfev: int, tol: float) -> Tuple[Dict[str, float], float]:
    """Torch L-BFGS (strong Wolfe line search) on the same cost, with gradients by autograd through
    ``project`` of a camera with tensor parameters.  Each parameter is scaled by the inverse norm of
    its Jacobian column at the start (what ``x_scale="jac"`` does for the SciPy path)."""
    import torch

    fixed = {k: v for k, v in x0.items() if k not in names}
    penalty = _penalty(width, height)
    start = np.array([x0[n] for n in names], dtype=np.float64)
    residual = _residual_fn(cls, width, height, names, fixed, rays, uv)
    scale = np.ones_like(start)
    for j in range(len(start)):
        h = 1e-6 * max(abs(start[j]), 1e-3)
        e = np.zeros_like(start)
        e[j] = h
        col = float(np.linalg.norm(residual(start + e) - residual(start - e))) / (2 * h)
        if math.isfinite(col) and col > 0:
            scale[j] = 1.0 / col
    p0, sc = torch.from_numpy(start), torch.from_numpy(scale)
    r_t, uv_t = torch.from_numpy(np.ascontiguousarray(rays, np.float64)), torch.from_numpy(np.ascontiguousarray(uv))
    z = torch.zeros(len(names), dtype=torch.float64, requires_grad=True)
    worst = 0.5 * penalty * penalty * uv.size

    def cost() -> Any:
        p = p0 + sc * z
        try:
            cam = cls(width=width, height=height, **fixed, **{n: p[i] for i, n in enumerate(names)})
        except (ValueError, TypeError):  # a trial step left the model's domain: the line search backs off
            return (z * 0.0).sum() + worst
        pr, ok = cam.project(r_t)
        r = torch.where(ok[:, None], pr - uv_t, torch.full_like(pr, penalty))
        return 0.5 * (r * r).sum()

    opt = torch.optim.LBFGS([z], lr=1.0, max_iter=nfev, max_eval=2 * nfev, tolerance_grad=tol * 1e-3,
                            tolerance_change=tol * 1e-6, history_size=max(20, 2 * len(names)),
                            line_search_fn="strong_wolfe")

    def closure() -> Any:
        opt.zero_grad()
        c = cost()
        c.backward()
        return c

    opt.step(closure)
    with torch.no_grad():
        final = float(cost())
        p = (p0 + sc * z).tolist()
    return {**fixed, **dict(zip(names, p))}, final


_RUNNERS = {"scipy": _run_scipy, "torch": _run_torch}


def _solve(cls: Any, width: int, height: int, starts: Sequence[Dict[str, float]], free: Sequence[str],
           uv: np.ndarray, rays: np.ndarray, backend: str = "scipy") -> Tuple[CameraModel, np.ndarray]:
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
    params, _ = run(cls, width, height, names, best, rays, uv, 400 * (len(names) + 1), 1e-12)
    cam = cls(width=width, height=height, **params)
    pr, ok = cam.project(rays)
    err = np.where(ok, np.linalg.norm(pr - uv, axis=-1), np.inf)
    return cam, err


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
        backend: ``"scipy"`` (``least_squares``, trust region) or ``"torch"`` (L-BFGS with
            gradients by autograd through ``project``; same cost, starts and result).

    Returns:
        :class:`FitResult` ``(camera, rms_px, max_px, n_samples, max_angle)``.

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
    cam, err = _solve(cls, camera.width, camera.height, starts, _free_names(cls, free, fixed), uv, rays, backend)
    return _result(cam, err, tmax)


def _fit_pinhole_fov(camera: CameraModel, fov_deg: Any, samples: int) -> FitResult:
    from .cameras.pinhole import Pinhole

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
    _, err = _solve(Pinhole, camera.width, camera.height, _starts("pinhole", camera), list(Pinhole.param_names),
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
    cam, err = _solve(cls, init.width, init.height, [dict(init.params)], names, pix, rays, backend)
    theta = float(np.arccos(np.clip(rays[:, 2], -1.0, 1.0)).max())
    return _result(cam, err, theta)
