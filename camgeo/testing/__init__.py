"""``camgeo.testing``: the camera contract as a public API, for camera models and plugins.

* :func:`check_camera_model` -- the whole contract every built-in model meets, run by hypothesis
  over realistic cameras of a model (or over one camera); each property also on its own
  (:func:`check_property`, ``check_round_trip_rays``, ... see :data:`PROPERTIES`).
* strategies -- :func:`cameras` (every registered model, plugins included), :func:`pixels`,
  :func:`rays`, :func:`points`, :func:`rotations`, :func:`erp_views`.
* :class:`ModelSpec` -- how realistic cameras of a model look; a plugin's model class provides one
  through the classmethod hook ``testing_spec()``.
* ``camgeo.testing.pytest_plugin`` -- fixtures (``camgeo_model``) and a hypothesis profile.

Needs hypothesis (the ``[testing]`` extra); ``import camgeo`` never imports it.  See ``docs/testing.md``.
"""

from __future__ import annotations

try:
    import hypothesis  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised in a subprocess by tests/test_camgeo_testing.py
    raise ImportError(
        "camgeo.testing needs hypothesis: pip install 'camgeo-dac[testing]' (or this package alone: "
        "pip install hypothesis)") from exc

from ._checks import (
    PROPERTIES,
    Property,
    check_bad_arrays,
    check_batch_shapes,
    check_camera_model,
    check_contains,
    check_copies,
    check_cropped,
    check_dict_round_trip,
    check_domain,
    check_dtypes,
    check_float32,
    check_fov,
    check_gradients,
    check_numpy_torch,
    check_property,
    check_round_trip_pixels,
    check_round_trip_rays,
    check_scaled,
    check_sentinels,
    check_unit_rays,
    check_validation,
)
from ._spec import BUILTIN_SPECS, ModelSpec, model_spec
from .strategies import cameras, directions, erp_views, model_cameras, pixels, points, rays, rotations

__all__ = [
    "BUILTIN_SPECS", "ModelSpec", "PROPERTIES", "Property", "cameras", "check_bad_arrays", "check_batch_shapes",
    "check_camera_model", "check_contains", "check_copies", "check_cropped", "check_dict_round_trip",
    "check_domain", "check_dtypes", "check_float32", "check_fov", "check_gradients", "check_numpy_torch",
    "check_property", "check_round_trip_pixels", "check_round_trip_rays", "check_scaled", "check_sentinels",
    "check_unit_rays", "check_validation", "directions", "erp_views", "model_cameras", "model_spec", "pixels",
    "points", "rays", "rotations",
]
