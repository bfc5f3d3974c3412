"""The ``dac`` command: metric depth for any camera, evaluation, training, the model zoo, a demo.

Subcommands::

    dac predict INPUT... --camera CAMERA [--weights W] [--pitch-deg P --roll-deg R] -o OUT/
                        (INPUT: images, folders, globs, videos; torchrun -m dac_models predict shards them)
    dac demo [--weights W | --random-init] [--size small|medium|large] [-o OUT/]
    dac demo --weights W --image IMG --camera CAMERA [--depth GT --depth-scale S] [-o OUT/]
    dac models [--json] [--pretrained]
    dac download NAME... [--force]
    dac eval ...        (dac_models.evaluate.main)
    dac train ...       (dac_models.train.main)
    dac export CHECKPOINT [-o WEIGHTS.safetensors]

``CAMERA`` is a camera file in any format camgeo reads, or ``example:NAME`` for one of
camgeo's embedded example cameras (``camgeo examples``).  Exit status: 0 on success, 2 on a
usage error, 1 when an input, a checkpoint or a step fails (the message names it).  Every
error is one line on stderr; ``dac --debug COMMAND ...`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from camgeo._cliutil import (
    ArgumentParser,
    UsageError,
    check_writable,
    finite_float,
    positive_finite,
    run_command,
    wants_debug,
)

from .infer.video import IMAGE_EXTENSIONS
from .infer.writers import colorize_depth, write_prediction

__all__ = ["main", "build_parser", "write_prediction", "colorize_depth", "IMAGE_EXTENSIONS"]

_PASSTHROUGH = {"eval": "dac_models.evaluate", "train": "dac_models.train"}


class CLIError(Exception):
    """A failure reported as ``dac: error: ...`` with exit status 1."""


# ----------------------------------------------------------------- helpers
def _load_camera(spec: str) -> Any:
    import camgeo

    if spec.startswith("example:"):
        from camgeo.examples import load_example

        try:
            return load_example(spec.split(":", 1)[1])
        except ValueError as exc:
            raise CLIError(str(exc)) from None
    if Path(spec).is_dir():
        raise CLIError(f"camera file {spec!r} is a folder, not a camera file")
    if not Path(spec).is_file():
        raise CLIError(f"camera file {spec!r} does not exist (or use example:NAME)")
    return camgeo.load_camera(spec)


def check_device(spec: Optional[str], flag: str = "--device") -> Optional[str]:
    """``spec`` if it names a usable Torch device; ``UsageError`` (not a device) or ``CLIError`` (absent)."""
    if spec is None:
        return None
    import torch

    try:
        dev = torch.device(spec)
    except (RuntimeError, ValueError, TypeError):
        raise UsageError(f"{flag} {spec!r} is not a Torch device (e.g. cpu, cuda, cuda:1, mps)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise CLIError(f"{flag} {spec}: CUDA is not available on this machine (use --device cpu)")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise CLIError(f"{flag} {spec}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type == "mps" and not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
        raise CLIError(f"{flag} {spec}: MPS is not available on this machine (use --device cpu)")
    elif dev.type not in ("cpu", "cuda", "mps"):
        raise CLIError(f"{flag} {spec}: dac supports cpu, cuda and mps devices")
    return spec


def _predictor(args: argparse.Namespace) -> Any:
    from .infer import DepthAnyCamera

    kw = dict(device=check_device(args.device), precision=args.precision)
    if getattr(args, "resolution", None) is not None:
        kw["resolution"] = args.resolution
    if getattr(args, "random_init", None):
        import torch

        from . import create_model

        torch.manual_seed(getattr(args, "seed", 0) or 0)
        return DepthAnyCamera(create_model(args.random_init), **kw), True
    return DepthAnyCamera(args.weights, **kw), False


def _expand_images(paths: Sequence[str]) -> List[Path]:
    out: List[Path] = []
    for s in paths:
        p = Path(s)
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS)
            if not found:
                raise CLIError(f"directory {s!r} holds no images ({', '.join(IMAGE_EXTENSIONS)})")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise CLIError(f"image {s!r} does not exist")
    return out


# ----------------------------------------------------------------- commands
def _split_inputs(specs: Sequence[str], sequence: bool) -> Tuple[List[Path], List[Any]]:
    """``(images, sequences)``: video files are sequences; folders and globs too with ``--sequence``."""
    import glob as _glob

    from .infer.video import is_video_path

    images: List[Path] = []
    seqs: List[Any] = []
    loose: List[Path] = []
    for s in specs:
        p = Path(s)
        if p.is_file() and is_video_path(p):
            seqs.append(s)
        elif sequence and (p.is_dir() or (not p.exists() and any(c in s for c in "*?["))):
            seqs.append(s)
        elif not p.exists() and any(c in s for c in "*?["):
            found = sorted(Path(q) for q in _glob.glob(s) if Path(q).suffix.lower() in IMAGE_EXTENSIONS)
            if not found:
                raise CLIError(f"the pattern {s!r} matches no image files")
            images += found
        else:
            (loose if sequence and p.is_file() else images).extend(_expand_images([s]))
    if loose:
        seqs.append(loose)
    return images, seqs


def _cmd_predict(args: argparse.Namespace) -> int:
    from .distributed import barrier, cleanup, init_distributed

    out = Path(args.output)
    check_writable(out, "-o", folder=True)
    check_device(args.device)
    camera = _load_camera(args.camera)
    images, seqs = _split_inputs(args.images, args.sequence)
    pitch = math.radians(args.pitch_deg)
    roll = math.radians(args.roll_deg)
    info = init_distributed("cuda" if _wants_cuda(args.device) else "cpu")
    if info.distributed and _wants_cuda(args.device):
        args.device = f"cuda:{info.local_rank}"
    try:
        dac, untrained = _predictor(args)
        if untrained and info.is_main:
            print(f"dac predict: warning: {args.random_init} is randomly initialised (UNTRAINED): its depth is "
                  "meaningless", file=sys.stderr)
        dac.plan(camera, pitch, roll)  # FoV / pitch errors before any file is read
        n_img = _predict_images(args, dac, camera, images, out, info, untrained)
        from .infer.video import FrameSource

        sources = [FrameSource(seq) for seq in seqs]
        used: Dict[str, int] = {}
        for seq, src in zip(seqs, sources):  # output folder names fixed up front: every rank agrees
            used[src.name] = used.get(src.name, -1) + 1
            name = src.name if used[src.name] == 0 else f"{src.name}_{used[src.name]}"
            _predict_sequence(args, dac, camera, seq, src, out / name, info, untrained)
        barrier()
    finally:
        cleanup()
    if info.is_main:
        what = [f"{n_img} prediction(s)"] if images else []
        what += [f"{len(seqs)} sequence(s)"] if seqs else []
        procs = f" with {info.world_size} processes" if info.distributed else ""
        print(f"dac predict: wrote {' and '.join(what)} to {out}/{procs} (16-bit PNG: {args.png_kind} x "
              f"{args.png_scale:g}, i.e. {'mm' if args.png_scale == 1000 else 'units'})")
    return 0


def _wants_cuda(device: Optional[str]) -> bool:
    if device is not None:
        return str(device).startswith("cuda")
    import torch

    return bool(torch.cuda.is_available())


def _predict_images(args: argparse.Namespace, dac: Any, camera: Any, images: List[Path], out: Path, info: Any,
                    untrained: bool) -> int:
    """Per-image files (``write_prediction``); image ``i`` is written by rank ``i % world_size``."""
    from .distributed import shard_indices
    from .infer import load_image

    stems: Dict[str, int] = {}
    names: List[str] = []
    for path in images:  # output names over the whole list, so that every rank agrees
        stem = path.stem
        if stem in stems:
            stems[stem] += 1
            stem = f"{stem}_{stems[stem]}"
        else:
            stems[stem] = 0
        names.append(stem)
    mine = list(shard_indices(len(images), info))
    it: Any = mine
    if not args.no_progress and len(mine) > 1 and info.is_main:
        from tqdm import tqdm

        it = tqdm(mine, desc="dac predict", unit="img")
    for i in it:
        path = images[i]
        image = load_image(path)
        try:
            pred = dac.predict(image, camera, pitch=math.radians(args.pitch_deg), roll=math.radians(args.roll_deg))
        except ValueError as exc:
            raise CLIError(f"{path}: {exc}") from None
        write_prediction(pred, image, out, names[i], png_scale=args.png_scale, png_kind=args.png_kind,
                         ply=not args.no_ply, preview=not args.no_preview,
                         extra={"image": str(path), "model": dac.name, "weights": dac.source, "untrained": untrained,
                                "weights_info": _weights_info(dac)})
    return len(images)


def _predict_sequence(args: argparse.Namespace, dac: Any, camera: Any, seq: Any, src: Any, folder: Path, info: Any,
                      untrained: bool) -> None:
    """One video / folder / glob: a depth PNG sequence, a preview video, PLYs every N frames, meta.json."""
    from .infer.video import write_sequence
    from .infer.writers import SequenceWriter

    name = folder.name
    writer = SequenceWriter(
        folder, png=not args.no_png, png_scale=args.png_scale, png_kind=args.png_kind,
        preview=not args.no_preview, preview_range=args.preview_range,
        fps=args.fps or src.fps, ply_every=args.ply_every,
        meta={"source": str(seq) if not isinstance(seq, list) else [str(p) for p in seq], "model": dac.name,
              "weights": dac.source, "weights_info": _weights_info(dac), "untrained": untrained,
              "precision": dac.precision,
              "processes": info.world_size})
    try:
        write_sequence(dac, src, camera, writer, pitch=math.radians(args.pitch_deg), roll=math.radians(args.roll_deg),
                       batch_size=args.batch_size, progress=False if args.no_progress else f"dac predict {name}",
                       dist=info)
    except ValueError as exc:
        raise CLIError(f"{seq}: {exc}") from None
    if writer.saturated and info.is_main:
        print(f"dac predict: warning: {name}: {writer.saturated} pixels exceed {65535 / args.png_scale:g} m and are "
              "saturated in the 16-bit PNGs (use --png-scale)", file=sys.stderr)


def _weights_info(dac: Any) -> Any:
    info = getattr(dac, "load_info", None)
    return info.to_dict() if info is not None else None


def _pretrained_rows() -> List[Dict[str, Any]]:
    """The shipped models and the released ones, with what is on disk (never touches the network)."""
    from .checkpoint import DEFAULT_MODEL_NAME, WEIGHTS_DIR
    from .hub import cached_files
    from .pretrained import get_pretrained_cfg, list_pretrained

    rows = []
    for w in sorted(WEIGHTS_DIR.glob("*.safetensors")):
        if w.with_suffix(".json").is_file():
            rows.append({"name": w.stem, "source": "shipped", "path": str(w), "available": True,
                         "size": w.stat().st_size + w.with_suffix(".json").stat().st_size, "revision": None,
                         "spec": "default" if w.stem == DEFAULT_MODEL_NAME else str(w),
                         "description": "shipped with dac_models" + (" (the default model)" if
                                                                     w.stem == DEFAULT_MODEL_NAME else "")})
    if not any(r["spec"] == "default" for r in rows):
        rows.insert(0, {"name": DEFAULT_MODEL_NAME, "source": "shipped", "path": "", "available": False, "size": None,
                        "revision": None, "spec": "default", "description": "the default model (not produced yet)"})
    for name in list_pretrained():
        cfg = get_pretrained_cfg(name)
        files = cached_files(cfg)
        weights = files[cfg.filename]
        rows.append({"name": name, "source": f"hub:{cfg.hf_hub_id}", "path": weights["path"] or "",
                     "available": weights["path"] is not None,
                     "size": sum(f["size"] or 0 for f in files.values()) if weights["path"] else None,
                     "revision": weights["revision"], "spec": name, "files": files, "description": cfg.description})
    return rows


def _size(n: Optional[int]) -> str:
    if n is None:
        return "-"
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return str(n)  # pragma: no cover


def _print_pretrained(rows: List[Dict[str, Any]]) -> None:
    from .hub import cache_dir

    print(f"Pretrained weights (hub cache: {cache_dir()}; `dac download NAME` fetches, `--weights NAME` uses):")
    for r in rows:
        state = "cached" if r["available"] and r["source"] != "shipped" else ("shipped" if r["available"] else
                                                                             "missing")
        rev = f"  rev {r['revision'][:12]}" if r.get("revision") else ""
        print(f"  {r['name']:<26} {state:<8} {_size(r['size']):>9}  {r['description']}{rev}")


def _cmd_models(args: argparse.Namespace) -> int:
    from .registry import get_registry

    reg = get_registry()
    if args.pretrained:
        rows = _pretrained_rows()
        if args.json:
            print(json.dumps({"pretrained": rows}, indent=2))
        else:
            _print_pretrained(rows)
        return 0
    doc: Dict[str, Any] = {"backbones": [], "heads": [], "models": [], "pretrained": _pretrained_rows()}
    for kind, key in (("backbone", "backbones"), ("head", "heads")):
        for e in reg.entries(kind):
            doc[key].append({"name": e.name, "plugin": e.plugin, "description": e.description})
    from . import get_model_config

    for e in reg.entries("model"):
        try:
            c = get_model_config(e.name)
            doc["models"].append({"name": e.name, "backbone": c.backbone, "head": c.head, "erp_height": c.erp_height,
                                  "patch_size": list(c.patch_size), "plugin": e.plugin, "description": e.description})
        except Exception as exc:  # noqa: BLE001 - list what works, flag what does not
            doc["models"].append({"name": e.name, "plugin": e.plugin, "error": f"{type(exc).__name__}: {exc}"})
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print("Backbones (also any timm model as timm:<name>):")
    for r in doc["backbones"]:
        print(f"  {r['name']:<34} {r['description']}  [{r['plugin']}]")
    print("Heads:")
    for r in doc["heads"]:
        print(f"  {r['name']:<34} {r['description']}  [{r['plugin']}]")
    print("Model configs (untrained structures: dac_models.create_model(name)):")
    for r in doc["models"]:
        if "error" in r:
            print(f"  {r['name']:<34} ERROR {r['error']}")
        else:
            print(f"  {r['name']:<34} {r['backbone']} + {r['head']}, ERP {r['erp_height']}, patch "
                  f"{r['patch_size'][0]}x{r['patch_size'][1]}")
    _print_pretrained(doc["pretrained"])
    return 0


def _cmd_download(args: argparse.Namespace) -> int:
    from .hub import fetch_pretrained, offline
    from .pretrained import get_pretrained_cfg, list_pretrained
    from .registry import UnknownNameError, get_registry

    if offline():
        raise CLIError("HF_HUB_OFFLINE is set: downloading is off (unset it to fetch; `dac models --pretrained` "
                       "shows what is cached)")
    names = list_pretrained() if args.names == ["all"] else args.names
    cfgs = []
    for name in names:
        try:
            cfgs.append(get_pretrained_cfg(get_registry().resolve_alias(name)))
        except UnknownNameError as exc:
            raise CLIError(f"{exc} (or 'all')") from None
    for cfg in cfgs:
        got = fetch_pretrained(cfg, download=True, verify=True, force=args.force)
        files = ", ".join(f"{Path(p).name} ({_size(Path(p).stat().st_size)})" for p in (got.weights, got.config) if p)
        what = "downloaded" if got.downloaded else "already cached"
        print(f"dac download: {cfg.name}: {what}, sha256 verified against the hub: {files}; revision "
              f"{got.revision or '?'}; in {Path(got.weights).parent}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .infer import default_weights_path, export_checkpoint

    dst = Path(args.output) if args.output is not None else default_weights_path()
    if dst.suffix != ".safetensors":
        raise UsageError(f"-o {dst}: the weights file must end in .safetensors (its .json is written beside it)")
    check_writable(dst, "-o", parents=True)
    p = export_checkpoint(args.checkpoint, dst, ema=args.ema)
    print(f"dac export: wrote {p} and {p.with_suffix('.json')}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo, run_on_image

    check_writable(Path(args.output), "-o", folder=True)
    check_device(args.device)
    if (args.image is None) != (args.camera is None):
        raise CLIError("--image and --camera go together (your image and its camera file)")
    if args.depth is not None and args.image is None:
        raise CLIError("--depth needs --image and --camera")
    if args.image is not None:
        camera = _load_camera(args.camera)
        if not Path(args.image).is_file():
            raise CLIError(f"image {args.image!r} does not exist")
        if args.depth is not None and not Path(args.depth).is_file():
            raise CLIError(f"ground-truth depth {args.depth!r} does not exist")
    dac, untrained = _predictor(args)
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


def _passthrough(name: str, argv: Sequence[str], debug: bool = False) -> int:
    modname = _PASSTHROUGH[name]
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        if exc.name == modname:
            print(f"dac {name}: not available: the module {modname} is not part of this installation yet",
                  file=sys.stderr)
            return 1
        raise
    fn = getattr(mod, "main", None)
    if not callable(fn):
        print(f"dac {name}: not available: {modname} has no main(argv)", file=sys.stderr)
        return 1
    # the module's main reports its own errors; this catches what escapes it (e.g. its imports)
    return run_command(f"dac {name}", lambda a: fn(list(a)), list(argv), debug=debug or wants_debug(argv))


# ------------------------------------------------------------------- parser
def _resolution_arg(text: str) -> Any:
    from .resolution import parse_resolution

    try:
        return parse_resolution(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_model_args(p: argparse.ArgumentParser, random_help: str) -> None:
    p.add_argument("--weights", default="default",
                   help="'default' (shipped model), a released name (dac models --pretrained; downloaded on first "
                        "use), a checkpoint directory, a .safetensors file with its .json, or an official .pt")
    p.add_argument("--random-init", nargs="?", const="dac_tiny", default=None, metavar="MODEL",
                   help=random_help)
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16", "fp16"), default="auto",
                   help="auto (default): bf16 on CPUs with native bfloat16, else fp32")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``dac`` (``eval`` and ``train`` forward their arguments)."""
    ap = ArgumentParser(prog="dac", description="Depth Any Camera: metric depth for any camera.")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_predict(sub)
    _add_demo(sub)
    _add_registry_commands(sub)
    for name, mod in _PASSTHROUGH.items():
        sp = sub.add_parser(name, help=f"see 'dac {name} --help' ({mod}.main)", add_help=False)
        sp.add_argument("rest", nargs=argparse.REMAINDER)
    return ap


