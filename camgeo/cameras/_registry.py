"""The camera-model registry: model name -> :class:`~camgeo.cameras.base.CameraModel` subclass.

``camgeo.cameras.base`` re-exports these names (their documented home); the registry loads
the built-in models (``cameras/_builtin.py``) on its first lookup.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, Mapping, Type

import numpy as np

from .._lookup import Lookup

if TYPE_CHECKING:
    from .base import CameraModel


#: Short names of the built-in models, as Kalibr, Basalt and OpenCV users write them -> camgeo's names.
#: The registry accepts them wherever it takes a model name (``model_class("kb")``, ``calibrate(model="ds")``);
#: ``list_camera_models()`` and ``to_dict()`` give the registered names only.
MODEL_ALIASES: Dict[str, str] = {
    "kb": "kannala_brandt", "kb4": "kannala_brandt", "equi": "kannala_brandt", "pinhole-equi": "kannala_brandt",
    "fisheye": "kannala_brandt", "ds": "double_sphere", "eucm": "extended_unified", "ucm": "unified",
    "omni": "mei", "pinhole-radtan": "opencv", "radtan": "opencv", "fov": "field_of_view",
    "thin_prism": "thin_prism_fisheye", "f624": "fisheye624",
}


def _ensure_builtin_models() -> None:
    from . import _builtin  # noqa: F401  (imports every built-in model module)

    for alias, name in MODEL_ALIASES.items():
        _MODELS.add_alias(alias, name, source="camgeo")


_MODELS: Lookup[Type[CameraModel]] = Lookup("camera model", load=_ensure_builtin_models)


def register_model(cls: Type[CameraModel]) -> Type[CameraModel]:
    """Class decorator adding a camera model to the registry under ``cls.model`` (a second class
    under a taken name is a ``ValueError`` naming both)."""
    return _MODELS.add(cls.model, cls, source=f"{cls.__module__}.{cls.__qualname__}")


def list_camera_models() -> list[str]:
    """Names of every registered camera model (the ``"model"`` key of ``to_dict``)."""
    return _MODELS.names()


def model_class(name: str) -> Type[CameraModel]:
    """The camera class registered as ``name`` (or a short name of :data:`MODEL_ALIASES`, e.g. ``"kb"``);
    unknown names list what exists."""
    return _MODELS.get(name)


def camera_from_dict(d: Mapping[str, Any]) -> CameraModel:
    """Inverse of :meth:`CameraModel.to_dict`.

    ``d`` is ``{"model": name, "width": W, "height": H, "params": {...}}``.
    """
    if not isinstance(d, Mapping):
        raise TypeError(f"camera dict must be a mapping, got {type(d).__name__}")
    missing = [k for k in ("model", "width", "height", "params") if k not in d]
    if missing:
        raise ValueError(f"camera dict is missing key(s) {missing}; got keys {sorted(d)}")
    cls = model_class(str(d["model"]))
    params = d["params"]
    if not isinstance(params, Mapping):
        raise TypeError(f"camera dict 'params' must be a mapping, got {type(params).__name__}")
    # a batched camera's to_dict() holds lists (one value per camera)
    kw = {k: np.asarray(v, dtype=np.float64) if isinstance(v, list) else v for k, v in params.items()}
    return cls(width=d["width"], height=d["height"], **kw)
