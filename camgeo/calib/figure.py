"""The report figure of a calibration: where the corners were, what is left of them, per view.

:func:`plot_calibration` draws four panels into one PNG (matplotlib, imported here only):

* **coverage**: every corner used, coloured by view, over the image frame, and the share of an
  8 x 6 grid of image cells that holds a corner (a model is only known where corners were);
* **residual vectors**: projected minus detected, magnified by a stated factor, at each corner;
* **residual scatter**: ``(dx, dy)`` of every corner with the RMS circle (a shifted or elongated
  cloud is a model that does not fit, not noise);
* **per-view RMS**: bars, with the overall RMS; outlier corners left out are drawn in red.
"""

from __future__ import annotations

import os
from typing import Any, List, Sequence, Tuple, Union

import numpy as np

__all__ = ["plot_calibration", "coverage"]

#: the grid of image cells :func:`coverage` counts (columns, rows)
COVERAGE_GRID = (8, 6)


def _image_points(view: Any) -> np.ndarray:
    """The detected pixels of one calibration input: a ``Detection`` or an ``(object, image)`` pair."""
    pts = getattr(view, "image_points", None)
    if pts is None:
        if not (isinstance(view, (tuple, list)) and len(view) == 2):
            raise TypeError(f"views must be the detections or (object_points, image_points) pairs given to "
                            f"calibrate, got {type(view).__name__}")
        pts = view[1]
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def _used_points(result: Any, views: Sequence[Any]) -> List[np.ndarray]:
    pts = []
    for k, res in zip(result.views_used, result.residuals):
        if not 0 <= k < len(views):
            raise ValueError(f"views has {len(views)} entries but the result used input {k}: pass the list "
                             "given to calibrate")
        p = _image_points(views[k])
        if len(p) != len(res):
            raise ValueError(f"views[{k}] has {len(p)} points but the result has {len(res)} residuals for it: "
                             "pass the list given to calibrate")
        pts.append(p)
    return pts


def coverage(points: Sequence[np.ndarray], image_size: Tuple[int, int], grid: Tuple[int, int] = COVERAGE_GRID) -> float:
    """The fraction of a ``grid`` (columns, rows) of image cells that holds at least one of ``points``."""
    w, h = image_size
    gx, gy = grid
    hit = np.zeros((gy, gx), bool)
    for p in points:
        if len(p):
            c = np.clip((p[:, 0] + 0.5) * gx / w, 0, gx - 1e-9).astype(int)
            r = np.clip((p[:, 1] + 0.5) * gy / h, 0, gy - 1e-9).astype(int)
            hit[r, c] = True
    return float(hit.mean())


def plot_calibration(result: Any, views: Sequence[Any], path: Union[str, os.PathLike[str]], *,
                     title: str = "") -> float:
    """Write the four-panel report figure of ``result`` to ``path`` (PNG); returns the coverage fraction.

    Args:
        result: a :class:`~camgeo.calib.calibrate.CalibrationResult`.
        views: the list given to :func:`~camgeo.calib.calibrate.calibrate` (detections or
            ``(object_points, image_points)`` pairs), for the detected pixels.
        path: the PNG to write.
        title: a first line for the figure (e.g. the photos' folder); the model and RMS follow.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    pts = _used_points(result, views)
    w, h = result.image_size
    cov = coverage(pts, (w, h))
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    colours = plt.get_cmap("viridis")(np.linspace(0, 1, max(len(pts), 1)))
    res_all, ok_all = [], []
    scale = _arrow_scale(result, (w, h))
    for p, r, ok, c in zip(pts, result.residuals, result.inliers, colours):
        ax[0, 0].plot(p[ok, 0], p[ok, 1], ".", ms=2, color=c)
        ax[0, 0].plot(p[~ok, 0], p[~ok, 1], "x", ms=4, color="red")
        ax[0, 1].quiver(p[ok, 0], p[ok, 1], r[ok, 0] * scale, r[ok, 1] * scale, angles="xy", scale_units="xy",
                        scale=1, width=0.002, color=c)
        res_all.append(r)
        ok_all.append(ok)
    for a, name in ((ax[0, 0], f"corners used: {sum(int(o.sum()) for o in ok_all)} in {len(pts)} views, "
                               f"{cov:.0%} of an {COVERAGE_GRID[0]}x{COVERAGE_GRID[1]} grid covered"),
                    (ax[0, 1], f"residual vectors (projected - detected) x{scale:.3g}")):
        a.set_xlim(-0.5, w - 0.5)
        a.set_ylim(h - 0.5, -0.5)
        a.set_aspect("equal")
        a.set_title(name, fontsize=10)
        a.add_patch(plt.Rectangle((-0.5, -0.5), w, h, fill=False, lw=1, color="k"))
    r = np.concatenate(res_all) if res_all else np.zeros((0, 2))
    ok = np.concatenate(ok_all) if ok_all else np.zeros(0, bool)
    ax[1, 0].plot(r[ok, 0], r[ok, 1], ".", ms=2, alpha=0.5)
    ax[1, 0].plot(r[~ok, 0], r[~ok, 1], "x", ms=4, color="red")
    ax[1, 0].add_patch(plt.Circle((0, 0), result.rms, fill=False, color="k", lw=1))
    lim = 1.2 * float(np.percentile(np.abs(r[ok]), 99.5)) if ok.any() else 1.0
    ax[1, 0].set_xlim(-lim, lim)
    ax[1, 0].set_ylim(lim, -lim)
    ax[1, 0].set_aspect("equal")
    ax[1, 0].set_title(f"residuals (px), circle: rms {result.rms:.3g} px", fontsize=10)
    ax[1, 1].bar(np.arange(len(result.per_view_rms)), result.per_view_rms, color=colours[:len(result.per_view_rms)])
    ax[1, 1].axhline(result.rms, color="k", lw=1, ls="--")
    ax[1, 1].set_xticks(np.arange(len(result.views_used)))
    ax[1, 1].set_xticklabels([str(k) for k in result.views_used], fontsize=7, rotation=90)
    ax[1, 1].set_xlabel("input")
    ax[1, 1].set_ylabel("rms (px)")
    ax[1, 1].set_title("per-view rms (dashed: all views)", fontsize=10)
    fig.suptitle(f"{title + chr(10) if title else ''}{result.model}: rms {result.rms:.4g} px over "
                 f"{int(ok.sum())} corners ({result.outliers} outliers), {w}x{h}", fontsize=11)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=100)
    plt.close(fig)
    return cov


def _arrow_scale(result: Any, size: Tuple[int, int]) -> float:
    """Magnification that draws the median residual as 2 % of the image width (at least 1)."""
    norms = [np.linalg.norm(r[ok], axis=1) for r, ok in zip(result.residuals, result.inliers) if ok.any()]
    med = float(np.median(np.concatenate(norms))) if norms else 0.0
    return max(1.0, 0.02 * size[0] / med) if med > 0 else 1.0
