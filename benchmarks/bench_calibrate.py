"""Calibration benchmark: camgeo.calibrate on synthetic views of a true camera of every model, against OpenCV.

For each model a true camera (800x600; fisheyes see about 190 degrees) and ``--views`` views of a 7x10
board (70 corners; those outside the image dropped) at random poses: board centres spread from 0 to the
model's angle off the optical axis (95 degrees for the wide models, 30 for the perspective ones), tilted
25-60 degrees, corners with Gaussian noise of ``--noise`` px per axis.  Intrinsics and poses are unknown
(the default start).  Columns:

* ``rms``: RMS of the residual norms (pixels) over the corners used;
* ``dense``: the dense-ray error -- RMS pixel distance between the true camera's pixels (a 60-column grid,
  those within the cone of incidence the corners covered) and the estimate's projections of their rays;
* ``aligned``: the same after the best rotation of the estimate's camera frame (the lens model's own
  error: a ~0.05 degree turn of the frame trades against the principal point and the board poses and is
  what boards pin down worst -- OpenCV's estimate shows the same, see its columns);
* ``expected``: the dense error the result's own covariance predicts (the statistical limit of these
  views: any unbiased estimator scatters that much; one run lands within a factor ~1.5 of it);
* ``time``: seconds of one calibration with the numeric Jacobians (what ``jacobian="auto"`` uses in a
  process without Torch), after a warm-up; ``autograd``: the same with Torch's autograd (imported first;
  the import time is printed below the table);
* references on the same views: ``cv2.calibrateCamera`` (opencv; its default k1, k2, p1, p2, k3),
  ``cv2.fisheye.calibrate`` (kannala_brandt), ``cv2.omnidir.calibrate`` (mei): RMS recomputed from their
  own poses with camgeo's projection (the same definition; where OpenCV drops views, camgeo's RMS over the
  same views beside it), their dense errors, and ``d%``: the largest
  difference of fx, fy, cx, cy between camgeo's estimate and OpenCV's, in percent.  OpenCV's fisheye and
  omnidir models use ``x / z``, so they get a second row with boards closer to the axis (40 and 60 degrees).

Run:  python benchmarks/bench_calibrate.py                   (about 40 s on 2 shared cores)
      python benchmarks/bench_calibrate.py --models kannala_brandt mei --views 80 --seed 1 --no-autograd
"""

from __future__ import annotations

import argparse
import math
import platform
import time
import warnings
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

import camgeo
from camgeo.calib._calib_synth import dense_error, expected_dense, grid_points, max_incidence, synthetic_views

W, H = 800, 600
F = 240.0  # pixels per radian at the centre of the wide lenses: 800 px see ~190 degrees
TRUE: Dict[str, Tuple[Dict[str, float], float]] = {
    "pinhole": (dict(fx=500, fy=501, cx=403, cy=297), 30),
    "opencv": (dict(fx=500, fy=501, cx=403, cy=297, k1=-0.25, k2=0.08, p1=8e-4, p2=-5e-4, k3=-0.01), 30),
    "division": (dict(fx=500, fy=501, cx=403, cy=297, k=-0.2), 30),
    "kannala_brandt": (dict(fx=F, fy=F + 1, cx=403, cy=297, k1=0.02, k2=-0.01, k3=0.003, k4=-0.0005), 95),
    "double_sphere": (dict(fx=F * 0.8, fy=F * 0.8 + 1, cx=403, cy=297, xi=-0.2, alpha=0.6), 95),
    "extended_unified": (dict(fx=F, fy=F + 1, cx=403, cy=297, alpha=0.6, beta=1.1), 95),
    "unified": (dict(fx=F, fy=F + 1, cx=403, cy=297, alpha=0.6), 95),
    "mei": (dict(fx=F * 2.1, fy=F * 2.1 + 1, cx=403, cy=297, xi=1.1, k1=-0.05, k2=0.01, p1=2e-4, p2=-1e-4), 95),
    "field_of_view": (dict(fx=F * 1.0 / (2 * math.tan(0.5)), fy=F * 1.0 / (2 * math.tan(0.5)) + 1, cx=403, cy=297,
                           w=1.0), 95),
    "fisheye624": (dict(fx=F, fy=F + 1, cx=403, cy=297, k0=0.02, k1=-0.005, k2=0.001, p0=2e-4, p1=-1e-4,
                        s0=3e-4, s2=-2e-4), 95),
    "thin_prism_fisheye": (dict(fx=F, fy=F + 1, cx=403, cy=297, k1=0.02, k2=-0.004, p1=2e-4, p2=-1e-4,
                                sx1=3e-4, sy1=-2e-4), 95),
}
#: boards up to this angle for a second row where OpenCV's x / z models can initialise
NARROW = {"kannala_brandt": 40.0, "mei": 60.0}
REFERENCE = {"opencv": "cv2.calibrateCamera", "kannala_brandt": "cv2.fisheye", "mei": "cv2.omnidir"}


