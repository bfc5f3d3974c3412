"""Building blocks of the iDisc / DAC heads: sine positional encodings, the attention
layer that keeps positional encodings apart from image features, conv-norm-act and MLPs.

Module attribute names follow the official DAC code (``norm``, ``norm_context``, ``to_q``,
``to_kv``, ``to_out``; ``Sequential`` MLPs) so that its state dicts map onto ours by key.
"""

from __future__ import annotations

import math
from typing import Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn

MASK_FILL = -1e9  # logit given to masked keys (as in the official code); exp underflows to exactly 0


def _activation(name: str) -> nn.Module:
    table = {"relu": nn.ReLU, "gelu": nn.GELU, "silu": nn.SiLU}
    if name not in table:
        raise ValueError(f"activation must be one of {sorted(table)}, got {name!r}")
    return table[name]()


def mlp(dim: int, expansion: int, activation: str) -> nn.Sequential:
    """``LayerNorm -> Linear(dim, e*dim) -> act -> Linear(e*dim, dim)`` (keys ``0``, ``1``, ``3``)."""
    return nn.Sequential(
        nn.LayerNorm(dim), nn.Linear(dim, expansion * dim), _activation(activation), nn.Linear(expansion * dim, dim)
    )


def _sine(embed: torch.Tensor, num_feats: int, temperature: float) -> torch.Tensor:
    """(B, h, w) positions -> (B, h, w, num_feats): sin/cos pairs at geometric frequencies."""
    i = torch.arange(num_feats, dtype=torch.float32, device=embed.device)
    dim_t = temperature ** (2 * torch.div(i, 2, rounding_mode="floor") / num_feats)
    pos = embed.float()[..., None] / dim_t
    return torch.stack((pos[..., 0::2].sin(), pos[..., 1::2].cos()), dim=-1).flatten(-2)


def planar_sine_pe(
    batch: int, height: int, width: int, num_feats: int, *, device: Optional[torch.device] = None, temperature: float = 10000.0
) -> torch.Tensor:
    """Image-coordinate sine encoding (DETR style, normalised to ``2*pi``), ``(B, 2*num_feats, h, w)``.

    Rows come first (``num_feats`` channels), then columns; row ``i`` sits at
    ``2*pi*(i+1)/height``.
    """
    eps = 1e-6
    y = torch.arange(1, height + 1, dtype=torch.float32, device=device) / (height + eps) * (2 * math.pi)
    x = torch.arange(1, width + 1, dtype=torch.float32, device=device) / (width + eps) * (2 * math.pi)
    yy = y[:, None].expand(height, width)[None].expand(batch, height, width)
    xx = x[None, :].expand(height, width)[None].expand(batch, height, width)
    pe = torch.cat((_sine(yy, num_feats, temperature), _sine(xx, num_feats, temperature)), dim=-1)
    return pe.permute(0, 3, 1, 2)


def erp_sine_pe(lonlat: torch.Tensor, num_feats: int, temperature: float = 10000.0) -> torch.Tensor:
    """Sine encoding of absolute latitude and longitude (radians, not normalised).

    Args:
        lonlat: ``(B, 2, h, w)``; channel 0 longitude, channel 1 latitude (positive down).
        num_feats: channels per angle.
        temperature: frequency base.

    Returns:
        ``(B, 2*num_feats, h, w)``: latitude channels first, then longitude (official order).
    """
    lat, lon = lonlat[:, 1], lonlat[:, 0]
    pe = torch.cat((_sine(lat, num_feats, temperature), _sine(lon, num_feats, temperature)), dim=-1)
    return pe.permute(0, 3, 1, 2)


