"""The model factory: ``list_*``, ``create_*`` and ``get_model_config`` over the plugin registry
(re-exported by :mod:`dac_models`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, List, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from .config import DACConfig
    from .model import DACModel

__all__ = ["list_backbones", "list_heads", "list_models", "create_backbone", "create_head", "create_model",
           "get_model_config"]


def _reg() -> Any:
    from .registry import get_registry

    return get_registry()


def list_backbones() -> List[str]:
    """Registered backbone names (any timm model also works as ``"timm:<name>"``)."""
    return _reg().names("backbone")


def list_heads() -> List[str]:
    """Registered head names."""
    return _reg().names("head")


def list_models() -> List[str]:
    """Registered model-config names."""
    return _reg().names("model")


def create_backbone(name: str, **kwargs: Any) -> Any:
    """Build a backbone.

    Args:
        name: a registered name (``list_backbones()``) or ``"timm:<timm model name>"``.
        **kwargs: factory arguments, e.g. ``pretrained=True`` (local cache only) or
            ``pretrained="weights.safetensors"``.

    Returns:
        ``nn.Module`` with ``forward(x) -> list`` of feature maps and ``feature_info``.
    """
    from .model import create_backbone_from

    _reg()
    return create_backbone_from(name, **kwargs)


def create_head(name: str, in_channels: Sequence[int], in_strides: Sequence[int], **kwargs: Any) -> Any:
    """Build a head for backbone features with ``in_channels``/``in_strides`` (finest first)."""
    return _reg().get("head", name).obj(list(in_channels), list(in_strides), **kwargs)


def get_model_config(name: str) -> DACConfig:
    """The :class:`DACConfig` registered as ``name``."""
    from .config import DACConfig

    obj = _reg().get("model", name).obj
    if callable(obj) and not isinstance(obj, DACConfig):
        obj = obj()
    if isinstance(obj, dict):
        obj = DACConfig.from_dict(obj)
    if not isinstance(obj, DACConfig):
        raise TypeError(f"model {name!r} is registered with a {type(obj).__name__}, not a DACConfig")
    return obj


def create_model(name_or_config: Any, **overrides: Any) -> DACModel:
    """Build a :class:`DACModel`.

    Args:
        name_or_config: registered model name (``list_models()``), a :class:`DACConfig`,
            a dict of its fields, or a JSON file path.
        **overrides: config fields to change (``backbone``, ``head``, ``erp_height``, ...);
            ``backbone_kwargs``/``head_kwargs`` are merged into the config's (a changed
            ``backbone``/``head`` starts from empty kwargs); ``pretrained`` is passed to the
            backbone.

    Returns:
        The model (in training mode, like any ``nn.Module``).
    """
    from .config import DACConfig
    from .model import DACModel

    if isinstance(name_or_config, DACConfig):
        cfg = name_or_config
    elif isinstance(name_or_config, dict):
        cfg = DACConfig.from_dict(name_or_config)
    elif isinstance(name_or_config, str):
        if name_or_config in _reg().names("model") or not name_or_config.endswith(".json"):
            cfg = get_model_config(name_or_config)
        else:
            cfg = DACConfig.from_json(name_or_config)
    else:
        raise TypeError(f"name_or_config must be a name, DACConfig or dict, got {type(name_or_config).__name__}")
    if "pretrained" in overrides:
        overrides["backbone_kwargs"] = {**overrides.get("backbone_kwargs", {}), "pretrained": overrides.pop("pretrained")}
    import dataclasses

    for part in ("backbone", "head"):
        # a different backbone/head starts from its own defaults unless kwargs are given
        if overrides.get(part, getattr(cfg, part)) != getattr(cfg, part):
            reset: Dict[str, Any] = {f"{part}_kwargs": {}}
            cfg = dataclasses.replace(cfg, **reset)
    if overrides:
        cfg = cfg.replace(**overrides)
    return DACModel(cfg)
