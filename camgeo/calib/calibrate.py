"""Calibrate a camera -- any camgeo model -- or a rig of cameras from photos of a board.

:func:`calibrate` estimates a camera's intrinsics and every board pose jointly from board photos (or
from 2-D <-> 3-D correspondences); :func:`compare_models` ranks models on the same views, by their
RMS and by their error on held-back views; :func:`calibrate_rig` adds the extrinsics of cameras that
see the board at the same time.  How it works (start, conversion, robust Levenberg-Marquardt with
the poses eliminated per view, outlier rounds, observability): ``docs/geometry/calibration.md``.

Conventions: pixels as everywhere in camgeo (the centre of the top-left pixel is (0, 0)); board
poses ``(R, t)`` map board coordinates (metres, the board plane z = 0) to the camera frame,
``p_cam = R X + t``; residuals are projected minus detected pixels.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from ..cameras import CameraModel, model_class
from ..cameras._registry import MODEL_ALIASES  # re-exported: the short names calibrate accepts
from ._calib_jac import resolve_method
from ._calib_mono import MIN_CORNERS, MonoFit, calibrate_views, holdout_indices, holdout_rms
from ._calib_report import Analysis, CameraPart, analyse, format_table, number, raise_if_fatal
from ._calib_solver import LOSSES, evaluate
from ._calib_views import parse, parse_camera, per_camera, rig_inputs
from .errors import CalibrationWarning

__all__ = ["calibrate", "compare_models", "calibrate_rig", "CalibrationResult", "ModelComparison",
           "RigCalibrationResult", "MODEL_ALIASES"]

Pose = Tuple[np.ndarray, np.ndarray]


def resolve_model(model: Any) -> str:
    """The registered model name for ``model`` (a name or a :data:`MODEL_ALIASES` key); the registry's
    error (with its did-you-mean) for an unknown one; ``equirectangular`` is not a lens."""
    if not isinstance(model, str):
        raise TypeError(f"model must be a camera model name (camgeo.list_camera_models()), got {model!r}")
    cls = model_class(model.lower() if model.lower() in MODEL_ALIASES else model)
    if cls.model == "equirectangular":
        raise ValueError("model 'equirectangular' is a panorama projection, not a lens a board can calibrate; "
                         "choose a lens model (kannala_brandt, double_sphere, opencv, ...)")
    return cls.model


def _names(arg: Any, what: str) -> Tuple[str, ...]:
    if isinstance(arg, str):
        return (arg,)
    try:
        out = tuple(arg)
    except TypeError:
        raise TypeError(f"{what} must be parameter names, got {arg!r}") from None
    if not all(isinstance(n, str) for n in out):
        raise TypeError(f"{what} must be parameter names (strings), got {arg!r}")
    return out


def _check_options(robust: Any, robust_scale: float, outlier_sigma: Optional[float], max_iterations: int) -> str:
    kind = "none" if robust is None else robust
    if kind not in LOSSES:
        raise ValueError(f"robust must be one of {', '.join(LOSSES)} or None, got {robust!r}")
    if not (isinstance(robust_scale, (int, float)) and math.isfinite(robust_scale) and robust_scale > 0):
        raise ValueError(f"robust_scale must be a positive number of pixels, got {robust_scale!r}")
    if outlier_sigma is not None and not (isinstance(outlier_sigma, (int, float)) and outlier_sigma > 0):
        raise ValueError(f"outlier_sigma must be a positive number (robust sigmas) or None, got {outlier_sigma!r}")
    if not (isinstance(max_iterations, int) and max_iterations >= 1):
        raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    return str(kind)


def _check_init(init: Any, size: Tuple[int, int]) -> Optional[CameraModel]:
    if init is None:
        return None
    if not isinstance(init, CameraModel) or init.batch_shape != ():
        raise TypeError(f"init must be a camgeo camera (one, not a batch), got {init!r:.80}")
    if init.model == "equirectangular":
        raise ValueError("init must be a lens model, not an equirectangular camera")
    if init.size != size:
        raise ValueError(f"init's image size {init.size} differs from the views' {size}")
    return init


@dataclass
class CalibrationResult:
    """A calibrated camera and what the calibration knows about itself.

    Attributes:
        camera: the calibrated camera (the requested model, the views' image size).
        rms: root mean square of the residual norms (pixels) over the corners used.
        per_view_rms: ``(V,)`` the same per used view.
        poses: per used view the board -> camera pose ``(R (3, 3), t (3,))``, ``p_cam = R X + t`` (metres).
        views_used: indices into the input of the views used, in order.
        residuals: per used view ``(N, 2)`` projected minus detected pixels of all its corners.
        inliers: per used view ``(N,)`` whether each corner was used (``False``: dropped as an outlier
            or not projectable).
        std: standard deviation of each estimated parameter (parameter name -> std, in the
            parameter's units), from the covariance at the residuals' noise level.
        covariance: ``(F, F)`` covariance of the estimated parameters, in ``free`` order.
        free: the estimated parameters; ``fixed``: the held ones and their values.
        sigma: the residuals' noise estimate (pixels, per axis).
        dropped: input index -> why that input was not used (no board found, too few corners,
            undetermined pose, outlier view).
        outliers: corners of the used views left out as outliers.
        iterations / converged: how the final solve ended.
        warnings: the observability and convergence findings (also issued as
            :class:`~camgeo.calib.errors.CalibrationWarning`).
    """

    camera: CameraModel
    rms: float
    per_view_rms: np.ndarray
    poses: List[Pose]
    views_used: List[int]
    residuals: List[np.ndarray]
    inliers: List[np.ndarray]
    std: Dict[str, float]
    covariance: np.ndarray
    free: Tuple[str, ...]
    fixed: Dict[str, float]
    sigma: float
    dropped: Dict[int, str] = field(default_factory=dict)
    outliers: int = 0
    iterations: int = 0
    converged: bool = True
    warnings: List[str] = field(default_factory=list)

    @property
    def model(self) -> str:
        """The camera model's registry name."""
        return self.camera.model

    @property
    def image_size(self) -> Tuple[int, int]:
        """``(width, height)`` of the views."""
        return self.camera.size

    def summary(self) -> str:
        """The calibration as text: errors, parameters with their std, per-view errors, skipped inputs."""
        used = np.concatenate(self.inliers) if self.inliers else np.zeros(0, bool)
        e = np.concatenate([np.linalg.norm(r, axis=1) for r in self.residuals])[used] if self.residuals else used
        lines = [f"{self.model} calibration: {len(self.views_used)} views used, {int(used.sum())} corners "
                 f"({self.outliers} outliers dropped), {len(self.dropped)} inputs skipped",
                 f"reprojection error: rms {self.rms:.4g} px, median {float(np.median(e)):.4g} px, max "
                 f"{float(e.max()):.4g} px; noise estimate {self.sigma:.3g} px per axis", ""]
        rows = [[n, number(float(self.camera.params[n]), self.std.get(n))] for n in self.camera.param_names
                if n in self.std]
        rows += [[n, f"{number(v)} (held)"] for n, v in self.fixed.items()]
        lines += [format_table(["parameter", "value +- std"], rows), ""]
        views = [[str(i), str(k), str(int(m.sum())), f"{r:.3g}"]
                 for i, (k, m, r) in enumerate(zip(self.views_used, self.inliers, self.per_view_rms))]
        lines.append(format_table(["view", "input", "corners", "rms px"], views))
        if self.dropped:
            lines += ["", "skipped inputs:"] + [f"  {k}: {why}" for k, why in sorted(self.dropped.items())]
        if self.warnings:
            lines += ["", "warnings:"] + [f"  {w}" for w in self.warnings]
        return "\n".join(lines)


def _result(fit: MonoFit, analysis: Analysis, dropped: Dict[int, str]) -> CalibrationResult:
    pb, state = fit.problem, fit.state
    ev = evaluate(pb, state, jacobian=False)
    assert ev is not None
    ob = pb.obs[0]
    residuals, inliers, rms_v = [], [], []
    for f in range(pb.n_frames):
        sel = ob.frame == f
        residuals.append(ev.r[sel].copy())
        inliers.append(ob.active[sel].copy())
        e = np.linalg.norm(ev.r[sel][ob.active[sel]], axis=1)
        rms_v.append(math.sqrt(float(np.mean(e * e))) if len(e) else math.nan)
    e_all = np.linalg.norm(ev.r[ob.active], axis=1)
    free = tuple(pb.cams[0].free)
    fixed = {n: float(v) for n, v in fit.camera.params.items() if n not in free}
    all_dropped = {**dropped, **fit.dropped}
    return CalibrationResult(
        camera=fit.camera, rms=math.sqrt(float(np.mean(e_all ** 2))), per_view_rms=np.array(rms_v),
        poses=[(state.R[k].copy(), state.t[k].copy()) for k in range(pb.n_frames)], views_used=list(fit.frames),
        residuals=residuals, inliers=inliers, std=analysis.std, covariance=analysis.covariance, free=free,
        fixed=fixed, sigma=analysis.sigma, dropped=dict(sorted(all_dropped.items())),
        outliers=int(np.sum(~ob.active)), iterations=fit.info.iterations, converged=fit.info.converged,
        warnings=list(analysis.warnings))


def _warn(result: CalibrationResult, stacklevel: int = 3) -> None:
    if not result.converged:
        result.warnings.append(f"the solver stopped after {result.iterations} iterations before meeting its "
                               "tolerance (max_iterations=): check the result")
    outlier_views = [k for k, why in result.dropped.items() if why.startswith("outlier view")]
    if outlier_views:
        result.warnings.append(f"views {outlier_views} dropped as outliers (see .dropped)")
    for w in result.warnings:
        warnings.warn(w, CalibrationWarning, stacklevel=stacklevel)


def calibrate(
    images_or_views: Sequence[Any],
    board: Any = None,
    model: str = "kannala_brandt",
    image_size: Optional[Tuple[int, int]] = None,
    init: Optional[CameraModel] = None,
    fix: Union[str, Sequence[str]] = (),
    robust: Optional[str] = "huber",
    *,
    free: Union[str, Sequence[str]] = (),
    robust_scale: float = 1.0,
    outlier_sigma: Optional[float] = 5.0,
    min_corners: int = MIN_CORNERS,
    max_iterations: int = 100,
    jacobian: str = "auto",
    progress: Optional[Callable[[int, int], None]] = None,
) -> CalibrationResult:
    """Calibrate one camera from board photos or 2-D <-> 3-D correspondences.

    Args:
        images_or_views: a list of photos (paths or HxW[xC] arrays; ``board`` finds the corners),
            board detections (``camgeo.Detection``) or ``(object_points (N, 3), image_points (N, 2))``
            pairs (metres, pixels; ``image_size`` required).  Photos without a board, and views with
            fewer than ``min_corners`` corners, are skipped and listed in ``result.dropped``.
        board: the ``camgeo.Board`` in the photos.
        model: the model to calibrate (``camgeo.list_camera_models()`` but ``equirectangular``, or a
            short name of :data:`MODEL_ALIASES`: ``kb``, ``ds``, ``eucm``, ``ucm``, ``omni``, ...).
        image_size: ``(width, height)`` of the images of correspondence pairs (checked against photos).
        init: a camera to start from (any model: its bearings give the board poses; of the requested
            model its values are also those that ``fix`` holds); default: an equidistant start found
            by a 1-D focal search (see the guide).
        fix: parameters held at their ``init`` value (or the model's default: 0 for distortion terms;
            a parameter without a default, such as ``xi``, at the value the start gives).
        robust: ``"huber"`` (default), ``"cauchy"`` or ``None``: the loss of each corner's residual norm.
        free: parameters to estimate that are held by default.  Only OpenCV's rational ``k4, k5, k6``,
            thin prism ``s1..s4`` and tilt ``tau_x, tau_y`` are, as ``cv2.calibrateCamera`` does; free them
            with e.g. ``free=("k4", "k5", "k6")``.  Every other parameter of every model is estimated.
        robust_scale: the loss's scale (pixels): Huber is quadratic below it.
        outlier_sigma: corners whose residual exceeds this many robust standard deviations (1.4826 MAD,
            at least 0.05 px) and views whose RMS lies as far beyond the views' median are dropped and the
            solve repeated (up to 3 rounds); ``None``: keep every corner.
        min_corners: fewest corners a view needs to count.
        max_iterations: Jacobian evaluations allowed per solve.
        jacobian: ``"autograd"`` (Torch), ``"numeric"`` (central differences, NumPy only) or ``"auto"``:
            autograd when Torch is already imported, else numeric (importing Torch costs more than it
            saves in one calibration); the same result to ~1e-7 relative.
        progress: called as ``progress(done, total)`` after each input is read (e.g. a progress bar).

    Returns:
        :class:`CalibrationResult`.

    Raises:
        camgeo.EstimationError: no board in any photo, or views that leave the focal length or the
            principal point unobservable (the message names the cause).
        ValueError: photos of different sizes, points of the wrong shape, an unknown model or
            parameter name.
    """
    name = resolve_model(model)
    kind = _check_options(robust, robust_scale, outlier_sigma, max_iterations)
    method = resolve_method(jacobian)
    fix_t, free_t = _names(fix, "fix"), _names(free, "free")
    views, keep, size, dropped = parse(images_or_views, board, image_size, init, int(min_corners), progress)
    init = _check_init(init, size)
    fit = calibrate_views(views, size, name, init, fix_t, free_t, kind, float(robust_scale), outlier_sigma, method,
                          max_iterations, keep, dict(dropped))
    cam = fit.camera
    free = list(fit.problem.cams[0].free)
    analysis = analyse(fit.problem, fit.state, fit.loss, free, [CameraPart("", cam, free, list(range(len(free))))])
    raise_if_fatal(analysis)
    result = _result(fit, analysis, dropped)
    _warn(result)
    return result


# ------------------------------------------------------------------------------------------ comparison
class ModelScore(NamedTuple):
    """One row of :class:`ModelComparison`."""

    model: str
    rms: float  # pixels, over the training views
    holdout_rms: float  # pixels, over the held-back views (poses fitted, intrinsics held); nan without holdout
    n_params: int  # estimated intrinsics
    seconds: float
    result: Optional[CalibrationResult]
    error: Optional[str]  # why the model could not be calibrated (then rms = nan)


@dataclass
class ModelComparison:
    """Models ranked on the same views: by the error on held-back views (then by RMS).

    Attributes:
        rows: :class:`ModelScore` per model, best first.
        holdout: the input indices of the held-back views.
    """

    rows: List[ModelScore]
    holdout: List[int]

    @property
    def best(self) -> str:
        """The model to use: of those whose held-out error (training RMS without holdout) lies within 1 % of
        the lowest, the one with the fewest parameters -- smaller differences are the noise of the views."""
        ok = [r for r in self.rows if r.error is None]
        if not ok:
            raise ValueError("no model could be calibrated: " + "; ".join(f"{r.model}: {r.error}" for r in self.rows))
        score = [r.holdout_rms if self.holdout else r.rms for r in ok]
        near = [r for r, s in zip(ok, score) if s <= 1.01 * min(score)]
        return min(near, key=lambda r: (r.n_params, score[ok.index(r)])).model

    @property
    def results(self) -> Dict[str, CalibrationResult]:
        """Model name -> its calibration on the training views."""
        return {r.model: r.result for r in self.rows if r.result is not None}

    def table(self) -> str:
        """The ranking as a text table (``*``: :attr:`best`), the reasons of failed models below it."""
        rows, failed = [], []
        best = self.best if any(r.error is None for r in self.rows) else ""
        for i, r in enumerate(self.rows):
            if r.error is not None:
                rows.append([r.model, "-", "-", "-", str(r.n_params or "-"), f"{r.seconds:.2f}"])
                failed.append(f"  {r.model}: {r.error}")
            else:
                rows.append([r.model + (" *" if r.model == best else ""), str(i + 1), f"{r.rms:.4f}",
                             f"{r.holdout_rms:.4f}", str(r.n_params), f"{r.seconds:.2f}"])
        text = format_table(["model", "rank", "rms px", "held-out rms px", "params", "time s"], rows)
        return text + ("\nfailed:\n" + "\n".join(failed) if failed else "")

    def __str__(self) -> str:
        return self.table()


def compare_models(
    images_or_views: Sequence[Any],
    models: Sequence[str] = ("kannala_brandt", "double_sphere", "extended_unified", "unified", "mei",
                             "field_of_view"),
    board: Any = None,
    holdout: Union[float, int, Sequence[int]] = 0.25,
    image_size: Optional[Tuple[int, int]] = None,
    **options: Any,
) -> ModelComparison:
    """Calibrate several models on the same views and rank them.

    Each model is calibrated (:func:`calibrate`, with ``options``) on the views not held back; each
    held-back view then gets its board pose fitted with the model's intrinsics held, and the RMS of
    those corners is the model's held-out error -- what the model predicts on views it did not see,
    which penalises a model that bends to the training views.  Models are ranked by it (by the training
    RMS when nothing is held back).  A model that cannot be calibrated (a perspective model on a
    fisheye, unobservable parameters) is listed last with the reason.

    Args:
        images_or_views: as for :func:`calibrate` (photos are read and detected once).
        models: model names (or :data:`MODEL_ALIASES`).
        board: as for :func:`calibrate`.
        holdout: the fraction of the usable views to hold back (evenly spread), a count, or their
            positions among the usable views; ``0`` holds nothing back.
        image_size: as for :func:`calibrate`.
        **options: passed to :func:`calibrate` (``fix``, ``robust``, ``jacobian`` ...).

    Returns:
        :class:`ModelComparison` (``print(comparison)`` shows the table).
    """
    import time

    if isinstance(models, str):
        models = (models,)
    names = [resolve_model(m) for m in models]
    views, keep, size, dropped = parse(images_or_views, board, image_size, options.get("init"),
                                       int(options.get("min_corners", MIN_CORNERS)), options.pop("progress", None))
    if resolve_method(str(options.get("jacobian", "auto"))) == "autograd":
        import torch  # noqa: F401  (imported once here, so that no model's time includes it)
    held = holdout_indices(holdout, len(views))
    if any(not 0 <= i < len(views) for i in held):
        raise ValueError(f"holdout positions {held} are outside the {len(views)} usable views")
    train = [v for i, v in enumerate(views) if i not in held]
    test = [views[i] for i in held]
    rows = []
    for name in names:
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CalibrationWarning)
                res = calibrate(train, model=name, image_size=size, **options)
            where = [keep[i] for i in range(len(views)) if i not in held]  # train position -> input index
            res.views_used = [where[k] for k in res.views_used]
            res.dropped = {**dropped, **{where[k]: why for k, why in res.dropped.items()}}
            h = holdout_rms(res.camera, test, str(options.get("robust", "huber") or "none")) if test else math.nan
            rows.append(ModelScore(name, res.rms, h, len(res.free), time.perf_counter() - t0, res, None))
        except (ValueError, ArithmeticError) as exc:  # EstimationError is a ValueError
            rows.append(ModelScore(name, math.nan, math.nan, 0, time.perf_counter() - t0, None, str(exc)))
    rows.sort(key=lambda r: (r.error is not None, r.holdout_rms if test else r.rms, r.rms))
    return ModelComparison(rows, [keep[i] for i in held])


# ------------------------------------------------------------------------------------------------ rigs
@dataclass
class RigCalibrationResult:
    """A calibrated rig and what the calibration knows about itself.

    Attributes:
        rig: the :class:`camgeo.Rig`: the cameras by name and ``T_cam_ref`` for every camera but the
            reference (the first), keyed ``(cam, ref)``; save it with ``camgeo.save_rig`` (Kalibr
            camchain, Basalt with ``imu=ref``, ORB-SLAM3).
        rms: RMS of the residual norms (pixels) over every camera's corners used;
            ``rms_per_camera``: the same per camera.
        per_view_rms: camera name -> ``(T,)`` RMS per input time (``nan`` where it did not see the board).
        poses: per input time the board pose in the reference camera, ``T_ref_board`` as ``(R, t)``
            (``None`` where no camera saw it).
        times_used: the input times with a board pose.
        std: parameter std by qualified name: ``cam0.fx`` ... and for the extrinsics ``cam1.rx``,
            ``cam1.ry``, ``cam1.rz`` (radians, a small rotation applied on the left of ``R_cam_ref``) and
            ``cam1.tx`` ... (metres).
        sigma: the residuals' noise estimate (pixels, per axis).
        dropped: camera name -> {input time: why its view was not used}.
        iterations / converged / warnings: as in :class:`CalibrationResult`.
    """

    rig: Any
    rms: float
    rms_per_camera: Dict[str, float]
    per_view_rms: Dict[str, np.ndarray]
    poses: List[Optional[Pose]]
    times_used: List[int]
    std: Dict[str, float]
    sigma: float
    dropped: Dict[str, Dict[int, str]]
    iterations: int = 0
    converged: bool = True
    warnings: List[str] = field(default_factory=list)

    @property
    def cameras(self) -> Dict[str, CameraModel]:
        """Camera name -> calibrated camera."""
        return dict(self.rig.cameras)

    def summary(self) -> str:
        """The rig calibration as text: errors per camera, intrinsics and extrinsics with their std."""
        names = self.rig.names
        lines = [f"rig calibration: {len(names)} cameras, {len(self.times_used)} times; rms {self.rms:.4g} px, "
                 f"noise estimate {self.sigma:.3g} px per axis", ""]
        for n in names:
            cam = self.rig[n]
            rows = [[k, number(float(v), self.std.get(f"{n}.{k}")) + ("" if f"{n}.{k}" in self.std else " (held)")]
                    for k, v in cam.params.items()]
            lines += [f"{n}: {cam.model} {cam.width}x{cam.height}, rms {self.rms_per_camera[n]:.4g} px",
                      format_table(["parameter", "value +- std"], rows), ""]
        for n in names[1:]:
            T = self.rig.transform(n, names[0])
            rot = math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(T[:3, :3])) - 1) / 2))))
            sr = math.degrees(math.sqrt(sum(self.std.get(f"{n}.r{a}", 0.0) ** 2 for a in "xyz")))
            st = math.sqrt(sum(self.std.get(f"{n}.t{a}", 0.0) ** 2 for a in "xyz"))
            lines.append(f"T_{n}_{names[0]}: t = [{', '.join(f'{v:.5f}' for v in T[:3, 3])}] m +- {st:.2g} m "
                         f"(baseline {float(np.linalg.norm(T[:3, 3])):.5f} m), rotation {rot:.4f} +- {sr:.2g} deg")
        for n, d in self.dropped.items():
            lines += [f"{n} skipped time {k}: {why}" for k, why in sorted(d.items())]
        if self.warnings:
            lines += ["", "warnings:"] + [f"  {w}" for w in self.warnings]
        return "\n".join(lines)


