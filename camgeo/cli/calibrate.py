"""``camgeo calibrate``: a camera file from photos of a board, for one model or the best of several."""

from __future__ import annotations

import argparse
import glob
import math
from pathlib import Path
from typing import Any, List, Optional, Tuple

from ._common import _IMAGE_EXT, CLIError
from ._util import UsageError, check_writable

__all__ = ["add_parser"]


def _photos(inputs: List[str]) -> List[Path]:
    """The photos of ``PHOTOS...``: files, folders (their images, sorted) and quoted glob patterns."""
    out: List[Path] = []
    for text in inputs:
        p = Path(text)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in _IMAGE_EXT)
            if not found:
                raise CLIError(f"{p}: no images ({', '.join(_IMAGE_EXT)}) in this folder")
            out += found
        elif p.is_file():
            out.append(p)
        elif glob.has_magic(text):
            found = sorted(Path(f) for f in glob.glob(text) if Path(f).suffix.lower() in _IMAGE_EXT)
            if not found:
                raise CLIError(f"{text}: the pattern matches no images")
            out += found
        else:
            raise CLIError(f"{p}: no such photo or folder")
    return list(dict.fromkeys(out))


def _board(spec: str) -> Any:
    from ..calib.board import Board, load_board

    if Path(spec).is_file():
        return load_board(spec)
    if ":" not in spec:
        raise UsageError(f"--board {spec!r}: neither a board file nor a spec such as chessboard:9x6:0.025, "
                         "charuco:8x6:0.04:0.03 or aprilgrid:6x6:0.088:0.3")
    try:
        return Board.parse(spec)
    except ValueError as exc:
        raise UsageError(f"--board {spec}: {exc}") from None


