"""The Swin Transformer backbone with the official DAC / iDisc layout (``swin_large_22k``).

The DAC Swin-L checkpoints were trained with a detection-style Swin (the one of Swin for
object detection / iDisc), which differs from timm's Swin in ways that change both the
state-dict keys and the numbers, so it is implemented here:

* patch merging sits at the *end* of a stage (``layers.i.downsample``, ``i = 0..2``) and
  each stage's output is taken *before* it, normalised by its own ``norm{i}``;
* any input size: the image is padded bottom/right to a multiple of the patch size, each
  block pads its map to a multiple of the window, patch merging pads odd sizes;
* shifted windows are always shifted by ``window // 2`` (also when a map is smaller than a
  window), with the cyclic-shift mask (-100) built on the padded map;
* LayerNorm epsilon 1e-6; ``relative_position_index`` is a persistent buffer.

Keys (under ``pixel_encoder.`` in the official checkpoints): ``patch_embed.proj.*``,
``patch_embed.norm.*``, ``layers.i.blocks.j.{norm1,attn.qkv,attn.proj,
attn.relative_position_bias_table,attn.relative_position_index,norm2,mlp.fc1,mlp.fc2}``,
``layers.i.downsample.{norm,reduction}``, ``norm0`` .. ``norm3``.
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple, cast

import torch
import torch.nn.functional as F
from torch import nn

from .base import Backbone, FeatureInfo


def _partition(x: torch.Tensor, ws: int) -> torch.Tensor:
    """(B, H, W, C) -> (B * nWh * nWw, ws * ws, C), windows row-major."""
    b, h, w, c = x.shape
    x = x.view(b, h // ws, ws, w // ws, ws, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(-1, ws * ws, c)


def _merge(windows: torch.Tensor, ws: int, b: int, h: int, w: int) -> torch.Tensor:
    """Inverse of :func:`_partition`."""
    c = windows.shape[-1]
    x = windows.view(b, h // ws, w // ws, ws, ws, c).permute(0, 1, 3, 2, 4, 5)
    return x.reshape(b, h, w, c)


def shift_mask(hp: int, wp: int, ws: int, shift: int, device: Optional[torch.device] = None) -> torch.Tensor:
    """``(nW, ws*ws, ws*ws)`` additive mask (0 / -100) of the cyclically shifted windows."""
    def bands(n: int) -> torch.Tensor:
        idx = torch.arange(n, device=device)
        return (idx >= n - ws).long() + (idx >= n - shift).long()

    label = bands(hp)[:, None] * 3 + bands(wp)[None, :]
    lw = _partition(label[None, :, :, None].float(), ws)[..., 0]  # (nW, N)
    diff = lw[:, None, :] - lw[:, :, None]
    return torch.zeros_like(diff).masked_fill(diff != 0, -100.0)


class WindowAttention(nn.Module):
    """Window multi-head self-attention with a relative position bias table."""

    relative_position_index: torch.Tensor  # a buffer

    def __init__(self, dim: int, window_size: int, num_heads: int):
        super().__init__()
        self.dim, self.window_size, self.num_heads = dim, window_size, num_heads
        self.scale = (dim // num_heads) ** -0.5
        ws = window_size
        self.relative_position_bias_table = nn.Parameter(torch.zeros((2 * ws - 1) ** 2, num_heads))
        coords = torch.stack(torch.meshgrid(torch.arange(ws), torch.arange(ws), indexing="ij")).flatten(1)
        rel = (coords[:, :, None] - coords[:, None, :]).permute(1, 2, 0) + (ws - 1)
        self.register_buffer("relative_position_index", rel[..., 0] * (2 * ws - 1) + rel[..., 1])
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        if not self.relative_position_bias_table.is_meta:
            nn.init.trunc_normal_(self.relative_position_bias_table, std=0.02)

    def forward(self, x: torch.Tensor, mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """``x`` (B*nW, N, C); ``mask`` (nW, N, N) or None."""
        bw, n, c = x.shape
        qkv = self.qkv(x).reshape(bw, n, 3, self.num_heads, c // self.num_heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0] * self.scale, qkv[1], qkv[2]
        attn = q @ k.transpose(-2, -1)
        bias = self.relative_position_bias_table[self.relative_position_index.reshape(-1)]
        attn = attn + bias.view(n, n, -1).permute(2, 0, 1)[None]
        if mask is not None:
            nw = mask.shape[0]
            attn = (attn.view(bw // nw, nw, self.num_heads, n, n) + mask[None, :, None].to(attn.dtype)).view(
                bw, self.num_heads, n, n)
        attn = attn.softmax(dim=-1)
        return self.proj((attn @ v).transpose(1, 2).reshape(bw, n, c))


class _Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class SwinBlock(nn.Module):
    """(Shifted-)window attention block: ``x + attn(norm1(x))``, ``x + mlp(norm2(x))``."""

    def __init__(self, dim: int, num_heads: int, window_size: int, shift: int, mlp_ratio: float, eps: float):
        super().__init__()
        self.window_size, self.shift = window_size, shift
        self.norm1 = nn.LayerNorm(dim, eps=eps)
        self.attn = WindowAttention(dim, window_size, num_heads)
        self.norm2 = nn.LayerNorm(dim, eps=eps)
        self.mlp = _Mlp(dim, int(dim * mlp_ratio))

    def forward(self, x: torch.Tensor, mask: Optional[torch.Tensor]) -> torch.Tensor:
        """``x`` (B, H, W, C) -> same."""
        b, h, w, c = x.shape
        ws = self.window_size
        y = self.norm1(x)
        ph, pw = (-h) % ws, (-w) % ws
        y = F.pad(y, (0, 0, 0, pw, 0, ph))
        hp, wp = h + ph, w + pw
        if self.shift:
            y = torch.roll(y, shifts=(-self.shift, -self.shift), dims=(1, 2))
        y = _merge(self.attn(_partition(y, ws), mask if self.shift else None), ws, b, hp, wp)
        if self.shift:
            y = torch.roll(y, shifts=(self.shift, self.shift), dims=(1, 2))
        x = x + y[:, :h, :w]
        return x + self.mlp(self.norm2(x))


class PatchMerging(nn.Module):
    """2x2 neighbourhood concatenation (pad odd sizes), LayerNorm, linear reduction."""

    def __init__(self, dim: int, out_dim: int, eps: float):
        super().__init__()
        self.reduction = nn.Linear(4 * dim, out_dim, bias=False)
        self.norm = nn.LayerNorm(4 * dim, eps=eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, H, W, C) -> (B, ceil(H/2), ceil(W/2), out_dim)."""
        h, w = x.shape[1:3]
        x = F.pad(x, (0, 0, 0, w % 2, 0, h % 2))
        x = torch.cat([x[:, 0::2, 0::2], x[:, 1::2, 0::2], x[:, 0::2, 1::2], x[:, 1::2, 1::2]], dim=-1)
        return self.reduction(self.norm(x))


