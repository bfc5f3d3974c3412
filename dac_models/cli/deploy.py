"""``dac export --format onnx``: one ONNX graph for one camera (or the bare network); the flags it adds."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from camgeo.cli._util import UsageError, check_writable, finite_float

from ._common import load_camera, resolution_arg

__all__ = ["add_onnx_arguments", "export_onnx_command"]


def add_onnx_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--format onnx`` flags of ``dac export``."""
    p.add_argument("--format", choices=("safetensors", "onnx"), default="safetensors",
                   help="safetensors (default): a training checkpoint as shipped weights; onnx: one ONNX graph of "
                        "the whole predictor for one camera (needs --camera; pip install 'camgeo-dac[deploy]')")
    p.add_argument("--weights", default=None,
                   help="--format onnx: the model ('default', a released name, a checkpoint, or CHECKPOINT)")
    p.add_argument("--camera", default=None, metavar="CAMERA_FILE",
                   help="--format onnx: the camera of every image the graph will take (its size is the input's)")
    p.add_argument("--resolution", type=resolution_arg, default="train", metavar="RULE",
                   help="--format onnx: test resolution (train, paper, area, canonical, or a ratio in (0, 1])")
    p.add_argument("--opset", type=int, default=18,
                   help="--format onnx: ONNX opset (default 18): >= 16 with --sampling grid_sample, >= 11 with "
                        "--sampling gather or --network-only")
    p.add_argument("--sampling", choices=("grid_sample", "gather"), default="grid_sample",
                   help="--format onnx: how the graph samples the fixed camera maps: grid_sample (default, ONNX "
                        "GridSample) or gather (precomputed bilinear taps, no GridSample op: for runtimes and "
                        "accelerator compilers without it; 2.4x the map bytes)")
    p.add_argument("--network-only", action="store_true",
                   help="--format onnx: the network alone on its ERP input (inputs image, lonlat, mask; output "
                        "depth at the canonical scale); the shapes and normalisation are in the file's metadata")
    p.add_argument("--pitch-deg", type=finite_float("--pitch-deg"), default=0.0,
                   help="--format onnx: camera pitch up, degrees (default 0), baked into the graph")
    p.add_argument("--roll-deg", type=finite_float("--roll-deg"), default=0.0,
                   help="--format onnx: camera roll, degrees (default 0)")
    p.add_argument("--exporter", choices=("auto", "torchscript", "dynamo"), default="auto",
                   help="--format onnx: torch.onnx exporter (auto: TorchScript, dynamo where it cannot)")


def export_onnx_command(args: argparse.Namespace) -> int:
    """``dac export --format onnx``: check the flags, export, print what was written."""
    from ..export import export_onnx
    from ..export.runtime import read_metadata

    if args.camera is None:
        raise UsageError("--format onnx needs --camera CAMERA_FILE: the graph is built for one camera")
    if args.output is None or Path(args.output).suffix != ".onnx":
        raise UsageError(f"--format onnx needs -o OUT.onnx (got {args.output!r})")
    if args.weights is not None and args.checkpoint is not None:
        raise UsageError(f"give the model once: CHECKPOINT {args.checkpoint!r} or --weights {args.weights!r}")
    if args.ema:
        raise UsageError("--ema applies to --format safetensors")
    if args.opset < 16 and args.sampling == "grid_sample" and not args.network_only:
        raise UsageError(f"--opset {args.opset} needs --sampling gather (or --network-only): ONNX GridSample, "
                         "the default sampling, is opset 16")
    out = Path(args.output)
    check_writable(out, "-o", parents=True)
    camera, _ = load_camera(args.camera)
    source: Any = args.checkpoint or args.weights or "default"
    path = export_onnx(source, camera, out, resolution=args.resolution, opset=args.opset,
                       pitch=math.radians(args.pitch_deg), roll=math.radians(args.roll_deg),
                       network_only=args.network_only, exporter=args.exporter, sampling=args.sampling)
    meta = read_metadata(path)
    h, w = meta["resolution"]["patch_hw"]
    what = "the network alone" if args.network_only else "the whole predictor"
    print(f"dac export: wrote {path} ({path.stat().st_size / 2**20:.1f} MiB): {what} for the "
          f"{camera.width}x{camera.height} {camera.model} camera, ERP patch {h}x{w}, weights "
          f"{meta['weights']['name']} (sha256 {meta['weights']['sha256'][:12]}), exporter {meta['exporter']}, "
          f"opset {meta['opset']}" + ("" if args.network_only else f", sampling {meta['sampling']}"))
    return 0
