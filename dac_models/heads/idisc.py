"""The iDisc internal-discretization head and its DAC ERP variant.

``IDiscHead`` = FPN ``pixel_decoder`` + ``afp`` (adaptive feature partitioning: learned
queries, the internal discretized representations (IDRs), refined by cross-attention to
the pixels) + ``isd`` (internal scale discretization: pixels cross-attend to the IDRs and
project to log-depth).  One AFP/ISD pair per decoder resolution (the coarsest is skipped);
``exp`` of each log-depth map is resized to the finest one and averaged.

``erp=True`` (DAC): the positional encoding is a sine encoding of each pixel's absolute
longitude/latitude; it is appended to queries/keys/values after their projections and
never added to the image features; IDRs carry a positional part too; AFP attention ignores
pixels outside the valid mask.  ``erp=False`` (planar iDisc, perspective baseline): an
image-coordinate sine encoding is added to the features and the AFP softmax competes over
the IDRs (slot attention).

State-dict keys follow the official code: ``pixel_decoder.layer_1.*``, ``afp.mu_1``,
``afp.cross_attn_1_d1.*``, ``afp.mlp_cross_1_d1.*``, ``isd.head_1.cross_attn_1.*``,
``isd.head_1.mlp_1.*``, ``isd.head_1.proj_output.*``.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .fpn import FPNDecoder
from .layers import PEAttention, erp_sine_pe, mlp, planar_sine_pe

LOG_DEPTH_CLAMP = 30.0  # |log depth| bound keeping exp() finite in float32/bfloat16


def _flat(x: torch.Tensor) -> torch.Tensor:
    return x.flatten(2).transpose(1, 2)  # (B, C, h, w) -> (B, h*w, C)


class AFP(nn.Module):
    """Adaptive feature partitioning: ``num_latents`` learned IDRs per resolution.

    Args:
        num_resolutions: decoder resolutions used.
        depth: cross-attention iterations (weights shared across iterations, as upstream).
        pixel_dim: decoder channels.
        latent_dim: IDR feature channels.
        num_latents: IDRs per resolution.
        num_heads: attention heads.
        expansion: MLP expansion.
        activation: MLP activation.
        pe_dim: positional channels kept apart from the features (ERP); 0 = planar.
        sink_competition: slot-attention softmax over IDRs (planar iDisc).
    """

    def __init__(
        self,
        num_resolutions: int,
        depth: int = 2,
        pixel_dim: int = 256,
        latent_dim: int = 128,
        num_latents: int = 32,
        num_heads: int = 1,
        expansion: int = 4,
        activation: str = "gelu",
        pe_dim: int = 64,
        sink_competition: bool = False,
    ):
        super().__init__()
        self.num_resolutions = num_resolutions
        self.iters = depth
        self.latent_dim = latent_dim
        self.pe_dim = pe_dim
        for i in range(num_resolutions):
            setattr(self, f"mu_{i + 1}", nn.Parameter(torch.randn(1, num_latents, latent_dim + pe_dim)))
            setattr(
                self,
                f"cross_attn_{i + 1}_d1",
                PEAttention(latent_dim, latent_dim, pixel_dim, latent_dim, num_heads, sink_competition),
            )
            setattr(self, f"mlp_cross_{i + 1}_d1", mlp(latent_dim, expansion, activation))

    def forward(
        self,
        feature_maps: Sequence[torch.Tensor],
        pes: Optional[Sequence[Optional[torch.Tensor]]] = None,
        masks: Optional[Sequence[Optional[torch.Tensor]]] = None,
    ) -> List[torch.Tensor]:
        """IDRs ``(B, num_latents, latent_dim + pe_dim)`` per resolution.

        Args:
            feature_maps: decoder maps ``(B, C, h, w)``, coarse -> fine.
            pes: matching positional maps ``(B, pe_dim, h, w)`` kept apart (ERP), or None.
            masks: matching ``(B, 1, h, w)`` validity masks, or None.
        """
        idrs = []
        for i in range(self.num_resolutions):
            fmap = feature_maps[i]
            b = fmap.shape[0]
            src = _flat(fmap)
            pe_i = pes[i] if pes is not None else None
            mask_i = masks[i] if masks is not None else None
            src_pe = _flat(pe_i) if pe_i is not None else None
            key_mask = _flat(mask_i)[..., 0] > 0.5 if mask_i is not None else None
            idr = getattr(self, f"mu_{i + 1}").expand(b, -1, -1).to(src.dtype)
            attn = getattr(self, f"cross_attn_{i + 1}_d1")
            ffn = getattr(self, f"mlp_cross_{i + 1}_d1")
            for _ in range(self.iters):
                feat, pe = idr[..., : self.latent_dim], idr[..., self.latent_dim :]
                upd, upd_pe = attn(feat, src, pe if self.pe_dim else None, src_pe, key_mask)
                feat = feat + upd
                if self.pe_dim:
                    pe = pe + upd_pe
                feat = feat + ffn(feat)
                idr = torch.cat([feat, pe], dim=-1) if self.pe_dim else feat
            idrs.append(idr)
        return idrs


class ISDHead(nn.Module):
    """Internal scale discretization at one resolution: pixels attend to the IDRs."""

    def __init__(
        self,
        depth: int,
        pixel_dim: int,
        query_dim: int,
        num_heads: int,
        output_dim: int,
        expansion: int,
        activation: str,
        pe_dim: int,
    ):
        super().__init__()
        self.depth = depth
        self.pe_dim = pe_dim
        self.query_dim = query_dim
        for i in range(depth):
            setattr(self, f"cross_attn_{i + 1}", PEAttention(pixel_dim, pixel_dim, query_dim, pixel_dim, num_heads))
            setattr(self, f"mlp_{i + 1}", mlp(pixel_dim, expansion, activation))
        self.proj_output = nn.Sequential(
            nn.LayerNorm(pixel_dim), nn.Linear(pixel_dim, pixel_dim), nn.LayerNorm(pixel_dim), nn.Linear(pixel_dim, output_dim)
        )

    def forward(self, fmap: torch.Tensor, idrs: torch.Tensor, pe: Optional[torch.Tensor]) -> torch.Tensor:
        """``(B, output_dim, h, w)`` log-depth from ``fmap`` (B, C, h, w) and IDRs."""
        b, c, h, w = fmap.shape
        x = _flat(fmap)
        pix_pe = _flat(pe) if pe is not None and self.pe_dim else None
        q_feat = idrs[..., : self.query_dim]
        q_pe = idrs[..., self.query_dim :] if self.pe_dim else None
        for i in range(self.depth):
            upd, _ = getattr(self, f"cross_attn_{i + 1}")(x, q_feat, pix_pe, q_pe)
            x = x + upd
            x = x + getattr(self, f"mlp_{i + 1}")(x)
        out = self.proj_output(x)
        return out.transpose(1, 2).reshape(b, -1, h, w)


class ISD(nn.Module):
    """One :class:`ISDHead` per resolution (``head_1`` coarsest)."""

    def __init__(self, num_resolutions: int, **kw: Any) -> None:
        super().__init__()
        self.num_resolutions = num_resolutions
        for i in range(num_resolutions):
            setattr(self, f"head_{i + 1}", ISDHead(**kw))

    def forward(self, xs: Sequence[torch.Tensor], idrs: Sequence[torch.Tensor],
                pes: Optional[Sequence[torch.Tensor]]) -> List[torch.Tensor]:
        """Log-depth maps per resolution, coarse -> fine."""
        return [getattr(self, f"head_{i + 1}")(xs[i], idrs[i], None if pes is None else pes[i])
                for i in range(self.num_resolutions)]


class IDiscHead(nn.Module):
    """FPN + AFP + ISD depth head (the DAC network head).

    Args:
        in_channels: backbone channels, finest first.
        in_strides: backbone strides, finest first.
        erp: DAC ERP variant (spherical PE kept apart, masked AFP) or planar iDisc.
        hidden_dim: FPN / pixel channels (official 256).
        latent_dim: IDR channels (official 128).
        num_latents: IDRs per resolution (official 32).
        num_heads: attention heads (official 1).
        expansion: MLP expansion (official 4).
        activation: MLP activation (official ``"gelu"``).
        afp_depth: AFP iterations (official 2).
        isd_depth: ISD layers (official 2).
        num_resolutions: decoder resolutions used, the finest ones (official 3 of 4;
            default: all but the coarsest, at most 3).
        pe_feats: sine frequencies per angle for the ERP encoding (official 32 -> 64 channels).
        output_dim: 1 (log-depth).
        pixel_decoder: ``"fpn"`` (official ``attn_dec: false``) or ``"defattn"`` (the
            multi-scale deformable-attention decoder, official ``attn_dec: true``; its raw
            transformer outputs feed the AFP and its FPN outputs the ISD).
        decoder_depth: deformable encoder layers (``"defattn"``; official ``pixel_decoder.depths``).
        decoder_heads: deformable-attention heads (official ``pixel_decoder.heads``).
        decoder_points: sampling points per head and level (official ``anchor_points``).
        decoder_ffn_dim: FFN width of the deformable encoder (default ``hidden_dim * expansion``).
    """

    def __init__(
        self,
        in_channels: Sequence[int],
        in_strides: Sequence[int],
        *,
        erp: bool = True,
        hidden_dim: int = 256,
        latent_dim: int = 128,
        num_latents: int = 32,
        num_heads: int = 1,
        expansion: int = 4,
        activation: str = "gelu",
        afp_depth: int = 2,
        isd_depth: int = 2,
        num_resolutions: Optional[int] = None,
        pe_feats: int = 32,
        output_dim: int = 1,
        pixel_decoder: str = "fpn",
        decoder_depth: int = 6,
        decoder_heads: int = 4,
        decoder_points: int = 8,
        decoder_ffn_dim: Optional[int] = None,
    ):
        super().__init__()
        in_channels = [int(c) for c in in_channels]
        if len(in_channels) != len(in_strides):
            raise ValueError("in_channels and in_strides must have equal length")
        if num_resolutions is None:
            num_resolutions = max(1, min(3, len(in_channels) - 1))
        if not 1 <= num_resolutions <= len(in_channels):
            raise ValueError(f"num_resolutions must be in [1, {len(in_channels)}], got {num_resolutions}")
        if output_dim != 1:
            raise ValueError("only output_dim=1 (log-depth) is supported")
        self.erp = bool(erp)
        self.hidden_dim = hidden_dim
        self.pe_feats = pe_feats
        self.num_resolutions = num_resolutions
        self.skip = len(in_channels) - num_resolutions
        pe_dim = 2 * pe_feats if self.erp else 0
        self.pixel_decoder: nn.Module
        if pixel_decoder == "fpn":
            self.pixel_decoder = FPNDecoder(in_channels, hidden_dim, hidden_dim)
        elif pixel_decoder == "defattn":
            from .defattn import DeformAttnPixelDecoder

            self.pixel_decoder = DeformAttnPixelDecoder(
                in_channels, hidden_dim, hidden_dim, depth=decoder_depth, num_heads=decoder_heads,
                num_points=decoder_points, ffn_dim=decoder_ffn_dim or hidden_dim * expansion, activation=activation,
            )
        else:
            raise ValueError(f"pixel_decoder must be 'fpn' or 'defattn', got {pixel_decoder!r}")
        self.afp = AFP(
            num_resolutions, afp_depth, hidden_dim, latent_dim, num_latents, num_heads, expansion, activation,
            pe_dim=pe_dim, sink_competition=not self.erp,
        )
        self.isd = ISD(
            num_resolutions, depth=isd_depth, pixel_dim=hidden_dim, query_dim=latent_dim, num_heads=num_heads,
            output_dim=output_dim, expansion=expansion, activation=activation, pe_dim=pe_dim,
        )
        self.uses_lonlat = self.erp

    def forward(
        self,
        features: Sequence[torch.Tensor],
        *,
        lonlat: Optional[torch.Tensor] = None,
        mask: Optional[torch.Tensor] = None,
    ) -> Dict[str, object]:
        """Run the head.

        Args:
            features: backbone maps, finest first.
            lonlat: ``(B, 2, H, W)`` longitude/latitude of every input pixel (ERP variant;
                required there).
            mask: ``(B, 1, H, W)`` validity of every input pixel, or None.

        Returns:
            dict with ``depth`` ``(B, 1, h, w)`` (mean over scales of ``exp(log_depth)`` at
            the finest used resolution, positive), ``log_depths`` (per scale, coarse ->
            fine) and ``queries`` (IDRs per scale).
        """
        feats = list(features)[::-1]  # coarse -> fine
        dec_out = self.pixel_decoder(feats)
        if isinstance(dec_out, tuple):  # (fpn outputs -> ISD, raw outputs -> AFP), as the official decoders
            dec, dec_afp = dec_out[0][self.skip :], dec_out[1][self.skip :]
        else:
            dec = dec_afp = dec_out[self.skip :]
        pes: List[Optional[torch.Tensor]]
        if self.erp:
            if lonlat is None:
                raise ValueError("the ERP head needs lonlat (B, 2, H, W) or lat/long ranges")
            pes = [
                erp_sine_pe(F.interpolate(lonlat.float(), size=d.shape[-2:], mode="bilinear", align_corners=True),
                            self.pe_feats).to(d.dtype)
                for d in dec
            ]
            xs_afp, xs_isd = dec_afp, dec
        else:
            pes = [planar_sine_pe(d.shape[0], d.shape[-2], d.shape[-1], self.hidden_dim // 2, device=d.device).to(d.dtype)
                   for d in dec]
            xs_afp = [d + p for d, p in zip(dec_afp, pes)]
            xs_isd = [d + p for d, p in zip(dec, pes)]
        masks = None
        if mask is not None:
            masks = [F.interpolate(mask.float(), size=d.shape[-2:], mode="nearest") for d in dec]
        idrs = self.afp(xs_afp, pes if self.erp else None, masks)
        logs = self.isd(xs_isd, idrs, pes if self.erp else None)
        logs = [lg.clamp(-LOG_DEPTH_CLAMP, LOG_DEPTH_CLAMP) for lg in logs]
        size = logs[-1].shape[-2:]
        ups = [F.interpolate(torch.exp(lg), size=size, mode="bilinear", align_corners=True) for lg in logs]
        depth = torch.stack(ups, dim=0).mean(dim=0)
        return {"depth": depth, "log_depths": logs, "queries": idrs}
