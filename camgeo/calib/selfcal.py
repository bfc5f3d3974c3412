"""Plumb-line self-calibration: a camera's focal length and distortion from the straight lines of photos.

A straight 3-D line is a great circle on the sphere of rays, whatever the lens.  Lifted through a wrong
camera, the images of straight lines bend off their great circles; :func:`self_calibrate` finds the
camera that makes them straight again:

1. **Start.**  ``init`` (a nominal camera: a datasheet focal length and the lens model), or, for a
   circular fisheye, the equidistant lens of the image circle (:func:`camgeo.detect_image_circle`)
   with a nominal field of view (``fov_deg``, default 180 degrees).
2. **Edges.**  Canny edge chains of every image (:func:`camgeo.calib.lines.edge_chains`), inside the
   image circle where there is one.
3. **Rounds** (three, from loose to tight): the chains are lifted through the current camera, cut into
   pieces that each lie on one great circle (a spherical Douglas-Peucker split, 3, 1.5 then 1 px);
   pieces too short, or curved beyond the round's tolerance (curved objects, not straight in 3-D), are
   left out.  In every image a **Manhattan frame** is looked for (three orthogonal line directions: the
   search of :func:`camgeo.estimate_gravity`, ``camgeo/calib/_manhattan.py``, with the first round's
   3-degree tolerance for every piece) and each piece given its direction.  Then Levenberg-Marquardt with
   Huber weights minimises the distances (pixels, approximately) of the lifted points to their piece's
   best great circle, plus the distances by which the pieces' circles miss their direction, over the
   camera's free parameters and the frames' rotations (``camgeo/calib/_selfcal_solve.py``).

**What lines can tell.**  Straight lines alone determine the lens only up to an exact one-parameter
gauge: the ray-space map ``(x, y, z) -> (x, y, z / s)`` takes every plane through the centre to another
one, so the camera composed with it straightens every line just as well.  It changes the focal length
at the centre by ``s`` and keeps the 90-degree circle (the field of view of a 180-degree lens) fixed.
A distortion model rich enough to follow it (Kannala-Brandt with four terms, Mei with ``xi`` and
``k1, k2``) leaves the focal length free; a rigid one (equidistant, unified with one ``alpha``) fixes it
through its own shape.  The orthogonality of the Manhattan directions breaks the gauge for every
model -- unless a direction lies on the optical axis (a camera facing a wall squarely): images taken
in several directions help there, and every extra image adds lines and covers more of the image.
Without a Manhattan frame in any image (``manhattan=False``, a scene without three orthogonal line
directions) a :class:`camgeo.CalibrationWarning` says that the focal length rests on the model.
The principal point is held by default (``fix``); it is observable from strongly distorted lines only.

See ``docs/geometry/self_calibration.md`` for accuracy and failure cases.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from ..cameras.base import CameraModel
from . import _selfcal_solve as solver
from ._manhattan import LineSet, assign, manhattan_frame
from .circle import ImageCircle, detect_image_circle
from .errors import CalibrationWarning, EstimationError

__all__ = ["SelfCalibrationResult", "self_calibrate", "focal_at_centre", "DEFAULT_FOV_DEG"]

#: nominal full field of view (degrees) of a circular fisheye started from its image circle
DEFAULT_FOV_DEG = 180.0
#: parameters held by default besides the principal point: tangential, thin-prism and tilt terms
_HELD = ("p0", "p1", "p2", "s0", "s1", "s2", "s3", "s4", "sx1", "sy1", "tau_x", "tau_y")
_HELD_BY_MODEL = {"opencv": ("k4", "k5", "k6")}
#: (split tolerance px, axis tolerance degrees, Huber scale px) of the rounds
_ROUNDS = ((3.0, 3.0, 2.0), (1.5, 1.5, 1.0), (1.0, 1.0, 1.0))
_MIN_POINTS = 20  # fewest points of a line piece
_MIN_SPAN = math.radians(4.0)  # shortest arc of a line piece
_MIN_LINES = 8  # fewest line pieces in all images
_FRAME_HYPOTHESES = 600  # RANSAC hypotheses of an image's Manhattan frame
_SUBSAMPLE = 2  # every other point of a piece enters the solve (neighbours' edge noise is correlated)


@dataclass(frozen=True)
class SelfCalibrationResult:
    """The outcome of :func:`self_calibrate`.

    Attributes:
        camera: the calibrated camera (the model of ``init``, or ``model``).
        rms: RMS distance of the lines' points from their great circles, in pixels (each angular
            residual times the camera's pixels per radian at the point: approximate).
        rms_rad: the same RMS as an angle on the sphere (radians; the RMS of ``n . r``).
        lines: ``(N, 2)`` pixel arrays of the line pieces used in the last round.
        line_images: index of the image each piece comes from.
        line_axes: Manhattan direction (0, 1, 2 of ``frames[image]``) of each piece, -1 for none.
        n_lines: number of line pieces used.
        frames: per image, a ``(3, 3)`` rotation whose columns are the three orthogonal line directions
            found in it (camera frame: x right, y down, z forward), or None where none was found.
        focal: the calibrated camera's focal length at its principal point, pixels per radian (for
            every model the same quantity: ``fx`` of an equidistant lens, ``fx / (1 + xi)`` of Mei).
        converged: the last round's solver stopped on a vanishing improvement (not on its iteration cap).
        init: the camera the rounds started from.
        image_circle: the image circle of the first image, when one was found.
    """

    camera: CameraModel
    rms: float
    rms_rad: float
    lines: Tuple[np.ndarray, ...]
    line_images: Tuple[int, ...]
    line_axes: Tuple[int, ...]
    n_lines: int
    frames: Tuple[Optional[np.ndarray], ...]
    focal: float
    converged: bool
    init: CameraModel
    image_circle: Optional[ImageCircle]


def focal_at_centre(camera: CameraModel) -> float:
    """The focal length at the principal point: pixels per radian there (one over the angle between the
    rays of ``(cx, cy)`` and ``(cx + 1, cy)``).  The same quantity for every model -- ``fx`` of a pinhole
    or an equidistant lens, ``fx / (1 + xi)`` of Mei and double sphere -- and the one plumb lines pin down
    (with a Manhattan frame) when a model's own ``fx`` trades off against its distortion terms."""
    p = camera.params
    rays, ok = camera.unproject(np.array([[p["cx"], p["cy"]], [p["cx"] + 1.0, p["cy"]]]))
    ang = math.acos(min(1.0, float(np.dot(rays[0], rays[1]))))
    return 1.0 / ang if bool(np.all(ok)) and ang > 0 else float("nan")


