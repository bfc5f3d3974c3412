"""The paper's test-resolution rule, shared by evaluation and inference.

Depth Any Camera (sec. 5.1) states the rule in words: an input whose resolution is below
twice the training resolution is used as it is; a larger one keeps its aspect ratio and is
brought to the training resolution.  Written out, for an image of ``H x W`` pixels and a
training patch of ``h x w`` (the paper: ``500 x 700`` for the indoor and outdoor models):

* ``H < 2 h`` and ``W < 2 w``: the test size is ``H x W``;
* otherwise it is ``round(s H) x round(s W)`` with ``s = max(h / H, w / W)``, the smallest
  scale at which the image still covers the training patch.

This reproduces every test size the paper and its released test configs publish:
Matterport3D and Pano3D-GV2 ``512 x 1024`` (kept), ScanNet++ DSLR ``1168 x 1752 -> 500 x 750``,
KITTI-360 fisheye ``1400 x 1400 -> 700 x 700``, NYUv2 ``480 x 640`` (kept).  ``s = min(...)``
(fit inside the patch) would give ``467 x 700`` and ``500 x 500`` instead, and an area rule
neither, so ``max`` is the reading the published sizes fix.  Per-dimension "below twice" and
"below twice the pixel count" agree on all six test sets.

:func:`paper_test_size` is the rule; :func:`paper_forward_ratio` turns it into the forward
ERP ratio :class:`~dac_models.infer.DepthAnyCamera` uses (``resolution="paper"``).
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple, Union

from ._typed import positive_int_pair

__all__ = ["PAPER_TRAIN_HW", "PAPER_TEST_SIZES", "RESOLUTION_RULES", "paper_test_size", "paper_forward_ratio",
           "parse_resolution"]

#: The training ERP patch the paper states for both models (``H, W``).
PAPER_TRAIN_HW: Tuple[int, int] = (500, 700)

#: Named rules of :func:`dac_models.infer.forward_ratio` (a number in ``(0, 1]`` is also a rule).
RESOLUTION_RULES: Tuple[str, ...] = ("train", "area", "canonical", "paper")

#: Network input sizes of the released test configs (``configs/test/dac_*_test_<set>.json``,
#: ``fwd_sz``), by our registry name.  KITTI's ``300 x 1000`` is set by hand in its config (the
#: rule keeps a ``375 x 1242`` image); the other five follow from :func:`paper_test_size`.
PAPER_TEST_SIZES = {
    "matterport3d": (512, 1024),
    "gv2": (512, 1024),
    "scannetpp": (500, 750),
    "kitti360": (700, 700),
    "nyu": (480, 640),
    "kitti": (300, 1000),
}


def paper_test_size(image_hw: Sequence[int], train_hw: Sequence[int] = PAPER_TRAIN_HW) -> Tuple[int, int]:
    """The paper's test size ``(H, W)`` of an ``image_hw`` input for a model trained at ``train_hw``.

    Example:
        >>> paper_test_size((1168, 1752)), paper_test_size((1400, 1400)), paper_test_size((512, 1024))
        ((500, 750), (700, 700), (512, 1024))
    """
    H, W = positive_int_pair(image_hw, "image_hw")
    h, w = positive_int_pair(train_hw, "train_hw")
    if H < 2 * h and W < 2 * w:
        return H, W
    s = max(h / H, w / W)
    return max(1, int(round(H * s))), max(1, int(round(W * s)))


def paper_forward_ratio(canonical_hw: Sequence[int], image_hw: Sequence[int],
                        train_hw: Sequence[int] = PAPER_TRAIN_HW) -> float:
    """Forward ERP ratio ``r`` (forward / canonical ERP height) that fits a canonical patch into the test size.

    The covering patch of ``canonical_hw`` pixels (at the canonical ERP height) is scaled to fit
    inside :func:`paper_test_size` of the image (``r = min(h_t / h_c, w_t / w_c)``, the letterbox
    fit of the authors' ``resize_for_input``), and never above the canonical resolution
    (``r <= 1``; the authors' NYU config runs 1.3 % above it, 474 x 632 -> 480 x 640).

    Example:
        >>> round(paper_forward_ratio((1400, 2800), (512, 1024)) * 1400)   # a 512-high panorama
        512
    """
    hc, wc = positive_int_pair(canonical_hw, "canonical_hw")
    ht, wt = paper_test_size(image_hw, train_hw)
    r = min(ht / hc, wt / wc, 1.0)
    if not (math.isfinite(r) and r > 0):  # pragma: no cover - sizes are positive integers
        raise ValueError(f"no forward ratio for canonical {canonical_hw!r}, image {image_hw!r}")
    return r


def parse_resolution(text: str) -> Union[str, float]:
    """A ``--resolution`` command-line value: a rule name of :data:`RESOLUTION_RULES` or a ratio in ``(0, 1]``."""
    t = str(text).strip()
    if t in RESOLUTION_RULES:
        return t
    try:
        r = float(t)
    except ValueError:
        raise ValueError(f"--resolution must be one of {', '.join(RESOLUTION_RULES)} or a ratio in (0, 1], "
                         f"got {text!r}") from None
    if not (math.isfinite(r) and 0 < r <= 1):
        raise ValueError(f"--resolution ratio must lie in (0, 1], got {text!r}")
    return r
