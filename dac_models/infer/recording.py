"""Robot recordings in and out: ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage) and MCAP files.

Read with ``rosbags`` (pure Python, no ROS install; the ``[robotics]`` extra).

* :class:`Recording` opens a recording and lists its topics; :meth:`Recording.frames` /
  :func:`read_recording` stream the images of one topic (``sensor_msgs/Image`` rgb8, bgr8,
  rgba8, bgra8, mono8, 16-bit, Bayer, YUV 4:2:2 / NV21 and ``sensor_msgs/CompressedImage`` jpeg / png) as RGB uint8
  :class:`RecordedFrame` s with their header stamp and frame_id.
* :func:`predict_recording` runs a :class:`~dac_models.infer.DepthAnyCamera` over them and
  writes a new ROS 2 bag (or an MCAP-storage bag, or a folder of files): per frame a
  ``sensor_msgs/Image`` ``32FC1`` of **range** (metres along each pixel's ray, 0 = no depth) on
  ``<ns>/depth`` (the image topic's namespace: ``/cam0/image_raw`` -> ``/cam0/depth``), the
  camera's ``sensor_msgs/CameraInfo`` on ``<ns>/camera_info`` and, with ``points=True``, a
  ``sensor_msgs/PointCloud2`` (``x, y, z`` [+ ``rgb``] float32, camera frame) on ``<ns>/points``.
  Every output message has the input image's header (stamp and frame_id) and its log time.

Streaming: one frame is decoded, predicted and written at a time (memory does not grow with the
recording's length); the output is closed in ``finally``, so Ctrl-C or an error midway leave a
readable output with the frames written so far.  Time windows (``start`` / ``end``) are seconds
relative to the recording's start (the log time of its first message, any topic).
"""

from __future__ import annotations

import collections
import dataclasses
import shutil
import time
from pathlib import Path
from typing import Any, Callable, Deque, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _ros_msgs as msgs
from ._recording_camera import CameraTrack, FrameCamera, camera_runs, info_topic_for
from ._ros_msgs import RecordingError
from ._ros_out import OUT_FORMATS, namespace, open_output

__all__ = ["RECORDING_SUFFIXES", "RecordingError", "RecordingInterrupted", "RecordedFrame", "Recording",
           "is_recording", "read_recording", "predict_recording", "depth_topic", "depth_from_message"]

#: file suffixes read as recordings (a folder with ``metadata.yaml`` is a ROS 2 bag too)
RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")


class RecordingInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`predict_recording`; the output was closed and is readable.

    Attributes:
        output: the output path.
        frames: frames written before the interruption.
    """

    def __init__(self, output: Path, frames: int) -> None:
        super().__init__(f"interrupted: {output} holds the {frames} frame(s) written before")
        self.output, self.frames = output, frames


@dataclasses.dataclass(frozen=True)
class RecordedFrame:
    """One image message of a recording.

    Attributes:
        index: position among the topic's image messages in the time window (0-based, counting
            the messages that ``every`` skips).
        stamp_ns: the header stamp, nanoseconds.
        log_ns: the time the message was logged in the recording, nanoseconds.
        frame_id: the header's frame_id.
        image: RGB ``(H, W, 3)`` uint8.
        camera_info: the latest ``sensor_msgs/CameraInfo`` message logged at or before the image on
            the ``camera_info_topic`` that :meth:`Recording.frames` was given (``None`` without one, or
            before its first message in the window).
    """

    index: int
    stamp_ns: int
    log_ns: int
    frame_id: str
    image: np.ndarray
    camera_info: Any = None


def is_recording(path: Union[str, Path]) -> bool:
    """Whether ``path`` is a recording: a file ending in :data:`RECORDING_SUFFIXES` or a ROS 2 bag folder."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in RECORDING_SUFFIXES


def depth_topic(image_topic: str) -> str:
    """The depth topic of an image topic: its namespace + ``/depth`` (``/cam0/image_raw`` -> ``/cam0/depth``)."""
    return f"{namespace(image_topic)}/depth"


def depth_from_message(msg: Any) -> np.ndarray:
    """The ``(H, W)`` float32 range (metres, 0 = no depth) of a ``32FC1`` ``sensor_msgs/Image``, e.g. an
    output ``<ns>/depth`` message read with :meth:`Recording.messages`.

    Raises:
        ValueError: the image is not ``32FC1``.
    """
    return msgs.depth_from_message(msg)


