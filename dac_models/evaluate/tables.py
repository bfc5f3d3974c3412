"""Paper-style tables of :class:`EvalReport` s: Markdown, CSV and JSON (:func:`write_table`, :func:`load_reports`)."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ..metrics import HIGHER_IS_BETTER, METRIC_NAMES
from .report import EvalReport

__all__ = ["TABLE_METRICS", "DATASET_TITLES", "results_table", "write_table", "load_reports"]

#: Default table columns per dataset (the paper's Table 2).
TABLE_METRICS: Tuple[str, ...] = ("d1", "abs_rel")
#: Column titles of the registry names.
DATASET_TITLES: Dict[str, str] = {
    "matterport3d": "Matterport3D",
    "gv2": "Pano3D-GV2",
    "scannetpp": "ScanNet++",
    "kitti360": "KITTI-360",
    "nyu": "NYUv2",
    "kitti": "KITTI",
}
_METRIC_TITLES: Dict[str, str] = {
    "d05": "δ0.5", "d1": "δ1", "d2": "δ2", "d3": "δ3", "abs_rel": "AbsRel", "sq_rel": "SqRel",
    "rmse": "RMSE", "rmse_log": "RMSE-log", "log10": "log10", "silog": "SILog",
}


def results_table(reports: Sequence[EvalReport], metrics: Sequence[str] = TABLE_METRICS
                  ) -> Tuple[List[str], List[str], Dict[Tuple[str, str], EvalReport]]:
    """Rows (methods), column groups (datasets) and the report of each cell.

    Methods and datasets keep the order in which they first appear; the six DAC
    test sets are ordered like the paper when present.

    Raises:
        ValueError: two reports for the same method and dataset, or an unknown metric.
    """
    for m in metrics:
        if m not in METRIC_NAMES:
            raise ValueError(f"unknown metric {m!r}; known: {', '.join(METRIC_NAMES)}")
    methods: List[str] = []
    datasets: List[str] = []
    cells: Dict[Tuple[str, str], EvalReport] = {}
    for r in reports:
        if not isinstance(r, EvalReport):
            raise TypeError(f"reports must be EvalReport objects, got {type(r).__name__}")
        key = (r.method, r.dataset)
        if key in cells:
            raise ValueError(f"two reports for method {r.method!r} on dataset {r.dataset!r}")
        cells[key] = r
        if r.method not in methods:
            methods.append(r.method)
        if r.dataset not in datasets:
            datasets.append(r.dataset)
    order = list(DATASET_TITLES)
    first = list(datasets)
    datasets = sorted(first, key=lambda d: (order.index(d) if d in order else len(order), first.index(d)))
    return methods, datasets, cells


def _fmt(v: Optional[float]) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{v:.4f}"


def _settings_line(r: EvalReport) -> str:
    s = r.settings
    if s.get("protocol") == "dac":
        fh, fw = s.get("fwd_size") or ("?", "?")
        parts = [f"protocol=dac (the paper's; {s.get('test_config')})", f"input {fh}x{fw}",
                 f"aggregation={s.get('aggregation')}", f"depth in ({s.get('min_depth')}, {s.get('max_depth')}) m",
                 f"crop={s.get('crop') or 'none'}"]
        if s.get("ego_mask"):
            parts.append("ego-vehicle masks")
        return ", ".join(parts) + f"; {r.counts.get('n_images', '?')} images"
    parts = [f"protocol={s.get('protocol', 'camgeo')}", f"space={s.get('space')}",
             f"weighting={s.get('weighting') or 'none'}",
             f"aggregation={s.get('aggregation')}", f"depth in ({s.get('min_depth')}, {s.get('max_depth')}) m",
             f"crop={'yes' if s.get('crop') else 'no'}", f"gravity={'yes' if s.get('use_gravity') else 'no'}"]
    if s.get("erp_height"):
        parts.append(f"erp_height={s['erp_height']}")
    return ", ".join(parts) + f"; {r.counts.get('n_images', '?')} images"


def _markdown(methods: List[str], datasets: List[str], cells: Mapping[Tuple[str, str], EvalReport],
              metrics: Sequence[str]) -> str:
    head = ["Method"]
    for d in datasets:
        for m in metrics:
            arrow = "↑" if m in HIGHER_IS_BETTER else "↓"
            head.append(f"{DATASET_TITLES.get(d, d)} {_METRIC_TITLES[m]} {arrow}")
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for meth in methods:
        row = [meth]
        for d in datasets:
            r = cells.get((meth, d))
            for m in metrics:
                row.append(_fmt(r.metrics.get(m)) if r is not None else "—")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append("Settings:")
    lines.append("")
    for d in datasets:
        for meth in methods:
            r = cells.get((meth, d))
            if r is not None:
                lines.append(f"- {DATASET_TITLES.get(d, d)} / {meth}: {_settings_line(r)}")
    return "\n".join(lines) + "\n"


def _csv(methods: List[str], datasets: List[str], cells: Mapping[Tuple[str, str], EvalReport],
         metrics: Sequence[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["method"] + [f"{d}/{m}" for d in datasets for m in metrics])
    for meth in methods:
        row: List[str] = [meth]
        for d in datasets:
            r = cells.get((meth, d))
            for m in metrics:
                v = None if r is None else r.metrics.get(m)
                row.append("" if v is None or not math.isfinite(v) else repr(float(v)))
        w.writerow(row)
    return buf.getvalue()


def write_table(
    reports: Sequence[EvalReport],
    path_or_dir: Any,
    formats: Sequence[str] = ("md", "csv", "json"),
    metrics: Sequence[str] = TABLE_METRICS,
) -> Dict[str, Path]:
    """Write reports as a paper-style table (rows: methods; columns: per dataset ``metrics``).

    Args:
        reports: :class:`EvalReport` objects (one per method and dataset).
        path_or_dir: an existing directory or a path without suffix -> files
            ``results.md`` / ``results.csv`` / ``results.json`` inside it; a path
            with a suffix (``table.md``) -> that stem with each format's suffix.
        formats: any of ``"md"``, ``"csv"``, ``"json"``.
        metrics: the metrics shown per dataset (JSON always holds all metrics,
            counts and settings of every report).

    Returns:
        ``{format: path written}``.
    """
    fmts = list(formats)
    for f in fmts:
        if f not in ("md", "csv", "json"):
            raise ValueError(f"formats must be among 'md', 'csv', 'json', got {f!r}")
    methods, datasets, cells = results_table(reports, metrics)
    p = Path(path_or_dir)
    if p.is_dir() or p.suffix == "":
        p.mkdir(parents=True, exist_ok=True)
        base = p / "results"
    else:
        p.parent.mkdir(parents=True, exist_ok=True)
        base = p.with_suffix("")
    written: Dict[str, Path] = {}
    for f in fmts:
        out = base.with_name(base.name + "." + f)
        if f == "md":
            out.write_text(_markdown(methods, datasets, cells, metrics), encoding="utf-8")
        elif f == "csv":
            out.write_text(_csv(methods, datasets, cells, metrics), encoding="utf-8")
        else:
            doc = {
                "format": "dac-eval/1",
                "protocols": sorted({str(r.settings.get("protocol", "camgeo")) for r in reports}),
                "metrics": list(metrics),
                "methods": methods,
                "datasets": datasets,
                "table": [
                    {"method": meth, **{d: ({m: cells[(meth, d)].to_dict()["metrics"][m] for m in metrics}
                                            if (meth, d) in cells else None) for d in datasets}}
                    for meth in methods
                ],
                "reports": [r.to_dict() for r in reports],
            }
            out.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        written[f] = out
    return written


def load_reports(path: Any) -> List[EvalReport]:
    """Reports from a JSON file written by :func:`write_table` or one report's ``to_dict()``."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"report file {str(p)!r} does not exist")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"report file {str(p)!r} is not valid JSON: {exc}") from exc
    if isinstance(doc, dict) and "reports" in doc:
        return [EvalReport.from_dict(d) for d in doc["reports"]]
    if isinstance(doc, dict):
        return [EvalReport.from_dict(doc)]
    if isinstance(doc, list):
        return [EvalReport.from_dict(d) for d in doc]
    raise ValueError(f"report file {str(p)!r} holds neither a report nor a table")
