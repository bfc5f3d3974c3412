"""Gravity from straight lines (issue 25 item 4): accuracy and speed of ``camgeo.estimate_gravity``.

Synthetic Manhattan rooms (``camgeo.calib._room``: doors, windows, shelves, tiles, tilted pictures, a turned
rug) are ray-cast through four cameras -- a pinhole 640x480 (NYU-like), a Kannala-Brandt 190-degree fisheye
640x640, a Mei fisheye 560x560 (KITTI-360-like) and an ERP panorama 1024x512 -- at random poses with a fixed
seed: pitch uniform in +-30 degrees, roll in +-6 degrees, any yaw, a new room per view.  The table gives the
angular error of the up vector (median, 90th percentile, worst), the mean confidence, and the time per
megapixel of the image (CPU time of the process, and wall time; rendering not counted).

``--degraded`` adds harder views (smaller images, sensor noise, fewer lines) and prints how the confidence
compares with the errors (the share of views within 2 degrees in each confidence bin): the calibration of
``GravityEstimate.confidence``.

Run:  python benchmarks/bench_gravity.py              (20 views per camera, ~1-2 min on 2 cores)
      python benchmarks/bench_gravity.py --n 5
      python benchmarks/bench_gravity.py --degraded --n 12   (the confidence table of docs/geometry/gravity.md)
"""

from __future__ import annotations

import argparse
import math
import os
import time
from typing import Any, Dict, List, Tuple

import numpy as np

DEG = math.pi / 180.0


def make_cameras() -> Dict[str, Tuple[Any, Any]]:
    """name -> (camera, black outside this angle from the axis or None)."""
    import camgeo
    from camgeo.examples import load_example

    f_kb = 320 / (95 * DEG)  # equidistant: the 95-degree ray on the inscribed circle
    return {
        "pinhole 640x480": (load_example("nyu_pinhole"), None),
        "KB 190 640x640": (camgeo.KannalaBrandt(640, 640, fx=f_kb, fy=f_kb, cx=319.5, cy=319.5, k1=0.01,
                                                k2=-0.002, k3=0.0, k4=0.0), 95 * DEG),
        "Mei 560x560": (load_example("kitti360_mei").scaled(0.4), None),
        "ERP 1024x512": (load_example("erp_full").scaled(0.5), None),
    }


def load_average() -> str:
    """The 1-, 5- and 15-minute load averages (others may share the cores: timings need them beside)."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, float(a @ b))))


def run_views(cam: Any, max_angle: Any, n: int, seed: int, noise: float = 0.0,
              supersample: int = 2) -> List[Dict[str, float]]:
    from camgeo import EstimationError
    from camgeo.calib._room import render_room_scene
    from camgeo.calib.gravity import estimate_gravity

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        p, r, y = rng.uniform(-30, 30) * DEG, rng.uniform(-6, 6) * DEG, rng.uniform(-180, 180) * DEG
        scene = render_room_scene(cam, pitch=p, roll=r, yaw=y, seed=seed * 1000 + i, max_angle=max_angle,
                                  noise=noise, supersample=supersample)
        c0, w0 = time.process_time(), time.perf_counter()
        try:
            est = estimate_gravity(scene.image, cam)
        except EstimationError:
            out.append({"err": math.inf, "conf": 0.0, "cpu": math.nan, "wall": math.nan})
            continue
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        mp = cam.width * cam.height / 1e6
        out.append({"err": _angle(est.up, scene.up), "conf": est.confidence, "cpu": cpu / mp, "wall": wall / mp,
                    "dpitch": math.degrees(est.pitch - p), "droll": math.degrees(est.roll - r)})
    return out


def table(results: Dict[str, List[Dict[str, float]]]) -> str:
    head = ("| camera | views | failed | median error (deg) | p90 error (deg) | worst (deg) | mean confidence "
            "| s/MP CPU | s/MP wall |")
    lines = [head, "|" + "---|" * 9]
    for name, rows in results.items():
        err = np.array([r["err"] for r in rows])
        ok = np.isfinite(err)
        cpu = np.nanmedian([r["cpu"] for r in rows]) if ok.any() else math.nan
        wall = np.nanmedian([r["wall"] for r in rows]) if ok.any() else math.nan
        e = err[ok] if ok.any() else np.array([math.nan])
        lines.append(f"| {name} | {len(rows)} | {int((~ok).sum())} | {np.median(err):.3f} | "
                     f"{np.percentile(err, 90):.3f} | {e.max():.3f} | {np.mean([r['conf'] for r in rows]):.3f} | "
                     f"{cpu:.3f} | {wall:.3f} |")
    return "\n".join(lines)


def calibration(rows: List[Dict[str, float]]) -> str:
    conf = np.array([r["conf"] for r in rows])
    good = np.array([r["err"] < 2.0 for r in rows])
    lines = ["| confidence | views | share within 2 deg |", "|---|---|---|"]
    for lo, hi in ((0.0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 0.95), (0.95, 1.01)):
        m = (conf >= lo) & (conf < hi)
        share = f"{good[m].mean():.2f}" if m.any() else "-"
        lines.append(f"| {lo:.2f}-{min(hi, 1.0):.2f} | {int(m.sum())} | {share} |")
    return "\n".join(lines)


def degraded_views(n: int, seed: int) -> List[Dict[str, float]]:
    """Harder views: small images (0.25-0.5 of the cameras above) with noise of 0-25 grey levels."""
    rng = np.random.default_rng(seed + 7)
    rows: List[Dict[str, float]] = []
    for k, (cam, max_angle) in enumerate(make_cameras().values()):
        for i in range(n):
            s = float(rng.uniform(0.2, 0.5))
            try:
                rows += run_views(cam.scaled(s), max_angle, 1, seed + 100 * k + i, noise=float(rng.uniform(0, 25)),
                                  supersample=1)
            except ValueError:
                continue
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20, help="views per camera (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--degraded", action="store_true", help="also the confidence calibration on harder views")
    args = ap.parse_args()
    import cv2

    load0 = load_average()
    results = {name: run_views(cam, ma, args.n, args.seed) for name, (cam, ma) in make_cameras().items()}
    print(f"cv2 threads: {cv2.getNumThreads()}; load average {load0} before, {load_average()} after")
    print(table(results))
    if args.degraded:
        rows = degraded_views(args.n, args.seed)
        print()
        print(f"degraded views: {len(rows)}")
        print(calibration(rows))


if __name__ == "__main__":
    main()
