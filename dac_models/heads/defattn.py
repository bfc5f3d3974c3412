"""Multi-scale deformable-attention pixel decoder (the DAC Swin-L outdoor decoder).

Structure (module names follow the official ``MSDeformAttnPixelDecoder`` so that its
state-dict keys map one to one):

1. ``input_adapter_i``: 1x1 conv (with bias) + ``GroupNorm(1, hidden)`` per level
   (``i = 1`` is the coarsest level).
2. ``transformer``: ``depth`` pre-norm encoder layers of multi-scale deformable
   self-attention over all levels jointly (``transformer.encoder.layer_k``), a learned
   ``transformer.level_embed`` added to a planar sine positional encoding; the queries are
   ``norm1(x) + pos``, the values the un-normalised ``x``; then a GELU FFN on ``norm2(x)``.
   Reference points are the pixel centres ``((j + 0.5) / W, (i + 0.5) / H)``.
3. ``out_conv_i``: 1x1 conv + BN + activation of each level of the transformer output
   (the "raw" outputs).
4. FPN: ``lateral_fpn_conv_i`` (1x1 conv + BN + act of the backbone map) + the raw output
   + the nearest-upsampled previous FPN output, then ``fpn_conv_i`` (3x3 conv + BN + act).

``forward`` returns ``(fpn_outputs, raw_outputs)``, both coarse -> fine.  In iDisc the raw
outputs feed the AFP (IDR extraction) and the FPN outputs feed the ISD.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.msdeform_attn import MSDeformAttn
from .layers import planar_sine_pe

_ACT: Dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"relu": F.relu, "gelu": F.gelu, "silu": F.silu}


def _act(name: str) -> Callable[[torch.Tensor], torch.Tensor]:
    if name not in _ACT:
        raise ValueError(f"activation must be one of {sorted(_ACT)}, got {name!r}")
    return _ACT[name]


class _ConvBNAct(nn.Conv2d):
    """Bias-free conv, ``norm`` (BatchNorm) and an activation function (keys ``weight``, ``norm.*``)."""

    def __init__(self, cin: int, cout: int, kernel_size: int, activation: str):
        super().__init__(cin, cout, kernel_size, padding=kernel_size // 2, bias=False)
        self.norm = nn.BatchNorm2d(cout)
        self.act_name = activation
        self._act = _act(activation)
        if not self.weight.is_meta:
            nn.init.kaiming_uniform_(self.weight, a=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Conv, norm, activation."""
        return self._act(self.norm(super().forward(x)))


