"""Texture-scale invariance: does a depth model read the geometry or the size of the textures?

The same synthetic views are rendered three times, with every texture's period x1, x0.5 and
x2 (``render_view(..., texture_scale=k)``: the scene, the pose and the true depth are the
same; only the albedo pattern is finer or coarser).  A model that measures distance from the
geometry (floor perspective, object and room sizes, camera height) predicts the same depth
for all three: the ratios ``pred(xk) / pred(x1)`` lie in [0.9, 1.1].  A model that reads
texture size predicts coarser textures nearer (ratio < 1 at x2) and finer ones farther
(ratio > 1 at x0.5).

Per view the ratio is the median over the pixels where both predictions and the ground truth
are valid; the table gives the median over views and the 25-75 % range across views.

Usage::

    python benchmarks/bench_texture_scale.py                          # the shipped model, 24 views
    python benchmarks/bench_texture_scale.py --weights runs/indoor_v3_r18 --ema --world-version 3
    python benchmarks/bench_texture_scale.py --figure docs/images/texture_scale.png

The default views are those of the shipped model's validation: world version 2, its training
texture and furniture families, 240x320 pinholes with a 50-90 deg vertical FoV, pitch +-20 deg,
roll +-5 deg, scene seeds from base seed 1001 (never used in training).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

#: the shipped model's training families (world version 2; bricks and sofa held out)
V2_TRAIN_TEXTURES = ["plain", "checker", "stripes", "waves", "tiles", "planks"]
V2_TRAIN_FURNITURE = ["table", "chair", "shelf", "bed", "cabinet", "stairs"]


def load_predictor(spec: str, ema: bool = False, threads: int = 2) -> Any:
    """``'default'``, a registered name, a ``.safetensors`` file or a training run folder -> DepthAnyCamera."""
    import torch

    import dac_models

    torch.set_num_threads(int(threads))
    w = Path(spec)
    if w.is_dir():
        from dac_models.infer import export_checkpoint

        tmp = Path("/tmp") / f"eval_{w.name}{'_ema' if ema else ''}.safetensors"
        export_checkpoint(w, tmp, ema=ema)
        return dac_models.DepthAnyCamera(str(tmp))
    return dac_models.DepthAnyCamera(spec)


def view_specs(views: int, seed: int, size: Sequence[int] = (240, 320), vfov_deg: Sequence[float] = (50.0, 90.0)
               ) -> List[Dict[str, Any]]:
    """``views`` (camera, scene seed) pairs: one random pinhole per view, seeds derived from ``seed``."""
    from dac_models.data.render.cache import view_seed
    from dac_models.train import random_pinholes

    cams = random_pinholes(views, size, vfov_deg, seed=seed + 3241)
    return [{"camera": c, "seed": view_seed(seed, i)} for i, c in enumerate(cams)]


def median_ratio(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Median of ``a / b`` over ``mask`` (pixels where both are positive); NaN if none."""
    m = mask & (a > 0) & (b > 0) & np.isfinite(a) & np.isfinite(b)
    return float(np.median(a[m] / b[m])) if m.any() else float("nan")


def texture_scale_ratios(predictor: Any, specs: Sequence[Dict[str, Any]], scales: Sequence[float] = (0.5, 2.0),
                         kind: str = "indoor", world_version: int = 2, max_pitch_deg: float = 20.0,
                         max_roll_deg: float = 5.0, keep: int = 0, **world: Any) -> Dict[str, Any]:
    """Per-view median ratios ``pred(x k) / pred(x 1)`` for every ``k`` in ``scales``.

    Returns:
        ``{"per_view": {k: [ratio, ...]}, "median": {k: r}, "q25": {k: r}, "q75": {k: r},
        "gt_vs_x1": [median pred(x1) / gt per view], "kept": [...]}``; ``kept`` holds the first
        ``keep`` views' images and predictions (for a figure).
    """
    from dac_models.data.render import render_view

    per: Dict[float, List[float]] = {float(k): [] for k in scales}
    gt_ratio: List[float] = []
    kept: List[Dict[str, Any]] = []
    for i, sp in enumerate(specs):
        cam = sp["camera"]
        common = dict(kind=kind, world_version=world_version, max_pitch=math.radians(max_pitch_deg),
                      max_roll=math.radians(max_roll_deg), **world)
        base = render_view(cam, sp["seed"], **common)
        s = base.sample
        p1 = predictor.predict(base.image, cam, pitch=s.pitch, roll=s.roll)
        mask = base.valid & (base.depth > 0.01) & (base.depth < s.depth_cap) & p1.valid
        gt_ratio.append(median_ratio(p1.range, base.depth, mask))
        item: Dict[str, Any] = {"x1": (base.image, p1.range), "gt": base.depth}
        for k in per:
            v = render_view(cam, sp["seed"], texture_scale=k, **common)
            assert np.array_equal(v.depth, base.depth), "the texture scale must not move the geometry"
            pk = predictor.predict(v.image, cam, pitch=s.pitch, roll=s.roll)
            per[k].append(median_ratio(pk.range, p1.range, mask & pk.valid))
            item[f"x{k:g}"] = (v.image, pk.range)
        if i < keep:
            kept.append(item)
    out: Dict[str, Any] = {"per_view": {f"{k:g}": r for k, r in per.items()}, "gt_vs_x1": gt_ratio, "kept": kept}
    for name, q in (("median", 50), ("q25", 25), ("q75", 75)):
        out[name] = {f"{k:g}": float(np.nanpercentile(r, q)) for k, r in per.items()}
    return out


