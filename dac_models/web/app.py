"""The web demo's logic, without a browser: :class:`DemoApp` turns a photo and a camera into a :class:`DemoResult`.

One :class:`DemoApp` serves one server: each set of weights is loaded once (on first use: a released
name is downloaded then) and kept, and its :class:`~dac_models.infer.DepthAnyCamera` keeps the inference
plans of the last cameras, so a second photo of the same camera skips the plan.  :attr:`DemoResult.timings`
says what each step took, and whether the model and the plan were reused.  The Gradio page
(:mod:`dac_models.web.ui`) only converts what the browser sends and shows what comes back.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from .inputs import (
    CAMERA_FILE,
    ESTIMATE,
    EXIF,
    MAX_PIXELS,
    Photo,
    WebInputError,
    camera_from_file,
    estimate_camera,
    exif_camera,
    preset_camera,
    read_photo,
)
from .store import TempStore

__all__ = ["DemoApp", "DemoResult", "DEFAULT_WEIGHTS", "RANDOM_PREFIX"]

#: The weights choice of the shipped default model.
DEFAULT_WEIGHTS = "default"
#: Weights choices ``"random-init:MODEL"`` are untrained networks (tests, trying the page without weights).
RANDOM_PREFIX = "random-init:"

Progress = Optional[Callable[[float, str], Any]]


@dataclasses.dataclass
class DemoResult:
    """One prediction of the demo.

    Attributes:
        depth_rgb: the colour-mapped range with its colour bar in metres (uint8 RGB).
        erp_rgb: the ERP patch the network saw above its predicted range (uint8 RGB).
        files: ``{"range_npy", "depth_png", "ply", "meta", "glb": path}`` (see :mod:`dac_models.web.outputs`).
        timings: seconds per step: ``"read"``, ``"camera"``, ``"gravity"``, ``"model"`` (loading; 0 when
            reused), ``"plan"``, ``"predict"`` (network and mapping back), ``"write"``, ``"total"``.
        model_reused: the model was already loaded by an earlier request.
        plan_cached: the plan of this camera, pitch and roll came from the cache.
        notes: what was assumed (a camera file without image size, a resized photo, estimated angles, ...).
        camera: the camera used.
        pitch_deg: the pitch used (degrees).
        roll_deg: the roll used (degrees).
        colour_range: ``(near, far)`` metres of the colour map.
        prediction: the :class:`~dac_models.infer.DepthPrediction`.
        weights: the weights choice used.
        untrained: the weights are a random initialisation.
        model_load_s: how long loading the weights took (once per server; at its start for the first weights).
    """

    depth_rgb: np.ndarray
    erp_rgb: np.ndarray
    files: Dict[str, str]
    timings: Dict[str, float]
    model_reused: bool
    plan_cached: bool
    notes: List[str]
    camera: Any
    pitch_deg: float
    roll_deg: float
    colour_range: Tuple[float, float]
    prediction: Any
    weights: str
    untrained: bool = False
    model_load_s: float = 0.0

    @property
    def downloads(self) -> List[str]:
        """The files offered for download: range ``.npy``, 16-bit PNG, PLY, ``*_meta.json``."""
        return [self.files[k] for k in ("range_npy", "depth_png", "ply", "meta")]

    def summary(self) -> str:
        """The page's report of this prediction (Markdown): times, reuse, camera, angles, notes."""
        t = self.timings
        model = (f"reused (loaded once per server, in {self.model_load_s:.2f} s)" if self.model_reused
                 else f"loaded in {t['model']:.2f} s (once per server)")
        plan = (f"cached: reused in {t['plan']:.3f} s" if self.plan_cached
                else f"built in {t['plan']:.2f} s (cached for the next photo of this camera)")
        lines = [f"**Done in {t['total']:.2f} s** -- depth range {self.colour_range[0]:.2f} to "
                 f"{self.colour_range[1]:.2f} m (colour bar: 2nd to 98th percentile)",
                 f"* model ({self.weights}): {model}",
                 f"* plan: {plan}",
                 f"* network and mapping back: {t['predict']:.2f} s; reading {t['read']:.2f} s, camera "
                 f"{t['camera']:.2f} s, gravity {t['gravity']:.2f} s, files {t['write']:.2f} s",
                 f"* camera: {self.camera.model} {self.camera.width}x{self.camera.height}; pitch "
                 f"{self.pitch_deg:.1f} deg, roll {self.roll_deg:.1f} deg"]
        if self.untrained:
            lines.insert(0, "**UNTRAINED model (random initialisation): the depth is meaningless.**")
        lines += [f"* note: {n}" for n in self.notes]
        return "\n".join(lines)


