"""The result of one evaluation: :class:`EvalReport` (metrics, counts, settings), JSON round trip."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Mapping

import numpy as np

__all__ = ["EvalReport"]


@dataclasses.dataclass
class EvalReport:
    """Result of :func:`evaluate` on one dataset.

    Attributes:
        method: the method's name (table row).
        dataset: the dataset's name (table column group).
        metrics: ``{metric: value}`` for :data:`~dac_models.metrics.METRIC_NAMES`.
        counts: ``n_images`` (scored), ``n_empty`` (no evaluated pixel),
            ``n_pixels``, ``n_dropped`` (invalid predictions dropped),
            ``n_gt_pixels`` (ground-truth pixels before the prediction's valid
            mask) and ``coverage`` (``n_pixels / n_gt_pixels``).
        settings: every option that changes the numbers (space, weighting,
            aggregation, depth range, crop, gravity, ERP height, ...).
        per_image: per-image metrics when requested.
    """

    method: str
    dataset: str
    metrics: Dict[str, float]
    counts: Dict[str, Any]
    settings: Dict[str, Any]
    per_image: List[Dict[str, Any]] = dataclasses.field(default_factory=list)

    def to_dict(self) -> Dict[str, Any]:
        """JSON-ready dict (NaN becomes ``None``)."""
        def clean(v: Any) -> Any:
            if isinstance(v, float) and not math.isfinite(v):
                return None
            if isinstance(v, (np.floating, np.integer)):
                return clean(v.item())
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            return v

        return clean(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EvalReport:
        """Inverse of :meth:`to_dict`."""
        missing = {"method", "dataset", "metrics"} - set(d)
        if missing:
            raise ValueError(f"report dict lacks {sorted(missing)}")
        metrics = {k: (float("nan") if v is None else float(v)) for k, v in dict(d["metrics"]).items()}
        return cls(str(d["method"]), str(d["dataset"]), metrics, dict(d.get("counts", {})),
                   dict(d.get("settings", {})), list(d.get("per_image", [])))

    def summary(self) -> str:
        """One line: method, dataset, delta1, AbsRel, number of images."""
        return (f"{self.method} on {self.dataset}: d1={self.metrics.get('d1', float('nan')):.4f} "
                f"abs_rel={self.metrics.get('abs_rel', float('nan')):.4f} ({self.counts.get('n_images', 0)} images)")
