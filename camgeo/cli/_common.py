"""What the ``camgeo`` subcommands share: the error type, limits, and reading CAMERA arguments."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple

from ..examples import EXAMPLES_DIR as _EXAMPLES_DIR
from ..examples import load_example
from ._util import (
    UsageError,
    int_pair,
)

if TYPE_CHECKING:
    from ..cameras.base import CameraModel

_IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".exr", ".pgm", ".ppm")


class CLIError(Exception):
    """A runtime error reported as ``camgeo: error: ...`` with exit status 1."""


#: Largest image ``warp`` writes and largest ray grid ``rays`` computes (pixels): checked
#: before anything is allocated.
MAX_OUTPUT_PIXELS = 1 << 28


# ------------------------------------------------------------------ cameras
def _example_comment(name: str) -> str:
    try:
        return str(json.loads((_EXAMPLES_DIR / f"{name}.json").read_text()).get("comment", ""))
    except (OSError, ValueError):
        return ""


def _parse_size(text: Optional[str], flag: str, order: str = "WxH") -> Optional[Tuple[int, int]]:
    return None if text is None else int_pair(text, flag, order)


def _load(spec: str, args: argparse.Namespace) -> Tuple[str, CameraModel]:
    """(label, camera) for a CAMERA argument (file or example:NAME)."""
    from ..io import load_camera

    if spec.startswith("example:"):
        name = spec.split(":", 1)[1]
        try:
            return f"example {name}", load_example(name)
        except ValueError as exc:
            raise CLIError(str(exc)) from None
    path = Path(spec)
    if not path.exists():
        raise CLIError(f"{spec}: no such camera file")
    if path.is_dir():
        raise CLIError(f"{spec}: is a folder, not a camera file")
    opts: Dict[str, Any] = {}
    size = _parse_size(getattr(args, "image_size", None), "--image-size")
    if size is not None:
        opts["image_size"] = size
    if getattr(args, "opencv_model", None):
        opts["model"] = args.opencv_model
    return spec, load_camera(path, format=getattr(args, "format", None), camera=getattr(args, "camera", None), **opts)


def _camera_arg(args: argparse.Namespace) -> Tuple[str, CameraModel]:
    exif = getattr(args, "exif", None)
    given = [flag for flag, v in (("CAMERA", args.camera_file), ("--example", args.example), ("--exif", exif)) if v]
    if len(given) > 1:
        raise UsageError(f"give one of CAMERA, --example NAME or --exif PHOTO, not both {' and '.join(given)}")
    if args.example:
        return _load(f"example:{args.example}", args)
    if exif:
        from ..io.exif import read_exif

        e = read_exif(exif)
        return f"{exif} ({e.describe()})", e.camera()
    if not args.camera_file:
        raise UsageError("a CAMERA file (or --example NAME, or --exif PHOTO) is required")
    return _load(args.camera_file, args)


def _add_camera(p: argparse.ArgumentParser, positional: bool = True) -> None:
    if positional:
        p.add_argument("camera_file", nargs="?", metavar="CAMERA", help="camera file (any supported format)")
        p.add_argument("--example", metavar="NAME", help="use an embedded example camera instead of a file")
        p.add_argument("--exif", metavar="PHOTO", help="use the pinhole of a photo's EXIF focal length (the upright "
                                                       "photo; camgeo.camera_from_exif) instead of a file")
    p.add_argument("--format", metavar="FMT", help="input format (default: detected from the content)")
    p.add_argument("--camera", metavar="KEY", help="which camera of a multi-camera file")
    p.add_argument("--image-size", metavar="WxH", help="image size for files that lack it (DAC samples, omnidir)")
    p.add_argument("--opencv-model", choices=["opencv", "kannala_brandt"],
                   help="model of an OpenCV file with 4 ambiguous coefficients")