def _detect(board: Any, photos: List[Path], camera: Any, quiet: bool) -> List[Any]:
    """Every photo's detection (a progress bar over them); a photo that is not an image stops with its name."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm comes with the cv extra
        def tqdm(x: Any, **_: Any) -> Any:  # type: ignore[no-redef]
            return x
    dets = []
    for path in tqdm(photos, desc="detect", unit="photo", disable=quiet or len(photos) < 2):
        try:
            dets.append(board.detect(str(path), camera))
        except (TypeError, ValueError) as exc:
            raise CLIError(f"{path}: {exc}") from None
    return dets


def _sizes(photos: List[Path], dets: List[Any]) -> Tuple[int, int]:
    first = tuple(dets[0].image_size)
    for p, d in zip(photos, dets):
        if tuple(d.image_size) != first:
            raise CLIError(f"{p}: {tuple(d.image_size)} pixels, but {photos[0]} is {first}: the photos of one "
                           "camera have one size")
    return first  # type: ignore[return-value]


def _calibrate(args: argparse.Namespace, dets: List[Any], size: Tuple[int, int], init: Any) -> Tuple[Any, Any]:
    """``(result of the chosen model, comparison or None)``."""
    from ..calib.calibrate import calibrate, compare_models

    options = {"fix": tuple(args.fix), "robust": None if args.robust == "none" else args.robust, "init": init}
    if len(args.model) == 1:
        return calibrate(dets, model=args.model[0], image_size=size, **options), None
    comparison = compare_models(dets, models=args.model, image_size=size, holdout=args.holdout, **options)
    best = comparison.best
    # the chosen model on every view (the comparison held some back to rank the models)
    return calibrate(dets, model=best, image_size=size, **options), comparison


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from ..io import save_camera

    out = Path(args.output)
    check_writable(out, "-o", parents=True)
    photos = _photos(args.photos)
    board = _board(args.board)
    if not args.model:
        args.model = [args._model_default]
    if not 0 <= args.holdout < 1:
        raise UsageError(f"--holdout must lie in [0, 1), got {args.holdout:g}")
    init = None
    if args.init is not None:
        from ._common import _load

        init = _load(args.init, argparse.Namespace())[1]  # the file's own size and format
    dets = _detect(board, photos, init, args.quiet)
    found = [d for d in dets if d.found]
    if not found:
        raise CLIError(f"no {board.kind} found in any of the {len(photos)} photos (is --board {args.board} the "
                       "board in them, with its size in squares/tags, not in corners?)")
    size = _sizes(photos, dets)
    if not args.quiet:
        print(f"camgeo calibrate: {board.kind} found in {len(found)} of {len(photos)} photos "
              f"({sum(len(d) for d in found)} corners), {size[0]}x{size[1]}")
    result, comparison = _calibrate(args, dets, size, init)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_camera(result.camera, out, format=args.format)
    report_txt = out.with_name(out.stem + "_report.txt")
    names = "\n".join(f"  {i}: {p}" for i, p in enumerate(photos))
    text = ((comparison.table() + "\n\n") if comparison is not None else "") + result.summary()
    report_txt.write_text(text + "\n\ninputs:\n" + names + "\n", encoding="utf-8")
    figure = _figure(args, result, dets, out)
    if not args.quiet:
        print(text if args.verbose else _short(result, comparison))
        print(f"camgeo calibrate: wrote {out} ({result.model}, rms {result.rms:.3g} px), {report_txt}"
              + (f", {figure}" if figure else ""))
    return 0


def _short(result: Any, comparison: Any) -> str:
    lines = [comparison.table(), ""] if comparison is not None else []
    lines.append(f"{result.model}: rms {result.rms:.4g} px, {len(result.views_used)} views, "
                 f"{result.outliers} outlier corners, {len(result.dropped)} inputs skipped")
    params = ", ".join(f"{n}={float(result.camera.params[n]):.6g}"
                       + (f"±{result.std[n]:.2g}" if math.isfinite(result.std.get(n, math.nan)) else "")
                       for n in result.camera.param_names if n in result.std)
    lines.append(params)
    lines += [f"warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def _figure(args: argparse.Namespace, result: Any, dets: List[Any], out: Path) -> Optional[Path]:
    if args.no_report:
        return None
    path = Path(args.report) if args.report else out.with_name(out.stem + "_report.png")
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        if args.report:
            raise
        if not args.quiet:
            print("camgeo calibrate: no report figure (matplotlib is not installed: "
                  "pip install matplotlib)")
        return None
    from ..calib.figure import plot_calibration

    plot_calibration(result, dets, path, title=f"{len(dets)} photos, board {args.board}")
    return path


def add_parser(cmd: Any) -> None:
    """``calibrate``: registered by :func:`camgeo.cli.app.build_parser` through its ``cmd`` helper."""
    p = cmd("calibrate", "calibrate a camera (any model) from photos of a chessboard, ChArUco board or AprilGrid",
            "camgeo calibrate photos/ --board charuco:8x6:0.04:0.03 --model kb -o cam.yaml\n"
            "  camgeo calibrate 'cal/*.png' --board aprilgrid.yaml --model kb --model ds --model eucm "
            "-o cam.yaml --format kalibr")
    p.add_argument("photos", nargs="+", metavar="PHOTOS", help="photos, folders of photos or quoted glob patterns")
    p.add_argument("--board", required=True, metavar="SPEC|FILE",
                   help="chessboard:COLSxROWS:SQUARE (inner corners), charuco:COLSxROWS:SQUARE:MARKER[:DICT] "
                        "(squares), aprilgrid:COLSxROWS:TAG:SPACING (tags), lengths in metres; or a Kalibr target "
                        "YAML / camgeo board file")
    p.add_argument("--model", action="append", default=None, metavar="MODEL",
                   help="camera model (kb, ds, eucm, ucm, mei, fov, opencv, pinhole, ... or any camgeo model); "
                        "repeat to compare models: the best on held-back views is written (default: kb)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="camera file to write")
    p.add_argument("--format", metavar="FMT", help="camera file format (default: from OUT's extension)")
    p.add_argument("--fix", action="append", default=[], metavar="PARAM",
                   help="hold a parameter at its start value (repeatable), e.g. --fix k4")
    p.add_argument("--init", metavar="CAMERA", help="a nominal camera to start from and to rectify the photos "
                                                      "with for detection (boards far off-axis in fisheyes)")
    p.add_argument("--robust", choices=("huber", "cauchy", "none"), default="huber", help="loss (huber)")
    p.add_argument("--holdout", type=float, default=0.25,
                   help="with several --model: the fraction of views held back to rank them (0.25)")
    p.add_argument("--report", metavar="OUT.png", help="report figure (default: OUT_report.png beside OUT)")
    p.add_argument("--no-report", action="store_true", help="no report figure")
    p.add_argument("--verbose", action="store_true", help="print the whole summary (per-view errors, std)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=_cmd_calibrate, _model_default="kannala_brandt")
