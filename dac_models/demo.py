"""``dac demo``: zero-shot metric depth on synthetic perspective, 200 deg fisheye and 360 scenes.

Needs no downloads: :mod:`dac_models.data.render` ray-casts one procedural scene per camera
(exact range ground truth), :class:`~dac_models.infer.DepthAnyCamera` predicts it with the
shipped default model (or ``--weights``/``--random-init``), and the demo writes

* ``demo.png`` -- per camera: input, ground truth, prediction, AbsRel map;
* ``metrics.json`` -- per camera: delta1, AbsRel, RMSE, ... (:func:`dac_models.metrics.compute_metrics`
  in the input image, ground truth below the scene's depth cap), camera, patch, scale factor;

and prints the metrics table.  Python use: :func:`demo_cameras`, :func:`run_demo_views`.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any, Dict, List, Tuple

import numpy as np

__all__ = ["SIZES", "demo_cameras", "run_demo_views", "write_figure", "run_demo"]

#: image height of the perspective (4:3) and fisheye (square) cameras and of the 360 ERP (2:1) per ``--size``.
SIZES: Dict[str, Tuple[int, int]] = {"small": (48, 48), "medium": (96, 96), "large": (192, 192)}
TABLE = ("d1", "abs_rel", "rmse", "silog")


def demo_cameras(size: str = "medium") -> List[Tuple[str, Any]]:
    """The demo cameras: ``[(label, camera), ...]`` -- pinhole 70 deg, KB 200 deg fisheye, 360 ERP.

    Args:
        size: ``"small"``, ``"medium"`` or ``"large"`` (see :data:`SIZES`).
    """
    import camgeo
    from camgeo.examples import load_example

    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    h, erp_h = SIZES[size]
    w = h * 4 // 3
    f = (w / 2) / math.tan(math.radians(70) / 2)
    pin = camgeo.Pinhole(width=w, height=h, fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2)
    kb = load_example("kb_fisheye_200")
    kb = kb.scaled(h / kb.height)
    return [("perspective 70 deg", pin), ("fisheye KB 200 deg", kb), ("360 ERP", camgeo.Equirectangular.full(erp_h))]


def run_demo_views(predictor: Any, size: str = "medium", kind: str = "indoor", seed: int = 0,
                   max_pitch_deg: float = 15.0, max_roll_deg: float = 5.0) -> List[Dict[str, Any]]:
    """Render one scene per demo camera, predict it and score it.

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`.
        size: see :func:`demo_cameras`.
        kind: ``"indoor"`` or ``"outdoor"`` scenes.
        seed: scene seed (camera ``i`` uses ``seed + i``).
        max_pitch_deg: pitch range of the random poses (the pitch is given to the predictor).
        max_roll_deg: roll range of the random poses.

    Returns:
        One dict per camera: ``label``, ``camera``, ``view`` (the render), ``pred``,
        ``metrics``, ``abs_rel_map`` and ``eval_mask``.
    """
    from .data.render import render_view
    from .metrics import compute_metrics

    out = []
    for i, (label, cam) in enumerate(demo_cameras(size)):
        view = render_view(cam, seed=seed + i, kind=kind, max_pitch=math.radians(max_pitch_deg),
                           max_roll=math.radians(max_roll_deg))
        s = view.sample
        pred = predictor.predict(view.image, cam, pitch=s.pitch, roll=s.roll)
        cap = float(s.depth_cap)
        mask = view.valid & pred.valid & (view.depth > 0.01) & (view.depth < cap)
        if not mask.any():
            raise ValueError(f"demo camera {label!r}: no pixel has both ground truth and a prediction")
        m = compute_metrics(pred.range, view.depth, mask, max_depth=cap)
        rel = np.full(view.depth.shape, np.nan, dtype=np.float32)
        rel[mask] = np.abs(pred.range[mask] - view.depth[mask]) / view.depth[mask]
        out.append({"label": label, "camera": cam, "view": view, "pred": pred, "metrics": m,
                    "abs_rel_map": rel, "eval_mask": mask, "pitch": s.pitch, "roll": s.roll})
    return out


def write_figure(results: List[Dict[str, Any]], path: Path, title: str) -> None:
    """The demo figure: one row per camera (input, ground truth, prediction, AbsRel map)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(results)
    fig = Figure(figsize=(13, 2.9 * n + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 4, squeeze=False)
    for row, r in zip(axes, results):
        gt, gv = r["view"].depth, r["view"].valid
        pr, pv = r["pred"].range, r["pred"].valid
        vals = gt[gv & (gt > 0)]
        lo, hi = (float(np.percentile(vals, 2)), float(np.percentile(vals, 98))) if vals.size else (0.0, 1.0)
        m = r["metrics"]
        panels = [
            (r["view"].image, f"{r['label']}  (pitch {math.degrees(r['pitch']):.0f} deg)", None),
            (np.ma.masked_where(~gv, gt), "ground truth range [m]", dict(cmap="turbo_r", vmin=lo, vmax=hi)),
            (np.ma.masked_where(~pv, pr), f"prediction  (scale x{r['pred'].scale_factor:.3g})",
             dict(cmap="turbo_r", vmin=lo, vmax=hi)),
            (np.ma.masked_invalid(r["abs_rel_map"]), f"AbsRel {m['abs_rel']:.3f}   d1 {m['d1']:.3f}",
             dict(cmap="magma", vmin=0.0, vmax=0.5)),
        ]
        for ax, (img, name, kw) in zip(row, panels):
            im = ax.imshow(img, **(kw or {}))
            ax.set_title(name, fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
            if kw is not None:
                fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
    fig.suptitle(title, fontsize=11, color="red" if "UNTRAINED" in title else "black")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(str(path), dpi=90)


def _table(results: List[Dict[str, Any]]) -> str:
    head = f"{'camera':<22}" + "".join(f"{k:>10}" for k in TABLE) + f"{'patch':>11}{'scale':>8}"
    lines = [head, "-" * len(head)]
    for r in results:
        p = r["pred"].patch
        lines.append(f"{r['label']:<22}" + "".join(f"{r['metrics'][k]:>10.4f}" for k in TABLE)
                     + f"{p.height:>5}x{p.width:<5}{r['pred'].scale_factor:>8.3f}")
    return "\n".join(lines)


def run_demo(predictor: Any, untrained: bool = False, *, size: str = "medium", kind: str = "indoor", seed: int = 0,
             output: Any = "dac_demo") -> Dict[str, Any]:
    """``dac demo``: render, predict and score the demo scenes; write the figure and ``metrics.json``.

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`.
        untrained: the predictor's model is randomly initialised (the figure and the output say so).
        size: see :func:`demo_cameras`.
        kind: ``"indoor"`` or ``"outdoor"`` scenes.
        seed: scene seed.
        output: output directory.

    Returns:
        The metrics document written to ``<output>/metrics.json``.
    """
    from .checkpoint import DEFAULT_MODEL_NAME

    dac = predictor
    results = run_demo_views(dac, size=size, kind=kind, seed=seed)
    if untrained:
        label = f"{dac.name} (UNTRAINED: random init)"
    elif dac.source == "default":
        label = f"{DEFAULT_MODEL_NAME} (shipped default model)"
    else:
        label = f"{dac.name} ({dac.source})"
    title = f"Depth Any Camera demo -- {label} -- synthetic {kind} scenes, zero-shot on fisheye / 360"
    out = Path(output)
    write_figure(results, out / "demo.png", title)
    doc = {
        "model": dac.name, "weights": None if untrained else dac.source, "untrained": untrained,
        "size": size, "kind": kind, "seed": seed, "depth": "range (m)",
        "cameras": {r["label"]: {
            "metrics": r["metrics"], "camera": r["camera"].to_dict(), "pitch_deg": math.degrees(r["pitch"]),
            "roll_deg": math.degrees(r["roll"]), "patch_hw": [r["pred"].patch.height, r["pred"].patch.width],
            "scale_factor": r["pred"].scale_factor, "evaluated_pixels": int(r["eval_mask"].sum()),
        } for r in results},
    }
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    if untrained:
        print("WARNING: randomly initialised model (UNTRAINED) -- these numbers show the pipeline, not DAC.",
              file=sys.stderr)
    print(f"Depth Any Camera demo: {label}")
    print(_table(results))
    print(f"wrote {out / 'demo.png'} and {out / 'metrics.json'}")
    return doc