def _as_images(images: Any) -> List[np.ndarray]:
    if isinstance(images, np.ndarray) or hasattr(images, "__array_interface__"):
        arr = np.asarray(images)
        if arr.ndim == 3 and arr.shape[2] > 4:
            raise ValueError(f"images must be one (H, W) / (H, W, C) image or a list of them, got shape {arr.shape}")
        images = [arr]
    elif not isinstance(images, (list, tuple)) or len(images) == 0:
        raise TypeError(f"images must be an image array or a non-empty list of them, got {type(images).__name__}")
    out = [np.asarray(im) for im in images]
    for i, im in enumerate(out):
        if im.ndim not in (2, 3) or im.shape[0] < 16 or im.shape[1] < 16:
            raise ValueError(f"images[{i}] must be an (H, W) or (H, W, C) image of at least 16x16, got {im.shape}")
        if im.shape[:2] != out[0].shape[:2]:
            raise ValueError(f"images[{i}] is {im.shape[1]}x{im.shape[0]}, images[0] {out[0].shape[1]}x"
                             f"{out[0].shape[0]}: all images must come from the one camera, at one size")
    return out


def _circles(images: Sequence[np.ndarray]) -> List[Optional[ImageCircle]]:
    out: List[Optional[ImageCircle]] = []
    for im in images:
        try:
            out.append(detect_image_circle(im, n_rays=360))
        except EstimationError:
            out.append(None)
    return out


def _start(images: Sequence[np.ndarray], init: Any, model: Optional[str], fov_deg: float,
           circles: Sequence[Optional[ImageCircle]]) -> CameraModel:
    """The starting camera: ``init`` (converted to ``model``) or the image circle's equidistant lens."""
    h, w = images[0].shape[:2]
    if init is None:
        circle = next((c for c in circles if c is not None), None)
        if circle is None:
            raise EstimationError("init=None needs a circular fisheye image (a dark border around an image "
                                  "circle) to start from; none was found: pass init=<a nominal camera>, e.g. "
                                  "a fisheye with its datasheet focal length")
        return circle.camera(fov_deg=fov_deg, model=model or "kannala_brandt")
    if not isinstance(init, CameraModel) or init.batch_shape != ():
        raise TypeError(f"init must be a single (unbatched) camgeo camera or None, got {init!r}")
    if init.size != (w, h):
        raise ValueError(f"init is {init.width}x{init.height} but the images are {w}x{h}: pass the camera "
                         f"of the images' size (camera.scaled(s) resizes one)")
    if model is None or model == init.model:
        return init
    from .fitting import fit

    return fit(init, model, max_angle=min(init.fov().max_angle, math.pi * 0.999)).camera


