"""``camgeo convert``: a camera file to another format, or fitted by another model."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, Dict

from ._common import (
    CLIError,
    _camera_arg,
)
from ._util import (
    UsageError,
    check_writable,
)


def _cmd_convert(args: argparse.Namespace) -> int:
    from ..calib.fitting import fit
    from ..cameras import list_camera_models
    from ..cameras._registry import MODEL_ALIASES, model_class
    from ..io import list_formats, save_camera

    label, cam = _camera_arg(args)
    target = args.to
    out = Path(args.output)
    fmt = args.out_format
    models = list_camera_models()
    if target is not None and target not in models and target not in list_formats():
        try:  # a short name ("kb", "ds", "eucm" ...) stands for its model
            target = model_class(target).model
        except ValueError:
            raise UsageError(f"--to {target!r} is neither a format ({', '.join(list_formats())}) "
                             f"nor a camera model ({', '.join(models)}; short names: "
                             f"{', '.join(sorted(MODEL_ALIASES))})") from None
    if target in list_formats():
        if fmt is not None and fmt != target:
            raise UsageError(f"--to {target} and --format {fmt} disagree")
        fmt = target
        target = None
    if target is None and (args.fov_deg is not None or args.max_angle_deg is not None):
        raise UsageError("--fov-deg / --max-angle-deg apply when --to names a camera model")
    check_writable(out, "-o")
    if target is not None:
        kw: Dict[str, Any] = {"samples": args.samples}
        if args.max_angle_deg is not None:
            kw["max_angle"] = math.radians(args.max_angle_deg)
        if args.fov_deg is not None:
            kw["fov_deg"] = args.fov_deg if len(args.fov_deg) == 2 else args.fov_deg[0]
        try:
            res = fit(cam, target, **kw)
        except ValueError as exc:
            raise CLIError(f"{label}: cannot fit {target}: {exc}") from None
        if "fov_deg" in kw:
            fov = res.camera.fov()
            print(f"undistorted pinhole for {label} ({cam.model}): {res.camera.width}x{res.camera.height} px covering "
                  f"{math.degrees(fov.horizontal):.1f} x {math.degrees(fov.vertical):.1f} deg at the source's centre "
                  f"resolution; the source differs from the best pinhole over that cone by rms {res.rms_px:.2f} px, "
                  f"max {res.max_px:.2f} px (its distortion)")
        else:
            print(f"fitted {target} to {label} ({cam.model}) over {res.n_samples} pixels up to "
                  f"{math.degrees(res.max_angle):.1f} deg: rms {res.rms_px:.4f} px, max {res.max_px:.4f} px")
        cam = res.camera
    save_camera(cam, out, format=fmt)
    print(f"wrote {out} ({cam.model}, {cam.width}x{cam.height})")
    return 0


# --------------------------------------------------------------------- warp
