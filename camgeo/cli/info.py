"""``camgeo info`` and ``camgeo examples``: describe a camera (text, JSON, a picture)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Tuple

import numpy as np

from .._extras import install_hint
from ..examples import example_names, load_example
from ._common import (
    CLIError,
    _camera_arg,
    _example_comment,
    _parse_size,
)
from ._util import (
    UsageError,
    check_writable,
)

if TYPE_CHECKING:
    from ..cameras.base import CameraModel

# --------------------------------------------------------------------- info
_BANDS = ((30, "."), (60, ":"), (90, "-"), (120, "="), (150, "+"), (181, "#"))


def _summary(cam: CameraModel, grid: int = 256) -> Dict[str, Any]:
    from ..calib.fitting import centre_resolution

    fov = cam.fov()
    h = max(2, int(round(grid * cam.height / max(cam.width, cam.height))))
    w = max(2, int(round(grid * cam.width / max(cam.width, cam.height))))
    uu, vv = np.meshgrid(np.linspace(0, cam.width - 1, w), np.linspace(0, cam.height - 1, h))
    rays, ok = cam.unproject(np.stack([uu, vv], -1))
    theta = np.degrees(np.arccos(np.clip(rays[..., 2], -1, 1)))
    out: Dict[str, Any] = {
        "model": cam.model,
        "width": cam.width,
        "height": cam.height,
        "params": cam.params,
        "fov_deg": {
            "horizontal": math.degrees(fov.horizontal),
            "vertical": math.degrees(fov.vertical),
            "max_incidence": math.degrees(fov.max_angle),
        },
        "valid_fraction": float(ok.mean()),
        "beyond_90deg_fraction": float((ok & (theta >= 90)).mean()),
    }
    try:
        rx, ry = centre_resolution(cam)
        out["centre_px_per_deg"] = {"x": rx * math.pi / 180, "y": ry * math.pi / 180}
    except ValueError:
        out["centre_px_per_deg"] = None
    return out


def _ascii(cam: CameraModel, cols: int = 60) -> List[str]:
    # terminal cells are about twice as tall as wide
    rows = max(4, int(round(cols * cam.height / cam.width / 2)))
    uu, vv = np.meshgrid((np.arange(cols) + 0.5) * cam.width / cols - 0.5,
                         (np.arange(rows) + 0.5) * cam.height / rows - 0.5)
    rays, ok = cam.unproject(np.stack([uu, vv], -1))
    theta = np.degrees(np.arccos(np.clip(rays[..., 2], -1, 1)))
    lines = []
    for r in range(rows):
        row = []
        for c in range(cols):
            if not ok[r, c]:
                row.append(" ")
            else:
                row.append(next(ch for lim, ch in _BANDS if theta[r, c] < lim))
        lines.append("|" + "".join(row) + "|")
    border = "+" + "-" * cols + "+"
    return [border, *lines, border]


def _print_info(label: str, cam: CameraModel, s: Dict[str, Any]) -> None:
    fov = s["fov_deg"]
    print(f"{label}: {cam.model} camera, {cam.width} x {cam.height} px")
    print("  parameters: " + ", ".join(f"{k}={v:.6g}" for k, v in cam.params.items()))
    print(f"  field of view: {fov['horizontal']:.1f} deg horizontal, {fov['vertical']:.1f} deg vertical "
          f"(through the principal point)")
    print(f"  largest incidence angle in the image: {fov['max_incidence']:.1f} deg from the optical axis")
    res = s["centre_px_per_deg"]
    if res:
        print(f"  resolution at the centre: {res['x']:.2f} x {res['y']:.2f} px/deg")
    print(f"  valid pixels: {100 * s['valid_fraction']:.1f}% of the image"
          + (f", {100 * s['beyond_90deg_fraction']:.1f}% see beyond 90 deg (behind the image plane)"
             if s["beyond_90deg_fraction"] > 0 else ""))
    print("  valid region (incidence angle):")
    for line in _ascii(cam):
        print("    " + line)
    legend = "  ".join(f"{ch} <{lim if lim < 181 else 180}" for lim, ch in _BANDS)
    print(f"    legend: {legend} deg, blank = invalid")


def _plot(cam: CameraModel, out: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise CLIError(f"--plot needs matplotlib, which is not installed: {install_hint('matplotlib')}") from None
    step = max(1, max(cam.width, cam.height) // 400)
    uu, vv = np.meshgrid(np.arange(0, cam.width, step, dtype=float), np.arange(0, cam.height, step, dtype=float))
    rays, ok = cam.unproject(np.stack([uu, vv], -1))
    theta = np.where(ok, np.degrees(np.arccos(np.clip(rays[..., 2], -1, 1))), np.nan)
    fig, ax = plt.subplots(figsize=(6, 6 * cam.height / cam.width + 0.6))
    ax.imshow(ok, cmap="gray", vmin=0, vmax=1.6, extent=(-0.5, cam.width - 0.5, cam.height - 0.5, -0.5))
    levels = [lv for lv in range(15, 180, 15) if np.nanmax(theta) > lv] if np.any(ok) else []
    if levels:
        cs = ax.contour(uu, vv, theta, levels=levels, cmap="viridis")
        ax.clabel(cs, fmt="%d°", fontsize=7)
    ax.set_title(f"{cam.model} {cam.width}x{cam.height}: valid pixels, incidence angle")
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    try:
        fig.savefig(out, dpi=100, bbox_inches="tight")
    except OSError as exc:
        raise CLIError(f"{out}: cannot write the plot ({exc})") from None
    finally:
        plt.close(fig)


def _all_cameras(args: argparse.Namespace) -> List[Tuple[str, CameraModel]]:
    """Every camera of the CAMERA argument (all of a multi-camera file unless --camera)."""
    from ..io import load_cameras

    if args.example or args.camera or not args.camera_file or not Path(args.camera_file).is_file():
        return [_camera_arg(args)]
    opts: Dict[str, Any] = {}
    size = _parse_size(args.image_size, "--image-size")
    if size is not None:
        opts["image_size"] = size
    if args.opencv_model:
        opts["model"] = args.opencv_model
    cams = load_cameras(args.camera_file, format=args.format, **opts)
    if len(cams) == 1:
        return [(args.camera_file, next(iter(cams.values())))]
    return [(f"{args.camera_file} [{k}]", c) for k, c in cams.items()]


def _cmd_info(args: argparse.Namespace) -> int:
    if args.plot:
        check_writable(Path(args.plot), "--plot")
    cams = _all_cameras(args)
    if args.plot and len(cams) > 1:
        raise UsageError(f"--plot draws one camera; the file has {len(cams)}: pick one with --camera")
    summaries = [(label, cam, _summary(cam)) for label, cam in cams]
    if args.json:
        docs = [{"source": label, **s} for label, _, s in summaries]
        print(json.dumps(docs[0] if len(docs) == 1 else docs, indent=2))
    else:
        for label, cam, s in summaries:
            _print_info(label, cam, s)
        if args.example:
            comment = _example_comment(args.example)
            if comment:
                print(f"  about: {comment}")
    if args.plot:
        _plot(cams[0][1], Path(args.plot))
        if not args.json:
            print(f"  plot written to {args.plot}")
    return 0


# ------------------------------------------------------------------ convert
def _cmd_examples(args: argparse.Namespace) -> int:
    for name in example_names():
        cam = load_example(name)
        print(f"{name:16s} {cam.model:16s} {cam.width}x{cam.height}  {_example_comment(name)}")
    return 0


