"""``dac eval`` / ``python -m dac_models.evaluate``: evaluate a model or predictor and write the table.

Two protocols (``docs/dac/evaluation.md`` compares them):

* ``--protocol dac`` -- the paper's: the released test loaders' ERP patches at the published
  sizes, their crops, their aggregation (:func:`~.paper.evaluate_paper`).  Needs a network
  (``--weights``) and one of the paper's six test sets.
* ``--protocol camgeo`` -- ours: any predictor, scored against the ground truth in the
  image's own pixels with exact geometry (:func:`~.protocol.evaluate`).

``--protocol auto`` (the default) is ``dac`` when ``--weights`` is given and every dataset is
one of the paper's six, else ``camgeo``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, List, Optional, Sequence, Tuple, Union

from camgeo.cli._util import ArgumentParser, one_line, run_command

from ..metrics import MIN_DEPTH
from .paper import PAPER_METRICS, evaluate_paper
from .paper_loader import PAPER_TEST_SETS
from .predictors import resolve_predictor
from .protocol import _SPACES, evaluate
from .report import EvalReport
from .tables import load_reports, write_table

__all__ = ["main"]

_PROTOCOLS = ("auto", "dac", "camgeo")


def _build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(
        prog="dac eval",
        description="Evaluate a depth model on DAC's test sets (the paper's protocol or ours) and write a "
                    "paper-style table (Markdown, CSV, JSON).",
    )
    ap.add_argument("--dataset", action="append", default=[], metavar="NAME=ROOT",
                    help="registered dataset and its root (repeatable), e.g. nyu=/data/nyu")
    ap.add_argument("--split", action="append", default=[], metavar="NAME=FILE",
                    help="split file for a dataset (DAC format)")
    ap.add_argument("--protocol", choices=_PROTOCOLS, default="auto",
                    help="dac: the paper's protocol; camgeo: exact image-space scoring; auto (default): dac for "
                         "--weights on the paper's six test sets, else camgeo")
    ap.add_argument("--weights", metavar="SPEC",
                    help="model to evaluate, as dac_models.load takes it: 'default', a released name "
                         "(dac_resnet101.indoor), a checkpoint, or an authors' .pt beside its .json")
    ap.add_argument("--predictor", help="camgeo protocol: 'oracle[:scale]' or 'module:attribute' (a predictor, "
                                        "callable or class) instead of --weights")
    ap.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    ap.add_argument("--method", help="row name in the table (default: the model's or predictor's name)")
    ap.add_argument("--resolution", default="paper", metavar="RULE",
                    help="camgeo protocol with --weights: test-resolution rule of DepthAnyCamera (default paper)")
    ap.add_argument("--space", choices=_SPACES, default="image", help="camgeo protocol: scoring space")
    ap.add_argument("--weighting", choices=("none", "cos_lat"), default="none",
                    help="camgeo protocol: per-pixel weights: none (default) or cos_lat, the cosine of each "
                         "pixel's gravity-frame latitude (Pano3D-style spherical weighting)")
    ap.add_argument("--aggregation", default=None,
                    help="'pixels', 'images' or a batch size (default: 1 for dac, the official command; "
                         "pixels for camgeo)")
    ap.add_argument("--min-depth", type=float, default=MIN_DEPTH,
                    help=f"camgeo protocol: smallest ground-truth depth scored, metres (default {MIN_DEPTH:g}, DAC's)")
    ap.add_argument("--max-depth", type=float, default=None,
                    help="camgeo protocol: largest ground-truth depth scored, metres (default: the dataset's cap)")
    ap.add_argument("--no-crop", action="store_true", help="ignore the NYU/KITTI evaluation crops")
    ap.add_argument("--crop", default="default", choices=("default", "none", "garg", "eigen", "eigen_nyu"),
                    help="dac protocol: evaluation crop on the network input (default: the released config's)")
    ap.add_argument("--ego-mask", default="auto", metavar="auto|none|DIR",
                    help="dac protocol, KITTI-360: exclude the ego vehicle with mask_{left,right}_fisheye.npy "
                         "(auto: when found beside the dataset root or in splits/kitti360/)")
    ap.add_argument("--use-gravity", action="store_true", help="pass the samples' pitch/roll to the predictor")
    ap.add_argument("--erp-height", type=int, default=1400,
                    help="camgeo protocol with --space erp: full-ERP height of the scoring patches (default 1400, "
                         "DAC's)")
    ap.add_argument("--output-kind", choices=("range", "z"), default="range",
                    help="camgeo protocol: score range along the ray (default, DAC's) or z-depth (converted with "
                         "the camera's rays)")
    ap.add_argument("--invalid-pred", choices=("raise", "drop", "clip"), default="raise",
                    help="camgeo protocol: a non-finite or non-positive prediction on a scored pixel is an error "
                         "(raise, default), is left out and counted (drop), or is clamped into the depth range "
                         "(clip; NaN still raises)")
    ap.add_argument("--strict", action="store_true",
                    help="fail when a view's files are missing (default: skip them; a warning counts them)")
    ap.add_argument("--max-samples", type=int, default=None, metavar="N",
                    help="evaluate only the first N views of each dataset (default: all)")
    ap.add_argument("--per-image", action="store_true", help="keep per-image metrics in the JSON")
    ap.add_argument("--reports", nargs="*", default=[], metavar="JSON",
                    help="earlier reports / tables to include in the table")
    ap.add_argument("--metrics", default=",".join(PAPER_METRICS), help="table metrics, comma separated")
    ap.add_argument("--formats", default="md,csv,json",
                    help="table files to write, comma separated from md, csv, json (default: all three)")
    ap.add_argument("--out", default="eval_results", help="output directory or file stem")
    ap.add_argument("--progress", action="store_true", help="show a progress bar per dataset")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    return ap


def _pairs(items: Sequence[str], flag: str) -> List[Tuple[str, str]]:
    out = []
    for it in items:
        if "=" not in it:
            raise ValueError(f"{flag} expects NAME=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        out.append((k.strip(), v.strip()))
    return out


def _aggregation(text: Optional[str], protocol: str) -> Union[str, int]:
    if text is None:
        return 1 if protocol == "dac" else "pixels"
    if text in ("pixels", "images"):
        return text
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"--aggregation must be 'pixels', 'images' or an integer, got {text!r}") from None


def _protocol(args: argparse.Namespace, names: Sequence[str]) -> str:
    if args.weights and args.predictor:
        raise ValueError("give --weights or --predictor, not both")
    if args.protocol == "dac":
        if not args.weights:
            raise ValueError("--protocol dac runs a network: give --weights SPEC (--predictor is for --protocol "
                             "camgeo)")
        unknown = [n for n in names if n not in PAPER_TEST_SETS]
        if unknown:
            raise ValueError(f"--protocol dac knows the paper's test sets {sorted(PAPER_TEST_SETS)}, not {unknown}")
        return "dac"
    if args.protocol == "camgeo":
        return "camgeo"
    return "dac" if args.weights and names and all(n in PAPER_TEST_SETS for n in names) else "camgeo"


def _ego_masks(flag: str, name: str) -> Any:
    if flag in ("auto", "none"):
        return None if flag == "none" else "auto"
    from .paper import find_ego_masks

    masks = find_ego_masks(flag, flag)
    if name == "kitti360" and not masks:
        raise ValueError(f"--ego-mask: no mask_left_fisheye.npy / mask_right_fisheye.npy in {flag!r}")
    return masks


def _model(args: argparse.Namespace) -> Any:
    import torch

    from ..weights.loading import load

    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    return load(args.weights, device=device), device


def _run(args: argparse.Namespace, datasets: Sequence[Tuple[str, str]], splits: dict) -> List[EvalReport]:
    from ..data.datasets.base import create_dataset
    from ..distributed import current

    protocol = _protocol(args, [n for n, _ in datasets])
    agg = _aggregation(args.aggregation, protocol)
    model = device = predictor = None
    if protocol == "dac" or args.weights:
        model, device = _model(args)
    if protocol == "camgeo":
        if model is not None:
            from ..infer import DepthAnyCamera
            from ..resolution import parse_resolution

            predictor = DepthAnyCamera(model, device=device, resolution=parse_resolution(args.resolution))
        elif args.predictor:
            predictor = resolve_predictor(args.predictor)
        else:
            raise ValueError("--dataset needs --weights SPEC (or, for --protocol camgeo, --predictor)")
    reports = []
    for name, root in datasets:
        kw = {"split": splits[name]} if name in splits else {}
        if args.strict:
            kw["strict"] = True
        ds = create_dataset(name, root, **kw)
        if protocol == "dac":
            ego = _ego_masks(args.ego_mask, name)
            rep = evaluate_paper(model, ds, dataset_name=name, method=args.method,
                                 crop="none" if args.no_crop else args.crop, ego_mask=ego, aggregation=agg,
                                 device=device, max_samples=args.max_samples, keep_per_image=args.per_image,
                                 progress=args.progress)
        else:
            rep = evaluate(
                predictor, ds, method=args.method, dataset_name=name, space=args.space,
                weighting=None if args.weighting == "none" else args.weighting, min_depth=args.min_depth,
                max_depth=args.max_depth, aggregation=agg, crop=not args.no_crop,
                use_gravity=args.use_gravity, erp_height=args.erp_height, output_kind=args.output_kind,
                invalid_pred=args.invalid_pred, max_samples=args.max_samples, keep_per_image=args.per_image,
                progress=args.progress,
            )
            if model is not None:
                rep.settings["resolution"] = args.resolution
                info = getattr(model, "load_info", None)
                if info is not None:
                    rep.settings["model"] = info.to_dict()
        if current().is_main:  # under torchrun every process returns the merged report
            print(f"[{rep.settings.get('protocol')}] {rep.summary()}")
        reports.append(rep)
    return reports


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``dac eval``: evaluate and/or tabulate; returns the exit status.

    Example (shell)::

        dac eval --weights dac_resnet101.indoor --dataset scannetpp=/data/scannetpp --out results/
        dac eval --protocol camgeo --predictor mypkg.models:predictor --dataset nyu=/data/nyu --out results/
    """
    ap = _build_parser()
    args = ap.parse_args(list(argv) if argv is not None else None)
    # one line on stderr, never a traceback (unless --debug); exit 2 for what the arguments ask
    return run_command("dac eval", _main, args, debug=args.debug, parser=ap)