def _add_predict(sub: Any) -> None:
    p = sub.add_parser("predict", help="predict metric depth for images, videos or frame sequences of one camera",
                       description="Predict metric depth. Per image: a 16-bit depth PNG (mm of range by default), "
                                   "range/z .npy files, a colour preview, a PLY point cloud and a JSON sidecar. Per "
                                   "video (or folder / glob with --sequence): OUT/NAME/depth/*.png, OUT/NAME/preview"
                                   ".mp4, PLYs every --ply-every frames and OUT/NAME/meta.json. Under torchrun "
                                   "(torchrun --nproc_per_node N -m dac_models predict ...) the images and frames are "
                                   "split between the processes; the files are those of one process.")
    p.add_argument("images", nargs="+", metavar="INPUT",
                   help="image files, folders, glob patterns (quoted) or video files (.mp4, .avi, ...)")
    p.add_argument("--camera", required=True, help="camera file (any camgeo format) or example:NAME")
    _add_model_args(p, "use an untrained randomly initialised model (default dac_tiny) -- for testing only")
    p.add_argument("--pitch-deg", type=finite_float("--pitch-deg"), default=0.0, help="camera pitch up, degrees")
    p.add_argument("--roll-deg", type=finite_float("--roll-deg"), default=0.0, help="camera roll, degrees")
    p.add_argument("--resolution", type=_resolution_arg, default="train", metavar="RULE",
                   help="test resolution: train (default), paper (the paper's rule), area, canonical, or a "
                        "ratio in (0, 1] (see dac_models.infer.forward_ratio)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output directory")
    p.add_argument("--png-scale", type=positive_finite("--png-scale"), default=1000.0,
                   help="PNG units per metre (1000: millimetres)")
    p.add_argument("--png-kind", choices=("range", "z"), default="range", help="depth stored in the PNG")
    p.add_argument("--no-ply", action="store_true", help="do not write the PLY point cloud")
    p.add_argument("--no-preview", action="store_true", help="do not write the preview PNG")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("videos and frame sequences")
    g.add_argument("--sequence", action="store_true",
                   help="treat each folder / glob (and the loose image files together) as the frames of one video")
    g.add_argument("--no-png", action="store_true", help="no depth PNG sequence")
    g.add_argument("--ply-every", type=int, default=0, metavar="N", help="a PLY every N frames (default: none)")
    g.add_argument("--preview-range", type=float, nargs=2, default=None, metavar=("NEAR", "FAR"),
                   help="metres of the preview's colour scale (default: the first frame's 2nd-98th percentiles)")
    g.add_argument("--fps", type=float, default=None, help="preview frame rate (default: the video's, else 10)")
    g.add_argument("--batch-size", type=int, default=1, help="frames per network call")
    p.set_defaults(func=_cmd_predict)


