"""Plumb-line self-calibration (issue 25 item 4): accuracy and speed of ``camgeo.self_calibrate``.

Synthetic Manhattan rooms (``camgeo.calib._room``: doors, windows, shelves, tiles, tilted pictures, a turned
rug, round clocks) are ray-cast through four circular fisheyes whose image ends at 95 degrees from the axis
(190-degree lenses, black outside), at random poses with a fixed seed (any yaw, pitch within +-23 degrees,
roll within +-6 degrees), a new room per view:

* Kannala-Brandt 512x512 (four distortion terms, like a calibrated 190-degree lens),
* Mei: the KITTI-360 fisheye (``camgeo.examples``: xi 2.21, k1, k2, tangential terms) scaled to 560x560,
* double sphere 512x512 (xi -0.2, alpha 0.6),
* unified (UCM) 512x512 (alpha 0.6).

Each view is calibrated from the true model with the focal length 10 % too long and 10 % too short (the
distortion terms at their true values, every one of them free), and from nothing but the image (``init=None``:
the image circle's equidistant lens with the default 180-degree field of view).  The table gives, over all
runs of a model, the largest error of the focal length at the principal point (``result.focal``, pixels per
radian: ``fx`` of Kannala-Brandt, ``fx / (1 + xi)`` of Mei and double sphere), of the model's own ``fx``,
and of the field of view (twice the incidence at the true image circle's radius), the median RMS of the
lines (pixels) and the median time per calibration (CPU time of the process and wall time; rendering not
counted).  The load average of the machine is printed before and after.

Run:  python benchmarks/bench_selfcal.py            (2 views per camera, ~1 min on 2 cores)
      python benchmarks/bench_selfcal.py --n 5
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings
from typing import Any, Dict, List

import numpy as np

HALF = math.radians(95.0)


def make_cameras() -> Dict[str, Any]:
    import camgeo
    from camgeo.examples import load_example

    f_kb = 240.0 / HALF  # the 95-degree ray 240 px from the centre (equidistant part)
    cams = {
        "KB 190 512x512": camgeo.KannalaBrandt(width=512, height=512, fx=f_kb, fy=f_kb, cx=257.3, cy=252.8,
                                               k1=0.004, k2=0.0007, k3=-0.002, k4=0.0002),
        "Mei KITTI-360 560x560": load_example("kitti360_mei").scaled(0.4),
        "DS 190 512x512": camgeo.DoubleSphere(width=512, height=512, fx=1.0, fy=1.0, cx=257.3, cy=252.8,
                                              xi=-0.2, alpha=0.6),
        "UCM 190 512x512": camgeo.UnifiedCamera(width=512, height=512, fx=1.0, fy=1.0, cx=257.3, cy=252.8,
                                                alpha=0.6),
    }
    for name in ("DS 190 512x512", "UCM 190 512x512"):  # the 95-degree ray 240 px from the centre
        c = cams[name]
        uv, _ = c.project(np.array([math.sin(HALF), 0.0, math.cos(HALF)]))
        f = 240.0 / (uv[0] - c.cx)
        cams[name] = c.replace(fx=f, fy=f)
    return cams


def load_average() -> str:
    """The 1-, 5- and 15-minute load averages (others may share the cores: timings need them beside)."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def fov_error_deg(true: Any, cam: Any) -> float:
    uv, _ = true.project(np.array([math.sin(HALF), 0.0, math.cos(HALF)]))
    ray, ok = cam.unproject(np.array([cam.cx + (uv[0] - true.cx), cam.cy]))
    return 2.0 * (math.degrees(math.acos(float(ray[2]))) - math.degrees(HALF)) if bool(ok) else float("nan")


def run(name: str, true: Any, n: int, seed: int) -> Dict[str, float]:
    from camgeo.calib._room import render_room
    from camgeo.calib.selfcal import focal_at_centre, self_calibrate

    rng = np.random.default_rng(seed)
    f_true = focal_at_centre(true)
    rows: List[Dict[str, float]] = []
    for v in range(n):
        img = render_room(true, seed=seed + v, yaw=rng.uniform(-math.pi, math.pi), pitch=rng.uniform(-0.4, 0.4),
                          roll=rng.uniform(-0.1, 0.1), max_angle=HALF)
        starts = [true.replace(fx=true.fx * s, fy=true.fy * s) for s in (1.1, 0.9)] + [None]
        for init in starts:
            t0, w0 = time.process_time(), time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = self_calibrate(img, model=true.model, init=init)
            dt, dw = time.process_time() - t0, time.perf_counter() - w0
            rows.append({"focal": 100 * (res.focal / f_true - 1), "fx": 100 * (res.camera.fx / true.fx - 1),
                         "fov": fov_error_deg(true, res.camera), "rms": res.rms, "lines": res.n_lines, "t": dt,
                         "wall": dw})
    return {
        "focal": max(abs(r["focal"]) for r in rows),
        "fx": max(abs(r["fx"]) for r in rows),
        "fov": max(abs(r["fov"]) for r in rows),
        "rms": float(np.median([r["rms"] for r in rows])),
        "lines": float(np.median([r["lines"] for r in rows])),
        "t": float(np.median([r["t"] for r in rows])),
        "wall": float(np.median([r["wall"] for r in rows])),
        "runs": len(rows),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2, help="views (rooms) per camera")
    ap.add_argument("--seed", type=int, default=100)
    args = ap.parse_args()
    print(f"{args.n} views per camera; starts: focal x1.1, x0.9 (true distortion, all free) and init=None")
    print(f"load average: {load_average()}\n")
    print("| camera | runs | focal err (max) | fx err (max) | FoV err (max) | rms px (median) | lines | CPU s "
          "| wall s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k, (name, cam) in enumerate(make_cameras().items()):
        r = run(name, cam, args.n, args.seed + 10 * k)
        print(f"| {name} | {r['runs']} | {r['focal']:.2f} % | {r['fx']:.2f} % | {r['fov']:.2f} deg | "
              f"{r['rms']:.3f} | {r['lines']:.0f} | {r['t']:.2f} | {r['wall']:.2f} |", flush=True)
    print(f"\nload average: {load_average()}")


if __name__ == "__main__":
    main()
