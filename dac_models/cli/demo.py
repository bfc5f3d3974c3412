"""``dac demo``: synthetic pinhole / fisheye / 360 scenes predicted by a model, or one image of the user's."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from camgeo.cli._util import check_writable, int_in_range, positive_finite

from ._common import (
    CLIError,
    add_image_size_arg,
    add_model_args,
    angle_deg,
    camera_of_image,
    check_device,
    existing_file,
    predictor,
)


def _cmd_demo(args: argparse.Namespace) -> int:
    from ..demo import run_demo, run_on_image

    check_writable(Path(args.output), "-o", folder=True)
    check_device(args.device)
    if (args.image is None) != (args.camera is None):
        raise CLIError("--image and --camera go together (your image and its camera file)")
    if args.depth is not None and args.image is None:
        raise CLIError("--depth needs --image and --camera")
    if args.image is not None:  # the image and its camera checked before the model loads
        existing_file(args.image, "--image", "an image file")
        if args.depth is not None:
            existing_file(args.depth, "--depth", "a ground-truth depth file")
        notes: list = []
        camera = camera_of_image(args.camera, args.image_size, args.image, notes)
        for line in notes:
            print(f"dac demo: {line}")
    elif args.image_size is not None:
        raise CLIError("--image-size goes with --image and --camera")
    if args.outdoor:
        args.kind = "outdoor"
    if args.weights is None:  # the shipped model of the scenes asked for
        args.weights = "outdoor" if args.kind == "outdoor" and args.image is None else "default"
    dac, untrained = predictor(args)
    if args.image is None:
        run_demo(dac, untrained, size=args.size, kind=args.kind, seed=args.seed, output=args.output)
        return 0
    if untrained:
        print(f"dac demo: warning: {args.random_init} is randomly initialised (UNTRAINED): its depth is meaningless",
              file=sys.stderr)
    run_on_image(dac, args.image, camera, depth=args.depth, depth_scale=args.depth_scale, depth_kind=args.depth_kind,
                 pitch=math.radians(args.pitch_deg), roll=math.radians(args.roll_deg), max_depth=args.max_depth,
                 output=args.output, label=f"{dac.name} (UNTRAINED)" if untrained else f"{dac.name} ({dac.source})")
    return 0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("demo", help="render synthetic pinhole / 200 deg fisheye / 360 scenes and predict them",
                       description="Render synthetic scenes for a perspective, a 200 degree Kannala-Brandt fisheye "
                                   "and a 360 ERP camera, predict them and write a figure and metrics (needs no "
                                   "downloads with the default model); or, with --image and --camera, predict your "
                                   "own image, and score it against --depth when given.")
    add_model_args(p, "use an untrained randomly initialised model (default dac_tiny); labelled UNTRAINED")
    p.add_argument("--size", choices=("small", "medium", "large"), default="medium", help="image sizes")
    p.add_argument("--kind", choices=("indoor", "outdoor"), default="indoor",
                   help="scene type: indoor rooms (default model) or streets (world version 3; outdoor model)")
    p.add_argument("--outdoor", action="store_true",
                   help="street scenes seen by a pinhole, KITTI-360's Mei fisheye and a 360 ERP, predicted by the "
                        "shipped outdoor model dac_outdoor_synthetic (short for --kind outdoor)")
    p.add_argument("--seed", type=int_in_range("--seed", 0, 2**32 - 1), default=0, help="scene seed")
    p.add_argument("-o", "--output", default="dac_demo", metavar="OUT", help="output directory (default dac_demo)")
    g = p.add_argument_group("your own image (instead of the synthetic scenes)")
    g.add_argument("--image", default=None, help="an image file")
    g.add_argument("--camera", default=None, help="its camera file (any camgeo format) or example:NAME")
    add_image_size_arg(g)
    g.add_argument("--pitch-deg", type=angle_deg("--pitch-deg"), default=0.0,
                   help="camera pitch up, degrees in [-90, 90]")
    g.add_argument("--roll-deg", type=angle_deg("--roll-deg"), default=0.0, help="camera roll, degrees in [-90, 90]")
    g.add_argument("--depth", default=None, help="ground-truth depth (16-bit .png, .npy or .npz; 0 = none): "
                                                 "then the metrics are reported")
    g.add_argument("--depth-scale", type=positive_finite("--depth-scale"), default=1000.0, help="PNG units per metre (1000: mm; KITTI: 256)")
    g.add_argument("--depth-kind", choices=("z", "range"), default="z",
                   help="what the ground truth holds: z-depth (most sensors) or range along the ray")
    g.add_argument("--max-depth", type=positive_finite("--max-depth"), default=None,
                   help="ignore ground truth beyond this many metres (default: the model's depth range)")
    # --weights left out: the shipped model of the scenes (default indoors, outdoor with --outdoor)
    p.set_defaults(func=_cmd_demo, weights=None)
