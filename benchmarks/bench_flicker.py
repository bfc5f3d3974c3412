"""Flicker of metric scale along a sequence: ``predict_video`` with the scale stabiliser (default) and per frame.

    python benchmarks/bench_flicker.py                         # 2 motions x 2 cameras x 90 frames, ~ minutes
    python benchmarks/bench_flicker.py --frames 40 --plot ''   # quicker, no plot

Sequences come from the project's renderer (``dac_models.data.render``): a furnished room, a camera
at 0.8-1.5 m height moving through it with exact range ground truth, seen through a pinhole
(72 degrees across) and a Kannala-Brandt fisheye (about 190 degrees), 240x320.  Two motions:

* ``walk``: a straight walk across the room with the head swaying (+-14 degrees of yaw, a little pitch);
* ``turn``: an arc around the room's middle, the heading turning 110-180 degrees over the sequence.

Each sequence runs through the shipped default model (``DepthAnyCamera("default")``) twice with the
public API: ``predict_video(..., temporal=True)`` and ``temporal=False``.  The table gives the flicker
(:func:`dac_models.infer.temporal.flicker`: the standard deviation over frames of
``log(median predicted / true range)``), its ratio, the frame-to-frame part of it (the standard deviation of
consecutive differences over sqrt(2): what a viewer sees as flicker) and the mean per-frame delta1
(``max(p/g, g/p) < 1.25``).
``--plot`` writes the per-frame log ratios of both modes for every sequence.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from typing import Any, Dict, List, Tuple

import numpy as np

import camgeo
from dac_models.data.render import Pose, render, sample_scene
from dac_models.infer.temporal import flicker, log_scale_ratios

H, W = 240, 320
CAMERAS = {
    "pinhole": camgeo.Pinhole(width=W, height=H, fx=220, fy=220, cx=159.5, cy=119.5),
    "kb": camgeo.KannalaBrandt(width=W, height=H, fx=100, fy=100, cx=159.5, cy=119.5, k1=0.02, k2=-0.003),
}


def walk(scene: Any, n: int, g: np.random.Generator) -> List[Pose]:
    """A straight walk between two free points of the room, the heading swaying about its direction."""
    lo, hi = scene.room
    for _ in range(500):
        a, b = lo + (hi - lo) * g.uniform(0.2, 0.8, 3), lo + (hi - lo) * g.uniform(0.2, 0.8, 3)
        a[1] = b[1] = hi[1] - g.uniform(0.8, 1.5)
        if np.linalg.norm((b - a)[[0, 2]]) < 0.4 * np.linalg.norm((hi - lo)[[0, 2]]):
            continue
        s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n))
        pos = a + s[:, None] * (b - a)
        if np.all(scene.signed_distance(pos) > 0.3):
            k = np.arange(n) / n
            yaw = math.atan2(*(b - a)[[0, 2]]) + 0.25 * np.sin(3 * np.pi * k)
            pitch = -0.1 + 0.05 * np.sin(4 * np.pi * k)
            return [Pose.from_angles(p, float(y), float(q)) for p, y, q in zip(pos, yaw, pitch)]
    raise RuntimeError("no free walk in this room")


def turn(scene: Any, n: int, g: np.random.Generator) -> List[Pose]:
    """An arc about the room's middle, the camera looking along it (plus a sway) while it turns."""
    lo, hi = scene.room
    c = (lo + hi) / 2
    for _ in range(500):
        ax, az = (hi[0] - lo[0]) * g.uniform(0.15, 0.3), (hi[2] - lo[2]) * g.uniform(0.15, 0.3)
        t = g.uniform(0, 2 * np.pi) + np.linspace(0, g.uniform(0.6, 1.0) * np.pi, n)
        pos = np.stack([c[0] + ax * np.cos(t), np.full(n, hi[1] - g.uniform(0.8, 1.5)), c[2] + az * np.sin(t)], -1)
        if np.all(scene.signed_distance(pos) > 0.3):
            yaw, pitch = t + np.pi / 2 + 0.4 * np.sin(2 * t), 0.1 * np.sin(3 * t)
            return [Pose.from_angles(p, float(y), float(q)) for p, y, q in zip(pos, yaw, pitch)]
    raise RuntimeError("no free arc in this room")


