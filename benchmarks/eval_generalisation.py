"""Generalisation benchmark (issue 29): unseen scenes, unseen texture families, unseen cameras.

Every view comes from world version 3 (``dac_models.data.render``: texture periods 2 cm - 2 m,
randomised light, camera heights of people and robots) with scene seeds 2001-2008 (never
used in training: ``--cache`` checks it) and textures drawn **only from the families held out
of training** (:data:`HELDOUT_TEXTURES`); the furniture includes the held-out ``sofa``.

Sets (``dac_models.evaluate.evaluate``: pooled over pixels, gravity given, 0.01 m < gt < cap):

* ``pinhole``: in-domain pinholes 240x320, vertical FoV 50-90 deg, indoor;
* ``kb200``: zero-shot 200 deg Kannala-Brandt 320x320 (``kb_fisheye_200`` scaled), indoor;
* ``mei_kitti360``: zero-shot Mei with the KITTI-360 calibration, 350x350 (``kitti360_mei``
  scaled by 1/4), indoor;
* ``erp360``: zero-shot 360 deg panorama 512x256, indoor;
* ``outdoor_pinhole``: street pinholes 240x320, vertical FoV 40-70 deg (the outdoor model's
  training cameras);
* ``outdoor_mei``: the KITTI-360 Mei fisheye in the street, zero-shot;
* ``outdoor_erp360``: a 360 deg street panorama 512x256, zero-shot;
* ``texture_scale``: ``bench_texture_scale`` on the ``pinhole`` views (median ratio of the
  predicted depth with every texture period x0.5 and x2 to x1);
* ``outdoor_texture_scale``: the same on the ``outdoor_pinhole`` street views.

Indoor poses: pitch +-20 deg, roll +-5 deg; street poses: pitch +-10 deg, roll +-5 deg.
Targets (issue 29): pinhole delta1 >= 0.80 and AbsRel <= 0.15; every zero-shot camera
delta1 >= 0.70 and AbsRel <= 0.20; texture-scale ratios in [0.9, 1.1].  The outdoor sets
carry the same targets.

Usage::

    python benchmarks/eval_generalisation.py --weights default --views 8
    python benchmarks/eval_generalisation.py --weights runs/indoor_v3_r18 --ema --cache indoor_w3 \\
        --sets pinhole kb200 mei_kitti360 erp360 texture_scale --json eval_indoor.json
    python benchmarks/eval_generalisation.py --weights runs/exp_w3/persp_s0 --perspective \\
        --sets pinhole kb200 erp360 texture_scale
    python benchmarks/eval_generalisation.py --weights outdoor --cache street_w3 \
        --sets outdoor_pinhole outdoor_mei outdoor_erp360 outdoor_texture_scale
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_texture_scale import load_predictor, texture_scale_ratios  # noqa: E402
from eval_default_model import zero_shot_cameras  # noqa: E402

#: texture families of world version 3 that no v3 training config uses (the eval draws only these)
HELDOUT_TEXTURES = ["bricks", "marble", "dots", "parquet"]
#: the v3 training families (configs indoor_v3_r18 and outdoor_v3_r18 exclude the held-out ones)
TRAIN_TEXTURES_V3 = ["plain", "checker", "stripes", "waves", "tiles", "planks", "noise", "grid"]

TARGETS = {"pinhole": (0.80, 0.15), "kb200": (0.70, 0.20), "mei_kitti360": (0.70, 0.20), "erp360": (0.70, 0.20),
           "outdoor_pinhole": (0.80, 0.15), "outdoor_mei": (0.70, 0.20), "outdoor_erp360": (0.70, 0.20)}


class RenderedSet:
    """``n`` rendered samples of world version 3 (a sequence of ``Sample``, rendered on access)."""

    def __init__(self, cameras: Sequence[Any], seed: int, n: int, kind: str, max_pitch_deg: float,
                 max_roll_deg: float, **world: Any) -> None:
        from dac_models.data.render.cache import view_seed

        self.cameras, self.seed, self.n, self.kind, self.world = list(cameras), seed, n, kind, world
        self.pitch, self.roll = math.radians(max_pitch_deg), math.radians(max_roll_deg)
        self.seeds = [view_seed(seed, i) for i in range(n)]

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> Any:
        from dac_models.data.render import render_view

        if not 0 <= i < self.n:
            raise IndexError(i)
        cam = self.cameras[i % len(self.cameras)]
        return render_view(cam, self.seeds[i], kind=self.kind, world_version=3, max_pitch=self.pitch,
                           max_roll=self.roll, **self.world).sample

    def specs(self) -> List[Dict[str, Any]]:
        return [{"camera": self.cameras[i % len(self.cameras)], "seed": s} for i, s in enumerate(self.seeds)]


def test_sets(views: int) -> Dict[str, RenderedSet]:
    """``name -> RenderedSet`` of the benchmark (deterministic)."""
    from dac_models.train import random_pinholes

    pins = random_pinholes(views, (240, 320), (50.0, 90.0), seed=5151)
    street_pins = random_pinholes(views, (240, 320), (40.0, 70.0), seed=5152)
    kb, mei, erp = zero_shot_cameras()
    indoor: Dict[str, Any] = dict(n=views, kind="indoor", max_pitch_deg=20.0, max_roll_deg=5.0,
                                  textures=HELDOUT_TEXTURES)
    street: Dict[str, Any] = dict(n=views, kind="outdoor", max_pitch_deg=10.0, max_roll_deg=5.0,
                                  textures=HELDOUT_TEXTURES)
    return {
        "pinhole": RenderedSet(pins, 2001, **indoor),
        "kb200": RenderedSet([kb], 2002, **indoor),
        "mei_kitti360": RenderedSet([mei], 2003, **indoor),
        "erp360": RenderedSet([erp], 2004, **indoor),
        "outdoor_pinhole": RenderedSet(street_pins, 2005, **street),
        "outdoor_mei": RenderedSet([mei], 2006, **street),
        "outdoor_erp360": RenderedSet([erp], 2007, **street),
    }


def _check_unseen(sets: Dict[str, RenderedSet], cache: str) -> int:
    import numpy as np

    from dac_models.data.datasets.synthetic import SyntheticCacheDataset

    name, _, views = cache.partition(":")
    train = set(np.asarray(SyntheticCacheDataset(name, length=int(views) if views else None).scene_seeds()).tolist())
    return sum(s in train for ds in sets.values() for s in ds.seeds)


def _baseline(run_dir: str, threads: int) -> Any:
    import torch
    from dac_experiment import PerspectivePredictor

    from dac_models.evaluate import Metric3DBaseline

    torch.set_num_threads(int(threads))
    p = PerspectivePredictor(Path(run_dir))
    return Metric3DBaseline(p, f_cano=p.f_cano, erp_height=int(p.model.config.erp_height))


def _verdict(name: str, d1: float, rel: float) -> str:
    t = TARGETS.get(name)
    if t is None:
        return "–"
    ok = d1 >= t[0] and rel <= t[1]
    return f"≥ {t[0]:.2f} / ≤ {t[1]:.2f} ({'met' if ok else 'not met'})"


def _groups(paths: Sequence[str]) -> Dict[str, Dict[str, Dict[str, List[float]]]]:
    """``{method: {set: {metric: [value per seed]}}}`` of several ``--json`` results."""
    import re

    groups: Dict[str, Dict[str, Dict[str, List[float]]]] = {}
    for p in paths:
        res = json.loads(Path(p).read_text(encoding="utf-8"))
        method = re.sub(r"_s\d+$", "", Path(str(res["weights"]).rstrip("/")).name)
        sets = groups.setdefault(method, {})
        for r in res["rows"]:
            for k in ("d1", "abs_rel"):
                sets.setdefault(r["set"], {}).setdefault(k, []).append(float(r[k]))
        if res.get("texture_scale"):
            for k, v in res["texture_scale"]["median"].items():
                sets.setdefault("texture_scale", {}).setdefault(f"x{k}", []).append(float(v))
    return groups


def _mean_std(vals: Sequence[float]) -> Tuple[float, float]:
    import numpy as np

    return float(np.mean(vals)), float(np.std(vals, ddof=1)) if len(vals) > 1 else float("nan")


def _exceeds(vals: Sequence[float], ref: Sequence[float]) -> Tuple[float, Optional[bool]]:
    """``(mean - mean_ref, |difference| > 2 * the larger spread)``; ``None`` for the second when neither
    side has two seeds (no spread to compare with)."""
    import math

    (mean, std), (rmean, rstd) = _mean_std(vals), _mean_std(ref)
    spreads = [v for v in (std, rstd) if not math.isnan(v)]
    return mean - rmean, (abs(mean - rmean) > 2 * max(spreads)) if spreads else None


def summarise_wide(paths: Sequence[str], reference: str = "dac") -> str:
    """One row per method: ``mean ± std`` over seeds of every set's δ1 and AbsRel (and the texture-scale
    ratios); ``*`` marks a difference to ``reference`` larger than twice the larger of the two spreads."""
    groups = _groups(paths)
    cols = [(name, k) for name, metrics in groups.get(reference, next(iter(groups.values()))).items() for k in metrics]
    head = " | ".join(f"{n} {'δ1' if k == 'd1' else 'AbsRel' if k == 'abs_rel' else k}" for n, k in cols)
    lines = [f"| method | seeds | {head} |", "|---|---:|" + "---:|" * len(cols)]
    for method, sets in groups.items():
        cells = []
        for name, k in cols:
            vals = sets.get(name, {}).get(k)
            if not vals:
                cells.append("–")
                continue
            mean, std = _mean_std(vals)
            ref = groups.get(reference, {}).get(name, {}).get(k)
            mark = "*" if ref and method != reference and _exceeds(vals, ref)[1] else ""
            cells.append(f"{mean:.3f}{mark}" if len(vals) < 2 else f"{mean:.3f} ± {std:.3f}{mark}")  # one seed: no spread
        seeds = max(len(v) for m in sets.values() for v in m.values())
        lines.append(f"| {method} | {seeds} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summarise(paths: Sequence[str], reference: str = "dac") -> str:
    """Mean and spread over seeds of several ``--json`` results, and which differences exceed 2x the spread.

    A result's method is its weights folder name without a trailing ``_s<seed>`` (``runs/exp_w3/dac_s1`` ->
    ``dac``).  The spread is the sample standard deviation over seeds; a difference to ``reference``
    counts when ``|mean - mean_ref| > 2 * max(std, std_ref)``.
    """
    groups = _groups(paths)
    lines = ["| method | set | metric | seeds | mean | std | vs " + reference + " | > 2x spread |",
             "|---|---|---|---:|---:|---:|---:|---|"]
    for method, sets in groups.items():
        for name, metrics in sets.items():
            for k, vals in metrics.items():
                mean, std = _mean_std(vals)
                ref = groups.get(reference, {}).get(name, {}).get(k)
                diff, sig = "", ""
                if ref and method != reference:
                    d, big = _exceeds(vals, ref)
                    diff, sig = f"{d:+.3f}", "n/a (one seed)" if big is None else "yes" if big else "no"
                lines.append(f"| {method} | {name} | {k} | {len(vals)} | {mean:.3f} | {std:.3f} | {diff} | {sig} |")
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="default", help="'default', a .safetensors file or a training run folder")
    ap.add_argument("--ema", action="store_true", help="with a run folder: its EMA weights")
    ap.add_argument("--views", type=int, default=32)
    ap.add_argument("--sets", nargs="+", default=None, choices=[*TARGETS, "texture_scale", "outdoor_texture_scale"])
    ap.add_argument("--cache", nargs="+", default=None, metavar="NAME[:VIEWS]",
                    help="training view caches whose scene seeds the test seeds must avoid")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--perspective", action="store_true",
                    help="the run folder is a Metric3D-style baseline (exp_w3_persp): letterboxed input, canonical "
                         "focal, fisheye through an ERP patch (benchmarks/dac_experiment.py's predictor)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--summarise", nargs="+", default=None, metavar="JSON",
                    help="no evaluation: mean / spread over seeds of earlier --json results (the experiment's table)")
    args = ap.parse_args(argv)
    if args.summarise:
        print(summarise_wide(args.summarise) + "\n\n" + summarise(args.summarise))
        return 0
    from dac_models.evaluate import evaluate

    sets = test_sets(args.views)
    wanted = args.sets or [*TARGETS, "texture_scale"]
    for spec in args.cache or []:
        n = _check_unseen(sets, spec)
        print(f"test scene seeds also in the training cache {spec}: {n}", file=sys.stderr)
        if n:
            return 1
    dac = _baseline(args.weights, args.threads) if args.perspective else load_predictor(args.weights, args.ema,
                                                                                         args.threads)
    label = "metric3d" if args.perspective else dac.name
    rows: List[Dict[str, Any]] = []
    for name in (w for w in wanted if w in sets):
        ds, t0 = sets[name], time.perf_counter()
        m = evaluate(dac, ds, use_gravity=True, invalid_pred="clip", aggregation="pixels", method=label,
                     dataset_name=name).metrics
        rows.append({"set": name, "camera": type(ds.cameras[0]).__name__, "views": len(ds),
                     **{k: float(m[k]) for k in ("d1", "abs_rel", "rmse", "silog")},
                     "seconds": time.perf_counter() - t0})
        print(f"{name}: d1 {m['d1']:.3f} abs_rel {m['abs_rel']:.3f} ({rows[-1]['seconds']:.0f} s)", file=sys.stderr,
              flush=True)
    ratios: Dict[str, Any] = {}
    for key, base in (("texture_scale", "pinhole"), ("outdoor_texture_scale", "outdoor_pinhole")):
        if key in wanted:
            ds = sets[base]
            ratios[key] = texture_scale_ratios(dac, ds.specs(), (0.5, 2.0), kind=ds.kind, world_version=3,
                                               max_pitch_deg=math.degrees(ds.pitch), max_roll_deg=math.degrees(ds.roll),
                                               textures=HELDOUT_TEXTURES)
            ratios[key].pop("kept")
    print("| test set | camera | views | δ1 ↑ | AbsRel ↓ | RMSE [m] ↓ | SILog ↓ | target δ1 / AbsRel |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for r in rows:
        print(f"| {r['set']} | {r['camera']} | {r['views']} | {r['d1']:.3f} | {r['abs_rel']:.3f} | "
              f"{r['rmse']:.3f} | {r['silog']:.2f} | {_verdict(r['set'], r['d1'], r['abs_rel'])} |")
    for key, ratio in ratios.items():
        med = ratio["median"]
        ok = all(0.9 <= v <= 1.1 for v in med.values())
        print(f"| {key} ({'street ' if key.startswith('outdoor') else ''}pinhole views) | Pinhole | {args.views} | "
              f"x0.5: {med['0.5']:.3f} | x2: {med['2']:.3f} | | | [0.9, 1.1] ({'met' if ok else 'not met'}) |")
    if args.json:
        doc = {"weights": args.weights, "views": args.views, "rows": rows, "texture_scale": None, **ratios}
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