def _add_demo(sub: Any) -> None:
    p = sub.add_parser("demo", help="render synthetic pinhole / 200 deg fisheye / 360 scenes and predict them",
                       description="Render synthetic scenes for a perspective, a 200 degree Kannala-Brandt fisheye "
                                   "and a 360 ERP camera, predict them and write a figure and metrics (needs no "
                                   "downloads with the default model); or, with --image and --camera, predict your "
                                   "own image, and score it against --depth when given.")
    _add_model_args(p, "use an untrained randomly initialised model (default dac_tiny); labelled UNTRAINED")
    p.add_argument("--size", choices=("small", "medium", "large"), default="medium", help="image sizes")
    p.add_argument("--kind", choices=("indoor", "outdoor"), default="indoor", help="scene type")
    p.add_argument("--seed", type=int, default=0, help="scene seed")
    p.add_argument("-o", "--output", default="dac_demo", metavar="OUT", help="output directory (default dac_demo)")
    g = p.add_argument_group("your own image (instead of the synthetic scenes)")
    g.add_argument("--image", default=None, help="an image file")
    g.add_argument("--camera", default=None, help="its camera file (any camgeo format) or example:NAME")
    g.add_argument("--pitch-deg", type=finite_float("--pitch-deg"), default=0.0, help="camera pitch up, degrees")
    g.add_argument("--roll-deg", type=finite_float("--roll-deg"), default=0.0, help="camera roll, degrees")
    g.add_argument("--depth", default=None, help="ground-truth depth (16-bit .png, .npy or .npz; 0 = none): "
                                                 "then the metrics are reported")
    g.add_argument("--depth-scale", type=positive_finite("--depth-scale"), default=1000.0, help="PNG units per metre (1000: mm; KITTI: 256)")
    g.add_argument("--depth-kind", choices=("z", "range"), default="z",
                   help="what the ground truth holds: z-depth (most sensors) or range along the ray")
    g.add_argument("--max-depth", type=positive_finite("--max-depth"), default=None,
                   help="ignore ground truth beyond this many metres (default: the model's depth range)")
    p.set_defaults(func=_cmd_demo)