class ConvNormAct(nn.Conv2d):
    """``Conv2d`` followed by an optional norm and ReLU (keys ``weight``, ``norm.*``)."""

    def __init__(self, cin: int, cout: int, kernel_size: int, *, norm: bool = True, relu: bool = False):
        super().__init__(cin, cout, kernel_size, padding=kernel_size // 2, bias=not norm)
        self.norm = nn.BatchNorm2d(cout) if norm else None
        self.relu = relu
        nn.init.kaiming_uniform_(self.weight, a=1)
        if self.bias is not None:
            nn.init.zeros_(self.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Convolution, norm, activation."""
        x = super().forward(x)
        if self.norm is not None:
            x = self.norm(x)
        return F.relu(x) if self.relu else x


class PEAttention(nn.Module):
    """Cross-attention whose positional encodings join q/k/v *after* the projections.

    The image-feature part of each token is layer-normalised and projected; its positional
    part (``sink_pe`` / ``source_pe``, may be ``None``) is appended unchanged to the query,
    key and value, so it shapes the attention weights but never enters the feature
    projections.  The attention-weighted positional part of the values is returned
    separately.  With ``sink_competition`` the softmax runs over the sinks (queries) and is
    renormalised over the sources (slot-attention style, planar iDisc AFP).

    Args:
        sink_dim: feature channels of the sink (query) tokens.
        hidden_dim: projection width (``hidden_dim % num_heads == 0``).
        source_dim: feature channels of the source (key/value) tokens.
        output_dim: output feature channels.
        num_heads: attention heads (the official models use 1).
        sink_competition: softmax over sinks instead of sources.
        eps: LayerNorm epsilon and competition epsilon.
    """

    def __init__(
        self,
        sink_dim: int,
        hidden_dim: int,
        source_dim: Optional[int] = None,
        output_dim: Optional[int] = None,
        num_heads: int = 1,
        sink_competition: bool = False,
        eps: float = 1e-6,
    ):
        super().__init__()
        if hidden_dim % num_heads:
            raise ValueError(f"hidden_dim {hidden_dim} must be divisible by num_heads {num_heads}")
        source_dim = sink_dim if source_dim is None else source_dim
        self.num_heads = num_heads
        self.hidden_dim = hidden_dim
        self.scale = (hidden_dim // num_heads) ** -0.5
        self.eps = eps
        self.sink_competition = sink_competition
        self.norm = nn.LayerNorm(sink_dim, eps=eps)
        self.norm_context = nn.LayerNorm(source_dim, eps=eps)
        self.to_q = nn.Linear(sink_dim, hidden_dim)
        self.to_kv = nn.Linear(source_dim, 2 * hidden_dim)
        self.to_out = nn.Linear(hidden_dim, sink_dim if output_dim is None else output_dim)
        self.force_concat = False  # True: always use the general (concatenating) path

    def _normalise(self, sim: torch.Tensor, keep: Optional[torch.Tensor]) -> torch.Tensor:
        """Attention weights from logits ``(..., Nq, Nk)``; ``keep`` broadcasts to them."""
        if self.sink_competition:
            attn = sim.softmax(dim=-2) + self.eps
            if keep is not None:
                attn = attn * keep
            return attn / attn.sum(dim=-1, keepdim=True).clamp_min(self.eps * self.eps)
        if keep is not None:
            sim = sim.masked_fill(~keep, MASK_FILL)
        return sim.softmax(dim=-1)

    def _heads(self, t: torch.Tensor) -> torch.Tensor:
        b, n, d = t.shape
        if d % self.num_heads:
            raise ValueError(f"token width {d} (features + positional encoding) not divisible by num_heads")
        return t.reshape(b, n, self.num_heads, d // self.num_heads).transpose(1, 2)

    def forward(
        self,
        sink: torch.Tensor,
        source: torch.Tensor,
        sink_pe: Optional[torch.Tensor] = None,
        source_pe: Optional[torch.Tensor] = None,
        key_mask: Optional[torch.Tensor] = None,
    ) -> Tuple[torch.Tensor, Optional[torch.Tensor]]:
        """Attend from ``sink`` (B, Nq, Cq) to ``source`` (B, Nk, Ck).

        Args:
            sink: query tokens.
            source: key/value tokens.
            sink_pe: ``(B, Nq, P)`` positional part of the queries, or ``None``.
            source_pe: ``(B, Nk, P)`` positional part of keys/values, or ``None``.
            key_mask: ``(B, Nk)`` bool, True where a source token may be attended to.

        Returns:
            ``(features (B, Nq, output_dim), positional part (B, Nq, P) or None)``.
        """
        q = self.to_q(self.norm(sink))
        k, v = self.to_kv(self.norm_context(source)).chunk(2, dim=-1)
        keep = None if key_mask is None else key_mask[:, None, :].to(torch.bool)
        if self.num_heads == 1 and not self.force_concat:
            # one head: (q|pq).(k|pk) = q.k + pq.pk -- same result without concatenations
            sim = torch.matmul(q, k.transpose(-1, -2))
            if sink_pe is not None and source_pe is not None:
                sim = sim + torch.matmul(sink_pe.to(q.dtype), source_pe.to(q.dtype).transpose(-1, -2))
            elif sink_pe is not None or source_pe is not None:
                raise ValueError("sink_pe and source_pe must be given together")
            attn = self._normalise(sim * self.scale, keep)
            feat = self.to_out(torch.matmul(attn, v))
            pe = torch.matmul(attn, source_pe.to(attn.dtype)) if source_pe is not None else None
            return feat, pe
        if sink_pe is not None:
            q = torch.cat([q, sink_pe.to(q.dtype)], dim=-1)
        if source_pe is not None:
            k = torch.cat([k, source_pe.to(k.dtype)], dim=-1)
            v = torch.cat([v, source_pe.to(v.dtype)], dim=-1)
        qh, kh, vh = self._heads(q), self._heads(k), self._heads(v)
        sim = torch.matmul(qh, kh.transpose(-1, -2)) * self.scale  # (B, h, Nq, Nk)
        attn = self._normalise(sim, None if keep is None else keep[:, None])
        out = torch.matmul(attn, vh)  # (B, h, Nq, d)
        b, _, nq, _ = out.shape
        out = out.transpose(1, 2).reshape(b, nq, -1)
        feat = self.to_out(out[..., : self.hidden_dim])
        pe = out[..., self.hidden_dim :] if source_pe is not None else None
        return feat, pe
