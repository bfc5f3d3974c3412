"""dac_models -- the Depth Any Camera depth framework: a pluggy registry of backbones,
heads and named model configs, the DAC network and its losses.

``import dac_models`` is cheap: torch, timm and the plugins are loaded on first use
(``list_*``/``create_*`` or a class attribute access).
"""

from __future__ import annotations

from camgeo._lookup import lazy_exports

__version__ = "0.1.0"

_LAZY = {
    "DACConfig": "config",
    "DACModel": "model",
    "Registry": "registry",
    "RegistryError": "registry",
    "UnknownNameError": "registry",
    "PluginLoadWarning": "registry",
    "get_registry": "registry",
    "reset_registry": "registry",
    "hookimpl": "hookspecs",
    "FeatureInfo": "backbones.base",
    "Backbone": "backbones.base",
    "TinyCNN": "backbones.tiny",
    "TimmBackbone": "backbones.timm_backbone",
    "WeightsNotFoundError": "backbones.timm_backbone",
    "IDiscHead": "heads.idisc",
    "AFP": "heads.idisc",
    "ISD": "heads.idisc",
    "FPNDecoder": "heads.fpn",
    "SILogLoss": "losses",
    "build_loss": "losses",
    "DepthAnyCamera": "infer",
    "DepthPrediction": "infer",
    "export_onnx": "export.onnx_export",
    "OnnxPredictor": "export.runtime",
    "DACTransform": "data.transforms",
    "PerspectiveTransform": "data.transforms",
    "Trainer": "train",
    "load_official": "weights.official",
    "OfficialCheckpointError": "weights.official",
    "load": "weights.loading",
    "LoadInfo": "weights.loading",
    "ModelNotFoundError": "weights.loading",
    "list_pretrained": "weights.pretrained",
    "get_pretrained_cfg": "weights.pretrained",
    "PretrainedCfg": "weights.pretrained",
    **{name: "factory" for name in ("list_backbones", "list_heads", "list_models", "create_backbone", "create_head",
                                    "create_model", "get_model_config")},
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
