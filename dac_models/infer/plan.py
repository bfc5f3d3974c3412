"""The test-resolution rule and the per-camera inference plan (patch, forward size, metric factor)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional, Tuple

__all__ = ["forward_ratio", "InferencePlan"]


def forward_ratio(canonical_hw: Tuple[int, int], train_hw: Tuple[int, int], rule: Any = "train",
                  image_hw: Optional[Tuple[int, int]] = None) -> float:
    """The test-resolution factor ``r``: forward ERP height / canonical ERP height.

    Args:
        canonical_hw: ``(h, w)`` of the patch at the canonical ERP height.
        train_hw: the training patch size (``config.patch_size``).
        rule: ``"train"`` (default) -- ``r = min(1, min(train_hw) / min(canonical_hw))``: the
            patch's shorter side becomes the training patch's shorter side, never upsampled;
            ``"area"`` -- ``r = min(1, sqrt(area_train / area_patch))``; ``"canonical"`` -- ``r = 1``;
            ``"paper"`` -- the paper's test-resolution rule on the input image
            (:func:`dac_models.resolution.paper_forward_ratio`; needs ``image_hw``);
            a number in ``(0, 1]`` -- that ratio.
        image_hw: ``(H, W)`` of the input image (the ``"paper"`` rule only).

    Returns:
        ``r`` in ``(0, 1]``.

    Example:
        >>> round(forward_ratio((933, 1400), (500, 700)), 4)   # ScanNet++ -> 500 x 750
        0.5359
        >>> forward_ratio((474, 632), (500, 700))                # NYU: kept at canonical size
        1.0
    """
    hc, wc = (int(v) for v in canonical_hw)
    ht, wt = (int(v) for v in train_hw)
    if min(hc, wc, ht, wt) <= 0:
        raise ValueError(f"sizes must be positive, got canonical {canonical_hw}, train {train_hw}")
    if isinstance(rule, str):
        if rule == "train":
            return min(1.0, min(ht, wt) / min(hc, wc))
        if rule == "area":
            return min(1.0, math.sqrt((ht * wt) / (hc * wc)))
        if rule == "canonical":
            return 1.0
        if rule == "paper":
            from ..resolution import paper_forward_ratio

            return paper_forward_ratio((hc, wc), image_hw if image_hw is not None else (hc, wc), (ht, wt))
        raise ValueError(f"resolution must be 'train', 'area', 'canonical', 'paper' or a ratio in (0, 1], "
                         f"got {rule!r}")
    if isinstance(rule, bool) or not isinstance(rule, (int, float)):
        raise TypeError(f"resolution must be a rule name or a number, got {rule!r}")
    r = float(rule)
    if not (0 < r <= 1):
        raise ValueError(f"resolution ratio must lie in (0, 1] (the model is never run above its canonical "
                         f"resolution), got {rule!r}")
    return r


@dataclasses.dataclass(frozen=True)
class InferencePlan:
    """Where and at which resolution the network sees one camera.

    Attributes:
        patch: the forward ERP patch (an :class:`camgeo.Equirectangular` camera).
        canonical_hw: ``(h, w)`` of the covering patch at the canonical ERP height.
        canonical_height: the model's canonical ERP height ``H_c``.
        forward_height: the forward ERP height ``H_f`` (``patch.fy * pi``).
        scale: the metric factor ``H_f / H_c``.
        pitch: camera pitch (radians).
        roll: camera roll (radians).
    """

    patch: Any
    canonical_hw: Tuple[int, int]
    canonical_height: int
    forward_height: int
    scale: float
    pitch: float
    roll: float