class _Stage(nn.Module):
    def __init__(self, dim: int, out_dim: int, depth: int, num_heads: int, window_size: int, mlp_ratio: float,
                 eps: float, downsample: bool) -> None:
        super().__init__()
        self.window_size = window_size
        self.shift = window_size // 2
        self.blocks = nn.ModuleList([
            SwinBlock(dim, num_heads, window_size, 0 if i % 2 == 0 else window_size // 2, mlp_ratio, eps)
            for i in range(depth)
        ])
        self.downsample = PatchMerging(dim, out_dim, eps) if downsample else None


class _PatchEmbed(nn.Module):
    def __init__(self, patch_size: int, in_chans: int, dim: int, eps: float):
        super().__init__()
        self.patch_size = patch_size
        self.proj = nn.Conv2d(in_chans, dim, kernel_size=patch_size, stride=patch_size)
        self.norm = nn.LayerNorm(dim, eps=eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> (B, H/p, W/p, C) (channels last)."""
        p = self.patch_size
        h, w = x.shape[-2:]
        x = F.pad(x, (0, (-w) % p, 0, (-h) % p))
        return self.norm(self.proj(x).permute(0, 2, 3, 1))


class SwinCore(nn.Module):
    """The network itself (module names = official checkpoint keys without ``pixel_encoder.``)."""

    def __init__(self, embed_dims: Sequence[int], depths: Sequence[int], num_heads: Sequence[int],
                 window_size: int = 7, mlp_ratio: float = 4.0, patch_size: int = 4, in_chans: int = 3,
                 eps: float = 1e-6):
        super().__init__()
        self.embed_dims = [int(d) for d in embed_dims]
        n = len(self.embed_dims)
        if not (len(depths) == len(num_heads) == n):
            raise ValueError("embed_dims, depths and num_heads must have the same length")
        self.patch_embed = _PatchEmbed(patch_size, in_chans, self.embed_dims[0], eps)
        self.layers = nn.ModuleList([
            _Stage(self.embed_dims[i], self.embed_dims[min(i + 1, n - 1)], int(depths[i]), int(num_heads[i]),
                   window_size, mlp_ratio, eps, downsample=i < n - 1)
            for i in range(n)
        ])
        for i in range(n):
            self.add_module(f"norm{i}", nn.LayerNorm(self.embed_dims[i], eps=eps))

    def forward(self, x: torch.Tensor) -> List[torch.Tensor]:
        """Normalised stage outputs (B, C_i, H_i, W_i), finest first."""
        x = self.patch_embed(x)
        outs = []
        for i, layer in enumerate(self.layers):
            stage = cast(_Stage, layer)
            h, w = x.shape[1:3]
            ws, shift = stage.window_size, stage.shift
            mask = shift_mask(h + (-h) % ws, w + (-w) % ws, ws, shift, device=x.device)
            for blk in stage.blocks:
                x = blk(x, mask)
            outs.append(getattr(self, f"norm{i}")(x).permute(0, 3, 1, 2).contiguous())
            if stage.downsample is not None:
                x = stage.downsample(x)
        return outs


class OfficialSwin(Backbone):
    """Swin backbone with the official DAC key layout (default: Swin-L, ImageNet-22k shape).

    Args:
        embed_dim: channels of the first stage (doubling per stage; Swin-L 192).
        depths: blocks per stage (Swin-L ``(2, 2, 18, 2)``).
        num_heads: heads per stage (Swin-L ``(6, 12, 24, 48)``).
        window_size: attention window (7).
        mlp_ratio: MLP expansion (4).
        pretrained: must be falsy: the ImageNet weights are not fetched; the DAC
            checkpoints contain the whole backbone (:func:`dac_models.weights.official.load_official`).
        img_size: accepted for config compatibility (the official ``img_size`` is unused
            without absolute position embeddings); ignored.
    """

    def __init__(self, embed_dim: int = 192, depths: Sequence[int] = (2, 2, 18, 2),
                 num_heads: Sequence[int] = (6, 12, 24, 48), window_size: int = 7, mlp_ratio: float = 4.0,
                 pretrained: object = False, img_size: Optional[Tuple[int, int]] = None):
        super().__init__()
        if pretrained:
            raise ValueError("swin_large_22k (official layout) has no separate ImageNet weights here; load a DAC "
                             "checkpoint with dac_models.weights.official.load_official instead (pretrained=False)")
        dims = [int(embed_dim) * 2 ** i for i in range(len(depths))]
        self.model = SwinCore(dims, depths, num_heads, window_size, mlp_ratio)
        self.feature_info = FeatureInfo(tuple(dims), tuple(4 * 2 ** i for i in range(len(dims))))

    def forward_features(self, x: torch.Tensor) -> List[torch.Tensor]:
        """Stage outputs, finest first."""
        return self.model(x)
