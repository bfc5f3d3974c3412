"""The camera-model registry: model name -> :class:`~camgeo.cameras.base.CameraModel` subclass.

``camgeo.cameras.base`` re-exports these names (their documented home); the registry loads
the built-in models (``cameras/_builtin.py``) on its first lookup.
"""

from __future__ import annotations

import difflib
from typing import TYPE_CHECKING, Any, Dict, Mapping, Type

import numpy as np

if TYPE_CHECKING:
    from .base import CameraModel

_MODELS: Dict[str, Type[CameraModel]] = {}


def register_model(cls: Type[CameraModel]) -> Type[CameraModel]:
    """Class decorator adding a camera model to the registry under ``cls.model``."""
    name = cls.model
    if name in _MODELS and _MODELS[name] is not cls:
        raise ValueError(f"camera model {name!r} registered twice ({_MODELS[name]} and {cls})")
    _MODELS[name] = cls
    return cls


def list_camera_models() -> list[str]:
    """Names of every registered camera model (the ``"model"`` key of ``to_dict``)."""
    _ensure_builtin_models()
    return sorted(_MODELS)


def model_class(name: str) -> Type[CameraModel]:
    """The camera class registered as ``name``; unknown names list what exists."""
    _ensure_builtin_models()
    try:
        return _MODELS[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(_MODELS), n=3)
        hint = f" Did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise ValueError(
            f"unknown camera model {name!r}.{hint} Known models: {', '.join(sorted(_MODELS))}"
        ) from None


def _ensure_builtin_models() -> None:
    from . import _builtin  # noqa: F401  (imports every built-in model module)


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
