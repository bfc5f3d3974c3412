"""The backbone contract shared by every backbone."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import List, Sequence, Tuple

import torch
from torch import nn


@dataclass(frozen=True)
class FeatureInfo:
    """Channels and strides of a backbone's feature maps, finest first.

    Attributes:
        channels: channel count of each feature map.
        strides: input-pixels per feature pixel of each map (4, 8, 16, 32 for CNNs).
    """

    channels: Tuple[int, ...]
    strides: Tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.channels) != len(self.strides) or not self.channels:
            raise ValueError(f"channels {self.channels} and strides {self.strides} must be non-empty and equal length")
        if any(int(c) <= 0 for c in self.channels) or any(int(s) <= 0 for s in self.strides):
            raise ValueError("channels and strides must be positive")

    def __len__(self) -> int:
        return len(self.channels)

    def to_dict(self) -> dict:
        """JSON-friendly form."""
        return {"channels": list(self.channels), "strides": list(self.strides)}


def feature_size(size: int, stride: int) -> int:
    """Size of a feature map of ``stride`` for an input of ``size`` pixels (ceil division)."""
    return -(-int(size) // int(stride))


class Backbone(nn.Module):
    """Base class: ``forward(x) -> list`` of ``(B, C_i, ceil(H/s_i), ceil(W/s_i))`` maps.

    Subclasses set :attr:`feature_info` and implement :meth:`forward_features`.
    ``x`` is a ``(B, 3, H, W)`` float tensor (ImageNet-normalised RGB) of any size.
    """

    feature_info: FeatureInfo

    def forward_features(self, x: torch.Tensor) -> List[torch.Tensor]:  # pragma: no cover - abstract
        raise NotImplementedError

    def forward(self, x: torch.Tensor) -> List[torch.Tensor]:
        """Feature maps, finest first, cropped to ``ceil(H/stride) x ceil(W/stride)``."""
        if not isinstance(x, torch.Tensor) or x.ndim != 4:
            raise ValueError(f"x must be a (B, C, H, W) tensor, got {getattr(x, 'shape', type(x))}")
        feats = self.forward_features(x)
        h, w = x.shape[-2:]
        out = []
        for f, s in zip(feats, self.feature_info.strides):
            out.append(f[..., : feature_size(h, s), : feature_size(w, s)])
        return out


def backbone_feature_info(module: nn.Module) -> FeatureInfo:
    """Validate that ``module`` has a usable ``feature_info`` and return it as :class:`FeatureInfo`.

    (The full contract of a backbone plugin -- feature maps at any size, autocast, export, ... -- is
    checked by :func:`dac_models.testing.check_backbone`.)
    """
    info = getattr(module, "feature_info", None)
    if isinstance(info, FeatureInfo):
        return info
    ch = getattr(info, "channels", None)
    st = getattr(info, "strides", None) or getattr(info, "reduction", None)
    if callable(ch):
        ch = ch()
    if callable(st):
        st = st()
    if ch is None or st is None:
        raise TypeError(
            f"backbone {type(module).__name__} has no feature_info with channels and strides"
        )
    return FeatureInfo(tuple(int(c) for c in ch), tuple(int(s) for s in st))


def check_backbone(module: nn.Module) -> FeatureInfo:
    """Deprecated name of :func:`backbone_feature_info` (it clashed with :func:`dac_models.testing.check_backbone`)."""
    warnings.warn("dac_models.backbones.check_backbone is now backbone_feature_info (it only reads feature_info); "
                  "a backbone plugin's contract is checked by dac_models.testing.check_backbone",
                  DeprecationWarning, stacklevel=2)
    return backbone_feature_info(module)


def _as_tuple(seq: Sequence[int]) -> Tuple[int, ...]:
    return tuple(int(v) for v in seq)
