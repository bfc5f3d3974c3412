"""``check_camera_model`` and the one-property checks: the camera contract run by hypothesis.

Every property is a row of :data:`PROPERTIES`: which inputs it draws for a camera (strategies of
:mod:`camgeo.testing.strategies`) and which assertion functions of ``_contract`` it calls.  The
runner draws cameras of the model (or takes the one camera given), draws the inputs, and turns a
failure into one ``AssertionError`` naming the model's registry name, the property and the
minimal failing example that hypothesis' shrinking found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple, Type, Union

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.errors import HypothesisException
from hypothesis.extra import numpy as hnp

from ..cameras.base import CameraModel
from . import _contract as c
from ._spec import ModelSpec, model_name, model_spec
from .strategies import model_cameras

__all__ = ["PROPERTIES", "check_camera_model", "check_property",
           "check_batch_shapes",
           "check_dtypes",
           "check_unit_rays",
           "check_round_trip_pixels",
           "check_round_trip_rays",
           "check_domain",
           "check_float32",
           "check_numpy_torch",
           "check_gradients",
           "check_sentinels",
           "check_bad_arrays",
           "check_dict_round_trip",
           "check_copies",
           "check_validation",
           "check_scaled",
           "check_cropped",
           "check_contains",
           "check_fov",
]

ModelOrCamera = Union[str, Type[CameraModel], CameraModel]
Draw = Callable[[str, st.SearchStrategy[Any]], Any]

#: Examples per property of :func:`check_camera_model` unless told otherwise.
DEFAULT_EXAMPLES = 10


def _unit(a: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return np.where(n > 0, a / np.where(n > 0, n, 1.0), np.array([0.0, 0.0, 1.0]))


def _sphere(cam: CameraModel, n: int) -> st.SearchStrategy[np.ndarray]:
    """``n`` points anywhere on the sphere (valid or not) at ranges 1e-3 .. 1e4 (zero draws become +z)."""
    dirs = hnp.arrays(np.float64, (n, 3), elements=st.floats(-1.0, 1.0))
    logr = hnp.arrays(np.float64, (n, 1), elements=st.floats(-3.0, 4.0))
    return st.tuples(dirs, logr).map(lambda t: _unit(t[0]) * 10.0 ** t[1])


def _box(cam: CameraModel, n: int, lo: float, hi: float) -> st.SearchStrategy[np.ndarray]:
    """``n`` pixels in the box ``[lo, hi]`` (fractions of the pixel-centre range ``[0, W-1] x [0, H-1]``)."""
    size = np.array([cam.width - 1.0, cam.height - 1.0])
    return hnp.arrays(np.float64, (n, 2), elements=st.floats(lo, hi)).map(lambda t: t * size)


def _inner(cam: CameraModel, n: int) -> st.SearchStrategy[np.ndarray]:
    """``n`` valid points whose pixels lie in the central half of the image (well inside the domain;
    a pixel that is not valid there is replaced by the principal point's ray)."""
    def rays_of(uv: np.ndarray) -> np.ndarray:
        r, ok = cam.unproject(uv)
        r = np.where(ok[:, None], r, np.array([0.0, 0.0, 1.0]))
        return r * (1.0 + np.arange(n)[:, None] % 5)

    return _box(cam, n, 0.25, 0.75).map(rays_of)


def _centre(cam: CameraModel, n: int) -> st.SearchStrategy[np.ndarray]:
    """``n`` pixels within an eighth of the smaller image side of the image centre."""
    e = 0.999 * min(cam.width, cam.height) / 8
    c = np.array([cam.width / 2, cam.height / 2])
    return hnp.arrays(np.float64, (n, 2), elements=st.floats(-e, e)).map(lambda t: t + c)


def _any_pixels(cam: CameraModel, n: int) -> st.SearchStrategy[np.ndarray]:
    """``n`` pixels within three image sizes of the image (most outside it)."""
    return _box(cam, n, -3.0, 4.0)


def _distortion_names(cam: CameraModel) -> List[str]:
    return [n for n in cam.param_names if n not in ("fx", "fy", "cx", "cy")]


def _crop(cam: CameraModel, d: Draw) -> Tuple[int, int, int, int]:
    w, h = cam.width, cam.height
    return (d("left", st.integers(-(w // 4), w // 2)), d("top", st.integers(-(h // 4), h // 2)),
            d("crop_width", st.integers(max(1, w // 4), w)), d("crop_height", st.integers(max(1, h // 4), h)))


@dataclass(frozen=True)
class Property:
    """One promise of the camera contract: ``run(camera, spec, draw)`` draws its inputs through
    ``draw(label, strategy)`` and asserts."""

    name: str
    description: str
    run: Callable[[CameraModel, Optional[ModelSpec], Draw], None]
    #: the share of ``max_examples`` this property runs (the slow ones, gradcheck and fov, a third)
    share: float = 1.0


def _max_incidence(spec: Optional[ModelSpec]) -> float:
    return math.radians(spec.max_incidence_deg) if spec is not None else math.pi


def _batch_shapes(cam: CameraModel, spec: Optional[ModelSpec], d: Draw) -> None:
    shape = d("shape", st.sampled_from([(), (0,), (6,), (2, 3)]))
    c.assert_batch_shapes(cam, d("points", _inner(cam, 6)), shape)
    c.assert_inputs_kept(cam, d("probe", _sphere(cam, 4)))


def _round_trip_pixels(cam: CameraModel, spec: Optional[ModelSpec], d: Draw) -> None:
    c.assert_principal_axis(cam)
    c.assert_centre_valid(cam, d("centre", _centre(cam, 4)))
    c.assert_round_trip_pixels(cam, d("uv", _box(cam, 16, 0.0, 1.0)))


_ROWS: List[Property] = [
    Property("batch_shapes", "shapes (), (0,), (n,), (a, b) kept; batching changes nothing; inputs not modified",
             _batch_shapes),
    Property("dtypes", "NumPy and Torch float32 / float64 come back in their framework, dtype and device",
             lambda cam, s, d: c.assert_dtypes(cam, d("points", _inner(cam, 4)))),
    Property("unit_rays", "valid rays are unit vectors, invalid ones (0, 0, 0)",
             lambda cam, s, d: c.assert_unit_rays(cam, d("uv", _any_pixels(cam, 16)))),
    Property("round_trip_pixels", "project(unproject(uv)) == uv (1e-6 px) for valid pixels; the image centre and "
             "the principal point are valid", _round_trip_pixels),
    Property("round_trip_rays", "unproject(project(X)) == X / |X| (1e-9 rad) wherever project says valid",
             lambda cam, s, d: c.assert_round_trip_rays(cam, d("points", _sphere(cam, 16)))),
    Property("domain", "no point beyond the model's domain (behind a perspective camera) is valid; valid points "
             "behind the camera are not mirrored",
             lambda cam, s, d: c.assert_domain(cam, d("points", _sphere(cam, 16)), _max_incidence(s))),
    Property("float32", "float32 rays and pixels agree with float64 within float32's precision",
             lambda cam, s, d: c.assert_float32(cam, d("uv", _box(cam, 16, 0.0, 1.0)))),
    Property("numpy_torch", "NumPy and Torch float64 agree (relative 1e-12); skipped without torch",
             lambda cam, s, d: c.assert_numpy_torch_agree(cam, d("points", _sphere(cam, 16)),
                                                          d("uv", _box(cam, 16, 0.0, 1.0)))),
    Property("gradients", "torch.autograd.gradcheck of project and unproject; finite gradients next to invalid "
             "entries; skipped without torch", lambda cam, s, d: c.assert_gradients(cam, d("points", _inner(cam, 3))),
             share=1 / 3),
    Property("sentinels", "NaN / inf / zero inputs are invalid with the sentinels (uv = -1, rays = 0); every "
             "invalid entry carries them", lambda cam, s, d: c.assert_sentinels(
                 cam, d("good", _inner(cam, 3)), d("points", _sphere(cam, 32)),
                 d("far_uv", _any_pixels(cam, 16)))),
    Property("bad_arrays", "integer arrays are a TypeError, a wrong last dimension a ValueError, naming the argument",
             lambda cam, s, d: c.assert_bad_arrays_refused(cam)),
    Property("dict_round_trip", "to_dict holds every parameter; camera_from_dict(to_dict()) is an equal camera",
             lambda cam, s, d: c.assert_dict_round_trip(cam, d("points", _sphere(cam, 4)))),
    Property("copies", "pickle / copy / deepcopy are equal; cameras are immutable; replace makes a new camera",
             lambda cam, s, d: c.assert_copies(cam, d("points", _sphere(cam, 4)))),
    Property("validation", "bad parameters and sizes are refused naming the parameter",
             lambda cam, s, d: c.assert_validation(cam, _distortion_names(cam))),
    Property("scaled", "scaled(s, sy) is the camera of the resized image", lambda cam, s, d: c.assert_scaled(
        cam, d("points", _inner(cam, 8)), d("s", st.floats(0.25, 4.0)),
        d("sy", st.one_of(st.none(), st.floats(0.25, 4.0))))),
    Property("cropped", "cropped(left, top, w, h) is the camera of the sub-image",
             lambda cam, s, d: c.assert_cropped(cam, d("points", _inner(cam, 16)), *_crop(cam, d))),
    Property("contains", "contains(uv, margin) is the image rectangle shrunk by margin",
             lambda cam, s, d: c.assert_contains(cam, d("uv", _any_pixels(cam, 16)),
                                                 d("margin", st.floats(0.0, 10.0)))),
    Property("fov", "fov() is positive, bounds every valid pixel's incidence and covers the principal row",
             lambda cam, s, d: c.assert_fov(cam), share=1 / 3),
]

#: The properties of the camera contract, by name (see ``docs/testing.md``).
PROPERTIES: Dict[str, Property] = {p.name: p for p in _ROWS}


def _fmt(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"np.array({value.tolist()!r})"
    return repr(value)


def _target(model: ModelOrCamera) -> Tuple[str, Optional[ModelSpec], st.SearchStrategy[CameraModel]]:
    """The model's name, its spec (``None`` for a lone camera without one) and the cameras to check."""
    if isinstance(model, CameraModel):
        try:
            spec: Optional[ModelSpec] = model_spec(model)
        except LookupError:
            spec = None
        return model.model or type(model).__name__, spec, st.just(model)
    spec = model_spec(model)
    return model_name(model), spec, model_cameras(model, spec)


def _runner(name: str, prop: Property, spec: Optional[ModelSpec], cams: st.SearchStrategy[CameraModel],
            max_examples: int) -> Callable[[], None]:
    # shrinking stays (the minimal failing example); hypothesis' "explain" phase, which re-runs the
    # shrunk example hundreds of times to say which parts vary, is left out: it cost 30x the shrink
    @settings(max_examples=max_examples, deadline=None, report_multiple_bugs=False,
              phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink],
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large])
    @given(cam=cams, data=st.data())
    def run(cam: CameraModel, data: Any) -> None:
        drawn: List[Tuple[str, Any]] = []

        def draw(label: str, strategy: st.SearchStrategy[Any]) -> Any:
            value = data.draw(strategy, label=label)
            drawn.append((label, value))
            return value

        try:
            prop.run(cam, spec, draw)
        except HypothesisException:
            raise
        except Exception as exc:  # noqa: BLE001 - any error of the model is a broken promise
            example = "; ".join([f"camera = {cam!r}"] + [f"{k} = {_fmt(v)}" for k, v in drawn])
            what = str(exc) if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {exc}"
            raise AssertionError(f"camera model {name!r} breaks the property {prop.name!r} ({prop.description}): "
                                 f"{what}\n  minimal failing example: {example}") from None

    return run  # type: ignore[no-any-return]


def check_property(model_or_instance: ModelOrCamera, prop: str, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """Check one property of :data:`PROPERTIES` (``"round_trip_rays"``, ...) for a model (name or class:
    cameras drawn by :func:`~camgeo.testing.cameras`) or one camera instance.

    Raises:
        AssertionError: naming the model, the property and the minimal failing example.
    """
    if prop not in PROPERTIES:
        raise ValueError(f"unknown camera property {prop!r}; the properties are {sorted(PROPERTIES)}")
    if isinstance(max_examples, bool) or not isinstance(max_examples, int) or max_examples < 1:
        raise ValueError(f"max_examples must be a positive integer, got {max_examples!r}")
    name, spec, cams = _target(model_or_instance)
    _runner(name, PROPERTIES[prop], spec, cams, max_examples)()


def check_camera_model(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES,
                       skip: Optional[Mapping[str, str]] = None) -> List[str]:
    """Check the whole camera contract (every property of :data:`PROPERTIES`) for a model or one camera.

    Args:
        model_or_instance: a registered model's name, a :class:`~camgeo.CameraModel` subclass (its
            cameras are drawn from its :class:`~camgeo.testing.ModelSpec`) or one camera.
        max_examples: hypothesis examples per property (the slow ones, ``gradients`` and ``fov``,
            run a third of them).
        skip: ``{property: reason}`` of properties the model legitimately breaks (added to the spec's
            own ``skip``); the reason is required.

    Returns:
        The names of the properties checked.

    Raises:
        AssertionError: the first broken property, naming the model, the property and the minimal
            failing example.
    """
    skips: Dict[str, str] = {}
    try:
        skips.update(model_spec(model_or_instance).skip)
    except LookupError:
        pass
    skips.update(skip or {})
    for prop, reason in skips.items():
        if prop not in PROPERTIES:
            raise ValueError(f"skip names unknown property {prop!r}; the properties are {sorted(PROPERTIES)}")
        if not isinstance(reason, str) or not reason.strip():
            raise ValueError(f"skip[{prop!r}] needs a reason (a non-empty string), got {reason!r}")
    done = []
    for prop in PROPERTIES:
        if prop not in skips:
            n = max(1, round(max_examples * PROPERTIES[prop].share))
            check_property(model_or_instance, prop, max_examples=n)
            done.append(prop)
    return done



def check_batch_shapes(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``batch_shapes`` of :data:`PROPERTIES` (``check_property(model_or_instance, "batch_shapes")``)."""
    check_property(model_or_instance, "batch_shapes", max_examples=max_examples)


def check_dtypes(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``dtypes`` of :data:`PROPERTIES` (``check_property(model_or_instance, "dtypes")``)."""
    check_property(model_or_instance, "dtypes", max_examples=max_examples)


def check_unit_rays(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``unit_rays`` of :data:`PROPERTIES` (``check_property(model_or_instance, "unit_rays")``)."""
    check_property(model_or_instance, "unit_rays", max_examples=max_examples)


def check_round_trip_pixels(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``round_trip_pixels`` of :data:`PROPERTIES` (``check_property(model_or_instance, "round_trip_pixels")``)."""
    check_property(model_or_instance, "round_trip_pixels", max_examples=max_examples)


def check_round_trip_rays(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``round_trip_rays`` of :data:`PROPERTIES` (``check_property(model_or_instance, "round_trip_rays")``)."""
    check_property(model_or_instance, "round_trip_rays", max_examples=max_examples)


def check_domain(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``domain`` of :data:`PROPERTIES` (``check_property(model_or_instance, "domain")``)."""
    check_property(model_or_instance, "domain", max_examples=max_examples)


def check_float32(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``float32`` of :data:`PROPERTIES` (``check_property(model_or_instance, "float32")``)."""
    check_property(model_or_instance, "float32", max_examples=max_examples)


def check_numpy_torch(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``numpy_torch`` of :data:`PROPERTIES` (``check_property(model_or_instance, "numpy_torch")``)."""
    check_property(model_or_instance, "numpy_torch", max_examples=max_examples)


def check_gradients(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``gradients`` of :data:`PROPERTIES` (``check_property(model_or_instance, "gradients")``)."""
    check_property(model_or_instance, "gradients", max_examples=max_examples)


def check_sentinels(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``sentinels`` of :data:`PROPERTIES` (``check_property(model_or_instance, "sentinels")``)."""
    check_property(model_or_instance, "sentinels", max_examples=max_examples)


def check_bad_arrays(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``bad_arrays`` of :data:`PROPERTIES` (``check_property(model_or_instance, "bad_arrays")``)."""
    check_property(model_or_instance, "bad_arrays", max_examples=max_examples)


def check_dict_round_trip(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``dict_round_trip`` of :data:`PROPERTIES` (``check_property(model_or_instance, "dict_round_trip")``)."""
    check_property(model_or_instance, "dict_round_trip", max_examples=max_examples)


def check_copies(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``copies`` of :data:`PROPERTIES` (``check_property(model_or_instance, "copies")``)."""
    check_property(model_or_instance, "copies", max_examples=max_examples)


def check_validation(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``validation`` of :data:`PROPERTIES` (``check_property(model_or_instance, "validation")``)."""
    check_property(model_or_instance, "validation", max_examples=max_examples)


def check_scaled(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``scaled`` of :data:`PROPERTIES` (``check_property(model_or_instance, "scaled")``)."""
    check_property(model_or_instance, "scaled", max_examples=max_examples)


def check_cropped(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``cropped`` of :data:`PROPERTIES` (``check_property(model_or_instance, "cropped")``)."""
    check_property(model_or_instance, "cropped", max_examples=max_examples)


def check_contains(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``contains`` of :data:`PROPERTIES` (``check_property(model_or_instance, "contains")``)."""
    check_property(model_or_instance, "contains", max_examples=max_examples)


def check_fov(model_or_instance: ModelOrCamera, *, max_examples: int = DEFAULT_EXAMPLES) -> None:
    """The property ``fov`` of :data:`PROPERTIES` (``check_property(model_or_instance, "fov")``)."""
    check_property(model_or_instance, "fov", max_examples=max_examples)