def _main(args: argparse.Namespace) -> int:
    from ..distributed import DistInfo, init_distributed

    dist = init_distributed("cuda" if _cuda() else "cpu") if _world() > 1 else DistInfo()  # torchrun: views split
    try:
        datasets = _pairs(args.dataset, "--dataset")
        splits = dict(_pairs(args.split, "--split"))
        unknown = set(splits) - {n for n, _ in datasets}
        if unknown:
            raise ValueError(f"--split names datasets not given with --dataset: {sorted(unknown)}")
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        formats = [f.strip() for f in args.formats.split(",") if f.strip()]
        reports: List[EvalReport] = []
        for rp in args.reports:
            reports.extend(load_reports(rp))
        if datasets:
            reports.extend(_run(args, datasets, splits))
        if not reports:
            raise ValueError("nothing to do: give --dataset (with --weights or --predictor) or --reports")
        if dist.is_main:
            written = write_table(reports, args.out, formats=formats, metrics=metrics)
            for f, p in written.items():
                print(f"wrote {f}: {p}")
    except (ValueError, TypeError, OSError) as exc:  # CheckpointError / ModelNotFoundError included
        if args.debug:
            raise
        print(f"dac eval: error: {one_line(exc)}", file=sys.stderr)
        return 2
    finally:
        if dist.distributed:
            from ..distributed import cleanup

            cleanup()
    return 0


def _world() -> int:
    import os

    return int(os.environ.get("WORLD_SIZE", "1"))


def _cuda() -> bool:
    import torch

    return bool(torch.cuda.is_available())