def _figure(kept: List[Dict[str, Any]], scales: Sequence[float], path: Path, title: str) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = ["x0.5", "x1", "x2"] if sorted(scales) == [0.5, 2.0] else ["x1"] + [f"x{k:g}" for k in scales]
    fig = Figure(figsize=(3.0 * (len(cols) + 1), 2.4 * 2 * len(kept) + 0.4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 * len(kept), len(cols) + 1, squeeze=False)
    for r, item in enumerate(kept):
        vmax = float(np.percentile(item["gt"][item["gt"] > 0], 98))
        gt = item["gt"]
        axes[2 * r + 1, -1].imshow(gt, cmap="turbo", vmin=0, vmax=vmax)
        axes[2 * r + 1, -1].set_title(f"true range, median {np.median(gt[gt > 0]):.2f} m", fontsize=9)
        for c, col in enumerate(cols):
            img, pred = item[col]
            axes[2 * r, c].imshow(img)
            axes[2 * r, c].set_title(f"texture period {col}", fontsize=9)
            axes[2 * r + 1, c].imshow(pred, cmap="turbo", vmin=0, vmax=vmax)
            axes[2 * r + 1, c].set_title(f"predicted range, median {np.median(pred[pred > 0]):.2f} m", fontsize=9)
    for a in axes.ravel():
        a.set_axis_off()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)


def print_table(res: Dict[str, Any], label: str) -> None:
    print("| weights | views | texture period | median pred(xk)/pred(x1) | 25-75 % of views | target |")
    print("|---|---:|---|---:|---|---|")
    n = len(res["gt_vs_x1"])
    for k in res["median"]:
        print(f"| {label} | {n} | x{k} | {res['median'][k]:.3f} | {res['q25'][k]:.3f}-{res['q75'][k]:.3f} "
              f"| [0.9, 1.1] |")
    print(f"\nmedian pred(x1)/gt over views: {np.nanmedian(res['gt_vs_x1']):.3f}")


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="default", help="'default', a .safetensors file or a training run folder")
    ap.add_argument("--ema", action="store_true", help="with a run folder: its EMA weights")
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--seed", type=int, default=1001, help="base scene seed of the views")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.5, 2.0])
    ap.add_argument("--world-version", type=int, default=2, choices=(2, 3))
    ap.add_argument("--kind", default="indoor", choices=("indoor", "outdoor"))
    ap.add_argument("--textures", nargs="+", default=None,
                    help="texture families of the views (default: the shipped model's training families in "
                         "world 2, every family in world 3)")
    ap.add_argument("--size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--figure", default=None, help="write a figure of the first two views here")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if any(not (k > 0 and math.isfinite(k)) or k == 1.0 for k in args.scales):
        ap.error("--scales must be positive factors other than 1")
    world: Dict[str, Any] = {}
    if args.textures is not None:
        world["textures"] = args.textures
    elif args.world_version == 2 and args.kind == "indoor":
        world = {"textures": V2_TRAIN_TEXTURES, "furniture": V2_TRAIN_FURNITURE}
    pred = load_predictor(args.weights, args.ema, args.threads)
    t0 = time.perf_counter()
    res = texture_scale_ratios(pred, view_specs(args.views, args.seed, args.size), args.scales, kind=args.kind,
                               world_version=args.world_version, keep=2 if args.figure else 0, **world)
    print(f"{args.views} views x {1 + len(args.scales)} renders in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    print_table(res, args.weights)
    if args.figure:
        _figure(res["kept"], args.scales, Path(args.figure),
                f"{args.weights}: the same views with every texture period x0.5, x1, x2 (world {args.world_version})")
    if args.json:
        res.pop("kept")
        Path(args.json).write_text(json.dumps({"weights": args.weights, "world_version": args.world_version,
                                               "views": args.views, **res}, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
