"""``ModelSpec``: what the testing strategies need to know about one camera model.

A spec says how realistic cameras of a model look (image sizes, the field of view at the image
edge, ranges of the distortion terms of real lenses), gives one representative calibration and
the cones the deterministic checks sample, and names what the model's domain promises beyond the
generic contract (``max_incidence_deg``).  The built-in models' specs live here (:data:`BUILTIN_SPECS`);
a model from a plugin provides its own through the class hook ``testing_spec()`` (a classmethod
returning a :class:`ModelSpec`), see ``docs/testing.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Sequence, Tuple, Type, Union

from ..cameras.base import CameraModel, model_class

__all__ = ["ModelSpec", "BUILTIN_SPECS", "model_spec", "DEFAULT_SIZES"]

#: Image sizes ``(width, height)`` of real cameras the strategies draw from (VGA, WVGA, HD, 4:3, square).
DEFAULT_SIZES: Tuple[Tuple[int, int], ...] = (
    (320, 240), (640, 480), (752, 480), (1024, 768), (1280, 960), (1280, 720), (512, 512), (1344, 1344),
)


@dataclass(frozen=True)
class ModelSpec:
    """How to draw realistic cameras of one model, and what its domain promises.

    Attributes:
        example: keyword arguments (``width``, ``height`` and every parameter) of one
            representative real calibration; the deterministic checks use it.
        distortion: ``{parameter: (low, high)}``, the ranges of the terms other than
            ``fx, fy, cx, cy`` seen in real lenses of the model (drawn uniformly; a range
            holding 0 also draws 0 now and then).  Every term not named keeps its default.
        edge_deg: ``(low, high)``, degrees: the incidence angle of a ray at the left/right
            image edge on the principal row; the focal length follows from it (through the
            model itself, so any model works).
        must_deg: every direction of the example camera closer than this to +z is valid.
        probe_deg: the example camera is probed with directions up to this angle.
        max_incidence_deg: no valid point lies farther than this from +z (90 for a
            perspective model: nothing behind the camera is valid); 180 says nothing.
        sizes: image sizes ``(width, height)`` to draw from.
        square_pixels: ``fy == fx`` always (else within 0.5 %).
        skip: ``{property: reason}``: properties the model legitimately breaks.
    """

    example: Mapping[str, Any]
    distortion: Mapping[str, Tuple[float, float]] = field(default_factory=dict)
    edge_deg: Tuple[float, float] = (30.0, 60.0)
    must_deg: float = 30.0
    probe_deg: float = 90.0
    max_incidence_deg: float = 180.0
    sizes: Sequence[Tuple[int, int]] = DEFAULT_SIZES
    square_pixels: bool = False
    skip: Mapping[str, str] = field(default_factory=dict)

    def make_example(self, cls: Type[CameraModel]) -> CameraModel:
        """The representative camera (the class ``cls`` with :attr:`example`)."""
        return cls(**dict(self.example))


_ERP_F = 512 / math.pi

#: Parameters typical of real calibrations (values of the kind OpenCV, Kalibr, Basalt, COLMAP and
#: Aria calibrations publish; none is an identity model) and ranges around them.
BUILTIN_SPECS: Dict[str, ModelSpec] = {
    "pinhole": ModelSpec(
        dict(width=640, height=480, fx=525.3, fy=523.9, cx=319.7, cy=241.2),
        edge_deg=(20.0, 60.0), must_deg=80.0, probe_deg=89.0, max_incidence_deg=90.0),
    "kannala_brandt": ModelSpec(  # ~200 degree fisheye (valid up to ~136 degrees)
        dict(width=1344, height=1344, fx=340.2, fy=339.7, cx=671.8, cy=672.4,
             k1=0.05, k2=-0.01, k3=0.002, k4=-0.0003),
        distortion=dict(k1=(-0.05, 0.1), k2=(-0.03, 0.02), k3=(-0.005, 0.005), k4=(-0.001, 0.001)),
        edge_deg=(45.0, 110.0), must_deg=130.0, probe_deg=150.0),
    "equirectangular": ModelSpec(
        dict(width=1024, height=512, fx=_ERP_F, fy=_ERP_F, cx=511.5, cy=255.5),
        edge_deg=(20.0, 179.0), must_deg=179.0, probe_deg=180.0, square_pixels=True,
        sizes=((1024, 512), (512, 256), (640, 320), (400, 300), (320, 240), (2048, 1024))),
    "opencv": ModelSpec(  # full 14-coefficient rational + thin prism + tilt, wide-angle lens
        dict(width=1280, height=960, fx=702.4, fy=701.9, cx=640.3, cy=479.6,
             k1=-0.25, k2=0.08, p1=2e-4, p2=-3e-4, k3=-0.01, k4=0.05, k5=-0.01, k6=0.002,
             s1=1e-4, s2=-2e-5, s3=-1e-4, s4=3e-5, tau_x=0.002, tau_y=-0.001),
        distortion=dict(k1=(-0.3, 0.1), k2=(-0.02, 0.1), p1=(-1e-3, 1e-3), p2=(-1e-3, 1e-3), k3=(-0.02, 0.02),
                        k4=(0.0, 0.1), k5=(-0.02, 0.02), k6=(-0.005, 0.005), s1=(-2e-4, 2e-4),
                        s2=(-5e-5, 5e-5), s3=(-2e-4, 2e-4), s4=(-5e-5, 5e-5), tau_x=(-3e-3, 3e-3),
                        tau_y=(-3e-3, 3e-3)),
        edge_deg=(20.0, 45.0), must_deg=45.0, probe_deg=70.0, max_incidence_deg=90.0),
    "division": ModelSpec(  # one-parameter division model, barrel distortion
        dict(width=1280, height=960, fx=610.5, fy=609.8, cx=641.2, cy=478.9, k=-0.18),
        distortion=dict(k=(-0.3, 0.02)), edge_deg=(25.0, 55.0), must_deg=60.0, probe_deg=120.0),
    "thin_prism_fisheye": ModelSpec(  # COLMAP THIN_PRISM_FISHEYE (ETH3D-like)
        dict(width=752, height=480, fx=361.6, fy=361.2, cx=376.3, cy=239.8,
             k1=0.028, k2=-0.0042, p1=1.1e-4, p2=-5.3e-5, k3=5.2e-4, k4=-3.1e-5, sx1=3.2e-4, sy1=-2.1e-4),
        distortion=dict(k1=(-0.05, 0.05), k2=(-0.01, 0.01), p1=(-3e-4, 3e-4), p2=(-3e-4, 3e-4),
                        k3=(-1e-3, 1e-3), k4=(-1e-4, 1e-4), sx1=(-5e-4, 5e-4), sy1=(-5e-4, 5e-4)),
        edge_deg=(30.0, 70.0), must_deg=80.0, probe_deg=120.0),
    "fisheye624": ModelSpec(  # Project Aria SLAM-camera-like FISHEYE624
        dict(width=640, height=480, fx=241.3, fy=241.3, cx=318.6, cy=237.4,
             k0=-0.0255, k1=0.0978, k2=-0.0676, k3=0.0106, k4=0.0048, k5=-0.0016,
             p0=1.2e-4, p1=-2.3e-4, s0=2.1e-4, s1=-1.1e-4, s2=-3.2e-4, s3=5.0e-5),
        distortion=dict(k0=(-0.04, -0.01), k1=(0.08, 0.11), k2=(-0.08, -0.06), k3=(0.005, 0.015),
                        k4=(0.003, 0.006), k5=(-0.002, -0.001), p0=(-3e-4, 3e-4), p1=(-3e-4, 3e-4),
                        s0=(-4e-4, 4e-4), s1=(-4e-4, 4e-4), s2=(-4e-4, 4e-4), s3=(-4e-4, 4e-4)),
        edge_deg=(40.0, 75.0), must_deg=75.0, probe_deg=110.0),
    "field_of_view": ModelSpec(  # Devernay-Faugeras FOV model (PTAM / DSO style)
        dict(width=752, height=480, fx=270.4, fy=269.8, cx=376.1, cy=240.3, w=0.93),
        distortion=dict(w=(0.6, 1.1)), edge_deg=(35.0, 70.0), must_deg=75.0, probe_deg=150.0),
    "mei": ModelSpec(  # Mei / cv2.omnidir with xi ~ 1 and radtan distortion
        dict(width=1280, height=960, fx=560.3, fy=559.6, cx=640.5, cy=481.2,
             xi=0.98, k1=-0.12, k2=0.03, p1=3e-4, p2=-2e-4),
        distortion=dict(xi=(0.8, 1.2), k1=(-0.2, 0.0), k2=(0.0, 0.05), p1=(-5e-4, 5e-4), p2=(-5e-4, 5e-4)),
        edge_deg=(45.0, 90.0), must_deg=95.0, probe_deg=160.0),
    "unified": ModelSpec(  # UCM (alpha form, TUM-VI-like); valid to ~129 degrees
        dict(width=512, height=512, fx=380.2, fy=380.0, cx=255.8, cy=256.3, alpha=0.61),
        distortion=dict(alpha=(0.5, 0.7)), edge_deg=(40.0, 90.0), must_deg=110.0, probe_deg=140.0),
    "extended_unified": ModelSpec(  # EUCM (TUM-VI-like)
        dict(width=512, height=512, fx=156.1, fy=156.0, cx=254.9, cy=256.7, alpha=0.63, beta=1.04),
        distortion=dict(alpha=(0.55, 0.7), beta=(0.9, 1.2)), edge_deg=(45.0, 95.0), must_deg=110.0,
        probe_deg=140.0),
    "double_sphere": ModelSpec(  # Double Sphere (TUM-VI-like); valid to ~122 degrees
        dict(width=512, height=512, fx=158.3, fy=158.2, cx=254.9, cy=256.9, xi=-0.2, alpha=0.6),
        distortion=dict(xi=(-0.25, 0.0), alpha=(0.55, 0.65)), edge_deg=(45.0, 95.0), must_deg=110.0,
        probe_deg=140.0),
}


def model_spec(model: Union[str, Type[CameraModel], CameraModel]) -> ModelSpec:
    """The :class:`ModelSpec` of a registered model (name, class or instance).

    The class hook ``testing_spec()`` wins; then the built-in table; otherwise a ``LookupError``
    naming the model and the hook to add.
    """
    cls = _model_cls(model)
    hook = getattr(cls, "testing_spec", None)
    if hook is not None:
        spec = hook()
        if not isinstance(spec, ModelSpec):
            raise TypeError(f"{cls.__name__}.testing_spec() must return a camgeo.testing.ModelSpec, got {spec!r}")
        return spec
    for base in cls.__mro__:  # a built-in model, or a subclass keeping its parameters
        name = getattr(base, "model", "")
        if name in BUILTIN_SPECS and getattr(base, "param_names", None) == cls.param_names \
                and _is_builtin(base):
            return BUILTIN_SPECS[name]
    raise LookupError(
        f"camera model {cls.model!r} ({cls.__module__}.{cls.__qualname__}) has no parameter strategy: give the "
        f"class a classmethod testing_spec() returning a camgeo.testing.ModelSpec (see docs/testing.md)")


def _is_builtin(cls: type) -> bool:
    try:
        return model_class(cls.model) is cls and cls.__module__.startswith("camgeo.cameras.")  # type: ignore[attr-defined]
    except ValueError:
        return False


def _model_cls(model: Union[str, Type[CameraModel], CameraModel]) -> Type[CameraModel]:
    if isinstance(model, CameraModel):
        return type(model)
    if isinstance(model, type) and issubclass(model, CameraModel):
        return model
    if isinstance(model, str):
        return model_class(model)
    raise TypeError(f"expected a camera model name, class or instance, got {model!r}")


def model_name(model: Union[str, Type[CameraModel], CameraModel]) -> str:
    """The registry name of a model (name, class or instance); an alias resolves to its model."""
    return _model_cls(model).model
