"""Backbones: ``forward(x) -> list`` of feature maps (finest first) with ``feature_info``.

:class:`TimmBackbone` wraps any timm model (``"timm:<name>"``); :class:`TinyCNN` is a
small CNN for tests.  timm is imported only when a timm backbone is built.
"""

from typing import Any

from .base import Backbone, FeatureInfo, backbone_feature_info, feature_size
from .base import check_backbone as check_backbone  # deprecated name of backbone_feature_info
from .tiny import TinyCNN

__all__ = ["Backbone", "FeatureInfo", "TinyCNN", "TimmBackbone", "backbone_feature_info", "feature_size",
           "WeightsNotFoundError", "resolve_pretrained_file"]


def __getattr__(name: str) -> Any:
    if name in ("TimmBackbone", "WeightsNotFoundError", "resolve_pretrained_file"):
        from . import timm_backbone

        return getattr(timm_backbone, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
