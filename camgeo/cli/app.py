"""The ``camgeo`` command line: inspect, convert and use camera files.

Commands (``camgeo COMMAND --help`` shows each one with examples)::

    camgeo info    CAMERA [--json] [--plot out.png]
    camgeo convert CAMERA --to FORMAT|MODEL -o OUT
    camgeo warp    IMAGE|DIR --from CAMERA --to CAMERA|erp -o OUT
    camgeo rays    CAMERA -o rays.npz
    camgeo calibrate PHOTOS... --board SPEC|FILE [--model M ...] -o OUT
    camgeo examples

``CAMERA`` is a camera file in any format camgeo reads (see ``docs/io.md``) or
``example:NAME`` for one of the embedded example cameras (``camgeo examples``
lists them); ``--example NAME`` is the same for commands with one camera.

Exit status: 0 on success, 2 for usage errors, 1 for errors while running
(unreadable file, impossible conversion, a missing optional package: the message names the
pip extra that installs it), 141 when the reader of the output has gone (``| head``);
messages name the file concerned.  Every
error is one line on stderr; ``camgeo --debug COMMAND ...`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from ._common import (
    CLIError,
    _add_camera,
)
from ._util import (
    ArgumentParser,
    finite_float,
    int_in_range,
    package_version,
    positive_finite,
)
from ._util import run_command as _run_command
from .convert import _cmd_convert
from .info import _cmd_examples, _cmd_info
from .warp import _cmd_rays, _cmd_warp

__all__ = ["main", "build_parser"]


# ------------------------------------------------------------------- parser
_EPILOG = """examples:
  camgeo info --example kb_fisheye_200
  camgeo convert calib.yaml --to double_sphere -o ds.json
  camgeo warp frames/ --from cam.json --to erp --pitch-deg 10 -o erp_frames/
  camgeo rays --example kitti360_mei -o rays.npz
"""


#: the flags that set what camgeo.io's messages ask for as keyword arguments (see _cliutil.cli_flags)
_FLAGS = {"image_size": "--image-size WxH", "format": "--format FMT", "camera": "--camera KEY", "model": "--opencv-model"}


def build_parser() -> argparse.ArgumentParser:
    """The ``argparse`` parser of the ``camgeo`` command."""
    parser = ArgumentParser(
        prog="camgeo", description="Inspect, convert and use camera models and camera files.",
        epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"camgeo {package_version(__version__)}",
                        help="print the installed camgeo-dac version and exit")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    def cmd(name: str, help: str, example: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help, epilog=f"example:\n  {example}",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(_parser=p)
        return p

    p = cmd("info", "describe a camera: model, parameters, field of view, valid region",
            "camgeo info --example kb_fisheye_200   |   camgeo info cameras.txt --camera 1 --json")
    _add_camera(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    p.add_argument("--plot", metavar="OUT.png", help="also draw the valid mask and iso-angle contours")
    p.set_defaults(func=_cmd_info)

    p = cmd("convert", "convert a camera file to another format, or fit another camera model",
            "camgeo convert cameras.txt --to kalibr -o camchain.yaml\n"
            "  camgeo convert --example kb_fisheye_200 --to double_sphere -o ds.json\n"
            "  camgeo convert --example scannetpp_kb --to pinhole --fov-deg 90 -o undistorted.json")
    _add_camera(p)
    p.add_argument("--to", metavar="FORMAT|MODEL",
                   help="output format name or camera model to fit (default: format from -o's extension)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output camera file")
    p.add_argument("--out-format", metavar="FMT", help="output format when --to names a model")
    p.add_argument("--max-angle-deg", type=positive_finite("--max-angle-deg"),
                   help="fit only rays within this angle of the axis")
    p.add_argument("--fov-deg", type=positive_finite("--fov-deg"), nargs="+", metavar="DEG",
                   help="with --to pinhole: FoV (horizontal [vertical]) of the undistorted camera")
    p.add_argument("--samples", type=int_in_range("--samples", 2, 4096), default=64,
                   help="fit grid samples along the longer side (64)")
    p.set_defaults(func=_cmd_convert)

    p = cmd("warp", "resample an image (or a folder of images) from one camera into another or into ERP",
            "camgeo warp fisheye.png --from example:kb_fisheye_200 --to erp --erp-height 1400 -o erp.png")
    p.add_argument("image", metavar="IMAGE", help="input image or folder of images")
    p.add_argument("--from", dest="src", required=True, metavar="CAMERA", help="camera of the input (file or example:NAME)")
    p.add_argument("--to", dest="dst", required=True, metavar="CAMERA|erp",
                   help="output camera (file or example:NAME) or 'erp' for a DAC ERP patch")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output image (or folder)")
    p.add_argument("--pitch-deg", type=finite_float("--pitch-deg"), default=0.0,
                   help="upward pitch of the source camera (degrees)")
    p.add_argument("--roll-deg", type=finite_float("--roll-deg"), default=0.0,
                   help="roll of the source camera (degrees)")
    p.add_argument("--erp-height", type=int_in_range("--erp-height", 2, 1 << 19), default=1400,
                   help="height of the full ERP (DAC: 1400)")
    p.add_argument("--size", metavar="HxW", help="ERP patch size (default: just covers the camera's FoV)")
    p.add_argument("--interpolation", choices=["bilinear", "nearest"], default="bilinear")
    p.add_argument("--mask", action="store_true", help="also write OUT_valid.png masks")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    _add_camera(p, positional=False)
    p.set_defaults(func=_cmd_warp)

    p = cmd("rays", "write the unit ray of every pixel and the valid mask",
            "camgeo rays camera.json -o rays.npz   (arrays 'rays' (H, W, 3) float32 and 'valid' (H, W) bool)")
    _add_camera(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz|OUT.npy",
                   help=".npz: arrays rays + valid; .npy: rays, and the mask in OUT_valid.npy")
    p.set_defaults(func=_cmd_rays)

    from .calibrate import add_parser as add_calibrate

    add_calibrate(cmd)

    p = cmd("examples", "list the embedded example cameras", "camgeo examples")
    p.set_defaults(func=_cmd_examples)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the ``camgeo`` command; returns the exit status.

    Errors are one line on stderr (exit 2: usage, 1: while running); ``--debug``
    re-raises them with their traceback.
    """
    from ..io import CameraFileError

    parser = build_parser()
    args = parser.parse_args(argv)
    return _run_command("camgeo", args.func, args, debug=args.debug,
                        expected=(CLIError, CameraFileError, ValueError, TypeError, OSError),
                        parser=getattr(args, "_parser", parser), flags=_FLAGS)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