def true_camera(model: str) -> camgeo.CameraModel:
    return camgeo.model_class(model)(width=W, height=H, **TRUE[model][0])


def make_views(cam: camgeo.CameraModel, n: int, max_deg: float, noise: float, seed: int) -> Tuple[list, list]:
    board = grid_points(7, 10, 0.03)
    return synthetic_views(cam, board, n, max_angle=math.radians(max_deg), noise=noise,
                           rng=np.random.default_rng(seed), span=math.radians(70), tilt=math.radians(60))


def _pose_rms(cam: camgeo.CameraModel, views: list, poses: List[Tuple[np.ndarray, np.ndarray]]) -> float:
    e = [np.linalg.norm(cam.project(obj @ R.T + t)[0] - uv, axis=1) for (obj, uv), (R, t) in zip(views, poses)]
    allv = np.concatenate(e)
    return float(np.sqrt(np.mean(allv ** 2)))


def _cv_poses(rvecs: Any, tvecs: Any) -> List[Tuple[np.ndarray, np.ndarray]]:
    import cv2

    return [(cv2.Rodrigues(np.asarray(r, np.float64).reshape(3))[0], np.asarray(t, np.float64).reshape(3))
            for r, t in zip(rvecs, tvecs)]


def ref_opencv(views: list) -> Tuple[camgeo.CameraModel, List[Tuple[np.ndarray, np.ndarray]], List[int]]:
    import cv2

    obj = [v[0].astype(np.float32) for v in views]
    img = [v[1].astype(np.float32) for v in views]
    _, K, d, rv, tv = cv2.calibrateCamera(obj, img, (W, H), None, None)
    d = d.ravel()
    cam = camgeo.OpenCV(width=W, height=H, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], k1=d[0], k2=d[1],
                        p1=d[2], p2=d[3], k3=d[4])
    return cam, _cv_poses(rv, tv), list(range(len(views)))


def ref_fisheye(views: list) -> Tuple[camgeo.CameraModel, List[Tuple[np.ndarray, np.ndarray]], List[int]]:
    import cv2

    obj = [v[0].reshape(-1, 1, 3).astype(np.float64) for v in views]
    img = [v[1].reshape(-1, 1, 2).astype(np.float64) for v in views]
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    _, K, D, rv, tv = cv2.fisheye.calibrate(obj, img, (W, H), np.eye(3), np.zeros(4), flags=flags, criteria=crit)
    D = D.ravel()
    cam = camgeo.KannalaBrandt(width=W, height=H, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], k1=D[0], k2=D[1],
                               k3=D[2], k4=D[3])
    return cam, _cv_poses(rv, tv), list(range(len(views)))


def ref_omnidir(views: list) -> Tuple[camgeo.CameraModel, List[Tuple[np.ndarray, np.ndarray]], List[int]]:
    import cv2

    obj = [v[0].reshape(1, -1, 3).astype(np.float64) for v in views]
    img = [v[1].reshape(1, -1, 2).astype(np.float64) for v in views]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-10)
    _, K, xi, D, rv, tv, idx = cv2.omnidir.calibrate(obj, img, (W, H), None, None, None, cv2.omnidir.CALIB_FIX_SKEW,
                                                     crit)
    D = D.ravel()
    cam = camgeo.model_class("mei")(width=W, height=H, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2],
                                    xi=float(np.ravel(xi)[0]), k1=D[0], k2=D[1], p1=D[2], p2=D[3])
    return cam, _cv_poses(rv, tv), [int(i) for i in np.ravel(idx)]


REF_FN: Dict[str, Callable[[list], Tuple[camgeo.CameraModel, list, List[int]]]] = {
    "opencv": ref_opencv, "kannala_brandt": ref_fisheye, "mei": ref_omnidir}