def _add_registry_commands(sub: Any) -> None:
    """``models``, ``download`` and ``export``: the registry, released weights, shipped weights."""
    p = sub.add_parser("models", help="list backbones, heads, model configs and pretrained weights")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--pretrained", action="store_true",
                   help="only the models with weights: shipped ones and the released ones, with what is cached")
    p.set_defaults(func=_cmd_models)

    p = sub.add_parser("download", help="fetch released weights into the Hugging Face cache and verify them",
                       description="Download released weights (dac models --pretrained lists them) into the standard "
                                   "Hugging Face cache (HF_HOME / HF_HUB_CACHE; HF_ENDPOINT and HF_TOKEN are honoured) "
                                   "and check each file's SHA-256 against the hub; cached files are re-checked.")
    p.add_argument("names", nargs="+", metavar="NAME", help="released names (arch.tag), or 'all'")
    p.add_argument("--force", action="store_true", help="download again even when cached")
    p.set_defaults(func=_cmd_download)

    p = sub.add_parser("export", help="write a training checkpoint as shipped weights (.safetensors + .json)")
    p.add_argument("checkpoint", help="run directory, checkpoint directory or .safetensors file")
    p.add_argument("-o", "--output", default=None, help="destination .safetensors (default: the shipped default)")
    p.add_argument("--ema", action="store_true", help="export the EMA weights")
    p.set_defaults(func=_cmd_export)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``dac``; returns the exit status (``dac`` console script).

    Errors are one line on stderr (exit 2: usage, 1: while running); ``dac --debug ...``
    re-raises them with their traceback.
    """
    from .checkpoint import CheckpointError

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = bool(argv) and argv[0] == "--debug"
    rest = argv[1:] if debug else argv
    if rest and rest[0] in _PASSTHROUGH:
        return _passthrough(rest[0], ([*rest[1:], "--debug"] if debug else rest[1:]), debug=debug)
    parser = build_parser()
    args = parser.parse_args(argv)
    sub = next(a for a in parser._actions if a.dest == "command").choices[args.command]  # type: ignore[attr-defined]
    return run_command(f"dac {args.command}", args.func, args, debug=args.debug,
                       expected=(CLIError, CheckpointError, ValueError, TypeError, OSError), parser=sub)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