def calibrate_rig(
    views: Any,
    board: Any = None,
    models: Union[str, Sequence[str], Mapping[str, str]] = "kannala_brandt",
    image_sizes: Any = None,
    names: Optional[Sequence[str]] = None,
    init: Any = None,
    fix: Union[str, Sequence[str]] = (),
    robust: Optional[str] = "huber",
    *,
    free: Union[str, Sequence[str]] = (),
    robust_scale: float = 1.0,
    outlier_sigma: Optional[float] = 5.0,
    min_corners: int = MIN_CORNERS,
    max_iterations: int = 100,
    jacobian: str = "auto",
) -> RigCalibrationResult:
    """Calibrate cameras that see one board at the same times: every intrinsic, the extrinsics, and one
    board pose per time, jointly.

    Args:
        views: per camera a list over times (``views[c][k]``: what camera ``c`` saw at time ``k``: a photo,
            a detection, an ``(object_points, image_points)`` pair, or ``None``), or a mapping camera name ->
            such a list.  The lists are aligned by time: the same index is the same board pose.
        board: the ``camgeo.Board`` in the photos.
        models: one model for every camera, one per camera, or camera name -> model.
        image_sizes: ``(W, H)`` for every camera, one per camera, or a mapping (needed for pairs).
        names: camera names (default ``cam0``, ``cam1``, ...; a mapping's keys).  The first is the reference.
        init: ``None``, a camera, or one per camera (as ``init`` of :func:`calibrate`).
        fix: as for :func:`calibrate`, for every camera.
        robust: as for :func:`calibrate`.
        free: as for :func:`calibrate`, for every camera.
        robust_scale: as for :func:`calibrate`.
        outlier_sigma: as for :func:`calibrate` (corner rejection per camera, then over the joint solve).
        min_corners: as for :func:`calibrate`.
        max_iterations: as for :func:`calibrate`.
        jacobian: as for :func:`calibrate`.

    Returns:
        :class:`RigCalibrationResult`; ``result.rig`` is a :class:`camgeo.Rig`.

    Raises:
        camgeo.EstimationError: a camera that never saw the board at the same time as a camera linked to
            the reference (its extrinsics are unobservable), or the causes :func:`calibrate` names.
    """
    from ..rig import Rig
    from ._calib_rig import calibrate_rig_views

    cam_names, lists = rig_inputs(views, names)
    kind = _check_options(robust, robust_scale, outlier_sigma, max_iterations)
    method = resolve_method(jacobian)
    fix_t, free_t = _names(fix, "fix"), _names(free, "free")
    model_names = [resolve_model(m) for m in per_camera(models, cam_names, "models")]
    sizes_in = per_camera(image_sizes, cam_names, "image_sizes")
    inits = per_camera(init, cam_names, "init")
    parsed = [parse_camera(lists[c], n, board, sizes_in[c], inits[c], int(min_corners))
              for c, n in enumerate(cam_names)]
    inits = [_check_init(i, p[2]) for i, p in zip(inits, parsed)]
    dropped = [p[3] for p in parsed]
    fit = calibrate_rig_views([p[0] for p in parsed], [p[1] for p in parsed], [p[2] for p in parsed], model_names,
                              inits, fix_t, free_t, kind, float(robust_scale), outlier_sigma, method, max_iterations,
                              cam_names, dropped)
    return _rig_result(fit, cam_names, len(lists[0]), dropped, Rig)