def _timed(fn: Callable[[], Any]) -> Tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def run_row(model: str, max_deg: float, args: argparse.Namespace) -> Dict[str, Any]:
    cam = true_camera(model)
    views, poses = make_views(cam, args.views, max_deg, args.noise, args.seed)
    cone = max_incidence(views, poses)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res, secs = _timed(lambda: camgeo.calibrate(views, model=model, image_size=(W, H), jacobian="numeric"))
        secs_ag = math.nan
        if args.autograd:
            _, secs_ag = _timed(lambda: camgeo.calibrate(views, model=model, image_size=(W, H), jacobian="autograd"))
    row: Dict[str, Any] = {
        "model": model, "views": f"{len(views)}x{sum(len(v[0]) for v in views) / len(views):.0f}",
        "deg": math.degrees(cone), "rms": res.rms, "dense": dense_error(cam, res.camera, cone),
        "aligned": dense_error(cam, res.camera, cone, align=True), "expected": expected_dense(cam, res, cone),
        "time": secs, "time_ag": secs_ag}
    if model in REF_FN and not args.no_opencv:
        try:
            (rc, rposes, used), rsecs = _timed(lambda: REF_FN[model](views))
            d = max(abs(res.camera.params[k] / rc.params[k] - 1) for k in ("fx", "fy", "cx", "cy")) * 100
            row.update(ref=REFERENCE[model], ref_rms=_pose_rms(rc, [views[i] for i in used], rposes),
                       ref_dense=dense_error(cam, rc, cone), ref_aligned=dense_error(cam, rc, cone, align=True),
                       ref_time=rsecs, diff=d, ref_views=len(used))
            if len(used) < len(views):  # OpenCV dropped views: camgeo's rms over the same ones
                e = np.concatenate([np.linalg.norm(res.residuals[k][res.inliers[k]], axis=1)
                                    for k, i in enumerate(res.views_used) if i in used])
                row["rms_same"] = float(np.sqrt(np.mean(e ** 2)))
        except Exception as exc:  # OpenCV raises cv2.error (or returns nonsense) on wide views
            lines = [ln.strip("> ").strip() for ln in str(exc).strip().splitlines()]
            why = next((ln for ln in lines[1:] if ln), lines[0] if lines else type(exc).__name__)
            row.update(ref=REFERENCE[model], ref_error=why.split(" (expected")[0][:70])
    return row


def _fmt(row: Dict[str, Any]) -> List[str]:
    cells = [row["model"], row["views"], f"{row['deg']:.0f}", f"{row['rms']:.4f}", f"{row['dense']:.4f}",
             f"{row['aligned']:.4f}", f"{row['expected']:.4f}", f"{row['time']:.2f}", f"{row['time_ag']:.2f}"]
    if "ref_rms" in row:
        rms = f"{row['ref_rms']:.4f}"
        if "rms_same" in row:
            rms += f" ({row['ref_views']} views; camgeo {row['rms_same']:.4f})"
        cells += [row["ref"], rms, f"{row['ref_dense']:.4f}", f"{row['ref_aligned']:.4f}",
                  f"{row['ref_time']:.2f}", f"{row['diff']:.3f}"]
    elif "ref" in row:
        cells += [row["ref"], f"failed: {row['ref_error']}", "", "", "", ""]
    return cells


def table(rows: List[Dict[str, Any]], markdown: bool) -> str:
    head = ["model", "views", "max deg", "rms px", "dense px", "aligned px", "expected px", "time s",
            "autograd s", "reference",
            "ref rms px",
            "ref dense px", "ref aligned px", "ref time s", "d% fx..cy"]
    body = [_fmt(r) + [""] * (len(head) - len(_fmt(r))) for r in rows]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(c) + " |" for c in body])
    widths = [max(len(x) for x in col) for col in zip(head, *body)]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths)))
                     for r in [head, ["-" * w for w in widths]] + body)


def main(argv: Optional[List[str]] = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="*", default=list(TRUE))
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--noise", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-autograd", dest="autograd", action="store_false",
                    help="time the numeric Jacobians only (no torch)")
    ap.add_argument("--no-opencv", action="store_true")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    warm = true_camera("kannala_brandt")
    v, _ = make_views(warm, 4, 60, 0.3, 99)
    _, first = _timed(lambda: camgeo.calibrate(v, image_size=(W, H), jacobian="numeric"))
    if args.autograd:
        _, imp = _timed(lambda: __import__("torch"))
    rows = []
    for m in args.models:
        rows.append(run_row(m, TRUE[m][1], args))
        if m in NARROW and not args.no_opencv:
            rows.append(run_row(m, NARROW[m], args))
    print(table(rows, args.markdown))
    torch_note = f"; import torch {imp:.2f} s (not in the times)" if args.autograd else ""
    print(f"\n{args.views} views, {args.noise} px noise, seed {args.seed}; first calibration in this process "
          f"{first:.2f} s{torch_note}; total {time.perf_counter() - t0:.0f} s; "
          f"{platform.processor() or platform.machine()}, numpy {np.__version__}")


if __name__ == "__main__":
    main()
