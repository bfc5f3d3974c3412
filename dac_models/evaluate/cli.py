"""``dac eval`` / ``python -m dac_models.evaluate``: evaluate predictors and write the table."""

from __future__ import annotations

import argparse
import sys
from typing import List, Optional, Sequence, Tuple, Union

from ..metrics import MIN_DEPTH
from .predictors import resolve_predictor
from .protocol import _SPACES, evaluate
from .report import EvalReport
from .tables import TABLE_METRICS, load_reports, write_table

__all__ = ["main"]


def _build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="dac eval",
        description="Evaluate a depth predictor on DAC's test sets and write a paper-style table.",
    )
    ap.add_argument("--dataset", action="append", default=[], metavar="NAME=ROOT",
                    help="registered dataset and its root (repeatable), e.g. nyu=/data/nyu")
    ap.add_argument("--split", action="append", default=[], metavar="NAME=FILE",
                    help="split file for a dataset (DAC format)")
    ap.add_argument("--predictor", help="'oracle[:scale]' or 'module:attribute' (a predictor, callable or class)")
    ap.add_argument("--method", help="row name in the table (default: the predictor's name)")
    ap.add_argument("--space", choices=_SPACES, default="image")
    ap.add_argument("--weighting", choices=("none", "cos_lat"), default="none")
    ap.add_argument("--aggregation", default="pixels", help="'pixels', 'images' or a batch size")
    ap.add_argument("--min-depth", type=float, default=MIN_DEPTH)
    ap.add_argument("--max-depth", type=float, default=None, help="cap override (default: per dataset)")
    ap.add_argument("--no-crop", action="store_true", help="ignore the NYU/KITTI evaluation crops")
    ap.add_argument("--use-gravity", action="store_true", help="pass the samples' pitch/roll to the predictor")
    ap.add_argument("--erp-height", type=int, default=1400)
    ap.add_argument("--output-kind", choices=("range", "z"), default="range")
    ap.add_argument("--invalid-pred", choices=("raise", "drop", "clip"), default="raise")
    ap.add_argument("--strict", action="store_true",
                    help="fail when a view's files are missing (default: skip them; a warning counts them)")
    ap.add_argument("--max-samples", type=int, default=None)
    ap.add_argument("--per-image", action="store_true", help="keep per-image metrics in the JSON")
    ap.add_argument("--reports", nargs="*", default=[], metavar="JSON",
                    help="earlier reports / tables to include in the table")
    ap.add_argument("--metrics", default=",".join(TABLE_METRICS), help="table metrics, comma separated")
    ap.add_argument("--formats", default="md,csv,json")
    ap.add_argument("--out", default="eval_results", help="output directory or file stem")
    ap.add_argument("--progress", action="store_true")
    return ap


def _pairs(items: Sequence[str], flag: str) -> List[Tuple[str, str]]:
    out = []
    for it in items:
        if "=" not in it:
            raise ValueError(f"{flag} expects NAME=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        out.append((k.strip(), v.strip()))
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``dac eval``: evaluate and/or tabulate; returns the exit status.

    Example (shell)::

        dac eval --predictor mypkg.models:predictor --method "DAC-R101" \\
            --dataset matterport3d=/data/m3d --dataset nyu=/data/nyu --out results/
    """
    from ..data.datasets.base import create_dataset

    ap = _build_parser()
    args = ap.parse_args(list(argv) if argv is not None else None)
    try:
        datasets = _pairs(args.dataset, "--dataset")
        splits = dict(_pairs(args.split, "--split"))
        unknown = set(splits) - {n for n, _ in datasets}
        if unknown:
            raise ValueError(f"--split names datasets not given with --dataset: {sorted(unknown)}")
        agg: Union[str, int] = args.aggregation
        if agg not in ("pixels", "images"):
            try:
                agg = int(agg)
            except ValueError:
                raise ValueError(f"--aggregation must be 'pixels', 'images' or an integer, got {agg!r}") from None
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        formats = [f.strip() for f in args.formats.split(",") if f.strip()]
        reports: List[EvalReport] = []
        for rp in args.reports:
            reports.extend(load_reports(rp))
        if datasets:
            if not args.predictor:
                raise ValueError("--predictor is required with --dataset")
            predictor = resolve_predictor(args.predictor)
            for name, root in datasets:
                kw = {"split": splits[name]} if name in splits else {}
                if args.strict:
                    kw["strict"] = True
                ds = create_dataset(name, root, **kw)
                rep = evaluate(
                    predictor, ds, method=args.method, dataset_name=name, space=args.space,
                    weighting=None if args.weighting == "none" else args.weighting, min_depth=args.min_depth,
                    max_depth=args.max_depth, aggregation=agg, crop=not args.no_crop,
                    use_gravity=args.use_gravity, erp_height=args.erp_height, output_kind=args.output_kind,
                    invalid_pred=args.invalid_pred, max_samples=args.max_samples, keep_per_image=args.per_image,
                    progress=args.progress,
                )
                print(rep.summary())
                reports.append(rep)
        if not reports:
            raise ValueError("nothing to do: give --dataset (with --predictor) or --reports")
        written = write_table(reports, args.out, formats=formats, metrics=metrics)
        for f, p in written.items():
            print(f"wrote {f}: {p}")
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"dac eval: error: {exc}", file=sys.stderr)
        return 2
    return 0
