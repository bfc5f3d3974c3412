"""What every ``dac`` subcommand shares: the error type, camera and device checks, the model options."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, Optional, Tuple

from camgeo.cli._util import UsageError, int_pair

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

Size = Tuple[int, int]

#: the flags that set what library messages ask for as keyword arguments (camgeo.cli._util.cli_flags)
FLAGS = {"image_size": "--image-size WxH"}
#: ``--camera exif``: each photo's pinhole from its EXIF focal length (``dac predict`` on photos only).
EXIF = "exif"
#: ``--camera auto``: each photo's camera from its EXIF and its straight lines (``dac predict`` on photos only).
AUTO_CAMERA = "auto"


class CLIError(Exception):
    """A failure reported as ``dac: error: ...`` with exit status 1."""


def _load_with_plugins(spec: str) -> Any:
    """``camgeo.load_camera(spec)``; a file no built-in format reads is tried again once the plugins'
    camera formats are installed (loading plugins only then keeps the common path fast)."""
    import camgeo
    from camgeo.io import CameraFileError

    try:
        return camgeo.load_camera(spec)
    except CameraFileError as exc:
        if "not a camera format camgeo reads" not in str(exc):
            raise
        from ..registry import autoload_enabled, get_registry

        if not autoload_enabled() or not get_registry().entries("camera_format"):
            raise
    return camgeo.load_camera(spec)


def load_camera(spec: str, image_size: Optional[Size] = None,
                probe: Optional[Callable[[], Optional[Tuple[Size, str]]]] = None) -> Tuple[Any, Optional[str]]:
    """``(camera, note)``: the camera of ``--camera spec`` and, when its size was not the file's, where it came from.

    A camera file that stores no image size (DAC samples, OpenCV omnidir, ORB-SLAM2 files)
    takes ``image_size`` (``--image-size``), else ``probe()``'s ``((w, h), name)`` -- the first
    input's size.  A camera that has a size must agree with ``--image-size`` (an image of
    another size is fitted by :func:`fit_camera`, not by ``--image-size``).
    """
    import camgeo
    from camgeo.io import CameraFileError

    if spec in (EXIF, AUTO_CAMERA):
        raise CLIError(f"--camera {spec} (each photo's own camera) works for photos given to dac predict; "
                       "here give a camera file or example:NAME")
    if spec.startswith("example:"):
        from camgeo.examples import load_example

        try:
            cam = load_example(spec.split(":", 1)[1])
        except ValueError as exc:
            raise CLIError(str(exc)) from None
    elif Path(spec).is_dir():
        raise CLIError(f"camera file {spec!r} is a folder, not a camera file")
    elif not Path(spec).is_file():
        raise CLIError(f"camera file {spec!r} does not exist (or use example:NAME)")
    else:
        try:
            cam = _load_with_plugins(spec)
        except CameraFileError:
            got = (image_size, "--image-size") if image_size is not None else (probe() if probe else None)
            if got is None:
                raise
            (w, h), source = got
            cam = camgeo.load_camera(spec, image_size=(w, h))  # a file that lacks only the size loads now
            if source == "--image-size":
                return cam, f"{spec} stores no image size: using {w}x{h}, given by --image-size"
            cx, cy = (float(cam.params.get(k, 0.0)) for k in ("cx", "cy"))
            if not (-0.5 <= cx <= w - 0.5 and -0.5 <= cy <= h - 0.5):
                raise CLIError(f"{spec} stores no image size, and its principal point ({cx:.1f}, {cy:.1f}) lies "
                               f"outside {source}, {w}x{h}: the camera was calibrated at another size (a resized "
                               "image?); pass --image-size WxH with the calibrated size") from None
            return cam, f"{spec} stores no image size: using {w}x{h}, the size of {source}"
    if image_size is not None and tuple(image_size) != (cam.width, cam.height):
        raise CLIError(f"--image-size {image_size[0]}x{image_size[1]}: the camera {spec} has its own size, "
                       f"{cam.width}x{cam.height}; --image-size is for camera files that store none (an image of "
                       "another size with the camera's aspect ratio is taken as resized: the camera is scaled)")
    return cam, None


def fit_camera(camera: CameraModel, size: Size, name: str, spec: str, cache: Dict[Size, CameraModel],
               notes: Optional[list] = None) -> CameraModel:
    """The camera of the ``size`` image ``name``: ``camera``, or it scaled for a resized image (noted once per size)."""
    if size in cache:
        return cache[size]
    from ..infer.images import camera_for_size

    try:
        cam, scale = camera_for_size(camera, *size)
    except ValueError as exc:
        raise CLIError(f"{name}: {exc}") from None
    if scale is not None and notes is not None:
        notes.append(f"{name} is {size[0]}x{size[1]} and {spec} describes {camera.width}x{camera.height} images: "
                     f"taken as resized, the camera scaled by {scale:.4g}")
    cache[size] = cam
    return cam


def camera_of_image(spec: str, image_size: Optional[Size], image: str, notes: list) -> CameraModel:
    """The camera of the one image file ``image`` (``--camera spec``, ``--image-size``): read, sized, and
    scaled when the image is the calibrated one resized; what was assumed goes to ``notes``."""
    from ..infer import image_size as read_size

    size = read_size(image)
    calibrated, note = load_camera(spec, image_size, lambda: (size, image))
    if note:
        notes.append(note)
    return fit_camera(calibrated, size, image, spec, {}, notes)


def size_arg(text: str) -> Size:
    """``argparse`` type of ``--image-size WxH``."""
    try:
        return int_pair(text, "--image-size", example="1752x1168")
    except UsageError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def angle_deg(flag: str, limit: float = 90.0) -> Callable[[str], float]:
    """An ``argparse`` ``type=`` for an angle in degrees within ``[-limit, limit]`` (the predictor's
    pitch and roll range, pi/2, said in the flag's unit)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number of degrees, got {text!r}") from None
        if not (math.isfinite(v) and -limit <= v <= limit):
            raise argparse.ArgumentTypeError(f"{flag} must lie in [-{limit:g}, {limit:g}] degrees, got {text}")
        return v

    return parse


def existing_file(path: str, flag: str, what: str) -> None:
    """``CLIError`` naming ``flag`` unless ``path`` is a file (a folder is said to be one)."""
    p = Path(path)
    if p.is_dir():
        raise CLIError(f"{flag} {path!r} is a folder, not {what}")
    if not p.is_file():
        raise CLIError(f"{flag} {path!r} does not exist")


def add_image_size_arg(p: Any) -> None:
    p.add_argument("--image-size", type=size_arg, default=None, metavar="WxH",
                   help="the image size of a camera file that stores none (DAC samples, OpenCV omnidir); default: "
                        "the first image's. Images of another size with the camera's aspect ratio are taken as "
                        "resized (the camera is scaled)")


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


def predictor(args: argparse.Namespace) -> Any:
    from ..infer import DepthAnyCamera

    kw = dict(device=check_device(args.device), precision=args.precision)
    if getattr(args, "resolution", None) is not None:
        kw["resolution"] = args.resolution
    if getattr(args, "random_init", None):
        import torch

        from ..factory import create_model

        torch.manual_seed(getattr(args, "seed", 0) or 0)
        return DepthAnyCamera(create_model(args.random_init), **kw), True
    runtime = getattr(args, "runtime", "torch")
    if runtime != "torch":
        kw["runtime"] = runtime
        kw["graph_dir"] = getattr(args, "graph_dir", None)
    return DepthAnyCamera(args.weights, **kw), False


def resolution_arg(text: str) -> Any:
    from ..resolution import parse_resolution

    try:
        return parse_resolution(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_model_args(p: argparse.ArgumentParser, random_help: str) -> None:
    p.add_argument("--weights", default="default",
                   help="'default' (shipped model), 'outdoor' (shipped street model), a released name (dac models --pretrained; downloaded on first "
                        "use), a checkpoint directory, a .safetensors file with its .json, or an official .pt")
    p.add_argument("--random-init", nargs="?", const="dac_tiny", default=None, metavar="MODEL",
                   help=random_help)
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16", "fp16"), default="auto",
                   help="auto (default): bf16 on CPUs with native bfloat16, else fp32")


def add_runtime_args(p: argparse.ArgumentParser) -> None:
    """``--runtime`` and ``--graph-dir``: the exported fixed-camera graph on onnxruntime / OpenVINO."""
    p.add_argument("--runtime", choices=("torch", "onnx", "openvino"), default="torch",
                   help="torch (default); onnx: onnxruntime on the exported fixed-camera graph (exported per camera "
                        "and view on first use; pip install 'camgeo-dac[deploy]'); openvino: the same graph on "
                        "OpenVINO ('camgeo-dac[openvino]'); --weights may then be a prebuilt .onnx")
    p.add_argument("--graph-dir", default=None, metavar="DIR",
                   help="with --runtime onnx/openvino: keep the exported graphs here (the next run reuses them)")


def check_runtime_args(args: argparse.Namespace) -> None:
    """What a graph runtime cannot do, refused by the flags that ask for it (before any model loads)."""
    runtime = getattr(args, "runtime", "torch")
    if runtime == "torch":
        if getattr(args, "graph_dir", None) is not None:
            raise UsageError("--graph-dir applies to --runtime onnx / openvino")
        if str(getattr(args, "weights", "")).endswith(".onnx"):
            raise UsageError(f"--weights {args.weights}: an .onnx graph runs with --runtime onnx or openvino")
        return
    if getattr(args, "gravity", None) == "auto":
        raise UsageError(f"--runtime {runtime} runs graphs exported for given views: --gravity auto would need a new "
                         "export per image; pass --pitch-deg / --roll-deg or use --runtime torch")
    if args.device is not None and args.device != "cpu":
        raise UsageError(f"--runtime {runtime} runs on the CPU: drop --device {args.device} (or use --runtime torch)")
    if args.precision not in ("auto", "fp32"):
        raise UsageError(f"--runtime {runtime} runs the fp32 graph: drop --precision {args.precision}")
    if getattr(args, "random_init", None):
        raise UsageError(f"--runtime {runtime} needs trained weights to export: drop --random-init")


def weights_info(dac: Any) -> Any:
    info = getattr(dac, "load_info", None)
    return info.to_dict() if info is not None else None
