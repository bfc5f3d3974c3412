"""``dac predict``: metric depth for images, folders, globs, videos (sharded under torchrun) and robot recordings."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple

from camgeo.cli._util import UsageError, check_writable, finite_float, int_in_range, positive_finite

from ..infer.gravity import AUTO
from ..infer.video import IMAGE_EXTENSIONS
from ..infer.writers import unique_names, write_prediction
from ._common import (
    AUTO_CAMERA,
    EXIF,
    CLIError,
    add_image_size_arg,
    add_model_args,
    add_runtime_args,
    angle_deg,
    check_device,
    check_runtime_args,
    fit_camera,
    load_camera,
    predictor,
    resolution_arg,
    weights_info,
)
from ._predict_recording import _add_recording_args, _cmd_recording, _recording_inputs

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel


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


def _split_inputs(specs: Sequence[str], sequence: bool) -> Tuple[List[Path], List[Any]]:
    """``(images, sequences)``: video files are sequences; folders and globs too with ``--sequence``."""
    import glob as _glob

    from ..infer.video import is_video_path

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


class _Inputs:
    """The images and sequences of ``dac predict``, checked before any model is loaded.

    ``cameras[i]`` is the camera of ``images[i]`` and ``seq_cameras[j]`` that of sequence ``j``
    (the camera file's, or it scaled for a resized image); ``first`` is the first image,
    decoded while checking it.  Every other image is checked from its header (exists, is an
    8-bit image, has a size the camera fits); a body damaged after the header is found when
    it is read, naming the file.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        from ..infer import image_size, load_image
        from ..infer.video import FrameSource

        self.images, self.seqs = _split_inputs(args.images, args.sequence)
        self.sources = [FrameSource(seq) for seq in self.seqs]  # opens videos: errors before the model
        self.first: Any = None
        self.cameras: List[Any] = []  # of each image
        self.seq_cameras: List[Any] = []  # of each sequence
        self.notes: List[str] = []
        self.camera: Any = None  # the camera file's (None with --camera exif / auto)

        def first_size() -> Optional[Tuple[Tuple[int, int], str]]:
            if self.images:
                self.first = load_image(self.images[0])
                return (self.first.shape[1], self.first.shape[0]), str(self.images[0])
            for seq, src in zip(self.seqs, self.sources):
                size = src.frame_size()
                if size is not None:
                    return size, f"the first frame of {seq}"
            return None

        self.upright = [args.camera in (EXIF, AUTO_CAMERA)] * len(self.images)  # read image i turned upright
        if args.camera in (EXIF, AUTO_CAMERA):  # each photo's own camera, the photos upright
            from ._photo_cameras import photo_cameras

            self.cameras, self.notes = photo_cameras(self.images, args.camera, self.seqs, args.image_size,
                                                     not args.no_progress)
            self.first = load_image(self.images[0], upright=True) if self.images else None
            return
        self.camera, note = load_camera(args.camera, args.image_size, first_size)
        self.notes = [note] if note else []
        if self.images and self.first is None:
            self.first = load_image(self.images[0])
        cache: Dict[Tuple[int, int], Any] = {}
        for i, path in enumerate(self.images):
            size = (self.first.shape[1], self.first.shape[0]) if i == 0 else image_size(path)
            try:
                self.cameras.append(fit_camera(self.camera, size, str(path), args.camera, cache, self.notes))
            except CLIError as exc:
                self.cameras.append(self._fit_turned(i, path, args.camera, cache, exc))
        for seq, src in zip(self.seqs, self.sources):
            frame_size = src.frame_size()
            self.seq_cameras.append(self.camera if frame_size is None else
                                    fit_camera(self.camera, frame_size, str(seq), args.camera, cache, self.notes))

    def _fit_turned(self, i: int, path: Path, spec: str, cache: Dict[Tuple[int, int], Any], mismatch: CLIError) -> Any:
        """The camera of image ``i`` read upright, when only its EXIF-turned size fits the camera (else ``mismatch``).

        A camera calibrated on photos that were turned upright (``cv2.imread``'s default) describes the
        portrait size of a phone photo stored landscape; exactly one orientation fits, so it is taken.
        """
        from camgeo.io import CameraFileError
        from camgeo.io.exif import read_exif

        from ..infer import load_image

        try:
            exif = read_exif(path)
        except CameraFileError:
            exif = None
        if exif is None or not exif.swaps_sides:
            raise mismatch
        turned = exif.upright_size()
        try:
            cam = fit_camera(self.camera, turned, str(path), spec, cache, self.notes)
        except CLIError:
            raise mismatch from None  # neither size fits: the stored one is the one to report
        self.notes.append(f"{path}: stored {exif.width}x{exif.height}, its EXIF orientation turns it to "
                          f"{turned[0]}x{turned[1]}, which {spec} fits: read upright")
        self.upright[i] = True
        if i == 0:
            self.first = load_image(path, upright=True)
        return cam


def _cmd_predict(args: argparse.Namespace) -> int:
    from ..distributed import barrier, cleanup, init_distributed

    check_runtime_args(args)
    if _recording_inputs(args):
        return _cmd_recording(args, _angles)
    if args.camera is None:
        raise UsageError("the following arguments are required: --camera (a camera file or example:NAME; for photos "
                         "also exif or auto, the camera from each photo; a recording's camera may come from "
                         "--camera-info-topic)")
    out = Path(args.output)
    check_writable(out, "-o", folder=True)
    check_device(args.device)
    if args.preview_range is not None and not args.preview_range[1] > args.preview_range[0]:
        raise CLIError(f"--preview-range needs NEAR < FAR (metres), got {args.preview_range[0]:g} "
                       f"{args.preview_range[1]:g}")
    inputs = _Inputs(args)  # every input and the camera checked before torch or a model is loaded
    pitch, roll = _angles(args)
    info = init_distributed("cuda" if _wants_cuda(args.device) else "cpu")
    if info.distributed and _wants_cuda(args.device):
        args.device = f"cuda:{info.local_rank}"
    try:
        if info.is_main:
            for note in inputs.notes:
                print(f"dac predict: {note}")
        dac, untrained = predictor(args)
        if untrained and info.is_main:
            print(f"dac predict: warning: {args.random_init} is randomly initialised (UNTRAINED): its depth is "
                  "meaningless", file=sys.stderr)
        for cam in dict.fromkeys([*inputs.cameras, *inputs.seq_cameras]):  # FoV / pitch errors before any prediction
            dac.plan(cam, 0.0 if pitch == AUTO else pitch, 0.0 if roll == AUTO else roll)
        n_img = _predict_images(args, dac, inputs, out, info, untrained, (pitch, roll))
        folders = unique_names([src.name for src in inputs.sources])  # fixed up front: every rank agrees
        for seq, src, cam, name in zip(inputs.seqs, inputs.sources, inputs.seq_cameras, folders):
            _predict_sequence(args, dac, cam, seq, src, out / name, info, untrained)
        barrier()
    finally:
        cleanup()
    if info.is_main:
        what = [f"{n_img} prediction(s)"] if inputs.images else []
        what += [f"{len(inputs.seqs)} sequence(s)"] if inputs.seqs else []
        procs = f" with {info.world_size} processes" if info.distributed else ""
        print(f"dac predict: wrote {' and '.join(what)} to {out}/{procs} (16-bit PNG: {args.png_kind} x "
              f"{args.png_scale:g}, i.e. {'mm' if args.png_scale == 1000 else 'units'})")
    return 0


def _angles(args: argparse.Namespace) -> Tuple[Any, Any]:
    """``(pitch, roll)`` in radians, or ``("auto", "auto")`` with ``--gravity auto``."""
    if args.gravity == AUTO:
        given = [f for f, v in (("--pitch-deg", args.pitch_deg), ("--roll-deg", args.roll_deg)) if v is not None]
        if given:
            raise CLIError(f"--gravity auto estimates pitch and roll from the image: drop {' and '.join(given)}")
        return AUTO, AUTO
    return math.radians(args.pitch_deg or 0.0), math.radians(args.roll_deg or 0.0)


def _wants_cuda(device: Optional[str]) -> bool:
    if device is not None:
        return str(device).startswith("cuda")
    import torch

    return bool(torch.cuda.is_available())


def _predict_images(args: argparse.Namespace, dac: Any, inputs: _Inputs, out: Path, info: Any,
                    untrained: bool, angles: Tuple[Any, Any]) -> int:
    """Per-image files (``write_prediction``); image ``i`` is written by rank ``i % world_size``."""
    from ..distributed import shard_indices
    from ..infer import load_image

    images = inputs.images
    names = unique_names([path.stem for path in images])  # over the whole list: every rank agrees
    mine = list(shard_indices(len(images), info))
    it: Any = mine
    if not args.no_progress and len(mine) > 1 and info.is_main:
        from tqdm import tqdm

        it = tqdm(mine, desc="dac predict", unit="img")
    for i in it:
        path = images[i]
        image = inputs.first if i == 0 else load_image(path, upright=inputs.upright[i])
        try:
            pred = dac.predict(image, inputs.cameras[i], pitch=angles[0], roll=angles[1])
        except ValueError as exc:
            raise CLIError(f"{path}: {exc}") from None
        write_prediction(pred, image, out, names[i], png_scale=args.png_scale, png_kind=args.png_kind,
                         ply=not args.no_ply, preview=not args.no_preview, ply_stride=args.ply_stride,
                         extra={"image": str(path), "model": dac.name, "weights": dac.source, "untrained": untrained,
                                "weights_info": weights_info(dac), "runtime": dac.runtime,
                                **({"camera_source": args.camera} if args.camera in (EXIF, AUTO_CAMERA) else {}),
                                **({"upright": True} if inputs.upright[i] else {})})
    return len(images)


def _predict_sequence(args: argparse.Namespace, dac: Any, camera: CameraModel, seq: Any, src: Any, folder: Path, info: Any,
                      untrained: bool) -> None:
    """One video / folder / glob: a depth PNG sequence, a preview video, PLYs every N frames, meta.json."""
    from ..infer.video import write_sequence
    from ..infer.writers import SequenceWriter

    name = folder.name
    writer = SequenceWriter(
        folder, png=not args.no_png, png_scale=args.png_scale, png_kind=args.png_kind,
        preview=not args.no_preview, preview_range=args.preview_range,
        fps=args.fps or src.fps, ply_every=args.ply_every, ply_stride=args.ply_stride,
        meta={"source": str(seq) if not isinstance(seq, list) else [str(p) for p in seq], "model": dac.name,
              "weights": dac.source, "weights_info": weights_info(dac), "untrained": untrained, "runtime": dac.runtime,
              "precision": dac.precision,
              "processes": info.world_size})
    try:
        pitch, roll = _angles(args)
        write_sequence(dac, src, camera, writer, pitch=pitch, roll=roll, gravity_every=args.gravity_every,
                       batch_size=args.batch_size, progress=False if args.no_progress else f"dac predict {name}",
                       dist=info, temporal=not args.per_frame)
    except ValueError as exc:
        raise CLIError(f"{seq}: {exc}") from None
    if writer.saturated and info.is_main:
        print(f"dac predict: warning: {name}: {writer.saturated} pixels exceed {65535 / args.png_scale:g} m and are "
              "saturated in the 16-bit PNGs (use --png-scale)", file=sys.stderr)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("predict", help="predict metric depth for images, videos or frame sequences of one camera",
                       description="Predict metric depth. Per image: a 16-bit depth PNG (mm of range by default), "
                                   "range/z .npy files, a colour preview, a PLY point cloud and a JSON sidecar. Per "
                                   "video (or folder / glob with --sequence): OUT/NAME/depth/*.png, OUT/NAME/preview"
                                   ".mp4, PLYs every --ply-every frames and OUT/NAME/meta.json. Under torchrun "
                                   "(torchrun --nproc_per_node N -m dac_models predict ...) the images and frames are "
                                   "split between the processes; the files are those of one process. A recording (ROS 1 .bag, "
                                   "ROS 2 bag folder, .mcap) with --image-topic: a new ROS 2 bag of 32FC1 range "
                                   "images on <ns>/depth with the input stamps, camera_info and, with --points, "
                                   "PointCloud2 (see docs/dac/recordings.md).")
    p.add_argument("images", nargs="+", metavar="INPUT",
                   help="image files, folders, glob patterns (quoted), video files (.mp4, .avi, ...), or one "
                        "recording (ROS 1 .bag, ROS 2 bag folder, .mcap; see --image-topic)")
    p.add_argument("--camera", default=None,
                   help="camera file (any camgeo format), example:NAME, 'exif' (each photo read upright with the "
                        "pinhole of its EXIF focal length; no distortion) or 'auto' (that pinhole, an image circle "
                        "or a 60 deg pinhole, refined by each photo's straight lines); exif and auto: photos only. "
                        "Required, except for a recording whose camera comes from a CameraInfo topic")
    add_image_size_arg(p)
    add_model_args(p, "use an untrained randomly initialised model (default dac_tiny) -- for testing only")
    add_runtime_args(p)
    p.add_argument("--pitch-deg", type=angle_deg("--pitch-deg"), default=None,
                   help="camera pitch up, degrees in [-90, 90] (default 0: level)")
    p.add_argument("--roll-deg", type=angle_deg("--roll-deg"), default=None,
                   help="camera roll, degrees in [-90, 90] (default 0)")
    p.add_argument("--gravity", choices=("given", "auto"), default="given",
                   help="auto: estimate pitch and roll from each image's straight lines (camgeo.estimate_gravity; "
                        "smoothed over a video's frames; an image without usable lines is taken as level, with a "
                        "warning); the values used are written to the *_meta.json / meta.json files")
    p.add_argument("--gravity-every", type=int_in_range("--gravity-every", 1, 1_000_000), default=1, metavar="N",
                   help="with --gravity auto on videos: estimate on every N-th frame")
    p.add_argument("--resolution", type=resolution_arg, default="train", metavar="RULE",
                   help="test resolution: train (default), paper (the paper's rule), area, canonical, or a "
                        "ratio in (0, 1] (see dac_models.infer.forward_ratio)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output directory")
    p.add_argument("--png-scale", type=positive_finite("--png-scale"), default=1000.0,
                   help="PNG units per metre (1000: millimetres)")
    p.add_argument("--png-kind", choices=("range", "z"), default="range", help="depth stored in the PNG")
    p.add_argument("--no-ply", action="store_true", help="do not write the PLY point cloud")
    p.add_argument("--ply-stride", type=int_in_range("--ply-stride", 1, 1 << 16), default=1, metavar="N",
                   help="PLYs hold every N-th pixel of every N-th row (default 1: all; 4: a sixteenth of the size)")
    p.add_argument("--no-preview", action="store_true", help="do not write the preview PNG")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("videos and frame sequences")
    g.add_argument("--sequence", action="store_true",
                   help="treat each folder / glob (and the loose image files together) as the frames of one video")
    g.add_argument("--no-png", action="store_true", help="no depth PNG sequence")
    g.add_argument("--ply-every", type=int_in_range("--ply-every", 0, 1 << 30), default=0, metavar="N",
                   help="a PLY every N frames (default 0: none; a sequence writes point clouds only on request)")
    g.add_argument("--preview-range", type=finite_float("--preview-range"), nargs=2, default=None,
                   metavar=("NEAR", "FAR"),
                   help="metres of the preview's colour scale (default: the first frame's 2nd-98th percentiles)")
    g.add_argument("--fps", type=positive_finite("--fps"), default=None,
                   help="preview frame rate (default: the video's, else 10)")
    g.add_argument("--batch-size", type=int_in_range("--batch-size", 1, 1 << 16), default=1,
                   help="frames per network call")
    g.add_argument("--per-frame", action="store_true",
                   help="estimate every frame's metric scale on its own (default: kept stable along the sequence)")
    _add_recording_args(p)
    p.set_defaults(func=_cmd_predict)