def _unreadable(paths: Sequence[Path], exc: BaseException) -> RecordingError:
    text = " ".join(str(exc).split()) or type(exc).__name__
    which = f"recording {str(paths[0])!r}" if len(paths) == 1 else f"one of the recordings {[str(p) for p in paths]}"
    return RecordingError(f"{which} cannot be read ({type(exc).__name__}: {text[:300]}): a corrupt or truncated file?")


def _recording_paths(path: Union[str, Path, Sequence[Union[str, Path]]]) -> List[Path]:
    """The recordings to read as one: each exists and is a recording, no one twice, all ROS 1 or none."""
    paths = [Path(path)] if isinstance(path, (str, Path)) else [Path(p) for p in path]
    if not paths:
        raise RecordingError("no recording given")
    for p in paths:
        if not p.exists():
            raise RecordingError(f"recording {str(p)!r} does not exist")
        if not is_recording(p):
            raise RecordingError(f"{str(p)!r} is not a recording (a .bag, .mcap or .db3 file, or a ROS 2 bag "
                                 "folder with metadata.yaml)")
    seen = [p.resolve() for p in paths]
    twice = sorted({str(p) for p, r in zip(paths, seen) if seen.count(r) > 1})
    if twice:
        raise RecordingError(f"recording given more than once: {', '.join(twice)}")
    ros1 = [p.suffix.lower() == ".bag" for p in paths]
    if any(ros1) and not all(ros1):
        raise RecordingError("ROS 1 bags (.bag) and ROS 2 recordings cannot be read as one: got "
                             f"{', '.join(str(p) for p in paths)}")
    return paths