def _free_names(cam: CameraModel, fix: Optional[Sequence[str]], square_pixels: bool) -> Tuple[str, ...]:
    names = type(cam).param_names
    if fix is None:
        held = {"cx", "cy", *_HELD, *_HELD_BY_MODEL.get(cam.model, ())}
    else:
        if isinstance(fix, str):
            fix = (fix,)
        unknown = sorted(set(fix) - set(names))
        if unknown:
            raise ValueError(f"fix names unknown parameter(s) {unknown} of {cam.model!r}; its parameters are "
                             f"{list(names)}")
        held = set(fix)
    if square_pixels:
        held.add("fy")
    free = tuple(n for n in names if n not in held)
    if "fx" not in free and "fy" not in free and not any(n not in ("cx", "cy") for n in free):
        raise ValueError(f"fix={fix!r} leaves nothing to calibrate")
    return free


def _pieces(chains: Tuple[np.ndarray, np.ndarray], cam: CameraModel, tol_px: float) -> List[Any]:
    """Straight-line pieces (``lines.GreatCircle``) of an image's chains (points, starts) through ``cam``:
    ``fit_lines(lift_chains(...))`` on the chains as one array."""
    from .lines import _fit_flat, _lift_flat

    return _fit_flat(*_lift_flat(*chains, cam, _MIN_POINTS), tol_px, _MIN_POINTS, _MIN_SPAN, tol_px / 2)


def _problem(per_image: Sequence[Sequence[Any]], cam: CameraModel, frames: List[Optional[np.ndarray]],
             axis_tol: float, huber_px: float, rng: np.random.Generator, find_frames: bool) -> solver.Problem:
    """The solve's data from the pieces of every image; frames found (``find_frames``) or reassigned."""
    pix, rays, img, axes, starts = [], [], [], [], []
    n = 0
    for i, pieces in enumerate(per_image):
        if not pieces:
            continue
        lines = LineSet.with_tolerance(np.array([g.normal for g in pieces]),
                                       np.array([len(g.pixels) for g in pieces]), axis_tol)
        k = np.full(len(pieces), -1)
        if find_frames:
            found = manhattan_frame(lines, rng, count=_FRAME_HYPOTHESES)
            frames[i] = None if found is None else found[0].R
        frame = frames[i]
        if frame is not None:
            k = assign(lines, frame)[0]
        for g, a in zip(pieces, k):
            starts.append(n)
            sub = g.pixels[::_SUBSAMPLE]
            n += len(sub)
            pix.append(sub)
            rays.append(g.rays[::_SUBSAMPLE])
            img.append(i)
            axes.append(int(a))
    allp = np.concatenate(pix)
    near = solver.Linearisation.at(cam, np.concatenate(rays), np.ones(len(allp), bool))  # the pieces' own rays
    return solver.Problem(allp, np.asarray(starts), near.pixel_scale(), np.asarray(img), np.asarray(axes),
                          list(frames), huber_px, start=near)


def _check_data(per_image: Sequence[Sequence[Any]], n_free: int) -> None:
    n_lines = sum(len(p) for p in per_image)
    if n_lines < max(_MIN_LINES, 2 * n_free):
        raise EstimationError(
            f"too few straight lines: {n_lines} line pieces of at least {_MIN_POINTS} points and "
            f"{math.degrees(_MIN_SPAN):.0f} degrees in all images, {max(_MIN_LINES, 2 * n_free)} needed "
            "(plumb-line calibration needs photos with straight edges: buildings, rooms, furniture)")


