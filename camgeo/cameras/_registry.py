"""The camera-model registry: model name -> :class:`~camgeo.cameras.base.CameraModel` subclass.

``camgeo.cameras.base`` re-exports these names (their documented home); the registry loads
the built-in models (``cameras/_builtin.py``) and then the models of installed plugins (the
entry-point group :data:`ENTRY_POINT_GROUP`, see ``docs/testing.md``) on its first lookup --
never at ``import camgeo``.  A plugin whose entry point fails to load is skipped with a
:class:`CameraPluginWarning` naming its distribution; a plugin model under a name that is
already taken is a ``ValueError`` naming both sources, raised by every registry query.
"""

from __future__ import annotations

import os
import warnings
from typing import TYPE_CHECKING, Any, Dict, Iterable, List, Mapping, Type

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


#: The entry-point group through which an installed package registers camera models: each entry
#: point names a :class:`~camgeo.cameras.base.CameraModel` subclass (or a list of them), e.g. in the
#: plugin's ``pyproject.toml``: ``[project.entry-points."camgeo.camera_models"]``
#: ``equisolid = "my_package.camera:Equisolid"`` (the entry point's name is the model's ``model``).
ENTRY_POINT_GROUP = "camgeo.camera_models"
#: Set to 1 / true / yes / on to load no camera-model plugins.
DISABLE_ENV = "CAMGEO_DISABLE_PLUGINS"


class CameraPluginWarning(UserWarning):
    """A camera-model plugin's entry point could not be loaded (the message names its distribution)."""


#: ``{entry point label: error}`` of the plugins that failed to load (filled on the first query).
FAILED_PLUGINS: Dict[str, str] = {}


def _entry_points() -> Iterable[Any]:
    from importlib.metadata import entry_points

    return entry_points(group=ENTRY_POINT_GROUP)


def _plugin_classes(obj: Any) -> List[Type[CameraModel]]:
    """The camera classes an entry point names: one class or a list / tuple of them."""
    items = list(obj) if isinstance(obj, (list, tuple)) else [obj]
    for item in items:  # (CameraModel by its place: importing cameras.base here would be an import cycle)
        is_camera = isinstance(item, type) and any(
            c.__name__ == "CameraModel" and c.__module__ == "camgeo.cameras.base" for c in item.__mro__)
        if not (is_camera and isinstance(getattr(item, "model", None), str) and item.model):
            raise TypeError(f"expected a CameraModel subclass with a registry name (model = ...), got {item!r}")
    return items


def load_plugins(lookup: Lookup[Type[CameraModel]], eps: Iterable[Any]) -> None:
    """Register the camera models of the entry points ``eps`` in ``lookup``.

    An entry point that fails to load (or names no camera class) is skipped with a
    :class:`CameraPluginWarning` naming the distribution; a name clash raises ``ValueError``.
    """
    for ep in eps:
        dist = getattr(getattr(ep, "dist", None), "name", None) or "<unknown distribution>"
        label = f"{ep.name} = {ep.value} (distribution {dist!r}, entry-point group {ENTRY_POINT_GROUP!r})"
        try:
            classes = _plugin_classes(ep.load())
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not break camgeo
            FAILED_PLUGINS[label] = f"{type(exc).__name__}: {exc}"
            warnings.warn(f"camgeo: could not load the camera-model plugin {label}: {type(exc).__name__}: {exc}",
                          CameraPluginWarning, stacklevel=3)
            continue
        for cls in classes:
            lookup.add(cls.model, cls, source=f"plugin {dist!r} ({cls.__module__}.{cls.__qualname__}, "
                                              f"entry point {ep.name!r})")


def _ensure_builtin_models() -> None:
    from . import _builtin  # noqa: F401  (imports every built-in model module)

    for alias, name in MODEL_ALIASES.items():
        _MODELS.add_alias(alias, name, source="camgeo")
    if os.environ.get(DISABLE_ENV, "").strip().lower() not in ("1", "true", "yes", "on"):
        load_plugins(_MODELS, _entry_points())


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
