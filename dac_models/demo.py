"""``dac demo``: zero-shot metric depth on synthetic perspective, 200 deg fisheye and 360 scenes.

Needs no downloads: :mod:`dac_models.data.render` ray-casts one procedural scene per camera
(exact range ground truth), :class:`~dac_models.infer.DepthAnyCamera` predicts it with the
shipped default model (or ``--weights``/``--random-init``), and the demo writes

* ``demo.png`` -- per camera: input, ground truth, prediction, AbsRel map;
* ``metrics.json`` -- per camera: delta1, AbsRel, RMSE, ... (:func:`dac_models.metrics.compute_metrics`
  in the input image, ground truth below the scene's depth cap), camera, patch, scale factor;

and prints the metrics table.  ``dac demo --outdoor``: street scenes (world version 3) seen by a
pinhole, KITTI-360's Mei fisheye and a 360 ERP, predicted by the shipped outdoor model
``dac_outdoor_synthetic``.  Python use: :func:`demo_cameras`, :func:`run_demo_views`.

``dac demo --image IMG --camera CAM [--depth GT]`` runs the same on the user's own image
instead (:func:`run_on_image`): the prediction, and -- with ground truth -- the metrics.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["SIZES", "demo_cameras", "run_demo_views", "write_figure", "run_demo", "run_on_image"]

#: image height of the perspective (4:3) and fisheye (square) cameras and of the 360 ERP (2:1) per ``--size``.
SIZES: Dict[str, Tuple[int, int]] = {"small": (48, 48), "medium": (240, 256), "large": (480, 512)}
TABLE = ("d1", "abs_rel", "rmse", "silog")


def demo_cameras(size: str = "medium", kind: str = "indoor") -> List[Tuple[str, CameraModel]]:
    """The demo cameras: ``[(label, camera), ...]``.

    Indoors: pinhole 70 deg across, KB 200 deg fisheye, 360 ERP.  Outdoors (what the outdoor
    model is trained and tested on): pinhole 55 deg high, KITTI-360's Mei fisheye, 360 ERP.

    Args:
        size: ``"small"``, ``"medium"`` or ``"large"`` (see :data:`SIZES`).
        kind: ``"indoor"`` or ``"outdoor"``.
    """
    import camgeo
    from camgeo.examples import load_example

    if size not in SIZES:
        raise ValueError(f"size must be one of {sorted(SIZES)}, got {size!r}")
    if kind not in ("indoor", "outdoor"):
        raise ValueError(f"kind must be 'indoor' or 'outdoor', got {kind!r}")
    h, erp_h = SIZES[size]
    w = h * 4 // 3
    if kind == "outdoor":  # a vertical FoV inside the street training range (40-70 deg)
        f = (h / 2) / math.tan(math.radians(55) / 2)
    else:  # 70 deg across
        f = (w / 2) / math.tan(math.radians(70) / 2)
    pin = camgeo.Pinhole(width=w, height=h, fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2)
    erp = ("360 ERP", camgeo.Equirectangular.full(erp_h))
    if kind == "outdoor":
        mei = load_example("kitti360_mei")
        return [("perspective 55 deg vert.", pin), ("fisheye Mei KITTI-360", mei.scaled(h / mei.height)), erp]
    kb = load_example("kb_fisheye_200")
    kb = kb.scaled(h / kb.height)
    return [("perspective 70 deg", pin), ("fisheye KB 200 deg", kb), erp]


def run_demo_views(predictor: Any, size: str = "medium", kind: str = "indoor", seed: int = 0,
                   max_pitch_deg: Optional[float] = None, max_roll_deg: float = 5.0) -> List[Dict[str, Any]]:
    """Render one scene per demo camera, predict it and score it.

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`.
        size: see :func:`demo_cameras`.
        kind: ``"indoor"`` scenes (world version 2, what the default model's demo numbers are
            measured on) or ``"outdoor"`` (the streets of world version 3, the outdoor model's).
        seed: scene seed (camera ``i`` uses ``seed + i``).
        max_pitch_deg: pitch range of the random poses (the pitch is given to the predictor);
            default 15 indoors, 10 outdoors (the street cameras' range).
        max_roll_deg: roll range of the random poses.

    Returns:
        One dict per camera: ``label``, ``camera``, ``view`` (the render), ``pred``,
        ``metrics``, ``abs_rel_map`` and ``eval_mask``.
    """
    from .data.render import render_view

    out = []
    if max_pitch_deg is None:
        max_pitch_deg = 15.0 if kind == "indoor" else 10.0
    for i, (label, cam) in enumerate(demo_cameras(size, kind)):
        view = render_view(cam, seed=seed + i, kind=kind, max_pitch=math.radians(max_pitch_deg),
                           max_roll=math.radians(max_roll_deg), world_version=2 if kind == "indoor" else 3)
        s = view.sample
        pred = predictor.predict(view.image, cam, pitch=s.pitch, roll=s.roll)
        m, mask, rel = _score(pred, view.depth, view.valid, float(s.depth_cap))
        if not m:
            raise ValueError(f"demo camera {label!r}: no pixel has both ground truth and a prediction")
        out.append({"label": label, "camera": cam, "view": view, "pred": pred, "metrics": m,
                    "abs_rel_map": rel, "eval_mask": mask, "pitch": s.pitch, "roll": s.roll})
    return out


#: The footnote of the figures: what the prediction panels' "res. scale" is (checked against the pipeline in
#: :mod:`dac_models.infer`: ``DepthPrediction.scale_factor = forward ERP height / canonical ERP height``).
SCALE_NOTE = ("* res. scale: the image was warped into an ERP patch at this fraction of the model's canonical (training) "
              "ERP resolution, and the network's output was multiplied by it to give metres (DAC's pred_scale_factor: "
              "a coarser patch makes everything look farther away).")


def _draw(rows: List[List[Tuple[Any, str, Any]]], path: Path, title: str, note: str = SCALE_NOTE) -> None:
    """A figure of rows of ``(image, title, imshow kwargs or None)`` panels, with ``note`` below them."""
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n, m = len(rows), max(len(r) for r in rows)
    lines = textwrap.wrap(note, width=max(40, int(3.25 * m * 15))) if note else []
    note_h = 0.16 * len(lines) + (0.1 if lines else 0.0)  # inches
    height = 2.9 * n + 0.6 + note_h
    fig = Figure(figsize=(3.25 * m, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, m, squeeze=False)
    for row_axes, panels in zip(axes, rows):
        for ax in row_axes[len(panels):]:
            ax.set_axis_off()
        for ax, (img, name, kw) in zip(row_axes, panels):
            im = ax.imshow(img, **(kw or {}))
            ax.set_title(name, fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
            if kw is not None:
                fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
    fig.suptitle(title, fontsize=11, color="red" if "UNTRAINED" in title else "black")
    if lines:
        fig.text(0.01, 0.05 / height, "\n".join(lines), fontsize=7.5, va="bottom", ha="left", color="0.25")
    fig.tight_layout(rect=(0, note_h / height, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(str(path), dpi=90)


def _depth_panels(gt: Any, gv: Any, pred: Any, metrics: Any, abs_rel: Any) -> List[Tuple[Any, str, Any]]:
    """Ground truth, prediction and AbsRel panels (ground truth ``None``: the prediction alone)."""
    pr, pv = pred.range, pred.valid
    vals = gt[gv & (gt > 0)] if gt is not None else pr[pv]
    lo, hi = (float(np.percentile(vals, 2)), float(np.percentile(vals, 98))) if vals.size else (0.0, 1.0)
    scale = dict(cmap="turbo_r", vmin=lo, vmax=hi)
    out = [(np.ma.masked_where(~pv, pr), f"prediction range [m]  (res. scale {pred.scale_factor:.3g}*)", scale)]
    if gt is not None:
        out.insert(0, (np.ma.masked_where(~gv, gt), "ground truth range [m]", scale))
        out.append((np.ma.masked_invalid(abs_rel), f"AbsRel {metrics['abs_rel']:.3f}   d1 {metrics['d1']:.3f}",
                    dict(cmap="magma", vmin=0.0, vmax=0.5)))
    return out


def write_figure(results: List[Dict[str, Any]], path: Path, title: str) -> None:
    """The demo figure: one row per camera (input, ground truth, prediction, AbsRel map)."""
    rows = []
    for r in results:
        head = (r["view"].image, f"{r['label']}  (pitch {math.degrees(r['pitch']):.0f} deg)", None)
        rows.append([head, *_depth_panels(r["view"].depth, r["view"].valid, r["pred"], r["metrics"],
                                          r["abs_rel_map"])])
    _draw(rows, path, title)


def _score(pred: Any, gt: np.ndarray, gt_valid: np.ndarray, cap: float) -> Tuple[Dict[str, float], Any, Any]:
    """Metrics of a prediction against range ground truth (``gt > 0.01`` and ``< cap``), and the AbsRel map."""
    from .metrics import compute_metrics

    mask = gt_valid & pred.valid & (gt > 0.01) & (gt < cap)
    if not mask.any():
        return {}, mask, None
    rel = np.full(gt.shape, np.nan, dtype=np.float32)
    rel[mask] = np.abs(pred.range[mask] - gt[mask]) / gt[mask]
    return compute_metrics(pred.range, gt, mask, max_depth=cap), mask, rel


def run_on_image(predictor: Any, image: Any, camera: CameraModel, *, depth: Any = None, depth_scale: float = 1000.0,
                 depth_kind: str = "z", pitch: float = 0.0, roll: float = 0.0, max_depth: Any = None,
                 output: Any = "dac_demo", label: str = "") -> Dict[str, Any]:
    """``dac demo --image``: predict the user's own image; score it when ground truth is given.

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`.
        image: image file (or ``(H, W, 3)`` array) of ``camera``.
        camera: its ``camgeo`` camera.
        depth: optional ground-truth depth file (16-bit ``.png`` in ``1/depth_scale`` m, or
            ``.npy``/``.npz`` in metres; 0 = no depth) or array of the image's size.
        depth_scale: PNG units per metre (1000: millimetres; KITTI: 256).
        depth_kind: ``"z"`` (z-buffer, what most sensors store; converted to range with the
            camera's rays) or ``"range"``.
        pitch: camera pitch up, radians.
        roll: camera roll, radians.
        max_depth: metres above which ground truth is ignored (default: the model's
            ``depth_range`` maximum).
        output: output directory (``demo.png``, ``metrics.json``, ``<stem>_range.npy``).
        label: the model's label in the figure title.

    Returns:
        The document written to ``metrics.json`` (``metrics`` is ``None`` without ground truth).
    """
    import camgeo

    from .data.io import read_depth_array
    from .infer import load_image

    if depth_kind not in ("z", "range"):
        raise ValueError(f"depth_kind must be 'z' or 'range', got {depth_kind!r}")
    stem = Path(image).stem if isinstance(image, (str, Path)) else "image"
    rgb = load_image(image) if isinstance(image, (str, Path)) else np.asarray(image)
    pred = predictor.predict(rgb, camera, pitch=pitch, roll=roll)
    metrics = mask = rel = gt = gv = None
    if depth is not None:
        raw = read_depth_array(depth, scale=depth_scale) if isinstance(depth, (str, Path)) else \
            np.asarray(depth, dtype=np.float32)
        if raw.shape != (camera.height, camera.width):
            raise ValueError(f"ground truth {depth!s:.80} is {raw.shape[1]}x{raw.shape[0]} but the camera is "
                             f"{camera.width}x{camera.height} (WxH)")
        if depth_kind == "z":
            gt, gv = camgeo.z_to_range(raw, camera)
        else:
            gt, gv = raw, np.isfinite(raw) & (raw > 0)
        gt, gv = np.asarray(gt, np.float32), np.asarray(gv, bool)
        cap = float(max_depth) if max_depth is not None else float(predictor.config.depth_range[1])
        metrics, mask, rel = _score(pred, gt, gv, cap)
        if not metrics:
            raise ValueError(f"ground truth {depth!s:.80}: no pixel has both a valid depth in (0.01, {cap:g}) m "
                             "and a prediction (wrong --depth-scale or --depth-kind?)")
    out = Path(output)
    title = f"Depth Any Camera -- {label or predictor.name} -- {stem} ({camera.model}, zero-shot)"
    _draw([[(rgb, f"{stem}  (pitch {math.degrees(pred.pitch):.0f} deg)", None),
            *_depth_panels(gt, gv, pred, metrics, rel)]], out / "demo.png", title)
    np.save(out / f"{stem}_range.npy", np.where(pred.valid, pred.range, np.nan).astype(np.float32))
    doc = {"model": predictor.name, "weights": predictor.source, "image": str(image) if stem != "image" else None,
           "camera": camera.to_dict(), "pitch_deg": math.degrees(pred.pitch), "roll_deg": math.degrees(pred.roll),
           "patch_hw": [pred.patch.height, pred.patch.width], "scale_factor": pred.scale_factor, "depth": "range (m)",
           "ground_truth": None if depth is None else {"file": str(depth) if isinstance(depth, (str, Path)) else None,
                                                       "kind": depth_kind, "scale": depth_scale},
           "metrics": metrics, "evaluated_pixels": None if mask is None else int(mask.sum()),
           "weights_info": predictor.load_info.to_dict() if getattr(predictor, "load_info", None) else None}
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    print(title)
    if metrics:
        print("  ".join(f"{k} {metrics[k]:.4f}" for k in TABLE) + f"  ({doc['evaluated_pixels']} pixels)")
    print(f"wrote {out / 'demo.png'}, {out / 'metrics.json'} and {out / (stem + '_range.npy')}")
    return doc


def _table(results: List[Dict[str, Any]]) -> str:
    head = f"{'camera':<22}" + "".join(f"{k:>10}" for k in TABLE) + f"{'patch':>11}{'res.scale*':>11}"
    lines = [head, "-" * len(head)]
    for r in results:
        p = r["pred"].patch
        lines.append(f"{r['label']:<22}" + "".join(f"{r['metrics'][k]:>10.4f}" for k in TABLE)
                     + f"{p.height:>5}x{p.width:<5}{r['pred'].scale_factor:>11.3f}")
    return "\n".join(lines + [SCALE_NOTE])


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
    from .weights.checkpoint import SHIPPED_MODELS, shipped_model_name

    dac = predictor
    results = run_demo_views(dac, size=size, kind=kind, seed=seed)
    stem = shipped_model_name(dac.source)
    if untrained:
        label = f"{dac.name} (UNTRAINED: random init)"
    elif stem is not None:
        which = next(k for k, v in SHIPPED_MODELS.items() if v == stem)  # named by its stem too: "default" etc.
        label = f"{stem} (shipped {which} model)"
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