def _angle(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WebInputError(f"{name} must be a number of degrees, got {value!r}") from None
    if not (math.isfinite(v) and -90.0 <= v <= 90.0):
        raise WebInputError(f"{name} must lie in [-90, 90] degrees, got {v:g}")
    return v


class DemoApp:
    """The demo's state: loaded models (one per weights choice), their plan caches, the temporary folder.

    Args:
        weights: the weights the page starts with: ``"default"`` (the shipped model), a released name
            (``dac models --pretrained``), or a checkpoint path given when the server starts.
        store: where uploads and results go (default: a fresh :class:`~dac_models.web.store.TempStore`).
        device: Torch device (default: CUDA when available, else CPU).
        random_init: a registered model name: offer that network untrained (``"random-init:NAME"``) and
            start with it -- for tests and for trying the page without weights.
        max_pixels: the largest photo taken.
        seed: the Torch seed of a random initialisation.
    """

    def __init__(self, weights: str = DEFAULT_WEIGHTS, *, store: Optional[TempStore] = None, device: Any = None,
                 random_init: Optional[str] = None, max_pixels: int = MAX_PIXELS, seed: int = 0) -> None:
        from ..weights.pretrained import list_pretrained

        self.store = store if store is not None else TempStore()
        self.device, self.max_pixels, self.seed = device, int(max_pixels), int(seed)
        first = f"{RANDOM_PREFIX}{random_init}" if random_init else str(weights)
        from ..weights.checkpoint import SHIPPED_MODELS

        self.choices: List[str] = list(dict.fromkeys([first, *SHIPPED_MODELS, *list_pretrained()]))
        self.first = first
        self._models: Dict[str, Any] = {}
        self._load_s: Dict[str, float] = {}
        self._lock = threading.Lock()

    # ------------------------------------------------------------------------------------ models
    def predictor(self, weights: Optional[str] = None, progress: Progress = None) -> Tuple[Any, bool]:
        """``(DepthAnyCamera, reused)`` for a weights choice, loaded on first use (a released name downloads).

        Raises:
            WebInputError: not one of :attr:`choices`, or the weights cannot be loaded (the reason).
        """
        name = self.first if weights is None else str(weights)
        if name not in self.choices:
            raise WebInputError(f"unknown weights {name!r}; this server offers: {', '.join(self.choices)}")
        if name in self._models:
            return self._models[name], True
        if progress is not None:
            progress(0.2, f"loading the weights {name} (a released name is downloaded on first use)")
        t0 = time.perf_counter()
        try:
            dac = self._load(name)
        except (ValueError, OSError, RuntimeError, ImportError, TypeError) as exc:
            raise WebInputError(f"the weights {name!r} could not be loaded: {exc}") from None
        self._models[name] = dac
        self._load_s[name] = time.perf_counter() - t0
        return dac, False

    def _load(self, name: str) -> Any:
        from ..infer import DepthAnyCamera

        if name.startswith(RANDOM_PREFIX):
            import torch

            from ..factory import create_model

            torch.manual_seed(self.seed)
            return DepthAnyCamera(create_model(name[len(RANDOM_PREFIX):]), device=self.device)
        return DepthAnyCamera(name, device=self.device)

    def warm_up(self, weights: Optional[str] = None) -> float:
        """Load a weights choice and run the network once on a small blank image (Torch's first call is slow);
        returns the seconds taken.  The plan of that image is dropped again, so the cache holds users' cameras only.
        """
        import camgeo

        t0 = time.perf_counter()
        dac, _ = self.predictor(weights)
        cam = camgeo.Pinhole(width=64, height=48, fx=32.0, fy=32.0, cx=31.5, cy=23.5)
        with self._lock:
            try:
                dac.predict(np.zeros((48, 64, 3), np.uint8), cam)
            except ValueError:
                pass  # a model that cannot take this camera: the first photo pays the warm-up
            dac.plans.clear()
        return time.perf_counter() - t0

    def load_seconds(self, weights: Optional[str] = None) -> Optional[float]:
        """How long loading a weights choice took (``None``: not loaded yet)."""
        return self._load_s.get(self.first if weights is None else weights)

    # ------------------------------------------------------------------------------------ camera
    def camera(self, photo: Photo, choice: str, camera_file: Optional[str] = None,
               camera_file_name: Optional[str] = None, fov_deg: float = 60.0) -> Tuple[Any, List[str]]:
        """``(camera, notes)`` of a camera choice (:data:`~.inputs.EXIF`, a preset, :data:`~.inputs.CAMERA_FILE`,
        :data:`~.inputs.ESTIMATE`); the photo is upright, and a note says so when it was turned."""
        if choice == EXIF:
            return exif_camera(photo, float(fov_deg))
        turned = [f"the photo was turned upright as its EXIF orientation says ({photo.turned})"] if photo.turned else []
        if choice == CAMERA_FILE:
            if not camera_file:
                raise WebInputError("the camera choice is 'camera file' but no camera file was uploaded")
            try:
                cam, notes = camera_from_file(camera_file, photo.size, camera_file_name, photo.name,
                                              scratch=self.store.scratch)
            except WebInputError as exc:
                if not turned:
                    raise
                raise WebInputError(f"{exc} ({turned[0]}: the camera file may describe the photo as stored, "
                                    "before it is turned)") from None
            return cam, turned + notes
        if choice == ESTIMATE:
            cam, notes = estimate_camera(photo.image, float(fov_deg), photo.exif)
            return cam, turned + notes
        cam, notes = preset_camera(choice, photo.size, float(fov_deg), photo.name)
        return cam, turned + notes

    # ------------------------------------------------------------------------------------ predict
    def predict(self, image: Any, *, image_name: Optional[str] = None, camera: str = EXIF,
                camera_file: Optional[str] = None, camera_file_name: Optional[str] = None, fov_deg: float = 60.0,
                pitch_deg: Any = 0.0, roll_deg: Any = 0.0, gravity_auto: bool = False,
                weights: Optional[str] = None, progress: Progress = None) -> DemoResult:
        """Predict metric depth for one photo and write its downloads.

        Args:
            image: the photo's file.
            image_name: the user's name of it (messages and file names).
            camera: a camera choice (:func:`~dac_models.web.inputs.camera_choices`).
            camera_file: the uploaded camera file (for :data:`~.inputs.CAMERA_FILE`).
            camera_file_name: the user's name of it.
            fov_deg: horizontal field of view of the pinhole preset (and the estimate's start).
            pitch_deg: camera pitch up, degrees in [-90, 90] (ignored with ``gravity_auto``).
            roll_deg: camera roll, degrees in [-90, 90] (ignored with ``gravity_auto``).
            gravity_auto: estimate pitch and roll from the photo's straight lines
                (:func:`dac_models.infer.gravity.resolve_gravity`; level when it cannot, said in the notes).
            weights: a weights choice (default: the first of :attr:`choices`).
            progress: called as ``progress(fraction, message)`` between steps.

        Raises:
            WebInputError: anything wrong with the inputs (the message is for the page).
        """
        say = progress or (lambda f, m: None)
        t0 = time.perf_counter()
        times: Dict[str, float] = {}
        pitch, roll = _angle(pitch_deg, "pitch"), _angle(roll_deg, "roll")
        say(0.0, "reading the photo")
        photo = read_photo(image, image_name, self.max_pixels)
        times["read"] = time.perf_counter() - t0
        t = time.perf_counter()
        cam, notes = self.camera(photo, camera, camera_file, camera_file_name, fov_deg)
        times["camera"] = time.perf_counter() - t
        t = time.perf_counter()
        if gravity_auto:
            say(0.1, "estimating pitch and roll")
            pitch, roll = self._gravity(photo, cam, notes)
        times["gravity"] = time.perf_counter() - t
        dac, reused = self.predictor(weights, say)
        name = self.first if weights is None else str(weights)
        times["model"] = 0.0 if reused else self._load_s[name]
        with self._lock:  # one prediction at a time per server: the plan cache and the model are shared
            result = self._run(dac, photo, cam, math.radians(pitch), math.radians(roll), times, say,
                               name.startswith(RANDOM_PREFIX))
        times["total"] = time.perf_counter() - t0
        return DemoResult(result[0], result[1], result[2], times, reused, result[3], notes, cam,
                          math.degrees(result[4].pitch), math.degrees(result[4].roll), result[5], result[4], name,
                          name.startswith(RANDOM_PREFIX), self._load_s[name])

    def _gravity(self, photo: Photo, cam: Any, notes: List[str]) -> Tuple[float, float]:
        from ..infer.gravity import GravityWarning, resolve_gravity

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GravityWarning)
            g = resolve_gravity(photo.image, cam, "auto", "auto")
        if g.source == "estimated":
            notes.append(f"pitch {math.degrees(g.pitch):.1f} deg and roll {math.degrees(g.roll):.1f} deg estimated "
                         f"from the photo's straight lines (confidence {g.confidence:.2f})")
        else:
            notes.append(f"gravity could not be estimated ({g.reason}): a level camera is assumed")
        notes += [str(c.message) for c in caught if not issubclass(c.category, GravityWarning)]
        return math.degrees(g.pitch), math.degrees(g.roll)

    def _run(self, dac: Any, photo: Photo, cam: Any, pitch: float, roll: float, times: Dict[str, float],
             say: Callable[[float, str], Any], untrained: bool) -> Tuple[np.ndarray, np.ndarray, Dict[str, str], bool, Any,
                                                          Tuple[float, float]]:
        from ..infer.images import image_array
        from .outputs import depth_picture, erp_picture, write_downloads

        say(0.4, "planning the ERP patch")
        t = time.perf_counter()
        builds = dac.plans.builds
        try:
            plan = dac.plan(cam, pitch, roll)
        except ValueError as exc:
            raise WebInputError(f"this camera cannot be predicted: {exc}") from None
        cached = dac.plans.builds == builds
        times["plan"] = time.perf_counter() - t
        say(0.6, "predicting")
        t = time.perf_counter()
        pred = dac.predict(photo.image, cam, pitch=pitch, roll=roll)
        times["predict"] = time.perf_counter() - t
        say(0.85, "writing the files")
        t = time.perf_counter()
        depth_rgb, colour_range = depth_picture(pred.range, pred.valid)
        x = plan.warp_image(image_array(photo.image, cam))
        x = x.detach().cpu().numpy() if not isinstance(x, np.ndarray) else x
        erp_rgb = erp_picture(x.transpose(1, 2, 0), pred.erp_range, pred.erp_valid, colour_range)
        files = write_downloads(pred, photo.image, self.store.new_result_dir(), photo.name, extra={
            "image": photo.name, "model": dac.name, "weights": dac.source, "untrained": untrained,
            "plan_cached": cached})
        times["write"] = time.perf_counter() - t
        return depth_rgb, erp_rgb, files, cached, pred, colour_range

    def close(self) -> None:
        """Remove every upload and result (:meth:`TempStore.close`)."""
        self.store.close()

    @property
    def results_dir(self) -> Path:
        """The folder of the results."""
        return self.store.results
