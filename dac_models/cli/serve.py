"""``dac serve``: the local web demo (Gradio) -- a photo and its camera in, metric depth and a point cloud out."""

from __future__ import annotations

import argparse
import importlib.util
from typing import Any

from camgeo.cli._util import int_in_range, positive_finite

from ._common import CLIError, check_device


def _cmd_serve(args: argparse.Namespace) -> int:
    check_device(args.device)
    if importlib.util.find_spec("gradio") is None:
        raise CLIError("dac serve needs Gradio: pip install 'camgeo-dac[web]'")
    from ..web.server import serve

    try:
        return serve(args.weights, args.host, args.port, random_init=args.random_init, device=args.device,
                     max_pixels=int(args.max_megapixels * 1e6))
    except OSError as exc:
        raise CLIError(f"--host {args.host} --port {args.port}: cannot serve there ({exc}); pick another --port") from None


def add_parser(sub: Any) -> None:
    p = sub.add_parser("serve", help="a local web demo: drop in a photo and its camera, see metric depth and the "
                                     "point cloud",
                       description="Start the web demo (Gradio) and print its URL; Ctrl-C stops it. The page takes "
                                   "a photo and its camera (a camera file in any format camgeo reads, a preset, or "
                                   "an estimate from the photo), pitch and roll (or auto), and the weights; it shows "
                                   "the range in metres, the ERP patch the network saw and a 3-D point cloud, and "
                                   "offers the range .npy, a 16-bit PNG, a PLY and the meta.json. Uploads and results "
                                   "are removed after an hour and when the server stops.")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only; another prints a warning -- the "
                        "demo has no login)")
    p.add_argument("--port", type=int_in_range("--port", 1, 65535), default=7860, help="TCP port (default 7860)")
    p.add_argument("--weights", default="default",
                   help="the weights the page starts with: 'default' (shipped model), a released name (dac models "
                        "--pretrained; downloaded on first use), or a checkpoint; the page also offers the others")
    p.add_argument("--random-init", nargs="?", const="dac_tiny", default=None, metavar="MODEL",
                   help="start with an untrained randomly initialised model (default dac_tiny) -- for testing only")
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--max-megapixels", type=positive_finite("--max-megapixels"), default=50.0,
                   help="largest photo taken, megapixels (default 50)")
    p.set_defaults(func=_cmd_serve)