def delta1(pred: np.ndarray, gt: np.ndarray, ok: np.ndarray) -> float:
    r = np.maximum(pred[ok] / gt[ok], gt[ok] / pred[ok])
    return float((r < 1.25).mean())


def run_sequence(dac: Any, cam: Any, views: List[Any], pitch: float) -> Dict[str, Any]:
    images = [v.image for v in views]
    gt = np.stack([v.depth for v in views])
    out: Dict[str, Any] = {}
    for mode in (True, False):
        t0 = time.perf_counter()
        preds = list(dac.predict_video(iter(images), cam, pitch=pitch, temporal=mode))
        dt = (time.perf_counter() - t0) / len(images)
        ok = np.stack([v.valid & p.valid & (v.depth > 0.01) for v, p in zip(views, preds)])
        rng = np.stack([p.range for p in preds])
        out[mode] = {"flicker": flicker(rng, gt, ok), "ratios": log_scale_ratios(rng, gt, ok),
                     "delta1": float(np.mean([delta1(r, g, m) for r, g, m in zip(rng, gt, ok)])), "s_per_frame": dt,
                     "sources": [getattr(p, "temporal", None) and p.temporal.source for p in preds]}
    return out


def plot(results: Dict[Tuple[str, str], Dict[str, Any]], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted(results)
    fig, axes = plt.subplots(len(keys) // 2, 2, figsize=(10, 2.6 * (len(keys) // 2)), sharex=True, squeeze=False)
    for ax, key in zip(axes.ravel(), keys):
        r = results[key]
        ax.plot(r[False]["ratios"], color="tab:red", lw=1.2, label=f"per frame (flicker {r[False]['flicker']:.3f})")
        ax.plot(r[True]["ratios"], color="tab:blue", lw=1.6, label=f"stabilised (flicker {r[True]['flicker']:.3f})")
        ax.set_title(f"{key[0]}, {key[1]}", fontsize=10)
        ax.set_ylabel("log(median pred / true)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("frame")
    fig.tight_layout()
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=90, help="frames per sequence")
    ap.add_argument("--seed", type=int, default=1, help="room seed (the second motion uses seed + 1)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads")
    ap.add_argument("--plot", default="docs/images/flicker.png", help="plot path ('' for none)")
    args = ap.parse_args()
    import torch

    from dac_models.infer import DepthAnyCamera

    torch.set_num_threads(args.threads)
    dac = DepthAnyCamera("default", device="cpu", precision="fp32")
    results: Dict[Tuple[str, str], Dict[str, Any]] = {}
    for i, (motion, make) in enumerate((("walk", walk), ("turn", turn))):
        g = np.random.default_rng(args.seed + i)
        scene = sample_scene(g)
        poses = make(scene, args.frames, g)
        for name, cam in CAMERAS.items():
            views = [render(scene, cam, p) for p in poses]
            # the camera's pitch varies a little along the path: the network gets the sequence's mean
            results[(motion, name)] = run_sequence(dac, cam, views, float(np.mean([p.pitch for p in poses])))
    print(f"\n{args.frames} frames per sequence, {H}x{W}, default model, CPU ({os.cpu_count()} cores)\n")
    print("| motion | camera | flicker per frame | flicker stabilised | ratio | frame-to-frame per frame "
          "| frame-to-frame stabilised | delta1 per frame | delta1 stabilised | s/frame per frame | s/frame stabilised |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for (motion, name), r in results.items():
        off, on = r[False], r[True]
        f2f = [float(np.nanstd(np.diff(m["ratios"])) / math.sqrt(2)) for m in (off, on)]
        print(f"| {motion} | {name} | {off['flicker']:.4f} | {on['flicker']:.4f} | {on['flicker'] / off['flicker']:.2f} "
              f"| {f2f[0]:.4f} | {f2f[1]:.4f} | {off['delta1']:.4f} | {on['delta1']:.4f} | {off['s_per_frame']:.3f} "
              f"| {on['s_per_frame']:.3f} |")
    if args.plot:
        plot(results, args.plot)


if __name__ == "__main__":
    main()
