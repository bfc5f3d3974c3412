"""Depth losses, all masked: SILog (the official DAC/iDisc formula), L1, L2, log-L1, berHu.

Every loss takes ``pred`` and ``target`` of shape ``(B, 1, H, W)`` (or broadcast-equal),
an optional boolean ``mask`` of the target's shape, and ignores pixels where the mask is
False or the target is not finite/positive (for the log losses).  With no valid pixel a
loss returns a zero that still carries a gradient.  ``pred`` may have another spatial
size than ``target``; it is then resized bilinearly (``align_corners=True``, as upstream).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, Tuple

import torch
import torch.nn.functional as F
from torch import nn


def _prepare(pred: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor], log: bool) -> Tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    if not isinstance(pred, torch.Tensor) or not isinstance(target, torch.Tensor):
        raise TypeError("pred and target must be tensors")
    if pred.ndim == 4 and target.ndim == 4 and pred.shape[-2:] != target.shape[-2:]:
        pred = F.interpolate(pred, size=target.shape[-2:], mode="bilinear", align_corners=True)
    if pred.shape != target.shape:
        raise ValueError(f"pred {tuple(pred.shape)} and target {tuple(target.shape)} shapes differ")
    valid = torch.isfinite(target)
    if log:
        valid = valid & (target > 0)
    if mask is not None:
        if mask.shape != target.shape:
            raise ValueError(f"mask {tuple(mask.shape)} must have the target's shape {tuple(target.shape)}")
        valid = valid & mask.to(torch.bool)
    return pred, target, valid


def _empty(pred: torch.Tensor) -> torch.Tensor:
    return pred.sum() * 0.0


class SILogLoss(nn.Module):
    """Scale-invariant log loss, exactly as in the official DAC / iDisc code.

    With ``g = log(pred + eps) - log(target + eps)`` over the valid pixels of the whole
    batch (pooled),

        ``L = weight * sqrt(Var(g) + mean_weight * mean(g)^2 + eps)``

    where ``Var`` is the unbiased (N-1) sample variance (``torch.var``), ``mean_weight =
    0.15``, ``weight = 10`` and ``eps = 1e-6``.  Up to the N/(N-1) factor this is Eigen's
    ``sqrt(mean(g^2) - lambda * mean(g)^2)`` with ``lambda = 1 - 0.15 = 0.85`` (the BTS
    "variance focus").  ``reduction="per_image"`` averages the per-image losses instead.

    Args:
        weight: output scale (10 upstream).
        mean_weight: coefficient of ``mean(g)^2`` (0.15 upstream; 1 - lambda).
        eps: added inside the logs and the square root.
        reduction: ``"batch"`` (upstream, pixels pooled) or ``"per_image"``.
    """

    def __init__(self, weight: float = 10.0, mean_weight: float = 0.15, eps: float = 1e-6, reduction: str = "batch"):
        super().__init__()
        if reduction not in ("batch", "per_image"):
            raise ValueError(f"reduction must be 'batch' or 'per_image', got {reduction!r}")
        if not 0.0 <= mean_weight <= 1.0:
            raise ValueError(f"mean_weight must lie in [0, 1], got {mean_weight}")
        self.weight, self.mean_weight, self.eps, self.reduction = float(weight), float(mean_weight), float(eps), reduction

    def _one(self, g: torch.Tensor) -> torch.Tensor:
        if g.numel() < 2:
            return _empty(g)
        return torch.sqrt(torch.var(g) + self.mean_weight * g.mean() ** 2 + self.eps)

    def forward(self, pred: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Loss value (scalar)."""
        pred, target, valid = _prepare(pred, target, mask, log=True)
        g_all = torch.log(pred.clamp_min(0) + self.eps) - torch.log(target.clamp_min(0) + self.eps)
        if self.reduction == "batch":
            g = g_all[valid]
            return self.weight * self._one(g) if g.numel() >= 2 else _empty(pred)
        losses = [self._one(g_all[i][valid[i]]) for i in range(pred.shape[0]) if int(valid[i].sum()) >= 2]
        if not losses:
            return _empty(pred)
        return self.weight * torch.stack(losses).mean()


class _Masked(nn.Module):
    log = False

    def __init__(self, weight: float = 1.0, eps: float = 1e-6):
        super().__init__()
        self.weight, self.eps = float(weight), float(eps)

    def elementwise(self, diff: torch.Tensor) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def forward(self, pred: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Mean over the valid pixels of the element-wise loss, times ``weight``."""
        pred, target, valid = _prepare(pred, target, mask, log=self.log)
        if not bool(valid.any()):
            return _empty(pred)
        if self.log:
            diff = torch.log(pred.clamp_min(0) + self.eps) - torch.log(target.clamp_min(0) + self.eps)
        else:
            diff = pred - target
        return self.weight * self.elementwise(diff[valid]).mean()


class L1Loss(_Masked):
    """Masked mean absolute error ``mean |pred - target|``."""

    def elementwise(self, diff: torch.Tensor) -> torch.Tensor:
        return diff.abs()


class L2Loss(_Masked):
    """Masked mean squared error ``mean (pred - target)^2``."""

    def elementwise(self, diff: torch.Tensor) -> torch.Tensor:
        return diff * diff


class LogL1Loss(_Masked):
    """Masked ``mean |log(pred + eps) - log(target + eps)|`` (targets must be positive)."""

    log = True

    def elementwise(self, diff: torch.Tensor) -> torch.Tensor:
        return diff.abs()


class BerHuLoss(_Masked):
    """Reverse Huber (Laina et al. 2016): ``|d|`` if ``|d| <= c`` else ``(d^2 + c^2) / (2c)``.

    ``c = threshold * max |d|`` over the valid pixels of the batch (detached; 0.2 by
    convention).
    """

    def __init__(self, weight: float = 1.0, threshold: float = 0.2, eps: float = 1e-6):
        super().__init__(weight, eps)
        if not 0 < threshold <= 1:
            raise ValueError(f"threshold must lie in (0, 1], got {threshold}")
        self.threshold = float(threshold)

    def elementwise(self, diff: torch.Tensor) -> torch.Tensor:
        a = diff.abs()
        c = (self.threshold * a.max().detach()).clamp_min(self.eps)
        return torch.where(a <= c, a, (a * a + c * c) / (2 * c))


LOSSES: Dict[str, Callable[..., nn.Module]] = {
    "silog": SILogLoss,
    "l1": L1Loss,
    "l2": L2Loss,
    "log_l1": LogL1Loss,
    "berhu": BerHuLoss,
}


def build_loss(name: str, **kwargs: Any) -> nn.Module:
    """Loss by name (``silog``, ``l1``, ``l2``, ``log_l1``, ``berhu``; case-insensitive)."""
    key = str(name).lower()
    if key not in LOSSES:
        raise ValueError(f"unknown loss {name!r}; known: {sorted(LOSSES)}")
    return LOSSES[key](**kwargs)
