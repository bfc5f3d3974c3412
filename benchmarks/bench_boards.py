"""Board detection (issue 24 item 2): corner accuracy against the truth and what the rectified views add.

Photos are rendered by ``camgeo.calib.synthetic.render_board`` (exact ray-traced board, 32 rays per edge
pixel, blur 0.5 px, noise 1 grey level) through three cameras -- a pinhole 480x360, a Kannala-Brandt
fisheye of 238 degrees and a Mei fisheye of 238 degrees, both 640x480 -- with the three boards of
``tests/test_calib_detect.py`` at random poses (fixed seed, tilt up to 30 degrees).  Each detected corner is
compared with the true pixel; a detected id the board does not show counts as an error.

``--off-axis`` renders boards 0-95 degrees off-axis in the Kannala-Brandt fisheye and counts the corners
found in the photo alone and with a nominal camera (focal 7 % off, centre 3 px off, no distortion), which
adds the rectified perspective views (``Board.detect(image, camera=...)``).

Run:  python benchmarks/bench_boards.py              (~30 s on 2 cores)
      python benchmarks/bench_boards.py --off-axis   (~40 s)
      python benchmarks/bench_boards.py --n 10
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Dict, List

import numpy as np


def setup() -> Dict[str, Any]:
    import camgeo
    from camgeo.calib.board import Board

    return {
        "cameras": {
            "pinhole 480x360": (camgeo.Pinhole(480, 360, fx=420, fy=420, cx=239.5, cy=179.5), 0.7),
            "KB 238deg 640x480": (camgeo.KannalaBrandt(640, 480, fx=140, fy=140, cx=319.5, cy=239.5, k1=0.03,
                                                       k2=-0.006, k3=0.001, k4=0.0), 0.3),
            "Mei 238deg 640x480": (camgeo.Mei(640, 480, fx=300, fy=300, cx=319.5, cy=239.5, xi=1.2, k1=-0.1,
                                              k2=0.01, p1=0.0, p2=0.0), 0.3),
        },
        "boards": {
            "chessboard 8x5": Board.chessboard(8, 5, 0.05),
            "charuco 6x4": Board.charuco(6, 4, 0.07, 0.052),
            "aprilgrid 4x3": Board.aprilgrid(4, 3, 0.07, 0.3),
        },
        "nominal": camgeo.KannalaBrandt(640, 480, fx=150, fy=150, cx=323, cy=237),
    }


def errors(det: Any, truth: Any) -> np.ndarray:
    common, ia, ib = np.intersect1d(det.ids, truth.ids, return_indices=True)
    if len(common) != len(det):
        raise AssertionError("detected ids that the board does not show")
    return np.linalg.norm(det.image_points[ia] - truth.image_points[ib], axis=1)  # type: ignore[no-any-return]


def accuracy(n: int) -> None:
    from camgeo.calib.synthetic import random_board_pose, render_board

    s = setup()
    print(f"{'camera':20s} {'board':16s} {'found':>11s} {'median px':>9s} {'p95 px':>7s} {'max px':>7s} {'detect s':>8s}")
    for cname, (cam, dist) in s["cameras"].items():
        for bname, b in s["boards"].items():
            rng = np.random.default_rng(0)
            errs: List[np.ndarray] = []
            found = total = 0
            spent = 0.0
            for k in range(n):
                R, t = random_board_pose(b, float(rng.uniform(0, 10 if cam.model == "pinhole" else 50)), dist, rng,
                                         max_tilt_deg=30, max_roll_deg=20)
                img, truth = render_board(b, cam, R, t, blur_px=0.5, noise=1.0, rng=k)
                t0 = time.perf_counter()
                det = b.detect(img)
                spent += time.perf_counter() - t0
                errs.append(errors(det, truth))
                found, total = found + len(det), total + len(truth)
            e = np.concatenate(errs) if errs else np.zeros(0)
            stats = (np.median(e), np.percentile(e, 95), e.max()) if len(e) else (np.nan,) * 3
            print(f"{cname:20s} {bname:16s} {found:5d}/{total:5d} {stats[0]:9.3f} {stats[1]:7.3f} {stats[2]:7.3f} "
                  f"{spent / n:8.3f}")


def off_axis(n: int) -> None:
    from camgeo.calib.synthetic import random_board_pose, render_board

    s = setup()
    cam, dist = s["cameras"]["KB 238deg 640x480"]
    print(f"{'board':16s} {'off-axis':>8s} {'visible':>7s} {'photo':>6s} {'+views':>6s} {'median px':>9s} "
          f"{'photo s':>7s} {'+views s':>8s}")
    for bname, b in s["boards"].items():
        for angle in (0, 30, 60, 80, 95):
            rng = np.random.default_rng(1)
            vis = plain = views = 0
            tp = tv = 0.0
            errs = []
            for k in range(n):
                R, t = random_board_pose(b, angle, dist, rng, max_tilt_deg=25, max_roll_deg=20)
                img, truth = render_board(b, cam, R, t, blur_px=0.5, noise=1.0, rng=k)
                t0 = time.perf_counter()
                d0 = b.detect(img)
                t1 = time.perf_counter()
                d1 = b.detect(img, camera=s["nominal"])
                tv += time.perf_counter() - t1
                tp += t1 - t0
                errors(d0, truth)
                errs.append(errors(d1, truth))
                vis, plain, views = vis + len(truth), plain + len(d0), views + len(d1)
            e = np.concatenate(errs)
            med = np.median(e) if len(e) else np.nan
            print(f"{bname:16s} {angle:8d} {vis:7d} {plain:6d} {views:6d} {med:9.3f} {tp / n:7.3f} {tv / n:8.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=None, help="views per row (default 4; --off-axis: 3)")
    ap.add_argument("--off-axis", action="store_true", help="boards 0-95 degrees off-axis, with and without views")
    a = ap.parse_args()
    if a.off_axis:
        off_axis(a.n or 3)
    else:
        accuracy(a.n or 4)


if __name__ == "__main__":
    main()
