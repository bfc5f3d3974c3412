"""``dac predict RECORDING``: the recording half of ``dac predict`` (ROS 1 / ROS 2 bags, MCAP files).

Parses and calls :func:`dac_models.infer.recording.predict_recording`; the recording, the topic
and the camera are checked before the model is loaded.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Callable, List, Optional, Tuple

from camgeo.cli._util import UsageError, check_writable, int_in_range

from ._common import CLIError, check_device, load_camera, predictor

#: flags that only a recording reads (``dest``, flag)
_RECORDING_FLAGS = (("image_topic", "--image-topic"), ("camera_info_topic", "--camera-info-topic"),
                    ("out_format", "--out-format"), ("points", "--points"), ("points_stride", "--points-stride"),
                    ("every", "--every"), ("start", "--start"), ("end", "--end"), ("rerun", "--rerun"),
                    ("rerun_save", "--rerun-save"))


def _seconds(flag: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a number of seconds, got {text!r}") from None
        if not (math.isfinite(v) and v >= 0):
            raise argparse.ArgumentTypeError(f"{flag} must be seconds >= 0 after the recording's start, got {text}")
        return v

    return parse


def _add_recording_args(p: Any) -> None:
    g = p.add_argument_group("recordings (ROS 1 .bag, ROS 2 bag folders with sqlite3 or MCAP storage, .mcap files)")
    g.add_argument("--image-topic", default=None, metavar="TOPIC",
                   help="sensor_msgs/Image or CompressedImage topic to predict (default: the recording's only "
                        "image topic)")
    g.add_argument("--camera-info-topic", default=None, metavar="TOPIC",
                   help="sensor_msgs/CameraInfo topic of the camera (default: <ns>/camera_info of the image "
                        "topic, when the recording has it); or give --camera FILE")
    g.add_argument("--out-format", choices=("ros2", "mcap", "files"), default=None,
                   help="ros2 (default): a ROS 2 bag folder (sqlite3); mcap: a ROS 2 bag with MCAP storage; "
                        "files: depth PNGs named by stamp, preview, meta.json, frames.csv")
    g.add_argument("--points", action="store_true",
                   help="also write a sensor_msgs/PointCloud2 per frame on <ns>/points (x, y, z, rgb float32)")
    g.add_argument("--points-stride", type=int_in_range("--points-stride", 1, 1 << 16), default=None, metavar="N",
                   help="point clouds (and the rerun view) hold every N-th pixel of every N-th row (default 1)")
    g.add_argument("--every", type=int_in_range("--every", 1, 1 << 30), default=None, metavar="N",
                   help="predict every N-th image of the topic")
    g.add_argument("--start", type=_seconds("--start"), default=None, metavar="SEC",
                   help="begin SEC seconds after the recording's start (log time of its first message)")
    g.add_argument("--end", type=_seconds("--end"), default=None, metavar="SEC",
                   help="stop SEC seconds after the recording's start")
    g.add_argument("--rerun", action="store_true",
                   help="live view: stream image, depth and point cloud to a rerun viewer (rerun-sdk, extra [rerun])")
    g.add_argument("--rerun-save", default=None, metavar="FILE.rrd", help="write the rerun view to an .rrd file")


def _recording_inputs(args: argparse.Namespace) -> bool:
    """Whether the inputs are a recording (or several read as one: split bags); recording flags without
    one, and recordings mixed with other inputs, are usage errors."""
    from ..infer.recording import is_recording

    recs = [s for s in args.images if is_recording(s)]
    if recs and len(recs) < len(args.images):
        others = [s for s in args.images if s not in recs]
        raise UsageError(f"a recording is predicted without other inputs: got {', '.join(recs)} and "
                         f"{', '.join(others)}")
    if not recs:
        used = [flag for dest, flag in _RECORDING_FLAGS if getattr(args, dest, None) not in (None, False)]
        if used:
            raise UsageError(f"{' and '.join(used)} {'is' if len(used) == 1 else 'are'} for recordings (.bag, .mcap, "
                             "ROS 2 bag folders); the inputs hold none")
    return bool(recs)


def _recording_arg(args: argparse.Namespace) -> Any:
    """The recording input: a path, or the list of several read as one."""
    return args.images[0] if len(args.images) == 1 else list(args.images)


def _pick_topic(rec: Any, topic: Optional[str], notes: List[str]) -> str:
    if topic is not None:
        return str(rec.check_image_topic(topic))
    found = rec.image_topics()
    if len(found) == 1:
        notes.append(f"image topic {found[0]} (the recording's only one)")
        return str(found[0])
    raise UsageError(f"--image-topic is needed: {rec} has {len(found)} image topics "
                     f"({', '.join(found) or 'none'})")


def _checked(args: argparse.Namespace, notes: List[str]) -> Tuple[str, Any]:
    """``(image topic, camera or None)``: the recording, topic and camera file checked without a model."""
    from ..infer.recording import Recording, depth_topic, read_recording

    path = _recording_arg(args)
    if args.camera is not None and args.camera_info_topic is not None:
        raise UsageError("give --camera or --camera-info-topic, not both")
    with Recording(path) as rec:
        topic = _pick_topic(rec, args.image_topic, notes)
        if args.camera is None:
            info = args.camera_info_topic or f"{depth_topic(topic).rsplit('/', 1)[0]}/camera_info"
            if args.camera_info_topic is None and info not in rec.camera_info_topics():
                raise CLIError(f"no camera for {topic}: {rec} has no {info}; pass --camera-info-topic TOPIC "
                               f"(CameraInfo topics: {', '.join(rec.camera_info_topics()) or 'none'}) or --camera FILE")
            rec.first_camera_info(info)  # a CameraInfo topic with a message, or its one-line error
            return topic, None

    def first_size() -> Tuple[Tuple[int, int], str]:
        frame = next(read_recording(path, topic), None)
        if frame is None:
            raise CLIError(f"{path}: {topic} has no messages")
        return (frame.image.shape[1], frame.image.shape[0]), f"the first image of {topic}"

    camera, note = load_camera(args.camera, args.image_size, first_size)
    if note:
        notes.append(note)
    return topic, camera


def _rerun_logger(args: argparse.Namespace, topic: str) -> Any:
    if not (args.rerun or args.rerun_save):
        return None
    if args.rerun_save:
        check_writable(Path(args.rerun_save), "--rerun-save")
    from ..infer.recording_rerun import RerunLogger

    return RerunLogger(topic, spawn=args.rerun, save=args.rerun_save, points_stride=args.points_stride or 1)


def _cmd_recording(args: argparse.Namespace, angles: Callable[[argparse.Namespace], Tuple[Any, Any]]) -> int:
    """``dac predict RECORDING ...`` (``angles``: the command's pitch / roll parser)."""
    from ..infer.recording import RecordingInterrupted, predict_recording

    out = Path(args.output)
    if out.exists():
        raise CLIError(f"-o {out} exists already: a recording's output is written as a new "
                       f"{'folder' if args.out_format == 'files' else 'bag folder'}")
    check_writable(out, "-o", folder=True)
    check_device(args.device)
    pitch, roll = angles(args)
    notes: List[str] = []
    topic, camera = _checked(args, notes)
    viewer = _rerun_logger(args, topic)
    state = {"untrained": False}

    def load() -> Any:
        dac, state["untrained"] = predictor(args)
        if state["untrained"]:
            print(f"dac predict: warning: {args.random_init} is randomly initialised (UNTRAINED): its depth is "
                  "meaningless", file=sys.stderr)
        return dac

    for note in notes:
        print(f"dac predict: {note}")
    try:
        summary = predict_recording(
            load, _recording_arg(args), out, image_topic=topic, camera_info_topic=args.camera_info_topic, camera=camera,
            out_format=args.out_format or "ros2", points=args.points, points_stride=args.points_stride or 1,
            every=args.every or 1, start=args.start, end=args.end, pitch=pitch, roll=roll,
            temporal=not args.per_frame, batch_size=args.batch_size,
            progress=False if args.no_progress else "dac predict", on_frame=viewer,
            log=lambda text: print(f"dac predict: {text}"), png_scale=args.png_scale, preview=not args.no_preview,
            meta={"model": args.random_init or args.weights, "untrained_model": bool(args.random_init),
                  "temporal": not args.per_frame})
    except RecordingInterrupted as exc:
        print(f"dac predict: interrupted: {exc.output} holds the {exc.frames} frame(s) written before (closed, "
              "readable)", file=sys.stderr)
        raise
    finally:
        if viewer is not None:
            viewer.close()
    fps = summary["frames_per_second"]
    where = ", ".join(summary["topics"].values()) if summary["topics"] else "depth/, meta.json, frames.csv"
    print(f"dac predict: wrote {summary['frames']} frame(s) of {topic} to {out} ({summary['format']}: {where}; "
          f"camera from {summary['camera_source']}; {fps or 0:.1f} frames/s)")
    if args.rerun_save:
        print(f"dac predict: rerun view in {args.rerun_save}")
    return 0
