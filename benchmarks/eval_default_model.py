"""Evaluate a DAC model on synthetic test views from scenes never used in training.

Usage:  python benchmarks/eval_default_model.py [--weights default|PATH|RUN_DIR] [--views 32]
        [--cache indoor_v1:5200 indoor_v2 indoor_v3] [--json out.json] [--sets pinhole kb200 ...]

Test sets (``dac_models.evaluate.evaluate``, pooled over pixels, gravity given, pitch
+-20 deg, roll +-5 deg, 0.01 m < gt < 80 m; each set has its own scene seed, and the script
checks that none of its scene seeds occurs in the training cache):

* ``pinhole``: in-domain pinholes 240x320, vertical FoV 50-90 deg (one camera per view);
* ``kb200``: zero-shot 200 deg Kannala-Brandt fisheye 320x320 (``kb_fisheye_200`` scaled);
* ``mei_kitti360``: zero-shot Mei fisheye with the KITTI-360 calibration, 350x350
  (``kitti360_mei`` scaled by 1/4);
* ``erp360``: zero-shot full 360 deg equirectangular panorama 512x256;
* ``heldout_texture``: pinholes on scenes whose every surface uses the held-out
  ``bricks`` texture family;
* ``heldout_furniture``: pinholes on scenes furnished only with the held-out ``sofa``
  family.

Prints a Markdown table (delta1, AbsRel, RMSE, SILog per set).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Tuple

TRAIN_TEXTURES = ["plain", "checker", "stripes", "waves", "tiles", "planks"]
TRAIN_FURNITURE = ["table", "chair", "shelf", "bed", "cabinet", "stairs"]


def zero_shot_cameras() -> Tuple[Any, Any, Any]:
    """The zero-shot cameras of this benchmark and ``eval_generalisation.py``: the embedded 200 degree KB
    fisheye at 320 px, KITTI-360's Mei at 350 px and a 256-row 360 degree ERP."""
    import camgeo
    from camgeo.examples import load_example

    kb, mei = load_example("kb_fisheye_200"), load_example("kitti360_mei")
    return kb.scaled(320 / kb.height), mei.scaled(350 / mei.height), camgeo.Equirectangular.full(256)


def test_sets(views: int) -> Dict[str, Any]:
    """``name -> SyntheticDataset`` of the evaluation (deterministic)."""
    from dac_models.data.datasets.synthetic import SyntheticDataset
    from dac_models.train import random_pinholes

    pins = random_pinholes(views, (240, 320), (50.0, 90.0), seed=4242)
    kb, mei, erp = zero_shot_cameras()
    common = dict(length=views, kind="indoor", max_pitch=math.radians(20), max_roll=math.radians(5))
    train_world = dict(textures=TRAIN_TEXTURES, furniture=TRAIN_FURNITURE)
    return {
        "pinhole": SyntheticDataset(pins, seed=1001, **common, **train_world),
        "kb200": SyntheticDataset([kb], seed=1002, **common, **train_world),
        "mei_kitti360": SyntheticDataset([mei], seed=1003, **common, **train_world),
        "erp360": SyntheticDataset([erp], seed=1004, **common, **train_world),
        "heldout_texture": SyntheticDataset(pins, seed=1005, **common, textures=["bricks"],
                                            furniture=TRAIN_FURNITURE),
        "heldout_furniture": SyntheticDataset(pins, seed=1006, **common, textures=TRAIN_TEXTURES,
                                              furniture=["sofa"]),
    }


def _check_unseen(sets: Dict[str, Any], cache: str, length: Any = None) -> int:
    import numpy as np

    from dac_models.data.datasets.synthetic import SyntheticCacheDataset
    from dac_models.data.render.cache import view_seed

    train = set(np.asarray(SyntheticCacheDataset(cache, length=length).scene_seeds()).tolist())
    clash = 0
    for ds in sets.values():
        clash += sum(view_seed(ds.seed, i) in train for i in range(len(ds)))
    return clash


def main(argv: Any = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="default", help="'default', a .safetensors file or a training run folder")
    ap.add_argument("--ema", action="store_true", help="with a run folder: its EMA weights")
    ap.add_argument("--views", type=int, default=32)
    ap.add_argument("--sets", nargs="+", default=None)
    ap.add_argument("--cache", nargs="+", default=None, metavar="NAME[:VIEWS]",
                    help="training view caches to check the test seeds against (':VIEWS': the first VIEWS "
                         "views were used, for a cache whose rendering was stopped early)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    import torch

    import dac_models
    from dac_models.evaluate import evaluate

    torch.set_num_threads(args.threads)
    w = Path(args.weights)
    if w.is_dir():
        from dac_models.infer import export_checkpoint

        tmp = Path("/tmp") / f"eval_{w.name}.safetensors"
        export_checkpoint(w, tmp, ema=args.ema)
        dac = dac_models.DepthAnyCamera(str(tmp))
    else:
        dac = dac_models.DepthAnyCamera(args.weights)
    sets = test_sets(args.views)
    if args.sets:
        sets = {k: v for k, v in sets.items() if k in args.sets}
    for spec in args.cache or []:
        name, _, views = spec.partition(":")
        n = _check_unseen(sets, name, int(views) if views else None)
        print(f"test scene seeds also in the training cache {name}: {n}")
        if n:
            return 1
    rows: List[Dict[str, Any]] = []
    for name, ds in sets.items():
        t0 = time.perf_counter()
        rep = evaluate(dac, ds, use_gravity=True, invalid_pred="clip", aggregation="pixels", method=dac.name)
        m = rep.metrics
        rows.append({"set": name, "camera": type(ds.cameras[0]).__name__, "views": len(ds),
                     **{k: float(m[k]) for k in ("d1", "abs_rel", "rmse", "silog")},
                     "seconds": time.perf_counter() - t0})
        print(f"{name}: d1 {m['d1']:.3f} abs_rel {m['abs_rel']:.3f} ({rows[-1]['seconds']:.0f} s)",
              file=sys.stderr, flush=True)
    print("| test set | camera | views | δ1 ↑ | AbsRel ↓ | RMSE [m] ↓ | SILog ↓ |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['set']} | {r['camera']} | {r['views']} | {r['d1']:.3f} | {r['abs_rel']:.3f} | "
              f"{r['rmse']:.3f} | {r['silog']:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"weights": args.weights, "rows": rows}, indent=1) + "\n",
                                   encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
