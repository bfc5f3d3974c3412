"""``DACModel``: backbone + depth head, predicting Euclidean range in metres.

Input: an ImageNet-normalised ``(B, 3, H, W)`` ERP patch (any size), its geometry -- the
per-pixel longitude/latitude ``lonlat`` ``(B, 2, H, W)`` (e.g. from
``camgeo.Equirectangular.patch(erp_height, H, W, lat, lon).lonlat_grid()``) or the official
``lat_range``/``long_range`` ``(B, 2)`` pairs (first/last row and column) -- and an optional
validity mask ``(B, 1, H, W)``.  Without geometry, a patch centred on the equator at the
config's canonical ``erp_height`` is assumed.

Masking guarantee: pixels with ``mask == 0`` are replaced by 0 (the normalised mean colour)
before the backbone, so *no* output depends on image values there (exactly); in addition
the AFP attention of the ERP head never attends to masked tokens.  Where the mask lies
still matters (convolutions see the filled pixels near its border).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from .backbones.base import backbone_feature_info
from .config import DACConfig


def lonlat_from_ranges(lat_range: torch.Tensor, long_range: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """``(B, 2, H, W)`` lon/lat grid, linear between the given first/last values (official inputs).

    Args:
        lat_range: ``(B, 2)`` latitude of the first and last row (radians, positive down).
        long_range: ``(B, 2)`` longitude of the first and last column.
        height: rows.
        width: columns.
    """
    lat_range = torch.as_tensor(lat_range, dtype=torch.float32)
    long_range = torch.as_tensor(long_range, dtype=torch.float32, device=lat_range.device)
    if lat_range.ndim != 2 or lat_range.shape[-1] != 2 or long_range.shape != lat_range.shape:
        raise ValueError(f"lat_range and long_range must be (B, 2), got {tuple(lat_range.shape)}, "
                         f"{tuple(long_range.shape)}")
    t_h = torch.linspace(0, 1, height, device=lat_range.device)
    t_w = torch.linspace(0, 1, width, device=lat_range.device)
    lat = lat_range[:, :1] + (lat_range[:, 1:] - lat_range[:, :1]) * t_h  # (B, H)
    lon = long_range[:, :1] + (long_range[:, 1:] - long_range[:, :1]) * t_w  # (B, W)
    b = lat.shape[0]
    return torch.stack([lon[:, None, :].expand(b, height, width), lat[:, :, None].expand(b, height, width)], dim=1)


def centred_lonlat(batch: int, height: int, width: int, erp_height: int,
                   device: Optional[torch.device] = None) -> torch.Tensor:
    """Lon/lat grid of a ``height x width`` patch centred at (0, 0) of a full ERP of ``erp_height``."""
    f = erp_height / math.pi
    lon = (torch.arange(width, dtype=torch.float32, device=device) - (width - 1) / 2) / f
    lat = (torch.arange(height, dtype=torch.float32, device=device) - (height - 1) / 2) / f
    grid = torch.stack([lon[None, :].expand(height, width), lat[:, None].expand(height, width)], dim=0)
    return grid[None].expand(batch, 2, height, width)


class DACModel(nn.Module):
    """Depth Any Camera network: ``pixel_encoder`` (backbone) + ``head``.

    Args:
        config: the model's :class:`~dac_models.config.DACConfig`.
        pixel_encoder: a prebuilt backbone (default: built from ``config``).
        head: a prebuilt head (default: built from ``config``).
    """

    def __init__(self, config: DACConfig, pixel_encoder: Optional[nn.Module] = None, head: Optional[nn.Module] = None):
        super().__init__()
        from .registry import get_registry

        if not isinstance(config, DACConfig):
            raise TypeError(f"config must be a DACConfig, got {type(config).__name__}")
        self.config = config
        if pixel_encoder is None:
            pixel_encoder = create_backbone_from(config.backbone, **config.backbone_kwargs)
        info = backbone_feature_info(pixel_encoder)
        if head is None:
            factory = get_registry().get("head", config.head).obj
            head = factory(list(info.channels), list(info.strides), **config.head_kwargs)
        self.pixel_encoder = pixel_encoder
        self.head = head
        self.feature_info = info

    def forward(
        self,
        image: torch.Tensor,
        lonlat: Optional[torch.Tensor] = None,
        *,
        lat_range: Optional[torch.Tensor] = None,
        long_range: Optional[torch.Tensor] = None,
        mask: Optional[torch.Tensor] = None,
        output_size: Optional[Tuple[int, int]] = None,
    ) -> Dict[str, Any]:
        """Predict range.

        Args:
            image: ``(B, 3, H, W)`` normalised RGB.
            lonlat: ``(B, 2, H, W)`` longitude (channel 0) and latitude (channel 1) of every pixel.
            lat_range: ``(B, 2)`` official alternative to ``lonlat`` (with ``long_range``).
            long_range: ``(B, 2)``.
            mask: ``(B, 1, H, W)`` validity (bool or {0, 1}); invalid pixels are ignored.
            output_size: ``(h, w)`` of the returned depth (default ``(H, W)``).

        Returns:
            dict: ``depth`` ``(B, 1, h, w)`` range in metres at canonical scale (positive),
            ``depth_lowres`` (head resolution), ``log_depths`` and ``queries`` (per scale).
        """
        image, lonlat, mask = self._check_inputs(image, lonlat, lat_range, long_range, mask)
        if mask is not None:
            image = image * mask.to(image.dtype)
        return self._run(image, lonlat, mask, output_size)

    def _check_inputs(self, image: Any, lonlat: Any, lat_range: Any, long_range: Any, mask: Any) -> Any:
        """Validate the forward inputs; returns ``(image, lonlat, mask)`` with defaults filled in.

        ``lat_range``/``long_range`` become per-pixel ``lonlat``; an ERP head without
        geometry gets a patch centred at (0, 0) of the canonical ERP; ``mask`` becomes bool.
        """
        if not isinstance(image, torch.Tensor) or image.ndim != 4:
            raise ValueError(f"image must be a (B, C, H, W) tensor, got {getattr(image, 'shape', type(image))}")
        b, _, h, w = image.shape
        if lonlat is not None and (lat_range is not None or long_range is not None):
            raise ValueError("pass either lonlat or lat_range/long_range, not both")
        if (lat_range is None) != (long_range is None):
            raise ValueError("lat_range and long_range must be given together")
        if lat_range is not None:
            lonlat = lonlat_from_ranges(lat_range.to(image.device), long_range.to(image.device), h, w)
        if lonlat is not None and tuple(lonlat.shape) != (b, 2, h, w):
            raise ValueError(f"lonlat must be (B, 2, H, W) = {(b, 2, h, w)}, got {tuple(lonlat.shape)}")
        if lonlat is None and getattr(self.head, "uses_lonlat", False):
            lonlat = centred_lonlat(b, h, w, self.config.erp_height, device=image.device)
        if mask is not None:
            if mask.ndim != 4 or mask.shape[0] != b or mask.shape[1] != 1 or tuple(mask.shape[-2:]) != (h, w):
                raise ValueError(f"mask must be (B, 1, H, W) = {(b, 1, h, w)}, got {tuple(mask.shape)}")
            mask = mask.to(device=image.device, dtype=torch.bool)
        return image, lonlat, mask

    def _run(self, image: torch.Tensor, lonlat: torch.Tensor, head_mask: Optional[torch.Tensor],
             output_size: Optional[Tuple[int, int]]) -> Any:
        """Backbone + head; the depth is resized to ``output_size`` (default: the input's)."""
        feats = self.pixel_encoder(image)
        out = dict(self.head(feats, lonlat=lonlat, mask=head_mask))
        low = out["depth"]
        size = tuple(output_size) if output_size is not None else tuple(image.shape[-2:])
        out["depth_lowres"] = low
        out["depth"] = F.interpolate(low, size=size, mode="bilinear", align_corners=True)
        return out


def create_backbone_from(name: str, **kwargs: Any) -> nn.Module:
    """Build a backbone by registered name or ``"timm:<name>"``."""
    if isinstance(name, str) and name.startswith("timm:"):
        from .backbones.timm_backbone import TimmBackbone

        return TimmBackbone(name[len("timm:"):], **kwargs)
    from .registry import get_registry

    return get_registry().get("backbone", name).obj(**kwargs)


_OFFICIAL_PREFIXES = (("pixel_decoder.", "head.pixel_decoder."), ("afp.", "head.afp."), ("isd.", "head.isd."),
                      ("pixel_encoder.", "pixel_encoder.model."))


def official_to_ours_key(key: str) -> str:
    """Map an official iDisc/IDiscERP state-dict key onto this model's key.

    ``module.`` (DDP) is stripped; head keys gain ``head.``; backbone keys gain
    ``pixel_encoder.model.`` (exact for timm ResNets, whose module names equal the
    official torchvision-style ones; other backbone families need their own mapping).
    """
    if key.startswith("module."):
        key = key[len("module."):]
    for old, new in _OFFICIAL_PREFIXES:
        if key.startswith(old):
            return new + key[len(old):]
    return key


def ours_to_official_key(key: str) -> str:
    """Inverse of :func:`official_to_ours_key` (without the ``module.`` prefix)."""
    for old, new in _OFFICIAL_PREFIXES:
        if key.startswith(new):
            return old + key[len(new):]
    return key