def self_calibrate(
    images: Any,
    model: Optional[str] = None,
    init: Optional[CameraModel] = None,
    *,
    fix: Optional[Sequence[str]] = None,
    square_pixels: bool = True,
    fov_deg: float = DEFAULT_FOV_DEG,
    manhattan: bool = True,
    max_iterations: int = 30,
    seed: int = 0,
) -> SelfCalibrationResult:
    """Calibrate a camera from the straight lines in one or more of its photos (no board).

    See the module docstring for the method and for what lines can and cannot determine.

    Args:
        images: one ``(H, W)`` / ``(H, W, C)`` image or a list of them, all from the one camera at one size
            (any integer or float dtype).
        model: the camera model to calibrate (``camgeo.list_camera_models()``); default: the model of
            ``init``, or ``"kannala_brandt"`` without one.  An ``init`` of another model is converted
            first (:func:`camgeo.fit`).
        init: a nominal camera of the images' size: focal length (e.g. from a datasheet) and distortion
            to start from.  ``None``: the images must show a circular fisheye's image circle; the start
            is its equidistant lens with a ``fov_deg`` field of view.
        fix: parameter names held at their starting values.  Default: the principal point and the
            tangential, thin-prism and tilt terms (and OpenCV's rational ``k4..k6``); ``()`` frees all.
        square_pixels: hold ``fy / fx`` at its starting ratio (``fy`` follows ``fx``).
        fov_deg: nominal full field of view (degrees) of a circular fisheye when ``init`` is None.
        manhattan: use the orthogonality of a Manhattan scene's three line directions (fixes the focal
            length, see the module docstring); ``False``: straightness alone.
        max_iterations: Levenberg-Marquardt iterations per round.
        seed: seed of the RANSAC of the Manhattan frames (results are deterministic for a seed).

    Returns:
        :class:`SelfCalibrationResult` (``camera``, ``rms`` in pixels, ``rms_rad``, ``lines``, ``n_lines``,
        ``frames``, ``focal``, ``converged``, ...).

    Raises:
        camgeo.EstimationError: no usable straight lines in the images, or ``init=None`` without an image
            circle to start from.
        TypeError, ValueError: images, ``init``, ``model`` or ``fix`` of the wrong kind (the message names it).

    Warns:
        camgeo.CalibrationWarning: no Manhattan frame in any image (the focal length then rests on the
            distortion model's shape), or the last round stopped at its iteration cap.
    """
    imgs = _as_images(images)
    fov = float(fov_deg)
    if not (math.isfinite(fov) and 0.0 < fov <= 360.0):
        raise ValueError(f"fov_deg must be in (0, 360] degrees, got {fov_deg!r}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    if model is not None:
        from ..cameras.base import model_class

        model_class(model)  # an unknown name is refused here, with the list of models
    circles = _circles(imgs)
    start = _start(imgs, init, model, fov, circles)
    names = _free_names(start, fix, square_pixels)
    ratio = float(start.params["fy"]) / float(start.params["fx"])
    par = solver.Parametrisation(start, names, square_pixels, ratio)
    chains = [_chains(im, c) for im, c in zip(imgs, circles)]
    return _rounds(par, start, chains, manhattan, max_iterations, seed, circles[0])


def _chains(image: np.ndarray, circle: Optional[ImageCircle]) -> Tuple[np.ndarray, np.ndarray]:
    """The image's :func:`~camgeo.calib.lines.edge_chains` (inside the image circle) as ``(points, starts)``."""
    from .lines import _chains_flat, grey_image

    grey, valid = grey_image(image)
    if circle is not None:
        valid &= circle.mask(image.shape, margin=3.0)
    return _chains_flat(grey, valid)


def _rounds(par: solver.Parametrisation, start: CameraModel, chains: Sequence[Tuple[np.ndarray, np.ndarray]],
            manhattan: bool, max_iterations: int, seed: int,
            circle: Optional[ImageCircle]) -> SelfCalibrationResult:
    """The loose-to-tight rounds of line selection and solving (module docstring, step 3)."""
    rng = np.random.default_rng(seed)
    cam = par.camera(par.vector(start))
    frames: List[Optional[np.ndarray]] = [None] * len(chains)
    result = None
    for r, (tol_px, axis_deg, huber) in enumerate(_ROUNDS):
        per_image = [_pieces(c, cam, tol_px) for c in chains]
        _check_data(per_image, len(par.names))
        prob = _problem(per_image, cam, frames, math.radians(axis_deg), huber, rng, manhattan and r == 0)
        if r == 0 and (not manhattan or all(f is None for f in prob.frames)):
            warnings.warn("no Manhattan frame (three orthogonal line directions) in any image: the focal length "
                          "rests on the distortion model's shape alone; hold distortion terms (fix=...) or "
                          "add photos of rooms or buildings", CalibrationWarning, stacklevel=3)
        result = solver.solve(par, cam, prob, max_iterations=max_iterations)
        cam, frames = result.camera, result.frames
        last = (per_image, prob)
    assert result is not None
    per_image, prob = last
    if not result.converged:
        warnings.warn(f"self-calibration stopped after {max_iterations} iterations without converging",
                      CalibrationWarning, stacklevel=3)
    return _result(cam, start, result, prob, circle)


def _result(cam: CameraModel, start: CameraModel, res: solver.SolveResult, prob: solver.Problem,
            circle: Optional[ImageCircle]) -> SelfCalibrationResult:
    m = len(prob.pixels)
    plumb = res.residuals[:m]
    rms_px = float(np.sqrt(np.mean(plumb ** 2)))
    rms_rad = float(np.sqrt(np.mean((plumb / prob.scale) ** 2)))
    bounds = np.r_[prob.starts, m]
    lines = tuple(prob.pixels[a:b] for a, b in zip(bounds[:-1], bounds[1:]))
    used = tuple(int(a) if res.frames[int(i)] is not None else -1 for a, i in zip(prob.axis, prob.image))
    return SelfCalibrationResult(cam, rms_px, rms_rad, lines, tuple(int(i) for i in prob.image), used, len(lines),
                                 tuple(res.frames), focal_at_centre(cam), res.converged, start, circle)
