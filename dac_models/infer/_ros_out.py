"""The outputs of :func:`~dac_models.infer.recording.predict_recording`: a ROS 2 bag (sqlite3 or
MCAP storage) or a folder of files.  Each writer streams: one frame's messages at a time, nothing
kept but counts, and ``close()`` leaves a readable output whatever stopped the run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

from . import _ros_msgs as msgs

OUT_FORMATS = ("ros2", "mcap", "files")


def namespace(topic: str) -> str:
    """The namespace of a topic: ``/cam0/image_raw`` -> ``/cam0``, ``/image`` -> ``""``."""
    return topic.rstrip("/").rsplit("/", 1)[0] if "/" in topic.strip("/") else ""


class BagOut:
    """Depth (``<ns>/depth``, 32FC1), camera_info (``<ns>/camera_info``) and, with ``points``, a
    PointCloud2 (``<ns>/points``) per frame, into a new ROS 2 bag folder.

    Each message carries the input frame's header (stamp, frame_id) and is logged at the input
    message's log time, so the output lines up with the source recording in any player.
    """

    def __init__(self, path: Path, image_topic: str, storage: str, *, points: bool, points_stride: int,
                 custom: Dict[str, str]) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        ns = namespace(image_topic)
        self.topics = {"depth": f"{ns}/depth", "camera_info": f"{ns}/camera_info"}
        if points:
            self.topics["points"] = f"{ns}/points"
        self.points_stride = points_stride
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._w: Optional[Any] = Writer(self.path, version=8, storage_plugin=plugin)
        for k, v in custom.items():
            self._w.set_custom_data(k, v)
        self._w.open()
        assert self._w is not None
        types = {"depth": msgs.IMAGE, "camera_info": msgs.CAMERA_INFO, "points": msgs.POINTS}
        self._conn = {k: self._w.add_connection(t, types[k], typestore=self.ts) for k, t in self.topics.items()}
        self.count = 0
        self.info_written = 0

    def _put(self, kind: str, log_ns: int, msg: Any, msgtype: str) -> None:
        assert self._w is not None, "the bag is closed"
        self._w.write(self._conn[kind], int(log_ns), self.ts.serialize_cdr(msg, msgtype))

    def write(self, pred: Any, frame: Any, info: Optional[Any]) -> None:
        """One frame: ``frame`` is the :class:`~dac_models.infer.recording.RecordedFrame`, ``info`` the
        CameraInfo to copy (re-stamped) or ``None``."""
        hdr = msgs.header(self.ts, frame.stamp_ns, frame.frame_id)
        self._put("depth", frame.log_ns, msgs.depth_message(self.ts, pred.range, pred.valid, hdr), msgs.IMAGE)
        if info is not None:
            self._put("camera_info", frame.log_ns, info(self.ts, hdr), msgs.CAMERA_INFO)
            self.info_written += 1
        if "points" in self.topics:
            cloud = msgs.points_message(self.ts, pred.points, pred.valid, frame.image, hdr, self.points_stride)
            self._put("points", frame.log_ns, cloud, msgs.POINTS)
        self.count += 1

    def close(self) -> None:
        if self._w is not None:
            w, self._w = self._w, None
            w.close()


class FilesOut:
    """A folder: what :class:`~dac_models.infer.writers.SequenceWriter` writes (depth PNGs named by
    the header stamp in nanoseconds, the preview, PLYs with ``points``, ``meta.json``) and
    ``frames.csv`` (index, name, stamp_ns, log_ns, frame_id; one line per frame, flushed)."""

    def __init__(self, path: Path, *, points: bool, points_stride: int, png_scale: float, preview: bool,
                 meta: Dict[str, Any]) -> None:
        from .writers import SequenceWriter

        self.path = Path(path)
        self._seq = SequenceWriter(self.path, png_scale=png_scale, preview=preview, ply_every=1 if points else 0,
                                   ply_stride=points_stride, meta=meta)
        self._csv = (self.path / "frames.csv").open("w", encoding="utf-8")
        self._csv.write("index,name,stamp_ns,log_ns,frame_id\n")
        self.count = 0
        self.info_written = 0

    def write(self, pred: Any, frame: Any, info: Optional[Any]) -> None:
        import dataclasses

        from .video import Frame

        name = str(frame.stamp_ns)
        pred.frame = Frame(self.count, name, frame.image)
        self._seq.write(pred)
        self._csv.write(f"{frame.index},{name},{frame.stamp_ns},{frame.log_ns},{json.dumps(frame.frame_id)}\n")
        self._csv.flush()
        pred.frame = dataclasses.replace(pred.frame, index=frame.index)
        self.count += 1

    def close(self) -> None:
        if not self._csv.closed:
            self._csv.close()
            self._seq.close()


def open_output(path: Path, out_format: str, image_topic: str, *, points: bool, points_stride: int,
                meta: Dict[str, Any], png_scale: float = 1000.0, preview: bool = True) -> Any:
    """The writer of ``out_format`` (:data:`OUT_FORMATS`) at ``path`` (which must not exist)."""
    if out_format not in OUT_FORMATS:
        raise ValueError(f"out_format must be one of {', '.join(OUT_FORMATS)}, got {out_format!r}")
    if Path(path).exists():
        raise FileExistsError(f"output {path} exists already (a recording's output is written new)")
    if out_format == "files":
        return FilesOut(Path(path), points=points, points_stride=points_stride, png_scale=png_scale,
                        preview=preview, meta=meta)
    custom = {"dac_models": json.dumps(meta, default=_plain, separators=(",", ":"))}
    return BagOut(Path(path), image_topic, "mcap" if out_format == "mcap" else "sqlite3", points=points,
                  points_stride=points_stride, custom=custom)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)