def _rig_result(fit: Any, names: List[str], n_times: int, dropped: List[Dict[int, str]],
                rig_cls: Any) -> RigCalibrationResult:
    from ._calib_rig import rig_numbers

    num = rig_numbers(fit, names, n_times)
    parts, i = [], 0
    for n, cam, c in zip(names, num.cameras, fit.problem.cams):
        parts.append(CameraPart(f"{n}.", cam, list(c.free), list(range(i, i + len(c.free)))))
        i += len(c.free)
    analysis = analyse(fit.problem, fit.state, fit.loss, num.param_names, parts)
    raise_if_fatal(analysis)
    rig = rig_cls(dict(zip(names, num.cameras)), {(names[c], names[0]): num.T_cam_ref[c] for c in range(1, len(names))})
    for c, m in enumerate(fit.mono):
        analysis.warnings += [f"{names[c]}: {w}" for w in ([] if m.info.converged else ["its own solve did not converge"])]
    result = RigCalibrationResult(
        rig=rig, rms=num.rms, rms_per_camera=dict(zip(names, num.rms_per_camera)),
        per_view_rms=dict(zip(names, num.per_time_rms)), poses=num.poses,
        times_used=[k for k, p in enumerate(num.poses) if p is not None], std=analysis.std, sigma=analysis.sigma,
        dropped={n: dict(sorted(d.items())) for n, d in zip(names, dropped)}, iterations=fit.info.iterations,
        converged=fit.info.converged, warnings=list(analysis.warnings))
    if not result.converged:
        result.warnings.append("the joint solve stopped before meeting its tolerance (max_iterations=)")
    for w in result.warnings:
        warnings.warn(w, CalibrationWarning, stacklevel=3)
    return result
