"""Camera-model benchmark: camgeo against OpenCV (and pycolmap) on the same points.

1. Throughput of project / unproject for ``--n`` points (default 1M), float64, for
   KannalaBrandt vs ``cv2.fisheye.projectPoints`` / ``undistortPoints`` and Mei vs
   ``cv2.omnidir.projectPoints`` / ``undistortPoints`` (pycolmap OPENCV_FISHEYE too),
   camgeo on NumPy and on Torch CPU.  Best of ``--repeat`` runs, single thread for
   every library (``--threads`` to change), ratios against OpenCV.
2. Unprojection of a full 1280x960 grid of OpenCV-model lenses, two of which fold
   inside the image, against ``cv2.undistortPoints`` on the same pixels.
3. Round-trip accuracy near 90 degrees and beyond: for rings of directions at a fixed
   incidence angle, each library's own ``unproject(project(X))`` against ``X`` (max
   angle error, degrees).  OpenCV and COLMAP unproject to ``x/z`` and so cannot
   represent rays at 90 degrees or more; those rows show what a caller gets.

Run:  python benchmarks/bench_cameras.py            (about a minute on one core)
      python benchmarks/bench_cameras.py --n 100000 --markdown
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

import camgeo

DEG = math.pi / 180.0

KB = dict(width=1344, height=1344, fx=340.2, fy=339.7, cx=671.8, cy=672.4,
          k1=0.05, k2=-0.01, k3=0.002, k4=-0.0003)
MEI = dict(width=1280, height=960, fx=560.3, fy=559.6, cx=640.5, cy=481.2,
           xi=0.98, k1=-0.12, k2=0.03, p1=3e-4, p2=-2e-4)
ANGLES_DEG = (85.0, 89.9, 95.0, 120.0, 130.0, 170.0)


def directions_cone(n: int, max_deg: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cz = rng.uniform(math.cos(max_deg * DEG), 1.0, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    s = np.sqrt(1.0 - cz * cz)
    return np.stack([s * np.cos(phi), s * np.sin(phi), cz], axis=-1)


def ring(theta_deg: float, n: int = 360) -> np.ndarray:
    phi = np.linspace(-math.pi, math.pi, n, endpoint=False) + 0.01
    t = theta_deg * DEG
    return np.stack([math.sin(t) * np.cos(phi), math.sin(t) * np.sin(phi), np.full(n, math.cos(t))], axis=-1)


#: CPU time of this process by default (time spent waiting for a CPU on a shared machine
#: does not count; every library runs single-threaded), wall time with --clock wall
CLOCK: Callable[[], float] = time.process_time


def best_time(fn: Callable[[], Any], repeat: int) -> float:
    fn()  # warm-up
    best = math.inf
    for _ in range(repeat):
        t0 = CLOCK()
        fn()
        best = min(best, CLOCK() - t0)
    return best


def angle_err_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def rays_from_xz(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([xy, np.ones_like(xy[..., :1])], axis=-1)


# ----------------------------------------------------------------- OpenCV wrappers
def cv_kb(cam: Any) -> Tuple[Callable, Callable]:
    import cv2

    K = np.ascontiguousarray(cam.K)
    D = np.array([cam.k1, cam.k2, cam.k3, cam.k4], dtype=np.float64)
    z3 = np.zeros(3)

    def project(pts: np.ndarray) -> np.ndarray:
        return cv2.fisheye.projectPoints(np.ascontiguousarray(pts.reshape(-1, 1, 3)), z3, z3, K, D)[0].reshape(-1, 2)

    def unproject(uv: np.ndarray) -> np.ndarray:
        return cv2.fisheye.undistortPoints(np.ascontiguousarray(uv.reshape(-1, 1, 2)), K, D).reshape(-1, 2)

    return project, unproject


def cv_mei(cam: Any) -> Tuple[Callable, Callable]:
    import cv2

    K = np.ascontiguousarray(cam.K)
    D = np.array([[cam.k1, cam.k2, cam.p1, cam.p2]], dtype=np.float64)
    xi = np.array([[cam.xi]], dtype=np.float64)
    z3 = np.zeros((1, 3))
    eye = np.eye(3)

    def project(pts: np.ndarray) -> np.ndarray:
        return cv2.omnidir.projectPoints(
            np.ascontiguousarray(pts.reshape(-1, 1, 3)), z3, z3, K, float(cam.xi), D
        )[0].reshape(-1, 2)

    def unproject(uv: np.ndarray) -> np.ndarray:
        return cv2.omnidir.undistortPoints(np.ascontiguousarray(uv.reshape(-1, 1, 2)), K, D, xi, eye).reshape(-1, 2)

    return project, unproject


def colmap_kb(cam: Any) -> Optional[Tuple[Callable, Callable]]:
    try:
        import pycolmap
    except ImportError:
        return None
    # COLMAP puts the top-left pixel centre at (0.5, 0.5)
    c = pycolmap.Camera(
        model="OPENCV_FISHEYE", width=cam.width, height=cam.height,
        params=[cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5, cam.k1, cam.k2, cam.k3, cam.k4],
    )

    def project(pts: np.ndarray) -> np.ndarray:
        return c.img_from_cam(np.ascontiguousarray(pts), check_cheirality=False) - 0.5

    def unproject(uv: np.ndarray) -> np.ndarray:
        return c.cam_ray_from_img(np.ascontiguousarray(uv + 0.5))

    return project, unproject


# ----------------------------------------------------------------------- throughput
def _throughput_one(
    name: str, cam: Any, cvfns: Tuple[Callable, Callable], colmap: Optional[Tuple[Callable, Callable]],
    n: int, repeat: int,
) -> List[Dict[str, Any]]:
    import torch

    cvp, cvu = cvfns
    # points where OpenCV is correct (theta < 80 deg), so every library does the same job
    pts = directions_cone(n, 80.0, seed=1) * np.random.default_rng(2).uniform(0.5, 20.0, (n, 1))
    uv, ok = cam.project(pts)
    assert ok.all()
    pts_t, uv_t = torch.from_numpy(pts), torch.from_numpy(uv)
    pts32, uv32 = pts_t.float(), uv_t.float()
    t_cv_p = best_time(lambda: cvp(pts), repeat)
    t_cv_u = best_time(lambda: cvu(uv), repeat)
    impls = [("OpenCV", t_cv_p, t_cv_u)]
    for label, p, q in (("camgeo NumPy f64", pts, uv), ("camgeo Torch f64", pts_t, uv_t),
                        ("camgeo Torch f32", pts32, uv32)):
        impls.append((label, best_time(lambda p=p: cam.project(p), repeat),
                      best_time(lambda q=q: cam.unproject(q), repeat)))
    if colmap is not None:
        cp, cu = colmap
        impls.append(("pycolmap", best_time(lambda: cp(pts), repeat), best_time(lambda: cu(uv), repeat)))
    return [dict(model=name, impl=impl, project_s=tp, unproject_s=tu,
                 project_ratio=tp / t_cv_p, unproject_ratio=tu / t_cv_u) for impl, tp, tu in impls]


def throughput(n: int, repeat: int) -> List[Dict[str, Any]]:
    rows: List[Dict[str, Any]] = []
    kb = camgeo.KannalaBrandt(**KB)
    mei = camgeo.Mei(**MEI)
    for name, cam, cvfns, colmap in (
        ("KannalaBrandt", kb, cv_kb(kb), colmap_kb(kb)),
        ("Mei", mei, cv_mei(mei), None),
    ):
        rows += _throughput_one(name, cam, cvfns, colmap, n, repeat)
    return rows


# ------------------------------------------------------- full grids of folding lenses
OPENCV_GRID = dict(width=1280, height=960, fx=700.0, fy=702.5, cx=641.3, cy=478.6)
OPENCV_LENSES = (
    ("k1 -0.1 (no fold in the image)", dict(k1=-0.1)),
    ("k1 -0.3 (folds inside the image)", dict(k1=-0.3)),
    ("k1 -0.25, k2 0.02, p1/p2 +-1e-3 (folds)", dict(k1=-0.25, k2=0.02, p1=1e-3, p2=-1e-3)),
)


def opencv_grids(repeat: int) -> List[Dict[str, Any]]:
    """Unprojection of every pixel of a 1280x960 OpenCV-model image vs cv2.undistortPoints.

    cv2.undistortPoints (default criteria: 5 fixed-point iterations, no domain
    check) is the time reference; past the fold its answers are wrong, ours are
    reported invalid.
    """
    import cv2

    rows = []
    for label, dist in OPENCV_LENSES:
        cam = camgeo.OpenCV(**OPENCV_GRID, **dist)
        grid = cam.pixel_grid().reshape(-1, 2)
        flat = np.ascontiguousarray(grid.reshape(-1, 1, 2))
        t_cv = best_time(lambda c=cam, f=flat: cv2.undistortPoints(f, c.K, c.dist_coeffs()), repeat)
        t_cg = best_time(lambda c=cam, g=grid: c.unproject(g), repeat)
        rays, ok = cam.unproject(grid)
        uv, ok2 = cam.project(rays[ok])
        rows.append(dict(lens=label, camgeo_s=t_cg, cv2_s=t_cv, valid=float(ok.mean()),
                         round_trip=float(np.abs(uv - grid[ok]).max()) if ok.any() else float("nan")))
    return rows


# ------------------------------------------------------------------------- accuracy
def accuracy() -> List[Dict[str, Any]]:
    rows: List[Dict[str, Any]] = []
    kb = camgeo.KannalaBrandt(**KB)
    mei = camgeo.Mei(**MEI)

    def camgeo_rt(cam: Any) -> Callable[[np.ndarray], str]:
        def run(d: np.ndarray) -> str:
            uv, ok = cam.project(d)
            if not ok.any():
                return "invalid (outside model domain)"
            rays, rok = cam.unproject(uv[ok])
            e = angle_err_deg(rays[rok], d[ok][rok]).max() if rok.any() else float("nan")
            note = "" if ok.all() and rok.all() else f" ({int((~ok).sum() + (~rok).sum())} invalid)"
            return f"{e:.1e}{note}"
        return run

    def external_rt(proj: Callable, unproj: Callable, xz: bool) -> Callable[[np.ndarray], str]:
        """Round trip through another library: ``unproj`` gives x/z points (``xz``, sentinels
        beyond 1e5 count as failures) or unit rays."""
        def run(d: np.ndarray) -> str:
            uv = proj(d)
            fin = np.isfinite(uv).all(axis=-1)
            if not fin.any():
                return "no pixel (rejected)"
            out = unproj(uv[fin])
            good = np.isfinite(out).all(axis=-1)
            if xz:
                good &= (np.abs(out) < 1e5).all(axis=-1)
            if not good.any():
                return "no ray (sentinel)" if xz else "no ray"
            rays = rays_from_xz(out[good]) if xz else out[good]
            e = angle_err_deg(rays, d[fin][good]).max()
            note = "" if fin.all() and good.all() else f" ({int((~fin).sum() + (~good).sum())} failed)"
            return f"{e:.3g}{note}"
        return run

    def xz_rt(proj: Callable, unproj: Callable) -> Callable[[np.ndarray], str]:
        return external_rt(proj, unproj, xz=True)

    def colmap_rt(pair: Tuple[Callable, Callable]) -> Callable[[np.ndarray], str]:
        return external_rt(*pair, xz=False)

    kbp, kbu = cv_kb(kb)
    mp, mu = cv_mei(mei)
    libs: List[Tuple[str, str, Callable[[np.ndarray], str]]] = [
        ("KannalaBrandt", "camgeo", camgeo_rt(kb)),
        ("KannalaBrandt", "cv2.fisheye", xz_rt(kbp, kbu)),
    ]
    col = colmap_kb(kb)
    if col is not None:
        libs.append(("KannalaBrandt", "pycolmap OPENCV_FISHEYE", colmap_rt(col)))
    libs += [("Mei", "camgeo", camgeo_rt(mei)), ("Mei", "cv2.omnidir", xz_rt(mp, mu))]
    for model, lib, fn in libs:
        row: Dict[str, Any] = dict(model=model, lib=lib)
        for a in ANGLES_DEG:
            row[a] = fn(ring(a))
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- output
def print_grids(rows: List[Dict[str, Any]]) -> None:
    print()
    print("### OpenCV model, unprojection of a full 1280x960 pixel grid (best of runs; ratio = camgeo / cv2)")
    print()
    print("| lens | camgeo (s) | cv2.undistortPoints (s) | ratio | valid | round trip (px) |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['lens']} | {r['camgeo_s']:.3f} | {r['cv2_s']:.3f} | {r['camgeo_s'] / r['cv2_s']:.2f} "
              f"| {r['valid']:.1%} | {r['round_trip']:.1e} |")


def print_tables(tp: List[Dict[str, Any]], acc: List[Dict[str, Any]], n: int, threads: int) -> None:
    import cv2
    import torch

    print(f"camgeo {camgeo.__version__}, NumPy {np.__version__}, Torch {torch.__version__}, "
          f"OpenCV {cv2.__version__}, Python {platform.python_version()}, {platform.machine()}, "
          f"{threads} thread(s), {'CPU' if CLOCK is time.process_time else 'wall'} time")
    print()
    print(f"### Throughput, {n:,} points, float64 unless noted (best of runs; ratio = time / OpenCV time)")
    print()
    print("| model | implementation | project (ms) | ratio | unproject (ms) | ratio |")
    print("|---|---|---:|---:|---:|---:|")
    for r in tp:
        print(f"| {r['model']} | {r['impl']} | {1e3 * r['project_s']:.1f} | {r['project_ratio']:.2f} "
              f"| {1e3 * r['unproject_s']:.1f} | {r['unproject_ratio']:.2f} |")
    print()
    print("### Round trip unproject(project(X)) vs X, max angle error (degrees) over 360 directions per angle")
    print()
    print("| model | library | " + " | ".join(f"{a:g}°" for a in ANGLES_DEG) + " |")
    print("|---|---|" + "---|" * len(ANGLES_DEG))
    for r in acc:
        print(f"| {r['model']} | {r['lib']} | " + " | ".join(str(r[a]) for a in ANGLES_DEG) + " |")


def main(argv: Optional[List[str]] = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="number of points (default 1M)")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per measurement (best is kept)")
    ap.add_argument("--threads", type=int, default=1, help="threads for Torch and OpenCV (default 1)")
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="cpu: process CPU time (robust on a shared machine), wall: elapsed time")
    args = ap.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter

    import cv2
    import torch

    cv2.setNumThreads(args.threads)
    torch.set_num_threads(args.threads)
    tp = [] if args.skip_throughput else throughput(args.n, args.repeat)
    acc = accuracy()
    print_tables(tp, acc, args.n, args.threads)
    if not args.skip_throughput:
        print_grids(opencv_grids(args.repeat))


if __name__ == "__main__":
    main()
