"""End to end: photos of a board rendered through a wide fisheye -> detection -> calibration, against OpenCV.

A true Kannala-Brandt camera seeing about 200 degrees (800x800, f = 230 px/rad) photographs a ChArUco board
(or a Kalibr AprilGrid, ``--board aprilgrid``) at ``--views`` poses whose centres lie from 0 up to
``--max-off-axis`` degrees (default 95) from the optical axis, tilted and turned at random; renders have
``--blur`` px of blur and ``--noise`` grey levels of noise (``camgeo.calib.synthetic.render_board``).  The
corners are detected with ``board.detect(photo, camera=nominal)`` (a nominal equidistant camera with the
focal length 7 % off: rectified views find boards far off-axis) and calibrated with ``camgeo.calibrate``
(intrinsics and poses unknown, the default start).  On the same detections ``cv2.fisheye.calibrate``
(CALIB_RECOMPUTE_EXTRINSIC | CALIB_FIX_SKEW) runs from the standard start: the table says whether it ran,
its RMS (recomputed with camgeo's projection from its own poses) and its intrinsics' difference.

Columns: views with a board / corners; detection error against the renderer's truth (median, max px);
calibration RMS (px); the dense-ray error of the estimate (RMS over a grid of the true camera's pixels
within the incidence the corners covered, ``camgeo.calib._calib_synth.dense_error``), raw and after the
best frame rotation; the largest incidence angle seen; seconds for detection and for calibration.

Run:  python benchmarks/bench_calibrate_photos.py                     (about a minute on 2 shared cores)
      python benchmarks/bench_calibrate_photos.py --board aprilgrid --max-off-axis 60
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from typing import Any, List, Tuple

import numpy as np

import camgeo
from camgeo.calib._calib_synth import dense_error
from camgeo.calib.synthetic import board_pose, render_board

TRUE = camgeo.KannalaBrandt(width=800, height=800, fx=230.0, fy=230.5, cx=401.0, cy=398.0, k1=0.015, k2=-0.006,
                            k3=0.001, k4=-0.0002)


def _board(kind: str) -> Any:
    if kind == "charuco":
        return camgeo.Board.charuco(8, 6, 0.05, 0.037)
    return camgeo.Board.aprilgrid(6, 6, 0.05, 0.3)


def _photos(board: Any, n: int, max_off: float, blur: float, noise: float, seed: int) -> List[Tuple[Any, Any, float]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        off = max_off * i / max(n - 1, 1)
        R, t = board_pose(board, off, 0.45, azimuth_deg=rng.uniform(0, 360), tilt_deg=rng.uniform(10, 45),
                          tilt_azimuth_deg=rng.uniform(0, 360), roll_deg=rng.uniform(-30, 30))
        img, truth = render_board(board, TRUE, R, t, blur_px=blur, noise=noise, supersample=16, rng=seed + i)
        out.append((img, truth, off))
    return out


def _detection_error(dets: List[Any], truths: List[Any]) -> Tuple[float, float]:
    e = []
    for d, tr in zip(dets, truths):
        common, a, b = np.intersect1d(d.ids, tr.ids, return_indices=True)
        e.append(np.linalg.norm(d.image_points[a] - tr.image_points[b], axis=1))
    err = np.concatenate(e) if e else np.zeros(0)
    return (float(np.median(err)), float(err.max())) if len(err) else (math.nan, math.nan)


def _opencv(dets: List[Any], size: Tuple[int, int]) -> str:
    import cv2

    obj = [d.object_points.reshape(-1, 1, 3).astype(np.float64) for d in dets if d.found and len(d) >= 6]
    img = [d.image_points.reshape(-1, 1, 2).astype(np.float64) for d in dets if d.found and len(d) >= 6]
    K = np.eye(3)
    D = np.zeros((4, 1))
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    try:
        rms, K, D, _, _ = cv2.fisheye.calibrate(obj, img, size, K, D, flags=flags,
                                                criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-10))
    except cv2.error as exc:
        msg = " ".join(str(exc).split())
        return "fails: " + msg[msg.find("error:"):][:110] if "error:" in msg else "fails: " + msg[:110]
    d = max(abs(K[0, 0] / TRUE.params["fx"] - 1), abs(K[1, 1] / TRUE.params["fy"] - 1)) * 100
    return f"rms {rms:.3f} px (its own), focal off {d:.2f} %"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--board", choices=("charuco", "aprilgrid"), default="charuco")
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--max-off-axis", type=float, default=95.0)
    ap.add_argument("--blur", type=float, default=0.6)
    ap.add_argument("--noise", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    board = _board(a.board)
    photos = _photos(board, a.views, a.max_off_axis, a.blur, a.noise, a.seed)
    nominal = camgeo.KannalaBrandt(width=800, height=800, fx=230 * 1.07, fy=230 * 1.07, cx=399.5, cy=399.5)
    rows = []
    for label, cam in (("photo alone", None), ("with nominal camera", nominal)):
        t0 = time.perf_counter()
        dets = [board.detect(img, cam) for img, _, _ in photos]
        t_det = time.perf_counter() - t0
        found = [d for d in dets if d.found]
        med, mx = _detection_error(found, [tr for (img, tr, _), d in zip(photos, dets) if d.found])
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", camgeo.CalibrationWarning)
            res = camgeo.calibrate(dets, model="kannala_brandt")
        t_cal = time.perf_counter() - t0
        rays = np.concatenate([TRUE.unproject(d.image_points)[0] for d in found])
        max_deg = math.degrees(float(np.arccos(np.clip(rays[:, 2], -1, 1)).max()))
        raw = dense_error(TRUE, res.camera, math.radians(max_deg))
        aligned = dense_error(TRUE, res.camera, math.radians(max_deg), align=True)
        rows.append((label, f"{len(found)}/{len(photos)}", sum(len(d) for d in found), med, mx, res.rms, raw, aligned,
                     max_deg, t_det, t_cal, _opencv(dets, TRUE.size)))
    print(f"{a.board}, {a.views} photos 0-{a.max_off_axis:g} deg off-axis, KB ~200 deg 800x800, blur {a.blur} px, "
          f"noise {a.noise} grey levels")
    print(f"{'detection':<20} {'views':>6} {'corners':>7} {'det med':>7} {'det max':>7} {'rms':>6} {'dense':>6} "
          f"{'aligned':>7} {'max deg':>7} {'t det':>6} {'t cal':>6}  cv2.fisheye.calibrate on the same corners")
    for r in rows:
        print(f"{r[0]:<20} {r[1]:>6} {r[2]:>7} {r[3]:>7.3f} {r[4]:>7.3f} {r[5]:>6.3f} {r[6]:>6.3f} {r[7]:>7.3f} "
              f"{r[8]:>7.1f} {r[9]:>6.1f} {r[10]:>6.2f}  {r[11]}")


if __name__ == "__main__":
    main()
