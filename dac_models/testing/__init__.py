"""The contract of a backbone or head plugin, as checks a plugin's own tests call.

``check_backbone(backbone)`` and ``check_head(head, in_channels, in_strides)`` run every property
the DAC model relies on (feature maps that match ``feature_info`` at any input size, bf16
autocast, state-dict round trip, determinism and batch independence in eval mode, gradients to
every parameter, ONNX export) and raise one ``AssertionError`` naming the backbone or head, the
property and the broken promise.  ``only=`` runs chosen properties, ``skip={"onnx": "why"}``
leaves one out with a stated reason; the returned :class:`CheckReport` lists what ran.

``import dac_models.testing`` is cheap: torch is imported when a check runs.
"""

from __future__ import annotations

from camgeo._lookup import exports_by_module, lazy_exports

_EXPORTS = exports_by_module({
    "backbone": ("check_backbone", "BACKBONE_PROPERTIES"),
    "head": ("check_head", "HEAD_PROPERTIES"),
    "_core": ("CheckReport", "DEFAULT_SIZES"),
})

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