class Recording:
    """A ROS 1 bag, ROS 2 bag folder (or its ``.db3`` / ``.mcap`` file) or MCAP file, open for reading;
    or several of one kind read as one (the pieces of a split ``rosbag record --split``, or bags recorded
    one after another), their messages merged in log-time order.

    Use as a context manager (``with Recording(path) as rec:``) or call :meth:`close`.

    Attributes:
        path: the recording (the first one of several).
        paths: every recording read.
        topics: ``{topic: message type}`` (``sensor_msgs/msg/Image`` spelling for ROS 1 too).
        start_ns: log time of the first message (nanoseconds); ``end_ns`` after the last.

    Raises:
        RecordingError: the path does not exist, is not a recording, or cannot be parsed
            (corrupt, truncated, no type definitions).
    """

    def __init__(self, path: Union[str, Path, Sequence[Union[str, Path]]]) -> None:
        try:
            from rosbags.highlevel import AnyReader
            from rosbags.typesys import Stores, get_typestore
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(f"recordings are read with rosbags, which is not installed ({exc}); install it "
                                      "with: pip install 'camgeo-dac[robotics]'", name=exc.name) from None

        self.paths = _recording_paths(path)
        self.path = self.paths[0]
        try:
            self._reader: Optional[Any] = AnyReader(self.paths, default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self._reader.open()
            self.topics: Dict[str, str] = {c.topic: c.msgtype for c in self._reader.connections}
            self.start_ns, self.end_ns = int(self._reader.start_time), int(self._reader.end_time)
        except Exception as exc:  # noqa: BLE001 - every reader failure is a corrupt file to the user
            raise _unreadable(self.paths, exc) from None

    def __str__(self) -> str:
        return str(self.path) if len(self.paths) == 1 else f"{self.path} (+{len(self.paths) - 1} more)"

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Close the reader (idempotent)."""
        reader, self._reader = getattr(self, "_reader", None), None
        if reader is not None:
            try:
                reader.close()
            except Exception:  # noqa: BLE001, S110 - a reader that failed midway may refuse to close
                pass

    def _open_reader(self) -> Any:
        if self._reader is None:
            raise RecordingError(f"recording {str(self.path)!r} is closed")
        return self._reader

    def image_topics(self) -> List[str]:
        """Topics of ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``, sorted."""
        return sorted(t for t, m in self.topics.items() if m in msgs.IMAGE_TYPES)

    def camera_info_topics(self) -> List[str]:
        """Topics of ``sensor_msgs/CameraInfo``, sorted."""
        return sorted(t for t, m in self.topics.items() if m == msgs.CAMERA_INFO)

    def message_count(self, topic: str) -> int:
        """Messages on ``topic`` in the whole recording."""
        return sum(int(c.msgcount) for c in self._conns(topic))

    def _conns(self, topic: str) -> list:
        return [c for c in self._open_reader().connections if c.topic == topic]

    def check_image_topic(self, topic: str) -> str:
        """``topic`` if it holds images; else a one-line :class:`RecordingError` listing the image topics."""
        if self.topics.get(topic) in msgs.IMAGE_TYPES:
            return topic
        found = ", ".join(self.image_topics()) or "none"
        what = f"is a {self.topics[topic]} topic, not images" if topic in self.topics else "is not in the recording"
        raise RecordingError(f"{self}: image topic {topic!r} {what}; its image topics: {found}")

    def messages(self, topic: Union[str, Sequence[str]], start_ns: Optional[int] = None, end_ns: Optional[int] = None
                 ) -> Iterator[Tuple[int, Any, str]]:
        """``(log_ns, message, type)`` of ``topic`` (or of several topics, merged) in log-time order,
        in ``[start_ns, end_ns)``.

        Raises:
            RecordingError: no such topic, or a message cannot be read or deserialised (corrupt or
                truncated data).
        """
        conns = []
        for name in [topic] if isinstance(topic, str) else topic:
            found = self._conns(name)
            if not found:
                raise RecordingError(f"{self}: no topic {name!r}; topics: {', '.join(sorted(self.topics)) or 'none'}")
            conns += found
        reader = self._open_reader()
        it = reader.messages(connections=conns, start=start_ns, stop=end_ns)
        while True:
            try:
                conn, t, raw = next(it)
                msg = reader.deserialize(raw, conn.msgtype)
            except StopIteration:
                return
            except Exception as exc:  # noqa: BLE001 - the reader's many failure types, one message
                raise _unreadable(self.paths, exc) from None
            yield int(t), msg, conn.msgtype

    def window(self, start: Optional[float] = None, end: Optional[float] = None) -> Tuple[Optional[int], Optional[int]]:
        """``(start_ns, end_ns)`` log times of a window of seconds relative to :attr:`start_ns`."""
        for name, v in (("start", start), ("end", end)):
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be seconds >= 0 from the recording's start, got {v!r}")
        if start is not None and end is not None and not end > start:
            raise ValueError(f"end must be after start, got start={start:g} s and end={end:g} s")
        return (None if start is None else self.start_ns + int(round(start * 1e9)),
                None if end is None else self.start_ns + int(round(end * 1e9)))

    def frames(self, image_topic: str, *, every: int = 1, start: Optional[float] = None,
               end: Optional[float] = None, camera_info_topic: Optional[str] = None) -> Iterator[RecordedFrame]:
        """The images of ``image_topic``, one at a time (see :func:`read_recording`); with
        ``camera_info_topic``, each with the latest CameraInfo before it (:attr:`RecordedFrame.camera_info`)."""
        self.check_image_topic(image_topic)
        every = _positive_int(every, "every")
        lo, hi = self.window(start, end)
        topics = [image_topic] if camera_info_topic is None else [image_topic, camera_info_topic]
        info, i = None, -1
        for t, msg, mtype in self.messages(topics, lo, hi):
            if mtype == msgs.CAMERA_INFO:
                info = msg
                continue
            i += 1
            if i % every:
                continue
            try:
                image = msgs.decode_image(msg, mtype)
            except msgs.MessageError as exc:
                raise RecordingError(f"{self}: {image_topic} message {i} (stamp "
                                     f"{_stamp_text(msgs.stamp_ns(msg.header))}): {exc}") from None
            yield RecordedFrame(i, msgs.stamp_ns(msg.header), t, str(msg.header.frame_id), image, info)

    def first_camera_info(self, topic: str) -> Any:
        """The first ``sensor_msgs/CameraInfo`` message of ``topic``.

        Raises:
            RecordingError: ``topic`` holds no CameraInfo messages.
        """
        if self.topics.get(topic) != msgs.CAMERA_INFO:
            found = ", ".join(self.camera_info_topics()) or "none"
            raise RecordingError(f"{self}: {topic!r} is not a sensor_msgs/CameraInfo topic; its CameraInfo "
                                 f"topics: {found}")
        for _, msg, _ in self.messages(topic):
            return msg
        raise RecordingError(f"{self}: CameraInfo topic {topic!r} has no messages")


def _stamp_text(ns: int) -> str:
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def read_recording(path: Union[str, Path, Sequence[Union[str, Path]]], image_topic: str, *, every: int = 1, start: Optional[float] = None,
                   end: Optional[float] = None) -> Iterator[RecordedFrame]:
    """Stream the images of one topic of a recording as :class:`RecordedFrame` s.

    Args:
        path: a ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or MCAP storage) or its storage file,
            or an ``.mcap`` file; or a list of several of one kind, read as one recording (see
            :class:`Recording`).
        image_topic: a ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` topic.
        every: keep every ``every``-th message of the window (the 1st, ``every + 1``-th, ...).
        start: seconds after the recording's start (log time of its first message) to begin at.
        end: seconds after the recording's start to stop before.

    Yields:
        The frames in log-time order; the recording is closed when the iterator ends or is closed.

    Raises:
        RecordingError: the recording cannot be read, the topic holds no images (the message
            lists the image topics), or an image's encoding is not supported.
    """
    with Recording(path) as rec:
        yield from rec.frames(image_topic, every=every, start=start, end=end)


class _Images:
    """The images :func:`~dac_models.infer.video.predict_video` reads; each frame's record is queued in
    ``pending`` until its prediction comes back (at most a batch: the frames are read on demand)."""

    def __init__(self, frames: Iterator[RecordedFrame], total: Optional[int]) -> None:
        self.frames, self.total = frames, total
        self.pending: Deque[RecordedFrame] = collections.deque()

    def __len__(self) -> int:
        if self.total is None:
            raise TypeError("unknown")
        return self.total

    def __iter__(self) -> Iterator[np.ndarray]:
        for f in self.frames:
            self.pending.append(f)
            yield f.image


def predict_recording(
    predictor: Any,
    path: Union[str, Path, Sequence[Union[str, Path]]],
    output: Union[str, Path],
    *,
    image_topic: str,
    camera_info_topic: Optional[str] = None,
    camera: Any = None,
    out_format: str = "ros2",
    points: bool = False,
    points_stride: int = 1,
    every: int = 1,
    start: Optional[float] = None,
    end: Optional[float] = None,
    pitch: Any = 0.0,
    roll: Any = 0.0,
    temporal: bool = True,
    batch_size: int = 1,
    progress: Union[bool, str] = False,
    on_frame: Optional[Callable[[Any, RecordedFrame], None]] = None,
    log: Optional[Callable[[str], None]] = None,
    png_scale: float = 1000.0,
    preview: bool = True,
    meta: Optional[Dict[str, Any]] = None,
) -> Dict[str, Any]:
    """Predict metric depth for every image of one topic of a recording, streaming into a new output.

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`, or a function returning one (called
            once the recording, the topic and the camera are checked: a slow model load only for a
            run that can start).
        path: the recording (see :func:`read_recording`).
        output: the output path, which must not exist: a ROS 2 bag folder (``out_format="ros2"``:
            sqlite3 storage; ``"mcap"``: MCAP storage, the ``.mcap`` inside opens in Foxglove) or
            a folder of files (``"files"``: ``depth/<stamp_ns>.png``, ``preview.mp4``,
            ``ply/`` with ``points``, ``meta.json``, ``frames.csv``).
        image_topic: the ``sensor_msgs/Image`` / ``CompressedImage`` topic.
        camera_info_topic: the ``sensor_msgs/CameraInfo`` topic of the camera (default:
            ``<ns>/camera_info`` when the recording has it).
        camera: a camgeo camera (or dict / camera file) instead of a CameraInfo topic.
        out_format: one of ``"ros2"``, ``"mcap"``, ``"files"``.
        points: also write a point cloud per frame (``<ns>/points``; PLYs for ``"files"``).
        points_stride: the clouds hold every n-th pixel of every n-th row.
        every: predict every n-th image of the window.
        start: seconds after the recording's start to begin at (log time).
        end: seconds after the recording's start to stop before.
        pitch: camera pitch up (radians) or ``"auto"`` (see
            :func:`~dac_models.infer.video.predict_video`).
        roll: camera roll (radians) or ``"auto"``.
        temporal: keep the metric scale stable over the frames (``False``: per frame).
        batch_size: frames per network call.
        progress: a tqdm bar in frames/s (a string is its label).
        on_frame: called with ``(prediction, RecordedFrame)`` after each frame is written
            (e.g. :class:`~dac_models.infer.recording_rerun.RerunLogger`).
        log: receives notes (where the camera came from, a resized image); default: none.
        png_scale: PNG units per metre (``"files"``).
        preview: write ``preview.mp4`` (``"files"``).
        meta: extra entries for the output's metadata (bag ``custom_data["dac_models"]``, ``meta.json``).

    Returns:
        A summary: ``output``, ``format``, ``frames``, ``topics``, ``camera`` (the first frame's),
        ``camera_source``, ``camera_changes`` (``{"frame", "stamp_ns", "camera"}`` where the camera
        changed: a new CameraInfo calibration or image size; each run of one camera is its own
        sequence), ``camera_info_written``, ``seconds``, ``frames_per_second``.

    Raises:
        RecordingError: unreadable recording, missing topic, no camera, an undecodable image;
            raised midway, the output is closed and the message says how many frames it holds
            (none: the output is removed).
        RecordingInterrupted: Ctrl-C; the output is closed and readable.
    """
    if out_format not in OUT_FORMATS:
        raise ValueError(f"out_format must be one of {', '.join(OUT_FORMATS)}, got {out_format!r}")
    _positive_int(every, "every")
    _positive_int(points_stride, "points_stride")
    out = Path(output)
    if out.exists():
        raise FileExistsError(f"output {out} exists already (a recording's output is written new)")
    note = log or (lambda text: None)
    with Recording(path) as rec:
        rec.check_image_topic(image_topic)
        frames = rec.frames(image_topic, every=every, start=start, end=end)
        first = next(frames, None)
        if first is None:
            window = "" if start is None and end is None else f" between {start or 0:g} s and " \
                                                              f"{'the end' if end is None else f'{end:g} s'}"
            raise RecordingError(f"{rec}: no {image_topic} messages{window}")
        track = CameraTrack(rec, image_topic, info_topic_for(rec, image_topic, camera_info_topic, camera, note), camera,
                            note)
        if track.info_topic is not None:  # read the images with the CameraInfo messages between them
            frames = rec.frames(image_topic, every=every, start=start, end=end, camera_info_topic=track.info_topic)
            first = next(frames)
        cam = track.camera(first)
        total = None if start is not None or end is not None else -(-rec.message_count(image_topic) // every)
        info = {"source": str(rec.path) if len(rec.paths) == 1 else [str(p) for p in rec.paths], "image_topic": image_topic, "camera": cam.camera.to_dict(),
                "camera_source": cam.source, "depth": "range along the ray, metres, 0 = no depth",
                **(meta or {})}
        writer = open_output(out, out_format, image_topic, points=points, points_stride=points_stride, meta=info,
                             png_scale=png_scale, preview=preview)
        if not hasattr(predictor, "predict_planned"):  # a factory: the model loads once the inputs are checked
            try:
                predictor = predictor()
            except BaseException:
                writer.close()
                shutil.rmtree(out, ignore_errors=True)
                raise
        t0 = time.perf_counter()
        changes = _run(predictor, camera_runs(first, frames, track), total, writer, out,
                       dict(pitch=pitch, roll=roll, temporal=temporal, batch_size=batch_size, progress=progress),
                       on_frame, note)
        seconds = time.perf_counter() - t0
    return {"output": str(out), "format": out_format, "frames": writer.count,
            "topics": dict(getattr(writer, "topics", {})), "camera": cam.camera.to_dict(),
            "camera_source": cam.source, "camera_changes": changes, "camera_info_written": writer.info_written,
            "seconds": seconds, "frames_per_second": writer.count / seconds if seconds > 0 else None}


def _run(predictor: Any, runs: Iterator[Tuple[FrameCamera, Iterator[RecordedFrame]]], total: Optional[int],
         writer: Any, out: Path, kw: Dict[str, Any], on_frame: Optional[Callable[[Any, RecordedFrame], None]],
         note: Callable[[str], None]) -> List[Dict[str, Any]]:
    """Predict and write every frame, one sequence per run of one camera; the writer is closed whatever
    happens (see :func:`predict_recording`).  Returns the camera changes after the first run."""
    from .video import FrameSource, predict_video

    changes: List[Dict[str, Any]] = []
    try:
        for k, (cam, frames) in enumerate(runs):
            images = _Images(frames, total if k == 0 else None)
            preds = predict_video(predictor, FrameSource(images), cam.camera, kw["pitch"], kw["roll"],
                                  batch_size=kw["batch_size"], progress=kw["progress"], prefetch_frames=0,
                                  temporal=kw["temporal"])
            for i, pred in enumerate(preds):
                frame = images.pending.popleft()
                if k and not i:
                    changes.append({"frame": frame.index, "stamp_ns": frame.stamp_ns, "camera": cam.camera.to_dict()})
                    note(f"the camera changed at frame {frame.index} (stamp {_stamp_text(frame.stamp_ns)}): "
                         f"{cam.camera.model} {cam.camera.width}x{cam.camera.height}; a new sequence starts there")
                writer.write(pred, frame, cam.info)
                if on_frame is not None:
                    on_frame(pred, frame)
    except KeyboardInterrupt:
        writer.close()
        raise RecordingInterrupted(out, writer.count) from None
    except Exception as exc:
        writer.close()
        if writer.count == 0:
            shutil.rmtree(out, ignore_errors=True)
            kept = f"nothing was written ({out} removed)"
        else:
            kept = f"{out} holds the {writer.count} frame(s) before it (closed, readable)"
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise RecordingError(f"{text}; {kept}") from exc
    finally:
        writer.close()
    return changes
