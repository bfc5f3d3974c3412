"""The built-in plugin: registers the stock backbones, heads and model configs through the
same ``dac_models_register`` hook that third-party plugins implement."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Dict, Sequence, Tuple

from .hookspecs import hookimpl

if TYPE_CHECKING:  # pragma: no cover
    from .registry import Registry

TINY_HEAD: Dict[str, Any] = dict(hidden_dim=32, latent_dim=16, num_latents=8, pe_feats=8, expansion=2)
OFFICIAL_HEAD: Dict[str, Any] = dict(
    hidden_dim=256, latent_dim=128, num_latents=32, num_heads=1, expansion=4, activation="gelu",
    afp_depth=2, isd_depth=2, num_resolutions=3, pe_feats=32,
)
INDOOR_CAMERAS = ("pinhole:hm3d", "pinhole:taskonomy", "pinhole:hypersim")
OUTDOOR_CAMERAS = ("pinhole:ddad", "pinhole:lyft")


def _timm(model_name: str, **defaults: Any) -> Callable[..., Any]:
    def factory(**kw: Any) -> Any:
        from .backbones.timm_backbone import TimmBackbone

        name = kw.pop("model_name", model_name)
        return TimmBackbone(name, **{**defaults, **kw})

    factory.__name__ = f"timm_{model_name}"
    factory.__doc__ = f"timm ``{model_name}`` as a backbone (see :class:`TimmBackbone`)."
    return factory


def _tiny_cnn(**kw: Any) -> Any:
    from .backbones.tiny import TinyCNN

    return TinyCNN(**kw)


def _official_swin(**kw: Any) -> Any:
    from .backbones.official_swin import OfficialSwin

    return OfficialSwin(**kw)


def _pretrained(name: str) -> Callable[[], Any]:
    def config() -> Any:
        from .weights.official_config import pretrained_config

        return pretrained_config(name)

    return config


def releases() -> Dict[str, Any]:
    """The four networks the DAC authors released (HF ``yuliangguo/depth-any-camera``): the one table of them."""
    from .weights.pretrained import OFFICIAL_LICENCE, PretrainedCfg

    def rel(name: str, official_model: str, encoder: str, attn_dec: bool, outdoor: bool, desc: str) -> Any:
        stem = name.replace(".", "_")
        return PretrainedCfg(name, f"{stem}.pt", f"{stem}.json", official_model, encoder, attn_dec,
                             (450, 600) if outdoor else (500, 700), (0.01, 200.0) if outdoor else (0.01, 80.0),
                             OUTDOOR_CAMERAS if outdoor else INDOOR_CAMERAS, desc, licence=OFFICIAL_LICENCE)

    table = (
        rel("dac_resnet101.indoor", "IDiscERP", "resnet101", False, False,
            "DAC indoor, ResNet-101 + FPN + IDiscERP head (spherical PE, masked AFP)"),
        rel("dac_swinl.indoor", "IDiscERP", "swin_large_22k", False, False,
            "DAC indoor, Swin-L (official layout) + FPN + IDiscERP head"),
        rel("dac_resnet101.outdoor", "IDisc", "resnet101", False, True,
            "DAC outdoor, ResNet-101 + FPN + planar iDisc head"),
        rel("dac_swinl.outdoor", "IDisc", "swin_large_22k", True, True,
            "DAC outdoor, Swin-L + multi-scale deformable-attention decoder + planar iDisc head"),
    )
    return {p.name: p for p in table}


#: deprecated model names -> the one name each model has now
ALIASES = {"dac_resnet101_outdoor": "dac_resnet101.outdoor"}


def _idisc(erp: bool) -> Callable[..., Any]:
    def factory(in_channels: Sequence[int], in_strides: Sequence[int], **kw: Any) -> Any:
        from .heads.idisc import IDiscHead

        return IDiscHead(in_channels, in_strides, erp=erp, **kw)

    factory.__name__ = "idisc_erp" if erp else "idisc"
    return factory


TINY_SWIN = dict(embed_dim=16, depths=(1, 1, 1, 1), num_heads=(1, 1, 1, 1))
TINY_VIT = dict(embed_dim=32, depth=4, num_heads=2)
BACKBONES: Dict[str, Tuple[Callable[..., Any], str, Dict[str, Any]]] = {
    # name: (factory, description, tiny_kwargs)
    "tiny_cnn": (_tiny_cnn, "4-stage toy CNN (16-48 channels), CPU tests", {}),
    "resnet50": (_timm("resnet50"), "timm ResNet-50", {"model_name": "test_resnet"}),
    "resnet101": (_timm("resnet101"), "timm ResNet-101 (DAC R101 backbone)", {"model_name": "test_resnet"}),
    "convnext_tiny": (_timm("convnext_tiny"), "timm ConvNeXt-T",
                      {"dims": (8, 16, 24, 32), "depths": (1, 1, 1, 1)}),
    "efficientnet_b5": (_timm("efficientnet_b5"), "timm EfficientNet-B5", {"model_name": "test_efficientnet"}),
    "swin_tiny_patch4_window7_224": (_timm("swin_tiny_patch4_window7_224"), "timm Swin-T", TINY_SWIN),
    "swin_base_patch4_window7_224": (_timm("swin_base_patch4_window7_224"), "timm Swin-B", TINY_SWIN),
    "swin_large_patch4_window7_224": (_timm("swin_large_patch4_window7_224"), "timm Swin-L (DAC Swin-L backbone)",
                                      TINY_SWIN),
    "swin_large_22k": (_official_swin, "Swin-L with the official DAC/iDisc layout (dac_swinl.* checkpoints)",
                       TINY_SWIN),
    "vit_small_patch14_dinov2": (_timm("vit_small_patch14_dinov2"), "timm DINOv2 ViT-S/14", TINY_VIT),
    "vit_base_patch14_dinov2": (_timm("vit_base_patch14_dinov2"), "timm DINOv2 ViT-B/14", TINY_VIT),
}


def model_configs() -> Dict[str, Any]:
    """The built-in named configs (name -> DACConfig)."""
    from .config import DACConfig

    common: Dict[str, Any] = dict(erp_height=1400, patch_size=(500, 700), depth_range=(0.01, 80.0), depth_semantics="range")
    return {
        "dac_tiny": DACConfig(
            name="dac_tiny", backbone="tiny_cnn", head="idisc_erp", head_kwargs=dict(TINY_HEAD),
            erp_height=140, patch_size=(50, 70), depth_range=(0.01, 80.0),
            description="tiny CNN + DAC ERP head with tiny widths (tests, CPU experiments)",
        ),
        "dac_small": DACConfig(
            name="dac_small", backbone="tiny_cnn", backbone_kwargs={"widths": (32, 64, 96, 128)},
            head="idisc_erp", head_kwargs=dict(hidden_dim=64, latent_dim=32, num_latents=16, pe_feats=16,
                                               expansion=2),
            erp_height=280, patch_size=(100, 140), depth_range=(0.01, 80.0),
            description="small CNN + DAC ERP head (the shipped default model; CPU-trainable)",
        ),
        "dac_resnet101": DACConfig(
            name="dac_resnet101", backbone="resnet101", head="idisc_erp", head_kwargs=dict(OFFICIAL_HEAD),
            training_cameras=INDOOR_CAMERAS, **common,
            description="DAC indoor: ResNet-101 + IDiscERP head (official dac_resnet101_indoor structure)",
        ),
        "dac_swinl": DACConfig(
            name="dac_swinl", backbone="swin_large_patch4_window7_224",
            backbone_kwargs={"img_size": (512, 704)}, head="idisc_erp", head_kwargs=dict(OFFICIAL_HEAD),
            training_cameras=INDOOR_CAMERAS, **common,
            description="DAC indoor: Swin-L + IDiscERP head (official dac_swinl_indoor structure)",
        ),
        "idisc_resnet101": DACConfig(
            name="idisc_resnet101", backbone="resnet101", head="idisc", head_kwargs=dict(OFFICIAL_HEAD),
            **common, training_cameras=INDOOR_CAMERAS,
            description="perspective baseline: ResNet-101 + planar iDisc head (image-coordinate PE)",
        ),
    }


@hookimpl
def dac_models_register(registry: Registry) -> None:
    """Register the built-ins."""
    for name, (factory, desc, tiny) in BACKBONES.items():
        registry.register_backbone(name, factory, description=desc, tiny_kwargs=tiny)
    registry.register_head("idisc_erp", _idisc(True), description="DAC iDisc head: spherical PE, masked AFP",
                           tiny_kwargs=TINY_HEAD)
    registry.register_head("idisc", _idisc(False), description="planar iDisc head (image-coordinate PE)",
                           tiny_kwargs=TINY_HEAD)
    for name, cfg in model_configs().items():
        registry.register_model(name, cfg, description=cfg.description)
    for name, info in releases().items():
        registry.register_model(name, _pretrained(name), description=f"{info.description} (weights: "
                                f"{info.filename}, HF {info.hf_hub_id})", pretrained=info)
    for alias, name in ALIASES.items():
        registry.register_model_alias(alias, name)