class DeformEncoderLayer(nn.Module):
    """Pre-norm encoder layer: deformable self-attention + FFN (official key names)."""

    def __init__(self, d_model: int, d_ffn: int, activation: str, n_levels: int, n_heads: int, n_points: int):
        super().__init__()
        self.self_attn = MSDeformAttn(d_model, n_levels, n_heads, n_points)
        self.norm1 = nn.LayerNorm(d_model)
        self.linear1 = nn.Linear(d_model, d_ffn)
        self.linear2 = nn.Linear(d_ffn, d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self._act = _act(activation)

    def forward(self, src: torch.Tensor, pos: torch.Tensor, reference_points: torch.Tensor,
                spatial_shapes: torch.Tensor) -> torch.Tensor:
        """One layer over the flattened levels ``src`` (N, S, C)."""
        q = self.norm1(src) + pos
        src = src + self.self_attn(q, reference_points, src, spatial_shapes)
        return src + self.linear2(self._act(self.linear1(self.norm2(src))))


class _Encoder(nn.Module):
    def __init__(self, num_layers: int, **layer_kw: Any) -> None:
        super().__init__()
        self.num_layers = num_layers
        for i in range(num_layers):
            setattr(self, f"layer_{i + 1}", DeformEncoderLayer(**layer_kw))

    def forward(self, src: torch.Tensor, pos: torch.Tensor, reference_points: torch.Tensor,
                spatial_shapes: torch.Tensor) -> torch.Tensor:
        for i in range(self.num_layers):
            src = getattr(self, f"layer_{i + 1}")(src, pos, reference_points, spatial_shapes)
        return src


class _EncoderOnly(nn.Module):
    def __init__(self, d_model: int, n_heads: int, depth: int, d_ffn: int, activation: str, n_levels: int,
                 n_points: int):
        super().__init__()
        self.encoder = _Encoder(depth, d_model=d_model, d_ffn=d_ffn, activation=activation, n_levels=n_levels,
                                n_heads=n_heads, n_points=n_points)
        self.level_embed = nn.Parameter(torch.empty(n_levels, d_model))
        if not self.level_embed.is_meta:
            for p in self.parameters():
                if p.dim() > 1:
                    nn.init.xavier_uniform_(p)
            for m in self.modules():
                if isinstance(m, MSDeformAttn):
                    m.reset_parameters()
            nn.init.normal_(self.level_embed)


def reference_points(shapes: Sequence[Tuple[int, int]], batch: int, device: Optional[torch.device] = None,
                     dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """``(B, S, L, 2)`` pixel-centre reference points ``(x, y)`` in ``[0, 1]`` (same for every level)."""
    refs = []
    for h, w in shapes:
        ys = (torch.arange(h, dtype=dtype, device=device) + 0.5) / h
        xs = (torch.arange(w, dtype=dtype, device=device) + 0.5) / w
        refs.append(torch.stack([xs[None, :].expand(h, w), ys[:, None].expand(h, w)], dim=-1).reshape(-1, 2))
    ref = torch.cat(refs, 0)
    return ref[None, :, None, :].expand(batch, -1, len(shapes), 2)


class DeformAttnPixelDecoder(nn.Module):
    """MSDeformAttn pixel decoder + FPN (see the module docstring).

    Args:
        in_channels: backbone channels, finest first.
        hidden_dim: transformer channels.
        output_dim: output channels of every level.
        depth: encoder layers (DAC Swin-L outdoor: 6).
        num_heads: deformable-attention heads (DAC: 4).
        num_points: sampling points per head and level (DAC Swin-L outdoor: 8).
        ffn_dim: FFN hidden width (DAC: ``hidden_dim * expansion`` = 1024).
        activation: FFN and conv activation (DAC: ``"gelu"``).
    """

    def __init__(
        self,
        in_channels: Sequence[int],
        hidden_dim: int = 256,
        output_dim: int = 256,
        depth: int = 6,
        num_heads: int = 4,
        num_points: int = 8,
        ffn_dim: int = 1024,
        activation: str = "gelu",
    ):
        super().__init__()
        self.in_features = [int(c) for c in in_channels][::-1]  # coarse -> fine
        self.hidden_dim = hidden_dim
        self.num_levels = len(self.in_features)
        _act(activation)
        for i, cin in enumerate(self.in_features):
            conv = nn.Conv2d(cin, hidden_dim, kernel_size=1)
            if not conv.weight.is_meta:
                nn.init.xavier_uniform_(conv.weight, gain=1)
                if conv.bias is not None:  # always (bias=True); narrows the Optional
                    nn.init.zeros_(conv.bias)
            setattr(self, f"input_adapter_{i + 1}", nn.Sequential(conv, nn.GroupNorm(1, hidden_dim)))
        self.transformer = _EncoderOnly(hidden_dim, num_heads, depth, ffn_dim, activation, self.num_levels,
                                        num_points)
        for i, cin in enumerate(self.in_features):
            setattr(self, f"lateral_fpn_conv_{i + 1}", _ConvBNAct(cin, output_dim, 1, activation))
            setattr(self, f"fpn_conv_{i + 1}", _ConvBNAct(output_dim, output_dim, 3, activation))
            setattr(self, f"out_conv_{i + 1}", _ConvBNAct(hidden_dim, output_dim, 1, activation))

    def forward(self, features: Sequence[torch.Tensor]) -> Tuple[List[torch.Tensor], List[torch.Tensor]]:
        """``features`` coarse -> fine; returns ``(fpn_outputs, raw_outputs)``, coarse -> fine."""
        feats = list(features)
        if [f.shape[1] for f in feats] != self.in_features:
            raise ValueError(f"expected channels {self.in_features} (coarse -> fine), got {[f.shape[1] for f in feats]}")
        b = feats[0].shape[0]
        srcs, poss, shapes = [], [], []
        level_embed = self.transformer.level_embed
        for i, x in enumerate(feats):
            h, w = x.shape[-2:]
            shapes.append((int(h), int(w)))
            srcs.append(getattr(self, f"input_adapter_{i + 1}")(x).flatten(2).transpose(1, 2))
            pe = planar_sine_pe(b, h, w, self.hidden_dim // 2, device=x.device).to(x.dtype)
            poss.append(pe.flatten(2).transpose(1, 2) + level_embed[i].view(1, 1, -1))
        src = torch.cat(srcs, 1)
        pos = torch.cat(poss, 1)
        ref = reference_points(shapes, b, device=src.device, dtype=src.dtype)
        mem = self.transformer.encoder(src, pos, ref, shapes)
        raws = []
        for i, part in enumerate(mem.split([h * w for h, w in shapes], dim=1)):
            h, w = shapes[i]
            y = part.transpose(1, 2).reshape(b, -1, h, w)
            raws.append(getattr(self, f"out_conv_{i + 1}")(y))
        fpns: List[torch.Tensor] = []
        for i, x in enumerate(feats):
            lat = getattr(self, f"lateral_fpn_conv_{i + 1}")(x)
            if i == 0:
                y = lat + F.interpolate(raws[0], size=lat.shape[-2:], mode="nearest")
            else:
                y = lat + raws[i] + F.interpolate(fpns[-1], size=lat.shape[-2:], mode="nearest")
            fpns.append(getattr(self, f"fpn_conv_{i + 1}")(y))
        return fpns, raws
